"""Analysis tab: the linearised closed loop of the configuration flying now, per channel.

A channel dropdown; for the chosen channel a pole map (uPlot scatter: the s-plane, or the
z-plane with the unit circle when the channel's loop is sampled; the previous configuration's
poles faded) and the loop's Bode plot (magnitude in dB and phase in degrees over a log
frequency axis) with the gain and phase margins drawn at their crossovers; the
inner/outer separation rule of sec. 4.3.2 with a warning when it is broken; and the step
metrics of the last step. The numbers come from ``nc.analyse`` (run by
:mod:`app.background`, never in a GUI callback or the simulation thread) and are turned
into arrays and texts by :mod:`app.analysis_view`; this module only shows them.

``listeners`` (callables of ``(analysis, preset)``) run after each new analysis is shown:
the Controller tab's one-line summaries.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading

import numpy as np
import viser

from .. import analysis_view as av
from ..uplot_data import value_axis_size

log = logging.getLogger("nrotor-lab")

SEPARATION_WARNING = av.SEPARATION_RULE[0]
NOW, BEFORE, BOUNDARY = "#1f77b4", "rgba(120, 120, 120, 0.45)", "#999999"
MARGIN = "#d62728"


def _fmt(x, spec=".3g", unit=""):
    if x is None:
        return "–"
    try:
        xf = float(x)
    except (TypeError, ValueError):
        return str(x)
    if math.isinf(xf):
        return "∞"
    if math.isnan(xf):
        return "–"
    return f"{xf:{spec}}{unit}"


def format_analysis(result) -> str:
    """Markdown of an ``nc.analyse`` result's verdict: stable or not, and its note."""
    lines = [f"Closed loop: {'**stable**' if result.stable else '**UNSTABLE**'} "
             f"(spectral radius of the sampled loop {result.spectral_radius:.6g})."]  # fmt: skip
    if getattr(result, "note", ""):
        lines.append(f"\n{result.note}.")
    return "\n".join(lines)


def format_steps(metrics: dict, window_s: float) -> str:
    """Markdown of the step metrics per channel (``{channel: channel_metrics dict or None}``)."""
    lines = [f"Last step per channel (history of the last {window_s:g} s; 'step to' in the Reference tab):", ""]
    for name, m in metrics.items():
        unit = "rad" if name == "yaw" else "m"
        label = av.channel_label(name)
        if not m or not m.get("step"):
            rms = _fmt(m.get("rms_error") if m else None, ".3g", f" {unit}")
            lines.append(f"- **{label}**: no single step · RMS tracking error {rms}")
            continue
        settling = _fmt(m["settling_time"], ".3g", " s") if m["settling_time"] is not None else "not settled yet"
        lines.append(
            f"- **{label}**: step {_fmt(m['step_size'], '+.3g', ' ' + unit)} at {m['step_time']:.2f} s · "
            f"rise {_fmt(m['rise_time'], '.3g', ' s')} · overshoot {_fmt(m['overshoot_percent'], '.3g', ' %')} · "
            f"settling (2 %) {settling} · steady-state error {_fmt(m['steady_state_error'], '.3g', ' ' + unit)} · "
            f"RMS {_fmt(m['rms_error'], '.3g', ' ' + unit)}"
        )  # fmt: skip
    return "\n".join(lines)


def _points(label, color):
    """Points only: the line between them is transparent (NaN is no gap in a typed array: uPlot
    would join the points across it)."""
    return viser.uplot.Series(label=label, stroke="rgba(0, 0, 0, 0)", width=1.0,
                              points={"show": True, "size": 7.0, "fill": color, "stroke": color})  # fmt: skip


def _line(label, color, *, dash=None, width=1.0, span=False):
    s = viser.uplot.Series(label=label, stroke=color, width=width, spanGaps=span)
    if dash:
        s["dash"] = dash
    return s


