"""Actuators (sec. 2.5): the layout matrix M_layout and what it can actuate.

The N rotor thrusts enter the equations of motion only through four
actuators, ``[f_total, tau_x, tau_y, tau_z] = M_layout f`` (eq. 2.16, 2.17).

**Tilted rotors** (discussion 2.6.4 d: the assumption that every thrust is along
``z^(B)`` relaxed). Rotor ``i`` pushes along its unit direction ``d_i`` (body frame,
:attr:`nrotor_core.config.vehicle.Rotor.direction`), so the thrust force of eq. 2.4
becomes ``sum f_i d_i`` and each rotor's torque about the CoG is ``f_i (r_i x d_i + c_i
d_i)``: the moment of its thrust plus its drag torque ``c_i f_i`` about its own axis.
The thrusts then enter through six actuators, ``[f_x, f_y, f_z, tau_x, tau_y, tau_z] =
M_wrench f`` (:func:`wrench_matrix`, 6 x N). Both views are always there:

* :func:`layout_matrix` is the 4 x N ``M_layout`` of eq. 2.17: the thrust along
  ``z^(B)`` (``f_total`` of the cascade, ``f_z`` in general) and the three torques. For
  untilted rotors it is eq. 2.17 exactly, and ``M_wrench`` adds two zero rows (no
  thrust combination gives a sideways force).
* :func:`wrench_matrix` is ``M_wrench``; rank 6 means every force and torque can be set
  independently: the vehicle can hover at any attitude (``presets/hexa_tilted.yaml``).

:class:`ActuationReport` gives the rank, condition numbers and missing actuation of
both; ``nrotor layout`` prints ``M_layout`` for an untilted vehicle and ``M_wrench``
for a tilted one.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .config.vehicle import Vehicle, unit_wrenches

#: Names of the four actuators of eq. 2.16, in the row order of M_layout.
ACTUATORS = ("f_total", "tau_x", "tau_y", "tau_z")
#: Names of the six actuators of tilted rotors, in the row order of :func:`wrench_matrix`
#: (body-frame force, then torque about the CoG; ``f_z`` is ``f_total`` when no rotor tilts).
WRENCH = ("f_x", "f_y", "f_z", "tau_x", "tau_y", "tau_z")
_DESCRIPTIONS = {
    "f_total": "total thrust f_total",
    "tau_x": "roll torque tau_x",
    "tau_y": "pitch torque tau_y",
    "tau_z": "yaw torque tau_z",
    "f_x": "body x force f_x",
    "f_y": "body y force f_y",
    "f_z": "body z force f_z",
}


def layout_matrix(vehicle: Vehicle, *, healthy_only: bool = False) -> np.ndarray:
    """``M_layout`` of eq. 2.17, shape (4, N).

    Rows are ``[1 ... 1]``, ``[y_1 ... y_N]``, ``[-x_1 ... -x_N]``,
    ``[c_1 ... c_N]`` with ``(x_i, y_i)`` relative to the centre of gravity.
    Columns map the thrust *produced* by each rotor. With ``healthy_only``,
    the columns of failed rotors (efficiency 0) are zero.

    With tilted rotors the rows are the thrust along ``z^(B)`` and the three torques of
    :func:`wrench_matrix` (its rows 3-6): ``[d_z,i]``, and ``r_i x d_i + c_i d_i``.
    """
    if vehicle.tilted:
        M = wrench_matrix(vehicle)[2:6].copy()
    else:
        arms = vehicle.lever_arms
        M = np.vstack([np.ones(vehicle.n_rotors), arms[:, 1], -arms[:, 0], vehicle.torque_ratios])
    if healthy_only:
        M[:, vehicle.efficiency == 0.0] = 0.0
    return M


def wrench_matrix(vehicle: Vehicle, *, healthy_only: bool = False) -> np.ndarray:
    """``M_wrench``, shape (6, N): ``[f_x, f_y, f_z, tau_x, tau_y, tau_z] = M_wrench f`` (body frame).

    Column ``i`` is rotor ``i``'s force and torque per newton of produced thrust,
    ``[d_i, r_i x d_i + c_i d_i]`` (eq. 2.4 and 2.8 with each thrust ``f_i d_i`` along the
    rotor's unit direction ``d_i``, applied at ``r_i = (x_i, y_i, 0)`` about the CoG, and its
    drag torque ``c_i f_i`` about its own axis). For untilted rotors the rows are ``0``,
    ``0`` and the four of :func:`layout_matrix`. With ``healthy_only``, failed rotors'
    columns are zero.
    """
    M = unit_wrenches(vehicle)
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
    tilted : bool
        Some rotor's thrust is not along ``z^(B)``.
    wrench_matrix : (6, N) ndarray
        ``M_wrench`` of :func:`wrench_matrix` (for untilted rotors: two zero rows on top
        of :attr:`matrix`).
    wrench_rank : int
        Its rank; 6 means every body force and torque can be set independently (hover at
        any attitude).
    wrench_condition_number, wrench_scaled_condition_number : float
        As above for ``M_wrench`` (``inf`` below rank 6; scaled: torque rows over ``L``).
    wrench_missing : tuple of str
        For rank < 6, one sentence per combination of the six the layout cannot produce.
    """

    matrix: np.ndarray
    rank: int
    condition_number: float
    missing: tuple[str, ...]
    arm_length: float = 0.0
    scaled_condition_number: float = float("inf")
    scaled_matrix: np.ndarray | None = None
    tilted: bool = False
    wrench_matrix: np.ndarray | None = None
    wrench_rank: int = 0
    wrench_condition_number: float = float("inf")
    wrench_scaled_condition_number: float = float("inf")
    wrench_missing: tuple[str, ...] = ()

    @property
    def full_rank(self) -> bool:
        """``M_layout`` has rank 4: the thrust along ``z^(B)`` and the three torques are independent
        (what the cascade of sec. 4.3 needs)."""
        return self.rank == 4

    @property
    def fully_actuated(self) -> bool:
        """``M_wrench`` has rank 6: every body force and torque is independent (only tilted rotors)."""
        return self.wrench_rank == 6


