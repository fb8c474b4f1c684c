"""The preset's ``reference:`` section: the reference generator's signals (sec. 3.1.2).

Data and checks only; :func:`nrotor_core.references.reference_values` evaluates them
(with the closed loop's own kernel).

Each channel is one signal (a mapping with a ``type``):

``constant``  ``{type: constant, value: v}``
``step``      ``{type: step, initial: a, final: b, time: t0}``: ``a`` before ``t0``, ``b`` from it on.
``sine``      ``{type: sine, offset: o, amplitude: A, period: T}``: ``o + A sin(2 pi t / T)``.
``sawtooth``  ``{type: sawtooth, offset: o, amplitude: A, period: T}``: rises linearly from
              ``o - A`` to ``o + A`` over each period, then jumps back.
``square``    ``{type: square, offset: o, amplitude: A, period: T, duty: 0.5}``: ``o + A`` for
              the first ``duty`` of each period (from t = 0), ``o - A`` for the rest: a step of
              ``2 A`` every ``duty T`` and ``(1 - duty) T`` s, repeating.
``steps``     ``{type: steps, values: [v0, v1, ...], hold: h, start: 0.0, initial: v}``: ``v0``
              from ``start`` for ``h`` s, then ``v1`` ..., and after the last value again ``v0``
              (a periodic sequence of steps, period ``len(values) h``); ``initial`` before
              ``start`` (default: the last value, so the first step is like every other).

Instead of the four channels, ``waypoints`` gives a timed list
``[{t: 0, x: 0, y: 0, z: 1, yaw: 0}, ...]``: each waypoint holds from its time
until the next (the first from t = 0). Positions in m, yaw in rad, times in s.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field

import numpy as np

from ..errors import PresetError
from ..validation import Limit, check_number, describe_value, reject_unknown

CHANNELS = ("x", "y", "z", "yaw")
SIGNAL_TYPES = {"constant": 0, "step": 1, "sine": 2, "sawtooth": 3, "square": 4, "steps": 5}
#: most values of a ``steps`` sequence
MAX_STEPS = 32
#: columns of the kernel's signal table: type, 4 parameters; for ``steps``: type, start,
#: hold, n, initial, then the values
SIGNAL_COLUMNS = 5 + MAX_STEPS
_POSITION = Limit(-1000.0, 1000.0, "m")
_ANGLE = Limit(-100.0, 100.0, "rad")
_TIME = Limit(0.0, 1.0e6, "s")
_PERIOD = Limit(0.0, 1.0e6, "s", low_open=True)
_DUTY = Limit(0.0, 1.0, "", low_open=True)
MAX_WAYPOINTS = 1000
_REQUIRED = object()
#: per type: (field, kind, default); kind "value" is in the channel's unit
_SIGNAL_FIELDS = {
    "constant": (("value", "value", _REQUIRED),),
    "step": (("initial", "value", _REQUIRED), ("final", "value", _REQUIRED), ("time", "time", _REQUIRED)),
    "sine": (("offset", "value", _REQUIRED), ("amplitude", "amplitude", _REQUIRED), ("period", "period", _REQUIRED)),
    "sawtooth": (("offset", "value", _REQUIRED), ("amplitude", "amplitude", _REQUIRED),
                 ("period", "period", _REQUIRED)),
    "square": (("offset", "value", _REQUIRED), ("amplitude", "amplitude", _REQUIRED), ("period", "period", _REQUIRED),
               ("duty", "duty", 0.5)),
    "steps": (("values", "values", _REQUIRED), ("hold", "period", _REQUIRED), ("start", "time", 0.0),
              ("initial", "value", None)),
}  # fmt: skip


def _value_limit(channel: str) -> Limit:
    return _ANGLE if channel == "yaw" else _POSITION


@dataclass(frozen=True)
class Signal:
    """One channel's reference: ``type`` and its parameters (see the module doc)."""

    type: str = "constant"
    params: dict = field(default_factory=lambda: {"value": 0.0})

    def to_dict(self) -> dict:
        return {"type": self.type, **{k: list(v) if isinstance(v, tuple) else v for k, v in self.params.items()}}

    def row(self) -> np.ndarray:
        """The kernel's row for this signal (:data:`SIGNAL_COLUMNS` numbers)."""
        out = np.zeros(SIGNAL_COLUMNS)
        out[0] = SIGNAL_TYPES[self.type]
        p = self.params
        if self.type == "steps":
            values = p["values"]
            out[1:5] = p["start"], p["hold"], len(values), p["initial"]
            out[5 : 5 + len(values)] = values
        else:
            names = [name for name, _kind, _default in _SIGNAL_FIELDS[self.type]]
            out[1 : 1 + len(names)] = [p[n] for n in names]
        return out

    def step_times(self, t_end: float) -> list[float]:
        """The times in ``[0, t_end]`` at which this signal steps (jumps), in order."""
        p = self.params
        if self.type == "step":
            return [p["time"]] if p["time"] <= t_end and p["final"] != p["initial"] else []
        if self.type == "square":
            out, k = [], 0
            while True:
                for t in (k * p["period"], (k + p["duty"]) * p["period"]):
                    if t > t_end:
                        return out
                    if t > 0.0 and p["amplitude"] > 0.0 and p["duty"] < 1.0:
                        out.append(t)
                k += 1
        if self.type == "steps":
            values, hold, start = p["values"], p["hold"], p["start"]
            out, k, previous = [], 0, p["initial"]
            while start + k * hold <= t_end:
                value = values[k % len(values)]
                if value != previous:
                    out.append(start + k * hold)
                previous, k = value, k + 1
            return out
        return []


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
    fields = _SIGNAL_FIELDS[kind]
    reject_unknown(data, ("type",) + tuple(name for name, _k, _d in fields), path)
    value_limit = _value_limit(channel)
    limits = {"value": value_limit, "amplitude": Limit(0.0, value_limit.high, value_limit.unit), "time": _TIME,
              "period": _PERIOD, "duty": _DUTY}  # fmt: skip
    params = {}
    for name, what, default in fields:
        fpath = f"{path}.{name}"
        if name not in data:
            if default is _REQUIRED:
                raise PresetError(f"missing required field '{name}' of a {kind} reference", fpath)
            params[name] = default
        elif what == "values":
            params[name] = _step_values(data[name], fpath, value_limit)
        else:
            params[name] = check_number(data[name], fpath, limits[what])
    if kind == "steps" and params["initial"] is None:
        params["initial"] = params["values"][-1]
    if kind == "square":
        high, low = params["period"] * params["duty"], params["period"] * (1.0 - params["duty"])
        if high < 1e-6 or 0.0 < low < 1e-6:
            raise PresetError(f"each level must last at least 1 us, got period {params['period']:g} s with duty "
                              f"{params['duty']:g}", f"{path}.duty")  # fmt: skip
    return Signal(kind, params)


