# ONE rotor (discussion 2.6.1 b: what is the minimum number of rotors to sustain stable
# flight?). It cannot fly in this lab: `nrotor layout presets/discussion/mono.yaml` shows why.
#
# A 0.3 kg body under one 10-inch propeller on its centre of gravity, up to 6 N of thrust,
# torque-to-thrust ratio 0.01 m (representative values, not a real airframe).
#
# What it cannot do: M_layout (eq. 2.17) is the single column [1, 0, 0, c]: rank 1 of 4.
#  - no roll torque tau_x and no pitch torque tau_y for any thrust (the rotor sits on both
#    axes): it cannot tilt itself, so it cannot move sideways or resist a tilt;
#  - its yaw torque is tied to its thrust, tau_z = c f_total: holding its weight
#    (f_total = m g = 2.94 N) spins it up at c m g / J_z = 19.6 rad/s^2, so there is no
#    hover at all (eq. 4.1 has no solution: `nrotor trim` refuses it).
# (Real single-rotor craft add what is missing: a tail rotor or swash plate, or they let
# the body spin on purpose, the "monocopter".)
name: "Not flyable: one rotor"
version: 1
vehicle:
  mass: 0.3
  inertia: [0.0010, 0.0010, 0.0015]
  rotors:
    - {x: 0.0, y: 0.0, c: 0.01, thrust_max: 6.0}
