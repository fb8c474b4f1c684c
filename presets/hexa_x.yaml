# A 2 kg hexa-rotor in x configuration (rotor 1 at -30 deg, clockwise).
#
# Representative values for a 550 mm class hexa, not one specific airframe:
#  - arm 0.275 m (550 mm motor-to-motor diameter),
#  - 12-inch propellers giving up to 9 N each (about 1.9x hover thrust in total),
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
