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
