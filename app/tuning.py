"""The step-response overlay of the Tuning tab (issue 13), without any viser: what it shows.

The repeating standard test (:func:`nrotor_core.config.reference.excitation`) steps a channel
again and again. :class:`ResponseTracker` reads the engine's history a few times a second,
cuts out every new step response (:func:`nrotor_core.responses.history_step_responses`: aligned
at the step, normalised 0 -> 1, x and y in the heading frame) and says which configuration
flew it: the one in force over the whole response (a response during which the
configuration changed belongs to neither and is dropped). :class:`Overlay` keeps, per channel,
the latest response of each of the last :data:`KEEP` configurations (oldest first)
and up to two pinned ones (the latest drawn bold); each configuration's label says what changed
against the one before (:func:`nrotor_core.describe.describe_change` of the difference).

:func:`chart_series` / :func:`chart_data` lay it all out on one time grid for the uPlot
chart (latest bold, previous faded, pins, the predicted and the suggested response dashed,
the requirement's overshoot limit and 2 % settling band), :func:`table_markdown` writes the
metrics table of :func:`nrotor_core.metrics.normalised_metrics` (rise time, overshoot, 2 %
settling, steady-state error, IAE) with each change against the row before.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import numpy as np

from nrotor_core.config.reference import CHANNELS, EXCITATION_HOLD
from nrotor_core.config.requirements import StepRequirement
from nrotor_core.describe import describe_change, number_text
from nrotor_core.metrics import normalised_metrics
from nrotor_core.responses import StepResponse, history_step_responses

#: configurations kept per channel (the latest and the previous ones)
KEEP = 5
#: the pin slots
PINS = ("A", "B")
#: points of the chart's common time grid
GRID_POINTS = 201
#: channel names as every view shows them: the x and y loops act in the heading frame (Figure 4.3)
CHANNEL_LABELS = {"x": "x (heading frame)", "y": "y (heading frame)", "z": "z", "yaw": "yaw"}
#: preset sections that do not change how a step is flown (the steps come from the reference itself)
NOT_FLOWN = ("name", "version", "description", "reference", "scenario", "requirements")

#: the chart's series after the time axis, in order: name, colour, width, dash
SLOTS = (("latest", "#1f77b4", 3.0, None),
         *((f"previous {i}", f"rgba(31, 119, 180, {a})", 1.5, None) for i, a in ((1, 0.45), (2, 0.32), (3, 0.22),
                                                                                 (4, 0.15))),
         ("pin A", "#ff7f0e", 2.0, None), ("pin B", "#9467bd", 2.0, None),
         ("predicted", "#d62728", 2.0, (6.0, 4.0)), ("suggested", "#2ca02c", 2.0, (2.0, 3.0)),
         ("overshoot limit", "rgba(214, 39, 40, 0.6)", 1.0, (3.0, 3.0)),
         ("settled +2 %", "rgba(44, 160, 44, 0.7)", 1.0, (3.0, 3.0)),
         ("settled -2 %", "rgba(44, 160, 44, 0.7)", 1.0, (3.0, 3.0)))  # fmt: skip
SLOT_INDEX = {name: i + 1 for i, (name, *_rest) in enumerate(SLOTS)}
TRACE_SLOTS = tuple(name for name, *_rest in SLOTS[:9])


# ------------------------------------------------------------------ configurations
def flown_part(data: dict) -> dict:
    """The sections of a preset's plain data (``preset.to_dict()``) that change how a step is flown."""
    return {k: v for k, v in data.items() if k not in NOT_FLOWN}


def config_key(data: dict) -> str:
    """A configuration's identity for the overlay: its flown part as canonical text."""
    return json.dumps(flown_part(data), sort_keys=True, default=str)


