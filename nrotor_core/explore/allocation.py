"""The allocation explorer (discussion points 2.6.5 a-c, sec. 4.3.1): which thrusts give an actuation.

For a vehicle's layout and a desired actuation ``w = [f_total, tau_x, tau_y, tau_z]``,
:func:`explore_allocation` describes the set ``{f : M_layout f = w}`` (eq. 2.17) and the
part of it within the rotors' limits ``lo_i <= f_i <= hi_i`` (the thrusts *produced*:
``efficiency`` times the rotor's thrust range):

* its dimension ``N - rank`` and an orthonormal basis of the null space of ``M_layout``:
  every solution is one of them plus a combination of the basis (2.6.5 b: not unique for
  N >= 5);
* the range of each rotor's thrust over the feasible set, by two linear programmes per rotor
  (scipy's HiGHS);
* the pseudo-inverse's solution ``M^+ w`` (the least-norm one) beside the max-margin one of
  sec. 4.3.1 (:func:`nrotor_core.trim.trim` at hover: the largest distance of the nearest
  rotor to its limits, then nearest the middle of each range), and the limits the
  pseudo-inverse breaks (sec. 4.3.1: it can put thrusts at zero, or beyond a rotor's range);
* where no thrusts within the limits give ``w`` (2.6.5 b: not always possible), the nearest
  attainable actuation: least squares within the limits, with the torques in units of
  thrust times the arm length so that newtons and newton-metres weigh alike;
* for a symmetric quad (rows of ``M_layout`` orthogonal: 2.6.5 c), the closed form of its
  inverse, ``f_i = f_total / 4 + y_i tau_x / sum y^2 - x_i tau_y / sum x^2 + c_i tau_z / sum c^2``.

:func:`figure_2_8_letters` reads the positions a preset chose for the open letters a-d of
Figure 2.8 (the "smiley face" octo-rotor).

Tilted rotors (discussion 2.6.4 d): the actuation is the six-dimensional wrench
``[f_x, f_y, f_z, tau_x, tau_y, tau_z]`` and the matrix ``M_wrench`` (6 x N,
:func:`~nrotor_core.actuators.wrench_matrix`); hover is ``[0, 0, m g, 0, 0, 0]``. Four numbers
given for a tilted vehicle mean ``[f_z, tau_x, tau_y, tau_z]`` with no sideways force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog, lsq_linear, minimize

from ..actuators import (
    ACTUATORS,
    WRENCH,
    actuation_report,
    arm_length,
    layout_matrix,
    scaled_layout_matrix,
    wrench_matrix,
)  # fmt: skip
from ..config.vehicle import Vehicle
from ..errors import PresetError, TrimError
from ..trim import trim

#: a thrust this far beyond a limit [N, relative to the vehicle's weight] counts as breaking it
VIOLATION_TOLERANCE = 1e-9
#: rows of M_layout count as orthogonal (a symmetric quad) below this relative product
ORTHOGONAL = 1e-9


def hover_wrench(vehicle: Vehicle) -> np.ndarray:
    """``[m g, 0, 0, 0]``: the actuation of hover, eq. 4.1 (tilted rotors: ``[0, 0, m g, 0, 0, 0]``)."""
    if vehicle.tilted:
        return np.array([0.0, 0.0, vehicle.weight, 0.0, 0.0, 0.0])
    return np.array([vehicle.weight, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class Violation:
    """A thrust outside its rotor's limits: ``rotor`` (numbered from 1), the thrust and the limit [N]."""

    rotor: int
    thrust: float
    limit: float
    side: str  # "min" or "max"

    @property
    def by(self) -> float:
        """How far beyond the limit [N]."""
        return abs(self.thrust - self.limit)

    def to_dict(self) -> dict:
        return {"rotor": self.rotor, "thrust": self.thrust, "limit": self.limit, "side": self.side, "by": self.by}

    def text(self) -> str:
        word = "below its minimum" if self.side == "min" else "above its maximum"
        return f"rotor {self.rotor}: {self.thrust:.4g} N, {self.by:.3g} N {word} {self.limit:.4g} N"


