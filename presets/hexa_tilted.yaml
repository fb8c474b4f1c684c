# A 2.5 kg fully actuated hexa-rotor: each rotor tilted 30 deg about its own arm,
# alternately one way and the other (discussion 2.6.4 d: "is it possible to relax the
# assumption that all the propeller thrust vectors are aligned?").
#
# Representative values for a 600 mm class hexa of this kind (the fixed-tilt designs of
# the fully actuated multirotor literature tilt 20-35 deg), not one specific airframe:
#  - arm 0.3 m, rotor 1 at -30 deg and then clockwise (as hexa_x.yaml), spins alternating
#    (- + - + - +), torque-to-thrust ratio 0.016 m (as hexa_x.yaml),
#  - 13-inch propellers giving up to 12 N each,
#  - inertia of six 80 g motors on 0.3 m arms (6 x 0.08 x 0.3^2 / 2 ~ 0.022 about x and y,
#    twice that about z) plus a 1.5 kg central body: [0.05, 0.05, 0.09] kg m^2.
#
# Thrust directions (`direction:` a unit vector in the body frame, normalised on loading):
# rotor i sits at the arm angle theta_i; its axis leans by 30 deg along the tangent
# t_i = (-sin theta_i, cos theta_i, 0), d_i = cos(30) z + s_i sin(30) t_i, with s_i = -1, +1,
# -1, ... the sign of its spin (c_i): the moment of each thrust about z, r_i x f_i d_i, then
# adds to its drag torque c_i f_i d_i (0.15 m of yaw lever per newton against c = 0.016 m).
#
# What it can do that hexa_x cannot (`nrotor layout presets/hexa_tilted.yaml`):
#  - M_wrench (6 x 6: force x, y, z and torque x, y, z) has rank 6: every force and torque
#    can be set on its own, so it can hover in place at a tilted attitude
#    (presets/demo_hexa_tilted_hover.yaml holds 10 deg of roll at zero velocity);
#  - the price: cos(30 deg) = 0.87 of each thrust points up, so hovering takes 15 % more
#    thrust (4.72 N per rotor where an untilted hexa needs 4.09 N), and the sideways force
#    it can make at hover is only 0.29 m g (the rotors' thrust cannot drop below 0).
# A controller whose model has rank 6 flies in the full-wrench mode: the position loops ask
# for a force (no tilting to move), the attitude loop holds the attitude the vehicle starts
# in (nrotor_core/kernels/control.py, MODE_WRENCH).
name: Fully actuated hexa (tilted rotors) 2.5 kg
version: 1
vehicle:
  mass: 2.5
  inertia: [0.05, 0.05, 0.09]
  rotors:
    - {x:  0.259808, y: -0.150000, c: -0.016, thrust_max: 12.0, direction: [-0.250000, -0.433013, 0.866025]}
    - {x:  0.000000, y: -0.300000, c:  0.016, thrust_max: 12.0, direction: [ 0.500000,  0.000000, 0.866025]}
    - {x: -0.259808, y: -0.150000, c: -0.016, thrust_max: 12.0, direction: [-0.250000,  0.433013, 0.866025]}
    - {x: -0.259808, y:  0.150000, c:  0.016, thrust_max: 12.0, direction: [-0.250000, -0.433013, 0.866025]}
    - {x:  0.000000, y:  0.300000, c: -0.016, thrust_max: 12.0, direction: [ 0.500000,  0.000000, 0.866025]}
    - {x:  0.259808, y:  0.150000, c:  0.016, thrust_max: 12.0, direction: [-0.250000,  0.433013, 0.866025]}

reference:
  x: {type: step, initial: 0.0, final: 1.0, time: 1.0}
  z: {type: constant, value: 1.0}
  yaw: {type: step, initial: 0.0, final: 1.5708, time: 5.0}

# Control: the PID gains are in acceleration units and carry over (in the full-wrench mode
# the position gains give the force directly: m/s^2 per m of error, times m). LQR: z and the
# rate loops scaled to the vehicle as in hexa_x.yaml (z R = 2 x 0.03 (0.032 kg / m)^2, rate
# R = 1 / (120 J_ii)^2). In the full-wrench mode x and y are p'' = a with the sideways
# acceleration a as input: Q [p, v, (angle: unused)], R on a in (m/s^2)^2; R = 0.01 asks
# 10 m/s^2 per m, and 1 m/s of velocity is braked before the sideways force (0.29 m g) runs
# out: 1 m steps without overshoot (z's design, 320 N per m, overshot 31 % against that limit).
controller:
  type: pid
  inner_rate_hz: 500
  outer_rate_hz: 100
  pid:
    position:
      z: {kp: 64.0, ki: 16.0, kd: 12.0}
  lqr:
    x: {Q: [1.0, 0.3, 0.1], R: 0.01}
    y: {Q: [1.0, 0.3, 0.1], R: 0.01}
    z: {Q: [1.0, 0.03, 1.0], R: 9.83e-06, integral: true}
    rate:
      roll: {Q: [1.0, 1.0e4], R: 0.02778, integral: true}
      pitch: {Q: [1.0, 1.0e4], R: 0.02778, integral: true}
      yaw: {Q: [1.0, 1.0e4], R: 0.008573, integral: true}
  limits: {max_tilt: 0.5, max_rate: 4.0, max_yaw_rate: 0.8}