def _step_values(value, path, limit) -> tuple:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or not 1 <= len(value) <= MAX_STEPS:
        raise PresetError(f"must be a list of 1 to {MAX_STEPS} values in {limit.describe()}, got "
                          f"{describe_value(value)}", path)  # fmt: skip
    return tuple(check_number(v, f"{path}[{i}]", limit) for i, v in enumerate(value))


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
            return {"waypoints": [dict(zip(("t", "x", "y", "z", "yaw"), w, strict=False)) for w in self.waypoints]}
        return {c: getattr(self, c).to_dict() for c in CHANNELS}

    def replace_channel(self, channel: str, signal: Signal) -> Reference:
        """A copy with one channel changed (waypoints are dropped)."""
        kw = {c: getattr(self, c) for c in CHANNELS}
        kw[channel] = signal
        return Reference(**kw)

    def arrays(self):
        """``(signals (4, SIGNAL_COLUMNS), waypoints (W, 5))``: the arrays of
        :func:`nrotor_core.kernels.reference.reference_at`."""
        sig = np.stack([getattr(self, c).row() for c in CHANNELS])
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


# ------------------------------------------------------------ the repeating standard test
#: default step size of the repeating test per channel [m, m, m, rad] (issue 13: +-0.5 m, +-45 deg)
EXCITATION_AMPLITUDE = {"x": 0.5, "y": 0.5, "z": 0.5, "yaw": 0.7853981633974483}
#: default seconds between its steps
EXCITATION_HOLD = 4.0


def resting_value(reference: Reference, channel: str) -> float:
    """The value a channel's signal holds or swings about: the level the repeating test steps around."""
    if reference.waypoints:
        return reference.waypoints[0][1 + CHANNELS.index(channel)]
    s = getattr(reference, channel)
    p = s.params
    return {"constant": lambda: p["value"], "step": lambda: p["final"], "steps": lambda: p["initial"]}.get(
        s.type, lambda: p["offset"]
    )()


def excitation(reference: Reference, channel: str = "all", amplitude: float | None = None,
               hold: float = EXCITATION_HOLD) -> Reference:  # fmt: skip
    """The repeating standard test (issue 13): steps about each channel's resting value.

    ``channel`` x, y, z or yaw: a square wave ``+-amplitude`` about it, a step every ``hold``
    s; the other channels rest. ``"all"``: each channel in turn (x, y, z, yaw), ``+amplitude``
    for ``hold`` s, then ``-amplitude`` for ``hold`` s, then at rest while the others take
    their turn (a ``steps`` sequence, period ``8 hold``). ``amplitude`` None: the default of
    each channel (:data:`EXCITATION_AMPLITUDE`).
    """
    if channel not in CHANNELS + ("all",):
        raise PresetError(f"must be one of {', '.join(CHANNELS)} or all, got {channel!r}", "channel")
    hold = check_number(hold, "hold", Limit(0.01, 1.0e4, "s"))
    rest = {c: resting_value(reference, c) for c in CHANNELS}
    signals = {c: Signal("constant", {"value": rest[c]}) for c in CHANNELS}
    for i, c in enumerate(CHANNELS if channel == "all" else (channel,)):
        a = EXCITATION_AMPLITUDE[c] if amplitude is None else check_number(amplitude, "amplitude",
                                                                           Limit(0.0, 100.0, ""))  # fmt: skip
        if channel == "all":
            values = [rest[c]] * (2 * len(CHANNELS))
            values[2 * i], values[2 * i + 1] = rest[c] + a, rest[c] - a
            signals[c] = signal_from_dict({"type": "steps", "values": values, "hold": hold, "initial": rest[c]},
                                          f"reference.{c}", c)  # fmt: skip
        else:
            signals[c] = signal_from_dict({"type": "square", "offset": rest[c], "amplitude": a, "period": 2 * hold},
                                          f"reference.{c}", c)  # fmt: skip
    return Reference(**signals)
