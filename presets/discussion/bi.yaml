# TWO rotors side by side (discussion 2.6.1 b: what is the minimum number of rotors to
# sustain stable flight?). It cannot fly in this lab: `nrotor layout
# presets/discussion/bi.yaml` shows why.
#
# A 0.5 kg bicopter: two 10-inch propellers on the body y axis at +-0.15 m, spinning in
# opposite directions (c = -+0.01 m), up to 6 N each (representative values).
#
# What it can and cannot do: M_layout (eq. 2.17) = [[1, 1], [-0.15, 0.15], [0, 0],
# [-0.01, 0.01]]: rank 2 of 4.
#  - it CAN hover: equal thrusts of m g / 2 = 2.45 N cancel both torques (eq. 4.1 has a
#    solution, `nrotor trim` finds it);
#  - no pitch torque tau_y for any thrusts (both rotors sit on the y axis): a pitch
#    disturbance is never corrected, so it cannot hold or change its pitch, nor fly along x;
#  - its yaw torque is tied to its roll torque (tau_z = (0.01 / 0.15) tau_x): it cannot
#    roll without yawing.
# (Real bicopters tilt both rotors with servos: the thrust directions become inputs,
# discussion 2.6.4 d and the "Voliro" remark of sec. 2.4.1.)
name: "Not flyable: two rotors"
version: 1
vehicle:
  mass: 0.5
  inertia: [0.0030, 0.0015, 0.0040]
  rotors:
    - {x: 0.0, y: -0.15, c: -0.01, thrust_max: 6.0}
    - {x: 0.0, y:  0.15, c:  0.01, thrust_max: 6.0}
