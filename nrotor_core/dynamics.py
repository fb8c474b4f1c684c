"""Non-linear equations of motion (sec. 2.4, eq. 2.15) and their integration.

Two forms of the same physics:

* :func:`state_derivative` is eq. 2.15 as the script writes it, on the
  12-state ``[p, p_dot, psi, psi_dot]`` with Euler angles. It is for
  teaching and checking hand derivations, and is singular at pitch +-90 deg.
* :func:`integrate` advances the vehicle with RK4 in Numba on a
  singularity-free internal state (quaternion and body rates, see
  :mod:`nrotor_core.kernels.plant`) with the actuator model in between, and
  reports the 12-state.

:func:`euler_angle_replay` puts the two side by side (discussion 2.6.3 f): it integrates
eq. 2.15 itself with the thrusts a (quaternion) flight produced, and says where the two
part: near pitch +-90 deg the Euler-angle form predicts a motion the vehicle did not make,
or cannot go on at all (:class:`~nrotor_core.errors.SingularityError`).

Tilted rotors (discussion 2.6.4 d): rotor ``i`` pushes along its unit direction ``d_i``, so
the thrust of eq. 2.4 is ``sum f_i d_i`` and the torque of eq. 2.8 ``sum f_i (r_i x d_i +
c_i d_i)`` (:func:`nrotor_core.actuators.wrench_matrix`); the rest of eq. 2.15 is unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .actuators import wrench_matrix
from .config.vehicle import Vehicle
from .errors import PresetError, SingularityError
from .kernels import plant as kp
from .rotation import euler_rate_matrix, euler_rate_matrix_dot, euler_rate_matrix_inv, rotation_matrix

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
    """``tau^(B)`` of eq. 2.8: ``[sum f_i y_i, -sum f_i x_i, sum c_i f_i]`` about the CoG.

    Tilted rotors: ``sum f_i (r_i x d_i + c_i d_i)`` (the moment of each thrust ``f_i d_i`` and
    its drag torque about the rotor's own axis).
    """
    f = _as_thrusts(vehicle, thrusts)
    if vehicle.tilted:
        return wrench_matrix(vehicle)[3:6] @ f
    arms = vehicle.lever_arms
    return np.array([f @ arms[:, 1], -f @ arms[:, 0], f @ vehicle.torque_ratios])


def body_force(vehicle: Vehicle, thrusts) -> np.ndarray:
    """``f_thrust^(B)`` of eq. 2.4: ``[0, 0, sum f_i]``, or ``sum f_i d_i`` for tilted rotors [N]."""
    f = _as_thrusts(vehicle, thrusts)
    if vehicle.tilted:
        return wrench_matrix(vehicle)[0:3] @ f
    return np.array([0.0, 0.0, f.sum()])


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

    Notes
    -----
    With tilted rotors the thrust force is ``sum f_i d_i`` and the torque ``sum f_i (r_i x
    d_i + c_i d_i)`` (:func:`body_force`, :func:`body_torques`).
    """
    s = _as_state(state)
    f = _as_thrusts(vehicle, thrusts)
    p_dot, psi, psi_dot = s[3:6], s[6:9], s[9:12]
    T_inv = euler_rate_matrix_inv(psi)
    R = rotation_matrix(psi)
    v_body = R.T @ p_dot
    drag_body = -np.asarray(vehicle.body_drag) * v_body * np.abs(v_body)
    thrust_body = body_force(vehicle, f)  # eq. 2.4: [0, 0, sum f_i], or sum f_i d_i (tilted)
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


def integrate_trajectory(
    vehicle: Vehicle, state0, thrust_commands, dt: float, *, motor_thrust0=None
) -> PlantTrajectory:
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
        motor = np.clip(
            cmds[0] if len(cmds) else np.zeros(vehicle.n_rotors), rotors[:, kp.R_FMIN], rotors[:, kp.R_FMAX]
        )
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


# ------------------------------------------------------------ Euler replay
#: the replay and the flight have parted once their attitudes differ by more than this [deg] ...
REPLAY_ATTITUDE_TOLERANCE_DEG = 1.0
#: ... or their positions by more than this [m]
REPLAY_POSITION_TOLERANCE = 0.01


@dataclass(frozen=True)
class EulerReplay:
    """Result of :func:`euler_angle_replay`: eq. 2.15 integrated beside a quaternion flight.

    Attributes
    ----------
    t : (K,) ndarray
        The flight's times [s].
    states : (K, 12) ndarray
        The replay's 12-state; NaN from where it stopped. Its Euler angles are not wrapped:
        a pitch beyond 90 deg is what the Euler-angle form integrated to.
    attitude_error : (K,) ndarray
        Angle between the replay's attitude ``R(psi)`` (eq. 2.3) and the flight's [rad].
    position_error : (K,) ndarray
        Distance between their positions [m].
    parted_at : float or None
        First time the attitudes differ by more than :data:`REPLAY_ATTITUDE_TOLERANCE_DEG` or
        the positions by more than :data:`REPLAY_POSITION_TOLERANCE` [s]; None if never.
    parted_index : int or None
        Its row.
    stopped_at : float or None
        Time the replay could not go on [s] (``T(psi)`` singular, or its numbers overflowed).
    reason : str
        Why it stopped; empty when it ran to the end.
    max_euler_rate : float
        Largest ``|psi_dot|`` component of the replay up to where it parted (or the end)
        [rad/s]: near pitch 90 deg ``T^-1`` (eq. 2.13) makes roll and yaw rates grow without
        bound although the body rates stay finite.
    """

    t: np.ndarray
    states: np.ndarray
    attitude_error: np.ndarray
    position_error: np.ndarray
    parted_at: float | None
    parted_index: int | None
    stopped_at: float | None
    reason: str
    max_euler_rate: float

    #: the columns :meth:`to_csv` writes
    CSV_COLUMNS = ("t", *(f"euler_{n}" for n in STATE_NAMES), "attitude_error_deg", "position_error")

    def to_csv(self, path) -> None:
        """Write the replay as CSV: t, its 12-state (``euler_px`` ... ``euler_yaw_rate``, the Euler
        angles unwrapped as integrated), the attitude error [deg] and the position error [m]
        against the flight; the rows until it stopped (every number is finite)."""
        done = (
            np.isfinite(self.states).all(axis=1) & np.isfinite(self.attitude_error) & np.isfinite(self.position_error)
        )
        n = len(done) if done.all() else int(np.argmin(done))
        data = np.column_stack([self.t, self.states, np.degrees(self.attitude_error), self.position_error])[:n]
        np.savetxt(path, data, delimiter=",", header=",".join(self.CSV_COLUMNS), comments="", fmt="%.9g")

    def summary(self, flight_states: np.ndarray) -> str:
        """One sentence: where the replay parts from the flight (``flight_states``: its 12-states)."""
        if self.parted_index is None:
            tail = f"; it stopped at t = {self.stopped_at:.4f} s: {self.reason}" if self.stopped_at is not None else ""
            return (f"the Euler-angle replay follows the flight to its end (attitudes within "
                    f"{np.degrees(np.nanmax(self.attitude_error)):.3g} deg, positions within "
                    f"{np.nanmax(self.position_error):.3g} m){tail}")  # fmt: skip
        k = self.parted_index
        pitch = math.degrees(flight_states[k, 7])
        if np.isnan(self.states[k, 0]):
            what = f"it stopped: {self.reason}"
        else:
            what = (f"there its attitude is {math.degrees(self.attitude_error[k]):.3g} deg and its position "
                    f"{self.position_error[k]:.3g} m off the flight's, its pitch "
                    f"{math.degrees(self.states[k, 7]):.4g} deg, its Euler rates up to "
                    f"{self.max_euler_rate:.3g} rad/s")  # fmt: skip
            if self.stopped_at is not None:
                what += f"; it stopped at t = {self.stopped_at:.4f} s: {self.reason}"
        return (f"the Euler-angle replay (eq. 2.15) parts from the flight at t = {self.parted_at:.4f} s, where the "
                f"flight's pitch is {pitch:.4g} deg: {what}")  # fmt: skip


def _kick_steps(vehicle: Vehicle, kicks, dt: float) -> dict:
    """Per boundary ``k``: the ``(dv, dw)`` a kick adds there, as :mod:`nrotor_core.runner` spreads it
    (``n = max(1, round(duration / dt))`` steps from ``round(t / dt)``, ``F d / (m n)`` and
    ``J^-1 tau d / n`` each)."""
    out: dict = {}
    J_inv = vehicle.inertia_inv
    for t0, force, torque, duration in kicks:
        n = max(1, round(duration / dt))
        dv = np.asarray(force, dtype=float) * (duration / vehicle.mass / n)
        dw = (J_inv @ np.asarray(torque, dtype=float)) * (duration / n)
        k0 = round(t0 / dt)
        for k in range(k0, k0 + n):
            v0, w0 = out.get(k, (np.zeros(3), np.zeros(3)))
            out[k] = (v0 + dv, w0 + dw)
    return out


def euler_angle_replay(vehicle: Vehicle, result, *, kicks=()) -> EulerReplay:
    """Integrate eq. 2.15 (:func:`state_derivative`, Euler angles) with the thrusts a flight produced.

    The flight (``result``, a :class:`~nrotor_core.simulation.SimulationResult` recorded at every
    plant step) integrated a quaternion; this replays the same produced thrusts, step for step
    with RK4 on the script's 12-state, from the flight's first state, and compares the two
    (discussion 2.6.3 f). Away from pitch +-90 deg they agree to the integrators' error; near it
    ``T^-1(psi)`` (eq. 2.13) has entries like ``tan(pitch)`` and ``sec(pitch)``: the replay's roll
    and yaw rates run away and its attitude leaves the flight's (a motion the vehicle did not
    make), or :class:`~nrotor_core.errors.SingularityError` stops it.

    Parameters
    ----------
    vehicle : Vehicle
        The true vehicle flown (thrust directions, mass, inertia, drag, motor lag).
    result : SimulationResult
        Rows one plant step apart (``record_every`` 1). Without motor lag the thrust over step
        ``k`` is the one recorded at row ``k + 1``; with it the thrust follows the exact
        first-order response between the two rows, as the plant kernel does.
    kicks : sequence of (t, force, torque, duration)
        The flight's kicks (scenario ``kick`` events), spread over their plant steps as the
        runner does (:mod:`nrotor_core.runner`).

    Returns
    -------
    EulerReplay

    Raises
    ------
    PresetError
        The rows are not one plant step apart.

    Notes
    -----
    The ground is not modelled: the replay flies on where a flight would touch down. Rotor
    efficiencies changed by a scenario event mid-flight are taken from the recorded thrusts.
    """
    t = np.asarray(result.t, dtype=float)
    states = np.asarray(result.states, dtype=float)
    thrusts = np.asarray(result.thrusts, dtype=float)
    K = t.size
    if K >= 2:
        steps = np.diff(t)
        dt = float(steps[0])
        if dt <= 0.0 or np.max(np.abs(steps - dt)) > 1e-9 * max(1.0, t[-1]):
            raise PresetError("the flight must be recorded at every plant step (simulation.record_every: 1) "
                              "for its thrusts to be replayed", "simulation.record_every")  # fmt: skip
    else:
        dt = 1.0
    tau = vehicle.motor_time_constant
    impulses = _kick_steps(vehicle, kicks, dt)
    out = np.full((K, 12), np.nan)
    x = states[0].copy()
    out[0] = x
    stopped_at, reason = None, ""

    def derivative(s, f):
        return state_derivative(vehicle, s, f)

    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(K - 1):
            try:
                if k > 0 and k in impulses:
                    dv, dw = impulses[k]
                    x[3:6] += dv
                    omega = euler_rate_matrix(x[6:9]) @ x[9:12] + dw
                    x[9:12] = euler_rate_matrix_inv(x[6:9]) @ omega
                    out[k] = x
                f_end = thrusts[k + 1]
                if tau > 0.0:
                    d_full = math.exp(-dt / tau)
                    d_half = math.exp(-0.5 * dt / tau)
                    target = (f_end - d_full * thrusts[k]) / (1.0 - d_full)
                    f0, fh = thrusts[k], target + (thrusts[k] - target) * d_half
                else:
                    f0 = fh = f_end
                k1 = derivative(x, f0)
                k2 = derivative(x + 0.5 * dt * k1, fh)
                k3 = derivative(x + 0.5 * dt * k2, fh)
                k4 = derivative(x + dt * k3, f_end)
                x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                if not np.all(np.isfinite(x)):
                    raise FloatingPointError("the Euler-angle rates overflowed")
            except (SingularityError, FloatingPointError, PresetError) as err:
                stopped_at = float(t[k])
                reason = (f"{err}" if isinstance(err, SingularityError) else
                          "the Euler-angle rates overflowed: T^-1(psi) (eq. 2.13) grows without bound near pitch "
                          "+-90 deg")  # fmt: skip
                break
            out[k + 1] = x
    att = np.full(K, np.nan)
    pos = np.full(K, np.nan)
    for k in range(K):
        if np.isnan(out[k, 0]):
            continue
        R1, R2 = rotation_matrix(out[k, 6:9]), rotation_matrix(states[k, 6:9])
        att[k] = math.acos(max(-1.0, min(1.0, 0.5 * (float(np.trace(R1.T @ R2)) - 1.0))))
        pos[k] = float(np.linalg.norm(out[k, 0:3] - states[k, 0:3]))
    apart = (np.nan_to_num(att, nan=np.inf) > math.radians(REPLAY_ATTITUDE_TOLERANCE_DEG)) | (
        np.nan_to_num(pos, nan=np.inf) > REPLAY_POSITION_TOLERANCE)  # fmt: skip
    parted = int(np.argmax(apart)) if np.any(apart) else None
    upto = K if parted is None else parted + 1
    rates = np.abs(out[:upto, 9:12])
    max_rate = float(np.nanmax(rates)) if np.any(np.isfinite(rates)) else math.nan
    return EulerReplay(t, out, att, pos, None if parted is None else float(t[parted]), parted, stopped_at, reason,
                       max_rate)  # fmt: skip
