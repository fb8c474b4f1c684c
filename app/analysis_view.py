"""What the Analysis tab and the Controller tab's summaries show of an ``nc.analyse`` result.

Pure functions from a :class:`nrotor_core.analysis.ChannelAnalysis` (or the whole
:class:`~nrotor_core.analysis.Analysis`) to chart arrays and short texts; no viser in here.

* :func:`pole_map` - the channel's closed-loop poles in the s-plane (continuous-time
  equivalents ``log(mu) / T``) or, for a sampled loop, the z-plane with the unit circle,
  the previous configuration's poles as a second series;
* :func:`bode` - the loop's return ratio ``L`` (``ChannelAnalysis.loop_response``, computed
  by ``nc.analyse`` on the loop broken at the channel's input), magnitude in dB and
  unwrapped phase in degrees over ``omega`` (log axis), with the gain margin drawn at the
  phase crossover and the phase margin at the gain crossover;
* :func:`margins` - python-control's ``stability_margins`` on that response: the margins
  and the crossover frequencies they are read at;
* :func:`pole_summary` - python-control's ``damp`` of the poles: the lowest damping ratio
  and the fastest time constant ``1 / (zeta omega_n)``;
* :func:`separation` - the inner/outer separation rule of sec. 4.3.2 ("the slowest
  eigenvalue of the inner loop is 5-10 times faster than the fastest eigenvalue of the
  outer loop") as text, with a warning when it is broken.

The x and y position loops act in the heading frame (the cascade rotates the position
error by the yaw angle), so their labels say so (:func:`channel_label`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np

from nrotor_core.analysis import INNER_AXES, OUTER_CHANNELS, SEPARATION_WARNING
from nrotor_core.control.config import CONTINUOUS

#: the channels in the order the tab offers them
CHANNELS = (*OUTER_CHANNELS, *INNER_AXES)
#: the rule of sec. 4.3.2: the inner loop's slowest eigenvalue this many times the outer loop's fastest
SEPARATION_RULE = (SEPARATION_WARNING, 10.0)
#: rows of the unit circle in the z-plane chart (upper and lower half share them)
CIRCLE_POINTS = 121
#: the Bode plot starts a decade below the lowest crossover frequency (the margins' region, not the integrators')
BODE_DECADES_BELOW = 10.0
#: an imaginary part below this fraction of the magnitude is a real pole
_REAL = 1e-9


def channel_label(name: str) -> str:
    """``"x (heading frame)"``, ``"z"``, ``"roll rate"``: what every view calls a channel."""
    if name in ("x", "y"):
        return f"{name} (heading frame)"
    return name.replace("_", " ")


def channel_of_label(label: str) -> str:
    """The channel name of a :func:`channel_label`."""
    for name in CHANNELS:
        if channel_label(name) == label:
            return name
    raise ValueError(f"no channel is labelled {label!r}; the channels are {', '.join(map(channel_label, CHANNELS))}")


def discrete(preset, name: str) -> bool:
    """Whether the channel's loop is sampled (its controller rate is not ``continuous``): the
    outer channels run at ``outer_rate_hz``, the rate axes at ``inner_rate_hz``."""
    rate = preset.controller.inner_rate_hz if name in INNER_AXES else preset.controller.outer_rate_hz
    return rate != CONTINUOUS


# ------------------------------------------------------------------ poles
def poles(ch, in_z: bool) -> np.ndarray:
    """The channel's poles: z-plane ``exp(lambda h)`` or continuous equivalents ``lambda`` [1/s]."""
    return np.asarray(ch.z_eigenvalues if in_z else ch.eigenvalues, dtype=complex).ravel()


def _modal_system(p: np.ndarray, dt) -> control.StateSpace:
    """A real state-space system whose poles are ``p`` (conjugate pairs as 2 x 2 blocks
    ``[[a, b], [-b, a]]``; a complex pole without its conjugate gets one)."""
    blocks = []
    for z in p:
        if abs(z.imag) <= _REAL * max(1.0, abs(z)):
            blocks.append(np.array([[z.real]]))
        elif z.imag > 0:
            blocks.append(np.array([[z.real, z.imag], [-z.imag, z.real]]))
        elif not np.any(np.abs(p - np.conj(z)) <= 1e-9 * max(1.0, abs(z))):
            blocks.append(np.array([[z.real, -z.imag], [z.imag, z.real]]))
    n = sum(b.shape[0] for b in blocks)
    A = np.zeros((n, n))
    k = 0
    for b in blocks:
        m = b.shape[0]
        A[k : k + m, k : k + m] = b
        k += m
    return control.ss(A, np.ones((n, 1)), np.ones((1, n)), 0.0, dt)