def actuation_report(vehicle: Vehicle, *, healthy_only: bool = False) -> ActuationReport:
    """Rank, condition numbers (raw and scaled) and missing actuation of ``M_layout`` and ``M_wrench``
    (sec. 2.5, 2.6.5 b, 2.6.4 d)."""
    M = layout_matrix(vehicle, healthy_only=healthy_only)
    arm = arm_length(vehicle)
    rep = _report(M, arm)
    W = wrench_matrix(vehicle, healthy_only=healthy_only)
    wrep = _report(W, arm, WRENCH)
    return dataclasses.replace(
        rep, tilted=vehicle.tilted, wrench_matrix=W, wrench_rank=wrep.rank,
        wrench_condition_number=wrep.condition_number,
        wrench_scaled_condition_number=wrep.scaled_condition_number, wrench_missing=wrep.missing,
    )  # fmt: skip


def arm_length(vehicle: Vehicle) -> float:
    """``L``: the largest distance of a rotor from the centre of gravity [m] (0 if all sit on it)."""
    return float(np.max(np.hypot(vehicle.lever_arms[:, 0], vehicle.lever_arms[:, 1])))


def scaled_layout_matrix(M: np.ndarray, arm: float) -> np.ndarray:
    """``M_layout`` with its torque rows divided by the arm length ``arm`` (unchanged when it is 0).

    ``M`` has 4 rows (``M_layout``, torques in rows 2-4) or 6 (``M_wrench``, torques in rows 4-6).
    """
    S = np.array(M, dtype=float)
    if arm > 0.0:
        S[_torque_rows(S)] /= arm
    return S


def _torque_rows(M: np.ndarray) -> slice:
    return slice(3, 6) if M.shape[0] == 6 else slice(1, 4)


def _condition(M: np.ndarray, rank: int) -> float:
    s = np.linalg.svd(M, compute_uv=False)
    rows = M.shape[0]
    return float(s[0] / s[rows - 1]) if rank == rows else float("inf")


def _report(M: np.ndarray, arm: float = 0.0, names=ACTUATORS) -> ActuationReport:
    rows = M.shape[0]
    U, s, _ = np.linalg.svd(M, full_matrices=True)
    tol = max(M.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)
    rank = int(np.sum(s > tol))
    cond = float(s[0] / s[rows - 1]) if rank == rows else float("inf")
    # left null space: actuator combinations u with u^T M = 0
    null = U[:, rank:rows]
    if names is WRENCH:  # several at once (an untilted layout: f_x and f_y): in a readable basis
        null = _echelon(null)
    missing = tuple(_describe(null[:, k], names) for k in range(null.shape[1]))
    scaled = scaled_layout_matrix(M, arm)
    return ActuationReport(M, rank, cond, missing, arm, _condition(scaled, rank), scaled)


def _echelon(N: np.ndarray) -> np.ndarray:
    """The same column space as ``N`` (orthonormal columns) in reduced echelon form: each column
    has a leading 1 in a row where the others have 0 (``f_x`` alone, ``f_y`` alone, ...)."""
    B = N.T.copy()
    lead_row = 0
    for col in range(B.shape[1]):
        if lead_row == B.shape[0]:
            break
        pivot = lead_row + int(np.argmax(np.abs(B[lead_row:, col])))
        if abs(B[pivot, col]) < 1e-9:
            continue
        B[[lead_row, pivot]] = B[[pivot, lead_row]]
        B[lead_row] /= B[lead_row, col]
        for r in range(B.shape[0]):
            if r != lead_row:
                B[r] -= B[r, col] * B[lead_row]
        lead_row += 1
    B[np.abs(B) < 1e-12] = 0.0
    return B.T


def _describe(u: np.ndarray, names=ACTUATORS) -> str:
    u = u / np.max(np.abs(u))
    involved = [(names[i], u[i]) for i in range(len(names)) if abs(u[i]) > 1e-9]
    if len(involved) == 1:
        return f"no {_DESCRIPTIONS[involved[0][0]]}: every thrust combination gives zero"
    terms = " ".join(f"{'+' if w > 0 else '-'} {abs(w):.3g} {name}" for name, w in involved).lstrip("+ ")
    names = ", ".join(_DESCRIPTIONS[n] for n, _ in involved)
    return f"{names} are not independent: {terms} = 0 for every thrust combination"
