# The "smiley face" octo-rotor of the script's Figure 2.8 (discussion point 2.6.2 b): a
# TEACHING preset. It hovers, but `nrotor layout presets/smiley_octo.yaml` shows its flaws.
#
# Fixed by the figure: total mass 0.9 kg, rotor 1 at x = 0.2 m, handedness + - + + - - - +,
# thrust 0..1 N for rotors 1-7 and 0..10 N for rotor 8. The open positions a, b, c, d are
# chosen here (nrotor_core.layouts.smiley_octo): eyes at y = a = 0.15 m, x = 0.2 and
# b = -0.2 m; a mouth of rotors 3-7 on an arc of radius 0.25 m from 210 to 330 deg; the big
# rotor 8 as the nose at (0, 0.05) m. |c| = 0.015 m for rotors 1-7 and a third of it for the
# larger propeller of rotor 8 (with the same c no thrusts balance the yaw torque at 0.9 kg).
# Inertia: assumed for 0.9 kg spread over a 0.5 m face, [0.02, 0.02, 0.035] kg m^2.
#
# What to look for (discussion 2.6.2 b): (i) the trim margin is small (~0.23 N) and rotor 8
# carries most of the weight; (ii) yaw authority is lopsided; (iii) losing rotor 2 or rotor 8
# makes hover impossible.
name: Smiley-face octo (Figure 2.8)
version: 1
vehicle:
  mass: 0.9
  inertia: [0.02, 0.02, 0.035]
  rotors:
    - {x:  0.2000, y:  0.1500, c:  0.0150, thrust_max: 1}   # rotor 1
    - {x: -0.2000, y:  0.1500, c: -0.0150, thrust_max: 1}   # rotor 2
    - {x: -0.2165, y: -0.1250, c:  0.0150, thrust_max: 1}   # rotor 3
    - {x: -0.1250, y: -0.2165, c:  0.0150, thrust_max: 1}   # rotor 4
    - {x: -0.0000, y: -0.2500, c: -0.0150, thrust_max: 1}   # rotor 5
    - {x:  0.1250, y: -0.2165, c: -0.0150, thrust_max: 1}   # rotor 6
    - {x:  0.2165, y: -0.1250, c: -0.0150, thrust_max: 1}   # rotor 7
    - {x:  0.0000, y:  0.0500, c:  0.0050, thrust_max: 10}   # rotor 8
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
