"""Actuators (sec. 2.5): the layout matrix M_layout and what it can actuate.

The N rotor thrusts enter the equations of motion only through four
actuators, ``[f_total, tau_x, tau_y, tau_z] = M_layout f`` (eq. 2.16, 2.17).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config.vehicle import Vehicle

#: Names of the four actuators of eq. 2.16, in the row order of M_layout.
ACTUATORS = ("f_total", "tau_x", "tau_y", "tau_z")
_DESCRIPTIONS = {
    "f_total": "total thrust f_total",
    "tau_x": "roll torque tau_x",
    "tau_y": "pitch torque tau_y",
    "tau_z": "yaw torque tau_z",
}


def layout_matrix(vehicle: Vehicle, *, healthy_only: bool = False) -> np.ndarray:
    """``M_layout`` of eq. 2.17, shape (4, N).

    Rows are ``[1 ... 1]``, ``[y_1 ... y_N]``, ``[-x_1 ... -x_N]``,
    ``[c_1 ... c_N]`` with ``(x_i, y_i)`` relative to the centre of gravity.
    Columns map the thrust *produced* by each rotor. With ``healthy_only``,
    the columns of failed rotors (efficiency 0) are zero.
    """
    arms = vehicle.lever_arms
    M = np.vstack([np.ones(vehicle.n_rotors), arms[:, 1], -arms[:, 0], vehicle.torque_ratios])
    if healthy_only:
        M[:, vehicle.efficiency == 0.0] = 0.0
    return M


@dataclass(frozen=True)
class ActuationReport:
    """What a layout can actuate.

    Attributes
    ----------
    matrix : (4, N) ndarray
        ``M_layout``.
    rank : int
        Its rank; 4 means total thrust and the three torques can be set
        independently.
    condition_number : float
        Ratio of largest to smallest singular value (``inf`` when rank < 4):
        how unevenly the layout amplifies the four actuators.
    missing : tuple of str
        For rank < 4, one sentence per combination of actuators the layout
        cannot produce.
    arm_length : float
        ``L``, the largest distance of a rotor from the centre of gravity [m].
    scaled_condition_number : float
        The condition number of :attr:`scaled_matrix` (``inf`` when rank < 4). Unlike
        :attr:`condition_number`, whose rows mix newtons and newton-metres, it does not
        depend on the vehicle's size: two vehicles of the same shape (positions and
        torque ratios ``c_i`` in proportion) read the same.
    scaled_matrix : (4, N) ndarray
        ``M_layout`` with the three torque rows divided by ``L`` (thrust row as it is):
        the torques in units of one rotor's thrust at the arm's end, dimensionless.
    """

    matrix: np.ndarray
    rank: int
    condition_number: float
    missing: tuple[str, ...]
    arm_length: float = 0.0
    scaled_condition_number: float = float("inf")
    scaled_matrix: np.ndarray | None = None

    @property
    def full_rank(self) -> bool:
        return self.rank == 4


def actuation_report(vehicle: Vehicle, *, healthy_only: bool = False) -> ActuationReport:
    """Rank, condition numbers (raw and scaled) and missing actuation of ``M_layout`` (sec. 2.5, 2.6.5 b)."""
    M = layout_matrix(vehicle, healthy_only=healthy_only)
    return _report(M, arm_length(vehicle))


def arm_length(vehicle: Vehicle) -> float:
    """``L``: the largest distance of a rotor from the centre of gravity [m] (0 if all sit on it)."""
    return float(np.max(np.hypot(vehicle.lever_arms[:, 0], vehicle.lever_arms[:, 1])))


def scaled_layout_matrix(M: np.ndarray, arm: float) -> np.ndarray:
    """``M_layout`` with its torque rows divided by the arm length ``arm`` (unchanged when it is 0)."""
    S = np.array(M, dtype=float)
    if arm > 0.0:
        S[1:4] /= arm
    return S


def _condition(M: np.ndarray, rank: int) -> float:
    s = np.linalg.svd(M, compute_uv=False)
    return float(s[0] / s[3]) if rank == 4 else float("inf")


def _report(M: np.ndarray, arm: float = 0.0) -> ActuationReport:
    U, s, _ = np.linalg.svd(M, full_matrices=True)
    tol = max(M.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)
    rank = int(np.sum(s > tol))
    cond = float(s[0] / s[3]) if rank == 4 else float("inf")
    # left null space: actuator combinations u with u^T M = 0
    missing = tuple(_describe(U[:, k]) for k in range(rank, 4))
    scaled = scaled_layout_matrix(M, arm)
    return ActuationReport(M, rank, cond, missing, arm, _condition(scaled, rank), scaled)


def _describe(u: np.ndarray) -> str:
    u = u / np.max(np.abs(u))
    involved = [(ACTUATORS[i], u[i]) for i in range(4) if abs(u[i]) > 1e-9]
    if len(involved) == 1:
        return f"no {_DESCRIPTIONS[involved[0][0]]}: every thrust combination gives zero"
    terms = " ".join(f"{'+' if w > 0 else '-'} {abs(w):.3g} {name}" for name, w in involved).lstrip("+ ")
    names = ", ".join(_DESCRIPTIONS[n] for n, _ in involved)
    return f"{names} are not independent: {terms} = 0 for every thrust combination"
