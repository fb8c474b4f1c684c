"""Hover equilibrium (sec. 4.1, 4.3.1): trim thrusts, their margin, and failure analysis.

The equilibrium thrusts solve eq. 4.1, ``M_layout f = [m g, 0, 0, 0]``, with
each produced thrust inside ``[efficiency * thrust_min, efficiency *
thrust_max]``. For N >= 5 there are infinitely many; sec. 4.3.1 asks for
one that keeps every thrust well away from its limits, because the
controller adjusts thrusts both ways. This module picks the solution that
**maximises the smallest distance of any healthy rotor to either of its
limits** (a linear programme); among those it takes the one nearest to the
middle of each rotor's range, which makes the answer unique. The
pseudo-inverse is not used: for N >= 5 it can put thrusts at zero.

**Tilted rotors.** With thrust directions other than +z the hover of sec. 4.1 (flat, at
rest) needs the whole body force: eq. 4.1 becomes the six rows of
:func:`~nrotor_core.actuators.wrench_matrix`, ``M_wrench f = [0, 0, m g, 0, 0, 0]``
(no sideways force, the weight along ``z^(B)``, no torque). A layout whose tilts leave a
sideways force that no thrusts within the limits cancel has no flat hover: it would hover
tilted, which this trim does not model, and :class:`TrimError` says by how much.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog, minimize

from .actuators import ACTUATORS, actuation_report, layout_matrix, wrench_matrix
from .config.vehicle import Vehicle
from .errors import TrimError


@dataclass(frozen=True)
class TrimResult:
    """Equilibrium thrusts of eq. 4.1 and how far they are from the limits.

    Attributes
    ----------
    thrusts : (N,) ndarray
        Produced thrust of each rotor at hover [N] (0 for a failed rotor).
    commands : (N,) ndarray
        The commands that produce them, ``thrusts / efficiency`` [N].
    margin : float
        Smallest distance of a healthy rotor's produced thrust to its lower or
        upper limit [N]; the largest such margin any trim can have.
    limiting : tuple of int
        0-based indices of the rotors at that smallest distance.
    """

    thrusts: np.ndarray
    commands: np.ndarray
    margin: float
    limiting: tuple[int, ...]


def _bounds(vehicle: Vehicle):
    eff = vehicle.efficiency
    return eff * vehicle.thrust_min, eff * vehicle.thrust_max, eff > 0.0


def trim(vehicle: Vehicle) -> TrimResult:
    """Equilibrium thrusts of eq. 4.1 with the largest margin to the thrust limits.

    Where the healthy rotors leave one solution only (a quad-rotor: ``M_layout`` square and
    invertible) it is solved directly; where they leave many (N >= 5, tilted rotors) a linear
    programme (HiGHS) chooses the widest margin, then the one nearest the middle of the ranges.
    Results are cached by the fields trim depends on (mass, gravity, CoG
    offset, rotors), so re-validating a configuration after a gain change
    costs no linear programme.

    Raises
    ------
    TrimError
        If no thrusts within the limits hold hover: the vehicle is too heavy
        (or too light for the minimum thrusts), or the torques cannot be
        balanced. The message gives the numbers.
    """
    key = (vehicle.mass, vehicle.gravity, vehicle.cog_offset, vehicle.rotors)
    result = _trim_cached(key, vehicle)
    return TrimResult(result.thrusts.copy(), result.commands.copy(), result.margin, result.limiting)


_TRIM_CACHE: dict = {}
_TRIM_CACHE_SIZE = 256
#: Guards the eviction and insertion (a sweep's threads and the dashboard share the cache: two
#: threads evicting the same oldest key raised KeyError, iterating while another inserted raised
#: RuntimeError). The solve itself runs outside it, so threads still trim in parallel.
_TRIM_LOCK = threading.Lock()


def _trim_cached(key, vehicle):
    hit = _TRIM_CACHE.get(key)
    if hit is None:
        hit = _solve_trim(vehicle)  # raises TrimError, which is not cached
        with _TRIM_LOCK:
            while len(_TRIM_CACHE) >= _TRIM_CACHE_SIZE:
                _TRIM_CACHE.pop(next(iter(_TRIM_CACHE)), None)
            _TRIM_CACHE[key] = hit
    return hit


def hover_equations(vehicle: Vehicle):
    """``(M, w)`` of the hover equilibrium ``M f = w``: eq. 4.1 (``M_layout``, ``[m g, 0, 0, 0]``),
    or for tilted rotors its six rows (``M_wrench``, ``[0, 0, m g, 0, 0, 0]``)."""
    if vehicle.tilted:
        return wrench_matrix(vehicle), np.array([0.0, 0.0, vehicle.weight, 0.0, 0.0, 0.0])
    return layout_matrix(vehicle), np.array([vehicle.weight, 0.0, 0.0, 0.0])


def _independent_rows(M: np.ndarray, w: np.ndarray):
    """``(M', w')`` with independent rows and the same solutions as ``M f = w`` where it has any
    (the rows of ``M_wrench`` are dependent unless it has rank 6: a solver's equality constraints
    must not be)."""
    U, s, _ = np.linalg.svd(M, full_matrices=False)
    tol = max(M.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)
    r = int(np.sum(s > tol))
    return U[:, :r].T @ M, U[:, :r].T @ w


def _solve_trim(vehicle: Vehicle) -> TrimResult:
    M, w = hover_equations(vehicle)
    M_full, w_full = M, w
    if vehicle.tilted:
        healthy_cols = vehicle.efficiency > 0.0
        Mh = M.copy()
        Mh[:, ~healthy_cols] = 0.0
        M, w = _independent_rows(Mh, w)
    n = vehicle.n_rotors
    lo, hi, healthy = _bounds(vehicle)
    idx = np.flatnonzero(healthy)
    if idx.size == 0:
        raise TrimError("every rotor has failed (efficiency 0): nothing can hold hover")
    f = None if vehicle.tilted else _unique_solution(M, w, lo, hi, idx, vehicle.weight)
    if f is None:
        f = _widest_solution(vehicle, M, w, M_full, w_full, lo, hi, healthy, idx)
    gaps = np.where(healthy, np.minimum(f - lo, hi - f), np.inf)
    margin = float(np.min(gaps))
    limiting = tuple(int(i) for i in np.flatnonzero(gaps <= margin + 1e-9 * vehicle.weight))
    eff = vehicle.efficiency
    commands = np.divide(f, eff, out=np.zeros(n), where=healthy)
    return TrimResult(thrusts=f, commands=commands, margin=margin, limiting=limiting)


def _unique_solution(M, w, lo, hi, idx, weight):
    """The thrusts of eq. 4.1 where they are the only ones (the healthy columns of ``M`` are
    independent: a quad-rotor, or a vehicle left with as many healthy rotors as rows) and hold
    hover within the limits; else None (no such solution, or many: the linear programme
    chooses, :func:`_widest_solution`)."""
    Mh = M[:, idx]
    if idx.size > Mh.shape[0] or np.linalg.matrix_rank(Mh) < idx.size:
        return None
    f = np.zeros(M.shape[1])
    f[idx] = np.linalg.lstsq(Mh, w, rcond=None)[0]
    if np.max(np.abs(M @ f - w)) > 1e-9 * weight * max(1.0, np.max(np.abs(M))):
        return None  # inconsistent (e.g. a quad-rotor without one rotor cannot balance the torques)
    if np.any(f[idx] < lo[idx]) or np.any(f[idx] > hi[idx]):
        return None
    return f


def _widest_solution(vehicle, M, w, M_full, w_full, lo, hi, healthy, idx):
    """The thrusts of eq. 4.1 with the largest margin to the thrust limits (HiGHS), the one
    nearest the middle of the ranges among equals; raises :class:`TrimError` where none hold."""
    n = vehicle.n_rotors
    # variables [f_1..f_N, t]; maximise t subject to f_i - lo_i >= t, hi_i - f_i >= t
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    A_ub = np.zeros((2 * idx.size, n + 1))
    b_ub = np.zeros(2 * idx.size)
    for row, i in enumerate(idx):
        A_ub[2 * row, i], A_ub[2 * row, -1], b_ub[2 * row] = -1.0, 1.0, -lo[i]
        A_ub[2 * row + 1, i], A_ub[2 * row + 1, -1], b_ub[2 * row + 1] = 1.0, 1.0, hi[i]
    A_eq = np.hstack([M, np.zeros((M.shape[0], 1))])
    res = linprog(
        cost,
        A_ub=A_ub,
        b_ub=b_ub,
        A_eq=A_eq,
        b_eq=w,
        bounds=[(lo[i], hi[i]) for i in range(n)] + [(0.0, None)],
        method="highs",
    )
    if res.status == 0 and vehicle.tilted:  # the independent rows hold; do all six (consistent)?
        residual = M_full @ res.x[:n] - w_full
        if np.max(np.abs(residual)) > 1e-9 * vehicle.weight * max(1.0, np.max(np.abs(M_full))):
            res.status = 2
    if res.status != 0:
        raise TrimError(_infeasible_reason(vehicle, M_full, lo, hi))
    return _central_solution(M, w, lo, hi, healthy, float(res.x[-1]), res.x[:n])


def equilibrium_thrusts(vehicle: Vehicle) -> np.ndarray:
    """(N,) produced thrusts at hover, eq. 4.1; see :func:`trim` for the choice among many."""
    return trim(vehicle).thrusts


def _central_solution(M, w, lo, hi, healthy, margin, f0):
    """Among trims with ``margin``, the one nearest the middle of each rotor's range."""
    idx = np.flatnonzero(healthy)
    Mh = M[:, idx]
    # the solution is already unique when the healthy columns leave no null space
    if np.linalg.matrix_rank(Mh) == idx.size:
        return _polish(M, w, f0, idx)
    mid = 0.5 * (lo[idx] + hi[idx])
    half = 0.5 * (hi[idx] - lo[idx])
    shrink = 1.0 - 1e-9  # keep the box strictly inside the margin for the solver
    bounds = [(lo[i] + margin * shrink, hi[i] - margin * shrink) for i in idx]
    res = minimize(
        lambda g: np.sum(((g - mid) / half) ** 2),
        f0[idx],
        jac=lambda g: 2.0 * (g - mid) / half**2,
        method="SLSQP",
        bounds=bounds,
        constraints=[{"type": "eq", "fun": lambda g: Mh @ g - w, "jac": lambda g: Mh}],
        options={"ftol": 1e-15, "maxiter": 500},
    )
    f = f0.copy()
    if res.success:
        f[idx] = res.x
    return _polish(M, w, f, idx)


