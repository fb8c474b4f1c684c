# DEMONSTRATION: the outer (position/attitude) loop rate drops step by step until the
# closed loop goes unstable.
#
# What the students should see: every 3-4 s the motion-capture / outer-loop rate falls,
# 100 -> 50 -> 20 -> 10 -> 5 -> 3 Hz, and 1 s after each drop a small push (kick) disturbs the
# hover. Down to 10 Hz the push is rejected as before. At 5 Hz (from 13 s) the push in x still
# dies out (x within 1 cm), but the height starts to oscillate and the swing grows: z moves by
# 4 cm in the second after 15.5 s and by 15 cm in the second after 16.5 s, where the thrust
# limits hold it. At 3 Hz (from 18 s) it grows faster and spreads to x: z swings by a metre,
# pitch by up to 110 deg, and the vehicle hits the ground at t = 22.9 s (3.6 m/s).
# Measured with `nrotor simulate presets/demo_crazyflie_rate_drop.yaml`.
#
# Why (sec. 4.3.2, zero-order hold of a discrete controller): the PID gains are a continuous
# design; a loop updated every T s holds its output, which adds about T/2 of delay. `nrotor
# analyse` on this preset at each rate (it linearises the loop exactly as it is simulated:
# same rates and holds) says stable at 100, 50, 20 and 10 Hz and unstable at 5 Hz (the z
# channel) and 3 Hz (z, x and y); the
# simulation shows the crash only once such a rate is in force
# (tests/test_shipped_scenarios.py checks both). Switch `type` to lqr: redesigned by dlqr on
# the ZOH model at each rate, the LQR stays stable down to 1 Hz (tests/test_closed_loop.py).
#
# The vehicle and controller are those of presets/crazyflie2.yaml (copied verbatim).
# Sources of the numbers:
#  [B] Bitcraze, Crazyflie 2.1 datasheet: 27 g take-off weight, 92 mm motor-to-motor
#      diagonal, 7x16 mm coreless motors with 45 mm propellers, max. recommended
#      payload 15 g.
#  [F] J. Foerster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter",
#      BSc thesis, ETH Zurich, 2015: inertia tensor and torque-to-thrust ratio.
name: "Demo: Crazyflie outer-loop rate drop"
version: 1
description: >
  The outer-loop rate drops 100 -> 50 -> 20 -> 10 -> 5 -> 3 Hz with a push after each drop;
  the PID loop goes unstable at the rate nrotor analyse predicts and crashes.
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
  z: {type: constant, value: 1.5}
  yaw: {type: constant, value: 0.0}

simulation:
  dt: 0.001                  # s, RK4 plant step
  duration: 24.0             # s
  initial_state: {position: [0.0, 0.0, 1.5], yaw: 0.0}
  start: hover

# kick: 0.02 N for 0.05 s in x, a velocity step of 0.02 x 0.05 / 0.032 = 3.1 cm/s
scenario:
  - {t: 1.0, kick: {force: [0.02, 0.0, 0.0], duration: 0.05}}
  - {t: 3.0, controller: {outer_rate_hz: 50}}
  - {t: 4.0, kick: {force: [0.02, 0.0, 0.0], duration: 0.05}}
  - {t: 6.0, controller: {outer_rate_hz: 20}}
  - {t: 7.0, kick: {force: [0.02, 0.0, 0.0], duration: 0.05}}
  - {t: 9.0, controller: {outer_rate_hz: 10}}
  - {t: 10.0, kick: {force: [0.02, 0.0, 0.0], duration: 0.05}}
  - {t: 13.0, controller: {outer_rate_hz: 5}}
  - {t: 14.0, kick: {force: [0.02, 0.0, 0.0], duration: 0.05}}
  - {t: 18.0, controller: {outer_rate_hz: 3}}
  - {t: 19.0, kick: {force: [0.02, 0.0, 0.0], duration: 0.05}}
