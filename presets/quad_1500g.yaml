# A generic 1.5 kg quad-rotor in x configuration.
#
# Source of the numbers:
#  [I] PX4 SITL Gazebo model "iris" (3DR Iris): mass 1.5 kg, inertia
#      ixx = iyy = 0.029125, izz = 0.055225 kg m^2, rotors at x = +-0.13 m,
#      y = +-0.22 m (rear pair +-0.20 m, taken symmetric here), motor constant
#      5.84e-6 N s^2 and max. 1100 rad/s -> 7.07 N per rotor, moment constant 0.06 m.
name: Generic quad 1.5 kg (x)
version: 1
description: >
  A 1.5 kg camera-class quad after the PX4 Iris model. Rotor 1 is front-right,
  numbered clockwise seen from above.
vehicle:
  mass: 1.5
  inertia: [0.029125, 0.029125, 0.055225]
  rotors:
    - {x:  0.13, y: -0.22, c: -0.06, thrust_max: 7.0}
    - {x: -0.13, y: -0.22, c:  0.06, thrust_max: 7.0}
    - {x: -0.13, y:  0.22, c: -0.06, thrust_max: 7.0}
    - {x:  0.13, y:  0.22, c:  0.06, thrust_max: 7.0}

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
    z: {Q: [1.0, 0.03, 3.0], R: 1.365e-05, integral: true}
    rate:
      roll: {Q: [1.0, 1.0e4], R: 0.08187, integral: true}
      pitch: {Q: [1.0, 1.0e4], R: 0.08187, integral: true}
      yaw: {Q: [1.0, 1.0e4], R: 0.02277, integral: true}
  # yaw torque (tau_i = c_i f_i) is weak on large vehicles: a gentler yaw rate keeps it unsaturated
  limits: {max_tilt: 0.5, max_rate: 4.0, max_yaw_rate: 0.8}
