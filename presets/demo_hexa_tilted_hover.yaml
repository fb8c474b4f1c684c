# DEMONSTRATION: hovering in place at 10 deg of roll, which no vehicle with parallel rotors
# can do (discussion 2.6.4 d, sec. 2.1 ii relaxed; script sec. 2.4.1 on vehicles that can
# point their thrust).
#
# The vehicle and controller are those of presets/hexa_tilted.yaml (copied verbatim): six
# rotors tilted 30 deg about their arms, alternately, so M_wrench (force x, y, z and torque
# x, y, z, 6 x 6) has rank 6 and the controller flies in the full-wrench mode.
#
# What the students should see (`nrotor simulate presets/demo_hexa_tilted_hover.yaml`):
# released at rest, rolled 10 deg, it stays there: roll 10.00 deg, position and velocity
# still, until the first event at 5 s. The thrust along z^(B) is m g cos(10 deg); the rest
# of the weight, m g sin(10 deg) = 4.26 N, is carried by a sideways force f_y in the body
# frame that the tilted rotors make with unequal thrusts (`nrotor simulate ... --out run.csv`
# shows them). A vehicle whose thrusts are parallel (hexa_x.yaml, any quad) has f_y = 0
# for every thrust combination (M_layout's rank 4 of 6, `nrotor layout`): started rolled,
# it must level out or accelerate sideways at g tan(10 deg) = 1.73 m/s^2.
# The timeline (measured with the PID controller of this file, dt = 1 ms):
#   t = 5 s  a push (force and torque for 50 ms): roll moves by at most 0.81 deg, the
#            position by 4.1 cm; by t = 6.05 s it is back within 0.05 deg and 1 cm of
#            the same roll at the same place (6.18 s with the LQR controller);
#   t = 9 s  the x reference steps to 0.5 m: the vehicle moves 0.5 m sideways while the
#            roll stays within 0.002 deg of 10 deg and the pitch within 0.002 deg of 0
#            (attitude and position are independent here); x is within 2 % of 0.5 m
#            from t = 11.5 s (overshoot 1.7 cm).
# Measured and checked in tests/test_tilted_rotors.py and tests/test_shipped_scenarios.py.
name: "Demo: fully actuated hexa hovering at 10 deg of roll"
version: 1
description: >
  The tilted-rotor hexa (presets/hexa_tilted.yaml) released at rest rolled 10 deg: it holds
  that roll at zero velocity, its tilted rotors carrying the sideways part of the weight; a
  push at 5 s and a 0.5 m sideways step at 9 s leave the roll where it is.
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
  x: {type: constant, value: 0.0}
  y: {type: constant, value: 0.0}
  z: {type: constant, value: 1.0}
  yaw: {type: constant, value: 0.0}

simulation:
  dt: 0.001
  duration: 15.0
  # rolled 10 deg (0.174533 rad) at rest: the attitude the full-wrench mode holds
  initial_state: {position: [0.0, 0.0, 1.0], attitude: [0.174533, 0.0, 0.0]}
  start: hover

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

# a push (the impulse of the force, inertial frame, and torque, body frame, held 50 ms), then a
# sideways step: neither moves the held roll for long
scenario:
  - {t: 5.0, kick: {force: [10.0, -15.0, 5.0], torque: [1.5, -1.0, 0.5], duration: 0.05}}
  - {t: 9.0, reference: {x: {type: constant, value: 0.5}}}
