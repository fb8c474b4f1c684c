"""What each live chart shows: its series and title (position, attitude, body rates, rotor
thrusts, the estimation error per state group; issue 7) and its arrays for a window of the
engine's history (:func:`history_view`, :func:`chart_data`, :func:`error_data`).

With an estimator on, the position and attitude charts get the estimate as dotted lines and
the "Estimation error" tab's charts show estimate minus truth with :data:`ERROR_POINTS`
points; with ideal estimation the error charts say so in their title.
"""

from __future__ import annotations

import numpy as np
import viser

from nrotor_core.estimation import estimation_errors
from nrotor_core.rotation import body_rates_from_euler_rates

from .uplot_data import window_rows

#: the error charts: at most ERROR_POINTS per series
ERROR_POINTS = 120
#: the error charts: (title, state columns of the 12-state, unit, factor from SI, series names)
ERROR_CHARTS = (
    ("position", slice(0, 3), "mm", 1e3, ("x", "y", "z")),
    ("velocity", slice(3, 6), "mm/s", 1e3, ("vx", "vy", "vz")),
    ("attitude", slice(6, 9), "deg", 180.0 / np.pi, ("roll", "pitch", "yaw")),
)
XYZ = ("#d62728", "#2ca02c", "#1f77b4")
ROTOR_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                 "#bcbd22", "#17becf")  # fmt: skip
DEG = 180.0 / np.pi


def _pick(hist: dict, *names):
    for name in names:
        if name in hist and hist[name] is not None:
            return np.asarray(hist[name])
    return None


def history_view(hist: dict) -> dict | None:
    """The columns the dashboard plots, from ``Engine.history()`` (``state``, ``reference``,
    ``thrusts``, ``internals``; the plural names of ``SimulationResult`` work too)."""
    t = _pick(hist, "t", "time")
    states = _pick(hist, "states", "state")
    if t is None or states is None or len(t) == 0:
        return None
    n = len(t)
    refs = _pick(hist, "references", "reference")
    thrusts = _pick(hist, "thrusts", "thrust")
    internals = _pick(hist, "internals", "aux")
    rates = _pick(hist, "body_rates", "omega")
    estimate = _pick(hist, "estimate", "estimates")
    att_ref = _pick(hist, "attitude_reference", "attitude_references")
    return {
        "state": states,
        "estimate": estimate if estimate is not None and len(estimate) == n else None,
        "t": t,
        "position": states[:, 0:3],
        "attitude": states[:, 6:9],
        "body_rates": rates if rates is not None else body_rates_from_euler_rates(states[:, 6:9], states[:, 9:12]),
        "reference": refs if refs is not None else np.full((n, 4), np.nan),
        "attitude_reference": att_ref if att_ref is not None and len(att_ref) == n else np.full((n, 3), np.nan),
        "rate_reference": internals[:, 0:3] if internals is not None else np.full((n, 3), np.nan),
        "thrusts": thrusts,
    }


def _series(label, stroke, dash=False, width=1.5):
    """A line; ``dash=True`` dashed (references), or a ``(on, off)`` pattern (``DOTTED``: estimates)."""
    s = viser.uplot.Series(label=label, stroke=stroke, width=width)
    if dash:
        s["dash"] = (6.0, 4.0) if dash is True else dash
    return s


DOTTED = (2.0, 3.0)


def _time_axis():
    return viser.uplot.Series(label="t (s)")


# ------------------------------------------------------------------ what each chart shows
def position_spec(estimating: bool):
    series = [_time_axis(), _series("x (m)", XYZ[0]), _series("y (m)", XYZ[1]), _series("z (m)", XYZ[2]),
              _series("x ref", XYZ[0], True), _series("y ref", XYZ[1], True), _series("z ref", XYZ[2], True)]  # fmt: skip
    title = "position vs reference (m)"
    if estimating:
        series += [_series(f"{a} est", XYZ[i], DOTTED) for i, a in enumerate("xyz")]
        title = "position vs reference (m); estimate dotted"
    return tuple(series), title