@dataclass(frozen=True)
class AllocationReport:
    """Result of :func:`explore_allocation` (see the module docstring). Rotor numbers count from 1.

    Attributes
    ----------
    wrench : (4,) or (6,) ndarray
        The desired ``[f_total, tau_x, tau_y, tau_z]`` [N, N m] (tilted rotors: ``[f_x, f_y, f_z,
        tau_x, tau_y, tau_z]``).
    matrix : (4, N) or (6, N) ndarray
        ``M_layout`` (eq. 2.17), or ``M_wrench`` for tilted rotors.
    lower, upper : (N,) ndarray
        The produced thrust limits [N].
    rank : int
    null_dimension : int
        ``N - rank``: the dimension of the set of solutions (when there is one).
    null_basis : (N, null_dimension) ndarray
        Orthonormal columns with ``M_layout @ null_basis = 0``.
    exact : bool
        Some thrusts (ignoring the limits) give ``wrench`` exactly: it is in the range of ``M_layout``.
    feasible : bool
        Some thrusts within the limits give it.
    pseudo_inverse : (N,) ndarray
        ``pinv(M_layout) @ wrench``: the least-norm solution (least squares when not exact).
    pseudo_inverse_violations : tuple of Violation
        The limits it breaks.
    max_margin : (N,) ndarray or None
        The solution within the limits with the largest margin (sec. 4.3.1; :func:`~nrotor_core.trim.trim`
        for the hover wrench); None when not feasible.
    margin : float or None
        Its smallest distance of a healthy rotor to a limit [N].
    limiting_rotors : tuple of int
        The rotors at that distance.
    thrust_range : (N, 2) ndarray or None
        Each rotor's smallest and largest thrust over the feasible set [N].
    nearest : (N,) ndarray or None
        Where not feasible: the thrusts within the limits whose actuation is nearest (least
        squares, torques over the arm length).
    attainable, shortfall : (4,) ndarray or None
        Their actuation ``M_layout @ nearest`` and ``wrench - attainable``.
    symmetric_quad : bool
        Four rotors and orthogonal rows of ``M_layout`` (2.6.5 c).
    closed_form_inverse : (4, 4) ndarray or None
        ``M_layout^-1`` in closed form, row ``i``: ``[1/4, y_i / sum y^2, -x_i / sum x^2, c_i / sum c^2]``.
    closed_form : (4,) ndarray or None
        ``closed_form_inverse @ wrench``.
    arm_length : float
        ``L`` [m] of :func:`~nrotor_core.actuators.arm_length`.
    reason : str
        Why there is no solution within the limits (empty when feasible).
    """

    wrench: np.ndarray
    matrix: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    rank: int
    null_dimension: int
    null_basis: np.ndarray
    exact: bool
    feasible: bool
    pseudo_inverse: np.ndarray
    pseudo_inverse_violations: tuple
    max_margin: np.ndarray | None
    margin: float | None
    limiting_rotors: tuple
    thrust_range: np.ndarray | None
    nearest: np.ndarray | None
    attainable: np.ndarray | None
    shortfall: np.ndarray | None
    symmetric_quad: bool
    closed_form_inverse: np.ndarray | None
    closed_form: np.ndarray | None
    arm_length: float
    reason: str = ""
    missing: tuple = field(default_factory=tuple)

    @property
    def n_rotors(self) -> int:
        return int(self.matrix.shape[1])

    @property
    def actuators(self) -> tuple:
        """Names of :attr:`wrench`'s components (and of :attr:`matrix`'s rows)."""
        return WRENCH if self.matrix.shape[0] == 6 else ACTUATORS

    def rotor_columns(self) -> list:
        """The per-rotor table the CLI and the dashboard show, as ``(heading, (N,) thrusts [N])``
        pairs: the limits, the pseudo-inverse, then the max-margin solution and each rotor's
        range (feasible) or the nearest attainable thrusts (not), and the closed form where
        there is one."""
        cols = [("min", self.lower), ("max", self.upper), ("pseudo-inverse", self.pseudo_inverse)]
        if self.feasible:
            cols += [("max margin", self.max_margin), ("lowest", self.thrust_range[:, 0]),
                     ("highest", self.thrust_range[:, 1])]  # fmt: skip
        else:
            cols.append(("nearest", self.nearest))
        if self.closed_form is not None:
            cols.append(("closed form", self.closed_form))
        return cols

    def to_dict(self) -> dict:
        """Plain JSON data (arrays as lists, None where absent)."""
        m = lambda a: None if a is None else np.asarray(a, dtype=float).tolist()  # noqa: E731
        return {
            "wrench": dict(zip(self.actuators, map(float, self.wrench), strict=True)),
            "M_layout": m(self.matrix),
            "lower": m(self.lower),
            "upper": m(self.upper),
            "rank": self.rank,
            "null_dimension": self.null_dimension,
            "null_basis": m(self.null_basis),
            "exact": self.exact,
            "feasible": self.feasible,
            "pseudo_inverse": m(self.pseudo_inverse),
            "pseudo_inverse_violations": [v.to_dict() for v in self.pseudo_inverse_violations],
            "max_margin": m(self.max_margin),
            "margin": self.margin,
            "limiting_rotors": list(self.limiting_rotors),
            "thrust_range": m(self.thrust_range),
            "nearest": m(self.nearest),
            "attainable": m(self.attainable),
            "shortfall": m(self.shortfall),
            "symmetric_quad": self.symmetric_quad,
            "closed_form_inverse": m(self.closed_form_inverse),
            "closed_form": m(self.closed_form),
            "arm_length": self.arm_length,
            "reason": self.reason,
            "missing_actuation": list(self.missing),
        }