def pole_series(in_z: bool) -> tuple:
    axis = viser.uplot.Series(label="Re")
    if in_z:
        return (axis, _points("poles (Im)", NOW), _points("previous", BEFORE),
                _line("unit circle", BOUNDARY, span=True), _line("unit circle", BOUNDARY, span=True))  # fmt: skip
    return (axis, _points("poles (Im, 1/s)", NOW), _points("previous", BEFORE),
            _line("Re = 0", BOUNDARY, dash=(4.0, 4.0), span=True), _line("Re = 0", BOUNDARY, dash=(4.0, 4.0),
                                                                          span=True))  # fmt: skip


def bode_series(kind: str) -> tuple:
    axis = viser.uplot.Series(label="ω (rad/s)")
    if kind == "magnitude":
        return (axis, _line("|L| (dB)", NOW, width=1.5, span=True), _line("0 dB", BOUNDARY, dash=(4.0, 4.0), span=True),
                _line("gain margin", MARGIN, width=3.0))  # fmt: skip
    return (axis, _line("∠L (deg)", NOW, width=1.5, span=True), _line("-180°", BOUNDARY, dash=(4.0, 4.0), span=True),
            _line("phase margin", MARGIN, width=3.0))  # fmt: skip


def _empty(k: int) -> tuple:
    return (np.array([1.0, 10.0]),) + tuple(np.full(2, np.nan) for _ in range(k - 1))


LOG_X = {"x": viser.uplot.Scale(time=False, auto=True, distr=3, log=10)}
LINEAR_X = {"x": viser.uplot.Scale(time=False, auto=True)}


def fixed_scales(x_range, y_range, *, log_x: bool = False) -> dict:
    """Scales with the ranges given (see :func:`app.analysis_view.padded_range` for why not uPlot's)."""
    x = viser.uplot.Scale(time=False, auto=False, range=tuple(map(float, x_range)))
    if log_x:
        x["distr"], x["log"] = 3, 10
    return {"x": x, "y": viser.uplot.Scale(auto=False, range=tuple(map(float, y_range)))}


def _show(chart, data, scales, axis_sizes: dict, key: str) -> None:
    """New data for ``chart`` with its ``scales`` (sent only when they change) and a value axis
    wide enough for its labels."""
    if chart.scales != scales:
        chart.scales = scales
    size = value_axis_size(data[1:])
    if axis_sizes.get(key) != size:
        axis_sizes[key] = size
        chart.axes = (viser.uplot.Axis(), viser.uplot.Axis(size=float(size)))
    chart.data = data