@dataclass(frozen=True)
class PoleSummary:
    """``damping``: the lowest damping ratio of the poles (negative: growing); ``fastest_s``:
    the fastest time constant ``1 / (zeta omega_n)`` of the decaying ones [s] (None if none)."""

    damping: float | None
    fastest_s: float | None


def pole_summary(ch, in_z: bool) -> PoleSummary:
    """python-control's ``damp`` of the channel's poles (z-plane ones with the channel's
    sample time, so ``damp`` maps them by ``log(z) / h``)."""
    p = poles(ch, in_z)
    p = p[np.abs(p) > 1e-12] if in_z else p
    if p.size == 0:
        return PoleSummary(None, None)
    wn, zeta, _ = control.damp(_modal_system(p, ch.sample_time if in_z else 0), doprint=False)
    wn, zeta = np.asarray(wn, float), np.asarray(zeta, float)
    sigma = zeta * wn  # the decay rate -Re(s) [1/s]
    decaying = sigma[sigma > 0]
    moving = np.isfinite(zeta) & (wn > 0)
    return PoleSummary(float(np.min(zeta[moving])) if moving.any() else None,
                       float(1.0 / np.max(decaying)) if decaying.size else None)  # fmt: skip


def _rows(groups):
    """Aligned uPlot data from ``groups`` of ``(column, xs, ys, gap_after_each)``: the rows sorted by x
    (stable), each series NaN outside its own rows; a gap row after a point keeps points unjoined."""
    rows = []
    ncol = 1 + max(g[0] for g in groups)
    for order, (col, xs, ys, gaps) in enumerate(groups):
        for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
            rows.append((float(x), order, i, col, float(y)))
            if gaps:
                rows.append((float(x), order, i + 0.5, None, math.nan))
    rows.sort(key=lambda r: (r[0], r[1], r[2]))
    data = [np.empty(len(rows))] + [np.full(len(rows), np.nan) for _ in range(ncol - 1)]
    for k, (x, _o, _i, col, y) in enumerate(rows):
        data[0][k] = x
        if col is not None:
            data[col][k] = y
    return tuple(data)


def pole_map(ch, previous, in_z: bool) -> tuple:
    """uPlot data ``(re, now, before, upper, lower)``: the poles now and before (``previous``
    channel analysis or None) as points, and either the unit circle (z-plane: ``upper`` and
    ``lower`` halves) or the stability boundary ``Re = 0`` (s-plane: ``upper`` only)."""
    p = poles(ch, in_z)
    q = poles(previous, in_z) if previous is not None else np.zeros(0, complex)
    groups = [(1, p.real, p.imag, True), (2, q.real, q.imag, True)]
    if in_z:
        theta = np.linspace(np.pi, 0.0, CIRCLE_POINTS)
        groups += [(3, np.cos(theta), np.sin(theta), False), (4, np.cos(theta), -np.sin(theta), False)]
    else:
        both = np.concatenate([p, q])
        top = float(np.max(np.abs(both.imag))) if both.size else 1.0
        top = 1.1 * top if top > 0 else 0.1 * max(1.0, float(np.max(np.abs(both.real))) if both.size else 1.0)
        groups += [(3, [0.0, 0.0], [0.0, top], False), (4, [0.0, 0.0], [0.0, -top], False)]
    return _rows(groups)


def padded_range(arrays, pad: float = 0.08, *, log: bool = False) -> tuple[float, float]:
    """``(lo, hi)`` of the finite values of ``arrays``, widened by ``pad`` of the span (of the
    decades with ``log``). uPlot's own auto range cannot be used: its data are typed arrays, where
    a gap is NaN, and one NaN makes uPlot's range NaN (nothing is drawn)."""
    vals = np.concatenate([np.asarray(a, dtype=float).ravel() for a in arrays]) if arrays else np.zeros(0)
    vals = vals[np.isfinite(vals) & ((vals > 0) if log else True)]
    if vals.size == 0:
        return (1.0, 10.0) if log else (-1.0, 1.0)
    lo, hi = float(vals.min()), float(vals.max())
    if log:  # whole decades
        return 10.0 ** math.floor(math.log10(lo)), 10.0 ** math.ceil(math.log10(hi))
    span = (hi - lo) or max(abs(hi), 1.0)
    return rounded_out(lo - pad * span, hi + pad * span)


def nice_step(span: float, ticks: int = 4) -> float:
    """1, 2 or 5 x 10^k, about ``span / ticks``."""
    raw = span / ticks if span > 0 else 1.0
    k = math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10.0**k >= raw * (1 - 1e-12):
            return m * 10.0**k
    return 10.0 ** (k + 1)