def _bounds(vehicle: Vehicle):
    eff = vehicle.efficiency
    return eff * vehicle.thrust_min, eff * vehicle.thrust_max


def _violations(f, lo, hi, tol) -> tuple:
    out = []
    for i, (v, a, b) in enumerate(zip(f, lo, hi, strict=True)):
        if v < a - tol:
            out.append(Violation(i + 1, float(v), float(a), "min"))
        elif v > b + tol:
            out.append(Violation(i + 1, float(v), float(b), "max"))
    return tuple(out)


def _null_basis(M: np.ndarray, rank: int) -> np.ndarray:
    _, _, Vt = np.linalg.svd(M, full_matrices=True)
    return Vt[rank:].T.copy()


def _feasible_point(M, w, lo, hi):
    res = linprog(np.zeros(M.shape[1]), A_eq=M, b_eq=w, bounds=list(zip(lo, hi, strict=True)), method="highs")
    return res.x if res.status == 0 else None


def _thrust_range(M, w, lo, hi) -> np.ndarray:
    n = M.shape[1]
    out = np.empty((n, 2))
    bounds = list(zip(lo, hi, strict=True))
    for i in range(n):
        for col, sign in ((0, 1.0), (1, -1.0)):
            c = np.zeros(n)
            c[i] = sign
            res = linprog(c, A_eq=M, b_eq=w, bounds=bounds, method="highs")
            out[i, col] = sign * res.fun if res.status == 0 else math.nan
    return out


def _max_margin(M, w, lo, hi):
    """The max-margin rule of :mod:`nrotor_core.trim` for any actuation: maximise the smallest
    distance ``t`` of a healthy rotor to its limits (a linear programme), then, among those,
    the thrusts nearest the middle of each range. ``(thrusts, margin)`` or None."""
    n = M.shape[1]
    healthy = hi > lo
    idx = np.flatnonzero(healthy)
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    A_ub = np.zeros((2 * idx.size, n + 1))
    for row, i in enumerate(idx):
        A_ub[2 * row, i], A_ub[2 * row, -1] = -1.0, 1.0
        A_ub[2 * row + 1, i], A_ub[2 * row + 1, -1] = 1.0, 1.0
    b_ub = np.ravel(np.column_stack([-lo[idx], hi[idx]]))
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=np.hstack([M, np.zeros((M.shape[0], 1))]), b_eq=w,
                  bounds=[(lo[i], hi[i]) for i in range(n)] + [(0.0, None)], method="highs")  # fmt: skip
    if res.status != 0:
        return None
    margin = float(res.x[-1])
    f0 = res.x[:n]
    mid, half = 0.5 * (lo[idx] + hi[idx]), 0.5 * (hi[idx] - lo[idx])
    Mh, rest = _independent(M[:, idx], w - M[:, ~healthy] @ f0[~healthy])
    shrink = 1.0 - 1e-9  # strictly inside the margin for the solver
    out = minimize(lambda g: np.sum(((g - mid) / half) ** 2), f0[idx], jac=lambda g: 2.0 * (g - mid) / half**2,
                   method="SLSQP", bounds=[(lo[i] + margin * shrink, hi[i] - margin * shrink) for i in idx],
                   constraints=[{"type": "eq", "fun": lambda g: Mh @ g - rest, "jac": lambda g: Mh}],
                   options={"ftol": 1e-15, "maxiter": 500})  # fmt: skip
    f = f0.copy()
    if out.success and np.max(np.abs(Mh @ out.x - rest)) <= 1e-9 * max(1.0, float(np.max(np.abs(w)))):
        f[idx] = out.x
    f[idx] += np.linalg.lstsq(Mh, w - M @ f, rcond=None)[0]  # onto M f = w exactly, to rounding
    return f, float(np.min(np.minimum(f[idx] - lo[idx], hi[idx] - f[idx])))


