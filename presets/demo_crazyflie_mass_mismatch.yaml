# DEMONSTRATION: the controller's model of the mass is wrong, and only integral action
# removes the resulting height error.
#
# What the students should see: the preset starts with the controller's model equal to the
# true 32 g vehicle and NO integral action on z (controller.pid.position.z.ki = 0). At t = 2 s
# the controller is told the bare 27 g of the datasheet [B] (the 5 g of markers forgotten):
# its feed-forward m_model g (eq. 4.9) is now 0.049 N short of the true weight and the
# vehicle settles LOWER by a constant offset. At t = 8 s the z integrator is switched on
# (ki = 24, as in crazyflie2.yaml) and the offset dies away: 2.84 cm at t = 8 s, 1.4 cm at
# 10 s, 2.7 mm at the end (14 s), measured with `nrotor simulate`.
#
# The offset, from the outer loop of nrotor_core/kernels/control.py (PID, gains in
# acceleration units): a_z = kp_z e_z - kd_z v_z (+ I), f_total = m_model (g + a_z) / (cos roll
# cos pitch). In a level steady hover f_total = m_true g, so
#     e_z = (m_true / m_model - 1) g / kp_z = (32/27 - 1) 9.81 / 64 = 2.84 cm below the reference.
# (The LQR z channel has its own integral state; with integral: false its offset is
# (m_true - m_model) g / K_p with K_p its position gain in N/m.)
#
# The vehicle and controller are those of presets/crazyflie2.yaml (copied verbatim).
# Sources of the numbers:
#  [B] Bitcraze, Crazyflie 2.1 datasheet: 27 g take-off weight, 92 mm motor-to-motor
#      diagonal, 7x16 mm coreless motors with 45 mm propellers, max. recommended
#      payload 15 g.
#  [F] J. Foerster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter",
#      BSc thesis, ETH Zurich, 2015: inertia tensor and torque-to-thrust ratio.
name: "Demo: Crazyflie mass mismatch, integral action"
version: 1
description: >
  The controller is told 27 g instead of the true 32 g at 2 s with no z integral: the
  vehicle hovers 2.8 cm low; switching the integrator on at 8 s removes the offset.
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
      z: {kp: 64.0, ki: 0.0, kd: 12.0}     # no integral action until the event at t = 8 s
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
  z: {type: constant, value: 1.0}
  yaw: {type: constant, value: 0.0}

simulation:
  dt: 0.001                  # s, RK4 plant step
  duration: 14.0             # s
  initial_state: {position: [0.0, 0.0, 1.0], yaw: 0.0}
  start: hover

scenario:
  - {t: 2.0, controller: {model: {mass: 0.027}}}                  # kg: the bare datasheet mass [B]
  - {t: 8.0, controller: {pid: {position: {z: {ki: 24.0}}}}}     # integral action on
