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
