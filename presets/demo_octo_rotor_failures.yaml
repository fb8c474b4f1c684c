# DEMONSTRATION: an octo-rotor loses one propeller, then a second one, and flies on.
#
# What the students should see: rotor 1 fails at t = 3 s and rotor 4 at t = 8 s. Each time
# the vehicle dips and tilts (by 1.8 cm and 1.6 deg at most, PID) and returns to its hover
# point; at t = 12 s it flies a 1 m step in x on six rotors.
#
# Why (script eq. 4.1, eq. 2.17, discussion 2.6.2 b iii): hover needs thrusts strictly
# inside the rotor limits with M_layout f = [m g, 0, 0, 0] on the rotors that are left.
#  - With the alternating spins - + - + - + - + an octo keeps a 4.43 N trim margin after ANY
#    single failure (`nrotor layout presets/octo_x.yaml`: every single-failure case hovers).
#  - Two failures depend on which pair: rotors 1 and 4 leave a 3.62 N margin (this scenario);
#    1 and 2 (neighbours) only 0.17 N, 1 and 5 (opposite) 0.29 N, and 1 and 3 (same spin, two
#    apart) no trim at all: tau_x, tau_y and tau_z can no longer be balanced at hover.
#    Try it: fail rotor 3 instead of 4 at t = 8 s and delete the second FDI event (a
#    controller model that cannot hover is refused): it hits the ground at t = 9.2 s.
#
# Fault detection and isolation: 0.15 s after each failure the controller is told (its model
# of that rotor gets efficiency 0), so the allocation uses only the healthy rotors and the
# feed-forward is their trim (eq. 4.1, sec. 4.3.1); survival does not rest on integrators.
#
# The vehicle numbers are those of presets/octo_x.yaml (representative heavy-lift values,
# not one specific airframe):
#  - arm 0.5 m, rotor 1 at -22.5 deg, numbered clockwise seen from above,
#  - 15-inch propellers giving up to 15 N each (about 2x hover thrust in total),
#  - torque-to-thrust ratio 0.02 m, typical of such propellers,
#  - inertia: eight 150 g motors at 0.5 m (0.15 kg m^2 about x and y, 0.30 about z)
#    plus a 3 kg central body, taken as [0.2, 0.2, 0.36] kg m^2.
name: "Demo: octo, two propeller failures"
version: 1
description: >
  Rotor 1 of an octo-x fails at 3 s and rotor 4 at 8 s; the controller learns of each
  0.15 s later (FDI) and the vehicle hovers on, then flies a 1 m x step at 12 s on six rotors.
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

# Control: as presets/octo_x.yaml (PID gains in acceleration units, LQR weights of z and the
# rate loops scaled to this vehicle). Switch `type` to lqr to see the same survival.
controller:
  type: pid
  inner_rate_hz: 500
  outer_rate_hz: 100
  lqr:
    z: {Q: [1.0, 0.03, 3.0], R: 8.533e-07, integral: true}   # 0.03 (0.032 kg / m)^2
    rate:
      roll: {Q: [1.0, 1.0e4], R: 0.001736, integral: true}    # 1 / (120 J_ii)^2
      pitch: {Q: [1.0, 1.0e4], R: 0.001736, integral: true}
      yaw: {Q: [1.0, 1.0e4], R: 0.00857, integral: true}      # 1 / (30 J_zz)^2: yaw torque is scarce
  limits: {max_tilt: 0.5, max_rate: 4.0, max_yaw_rate: 0.8}

reference:
  x: {type: step, initial: 0.0, final: 1.0, time: 12.0}
  y: {type: constant, value: 0.0}
  z: {type: constant, value: 1.5}
  yaw: {type: constant, value: 0.0}

simulation:
  duration: 20.0
  initial_state: {position: [0.0, 0.0, 1.5], yaw: 0.0}

scenario:
  - {t: 3.0, fail_rotor: 1}
  - {t: 3.15, controller: {model: {efficiency: [0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]}}}   # FDI
  - {t: 8.0, fail_rotor: 4}
  - {t: 8.15, controller: {model: {efficiency: [0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0]}}}   # FDI