def rounded_out(lo: float, hi: float) -> tuple[float, float]:
    """``[lo, hi]`` widened to multiples of a :func:`nice_step`: a chart's scales then change only
    when its data cross a step (each change of a uPlot chart's scales rebuilds it in the page)."""
    step = nice_step(hi - lo, 8)
    return math.floor(lo / step) * step, math.ceil(hi / step) * step


def square_ranges(data: tuple) -> tuple[tuple[float, float], tuple[float, float]]:
    """x and y ranges of a pole map with the same span (its chart is square: circles stay round)."""
    (x0, x1), (y0, y1) = padded_range([data[0]]), padded_range(data[1:])
    half = max(x1 - x0, y1 - y0) / 2.0
    step = nice_step(half, 8)
    half = math.ceil((half + step / 2.0) / step) * step  # (the centre moves by up to half a step)
    cx, cy = (round((x0 + x1) / 2.0 / step) * step, round((y0 + y1) / 2.0 / step) * step)
    return (cx - half, cx + half), (cy - half, cy + half)


# ------------------------------------------------------------------ frequency response
@dataclass(frozen=True)
class Margins:
    """python-control's ``stability_margins`` of the loop response: the gain margin [dB] at
    the phase crossover ``w_phase`` [rad/s], the phase margin [deg] at the gain crossover
    ``w_gain`` (None where there is no crossover)."""

    gain_db: float | None
    phase_deg: float | None
    w_phase: float | None
    w_gain: float | None


def _finite(x):
    return float(x) if x is not None and np.isfinite(x) else None


