# THREE rotors in a Y (discussion 2.6.1 b: what is the minimum number of rotors to sustain
# stable flight?). It cannot fly in this lab: `nrotor layout presets/discussion/tri.yaml`
# shows why.
#
# A 0.8 kg tricopter: two front rotors at +-60 deg from the nose and a tail rotor behind,
# all on 0.2 m arms and fixed (no tail servo), spins + - + (c = 0.012 m), up to 8 N each
# (representative values).
#
# What it cannot do: M_layout (eq. 2.17) is 4 x 3, so its rank is at most 3 of 4: three
# thrusts cannot set four actuators independently. Here:
#  - roll, pitch and the total thrust are set by the three thrusts alone, which leaves the
#    yaw torque no freedom: tau_z is whatever those thrusts give;
#  - at hover the thrusts must be equal (m g / 3 = 2.62 N, for zero roll and pitch torque),
#    and then tau_z = (+1 - 1 + 1) c m g / 3 = 0.031 N m is not zero: eq. 4.1 has no
#    solution, it cannot even hover (`nrotor trim` refuses it).
# (Real tricopters tilt the tail rotor with a servo: its direction is the fourth input,
# discussion 2.6.4 d.)
name: "Not flyable: three rotors"
version: 1
vehicle:
  mass: 0.8
  inertia: [0.008, 0.008, 0.014]
  rotors:
    - {x:  0.1,   y: -0.173205, c:  0.012, thrust_max: 8.0}
    - {x: -0.2,   y:  0.0,      c: -0.012, thrust_max: 8.0}
    - {x:  0.1,   y:  0.173205, c:  0.012, thrust_max: 8.0}
