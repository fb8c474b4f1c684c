"""What the live charts send to uPlot, without viser: the rows of a window decimated to at most
:data:`MAX_POINTS`, the arrays rounded and sent as float32 (:func:`send_data`), and the value
axis width that shows every tick label whole (:func:`value_axis_size`).

Every update re-sends all arrays (uPlot in viser has no append), so the history is decimated,
and sent as float32: viser's ``data`` setter casts to float64, twice the bytes for digits no
chart shows.

The value axis of every chart is made wide enough for its longest tick label: uPlot's default
50 px clipped the left end of labels such as "-0.004", so negative ticks lost their minus sign.
"""

from __future__ import annotations

import math

import numpy as np

#: points per series of the live charts (a 300 px wide chart: about 2.3 px per segment)
MAX_POINTS = 130


def decimate(n: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ``max_points`` evenly spread samples, always keeping the last one."""
    if n <= max_points:
        return np.arange(n)
    idx = np.linspace(0, n - 1, max_points).round().astype(int)
    return np.unique(idx)


def window_rows(t: np.ndarray, seconds: float, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of the rows of the last ``seconds`` of ``t``, decimated to ``max_points``."""
    start = int(np.searchsorted(t, t[-1] - seconds - 1e-9))
    return start + decimate(len(t) - start, max_points)


def placeholder(k: int) -> tuple:
    """Data of ``k`` arrays that draws nothing (a fresh chart, or one whose run was replaced)."""
    return (np.array([0.0, 1.0]),) + tuple(np.full(2, np.nan) for _ in range(k - 1))


# ------------------------------------------------------------------ value axis width
#: uPlot's value axis (its defaults): tick length and gap from tick to label, minimum width [px]
AXIS_TICK_PX, AXIS_GAP_PX, AXIS_MIN_PX = 10, 5, 50
#: character widths of uPlot's 12 px axis font, rounded up from Chromium's DejaVu Sans [px]
_DIGIT_PX, _SIGN_PX, _POINT_PX = 7.7, 4.4, 3.9
#: the fewest pixels uPlot leaves between value-axis ticks (its ``space``) and the shortest plot
#: height assumed, so the finest tick step is at least the span / _MAX_TICKS
_MAX_TICKS = 8
#: the axis is widened at once, narrowed only when this much narrower (each change redraws the chart) [px]
AXIS_SHRINK_PX = 12


def _nice_step(raw: float) -> tuple[float, int]:
    """uPlot's tick increment (1, 2, 2.5 or 5 x 10^k) at least ``raw``, and its decimals."""
    k = math.floor(math.log10(raw))
    for m, extra in ((1.0, 0), (2.0, 0), (2.5, 1), (5.0, 0), (10.0, 0)):
        step = m * 10.0**k
        if step >= raw * (1 - 1e-12):
            return step, max(0, -k - (1 if m == 10.0 else 0)) + extra
    raise AssertionError("unreachable")


def longest_tick_label(lo: float, hi: float) -> str:
    """The longest value label uPlot can draw on a scale fitted to data in ``[lo, hi]``.

    uPlot formats ticks with ``Intl.NumberFormat`` (thousands grouped, at most 3 decimals) at
    multiples of a step of 1, 2, 2.5 or 5 x 10^k; its auto range pads the data by 10 % and
    rounds out to a step. The longest label has the largest magnitude, the sign if the scale
    has negative values, and the step's decimals.
    """
    span = hi - lo
    if not span > 0:
        span = abs(hi) * 0.2 or 1.0
    step, decimals = _nice_step(span / _MAX_TICKS)
    decimals = min(decimals, 3)
    low, high = lo - 0.1 * span - step, hi + 0.1 * span + step
    magnitude = max(abs(low), abs(high))
    text = f"{magnitude:,.{decimals}f}"
    return ("-" if lo < 0 else "") + text  # uPlot's padding stops at zero for data that does not cross it


def label_width(text: str) -> float:
    """Pixels of ``text`` in uPlot's axis font (rounded up)."""
    return sum(_DIGIT_PX if c.isdigit() else _SIGN_PX if c == "-" else _POINT_PX for c in text)


def value_axis_size(arrays) -> int:
    """Width [px] of a value axis that shows every tick label of ``arrays``' values whole."""
    lo, hi = math.inf, -math.inf
    for a in arrays:
        a = np.asarray(a, dtype=float)
        finite = a[np.isfinite(a)]
        if finite.size:
            lo, hi = min(lo, float(finite.min())), max(hi, float(finite.max()))
    if lo > hi:
        return AXIS_MIN_PX
    width = label_width(longest_tick_label(lo, hi)) + AXIS_TICK_PX + AXIS_GAP_PX + 3
    return max(AXIS_MIN_PX, math.ceil(width))


#: decimals the charts keep: rounding noise (roll and pitch of 1e-14 deg on a vehicle that holds them
#: level) is drawn as the 0 it is, not blown up to the chart's height with axis labels "-0, 0, 0"
DISPLAY_DECIMALS = 9


def send_data(chart, arrays) -> None:
    """``chart.data = arrays``, rounded to :data:`DISPLAY_DECIMALS` and sent as float32 (half the
    bytes of viser's float64; the charts show 3-4 significant digits, and float32 resolves a time
    of 10^4 s to 1 ms).

    viser 1.1's ``GuiUplotHandle.data`` setter casts every array to float64; its client reads
    whatever dtype the binary frame says (``BinaryMessageDecode.ts``: ``<f4`` -> Float32Array),
    and uPlot draws typed arrays alike. So the update is queued as the setter does
    (``_queue_update``), with float32 arrays. Where the handle lacks that, the setter is used.
    """
    # (+ 0.0: no negative zero, which uPlot writes as "-0")
    data = tuple(
        np.ascontiguousarray(np.round(np.asarray(a, dtype=float), DISPLAY_DECIMALS) + 0.0, dtype=np.float32)
        for a in arrays
    )
    impl, queue = getattr(chart, "_impl", None), getattr(chart, "_queue_update", None)
    if impl is None or queue is None or not hasattr(impl, "props"):
        chart.data = data
        return
    if getattr(impl, "removed", False):
        raise RuntimeError("Cannot assign to 'data' on a removed chart.")  # as viser's setter says
    impl.props.data = data
    queue("data", data)