def _independent(M, w):
    """The same equations with independent rows (a solver's equality constraints must not be
    dependent; ``M_wrench`` below rank 6 has dependent rows)."""
    U, s, _ = np.linalg.svd(M, full_matrices=False)
    r = int(np.sum(s > max(M.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)))
    return U[:, :r].T @ M, U[:, :r].T @ w


def _nearest(M, w, lo, hi, arm):
    """Thrusts within the limits whose actuation is nearest ``w``, torques weighed per arm length."""
    S = scaled_layout_matrix(M, arm)
    ws = scaled_layout_matrix(w[:, None], arm)[:, 0]
    free = hi > lo
    f = np.where(free, 0.0, lo)
    if np.any(free):
        res = lsq_linear(S[:, free], ws - S[:, ~free] @ f[~free], bounds=(lo[free], hi[free]), method="bvls")
        f[free] = res.x
    return f


def _closed_form(M: np.ndarray):
    """``(symmetric, inverse)``: four rotors with orthogonal rows of ``M_layout`` (2.6.5 c) and
    ``M^-1 = M^T diag(1 / |row|^2)``, i.e. ``f_i = f_total / 4 + y_i tau_x / sum y^2 - ...``."""
    if M.shape[1] != 4:
        return False, None
    G = M @ M.T
    d = np.diag(G)
    if np.any(d <= 0.0):
        return False, None
    off = np.abs(G - np.diag(d)) / np.sqrt(np.outer(d, d))
    if np.max(off) > ORTHOGONAL:
        return False, None
    return True, M.T / d


def explore_allocation(vehicle: Vehicle, wrench=None) -> AllocationReport:
    """The thrusts that produce ``wrench`` (default: hover, eq. 4.1) on ``vehicle``'s layout.

    Parameters
    ----------
    vehicle : Vehicle
    wrench : sequence of 4 floats, optional
        ``[f_total, tau_x, tau_y, tau_z]`` [N, N m] (eq. 2.16).

    Raises
    ------
    PresetError
        ``wrench`` is not four finite numbers (field ``--wrench``).
    """
    tilted = vehicle.tilted
    w = hover_wrench(vehicle) if wrench is None else np.asarray(wrench, dtype=float).ravel()
    if tilted and w.shape == (4,):  # [f_z, tau]: no sideways force
        w = np.concatenate([[0.0, 0.0], w])
    if w.shape != ((6,) if tilted else (4,)) or not np.all(np.isfinite(w)):
        raise PresetError("must be four finite numbers: f_total [N], tau_x, tau_y, tau_z [N m]" + (
            "; or, the rotors being tilted, six: f_x, f_y, f_z [N], tau_x, tau_y, tau_z [N m]" if tilted else ""),
            "--wrench")  # fmt: skip
    M = wrench_matrix(vehicle) if tilted else layout_matrix(vehicle)
    lo, hi = _bounds(vehicle)
    n = vehicle.n_rotors
    rep = actuation_report(vehicle)
    rank, missing = (rep.wrench_rank, rep.wrench_missing) if tilted else (rep.rank, rep.missing)
    tol = VIOLATION_TOLERANCE * max(vehicle.weight, float(np.max(np.abs(w))), 1e-300)
    pinv = np.linalg.pinv(M) @ w
    # in the range of M_layout: no residual, torques weighed per arm length (N and N m alike)
    residual = scaled_layout_matrix((M @ pinv - w)[:, None], rep.arm_length)[:, 0]
    scale = max(vehicle.weight, float(np.max(np.abs(scaled_layout_matrix(w[:, None], rep.arm_length)))))
    exact = bool(np.max(np.abs(residual)) <= 1e-9 * scale)
    point = _feasible_point(M, w, lo, hi) if exact else None
    feasible = point is not None
    best, margin, limiting, ranges = None, None, (), None
    nearest = attainable = shortfall = None
    reason = ""
    if feasible:
        if np.array_equal(w, hover_wrench(vehicle)):
            try:
                t = trim(vehicle)
                best, margin = t.thrusts, t.margin
            except TrimError:
                pass
        if best is None:
            found = _max_margin(M, w, lo, hi)
            best, margin = found if found is not None else (point, 0.0)
        healthy = hi > lo
        gaps = np.where(healthy, np.minimum(best - lo, hi - best), np.inf)
        limiting = tuple(int(i) + 1 for i in np.flatnonzero(gaps <= margin + tol))
        ranges = _thrust_range(M, w, lo, hi)
    else:
        nearest = _nearest(M, w, lo, hi, rep.arm_length)
        attainable = M @ nearest
        shortfall = w - attainable
        if not exact:
            reason = (f"{'M_wrench' if tilted else 'M_layout'} has rank {rank}: no thrusts at all give this actuation"
                      + (f" ({'; '.join(missing)})" if missing else ""))  # fmt: skip
        else:
            short = ", ".join(f"{a} {s:+.3g}" for a, s in zip(WRENCH if tilted else ACTUATORS, shortfall, strict=True)
                              if abs(s) > 1e-9 * max(1.0, abs(w).max()))  # fmt: skip
            reason = ("thrusts that give this actuation exist, but none within the rotors' limits; the nearest within "
                      f"them falls short by {short or 'a rounding error'}")  # fmt: skip
    symmetric, inverse = _closed_form(M) if not tilted else (False, None)
    return AllocationReport(
        wrench=w, matrix=M, lower=lo, upper=hi, rank=rank, null_dimension=n - rank,
        null_basis=_null_basis(M, rank), exact=exact, feasible=feasible, pseudo_inverse=pinv,
        pseudo_inverse_violations=_violations(pinv, lo, hi, tol), max_margin=best, margin=margin,
        limiting_rotors=limiting, thrust_range=ranges, nearest=nearest, attainable=attainable,
        shortfall=shortfall, symmetric_quad=symmetric, closed_form_inverse=inverse,
        closed_form=None if inverse is None else inverse @ w, arm_length=arm_length(vehicle), reason=reason,
        missing=missing,
    )  # fmt: skip


