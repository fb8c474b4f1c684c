"""The Robustness tab's picture: a metric over a two-parameter grid as an RGB image (viser has
no heat-map widget; ``gui.add_image`` shows a NumPy array).

:func:`metric_grid` turns a sweep's rows into a ``(n2, n1)`` grid (rows: the second
parameter, columns: the first), :func:`render` colours it: continuous metrics with a
viridis-like map between the grid's finite minimum and maximum, yes/no metrics
(``stable``, ``settles``) green and red. Cells without a value are grey (the metric is
not defined there, or the validation refused the combination), a step response that never
settled is dark red, a crashed flight black. The first parameter grows to the right, the
second **upwards** (row 0 at the bottom, as an axis reads). The current configuration is a
white disc ringed in black at its place between the cells (the colour map never makes
white), the chosen cell a white frame. PNG only: JPEG would smear the marks.
"""

from __future__ import annotations

import math

import numpy as np

#: the metrics the tab offers: column -> (label, yes/no)
METRIC_CHOICES = {
    "settles": ("settles within the flight (2 %), the stable region", True),
    "stable": ("no crash or divergence", True),
    "overshoot_percent": ("overshoot [%]", False),
    "settling_time": ("2 % settling time [s]", False),
    "steady_state_error": ("steady-state error [m or rad]", False),
    "worst_hover_error": ("worst position error [m]", False),
    "peak_thrust_share": ("peak rotor command / thrust_max", False),
    "trim_margin": ("trim margin [N]", False),
}
#: viridis at 0, 0.25, 0.5, 0.75, 1 (its blue channel stays below 170 at the top: never white)
_STOPS = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], float)
GREY = (190, 190, 190)  # no value: not defined, or refused
NEVER = (120, 20, 20)  # never settled
CRASH = (0, 0, 0)  # crashed
YES, NO = (60, 170, 80), (215, 70, 60)
WHITE, BLACK = (255, 255, 255), (0, 0, 0)


def colours(fraction) -> np.ndarray:
    """The colour map at ``fraction`` in [0, 1] (clipped; NaN and inf get the bottom colour): an
    ``(..., 3)`` uint8 array."""
    f = np.asarray(fraction, float)
    f = np.clip(np.where(np.isfinite(f), f, 0.0), 0.0, 1.0) * (len(_STOPS) - 1)  # (no value: coloured later)
    i = np.minimum(f.astype(int), len(_STOPS) - 2)
    w = (f - i)[..., None]
    return np.round(_STOPS[i] * (1.0 - w) + _STOPS[i + 1] * w).astype(np.uint8)


def metric_grid(columns: dict, metric: str, n1: int, n2: int) -> tuple[np.ndarray, np.ndarray]:
    """``(values, crashed)``, both ``(n2, n1)``, from the columns of a sweep over two
    parameters (the second varies fastest, as :func:`nrotor_core.sweep` orders a grid).
    ``settles`` is 1.0 where the flight did not crash and settled, else 0.0; ``stable`` 1.0
    or 0.0; refused combinations are NaN; a flight that did not finish (a stopped sweep) NaN."""
    values = np.full(n1 * n2, np.nan)
    crashed = np.zeros(n1 * n2, bool)
    flights = [int(f) for f in columns["flight"]]
    error = columns.get("error", [""] * len(flights))
    stable = columns["stable"]
    for k, flight in enumerate(flights):
        if error[k]:
            continue
        ok = bool(stable[k])
        crashed[flight] = not ok
        if metric == "stable":
            values[flight] = float(ok)
        elif metric == "settles":
            values[flight] = float(ok and math.isfinite(float(columns["settling_time"][k])))
        else:
            values[flight] = float(columns[metric][k])
    return values.reshape(n1, n2).T, crashed.reshape(n1, n2).T


def value_range(values: np.ndarray) -> tuple[float, float] | None:
    """The finite minimum and maximum of ``values`` (None: no finite value)."""
    finite = values[np.isfinite(values)]
    return (float(finite.min()), float(finite.max())) if finite.size else None


def render(values: np.ndarray, crashed: np.ndarray, *, yes_no: bool, current=None, selected=None,
           cell_px: int = 28) -> np.ndarray:  # fmt: skip
    """The ``(n2 * cell_px, n1 * cell_px, 3)`` uint8 picture of a :func:`metric_grid`.

    ``current``: ``(f1, f2)``, the current configuration in cell units (0 the first value's
    centre, n - 1 the last's; None or outside the grid: not drawn). ``selected``: ``(i1, i2)``,
    the chosen cell (None: none)."""
    n2, n1 = values.shape
    cell = np.empty((n2, n1, 3), np.uint8)
    if yes_no:
        cell[:] = np.where(values[..., None] > 0.5, YES, NO)
    else:
        span = value_range(values)
        lo, hi = span if span else (0.0, 1.0)
        cell[:] = colours((values - lo) / (hi - lo) if hi > lo else np.full(values.shape, 0.5))
        cell[np.isposinf(values)] = NEVER
    cell[np.isnan(values)] = GREY
    cell[crashed] = CRASH
    image = np.repeat(np.repeat(cell[::-1], cell_px, axis=0), cell_px, axis=1)  # row 0 at the bottom
    image[::cell_px, :] = (image[::cell_px, :] * 0.8).astype(np.uint8)  # thin grid lines
    image[:, ::cell_px] = (image[:, ::cell_px] * 0.8).astype(np.uint8)
    h = n2 * cell_px
    if selected is not None:
        i1, i2 = selected
        top, left = (n2 - 1 - i2) * cell_px, i1 * cell_px
        box = image[top : top + cell_px, left : left + cell_px]
        for inset, width, colour in ((0, 3, WHITE), (3, 1, BLACK)):
            inner = box[inset : cell_px - inset, inset : cell_px - inset]
            inner[:width], inner[-width:], inner[:, :width], inner[:, -width:] = colour, colour, colour, colour
    if current is not None:
        f1, f2 = current
        if -0.5 <= f1 <= n1 - 0.5 and -0.5 <= f2 <= n2 - 0.5:
            cx, cy = (f1 + 0.5) * cell_px, h - (f2 + 0.5) * cell_px
            yy, xx = np.mgrid[0:h, 0 : n1 * cell_px]
            d = np.hypot(xx + 0.5 - cx, yy + 0.5 - cy)
            r = 0.32 * cell_px
            image[d <= r + 2.0] = BLACK
            image[d <= r] = WHITE
    return image


def cell_of(value: float, grid) -> float | None:
    """Where ``value`` lies on the evenly spaced ``grid`` in cell units (0: the first value),
    or None (not a number, or a grid of one value that is not ``value``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    g = [float(x) for x in grid]
    if len(g) == 1:
        return 0.0 if math.isclose(v, g[0], rel_tol=1e-9, abs_tol=1e-12) else None
    return (v - g[0]) / (g[1] - g[0])
