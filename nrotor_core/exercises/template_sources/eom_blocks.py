"""Equations of motion of an N-rotor vehicle, block by block: exercise 1 of the course.

This file is yours: it builds the equations of motion from small blocks, as the script's
hints for the Simulink model do "block-by-block" (sec. 3.1.4, Figures 3.19-3.21). Each block
is a function that the lab checks **on its own** against its equation, so you can write and
check one at a time:

    nrotor exercise check eom THIS_FILE [PRESET]

A block that still raises NotImplementedError is reported as "not written yet"; the others are
compared with the reference at more than 1,000 states and thrust sets (level, yawed, tilted and
spinning; a CoG offset, a full inertia matrix, an asymmetric 5-rotor vehicle, a vehicle under
g = 3.71 m/s^2) to 1e-9 relative, and a common mistake is named when your block makes it.

    rotation_matrix(psi)                     (I)R(B), eq. 2.3
    euler_rate_matrix(psi)                   T(psi), eq. 2.11
    euler_rate_matrix_inv(psi)               T^-1(psi), eq. 2.13
    euler_rate_matrix_dot(psi, psi_dot)      T_dot(psi, psi_dot), eq. A.6
    body_torques(thrusts, params)            tau^(B), eq. 2.8 (Figure 3.20)
    body_rates_derivative(omega, thrusts, params)   omega_dot, eq. 3.2 (Figure 3.19, 3.21)
    translation(full_state, thrusts, params) p_ddot, eq. 2.5 without drag (eq. 2.15a)
    rotation(full_state, thrusts, params)    psi_ddot, eq. 2.14 (eq. 2.15b)
    state_derivative(full_state, thrusts, params)   all of eq. 2.15: already put together

Once it passes, fly it: ``nrotor-lab [PRESET] --eom THIS_FILE`` makes your blocks (put
together by ``state_derivative``) the simulated ("_true") vehicle of the dashboard, flown by the
lab's stabilising controller, with a chart of your derivative minus the reference's along the
flight (the Exercise tab). Saving the file reloads it within a second; a failure pauses the
flight with its line until you save a fix.

Conventions (the script's; keep them)
-------------------------------------
* Frames (sec. 2.1): z^(I) points up, against gravity; the body frame B sits at the CoG with
  z^(B) along the thrust.
* full_state = [p (3), p_dot (3), psi (3), psi_dot (3)] (sec. 3.1.2), psi = (gamma, beta,
  alpha) = (roll, pitch, yaw), intrinsic z-y'-x'' Euler angles (sec. 2.3.1) [rad].
* thrusts: (N,) produced thrust f_i of each rotor [N].
* params (sec. 3.1.3): params.g [m/s^2], params.mass [kg], params.inertia J (3, 3) [kg m^2],
  params.inertia_inv J^-1, params.layout (3, N) with column i = [x_i, y_i, c_i] (rotor
  position relative to the CoG [m], torque-to-thrust ratio [m]; layout[0] is x, layout[1] y,
  layout[2] c).
* Every block returns a flat NumPy array (3,) or a (3, 3) matrix.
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


# --------------------------------------------------------------------- frame transformations
def rotation_matrix(psi):
    """(I)R(B)(psi), eq. 2.3: multiplies body-frame coordinates to give inertial ones.

    Hint: the three elementary rotations of Figure 2.6 give (B)R(I) = (B)R(A2) (A2)R(A1) (A1)R(I)
    (eq. 2.2); (I)R(B) is its transpose, R_z(yaw) R_y(pitch) R_x(roll) (intrinsic z-y'-x'').
    """
    roll, pitch, yaw = psi
    raise NotImplementedError("write (I)R(B) of eq. 2.3, then delete this line")


def euler_rate_matrix(psi):
    """T(psi) of eq. 2.11: omega = T(psi) psi_dot (eq. 2.10)."""
    roll, pitch, yaw = psi
    raise NotImplementedError("write T(psi) of eq. 2.11, then delete this line")


def euler_rate_matrix_inv(psi):
    """T^-1(psi) of eq. 2.13 (it does not exist at pitch = +-90 deg, sec. 2.3.2)."""
    roll, pitch, yaw = psi
    raise NotImplementedError("write T^-1(psi) of eq. 2.13, then delete this line")


def euler_rate_matrix_dot(psi, psi_dot):
    """T_dot(psi, psi_dot) of eq. A.6: the time derivative of T(psi), element by element."""
    roll, pitch, yaw = psi
    roll_dot, pitch_dot, yaw_dot = psi_dot
    raise NotImplementedError("write T_dot of eq. A.6, then delete this line")


# --------------------------------------------------------------------- rotation (sec. 2.4.2)
def body_torques(thrusts, params):
    """tau^(B) = [sum f_i y_i, -sum f_i x_i, sum c_i f_i], eq. 2.8 (Figure 2.3).

    Hint, the script's MATLAB snippet of Figure 3.20 (MATLAB counts rows from 1)::

        body_torques = [ layout(2,:) * thrusts ; -layout(1,:) * thrusts ; layout(3,:) * thrusts ];
    """
    x, y, c = params.layout[0], params.layout[1], params.layout[2]
    raise NotImplementedError("write the body torques of eq. 2.8, then delete this line")


def body_rates_derivative(omega, thrusts, params):
    """omega_dot = J^-1 (tau^(B) - omega x J omega), eq. 3.2 (Euler's equation, eq. 2.8).

    omega are the body rates [rad/s] (not psi_dot). In the Simulink hints (Figure 3.19) J omega
    is a matrix product with J first, and the cross product takes omega first.
    """
    J = params.inertia
    J_inv = params.inertia_inv
    tau = body_torques(thrusts, params)
    raise NotImplementedError("write omega_dot of eq. 3.2, then delete this line")


def rotation(full_state, thrusts, params):
    """psi_ddot = T^-1(psi) (omega_dot - T_dot(psi, psi_dot) psi_dot), eq. 2.14 (eq. 2.15b).

    Steps: omega = T(psi) psi_dot (eq. 2.10); omega_dot from body_rates_derivative (eq. 3.2);
    then eq. 2.14 with T^-1 (eq. 2.13) and T_dot (eq. A.6).
    """
    psi = full_state[6:9]
    psi_dot = full_state[9:12]
    raise NotImplementedError("write psi_ddot of eq. 2.14, then delete this line")


# --------------------------------------------------------------------- translation (sec. 2.4.1)
def translation(full_state, thrusts, params):
    """p_ddot = ((I)R(B)(psi) f_thrust^(B) + f_gravity^(I)) / m, eq. 2.5 without drag (eq. 2.15a).

    The forces are those of eq. 2.4: f_thrust^(B) = [0, 0, sum f_i] in the body frame,
    f_gravity^(I) = [0, 0, -m g] in the inertial frame.
    """
    psi = full_state[6:9]
    m = params.mass
    g = params.g
    raise NotImplementedError("write p_ddot of eq. 2.5, then delete this line")


# --------------------------------------------------------------------- the whole model, eq. 2.15
def state_derivative(full_state, thrusts, params):
    """[p_dot, p_ddot, psi_dot, psi_ddot] (12,): the blocks above put together (Figure 3.16)."""
    p_dot = full_state[3:6]
    psi_dot = full_state[9:12]
    p_ddot = translation(full_state, thrusts, params)
    psi_ddot = rotation(full_state, thrusts, params)
    return np.concatenate((p_dot, p_ddot, psi_dot, psi_ddot))


if __name__ == "__main__":
    from collections import namedtuple

    Params = namedtuple("Params", ["mass", "g", "inertia", "inertia_inv", "layout"])
    J = np.array(VEHICLE["inertia"], dtype=float)
    params = Params(VEHICLE["mass"], VEHICLE["g"], J, np.linalg.inv(J), np.array(VEHICLE["layout"], dtype=float))
    hover = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    print("full_state_dot at hover (should be all zero, sec. 4.1):")
    print(state_derivative(hover, np.array(VEHICLE["hover_thrusts"], dtype=float), params))
