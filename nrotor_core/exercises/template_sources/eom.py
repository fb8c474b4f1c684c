"""Equations of motion of an N-rotor vehicle, all in one block: exercise 1 of the course.

This file is yours: it is the Python form of the "MATLAB Function" block ``fcn_eom`` of the
script's Simulink template (sec. 3.1.2-3.1.3, Figures 3.16 and 3.17). Write the body of
``state_derivative`` below, then check it against the lab's reference model:

    nrotor exercise check eom THIS_FILE [PRESET]

The check evaluates your function at more than 1,000 states and thrust sets (level, yawed,
tilted and spinning; a CoG offset, a full inertia matrix, an asymmetric 5-rotor vehicle and
a vehicle under g = 3.71 m/s^2) and compares every component with the reference to 1e-9
relative. When a component disagrees it shows the worst one with its state, and if your result
is one of the common mistakes (a transposed rotation matrix, T(psi) where T^-1(psi) belongs, a
missing omega x J omega, ...) it says which.

Once it passes, fly it: ``nrotor-lab [PRESET] --eom THIS_FILE`` makes your function the
simulated ("_true") vehicle of the dashboard, flown by the lab's stabilising controller, with a
chart of your derivative minus the reference's along the flight (the Exercise tab). Saving the
file reloads it within a second; a failure pauses the flight with its line until you save a fix.

Run ``python3 THIS_FILE`` to evaluate your function once at hover on the vehicle below.

Conventions (the script's; keep them, the check and the lab's plant use them)
------------------------------------------------------------------------------
* Frames (sec. 2.1): the inertial frame I has z^(I) pointing up, against gravity; the body
  frame B sits at the centre of gravity (CoG) with z^(B) along the thrust.
* Full state (sec. 3.1.2), 12 numbers in this order::

      full_state = [p (3), p_dot (3), psi (3), psi_dot (3)]

  p = (p_x, p_y, p_z) position of B in I [m]; p_dot its velocity in I [m/s];
  psi = (gamma, beta, alpha) = (roll, pitch, yaw) [rad], intrinsic z-y'-x'' Euler angles
  (sec. 2.3.1: first yaw about z^(I), then pitch about the new y, then roll about the new x);
  psi_dot their rates [rad/s] (not the body rates omega).
* thrusts: (N,) thrust f_i produced by each rotor [N], along +z^(B).
* params: the script's five "Constant" blocks (sec. 3.1.3), read as attributes:

      params.g            acceleration due to gravity [m/s^2]
      params.mass         m [kg]
      params.inertia      J (3, 3) about the CoG in body axes [kg m^2] (may be non-diagonal)
      params.inertia_inv  J^-1, for convenience
      params.layout       (3, N): column i is [x_i, y_i, c_i]: the position of rotor i
                          relative to the CoG in body axes [m], and its torque-to-thrust
                          ratio c_i [m] (tau_i = c_i f_i, sec. 2.2; the sign of c_i is the
                          rotor's spin direction). layout[0] is x, layout[1] y, layout[2] c.

* Return: full_state_dot, 12 numbers [p_dot, p_ddot, psi_dot, psi_ddot], a flat array.
  Body drag is neglected here (eq. 2.6, 2.15a), as in the script's template.
"""

# ruff: noqa: F841, RUF059 - a skeleton names what you will use (this line is left out of your copy)
import numpy as np

# >>> vehicle
# The vehicle `python3 THIS_FILE` evaluates (the check brings its own vehicles).
VEHICLE = {
    "g": 9.81,
    "mass": 0.032,
    "inertia": [[1.66e-05, 0.0, 0.0], [0.0, 1.66e-05, 0.0], [0.0, 0.0, 2.93e-05]],
    "layout": [[0.0325, -0.0325, -0.0325, 0.0325], [-0.0325, -0.0325, 0.0325, 0.0325], [-0.006, 0.006, -0.006, 0.006]],
    "hover_thrusts": [0.078480, 0.078480, 0.078480, 0.078480],
}
# <<< vehicle