def difference(old, new):
    """What ``new`` changes in ``old`` (nested plain data) as a change in the preset format:
    mappings compared key by key, anything else (numbers, lists) whole; None if nothing."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = {}
        for key in new:
            if key not in old:
                out[key] = new[key]
                continue
            sub = difference(old[key], new[key])
            if sub is not None:
                out[key] = sub
        for key in old:
            if key not in new:
                out[key] = None
        return out or None
    return None if old == new else new


def change_text(old: dict | None, new: dict) -> str:
    """What changed from configuration ``old`` to ``new`` (plain data), in words."""
    if old is None:
        return "as flown first"
    diff = difference(flown_part(old), flown_part(new))
    return describe_change("change", diff) if diff else "no change"


def channel_of_change(change: dict) -> str | None:
    """The channel a controller change tunes (a position gain or LQR weights of x, y, z; the
    yaw attitude gains or LQR yaw), or None if it names none."""
    ctrl = change.get("controller") if isinstance(change, dict) else None
    if not isinstance(ctrl, dict):
        return None
    pid, lqr = ctrl.get("pid"), ctrl.get("lqr")
    if isinstance(pid, dict):
        pos = pid.get("position")
        if isinstance(pos, dict):
            for c in ("x", "y", "z"):
                if c in pos:
                    return c
        att = pid.get("attitude")
        if isinstance(att, dict) and "yaw" in att:
            return "yaw"
    if isinstance(lqr, dict):
        for c in CHANNELS:
            if c in lqr:
                return c
    return None


# ------------------------------------------------------------------ traces
@dataclass(frozen=True)
class Trace:
    """One response shown: ``response`` (cut to the window), the configuration it was flown
    with (``key``, ``data``: plain preset data) and ``label``: what changed to make it."""

    channel: str
    response: StepResponse
    key: str
    data: dict
    label: str
    version: int | None = None


def step_window(reference, channel: str, longest: float = EXCITATION_HOLD) -> float:
    """How long a response of ``channel`` to the repeating test ``reference`` is shown and measured [s]:
    the time its steps are held (a square wave's shorter level, a steps sequence's hold), at most
    ``longest``; ``longest`` for any other signal (a single step, waypoints)."""
    if getattr(reference, "waypoints", ()):
        return float(longest)
    signal = getattr(reference, channel)
    p = signal.params
    if signal.type == "square":
        held = p["period"] * min(p["duty"], 1.0 - p["duty"]) if p["duty"] < 1.0 else longest
    elif signal.type == "steps":
        held = p["hold"]
    else:
        held = longest
    return float(min(held, longest))


def windowed(response: StepResponse, window: float) -> StepResponse:
    """``response`` cut to its first ``window`` seconds, metrics measured again over them."""
    keep = response.t <= window + 1e-9
    t, y = response.t[keep], response.y[keep]
    return dataclasses.replace(response, t=t, y=y, metrics=normalised_metrics(t, y))


class Overlay:
    """One channel's traces: the latest response of each of the last :data:`KEEP`
    configurations (oldest first) and the pinned ones (:data:`PINS`)."""

    def __init__(self, channel: str):
        self.channel = channel
        self.traces: list[Trace] = []
        self.pins: dict = dict.fromkeys(PINS)
        self.changes = 0  # bumps with every change of what is shown

    @property
    def latest(self) -> Trace | None:
        return self.traces[-1] if self.traces else None

    def add(self, response: StepResponse, key: str, data: dict, version: int | None = None) -> Trace:
        """A new response: it replaces the latest one of the same configuration, else it starts
        a new trace labelled by what changed against the latest configuration."""
        latest = self.latest
        if latest is not None and latest.key == key:
            trace = dataclasses.replace(latest, response=response, version=version)
            self.traces[-1] = trace
        else:
            trace = Trace(
                self.channel, response, key, data, change_text(latest.data if latest else None, data), version
            )
            self.traces.append(trace)
            del self.traces[:-KEEP]
        self.changes += 1
        return trace

    def pin(self, slot: str) -> Trace | None:
        """Pin the latest trace as ``slot`` (A or B); it stays until unpinned."""
        if slot not in PINS:
            raise ValueError(f"pin slot must be one of {', '.join(PINS)}, got {slot!r}")
        self.pins[slot] = self.latest
        self.changes += 1
        return self.pins[slot]

    def unpin(self, slot: str) -> None:
        self.pins[slot] = None
        self.changes += 1

    def clear(self, *, keep_pins: bool = False) -> None:
        """Forget the traces (and the pins, unless ``keep_pins``)."""
        self.traces.clear()
        if not keep_pins:
            self.pins = dict.fromkeys(PINS)
        self.changes += 1


# ------------------------------------------------------------------ finding responses in a flight
class ResponseTracker:
    """Finds each new step response of the live flight and the configuration that flew it.

    Call :meth:`observe` a few times a second with the simulated time, the configuration
    version flying and its plain data (``preset.to_dict()``; only read when the version is
    new), then :meth:`collect` with the engine's history. A version counts from just after the
    last time the previous one was seen until the last time it was seen itself; versions that
    fly the same (:func:`config_key`) count as one.
    """

    def __init__(self, longest: float = EXCITATION_HOLD):
        self.longest = float(longest)
        self._spans: list = []  # [start (exclusive), last seen, key, data, version]
        self._seen: set = set()
        self._t = -math.inf

    @property
    def read_seconds(self) -> float:
        """How much history :meth:`collect` needs."""
        return 2.0 * self.longest + 2.0

    def reset(self) -> None:
        self._spans.clear()
        self._seen.clear()
        self._t = -math.inf

    def observe(self, t: float, version: int, data_of) -> None:
        """The engine flies ``version`` at simulated time ``t``; ``data_of()`` gives its plain data."""
        if t < self._t:  # a reset or a new run: the history starts again
            self.reset()
        last = self._spans[-1] if self._spans else None
        if last is not None and last[4] == version:
            last[1] = t
        else:
            data = data_of()
            key = config_key(data)
            if last is not None and last[2] == key:
                last[1], last[3], last[4] = t, data, version
            else:
                start = last[1] if last is not None else -math.inf
                self._spans.append([start, t, key, data, version])
                del self._spans[: -(KEEP + 3)]
        self._t = t

    def _flown_by(self, t0: float, t1: float):
        for start, seen, key, data, version in self._spans:
            if start < t0 and t1 <= seen:
                return key, data, version
        return None

    def collect(self, history: dict, windows: dict | None = None) -> list:
        """``[(channel, response, key, data, version)]`` for every step response of ``history``
        that is new, lasted its channel's window (``windows``: channel -> s, default the longest;
        a response cut short by the next step is dropped) and was flown by one configuration;
        each is cut to its window."""
        if history is None or len(history.get("t", ())) < 2:
            return []
        t_end = float(history["t"][-1])
        out = []
        for channel, responses in history_step_responses(history).items():
            window = min(self.longest, (windows or {}).get(channel, self.longest))
            for r in responses:
                mark = (channel, round(r.t0, 6))
                if mark in self._seen or r.t.size < 3:
                    continue
                dt = float(r.t[1] - r.t[0])
                if r.t[-1] < window - 1.5 * dt:  # still coming in, or cut short by another step
                    if r.complete and r.t0 + r.t[-1] < t_end - dt:
                        self._seen.add(mark)
                    continue
                self._seen.add(mark)
                r = windowed(r, window)
                owner = self._flown_by(r.t0, r.t0 + float(r.t[-1]))
                if owner is not None:
                    out.append((channel, r, *owner))
        if len(self._seen) > 4000:
            self._seen = {m for m in self._seen if m[1] > t_end - 4 * self.read_seconds}
        return out


# ------------------------------------------------------------------ the chart
def chart_series(labels: dict, arrays: tuple | None = None):
    """The chart's series (after the time axis) as ``(label, colour, width, dash, show)``: ``labels``
    maps a slot name to its legend text (a slot missing keeps its name); ``show``: the slot has
    data in ``arrays`` (:func:`chart_data`; None: every slot shown). uPlot's auto range takes
    the min and max of every shown series, and those of a series of NaN only are NaN, which
    left the chart without a scale: such a series is hidden."""
    shown = [True] * len(SLOTS) if arrays is None else [bool(np.isfinite(a).any()) for a in arrays[1:]]
    return tuple((labels.get(name, name), colour, width, dash, show)
                 for (name, colour, width, dash), show in zip(SLOTS, shown, strict=True))  # fmt: skip


def grid(window: float) -> np.ndarray:
    return np.linspace(0.0, float(window), GRID_POINTS)


def on_grid(response: StepResponse | None, t: np.ndarray) -> np.ndarray:
    """``response.y`` at the times ``t`` (NaN past its end, or everywhere without a response)."""
    if response is None or response.t.size < 2:
        return np.full(t.size, np.nan)
    return np.interp(t, response.t, response.y, left=np.nan, right=np.nan)


def chart_data(traces: dict, requirement: StepRequirement, window: float) -> tuple:
    """The chart's arrays: the time grid, then per slot of :data:`SLOTS` its trace's response
    (``traces``: slot name -> StepResponse or None) and the requirement's lines: overshoot
    limit ``1 + overshoot/100`` and the 2 % band from the required settling time on."""
    t = grid(window)
    arrays = [t] + [on_grid(traces.get(name), t).astype(np.float32) for name in TRACE_SLOTS]
    limit = np.full(t.size, 1.0 + requirement.overshoot / 100.0, dtype=np.float32)
    after = t >= requirement.settling
    upper = np.where(after, 1.02, np.nan).astype(np.float32)
    lower = np.where(after, 0.98, np.nan).astype(np.float32)
    return (*arrays, limit, upper, lower)


# ------------------------------------------------------------------ the table
METRICS = (("rise_time", "rise (s)", 1.0), ("overshoot_percent", "overshoot (%)", 1.0),
           ("settling_time", "2 % settling (s)", 1.0), ("steady_state_error", "ss error (%)", 100.0),
           ("iae", "IAE (s)", 1.0))  # fmt: skip
#: a cell's change against the row before goes on a line of its own (the plot panel is narrow)
_BR = "<br>"


def verdict(response: StepResponse, requirement: StepRequirement) -> str:
    return "pass" if response.meets(requirement) else "fail"


def _value(m: dict, key: str, factor: float) -> float | None:
    v = m.get(key)
    return None if v is None else float(v) * factor


def _cell(value: float | None, before: float | None) -> str:
    if value is None:  # never rose to 90 %, or never settled within the window
        return "never"
    text = number_text(value, 3)
    if before is not None:
        delta = value - before
        if abs(delta) >= 5e-4 * max(1.0, abs(before)):
            text += f" ({'+' if delta > 0 else '-'}{number_text(abs(delta), 2)})"
    return text


def table_rows(rows: list, requirement: StepRequirement) -> list:
    """``[(name, what changed, cells..., verdict)]`` for ``rows`` of ``(name, label, response, previous)``
    (``previous``: the response this row is compared with, or None)."""
    out = []
    for name, label, response, previous in rows:
        m = response.metrics
        pm = previous.metrics if previous is not None else None
        cells = [_cell(_value(m, k, f), _value(pm, k, f) if pm is not None else None) for k, _h, f in METRICS]
        out.append((name, label, *cells, verdict(response, requirement)))
    return out


def table_markdown(rows: list, requirement: StepRequirement, plain=str) -> str:
    """The metrics table as Markdown, one row per trace (what changed is in the chart's legend);
    ``plain`` escapes text (:func:`app.context.plain`). "ss error": the steady-state error."""
    if not rows:
        return "No step response yet: excite the channel (Reference tab) and wait one step."
    head = "| trace | " + " | ".join(h for _k, h, _f in METRICS) + " | req. |"
    lines = [head, "|" + "---|" * (len(METRICS) + 2)]
    for name, _label, *cells, ok in table_rows(rows, requirement):
        mark = ok
        shown = []
        for c in cells:
            value, _sep, delta = c.partition(" (")
            shown.append(plain(value) + (_BR + plain("(" + delta) if delta else ""))
        lines.append(f"| {plain(name)} | " + " | ".join(shown) + f" | {mark} |")
    return "\n".join(lines)
