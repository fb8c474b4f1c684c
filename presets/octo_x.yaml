# A 6 kg octo-rotor in x configuration, 1 m motor-to-motor (rotor 1 at -22.5 deg, clockwise).
#
# Representative values for a heavy-lift octo, not one specific airframe:
#  - arm 0.5 m,
#  - 15-inch propellers giving up to 15 N each (about 2x hover thrust in total),
#  - torque-to-thrust ratio 0.02 m, typical of such propellers,
#  - inertia: eight 150 g motors at 0.5 m (0.15 kg m^2 about x and y, 0.30 about z)
#    plus a 3 kg central body, taken as [0.2, 0.2, 0.36] kg m^2.
name: Octo-x 6 kg
version: 1
vehicle:
  mass: 6.0
  inertia: [0.2, 0.2, 0.36]
  rotors:
    - {x:  0.461940, y: -0.191342, c: -0.020, thrust_max: 15.0}
    - {x:  0.191342, y: -0.461940, c:  0.020, thrust_max: 15.0}
    - {x: -0.191342, y: -0.461940, c: -0.020, thrust_max: 15.0}
    - {x: -0.461940, y: -0.191342, c:  0.020, thrust_max: 15.0}
    - {x: -0.461940, y:  0.191342, c: -0.020, thrust_max: 15.0}
    - {x: -0.191342, y:  0.461940, c:  0.020, thrust_max: 15.0}
    - {x:  0.191342, y:  0.461940, c: -0.020, thrust_max: 15.0}
    - {x:  0.461940, y:  0.191342, c:  0.020, thrust_max: 15.0}

# Control: the PID gains are in acceleration units (see crazyflie2.yaml) and carry over;
# the LQR weights of z and the rate loops are scaled to the vehicle below.
reference:
  x: {type: step, initial: 0.0, final: 1.0, time: 1.0}
  z: {type: constant, value: 1.0}
  yaw: {type: step, initial: 0.0, final: 1.5708, time: 5.0}

controller:
  type: pid
  inner_rate_hz: 500
  outer_rate_hz: 100
  lqr:
    # x, y, yaw are kinematic channels (inputs are body rates) and keep the Crazyflie's
    # weights; z and the rate loops are scaled so the closed-loop poles stay where they are:
    # z R = 0.03 (0.032 kg / m)^2, rate R = 1 / (120 J_ii)^2.
    z: {Q: [1.0, 0.03, 3.0], R: 8.533e-07, integral: true}
    rate:
      roll: {Q: [1.0, 1.0e4], R: 0.001736, integral: true}
      pitch: {Q: [1.0, 1.0e4], R: 0.001736, integral: true}
      yaw: {Q: [1.0, 1.0e4], R: 0.00857, integral: true}   # 1 / (30 J_zz)^2: yaw torque is scarce
  # yaw torque (tau_i = c_i f_i) is weak on large vehicles: a gentler yaw rate keeps it unsaturated
  limits: {max_tilt: 0.5, max_rate: 4.0, max_yaw_rate: 0.8}
