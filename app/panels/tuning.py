"""Tuning tab (issue 13): compare with before, predict ahead, requirements and a suggestion.

The chart lives in the plot panel's **Step responses** tab (left), so that it stays in view
while a gain is dragged in the Controller tab; this tab holds the pins, the requirements and
the suggestion. What is shown is computed in :mod:`app.tuning` (no viser there):

* every step of the repeating test (Reference tab: 'excite ...') is cut out, aligned at the
  step and normalised 0 -> 1 (:class:`app.tuning.ResponseTracker`); the latest configuration's
  response bold, the previous ones faded (the last 5), pins A and B until unpinned, each
  labelled with what changed, and a table of rise time, overshoot, 2 % settling, steady-state
  error and IAE with the change against the row before;
* while a gain is dragged or typed, before it is applied, the standard step is flown with
  the candidate value (:func:`nrotor_core.prediction.predict_step`, in a background worker:
  the latest candidate wins) and drawn dashed;
* the requirements (overshoot %, 2 % settling s per channel: the preset's ``requirements:``,
  bound like every control so that a saved preset keeps them) are drawn as lines, each trace
  marked pass or fail; 'Suggest gains' searches the channel's gains
  (:func:`nrotor_core.tuning.suggest_gains`, in a niced child process: :mod:`app.robustness_job`), shows the result as a
  ghost with its metrics and applies it only when 'Apply suggestion' is pressed.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections import deque
from dataclasses import dataclass

import viser

from nrotor_core.changes import apply_change
from nrotor_core.config.reference import CHANNELS, EXCITATION_HOLD
from nrotor_core.config.requirements import LIMITS as REQUIREMENT_LIMITS
from nrotor_core.describe import describe_change
from nrotor_core.errors import NRotorError
from nrotor_core.prediction import predict_step
from nrotor_core.responses import StepResponse

from ..context import plain
from ..robustness_job import SweepProcess
from ..tuning import (
    CHANNEL_LABELS,
    PINS,
    Overlay,
    ResponseTracker,
    channel_of_change,
    chart_data,
    chart_series,
    config_key,
    step_window,
    table_markdown,
    verdict,
)  # fmt: skip
from ..tuning_jobs import LatestWorker
from ..uplot_data import send_data

log = logging.getLogger("nrotor-lab")

#: the sections a previewed edit must touch to be worth a prediction
FLOWN_SECTIONS = ("controller", "vehicle", "estimation")
#: seconds the suggestion's search may take: suggest_gains stops after the generation that passes
#: it, which took up to 2.4 s more on the shared 2-core box (load 16; target: shown within 10 s)
SUGGEST_BUDGET_S = 7.0
#: longest legend text of a trace [characters]
LEGEND_CHARS = 64


@dataclass(frozen=True)
class Ghost:
    """A predicted response: what it flies (``label``, the candidate's ``key``) and when the edit came."""

    label: str
    response: StepResponse | None
    key: str | None
    event_at: float
    error: str | None = None


def _short(text: str) -> str:
    text = text.replace("controller: ", "").replace("PID ", "")
    return text if len(text) <= LEGEND_CHARS else text[: LEGEND_CHARS - 1] + "…"


def _series(spec):
    out = [viser.uplot.Series(label="t (s)")]
    for label, stroke, width, dash, show in spec:
        s = viser.uplot.Series(label=label, stroke=stroke, width=width, show=show)
        if dash is not None:
            s["dash"] = dash
        out.append(s)
    return tuple(out)


class TuningPanel:
    """Made inside the Tuning tab; ``plot_panel``: the plot panel the chart goes in (None: here)."""

    def __init__(self, ctx, plot_panel=None):
        self.ctx = ctx
        gui = ctx.gui
        self.window = EXCITATION_HOLD
        self.overlays = {c: Overlay(c) for c in CHANNELS}
        self.tracker = ResponseTracker(self.window)
        self.ghosts: dict = {}  # channel -> Ghost
        self.suggestion = None  # the nrotor_core.tuning.Suggestion shown, until applied or replaced
        self._child = None  # the niced process the suggestions are searched in (made on first use)
        self._suggestion_key = None
        self._lock = threading.RLock()
        self._shown_series = None
        self._text = ("", "")  # (verdict line, table) drawn next (_text_soon)
        self._text_timer = None
        self._preset_name = ctx.preset.name
        self._requirements = ctx.preset.requirements
        #: (GUI event, chart data sent) perf_counter pairs of the last predictions (benchmark)
        self.ghost_latencies: deque = deque(maxlen=500)
        self.predictor = LatestWorker("nrotor-lab-predict")
        self.suggester = LatestWorker("nrotor-lab-suggest")

        gui.add_markdown("The **Step responses** tab of the plot panel (left) overlays each step of the "
                         "repeating test (Reference tab: *excite ...*) with the ones before the last changes. "
                         "Drag a gain in the Controller tab: its predicted response is drawn dashed before it "
                         "flies.")  # fmt: skip
        self.pins = gui.add_button_group("pins", options=tuple(f"{what} {slot}" for slot in PINS
                                                               for what in ("pin as", "unpin")),
                                         hint="keep the latest response until unpinned")  # fmt: skip
        self.pins.on_click(lambda e: self._pin_clicked(e.target.value))
        b = ctx.bindings
        self.requirements = {}
        with gui.add_folder("requirements", expand_by_default=True):
            gui.add_markdown("Per channel: the largest overshoot and the longest 2 % settling time of a step "
                             "(saved in the preset's `requirements:`).")  # fmt: skip
            for c in CHANNELS:
                with gui.add_folder(CHANNEL_LABELS[c], expand_by_default=c == "x"):
                    self.requirements[c] = (
                        b.number(("requirements", c, "overshoot"), f"{c} overshoot", REQUIREMENT_LIMITS["overshoot"],
                                 step=0.5),
                        b.number(("requirements", c, "settling"), f"{c} settling", REQUIREMENT_LIMITS["settling"],
                                 step=0.05))  # fmt: skip
        with gui.add_folder("suggest gains", expand_by_default=True):
            self.suggest_button = gui.add_button("Suggest gains", hint="search this channel's gains (PID) or Q "
                                                 "weights (LQR) that meet its requirements with the least effort")  # fmt: skip
            self.suggest_button.on_click(lambda _e: self._start_suggestion())
            self.suggest_md = gui.add_markdown("")
            self.apply_button = gui.add_button("Apply suggestion", disabled=True,
                                               hint="fly the suggested gains (nothing is applied before)")  # fmt: skip
            self.apply_button.on_click(lambda _e: self._apply_suggestion())

        where = plot_panel.add_tab("Step responses", viser.Icon.CHART_LINE) if plot_panel is not None else None
        with where if where is not None else contextlib.nullcontext():
            self.channel = gui.add_dropdown("channel (-)", options=tuple(CHANNEL_LABELS.values()),
                                            initial_value=CHANNEL_LABELS["x"])  # fmt: skip
            self.channel.on_update(lambda _e: self.redraw())
            empty = chart_data({}, self._requirements["x"], self.window)
            spec = chart_series({}, empty)
            self.chart = gui.add_uplot(empty, _series(spec),
                                       title="step responses: x (heading frame), normalised", aspect=1.2,
                                       scales={"x": viser.uplot.Scale(time=False, auto=True),
                                               "y": viser.uplot.Scale(auto=True)})  # fmt: skip
            self._shown_series = spec
            self.status_md = gui.add_markdown("")
            self.table_md = gui.add_markdown("")
        b.add_preview(self._preview)
        ctx.syncers.append(self._on_configuration)
        self.redraw()

    # ------------------------------------------------------------ what is selected
    @property
    def selected(self) -> str:
        value = self.channel.value
        return next((c for c, text in CHANNEL_LABELS.items() if text == value), "x")

    def _select(self, channel: str) -> None:
        if self.selected != channel:
            self.channel.value = CHANNEL_LABELS[channel]  # its on_update redraws

    def _window(self, channel: str) -> float:
        """Seconds of a response shown: as long as the repeating test holds its steps (at most 4 s)."""
        return step_window(self.ctx.engine.preset.reference, channel, self.window)

    # ------------------------------------------------------------ the live flight (render loop)
    def tick(self, snap) -> None:
        """Find new step responses in the engine's history (a few times a second)."""
        engine = self.ctx.engine
        cfg = engine.configuration
        if snap is None or snap.config_version != cfg.version:
            return  # a change is being installed: the next tick sees it flying
        if cfg.preset.name != self._preset_name:  # another preset: only the pins stay (compare vehicles)
            self._preset_name = cfg.preset.name
            with self._lock:
                for ov in self.overlays.values():
                    ov.clear(keep_pins=True)
                self.ghosts.clear()
                self.suggestion = None
            self.tracker.reset()
        self.tracker.observe(float(snap.t), cfg.version, cfg.preset.to_dict)
        windows = {c: step_window(cfg.preset.reference, c) for c in CHANNELS}
        new = self.tracker.collect(engine.history(seconds=self.tracker.read_seconds), windows)
        if not new:
            return
        with self._lock:
            for channel, response, key, data, version in new:
                self.overlays[channel].add(response, key, data, version)
                ghost = self.ghosts.get(channel)
                if ghost is not None and ghost.key == key:
                    del self.ghosts[channel]  # flown and measured: the prediction has done its job
        self.redraw()

    def _on_configuration(self, preset) -> None:
        """A new configuration: the requirements' lines and verdicts follow it."""
        if preset.requirements != self._requirements:
            self._requirements = preset.requirements
            self.redraw()

    # ------------------------------------------------------------ pins
    def _pin_clicked(self, option: str) -> None:
        what, slot = option.rsplit(" ", 1)
        (self._pin if what == "pin as" else self._unpin)(slot)

    def _pin(self, slot: str) -> None:
        with self._lock:
            trace = self.overlays[self.selected].pin(slot)
        if trace is None:
            self.ctx.notify("nothing to pin", "no step response of this channel yet")
        self.redraw()

    def _unpin(self, slot: str) -> None:
        with self._lock:
            self.overlays[self.selected].unpin(slot)
        self.redraw()

    # ------------------------------------------------------------ the ghost (predict ahead)
    def _preview(self, change, _handle) -> None:
        """A bound control is being edited (before it is applied): fly its change in the background."""
        if not isinstance(change, dict) or not any(k in change for k in FLOWN_SECTIONS):
            return
        t_event = time.perf_counter()
        channel = channel_of_change(change) or self.selected
        self.predictor.submit(lambda: self._predict(channel, change, t_event))

    def _predict(self, channel: str, change: dict, t_event: float) -> None:
        preset = self.ctx.engine.preset
        latest = self.overlays[channel].latest
        amplitude = latest.response.size if latest is not None else None  # as big as the step last flown
        label = describe_change("change", change)
        try:
            candidate = apply_change(preset, change)
            response = predict_step(candidate, channel, amplitude=amplitude, hold=self._window(channel))
            ghost = Ghost(label, response, config_key(candidate.to_dict()), t_event,
                          None if response is not None else "crashed")  # fmt: skip
        except NRotorError as err:
            ghost = Ghost(label, None, None, t_event, str(err))
        with self._lock:
            self.ghosts[channel] = ghost
        self._select(channel)
        self.redraw()
        self.ghost_latencies.append((t_event, time.perf_counter()))

    # ------------------------------------------------------------ the suggestion
    def _start_suggestion(self) -> None:
        channel = self.selected
        self.suggest_button.disabled = True
        self.apply_button.disabled = True
        self.suggest_md.content = f"Searching gains for {plain(CHANNEL_LABELS[channel])} ..."
        self.suggester.submit(lambda: self._suggest(channel))

    def _suggest(self, channel: str) -> None:
        preset = self.ctx.engine.preset
        t0 = time.perf_counter()

        def progress(flights: int, best: float) -> None:
            state = "met" if best == 0.0 else f"closest misses by {best:.2f}"
            self.suggest_md.content = (f"Searching gains for {plain(CHANNEL_LABELS[channel])}: {flights} flights "
                                       f"in {time.perf_counter() - t0:.1f} s, requirement {plain(state)} ...")  # fmt: skip

        try:
            # in a niced child process (app.robustness_job): the search's batches use every core,
            # and the live engine must get one whenever it asks
            if self._child is None or not self._child.alive:
                self._child = SweepProcess()
            s = self._child.suggest(preset.to_dict(), channel, SUGGEST_BUDGET_S, progress)
            key = config_key(apply_change(preset, s.change).to_dict())
        except (NRotorError, ValueError, EOFError) as err:
            self.suggest_md.content = f"**No suggestion**: {plain(err)}"
            self.suggest_button.disabled = False
            return
        finally:
            self.suggest_button.disabled = False
        with self._lock:
            self.suggestion, self._suggestion_key = s, key
        head = "**Suggested**" if s.meets else "**The requirements cannot be met**"
        self.suggest_md.content = (f"{head} ({s.flights} flights, {s.seconds:.1f} s): {plain(s.message)}. "
                                   f"Gains: {plain(describe_change('change', s.change))}. Shown dotted green; "
                                   "nothing is applied until you press *Apply suggestion*.")  # fmt: skip
        self.apply_button.disabled = False
        self._select(channel)
        self.redraw()

    def _apply_suggestion(self) -> None:
        with self._lock:
            s, key = self.suggestion, self._suggestion_key
            if s is None:
                return
            self.suggestion = None
            # what it flies is now the prediction of the configuration about to fly
            self.ghosts[s.channel] = Ghost(f"suggestion: {describe_change('change', s.change)}", s.response, key,
                                           time.perf_counter())  # fmt: skip
        self.apply_button.disabled = True
        self.ctx.submitter.patch(s.change)
        self.suggest_md.content = f"Applied: {plain(describe_change('change', s.change))}."
        self.redraw()

    # ------------------------------------------------------------ drawing
    def redraw(self) -> None:
        """The chart, the verdict line and the table for the selected channel (any thread)."""
        with self._lock:
            c = self.selected
            ov = self.overlays[c]
            req = self._requirements[c]
            traces, labels, rows = {}, {}, []
            history = ov.traces
            for i, tr in enumerate(history):
                name = "latest" if i == len(history) - 1 else f"previous {len(history) - 1 - i}"
                traces[name] = tr.response
                mark = "✓" if verdict(tr.response, req) == "pass" else "✗"
                labels[name] = f"{name} {mark} {_short(tr.label)}"
                rows.append((name, tr.label, tr.response, history[i - 1].response if i > 0 else None))
            latest = ov.latest.response if ov.latest is not None else None
            for slot in PINS:
                tr = ov.pins[slot]
                if tr is not None:
                    name = f"pin {slot}"
                    traces[name] = tr.response
                    mark = "✓" if verdict(tr.response, req) == "pass" else "✗"
                    labels[name] = f"{name} {mark} {_short(tr.label)}"
                    rows.insert(0, (name, tr.label, tr.response, None))
            ghost = self.ghosts.get(c)
            notes = []
            if ghost is not None and ghost.response is not None:
                traces["predicted"] = ghost.response
                # a fixed legend text: a new label re-creates the chart in the page, new data only redraws it
                labels["predicted"] = "predicted (dashed)"
                notes.append(f"predicted (dashed): {ghost.label}")
                rows.append(("predicted", ghost.label, ghost.response, latest))
            elif ghost is not None:
                notes.append(f"predicted ({ghost.label}): not flown: {ghost.error}")
            s = self.suggestion
            if s is not None and s.channel == c and s.response is not None:
                traces["suggested"] = s.response
                labels["suggested"] = "suggested (dotted)"
                notes.append(f"suggested (dotted): {describe_change('change', s.change)}")
                rows.append(("suggested", describe_change("change", s.change), s.response, latest))
            labels["overshoot limit"] = f"overshoot limit {req.overshoot:g} %"
            labels["settled +2 %"] = f"±2 % after {req.settling:g} s"
            labels["settled -2 %"] = "-2 %"
            data = chart_data(traces, req, self._window(c))
            spec = chart_series(labels, data)
            title = f"step responses: {CHANNEL_LABELS[c]}, normalised"
            with self.ctx.server.atomic():
                if spec != self._shown_series:
                    self.chart.series = _series(spec)
                    self._shown_series = spec
                if self.chart.title != title:
                    self.chart.title = title
                send_data(self.chart, data)  # float32 as built (the setter would send float64: twice the bytes)
            status = (f"Requirement for {CHANNEL_LABELS[c]}: overshoot ≤ {req.overshoot:g} %, 2 % settling ≤ "
                      f"{req.settling:g} s (lines on the chart). Latest: "
                      + ("none yet" if latest is None else verdict(latest, req)) + ".")  # fmt: skip
            status_md = plain(status) + "".join(f"\n\n{plain(n)}" for n in notes)
            self._text_soon(status_md, table_markdown(rows, req, plain))

    #: the verdict line and the table follow the chart after this long [s]: a page renders the
    #: chart's new data in the next frame, and a markdown table re-rendered in the same batch
    #: would hold that frame back (measured in benchmarks/bench_tuning.py)
    TEXT_AFTER_S = 0.06

    def _text_soon(self, status_md: str, table: str) -> None:
        with self._lock:
            self._text = (status_md, table)
            if self._text_timer is not None:
                return
            timer = self._text_timer = threading.Timer(self.TEXT_AFTER_S, self._set_text)
        timer.daemon = True
        timer.start()

    def _set_text(self) -> None:
        with self._lock:
            (status_md, table), self._text_timer = self._text, None
        if self.status_md.content != status_md:
            self.status_md.content = status_md
        if self.table_md.content != table:
            self.table_md.content = table

    def stop(self) -> None:
        with self._lock:
            timer, self._text_timer = self._text_timer, None
        if timer is not None:
            timer.cancel()
        self.predictor.stop()
        self.suggester.stop()
        if self._child is not None:
            self._child.close()
