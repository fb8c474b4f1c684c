"""Your controller for the N-rotor vehicle: cascaded and decoupled, at two rates (sec. 4.3).

This file is yours. The lab calls the two functions below in a closed loop with the
non-linear vehicle (eq. 2.15 with the actuator model: thrusts saturated to each rotor's range,
the motor lag, the rotor efficiencies):

* ``outer_controller`` every 1 / OUTER_RATE_HZ seconds: position and yaw -> total thrust and
  body-rate references (Figure 4.3; the motion-capture loop of sec. 4.3.2);
* ``inner_controller`` every 1 / INNER_RATE_HZ seconds: body rates -> rotor thrusts
  (Figure 4.4; the gyroscope loop of sec. 4.3.2), using the outer loop's latest output.

Between calls the rotor commands are held (zero-order hold). Check it with

    nrotor exercise check controller THIS_FILE [PRESET]

which flies the standard steps (+0.5 m in x, y and z, +45 deg in yaw, each from hover and
held for 4 s) and a hover with the true vehicle 20 % heavier than ``params.mass``, and reports
rise time, overshoot, settling time and steady-state error against the preset's requirements.

Then fly it: ``nrotor-lab [PRESET] --controller THIS_FILE`` flies your controller on the lab's
vehicle in the dashboard, with the same plots, scenarios, mismatch and damage as the built-in
controllers, and PARAMS as sliders (the Exercise tab). Saving the file reloads it within a second,
the flight kept; a failure pauses the flight with its line until you save a fix.

The arguments
-------------
t : float
    Time since the start [s].
full_state : (12,) array
    [p (3), p_dot (3), psi (3), psi_dot (3)] (sec. 3.1.2): position and velocity in the
    inertial frame (z up) [m, m/s]; psi = (roll, pitch, yaw), intrinsic z-y'-x'' Euler
    angles [rad]; psi_dot their rates [rad/s] (the body rates are omega = T(psi) psi_dot,
    eq. 2.10: see body_rates below).
reference : (4,) array
    [x, y, z, yaw] desired by the reference generator (sec. 3.1.2) [m, m, m, rad].
outer_output : (4,) array
    What outer_controller returned last: [f_total, omega_ref_x, omega_ref_y, omega_ref_z].
params : named tuple
    Your gains from PARAMS below (params.kp_x, ...; a dashboard moves them within their
    ranges), and what the controller believes about the vehicle ("_for_controller",
    sec. 3.1.3): params.mass [kg], params.g [m/s^2], params.inertia J (3, 3) and
    params.inertia_inv, params.layout (3, N) with column i = [x_i, y_i, c_i] relative to the
    CoG, params.thrust_min and params.thrust_max (N,) [N], params.efficiency (N,),
    params.hover_thrusts (N,): the thrusts of eq. 4.1 that hold hover (the feed-forward of
    eq. 4.9).
memory : dict
    Yours to keep what a loop remembers between calls: integrators, previous errors.
    Each function has its own; it starts empty. Keep its values floats
    (``memory["int_z"] = memory.get("int_z", 0.0) + e_z * h``) and the lab can also compile
    your controller with Numba.

Returns: outer_controller (4,) [f_total [N], omega_ref [rad/s] (3)]; inner_controller (N,)
thrust commands [N].
"""

# ruff: noqa: F841, RUF059 - a skeleton names what you will use (this line is left out of your copy)
import math

import numpy as np

# >>> rates
OUTER_RATE_HZ = 100.0  # the position and attitude loop (motion capture: up to 200 Hz, sec. 4.3.2)
INNER_RATE_HZ = 500.0  # the body-rate loop (gyroscope: up to 1000 Hz, sec. 4.3.2)
# <<< rates

# >>> params
# Your gains: name: (default, min, max, unit). A dashboard shows each as a slider in its range.
# Gains in acceleration units (as the lab's built-in PID), so they read the same on any vehicle.
PARAMS = {
    # position loops (Figure 4.3): desired acceleration [m/s^2] per m of error (heading frame for x, y)
    "kp_x": (10.0, 0.0, 50.0, "1/s^2"),
    "ki_x": (0.1, 0.0, 20.0, "1/s^3"),
    "kd_x": (5.0, 0.0, 30.0, "1/s"),
    "kp_y": (10.0, 0.0, 50.0, "1/s^2"),
    "ki_y": (0.1, 0.0, 20.0, "1/s^3"),
    "kd_y": (5.0, 0.0, 30.0, "1/s"),
    "kp_z": (64.0, 0.0, 200.0, "1/s^2"),
    "ki_z": (24.0, 0.0, 200.0, "1/s^3"),
    "kd_z": (12.0, 0.0, 50.0, "1/s"),
    # attitude loops (Figure 4.3): body-rate reference [rad/s] per rad of error
    "kp_roll": (10.0, 0.0, 50.0, "1/s"),
    "ki_roll": (10.0, 0.0, 50.0, "1/s^2"),
    "kp_pitch": (10.0, 0.0, 50.0, "1/s"),
    "ki_pitch": (10.0, 0.0, 50.0, "1/s^2"),
    "kp_yaw": (6.0, 0.0, 30.0, "1/s"),
    "ki_yaw": (4.0, 0.0, 30.0, "1/s^2"),
    # rate loops (Figure 4.4): angular acceleration [rad/s^2] per rad/s of error
    "kp_rate_roll": (80.0, 0.0, 400.0, "1/s"),
    "kp_rate_pitch": (80.0, 0.0, 400.0, "1/s"),
    "kp_rate_yaw": (60.0, 0.0, 400.0, "1/s"),
    # limits on what the outer loop asks for
    "max_tilt": (0.5, 0.01, 1.5, "rad"),
    "max_rate": (6.0, 0.1, 100.0, "rad/s"),
    "max_yaw_rate": (3.0, 0.1, 100.0, "rad/s"),
}
# <<< params


