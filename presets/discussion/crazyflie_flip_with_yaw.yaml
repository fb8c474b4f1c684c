# DISCUSSION POINT 2.6.3 f: "If we use Euler angles in the equations of motion of an
# N-rotor vehicle, explain why passing through a gimbal lock orientation will cause the
# equations of motion to predict non-physical behaviour of the vehicle."
#
# The flip of presets/demo_crazyflie_flip_gimbal_lock.yaml (vehicle, controller and hover
# copied verbatim) with a little yaw in the push: the kick's torque is [0, 0.0996, 0.002] N m
# for 10 ms, so besides the 60 rad/s of pitch it gives J_z^-1 0.002 x 0.01 = 0.68 rad/s of
# yaw rate about the body z axis.
#
# Run `nrotor simulate presets/discussion/crazyflie_flip_with_yaw.yaml --euler-replay`:
#  - the simulation (quaternion, sec. 2.3.3) flies through vertical (pitch 89.1 deg at
#    t = 2.037 s), loses 3.5 m of height and recovers, as the pure flip does;
#  - the replay integrates eq. 2.15 itself (Euler angles, RK4, the same thrusts, the same
#    kick) and parts from it at t = 2.038 s, where the flight's pitch is 88 deg: near the
#    lock yaw_dot = (sin(roll) omega_y + cos(roll) omega_z) / cos(pitch) (eq. 2.13) takes the
#    0.68 rad/s of body yaw rate and divides it by cos(pitch) ~ 0.02; the Euler rates it
#    predicts run to 4e12 rad/s within a millisecond, a spin the vehicle never made, and the
#    next step overflows.
#  - In the pure flip (no yaw) omega_z is zero at the lock, T^-1's singular terms multiply
#    zero, and the replay follows the flight: the singularity hurts only motion that needs
#    roll or yaw rates while pitch is near 90 deg.
# Not in presets/ (the dashboard's list): its outcome is the replay's, which only the command
# line shows. Measured and checked in tests/test_discussion_points.py.
#
# The vehicle and controller are those of presets/crazyflie2.yaml (copied verbatim).
# Sources of the numbers:
#  [B] Bitcraze, Crazyflie 2.1 datasheet: 27 g take-off weight, 92 mm motor-to-motor
#      diagonal, 7x16 mm coreless motors with 45 mm propellers, max. recommended
#      payload 15 g.
#  [F] J. Foerster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter",
#      BSc thesis, ETH Zurich, 2015: inertia tensor and torque-to-thrust ratio.
name: "Discussion 2.6.3 f: Crazyflie flip with a little yaw, Euler-angle equations fail"
version: 1
description: >
  The flip of demo_crazyflie_flip_gimbal_lock.yaml with a little yaw in the push: the
  quaternion simulation flies through pitch 90 deg, the Euler-angle equations (eq. 2.15) cannot.
vehicle:
  # 27 g bare [B] plus about 5 g of markers and their mount, as flown in the lab.
  mass: 0.032
  gravity: 9.81
  # Principal moments of [F] (16.57, 16.66, 29.26 x 1e-6 kg m^2), rounded.
  inertia: [1.66e-5, 1.66e-5, 2.93e-5]
  cog_offset: [0.0, 0.0]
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
# the same on any vehicle. Tuned for 1 m steps in x, y, z and a 90 deg yaw step with
# < 10 % overshoot and < 3 s 2 % settling (checked in tests/test_closed_loop.py).
controller:
  type: pid                  # pid | lqr
  inner_rate_hz: 500         # gyro rate of the course's Crazyflie firmware (sec. 4.3.2)
  outer_rate_hz: 100         # motion capture, sec. 4.3.2 mentions up to 200 Hz
  model: {}                  # the controller's belief = the true vehicle; e.g. {mass: 0.030}
  pid:
    position:
      x: {kp: 10.0, ki: 0.5, kd: 5.0}
      y: {kp: 10.0, ki: 0.5, kd: 5.0}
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


reference:
  x: {type: constant, value: 0.0}
  y: {type: constant, value: 0.0}
  z: {type: constant, value: 10.0}
  yaw: {type: constant, value: 0.0}

simulation:
  dt: 0.001                  # s, RK4 plant step
  duration: 10.0             # s
  initial_state: {position: [0.0, 0.0, 10.0], yaw: 0.0}
  start: hover

scenario:
  - {t: 2.0, kick: {torque: [0.0, 0.0996, 0.002], duration: 0.01}}   # N m, body frame: + a little yaw