def state_derivative(full_state, thrusts, params):
    """Time derivative of the full state, eq. 2.15: ``[p_dot, p_ddot, psi_dot, psi_ddot]`` (12,)."""
    # Extract the components of the full state (as in Figure 3.17)
    p = full_state[0:3]  # the position does not enter the equations of motion
    p_dot = full_state[3:6]
    psi = full_state[6:9]
    psi_dot = full_state[9:12]
    roll, pitch, yaw = psi  # gamma, beta, alpha
    roll_dot, pitch_dot, yaw_dot = psi_dot

    # The parameters (the five "Constant" blocks of sec. 3.1.3)
    g = params.g
    m = params.mass
    J = params.inertia
    J_inv = params.inertia_inv
    x, y, c = params.layout[0], params.layout[1], params.layout[2]

    # PERFORM THE EQUATION OF MOTION COMPUTATIONS HERE
    #
    # 1. Translation (sec. 2.4.1): the forces of eq. 2.4,
    #        f_thrust^(B) = [0, 0, sum_i f_i]        (body frame)
    #        f_gravity^(I) = [0, 0, -m g]           (inertial frame)
    #    and Newton's law, eq. 2.5 without drag (eq. 2.15a):
    #        p_ddot = ( (I)R(B)(psi) f_thrust^(B) + f_gravity^(I) ) / m
    #    (I)R(B)(psi) is eq. 2.3: body coordinates -> inertial ones. It is the product of the
    #    three elementary rotations of Figure 2.6 in intrinsic z-y'-x'' order,
    #        (I)R(B) = R_z(yaw) R_y(pitch) R_x(roll),
    #    the transpose of (B)R(I) of eq. 2.2. Write it out, or build it from the three.
    #
    # 2. Body torques (Figure 2.3, eq. 2.8, the snippet of Figure 3.20):
    #        tau^(B) = [ sum_i f_i y_i,  -sum_i f_i x_i,  sum_i c_i f_i ]
    #
    # 3. Body rates from the Euler-angle rates, eq. 2.10 with T(psi) of eq. 2.11:
    #        omega = T(psi) psi_dot,   T = [[1, 0, -s_b], [0, c_g, s_g c_b], [0, -s_g, c_g c_b]]
    #    (g = roll gamma, b = pitch beta; s_ and c_ are sin and cos)
    #
    # 4. Euler's equation, eq. 2.8 solved for omega_dot (eq. 3.2, eq. 2.15c):
    #        omega_dot = J^-1 ( tau^(B) - omega x J omega )
    #
    # 5. The Euler-angle accelerations, eq. 2.14 (eq. 2.15b):
    #        psi_ddot = T^-1(psi) ( omega_dot - T_dot(psi, psi_dot) psi_dot )
    #    with T^-1(psi) of eq. 2.13 and T_dot of eq. A.6 (the time derivative of eq. 2.11):
    #        T_dot = [[0, 0,                -b_dot c_b                      ],
    #                 [0, -g_dot s_g,  g_dot c_g c_b - b_dot s_g s_b        ],
    #                 [0, -g_dot c_g, -g_dot s_g c_b - b_dot c_g s_b        ]]
    #    (eq. 2.15 is singular at pitch = +-90 deg, sec. 2.3.2: the check stays away from it)
    #
    # Numba: if you write this with NumPy arrays and numbers only (no dicts, no prints of
    # objects), the lab can also compile it (`nrotor exercise check eom THIS_FILE` says whether).
    p_ddot = np.zeros(3)  # replace: eq. 2.15a
    psi_ddot = np.zeros(3)  # replace: eq. 2.15b, c
    raise NotImplementedError("write the equations of motion (sec. 2.4, eq. 2.15), then delete this line")

    # Put together the "full_state_dot" return variable (as in Figure 3.17)
    return np.concatenate((p_dot, p_ddot, psi_dot, psi_ddot))


if __name__ == "__main__":
    from collections import namedtuple

    Params = namedtuple("Params", ["mass", "g", "inertia", "inertia_inv", "layout"])
    J = np.array(VEHICLE["inertia"], dtype=float)
    params = Params(VEHICLE["mass"], VEHICLE["g"], J, np.linalg.inv(J), np.array(VEHICLE["layout"], dtype=float))
    hover = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    print("full_state_dot at hover (should be all zero, sec. 4.1):")
    print(state_derivative(hover, np.array(VEHICLE["hover_thrusts"], dtype=float), params))
