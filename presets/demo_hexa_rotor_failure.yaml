# DEMONSTRATION: a hexa-rotor loses a propeller in hover and flies on with five.
#
# What the students should see: at t = 3 s rotor 1 (front right) stops producing thrust.
# The vehicle dips and tilts (by 2.5 cm and 1.7 deg at most, PID), then holds its hover
# point, and at t = 6 s it still flies a 1 m step in x on five rotors.
#
# Why it survives (script sec. 2.5, eq. 2.17, discussion 2.6.2 b iii, sec. 4.1):
#  - Hover on the remaining rotors needs thrusts f >= 0 with M_layout f = [m g, 0, 0, 0]
#    (eq. 4.1) strictly inside the rotor limits, so that every axis keeps torque authority.
#  - The standard hexa (presets/hexa_x.yaml) alternates the spins, - + - + - +. With one
#    rotor out, eq. 4.1 can only be met with the opposite rotor at zero thrust: trim margin 0
#    (`nrotor layout presets/hexa_x.yaml`), nothing left to control with.
#  - This vehicle is the same airframe with the spins arranged "PPNNPN" (here - - + + - +):
#    the fault-tolerant arrangement studied by Schneider et al., "Fault-tolerant control
#    allocation for multirotor helicopters using parametric programming", IMAV 2012.
#    `nrotor layout presets/demo_hexa_rotor_failure.yaml` shows that it keeps hovering with a
#    positive margin after the failure of rotor 1, 2, 3 or 4 (2.45 N margin for rotor 1;
#    1.96 N for rotors 2 and 3) but not of rotor 5 or 6 (tau_x / tau_z cannot be balanced).
#    The price: a smaller yaw-torque range and unequal trim thrusts when healthy.
#
# Fault detection and isolation (FDI): 0.15 s after the failure (t = 3.15 s) the controller
# is told (second event: its model of rotor 1 gets efficiency 0). From then on the allocation
# uses only the five healthy rotors (sec. 4.3, "thrust conversion") and the feed-forward is
# the five-rotor trim of eq. 4.1, so the survival does not rest on the integrators. Measured
# (PID): the position stays within 2.5 cm of the reference. Without the FDI event the
# integrators still rescue this arrangement (6 cm). The standard - + - + - + hexa with the
# same two events crashes (PID) or drifts away by metres (LQR): tests/test_shipped_scenarios.py.
#
# The vehicle numbers are those of presets/hexa_x.yaml (representative 550-class values,
# not one specific airframe):
#  - arm 0.275 m (550 mm motor-to-motor diameter),
#  - 12-inch propellers giving up to 9 N each (6 x 9 N = 54 N, 2.75x the 19.6 N weight),
#  - torque-to-thrust ratio 0.016 m, typical of such propellers,
#  - inertia of six 60 g motors on the arms plus a 1.1 kg central body
#    (6 x 0.06 x 0.275^2 / 2 ~ 0.0136 about x and y, plus the body),
#    taken as [0.045, 0.045, 0.085] kg m^2.
name: "Demo: hexa PPNNPN, propeller failure"
version: 1
description: >
  Rotor 1 of a PPNNPN hexa fails at 3 s; the controller learns of it at 3.15 s (FDI) and
  the vehicle hovers on, then flies a 1 m x step at 6 s on five rotors.
vehicle:
  mass: 2.0
  inertia: [0.045, 0.045, 0.085]
  # rotor 1 at -30 deg, numbered clockwise seen from above; spins - - + + - + (PPNNPN)
  rotors:
    - {x:  0.238157, y: -0.1375, c: -0.016, thrust_max: 9.0}
    - {x:  0.0,      y: -0.275,  c: -0.016, thrust_max: 9.0}
    - {x: -0.238157, y: -0.1375, c:  0.016, thrust_max: 9.0}
    - {x: -0.238157, y:  0.1375, c:  0.016, thrust_max: 9.0}
    - {x:  0.0,      y:  0.275,  c: -0.016, thrust_max: 9.0}
    - {x:  0.238157, y:  0.1375, c:  0.016, thrust_max: 9.0}

# Control: as presets/hexa_x.yaml (PID gains in acceleration units, LQR weights of z and the
# rate loops scaled to this vehicle). Switch `type` to lqr to see the same survival.
controller:
  type: pid
  inner_rate_hz: 500
  outer_rate_hz: 100
  pid:
    position:
      z: {kp: 64.0, ki: 16.0, kd: 12.0}   # as hexa_x.yaml
  lqr:
    z: {Q: [1.0, 0.03, 1.0], R: 1.54e-05, integral: true}   # as hexa_x.yaml
    rate:
      roll: {Q: [1.0, 1.0e4], R: 0.03429, integral: true}    # 1 / (120 J_ii)^2
      pitch: {Q: [1.0, 1.0e4], R: 0.03429, integral: true}
      # with these spins the allocation gives only +-0.183 N m of yaw torque at hover: a 90 deg
      # yaw step saturates it, and the rate loop's anti-windup (torque request limited to that
      # authority, integrator frozen meanwhile) keeps the strong rate integral from winding up
      yaw: {Q: [1.0, 1.0e4], R: 0.009612, integral: true}
  limits: {max_tilt: 0.5, max_rate: 4.0, max_yaw_rate: 0.8}

reference:
  x: {type: step, initial: 0.0, final: 1.0, time: 6.0}
  y: {type: constant, value: 0.0}
  z: {type: constant, value: 1.5}
  yaw: {type: constant, value: 0.0}

simulation:
  duration: 15.0
  initial_state: {position: [0.0, 0.0, 1.5], yaw: 0.0}

scenario:
  - {t: 3.0, fail_rotor: 1}                                                  # the propeller is lost
  - {t: 3.15, controller: {model: {efficiency: [0.0, 1.0, 1.0, 1.0, 1.0, 1.0]}}}   # FDI: the controller knows
