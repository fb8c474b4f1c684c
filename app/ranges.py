"""Slider ranges, labels and shown digits from the validation rules (:data:`nrotor_core.validation.LIMITS`).

A control may never offer a value the validation would refuse, so every range is
the field's :class:`~nrotor_core.validation.Limit` (open lower ends are moved in by
one step). Where a Limit is far wider than anything useful on one vehicle (a mass
of up to 1000 kg for a 32 g Crazyflie), the slider shows the part of it around the
preset's value, ``[low, factor x value]``; a value outside it, or loading another
preset, re-centres it.

Units are written in one notation everywhere (:func:`nrotor_core.describe.unit_text`:
``m/s²``, ``kg m²``), and a control shows at least :data:`SIGNIFICANT` significant digits
of its value (viser shows a fixed number of decimals, its ``precision``: 1.66e-5 kg m²
needs eight to read 0.0000166).
"""

from __future__ import annotations

import math

from nrotor_core.describe import unit_text
from nrotor_core.validation import LIMITS, Limit

__all__ = ["LIMITS", "Limit", "add_number", "add_slider", "configure_slider", "decimals", "label", "nice_ceil",
           "show_digits", "span"]  # fmt: skip

#: significant digits every numeric control shows of its value
SIGNIFICANT = 4
#: most decimals a control shows (a value below 10^-(MAX_DECIMALS - SIGNIFICANT) shows fewer digits)
MAX_DECIMALS = 15


def decimals(*values: float) -> int:
    """Decimals that show every one of ``values`` to :data:`SIGNIFICANT` significant digits
    (and a step exactly): 1.66e-5 -> 8, 0.032 -> 5, 500 -> 0."""
    out = 0
    for v in values:
        if v is None or not math.isfinite(v) or v == 0:
            continue
        v = abs(float(v))
        need = SIGNIFICANT - 1 - math.floor(math.log10(v))
        # fewer when the value has fewer digits: 0.5 needs 1, not 4
        while need > 0 and round(v, need - 1) == v:
            need -= 1
        out = max(out, need)
    return min(out, MAX_DECIMALS)


def show_digits(handle, *values: float) -> None:
    """Give a viser slider or number enough decimals for its value and step (and ``values``)."""
    try:
        want = decimals(handle.value, handle.step, *values)
        if handle.precision != want:
            handle.precision = want
    except (AttributeError, TypeError):
        pass


def nice_ceil(x: float) -> float:
    """Smallest of 1, 2, 5 x 10^k that is >= ``x`` (``x > 0``)."""
    if x <= 0 or not math.isfinite(x):
        return 1.0
    exp = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        v = m * 10.0**exp
        if v >= x * (1 - 1e-12):
            return v
    return 10.0 ** (exp + 1)


def _nice_step(width: float, steps: int = 1000) -> float:
    raw = width / steps
    exp = math.floor(math.log10(raw))
    return 10.0**exp


def span(limit: Limit, nominal: float, *, fallback: float = 1.0, factor: float = 4.0,
         full: bool = False) -> tuple[float, float, float]:  # fmt: skip
    """``(low, high, step)`` of a slider for a field with ``limit`` whose usual value is ``nominal``.

    ``full=True`` uses the whole Limit (for narrow ones such as an efficiency in [0, 1]).
    Otherwise the upper end is ``nice_ceil(factor * |nominal|)`` (``nice_ceil(fallback)`` when
    the nominal is 0), clipped to the Limit; a Limit reaching below zero gives a symmetric range.
    """
    if full:
        hi = limit.high
    else:
        basis = abs(nominal) * factor if nominal != 0 else fallback
        hi = min(limit.high, nice_ceil(basis))
    lo = limit.low if limit.low >= 0 or full else max(limit.low, -hi)
    if hi <= lo:  # a nominal below the Limit's lower end: a range from that end up
        hi = min(limit.high, nice_ceil(factor * lo))
    step = _nice_step(hi - lo)
    if limit.low_open and lo <= limit.low:
        lo = limit.low + step
    hi = min(max(hi, lo + step), limit.high)
    return float(lo), float(hi), float(step)


def label(name: str, unit: str) -> str:
    """``"mass (kg)"``, ``"J x (kg m²)"``; a dimensionless field says ``(-)`` so that every control
    shows its unit, in the one notation of :func:`nrotor_core.describe.unit_text`."""
    return f"{name} ({unit_text(unit) if unit else '-'})"


def _clip(value: float, lo: float, hi: float) -> float:
    return min(max(float(value), lo), hi)


def add_slider(gui, name: str, limit: Limit, value: float, *, unit: str | None = None, hint: str | None = None,
               fallback: float = 1.0, factor: float = 4.0, full: bool = False):  # fmt: skip
    """A slider labelled with its unit whose range comes from ``limit`` (see :func:`span`)."""
    lo, hi, step = span(limit, value, fallback=fallback, factor=factor, full=full)
    hi = max(hi, float(value)) if limit.contains(float(value)) else hi
    handle = gui.add_slider(label(name, limit.unit if unit is None else unit), min=lo, max=hi, step=step,
                            initial_value=_clip(value, lo, hi), hint=hint)  # fmt: skip
    handle._nrotor_span = {"limit": limit, "fallback": fallback, "factor": factor, "full": full}
    show_digits(handle)
    return handle


def configure_slider(handle, value: float, *, recentre: bool = True) -> None:
    """Show ``value`` in a slider made by :func:`add_slider`; re-centre its range on it
    (``recentre``, or when the value lies outside the range shown) and give it enough digits."""
    from .state import set_quietly

    opts = getattr(handle, "_nrotor_span", None)
    if opts is None:
        set_quietly(handle, value)
        return
    limit = opts["limit"]
    value = float(value)
    if recentre or not handle.min <= value <= handle.max:
        lo, hi, step = span(limit, value, fallback=opts["fallback"], factor=opts["factor"], full=opts["full"])
        if limit.contains(value):
            hi = max(hi, value)
        if (handle.min, handle.max, handle.step) != (lo, hi, step):
            handle.min, handle.max, handle.step = lo, hi, step
    show_digits(handle, value)
    set_quietly(handle, _clip(value, handle.min, handle.max))


def add_number(gui, name: str, limit: Limit, value: float, *, unit: str | None = None, hint: str | None = None,
               step: float | None = None):  # fmt: skip
    """A number input bounded by ``limit`` (for values over many decades, e.g. LQR weights)."""
    lo = limit.low
    if limit.low_open:
        lo = limit.low + (step or 1e-12)
    handle = gui.add_number(label(name, limit.unit if unit is None else unit), initial_value=_clip(value, lo, limit.high),
                            min=lo, max=limit.high, step=step, hint=hint)  # fmt: skip
    show_digits(handle)
    return handle