def _polish(M, w, f, idx):
    """Project onto ``M f = w`` exactly (to rounding), moving only healthy rotors."""
    f = f.copy()
    Mh = M[:, idx]
    f[idx] += np.linalg.lstsq(Mh, w - M @ f, rcond=None)[0]
    others = np.setdiff1d(np.arange(f.size), idx)
    f[others] = 0.0
    return f


def _infeasible_reason(vehicle, M, lo, hi) -> str:
    weight = vehicle.weight
    need = f"hover needs f_total = m g = {vehicle.mass:g} kg x {vehicle.gravity:g} m/s^2 = {weight:.4g} N"
    up = np.maximum(vehicle.directions[:, 2], 0.0) if vehicle.tilted else 1.0
    top = float(np.sum(hi * up))
    if weight > top * (1 + 1e-12):
        along = " along z^(B)" if vehicle.tilted else ""
        return f"too heavy: {need}, but the rotors give at most {top:.4g} N together{along}"
    if not vehicle.tilted and weight < lo.sum() * (1 - 1e-12):
        return f"too light: {need}, but the rotors' minimum thrusts add up to {lo.sum():.4g} N"
    report = actuation_report(vehicle, healthy_only=True)
    if vehicle.tilted:
        side = _sideways_reason(vehicle, lo, hi)
        if side:
            return f"no flat hover: {need} along z^(B) with no torque, but {side}"
    ranges = torque_ranges(vehicle)
    bad = [
        f"{name} can only reach [{a:.4g}, {b:.4g}] N m"
        for name, (a, b) in ranges.items()
        if a is not None and (a > 1e-12 or b < -1e-12)
    ]
    detail = "; ".join(bad) if bad else "no thrusts within the limits zero all three torques at once"
    extra = (
        f" (M_layout of the healthy rotors has rank {report.rank}: {'; '.join(report.missing)})"
        if report.missing
        else ""
    )
    return f"cannot balance the torques at hover: {need} and zero torque, but at that thrust {detail}{extra}"