class AnalysisPanel:
    def __init__(self, ctx):
        gui = ctx.gui
        self._atomic = getattr(ctx.server, "atomic", contextlib.nullcontext)
        self._lock = threading.RLock()
        self.listeners: list = []
        self.result = None  # the analysis shown
        self.previous = None  # the one before it (faded poles)
        self.preset = None
        self.version = None  # configuration version of the analysis shown (tests, benchmark)
        self.shown = 0  # analyses shown so far
        self.separation_broken = False
        self._axis_sizes: dict = {}
        self.analysis_md = gui.add_markdown("analysis: computing...")
        self.separation_md = gui.add_markdown("")
        labels = tuple(av.channel_label(n) for n in av.CHANNELS)
        self.channel = gui.add_dropdown("channel (-)", options=labels, initial_value=labels[0],
                                        hint="the loop shown below; x and y act in the heading frame")  # fmt: skip
        self.channel_md = gui.add_markdown("")
        self.in_z = True
        self.poles = gui.add_uplot(_empty(5), pole_series(True), title="pole map", aspect=1.0, scales=LINEAR_X)
        self.magnitude = gui.add_uplot(_empty(4), bode_series("magnitude"), title="Bode magnitude", aspect=1.8,
                                       scales=LOG_X)  # fmt: skip
        self.phase = gui.add_uplot(_empty(4), bode_series("phase"), title="Bode phase", aspect=1.8, scales=LOG_X)
        self.steps_md = gui.add_markdown("")
        self.channel.on_update(lambda _e: self._draw())

    # ------------------------------------------------------------ from the background thread
    def show_analysis(self, text: str) -> None:
        """A text instead of an analysis (unavailable, or an error): the charts are emptied."""
        with self._lock:
            self.result = None
            self._set(self.analysis_md, text)
            self._set(self.separation_md, "")
            self._set(self.channel_md, "")
            self.poles.data = _empty(len(self.poles.series))
            self.magnitude.data = _empty(4)
            self.phase.data = _empty(4)

    def show_result(self, result, preset, version=None, elapsed_s: float | None = None) -> None:
        """Show a new ``nc.analyse`` ``result`` of ``preset`` (the one shown so far becomes 'previous')."""
        with self._lock:
            if self.result is not None:
                self.previous = self.result
            self.result, self.preset, self.version = result, preset, version
            self._draw()
            text, broken = av.separation(result)
            self._set(self.separation_md, text)
            took = f" Computed in {elapsed_s * 1e3:.0f} ms" if elapsed_s is not None else ""
            of = f" for configuration {version}." if version is not None else "."
            # last: the text that names the configuration is there once everything of it is
            self._set(self.analysis_md, format_analysis(result) + (f"\n\n{took.strip()}{of}" if took else ""))
            self.shown += 1
            self.separation_broken = broken
        for fn in list(self.listeners):
            try:
                fn(result, preset)
            except Exception:
                log.exception("showing the analysis elsewhere failed")

    def show_steps(self, text: str) -> None:
        self._set(self.steps_md, text)

    # ------------------------------------------------------------ drawing the chosen channel
    @property
    def channel_name(self) -> str:
        return av.channel_of_label(self.channel.value)

    def _draw(self) -> None:
        with self._lock:
            result, preset = self.result, self.preset
            if result is None:
                return
            name = self.channel_name
            ch = result.channels.get(name)
            if ch is None:
                self._set(self.channel_md, f"**{av.channel_label(name)}**: not a channel of this configuration "
                                           f"({result.note or 'left out'}).")  # fmt: skip
                self.poles.data = _empty(len(self.poles.series))
                self.magnitude.data = _empty(4)
                self.phase.data = _empty(4)
                return
            in_z = av.discrete(preset, name)
            before = self.previous.channels.get(name) if self.previous is not None else None
            m = av.margins(ch)
            mag, ph = av.bode(ch, m)
            plane = (f"z-plane, sampled every {av.time_text(ch.sample_time)}; stable inside the unit circle" if in_z
                     else "s-plane (1/s); stable left of Re = 0")  # fmt: skip
            self._set(self.channel_md, f"**{av.summary_line(name, ch, in_z)}**\n\n"
                                       f"Poles ({'z' if in_z else '1/s'}): {av.pole_list(ch, in_z)}")  # fmt: skip
            label = av.channel_label(name)
            data = av.pole_map(ch, before, in_z)
            x_range, y_range = av.square_ranges(data)
            with self._atomic():
                if in_z != self.in_z:
                    self.in_z = in_z
                    self.poles.series = pole_series(in_z)
                self.poles.title = f"{label}: pole map, {plane}; previous configuration faded"
                _show(self.poles, data, fixed_scales(x_range, y_range), self._axis_sizes, "poles")
            gm = "no phase crossover" if m.w_phase is None else (
                f"gain margin {m.gain_db:.3g} dB at {m.w_phase:.3g} rad/s{av.margin_note(m.gain_db)}")  # fmt: skip
            pm = "no gain crossover" if m.w_gain is None else f"phase margin {m.phase_deg:.3g}° at {m.w_gain:.3g} rad/s"
            w_range = (10.0 ** math.floor(math.log10(float(mag[0][0])) + 1e-9), float(mag[0][-1]))
            with self._atomic():
                self.magnitude.title = f"{label}: loop |L| (dB); {gm}"
                _show(self.magnitude, mag, fixed_scales(w_range, av.padded_range(mag[1:]), log_x=True),
                      self._axis_sizes, "magnitude")  # fmt: skip
            with self._atomic():
                self.phase.title = f"{label}: loop phase (deg); {pm}"
                _show(self.phase, ph, fixed_scales(w_range, av.padded_range(ph[1:]), log_x=True), self._axis_sizes,
                      "phase")  # fmt: skip

    @staticmethod
    def _set(md, text: str) -> None:
        if md.content != text:
            md.content = text