def outer_controller(t, full_state, reference, params, memory):
    """Outer loop (Figure 4.3): [x, y, z, yaw] reference -> [f_total, omega_ref_x, omega_ref_y, omega_ref_z]."""
    h = 1.0 / OUTER_RATE_HZ  # time between two calls [s]
    roll, pitch, yaw = full_state[6], full_state[7], full_state[8]
    m, g = params.mass, params.g

    # Errors. x and y are controlled in the heading frame (Figure 4.3, end of sec. 4.3.3): the
    # inertial x-y error and velocity rotated by -yaw, so that pitch moves x and roll moves y
    # whatever the heading.
    ex, ey = heading_frame(reference[0] - full_state[0], reference[1] - full_state[1], yaw)
    vx, vy = heading_frame(full_state[3], full_state[4], yaw)
    ez = reference[2] - full_state[2]
    vz = full_state[5]
    e_yaw = wrap_angle(reference[3] - yaw)  # the short way round

    # YOUR CONTROL LAWS (replace the zeros; then delete the `raise` line)
    #
    # 1. Altitude (eq. 4.10: p_z'' = Delta f_total / m about hover): a PID on ez gives a desired
    #    vertical acceleration a_z; the total thrust is the feed-forward m g (eq. 4.1, 4.9) plus
    #    m a_z, divided by cos(roll) cos(pitch) so that its vertical part stays the same when tilted.
    a_z = 0.0
    # 2. x and y (eq. 4.10 rows 4-5, decoupled in sec. 4.3.3): near hover p_x'' = g pitch and
    #    p_y'' = -g roll. A PID on ex (ey) gives a desired acceleration a_x (a_y); the attitude that
    #    produces it is pitch_ref = atan(a_x / g), roll_ref = -atan(a_y / g), within +-max_tilt.
    pitch_ref = 0.0
    roll_ref = 0.0
    # 3. Attitude -> body-rate references (eq. 4.10: Delta psi_dot = Delta omega_ref near hover):
    #    omega_ref_x from roll_ref - roll, omega_ref_y from pitch_ref - pitch, omega_ref_z from
    #    e_yaw, each within +-max_rate (+-max_yaw_rate for yaw).
    omega_ref = np.zeros(3)
    # Integrators live in memory, e.g. memory["int_z"] = memory.get("int_z", 0.0) + ez * h
    raise NotImplementedError("write the outer loop (sec. 4.3.2-4.3.3), then delete this line")

    f_total = m * (g + a_z) / max(math.cos(roll) * math.cos(pitch), 0.5)
    return np.array([f_total, omega_ref[0], omega_ref[1], omega_ref[2]])


def inner_controller(t, full_state, outer_output, params, memory):
    """Inner loop (Figure 4.4): body-rate references -> rotor thrust commands (N,)."""
    h = 1.0 / INNER_RATE_HZ  # time between two calls [s]
    f_total = outer_output[0]
    omega_ref = outer_output[1:4]
    omega = body_rates(full_state)  # eq. 2.10

    # YOUR CONTROL LAW (replace the zeros; then delete the `raise` line)
    #
    # One controller per body axis (Figure 4.4, eq. 4.11: omega_dot = J^-1 tau): a desired
    # angular acceleration alpha_i from omega_ref_i - omega_i (params.kp_rate_roll, ...); the
    # torque that produces it is tau = J alpha.
    alpha = np.zeros(3)
    raise NotImplementedError("write the inner loop (sec. 4.3.2), then delete this line")

    tau = params.inertia @ alpha
    return allocate(f_total, tau, params)


# ----------------------------------------------------------------------------- helpers
def body_rates(full_state):
    """omega = T(psi) psi_dot, eq. 2.10 with T of eq. 2.11 [rad/s]."""
    roll, pitch = full_state[6], full_state[7]
    roll_dot, pitch_dot, yaw_dot = full_state[9], full_state[10], full_state[11]
    return np.array([
        roll_dot - math.sin(pitch) * yaw_dot,
        math.cos(roll) * pitch_dot + math.sin(roll) * math.cos(pitch) * yaw_dot,
        -math.sin(roll) * pitch_dot + math.cos(roll) * math.cos(pitch) * yaw_dot,
    ])  # fmt: skip


def heading_frame(x, y, yaw):
    """An inertial x-y vector in the heading frame of ``yaw``: R_z(yaw)^T [x, y] (Figure 4.3)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x + s * y, -s * x + c * y


def wrap_angle(a):
    """``a`` wrapped into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def clamp(v, lo, hi):
    return max(lo, min(hi, v))


def allocate(f_total, tau, params):
    """Rotor thrust commands for a total thrust and body torques: eq. 4.9 with M_layout of eq. 2.17.

    The feed-forward (eq. 4.1, params.hover_thrusts) plus the adjustments that produce the
    difference from hover, [f_total - m g, tau], through the pseudo-inverse of M_layout (each
    column scaled by the rotor's efficiency): the least change of the hover thrusts that gives
    it. For N >= 5 rotors this keeps the equilibrium thrusts away from their limits as eq. 4.1
    chose them (sec. 4.3.1); for N = 4 it is the inverse of sec. 2.6.5 c).
    """
    x, y, c = params.layout[0], params.layout[1], params.layout[2]
    M = np.vstack((np.ones(x.shape[0]), y, -x, c)) * params.efficiency
    wrench = np.array([f_total - params.mass * params.g, tau[0], tau[1], tau[2]])
    return params.hover_thrusts + np.linalg.pinv(M) @ wrench
