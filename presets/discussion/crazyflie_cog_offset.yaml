# DISCUSSION POINT 2.6.2 a: "if the Centre of Gravity does not coincide with its geometrical
# centre, how is this modelled in terms of specifying the forces acting on the vehicle?"
#
# CHANGED from crazyflie2.yaml: cog_offset [0.005, 0.0] (the battery 5 mm forward). The body
# frame sits at the CoG (sec. 2.1), so the rotors' positions are unchanged about the
# geometric centre but every lever arm (x_i, y_i) of eq. 2.8 and 2.17 is taken about the CoG:
# x_i - 0.005 m. Nothing else changes: the same forces, other moments.
#  - `nrotor layout presets/discussion/crazyflie_cog_offset.yaml`: M_layout's tau_y row reads
#    -(x_i - 0.005): -0.0275 for the front rotors and 0.0375 for the rear ones;
#  - `nrotor trim presets/discussion/crazyflie_cog_offset.yaml`: equal thrusts would pitch it,
#    so the front rotors carry more: 0.0906 N each at the front and 0.0664 N at the rear
#    (0.0275 f_front = 0.0375 f_rear; m g / 4 = 0.0785 N each without the offset), and the
#    margin to the thrust limits shrinks from 0.0715 N to 0.0594 N;
#  - `nrotor simulate presets/discussion/crazyflie_cog_offset.yaml`: the controller knows the
#    offset (its model is the true vehicle), so its feed-forward is that trim: it hovers.
#
# The vehicle and controller are those of presets/crazyflie2.yaml (copied verbatim, but for what is said above).
# Sources of the numbers:
#  [B] Bitcraze, Crazyflie 2.1 datasheet: 27 g take-off weight, 92 mm motor-to-motor
#      diagonal, 7x16 mm coreless motors with 45 mm propellers, max. recommended
#      payload 15 g.
#  [F] J. Foerster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter",
#      BSc thesis, ETH Zurich, 2015: inertia tensor and torque-to-thrust ratio.
name: "Discussion 2.6.2 a: Crazyflie with its CoG 5 mm forward"
version: 1
description: >
  The Crazyflie with its centre of gravity 5 mm ahead of the geometric centre: the lever arms move, the trim thrusts are unequal.
vehicle:
  # 27 g bare [B] plus about 5 g of markers and their mount, as flown in the lab.
  mass: 0.032
  gravity: 9.81
  # Principal moments of [F] (16.57, 16.66, 29.26 x 1e-6 kg m^2), rounded.
  inertia: [1.66e-5, 1.66e-5, 2.93e-5]
  # CHANGED: the battery pushed 5 mm forward: the CoG moves to x = +5 mm (discussion 2.6.2 a)
  cog_offset: [0.005, 0.0]
  # Body drag is negligible at lab speeds (script sec. 2.2).
  body_drag: [0.0, 0.0, 0.0]
  # The coreless motors spin up in a few tens of ms; 0 keeps the script's model
  # (thrust follows the command at once, discussion 2.6.2 c).
  motor_time_constant: 0.0
  # Arms: 92 mm diagonal [B] -> 46 mm from the centre -> 32.5 mm along x and y.
  # c: torque-to-thrust ratio 0.005964552 m [F], rounded; sign = spin direction.
  # thrust_max: about 60 g of total thrust (27 g + 15 g payload at ~70 % throttle [B])
  # -> 0.15 N per motor.
  rotors:
    - {x:  0.0325, y: -0.0325, c: -0.006, thrust_min: 0.0, thrust_max: 0.15, efficiency: 1.0}
    - {x: -0.0325, y: -0.0325, c:  0.006, thrust_min: 0.0, thrust_max: 0.15, efficiency: 1.0}
    - {x: -0.0325, y:  0.0325, c: -0.006, thrust_min: 0.0, thrust_max: 0.15, efficiency: 1.0}
    - {x:  0.0325, y:  0.0325, c:  0.006, thrust_min: 0.0, thrust_max: 0.15, efficiency: 1.0}

# Control (script sec. 4.3): cascaded, decoupled. PID gains are in acceleration units
# (position: m/s^2 per m; attitude: rad/s per rad; rate: rad/s^2 per rad/s), so they read
# the same on any vehicle. Tuned for 1 m steps in x, y, z and a 90 deg yaw step, and for the
# +-0.5 m / 45 deg steps of the repeating test below, with < 10 % overshoot and < 3 s 2 %
# settling (checked in tests/test_closed_loop.py and tests/test_prediction.py).
controller:
  type: pid                  # pid | lqr
  inner_rate_hz: 500         # gyro rate of the course's Crazyflie firmware (sec. 4.3.2)
  outer_rate_hz: 100         # motion capture, sec. 4.3.2 mentions up to 200 Hz
  model: {}                  # the controller's belief = the true vehicle; e.g. {mass: 0.030}
  pid:
    position:
      # ki 0.1: enough to remove a CoG offset's drift; 0.5 wound up while the tilt limit held
      # a 0.5 m step and crept back for > 4 s (2 % settling missed in the repeating test)
      x: {kp: 10.0, ki: 0.1, kd: 5.0}
      y: {kp: 10.0, ki: 0.1, kd: 5.0}
      z: {kp: 64.0, ki: 24.0, kd: 12.0}
    attitude:
      roll: {kp: 10.0, ki: 10.0}
      pitch: {kp: 10.0, ki: 10.0}
      yaw: {kp: 6.0, ki: 4.0}
    rate:
      roll: {kp: 80.0}
      pitch: {kp: 80.0}
      yaw: {kp: 60.0}
  lqr:
    # Q diagonal per channel state (x: [p_x, v_x, pitch], z: [p_z, v_z], yaw: [yaw],
    # rate: [omega]) plus one entry for the error integral when integral is true; R scalar.
    x: {Q: [1.0, 0.3, 0.1], R: 1.0}
    y: {Q: [1.0, 0.3, 0.1], R: 1.0}
    z: {Q: [1.0, 0.03, 3.0], R: 0.03, integral: true}
    yaw: {Q: [1.0, 1.0], R: 0.03, integral: true}
    rate:
      # R = 1 / (120 J_ii)^2: a proportional pole near 120 rad/s (eq. 4.11)
      roll: {Q: [1.0, 1.0e4], R: 2.5e5, integral: true}
      pitch: {Q: [1.0, 1.0e4], R: 2.5e5, integral: true}
      yaw: {Q: [1.0, 1.0e4], R: 8.1e4, integral: true}
  limits: {max_tilt: 0.5, max_rate: 6.0, max_yaw_rate: 3.0}   # rad, rad/s

# Reference generator (sec. 3.1.2): the repeating standard test, "excite all in turn"
# (the Reference tab rebuilds it): x, y, z, then yaw each step +0.5 m (+45 deg) for 4 s and
# -0.5 m (-45 deg) for 4 s about hover at (0, 0, 1), yaw 0, while the others hold; the cycle
# repeats every 32 s, so a changed gain shows in the next step of its channel.
reference:
  x: {type: constant, value: 0.0}
  y: {type: constant, value: 0.0}
  z: {type: constant, value: 1.0}
  yaw: {type: constant, value: 0.0}

simulation:
  dt: 0.001
  duration: 5.0
  initial_state: {position: [0.0, 0.0, 1.0], yaw: 0.0}
  start: hover