def figure_2_8_letters(vehicle: Vehicle) -> dict | None:
    """The values a vehicle laid out as Figure 2.8 chose for the figure's open letters, or None.

    Figure 2.8 fixes eight rotors, rotor 1 at ``x = 0.2`` m, rotors 1 and 2 at one ``y = a``,
    the handedness ``+ - + + - - - +`` (the sign of ``c_i``) and thrust ranges 0..1 N (rotors
    1-7) and 0..10 N (rotor 8); it leaves ``a``, ``b`` (rotor 2's ``x``) and each of rotors
    3-8's ``(c, d) = (x, y)`` open. Positions are the preset's, about the geometric centre.

    Returns
    -------
    dict or None
        ``{"a", "b", "c": [x_3..x_8], "d": [y_3..y_8], "rotors": [{"rotor", "x", "y",
        "x_letter", "y_letter"}], "mouth": {"radius", "from_deg", "to_deg"} or None}``; None
        when the layout is not Figure 2.8's.
    """
    r = vehicle.rotors
    if len(r) != 8:
        return None
    spins = [1 if rot.c > 0 else -1 if rot.c < 0 else 0 for rot in r]
    ranges = [(rot.thrust_min, rot.thrust_max) for rot in r]
    if (
        spins != [1, -1, 1, 1, -1, -1, -1, 1]
        or ranges != [(0.0, 1.0)] * 7 + [(0.0, 10.0)]
        or not math.isclose(r[0].x, 0.2, abs_tol=1e-9)
        or not math.isclose(r[0].y, r[1].y, abs_tol=1e-9)
    ):
        return None  # fmt: skip
    a, b = float(r[0].y), float(r[1].x)
    rows = [{"rotor": 1, "x": float(r[0].x), "y": a, "x_letter": "0.2", "y_letter": "a"},
            {"rotor": 2, "x": b, "y": a, "x_letter": "b", "y_letter": "a"}]  # fmt: skip
    rows += [{"rotor": i + 1, "x": float(r[i].x), "y": float(r[i].y), "x_letter": "c", "y_letter": "d"}
             for i in range(2, 8)]  # fmt: skip
    radius = [math.hypot(r[i].x, r[i].y) for i in range(2, 7)]
    mouth = None
    angles = [math.degrees(math.atan2(r[i].y, r[i].x)) % 360.0 for i in range(2, 7)]
    if max(radius) - min(radius) <= 1e-3 * max(radius) and max(angles) - min(angles) > 1e-6:  # an arc, not a point
        mouth = {"radius": float(np.mean(radius)), "from_deg": min(angles), "to_deg": max(angles)}
    return {"a": a, "b": b, "c": [float(r[i].x) for i in range(2, 8)], "d": [float(r[i].y) for i in range(2, 8)],
            "rotors": rows, "mouth": mouth}  # fmt: skip


__all__ = ["ORTHOGONAL", "VIOLATION_TOLERANCE", "AllocationReport", "Violation", "explore_allocation",
           "figure_2_8_letters", "hover_wrench"]  # fmt: skip