def attitude_spec(estimating: bool):
    """Roll, pitch and yaw against the attitude loop's references (roll and pitch: the tilt the
    position loops ask for, sec. 4.3; none under LQR, which commands body rates)."""
    series = [_time_axis(), _series("roll (deg)", XYZ[0]), _series("pitch (deg)", XYZ[1]),
              _series("yaw (deg)", XYZ[2]), _series("roll ref", XYZ[0], True), _series("pitch ref", XYZ[1], True),
              _series("yaw ref", XYZ[2], True)]  # fmt: skip
    title = "attitude vs reference (deg)"
    if estimating:
        series += [_series(f"{a} est", XYZ[i], DOTTED) for i, a in enumerate(("roll", "pitch", "yaw"))]
        title = "attitude vs reference (deg); estimate dotted"
    return tuple(series), title


def rates_spec():
    series = (_time_axis(), _series("p (deg/s)", XYZ[0]), _series("q (deg/s)", XYZ[1]), _series("r (deg/s)", XYZ[2]),
              _series("p ref", XYZ[0], True), _series("q ref", XYZ[1], True), _series("r ref", XYZ[2], True))  # fmt: skip
    return series, "body rates vs reference (deg/s)"


def thrust_spec(n_rotors: int):
    series = [_time_axis()]
    series += [_series(f"f{i + 1} (N)", ROTOR_PALETTE[i % len(ROTOR_PALETTE)]) for i in range(n_rotors)]
    series += [_series("min (N)", "#444444", True, 1.0), _series("max (N)", "#444444", True, 1.0)]
    return tuple(series), "rotor thrust and limits (N)"


def error_title(name, unit, ideal):
    return f"{name} estimation error ({unit})" + (": ideal, none" if ideal else "; estimate - truth")


def error_spec(name: str, unit: str, axes, ideal: bool):
    series = [_time_axis()] + [_series(f"{a} ({unit})", XYZ[i]) for i, a in enumerate(axes)]
    return tuple(series), error_title(name, unit, ideal)


def chart_data(view: dict, seconds: float, vehicle, estimating: bool) -> dict:
    """What the position, attitude, rates and thrust charts show for a window of ``seconds``."""
    est = view["estimate"] if estimating else None
    idx = window_rows(view["t"], seconds)
    t = view["t"][idx]
    pos, ref = view["position"][idx], view["reference"][idx]
    att = view["attitude"][idx] * DEG
    rates = view["body_rates"][idx] * DEG
    rref = view["rate_reference"][idx] * DEG
    pos_data = (t, pos[:, 0], pos[:, 1], pos[:, 2], ref[:, 0], ref[:, 1], ref[:, 2])
    aref = view["attitude_reference"][idx] * DEG
    att_data = (t, att[:, 0], att[:, 1], att[:, 2], aref[:, 0], aref[:, 1], ref[:, 3] * DEG)
    if estimating:
        if est is None:  # an engine without estimates: gaps
            e_pos = e_att = np.full((len(t), 3), np.nan)
        else:
            e_pos, e_att = est[idx, 0:3], est[idx, 6:9] * DEG
        pos_data += (e_pos[:, 0], e_pos[:, 1], e_pos[:, 2])
        att_data += (e_att[:, 0], e_att[:, 1], e_att[:, 2])
    out = {"position": pos_data, "attitude": att_data,
           "rates": (t, rates[:, 0], rates[:, 1], rates[:, 2], rref[:, 0], rref[:, 1], rref[:, 2])}  # fmt: skip
    thrusts = view["thrusts"]
    if thrusts is not None:
        th = thrusts[idx]
        fmin = np.full(len(t), float(np.min(vehicle.thrust_min)))
        fmax = np.full(len(t), float(np.max(vehicle.thrust_max)))
        out["thrust"] = (t, *th.T, fmin, fmax)
    return out


def error_data(view: dict, seconds: float) -> dict:
    """What the estimation error charts show for a window of ``seconds`` (an estimate is in ``view``),
    by chart name (``"position error"``, ...)."""
    idx = window_rows(view["t"], seconds, ERROR_POINTS)
    t = view["t"][idx]
    err = estimation_errors(view["state"][idx], view["estimate"][idx])
    out = {}
    for name, cols, _unit, factor, _axes in ERROR_CHARTS:
        e = err[:, cols] * factor
        out[f"{name} error"] = (t, e[:, 0], e[:, 1], e[:, 2])
    return out
