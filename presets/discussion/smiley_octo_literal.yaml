# The "smiley face" octo of Figure 2.8 with its table read LITERALLY (issue 14, discussion
# 2.6.2 b): the table gives rotors 3-8 the same letters (c, d), so read word for word all six
# sit at one point. presets/smiley_octo.yaml reads the letters as "a position each" instead.
#
# What it implies (`nrotor layout presets/discussion/smiley_octo_literal.yaml`):
#  - six propellers at one point is a stack, not a layout: their discs would overlap;
#  - rotors 3-8 act on roll and pitch as one rotor: the columns 3-8 of M_layout (eq. 2.17)
#    have the same tau_x = y and tau_y = -x entries, only tau_z = c_i tells them apart. Roll
#    and pitch come from three points (the two eyes and the stack), yet the rank is still 4;
#  - hover (eq. 4.1) balances the torques only if the stack sits within a few centimetres of
#    the centre of mass: the eyes (y = a = 0.15 m, at most 1 N each) carry at most 2 N of the
#    8.83 N weight, so the stack carries at least 6.8 N and its torque 6.8 N x |d| must be met
#    by the eyes' 2 N x 0.15 m = 0.3 N m: the stack must sit on the far side from the eyes,
#    at most 0.3 / 6.83 = 0.044 m from the centre (-0.044 m <= d < 0). Here (c, d) =
#    (0, -0.02) m: it hovers (margin ~0.26 N); with the stack where the figure draws the mouth
#    (d = -0.25 m) no thrusts balance (`nrotor trim` refuses it);
#  - losing rotor 1, 2 or 8 makes hover impossible (the single-failure table).
name: "Smiley-face octo, the table read literally (Figure 2.8)"
version: 1
vehicle:
  mass: 0.9
  inertia: [0.02, 0.02, 0.035]
  rotors:
    - {x:  0.2000, y:  0.1500, c:  0.0150, thrust_max: 1}   # rotor 1
    - {x: -0.2000, y:  0.1500, c: -0.0150, thrust_max: 1}   # rotor 2
    - {x:  0.0000, y: -0.0200, c:  0.0150, thrust_max: 1}   # rotor 3: at (c, d)
    - {x:  0.0000, y: -0.0200, c:  0.0150, thrust_max: 1}   # rotor 4: at (c, d)
    - {x:  0.0000, y: -0.0200, c: -0.0150, thrust_max: 1}   # rotor 5: at (c, d)
    - {x:  0.0000, y: -0.0200, c: -0.0150, thrust_max: 1}   # rotor 6: at (c, d)
    - {x:  0.0000, y: -0.0200, c: -0.0150, thrust_max: 1}   # rotor 7: at (c, d)
    - {x:  0.0000, y: -0.0200, c:  0.0050, thrust_max: 10}   # rotor 8: at (c, d)
controller:
  lqr:
    z: {Q: [1.0, 0.03, 3.0], R: 3.79e-05, integral: true}   # 0.03 (0.032 kg / m)^2
    rate:
      roll: {Q: [1.0, 1.0e4], R: 0.1736, integral: true}     # 1 / (120 J_ii)^2
      pitch: {Q: [1.0, 1.0e4], R: 0.1736, integral: true}
      yaw: {Q: [1.0, 1.0e4], R: 0.907, integral: true}      # yaw torque is scarce
  limits: {max_tilt: 0.3, max_rate: 3.0, max_yaw_rate: 0.5}
reference:
  x: {type: step, initial: 0.0, final: 1.0, time: 1.0}
  z: {type: constant, value: 1.0}
