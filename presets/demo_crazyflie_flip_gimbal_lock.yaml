# DEMONSTRATION: a flick that pitches the Crazyflie through 90 deg: the Euler-angle
# singularity ("gimbal lock", script sec. 2.3.2, discussion 2.6.3 e-f, 2.6.4 b).
#
# What the students should see: hovering at 10 m, at t = 2 s a torque kick about the body y
# axis (spread over its 10 ms) gives a pitch impulse of 60 rad/s, of which the rate loop,
# braking already, leaves a peak body pitch rate of 55 rad/s. The vehicle pitches nose-up
# to within 1 deg of vertical (89.1 deg) 0.037 s after the kick starts:
#  - the (z, y', x'') Euler angles are not unique there (sec. 2.3.2): as the body passes
#    vertical, pitch turns back below 90 deg and roll and yaw JUMP by 180 deg, although the
#    vehicle turned smoothly: its rotation matrix (eq. 2.3) and its body rates stay
#    continuous, and the Euler pitch rate flips from +38 to -38 rad/s while the body pitch
#    rate stays +38 rad/s. The Euler-rate map T(psi)^-1 of eq. 2.13 is singular there; the
#    simulation integrates a quaternion, so the motion stays physical.
#  - What next: the controller works on Euler-angle errors (Fig. 4.3). Just past vertical
#    it reads roll = yaw = 180 deg (errors of half a turn) instead of "pitched 1 deg too
#    far", and answers with a roll and yaw manoeuvre the push had no part of: within 2 s its
#    yaw angle swings out to 150 deg, the heading really turns. It does recover: it loses
#    3.85 m of height and is back within 5 cm and 2 deg of its hover point 3.8 s after the
#    kick (t = 5.8 s), for good.
#    Measured with `nrotor simulate` and checked in tests/test_shipped_scenarios.py.
#  - At t = 10 s the same push again, with a little yaw in it (0.002 N m): the same flip, but
#    with a body yaw rate at the lock. It loses 3.42 m and is back within 5 cm and 2 deg by
#    t = 13.7 s.
#  - `nrotor simulate presets/demo_crazyflie_flip_gimbal_lock.yaml --euler-replay` (and the
#    Explore tab's 'fly and replay' for 12 s) also integrates the Euler-angle form itself
#    (eq. 2.15) with this flight's thrusts (discussion 2.6.3 f). Through the first, pure pitch
#    flip (body rates about x and z zero at the lock) it follows the flight, its pitch going
#    on past 90 deg (the same attitude written the other way: pitch 180 - beta, roll and
#    yaw + 180 deg). At the second it falls apart: T^-1(psi) (eq. 2.13) divides the yaw
#    rate by cos(pitch), the Euler rates overflow and the replay stops at t = 10.039 s,
#    saying why, while the flight flies on.
# The ground is kept (z = 0 carries the vehicle); 10 m of height leaves room for the loss.
# kick: torque 0.0996 N m for 0.01 s -> delta omega_y = 0.0996 x 0.01 / 1.66e-5 = 60 rad/s.
#
# The vehicle and controller are those of presets/crazyflie2.yaml (copied verbatim).
# Sources of the numbers:
#  [B] Bitcraze, Crazyflie 2.1 datasheet: 27 g take-off weight, 92 mm motor-to-motor
#      diagonal, 7x16 mm coreless motors with 45 mm propellers, max. recommended
#      payload 15 g.
#  [F] J. Foerster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter",
#      BSc thesis, ETH Zurich, 2015: inertia tensor and torque-to-thrust ratio.
name: "Demo: Crazyflie flip through pitch 90 deg (gimbal lock)"
version: 1
description: >
  A torque kick at 2 s pitches the hovering Crazyflie through 90 deg: roll and yaw jump by
  180 deg while the motion stays smooth; the Euler-angle controller recovers with a detour.
  At 10 s the same kick with a little yaw: the Euler-angle equations (eq. 2.15) break there.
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
  duration: 16.0             # s
  initial_state: {position: [0.0, 0.0, 10.0], yaw: 0.0}
  start: hover

scenario:
  - {t: 2.0, kick: {torque: [0.0, 0.0996, 0.0], duration: 0.01}}   # N m, body frame
  - {t: 10.0, kick: {torque: [0.0, 0.0996, 0.002], duration: 0.01}}   # the same, with a little yaw
