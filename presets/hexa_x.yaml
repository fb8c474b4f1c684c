# A 2 kg hexa-rotor in x configuration (rotor 1 at -30 deg, clockwise).
#
# Representative values for a 550 mm class hexa, not one specific airframe:
#  - arm 0.275 m (550 mm motor-to-motor diameter),
#  - 12-inch propellers giving up to 9 N each (54 N in total, about 2.75x the 19.6 N hover thrust),
#  - torque-to-thrust ratio 0.016 m, typical of such propellers,
#  - inertia of six 60 g motors on the arms plus a 1.1 kg central body
#    (6 x 0.06 x 0.275^2 / 2 ~ 0.0136 about x and y, plus the body),
#    taken as [0.045, 0.045, 0.085] kg m^2.
# Spins alternate (- + - + - +): `nrotor layout` shows that this standard
# arrangement can hover on five rotors only with a rotor at a limit.
name: Hexa-x 2 kg
version: 1
vehicle:
  mass: 2.0
  inertia: [0.045, 0.045, 0.085]
  rotors:
    - {x:  0.238157, y: -0.1375, c: -0.016, thrust_max: 9.0}
    - {x:  0.0,      y: -0.275,  c:  0.016, thrust_max: 9.0}
    - {x: -0.238157, y: -0.1375, c: -0.016, thrust_max: 9.0}
    - {x: -0.238157, y:  0.1375, c:  0.016, thrust_max: 9.0}
    - {x:  0.0,      y:  0.275,  c: -0.016, thrust_max: 9.0}
    - {x:  0.238157, y:  0.1375, c:  0.016, thrust_max: 9.0}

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
  pid:
    position:
      # m/s^2 per m (per m s for ki): the Crazyflie's z gains with ki 24 -> 16; with 2.7x hover
      # thrust the integral winds up unsaturated and overshot 7.8 % (now 6.7 %)
      z: {kp: 64.0, ki: 16.0, kd: 12.0}
  lqr:
    # x, y, yaw are kinematic channels (inputs are body rates) and keep the Crazyflie's
    # weights; z and the rate loops are scaled so the closed-loop poles stay where they are:
    # z R = 0.03 (0.032 kg / m)^2, rate R = 1 / (120 J_ii)^2.
    # z: 2x the scaled R and a third of the Crazyflie's integral weight: 6 % overshoot
    # (Q [1, 0.03, 3] overshot 9.6 %: this vehicle's thrust reserve leaves the integral unchecked)
    z: {Q: [1.0, 0.03, 1.0], R: 1.54e-05, integral: true}
    rate:
      roll: {Q: [1.0, 1.0e4], R: 0.03429, integral: true}
      pitch: {Q: [1.0, 1.0e4], R: 0.03429, integral: true}
      yaw: {Q: [1.0, 1.0e4], R: 0.009612, integral: true}
  # yaw torque (tau_i = c_i f_i) is weak on large vehicles: a gentler yaw rate keeps it unsaturated
  limits: {max_tilt: 0.5, max_rate: 4.0, max_yaw_rate: 0.8}
