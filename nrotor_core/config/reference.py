"""The preset's ``reference:`` section: the reference generator's signals (sec. 3.1.2).

Data and checks only; :func:`nrotor_core.references.reference_values` evaluates them
(with the closed loop's own kernel).

Each channel is one signal (a mapping with a ``type``):

``constant``  ``{type: constant, value: v}``
``step``      ``{type: step, initial: a, final: b, time: t0}``: ``a`` before ``t0``, ``b`` from it on.
``sine``      ``{type: sine, offset: o, amplitude: A, period: T}``: ``o + A sin(2 pi t / T)``.
``sawtooth``  ``{type: sawtooth, offset: o, amplitude: A, period: T}``: rises linearly from
              ``o - A`` to ``o + A`` over each period, then jumps back.

Instead of the four channels, ``waypoints`` gives a timed list
``[{t: 0, x: 0, y: 0, z: 1, yaw: 0}, ...]``: each waypoint holds from its time
until the next (the first from t = 0). Positions in m, yaw in rad, times in s.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field

import numpy as np

from ..errors import PresetError
from ..validation import Limit, check_number, reject_unknown

CHANNELS = ("x", "y", "z", "yaw")
SIGNAL_TYPES = {"constant": 0, "step": 1, "sine": 2, "sawtooth": 3}
_SIGNAL_FIELDS = {
    "constant": ("value",),
    "step": ("initial", "final", "time"),
    "sine": ("offset", "amplitude", "period"),
    "sawtooth": ("offset", "amplitude", "period"),
}
_POSITION = Limit(-1000.0, 1000.0, "m")
_ANGLE = Limit(-100.0, 100.0, "rad")
_TIME = Limit(0.0, 1.0e6, "s")
_PERIOD = Limit(0.0, 1.0e6, "s", low_open=True)
MAX_WAYPOINTS = 1000


def _value_limit(channel: str) -> Limit:
    return _ANGLE if channel == "yaw" else _POSITION


@dataclass(frozen=True)
class Signal:
    """One channel's reference: ``type`` and its parameters (see the module doc)."""

    type: str = "constant"
    params: dict = field(default_factory=lambda: {"value": 0.0})

    def to_dict(self) -> dict:
        return {"type": self.type, **self.params}


def signal_from_dict(data, path: str, channel: str) -> Signal:
    if isinstance(data, bool) or not isinstance(data, (dict, int, float)):
        raise PresetError("must be a number or a mapping with a 'type'", path)
    if not isinstance(data, dict):  # a bare number is a constant
        return Signal("constant", {"value": check_number(data, path, _value_limit(channel))})
    kind = data.get("type", "constant")
    if kind not in SIGNAL_TYPES:
        close = difflib.get_close_matches(str(kind), list(SIGNAL_TYPES), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise PresetError(f"unknown reference type {kind!r}{hint} (allowed: {', '.join(SIGNAL_TYPES)})", f"{path}.type")
    names = _SIGNAL_FIELDS[kind]
    reject_unknown(data, ("type",) + names, path)
    params = {}
    for name in names:
        if name not in data:
            raise PresetError(f"missing required field '{name}' of a {kind} reference", f"{path}.{name}")
        limit = _TIME if name == "time" else _PERIOD if name == "period" else _value_limit(channel)
        if name == "amplitude":
            limit = Limit(0.0, limit.high, limit.unit)
        params[name] = check_number(data[name], f"{path}.{name}", limit)
    return Signal(kind, params)


@dataclass(frozen=True)
class Reference:
    """Reference for x, y, z [m] and yaw [rad]: four signals, or waypoints."""

    x: Signal = Signal()
    y: Signal = Signal()
    z: Signal = Signal("constant", {"value": 1.0})
    yaw: Signal = Signal()
    waypoints: tuple[tuple[float, float, float, float, float], ...] = ()

    def to_dict(self) -> dict:
        if self.waypoints:
            return {"waypoints": [dict(zip(("t", "x", "y", "z", "yaw"), w)) for w in self.waypoints]}
        return {c: getattr(self, c).to_dict() for c in CHANNELS}

    def replace_channel(self, channel: str, signal: Signal) -> "Reference":
        """A copy with one channel changed (waypoints are dropped)."""
        kw = {c: getattr(self, c) for c in CHANNELS}
        kw[channel] = signal
        return Reference(**kw)

    def arrays(self):
        """``(signals (4, 4), waypoints (W, 5))``: the arrays of :func:`nrotor_core.kernels.reference.reference_at`."""
        sig = np.zeros((4, 4))
        for i, c in enumerate(CHANNELS):
            s = getattr(self, c)
            sig[i, 0] = SIGNAL_TYPES[s.type]
            sig[i, 1:1 + len(s.params)] = [s.params[n] for n in _SIGNAL_FIELDS[s.type]]
        wp = np.array(self.waypoints, dtype=float).reshape(-1, 5)
        return sig, wp


def reference_from_dict(data, path: str = "reference") -> Reference:
    """A :class:`Reference` from a preset's ``reference:`` section."""
    if data is None:
        return Reference()
    if not isinstance(data, dict):
        raise PresetError("must be a mapping of channels x, y, z, yaw (or waypoints)", path)
    reject_unknown(data, CHANNELS + ("waypoints",), path)
    if "waypoints" in data:
        extra = [c for c in CHANNELS if c in data]
        if extra:
            raise PresetError(f"give either waypoints or channel signals, not both (found {', '.join(extra)})", path)
        return Reference(waypoints=_waypoints(data["waypoints"], f"{path}.waypoints"))
    kw = {c: signal_from_dict(data[c], f"{path}.{c}", c) for c in CHANNELS if c in data}
    return Reference(**kw)


def _waypoints(data, path):
    if not isinstance(data, list) or not data:
        raise PresetError("must be a non-empty list of {t, x, y, z, yaw}", path)
    if len(data) > MAX_WAYPOINTS:
        raise PresetError(f"at most {MAX_WAYPOINTS} waypoints, got {len(data)}", path)
    out, last = [], -1.0
    for i, w in enumerate(data):
        wpath = f"{path}[{i}]"
        if not isinstance(w, dict):
            raise PresetError("must be a mapping {t, x, y, z, yaw}", wpath)
        reject_unknown(w, ("t", "x", "y", "z", "yaw"), wpath)
        t = check_number(w.get("t", 0.0), f"{wpath}.t", _TIME)
        if t <= last:
            raise PresetError(f"times must increase, got {t:g} s after {last:g} s", f"{wpath}.t")
        last = t
        vals = [check_number(w.get(c, 0.0), f"{wpath}.{c}", _value_limit(c)) for c in CHANNELS]
        out.append((t, *vals))
    return tuple(out)