def response(ch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(omega, |L| in dB, unwrapped phase of L in deg)`` of the channel's loop response."""
    omega = np.asarray(ch.omega, dtype=float)
    L = np.asarray(ch.loop_response, dtype=complex)
    with np.errstate(divide="ignore"):
        mag_db = 20.0 * np.log10(np.abs(L))
    return omega, mag_db, np.degrees(np.unwrap(np.angle(L)))


def margins(ch) -> Margins:
    """The margins and crossover frequencies (see :class:`Margins`): those ``nc.analyse`` read
    off the loop response (``ch.crossovers``), else python-control's ``stability_margins`` of it."""
    if getattr(ch, "crossovers", None) is not None:
        gm, pm, (wpc, wgc) = ch.gain_margin, ch.phase_margin_deg, ch.crossovers
        gain_db = 20.0 * math.log10(gm) if gm is not None and gm > 0 else None
        return Margins(gain_db, pm, wpc if gain_db is not None else None, wgc if pm is not None else None)
    omega, mag_db, phase = response(ch)
    if omega.size == 0 or not np.any(np.abs(ch.loop_response) > 0):
        return Margins(None, None, None, None)
    try:
        gm, pm, _sm, wpc, wgc, _wms = control.stability_margins((10.0 ** (mag_db / 20.0), phase, omega))
    except Exception:  # noqa: BLE001 - no margins is shown as such
        return Margins(None, None, None, None)
    gm, pm = _finite(gm), _finite(pm)
    gain_db = 20.0 * math.log10(gm) if gm is not None and gm > 0 else None
    return Margins(gain_db, pm, _finite(wpc) if gain_db is not None else None, _finite(wgc) if pm is not None else None)


def _at(omega, values, w):
    return float(np.interp(math.log(w), np.log(omega), values))


def bode(ch, m: Margins | None = None) -> tuple[tuple, tuple]:
    """uPlot data of the magnitude chart ``(omega, |L| dB, 0 dB, gain margin)`` and of the phase
    chart ``(omega, phase deg, -180 deg line, phase margin)``. A margin is a vertical segment (two
    rows at its crossover frequency): from ``|L|`` up or down to 0 dB at the phase crossover,
    from the phase down to the -180 deg (mod 360) line at the gain crossover."""
    m = m or margins(ch)
    omega, mag_db, phase = response(ch)
    crossings = [w for w in (m.w_phase, m.w_gain) if w is not None]
    if crossings and omega.size:  # from a whole decade one or two below the lowest crossover up to Nyquist
        keep = omega >= 10.0 ** math.floor(math.log10(min(crossings) / BODE_DECADES_BELOW))
        omega, mag_db, phase = omega[keep], mag_db[keep], phase[keep]
    if omega.size == 0:
        empty = (np.array([1.0, 10.0]),) + tuple(np.full(2, np.nan) for _ in range(3))
        return empty, empty
    if m.w_gain is not None:
        level = _at(omega, phase, m.w_gain) - m.phase_deg  # the -180 deg + k 360 deg the margin is read from
    else:  # the odd multiple of 180 deg nearest the phase's middle
        level = -180.0 + 360.0 * round((float(np.median(phase)) + 180.0) / 360.0)
    phase = phase - (level + 180.0)  # by whole turns: the margin is read from the -180 deg line
    level = -180.0

    def chart(curve, line, w, seg):
        xs = list(omega)
        cols = [list(curve), [line] * omega.size, [math.nan] * omega.size]
        if w is not None:
            k = int(np.searchsorted(omega, w))
            y = _at(omega, curve, w)
            for j, end in enumerate(seg(y)):
                xs.insert(k + j, w)
                cols[0].insert(k + j, y)
                cols[1].insert(k + j, line)
                cols[2].insert(k + j, end)
        return (np.asarray(xs), *(np.asarray(c, dtype=float) for c in cols))

    mag = chart(mag_db, 0.0, m.w_phase, lambda y: (y, 0.0))
    ph = chart(phase, level, m.w_gain, lambda y: (y, level))
    return mag, ph


# ------------------------------------------------------------------ texts
def number(x, spec=".3g", unit="") -> str:
    if x is None or not np.isfinite(x):
        return "–"
    return f"{x:{spec}}{unit}"


def margin_note(gain_db: float | None) -> str:
    """What a negative gain margin means, for a student reading it: a stable loop whose phase
    crosses -180 deg where ``|L| > 1`` goes unstable when its gain is *lowered* by that much."""
    if gain_db is None or not np.isfinite(gain_db) or gain_db >= 0.0:
        return ""
    return f" (a gain {-gain_db:.3g} dB lower destabilises)"


def time_text(seconds: float | None) -> str:
    if seconds is None:
        return "–"
    return f"{seconds * 1e3:.3g} ms" if seconds < 1.0 else f"{seconds:.3g} s"


def summary_line(name: str, ch, in_z: bool) -> str:
    """One line: stable or not, the poles' lowest damping and fastest time constant, the margins
    (``nc.analyse``'s own, from python-control's ``stability_margins`` on the same response as
    :func:`margins`, which is needed for the crossover frequencies only)."""
    s = pole_summary(ch, in_z)
    verdict = "stable" if ch.stable else "**UNSTABLE**"
    return (f"{channel_label(name)}: {verdict} · poles ζ ≥ {number(s.damping, '.2f')}, fastest τ "
            f"{time_text(s.fastest_s)} · GM {number(ch.gain_margin_db, '.3g', ' dB')}{margin_note(ch.gain_margin_db)} · "
            f"PM {number(ch.phase_margin_deg, '.3g', '°')}")  # fmt: skip


def _pole_text(z: complex) -> str:
    if abs(z.imag) <= _REAL * max(1.0, abs(z)):
        return f"{z.real:.4g}"
    return f"{z.real:.4g}±{abs(z.imag):.4g}j"


def pole_list(ch, in_z: bool) -> str:
    """The poles as text, one of each conjugate pair, slowest (s) or outermost (z) first."""
    p = [z for z in poles(ch, in_z) if z.imag >= -_REAL * max(1.0, abs(z))]
    p.sort(key=(lambda z: -abs(z)) if in_z else (lambda z: -z.real))
    return ", ".join(_pole_text(z) for z in p)


def separation(result) -> tuple[str, bool]:
    """Markdown of the separation rule of sec. 4.3.2 for ``result`` (an ``nc.analyse``
    :class:`~nrotor_core.analysis.Analysis`), and whether it is broken (ratio below 5)."""
    lo, hi = SEPARATION_RULE
    ratio = result.separation_ratio
    rule = (f"Sec. 4.3.2: the slowest eigenvalue of the inner loop should be {lo:g}-{hi:g} times faster than the "
            "fastest eigenvalue of the outer loop (designed as if the inner loop were infinitely fast).")  # fmt: skip
    inner = channel_label(result.separation_inner_from) if result.separation_inner_from else "–"
    outer = channel_label(result.separation_outer_from) if result.separation_outer_from else "–"
    line = (f"Inner/outer separation ratio **{number(ratio, '.3g')}** = slowest inner "
            f"{number(result.separation_inner, '.3g', ' 1/s')} ({inner}) / fastest outer "
            f"{number(result.separation_outer, '.3g', ' 1/s')} ({outer}, design model).")  # fmt: skip
    broken = bool(ratio is not None and np.isfinite(ratio) and ratio < lo)
    if broken:
        line += (f"\n\n⚠ **Separation broken** (below {lo:g}): the inner loop is not fast enough for the outer loop's "
                 "design assumption; slow the outer loop or speed up the inner one (or the motors).")  # fmt: skip
    return f"{line}\n\n{rule}", broken
