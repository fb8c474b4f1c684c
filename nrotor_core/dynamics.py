"""Non-linear equations of motion (sec. 2.4, eq. 2.15) and their integration.

Two forms of the same physics:

* :func:`state_derivative` is eq. 2.15 as the script writes it, on the
  12-state ``[p, p_dot, psi, psi_dot]`` with Euler angles. It is for
  teaching and checking hand derivations, and is singular at pitch +-90 deg.
* :func:`integrate` advances the vehicle with RK4 in Numba on a
  singularity-free internal state (quaternion and body rates, see
  :mod:`nrotor_core.kernels.plant`) with the actuator model in between, and
  reports the 12-state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import PresetError
from .kernels import plant as kp
from .rotation import euler_rate_matrix, euler_rate_matrix_dot, euler_rate_matrix_inv, rotation_matrix
from .config.vehicle import Vehicle

#: Names of the 12 states of sec. 3.1.2, in order.
STATE_NAMES = (
    "px", "py", "pz", "vx", "vy", "vz",
    "roll", "pitch", "yaw", "roll_rate", "pitch_rate", "yaw_rate",
)  # fmt: skip


def _as_state(state, name="state") -> np.ndarray:
    s = np.asarray(state, dtype=float)
    if s.shape != (12,):
        raise PresetError(f"must have 12 values {list(STATE_NAMES)}, got shape {s.shape}", name)
    if not np.all(np.isfinite(s)):
        raise PresetError("must be finite", name)
    return s


def _as_thrusts(vehicle: Vehicle, thrusts, name="thrusts") -> np.ndarray:
    f = np.asarray(thrusts, dtype=float)
    if f.shape != (vehicle.n_rotors,):
        raise PresetError(f"must have one value per rotor ({vehicle.n_rotors}), got shape {f.shape}", name)
    if not np.all(np.isfinite(f)):
        raise PresetError("must be finite", name)
    return f


def body_torques(vehicle: Vehicle, thrusts) -> np.ndarray:
    """``tau^(B)`` of eq. 2.8: ``[sum f_i y_i, -sum f_i x_i, sum c_i f_i]`` about the CoG."""
    f = _as_thrusts(vehicle, thrusts)
    arms = vehicle.lever_arms
    return np.array([f @ arms[:, 1], -f @ arms[:, 0], f @ vehicle.torque_ratios])


def state_derivative(vehicle: Vehicle, state, thrusts) -> np.ndarray:
    """Time derivative of the 12-state, eq. 2.15 with body drag (eq. 2.4, 2.5).

    Parameters
    ----------
    vehicle : Vehicle
    state : array_like, (12,)
        ``[p (3), p_dot (3), psi = (roll, pitch, yaw), psi_dot (3)]`` in the
        inertial frame, angles in rad.
    thrusts : array_like, (N,)
        Thrust *produced* by each rotor [N] (no saturation, lag or
        efficiency is applied here).

    Returns
    -------
    (12,) ndarray
        ``[p_dot, p_ddot (eq. 2.15a), psi_dot, psi_ddot (eq. 2.15b, 2.14)]``
        where ``omega_dot`` follows eq. 2.8 (2.15c).

    Raises
    ------
    SingularityError
        At pitch = +-90 deg, where ``T(psi)`` is not invertible.
    """
    s = _as_state(state)
    f = _as_thrusts(vehicle, thrusts)
    p_dot, psi, psi_dot = s[3:6], s[6:9], s[9:12]
    T_inv = euler_rate_matrix_inv(psi)
    R = rotation_matrix(psi)
    v_body = R.T @ p_dot
    drag_body = -np.asarray(vehicle.body_drag) * v_body * np.abs(v_body)
    thrust_body = np.array([0.0, 0.0, f.sum()])
    gravity = np.array([0.0, 0.0, -vehicle.mass * vehicle.gravity])
    p_ddot = (R @ (thrust_body + drag_body) + gravity) / vehicle.mass  # eq. 2.5
    J = vehicle.inertia
    omega = euler_rate_matrix(psi) @ psi_dot  # eq. 2.10
    omega_dot = np.linalg.solve(J, body_torques(vehicle, f) - np.cross(omega, J @ omega))  # eq. 2.8
    psi_ddot = T_inv @ (omega_dot - euler_rate_matrix_dot(psi, psi_dot) @ psi_dot)  # eq. 2.14
    return np.concatenate([p_dot, p_ddot, psi_dot, psi_ddot])


@dataclass(frozen=True)
class PlantTrajectory:
    """Result of :func:`integrate_trajectory`; row 0 is the initial condition.

    Attributes
    ----------
    states : (K+1, 12) ndarray
        The script's 12-state (Euler angles in (-pi, pi], pitch in [-pi/2, pi/2]).
    quaternions : (K+1, 4) ndarray
        Attitude as unit quaternion ``(w, x, y, z)``, body to inertial.
    body_rates : (K+1, 3) ndarray
        ``omega`` in the body frame [rad/s].
    motor_thrusts : (K+1, N) ndarray
        Each motor's thrust after saturation and lag, before efficiency [N].
    produced_thrusts : (K+1, N) ndarray
        ``efficiency * motor_thrusts``: what acts on the body [N].
    """

    states: np.ndarray
    quaternions: np.ndarray
    body_rates: np.ndarray
    motor_thrusts: np.ndarray
    produced_thrusts: np.ndarray


def integrate_trajectory(vehicle: Vehicle, state0, thrust_commands, dt: float, *, motor_thrust0=None) -> PlantTrajectory:
    """RK4 integration with the actuator model; see :func:`integrate`."""
    s0 = _as_state(state0, "state0")
    cmds = np.ascontiguousarray(thrust_commands, dtype=float)
    if cmds.ndim != 2 or cmds.shape[1] != vehicle.n_rotors:
        raise PresetError(
            f"must have shape (K, {vehicle.n_rotors}), one row of rotor commands per step, got {cmds.shape}",
            "thrust_commands",
        )
    if not np.all(np.isfinite(cmds)):
        raise PresetError("must be finite", "thrust_commands")
    if isinstance(dt, bool) or not np.isfinite(dt) or not 0.0 < dt <= 1.0:
        raise PresetError(f"must be in (0, 1] s, got {dt}", "dt")
    body, J, J_inv, rotors = vehicle.plant_arrays()
    if motor_thrust0 is None:
        motor = np.clip(cmds[0] if len(cmds) else np.zeros(vehicle.n_rotors), rotors[:, kp.R_FMIN], rotors[:, kp.R_FMAX])
    else:
        motor = np.array(_as_thrusts(vehicle, motor_thrust0, "motor_thrust0"))
    x = np.empty(kp.N_X)
    kp.internal_from_state(s0, x)
    K = cmds.shape[0]
    states = np.empty((K + 1, 12))
    internals = np.empty((K + 1, kp.N_X))
    motors = np.empty((K + 1, vehicle.n_rotors))
    kp.integrate_plant(x, motor, cmds, float(dt), body, J, J_inv, rotors, states, internals, motors)
    return PlantTrajectory(
        states=states,
        quaternions=internals[:, kp.X_Q : kp.X_Q + 4],
        body_rates=internals[:, kp.X_W : kp.X_W + 3],
        motor_thrusts=motors,
        produced_thrusts=motors * rotors[:, kp.R_EFF],
    )


def integrate(vehicle: Vehicle, state0, thrust_commands, dt: float, *, motor_thrust0=None) -> np.ndarray:
    """Integrate the non-linear vehicle over ``K`` fixed RK4 steps.

    Parameters
    ----------
    vehicle : Vehicle
    state0 : array_like, (12,)
        Initial 12-state ``[p, p_dot, psi, psi_dot]``.
    thrust_commands : array_like, (K, N)
        Rotor thrust commands [N], row ``k`` held over step ``k`` (zero-order
        hold). Each is saturated to the rotor's limits, passed through the
        motor lag and scaled by its efficiency before it acts.
    dt : float
        Step [s].
    motor_thrust0 : array_like, (N,), optional
        Motors' thrusts at ``t = 0`` (matters only with a motor time
        constant); by default the first command, saturated (steady state).

    Returns
    -------
    (K+1, 12) ndarray
        The 12-state at ``t = 0, dt, ..., K dt``. Attitude is integrated as a
        quaternion, so a flip through pitch +-90 deg stays physical; the Euler
        angles reported jump there, as they must (sec. 2.3.2).
    """
    return integrate_trajectory(vehicle, state0, thrust_commands, dt, motor_thrust0=motor_thrust0).states