def _sideways_reason(vehicle, lo, hi) -> str:
    """Why tilted rotors cannot hover flat, if it is the sideways force: the sideways force with
    the least ``|f_x| + |f_y|`` that thrusts within the limits leave while giving ``m g`` along
    ``z^(B)`` and no torque (a linear programme), and the tilt a hover would need to carry that
    one. Empty when it can be zero."""
    W = wrench_matrix(vehicle, healthy_only=True)
    n = vehicle.n_rotors
    # minimise |f_x| + |f_y| (as u_x + u_y with -u <= F_side <= u) subject to the other four rows
    cost = np.r_[np.zeros(n), 1.0, 1.0]
    A_ub = np.zeros((4, n + 2))
    A_ub[0, :n], A_ub[0, n] = W[0], -1.0
    A_ub[1, :n], A_ub[1, n] = -W[0], -1.0
    A_ub[2, :n], A_ub[2, n + 1] = W[1], -1.0
    A_ub[3, :n], A_ub[3, n + 1] = -W[1], -1.0
    A_eq = np.hstack([W[2:], np.zeros((4, 2))])
    b_eq = np.array([vehicle.weight, 0.0, 0.0, 0.0])
    res = linprog(cost, A_ub=A_ub, b_ub=np.zeros(4), A_eq=A_eq, b_eq=b_eq,
                  bounds=list(zip(lo, hi, strict=False)) + [(0.0, None)] * 2, method="highs")  # fmt: skip
    if res.status != 0:
        return ""
    f = res.x[:n]
    fx, fy = float(W[0] @ f), float(W[1] @ f)
    side = math.hypot(fx, fy)
    if side <= 1e-9 * vehicle.weight:
        return ""
    tilt = math.degrees(math.atan2(side, vehicle.weight))
    return (f"the rotors' tilts leave a sideways force that no thrusts within the limits cancel (with the least "
            f"|f_x| + |f_y|: f_x {fx:+.4g} N, f_y {fy:+.4g} N): the vehicle could hover only tilted (about "
            f"{tilt:.3g} deg for that force), which the flat hover of sec. 4.1 (and this lab's trim) does not "
            "model")  # fmt: skip


