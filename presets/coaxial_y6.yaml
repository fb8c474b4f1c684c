# A co-axial "Y6": three arms, two counter-rotating rotors stacked on each. Six rotors at
# only three positions in the plane - the N-rotor model needs no symmetry, only M_layout of
# rank 4 (eq. 2.17): the three positions give thrust, roll and pitch, the spin pairs yaw.
#
# Representative values (not one airframe): 2 kg, arms 0.3 m at 0, -120 and +120 deg,
# 8 N per rotor, torque-to-thrust ratio 0.016 m. The lower rotor of a co-axial pair works
# in the upper one's wake and really gives ~20 % less thrust; this preset keeps both equal
# so the layout alone is studied (set the lower rotors' efficiency to 0.8 to see the loss).
# Inertia: assumed [0.04, 0.04, 0.07] kg m^2.
name: Co-axial Y6 2 kg
version: 1
vehicle:
  mass: 2.0
  inertia: [0.04, 0.04, 0.07]
  rotors:
    - {x:  0.300000, y:  0.000000, c:  0.016, thrust_max: 8.0}   # arm 1, upper
    - {x:  0.300000, y:  0.000000, c: -0.016, thrust_max: 8.0}   # arm 1, lower
    - {x: -0.150000, y: -0.259808, c:  0.016, thrust_max: 8.0}   # arm 2, upper
    - {x: -0.150000, y: -0.259808, c: -0.016, thrust_max: 8.0}   # arm 2, lower
    - {x: -0.150000, y:  0.259808, c:  0.016, thrust_max: 8.0}   # arm 3, upper
    - {x: -0.150000, y:  0.259808, c: -0.016, thrust_max: 8.0}   # arm 3, lower
controller:
  lqr:
    z: {Q: [1.0, 0.03, 1.0], R: 1.54e-05, integral: true}   # 2x the scaled R, integral weight 1: 6 % overshoot
    rate:
      roll: {Q: [1.0, 1.0e4], R: 0.0434, integral: true}
      pitch: {Q: [1.0, 1.0e4], R: 0.0434, integral: true}
      yaw: {Q: [1.0, 1.0e4], R: 0.2268, integral: true}
  limits: {max_tilt: 0.5, max_rate: 4.0, max_yaw_rate: 0.8}
reference:
  x: {type: step, initial: 0.0, final: 1.0, time: 1.0}
  z: {type: constant, value: 1.0}
  yaw: {type: step, initial: 0.0, final: 1.5708, time: 5.0}