def torque_ranges(vehicle: Vehicle) -> dict[str, tuple[float | None, float | None]]:
    """Reachable range of each body torque alone while ``f_total = m g`` and the other two torques are zero.

    This is the roll, pitch and yaw authority left at hover (discussion
    2.6.2 b ii). Values are ``(None, None)`` where even that is impossible.
    With tilted rotors the sideways force must stay zero too (``f_x = f_y = 0``,
    ``f_z = m g``: the six rows of :func:`hover_equations`).
    """
    if vehicle.tilted:
        return _tilted_torque_ranges(vehicle)
    M = layout_matrix(vehicle)
    lo, hi, _ = _bounds(vehicle)
    out = {}
    for axis in (1, 2, 3):
        others = [r for r in (1, 2, 3) if r != axis]
        A_eq = M[[0] + others]
        b_eq = np.array([vehicle.weight, 0.0, 0.0])
        ends = []
        for sign in (1.0, -1.0):
            res = linprog(sign * M[axis], A_eq=A_eq, b_eq=b_eq, bounds=list(zip(lo, hi, strict=False)), method="highs")
            ends.append(sign * res.fun if res.status == 0 else None)
        out[ACTUATORS[axis]] = (ends[0], ends[1])
    return out


def _tilted_torque_ranges(vehicle: Vehicle) -> dict:
    W = wrench_matrix(vehicle)
    lo, hi, _ = _bounds(vehicle)
    out = {}
    for axis in (3, 4, 5):
        rows = [r for r in range(6) if r != axis]
        b_eq = np.array([vehicle.weight if r == 2 else 0.0 for r in rows])
        A_eq, b_eq = _independent_rows(W[rows], b_eq)
        ends = []
        for sign in (1.0, -1.0):
            res = linprog(sign * W[axis], A_eq=A_eq, b_eq=b_eq, bounds=list(zip(lo, hi, strict=False)), method="highs")
            ok = res.status == 0 and np.max(
                np.abs(W[rows] @ res.x - np.array([vehicle.weight if r == 2 else 0.0 for r in rows]))
            ) <= 1e-9 * vehicle.weight * max(1.0, np.max(np.abs(W)))
            ends.append(sign * res.fun if ok else None)
        out[ACTUATORS[axis - 2]] = (ends[0], ends[1])
    return out


@dataclass(frozen=True)
class FailureCase:
    """Outcome of one rotor failing (discussion 2.6.2 b iii).

    Attributes
    ----------
    rotor : int
        0-based index of the failed rotor (a Python index into ``vehicle.rotors``);
        :attr:`number` is the rotor number people read (from 1).
    can_hover : bool
        Whether thrusts strictly inside the limits of the others still satisfy
        eq. 4.1 (a trim with a rotor at its limit leaves nothing to control with).
    margin : float or None
        The trim margin with it failed [N]; None where no trim exists.
    full_actuation : bool
        Whether the remaining rotors can still set f_total, tau_x, tau_y and
        tau_z independently (rank 4): needed to stay controllable.
    reason : str
        Why it cannot hover or is not fully actuated; empty otherwise.
    """

    rotor: int
    can_hover: bool
    margin: float | None
    full_actuation: bool
    reason: str

    @property
    def number(self) -> int:
        """The failed rotor's number as the course, the CLI and the dashboard count: from 1."""
        return self.rotor + 1


def single_failure_report(vehicle: Vehicle) -> list[FailureCase]:
    """For each rotor: can the vehicle still hover with that rotor failed, and with what margin."""
    cases = []
    for i in range(vehicle.n_rotors):
        damaged = vehicle.with_rotor(i, efficiency=0.0)
        report = actuation_report(damaged, healthy_only=True)
        try:
            t = trim(damaged)
        except TrimError as err:
            cases.append(FailureCase(i, False, None, report.full_rank, str(err)))
            continue
        reasons = list(report.missing)
        can = t.margin > 1e-9 * vehicle.weight
        if not can:
            at_limit = ", ".join(str(k + 1) for k in t.limiting)
            reasons.insert(0, f"hover only with rotor(s) {at_limit} at a thrust limit: no margin left to control")
        cases.append(FailureCase(i, can, t.margin if can else 0.0, report.full_rank, "; ".join(reasons)))
    return cases
