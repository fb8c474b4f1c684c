"""Estimation tab: sensors (gyro, accelerometer, motion capture), the estimators and their tuning.

Every control is bound to one field of the preset's ``estimation:`` section
(:mod:`app.bindings`; :mod:`nrotor_core.estimation` documents the fields and their units)
and an edit sends that field only (one axis of a bias: ``{"bias": {1: v}}``), so the engine
validates it and swaps it in like any other change. The tab also shows the live RMS
estimation error per state group over the plot window, computed by
:func:`nrotor_core.estimation.rms_errors` from the engine's history.

Two ranges depend on each other (the validator's rule ``crossover_hz < gyro.rate_hz / (2 pi)``):
the crossover slider ends below the current gyro rate's bound and the gyro-rate box starts
above ``2 pi f_c``, so neither offers a value the validator refuses.
"""

from __future__ import annotations

import math

from nrotor_core.control.config import decimation
from nrotor_core.describe import number_text
from nrotor_core.estimation import (
    ATTITUDE_ESTIMATORS,
    ATTITUDE_SOURCES,
    LATENCY_RANGE,
    LIMITS,
    MAX_SEED,
    POSITION_ESTIMATORS,
    rms_errors,
)  # fmt: skip

from ..bindings import change_at
from ..ranges import Limit, configure_slider

#: slider spans for sensor noise when the preset's value is 0 (a realistic upper end per field)
NOISE_FALLBACK = {
    "gyro.noise": 0.05,  # rad/s per sample
    "gyro.bias": 0.05,  # rad/s
    "gyro.bias_walk": 0.005,  # rad/s/sqrt(s)
    "accelerometer.noise": 0.5,  # m/s^2 per sample
    "accelerometer.bias": 0.5,  # m/s^2
    "mocap.position_noise": 0.005,  # m
    "mocap.attitude_noise": 0.02,  # rad
}
#: hints of the noise sliders that are not a per-sample std
NOISE_HINTS = {"bias_walk": "random-walk density of the gyro bias: it moves by bias_walk x sqrt(period) per sample"}
AXES = "xyz"
#: dropout slider: the validator takes [0, 1); a lost sample in a hundred is already noticeable
DROPOUT_LIMIT = Limit(0.0, 0.99, "")
#: where the section's fields are
EST = ("estimation",)
SENSORS = ("estimation", "sensors")
#: the plot window's RMS is shown for these groups, with their units
RMS_UNITS = {"position": ("mm", 1e3), "velocity": ("mm/s", 1e3), "attitude": ("deg", 57.29577951308232),
             "euler_rates": ("deg/s", 57.29577951308232)}  # fmt: skip


class EstimationPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        b = self.bindings = ctx.bindings
        e = b.view.preset.estimation
        gui.add_markdown(
            "What the controllers see (sec. 4.3.2). With an estimator on, the inner loop runs on the **gyro** and "
            "the outer loop on the **estimate** made from the sensors below; `ideal` gives the true state. "
            "The ghost vehicle in the scene and the dotted lines and error charts of the plots show the estimate."
        )
        self.summary_md = gui.add_markdown("")
        self.rms_md = gui.add_markdown("")

        with gui.add_folder("attitude estimator", expand_by_default=True):
            self.att_est = b.dropdown(EST + ("attitude", "estimator"), "attitude estimator", ATTITUDE_ESTIMATORS,
                                      hint="complementary: gyro integration corrected towards the source",
                                      write=lambda v, _view: self._estimator("attitude", v))  # fmt: skip
            self.att_src = b.dropdown(EST + ("attitude", "source"), "roll/pitch source", ATTITUDE_SOURCES,
                                      hint="what corrects roll and pitch; yaw always from motion capture")  # fmt: skip
            self.crossover = b.slider(EST + ("attitude", "crossover_hz"), "crossover f_c", crossover_limit(e.gyro.rate_hz),
                                      fallback=1.0, factor=10.0,
                                      hint="gain k = 2 pi f_c; a constant gyro bias b leaves an error b / k",
                                      write=lambda v, _view: self._crossover_changed(float(v)))  # fmt: skip

        with gui.add_folder("position estimator", expand_by_default=True):
            self.pos_est = b.dropdown(EST + ("position", "estimator"), "position estimator", POSITION_ESTIMATORS,
                                      hint="kalman: [p, v] per axis, corrected by motion capture",
                                      write=lambda v, _view: self._estimator("position", v))  # fmt: skip
            self.q = b.number(EST + ("position", "process_noise"), "process noise Q", LIMITS["position.process_noise"],
                              step=1e-4, hint="std of the acceleration input per prediction")  # fmt: skip
            self.r = b.number(EST + ("position", "measurement_noise"), "measurement noise R",
                              LIMITS["position.measurement_noise"], step=1e-6,
                              hint="motion-capture position std the filter assumes")  # fmt: skip
            self.use_acc = b.checkbox(EST + ("position", "use_accelerometer"), "accelerometer as input",
                                      hint="off: constant-velocity model driven by white acceleration")  # fmt: skip

        self.sliders = {}  # (sensor, field, axis or None) -> handle
        with gui.add_folder("gyroscope", expand_by_default=False):
            self._rate("gyro")
            self._noise("gyro", "noise")
            self._vector("gyro", "bias")
            self._noise("gyro", "bias_walk")
        with gui.add_folder("accelerometer", expand_by_default=False):
            self._rate("accelerometer")
            self._noise("accelerometer", "noise")
            self._vector("accelerometer", "bias")
        with gui.add_folder("motion capture", expand_by_default=False):
            self._rate("mocap")
            self._noise("mocap", "position_noise")
            self._noise("mocap", "attitude_noise")
            lo, hi = LATENCY_RANGE
            self.latency = b.bind(gui.add_slider("latency (samples)", min=lo, max=hi, step=1, initial_value=e.mocap.latency,
                                                 hint="each sample arrives this many motion-capture periods late"),
                                  read=lambda view: int(view.at(SENSORS + ("mocap", "latency"))),
                                  write=lambda v, _view: change_at(SENSORS + ("mocap", "latency"), int(v)))  # fmt: skip
            self.dropout = b.slider(SENSORS + ("mocap", "dropout"), "dropout", DROPOUT_LIMIT, full=True,
                                    hint="probability that a sample is lost")  # fmt: skip
        with gui.add_folder("noise seed", expand_by_default=False):
            self.seed = b.bind(gui.add_number("seed (-)", initial_value=e.seed, min=0, max=MAX_SEED, step=1,
                                              hint="the same seed gives the same noise"),
                               read=lambda view: int(view.at(EST + ("seed",))),
                               write=lambda v, _view: change_at(EST + ("seed",), int(v)))  # fmt: skip
        self._last_text = None
        self._last_rms = None
        b.after(self._after_refresh)
        self._after_refresh(b.view)

    # ------------------------------------------------------------ building
    def _rate(self, sensor):
        write = (lambda v, _view: self._gyro_rate_changed(float(v))) if sensor == "gyro" else None
        h = self.bindings.number(SENSORS + (sensor, "rate_hz"), f"{sensor} rate", LIMITS["rate_hz"], step=1.0,
                                 hint="realised as whole plant steps", write=write)  # fmt: skip
        if sensor == "gyro":
            self.gyro_rate = h
        self.sliders[(sensor, "rate_hz", None)] = h

    def _noise(self, sensor, name):
        key = f"{sensor}.{name}"
        hint = NOISE_HINTS.get(name, "standard deviation of each sample (datasheet density x sqrt(rate))")
        self.sliders[(sensor, name, None)] = self.bindings.slider(
            SENSORS + (sensor, name), f"{sensor} {name.replace('_', ' ')}", LIMITS[key], fallback=NOISE_FALLBACK[key],
            factor=4.0, hint=hint)  # fmt: skip

    def _vector(self, sensor, name):
        key = f"{sensor}.{name}"
        for i, axis in enumerate(AXES):  # one element each: {"bias": {1: v}}
            self.sliders[(sensor, name, i)] = self.bindings.slider(
                SENSORS + (sensor, name, i), f"{sensor} {name} {axis}", LIMITS[key], fallback=NOISE_FALLBACK[key],
                factor=4.0)  # fmt: skip

    # ------------------------------------------------------------ requests
    def _crossover_changed(self, value: float) -> dict:
        self._couple(float(self.gyro_rate.value), value)
        return change_at(EST + ("attitude", "crossover_hz"), value)

    def _gyro_rate_changed(self, value: float) -> dict:
        self._couple(value, float(self.crossover.value))
        return change_at(SENSORS + ("gyro", "rate_hz"), value)

    def _couple(self, gyro_rate: float, crossover: float) -> None:
        """Bound each of the two coupled controls by the other's value (module docstring)."""
        limit = crossover_limit(gyro_rate)
        if self.crossover._nrotor_span["limit"] != limit:
            self.crossover._nrotor_span["limit"] = limit
            configure_slider(self.crossover, crossover)
        lo = min_gyro_rate(crossover)
        if self.gyro_rate.min != lo:
            self.gyro_rate.min = lo

    def _estimator(self, group: str, value: str) -> dict:
        self._enable()
        return change_at(EST + (group, "estimator"), value)

    def _enable(self) -> None:
        """Grey out the tuning of an estimator the dropdowns show as ``ideal`` (it has no effect there)."""
        att_off = self.att_est.value == "ideal"
        pos_off = self.pos_est.value == "ideal"
        for h, off in ((self.att_src, att_off), (self.crossover, att_off), (self.q, pos_off), (self.r, pos_off),
                       (self.use_acc, pos_off)):  # fmt: skip
            if h.disabled != off:
                h.disabled = off

    # ------------------------------------------------------------ showing
    def _after_refresh(self, view) -> None:
        self._couple(float(self.gyro_rate.value), float(self.crossover.value))
        self._enable()
        self._update_summary(view.preset)

    def sync(self, preset) -> None:
        """Show the engine's configuration now (every control of the dashboard)."""
        self.ctx.sync_all(preset)

    def _update_summary(self, preset) -> None:
        e = preset.estimation
        if e.ideal:
            text = "Estimation is **ideal**: the controllers see the true state."
        else:
            m = e.mocap
            delay_ms = 1e3 * m.latency * decimation(m.rate_hz, preset.simulation.dt) * preset.simulation.dt
            text = (f"Attitude: **{e.attitude.estimator}**"
                    + (f" ({e.attitude.source}, f_c = {number_text(e.attitude.crossover_hz)} Hz)"
                       if e.attitude.estimator != "ideal" else "")
                    + f" · position: **{e.position.estimator}** · motion capture {number_text(m.rate_hz)} Hz, "
                    f"latency {m.latency} samples = {number_text(delay_ms, 3)} ms")  # fmt: skip
        if text != self._last_text:
            self._last_text = text
            self.summary_md.content = text

    def tick(self, preset, hist: dict | None) -> None:
        """Summary and the plot window's RMS estimation error (a few times a second)."""
        self._update_summary(preset)
        if preset.estimation.ideal:
            text = "RMS estimation error: none (ideal estimation)."
        elif not hist or hist.get("estimate") is None or len(hist.get("t", ())) == 0:
            return
        else:
            rms = rms_errors(hist["state"], hist["estimate"])
            cells = " · ".join(
                f"{g.replace('_', ' ')} {number_text(rms[g] * f, 3)} {u}" for g, (u, f) in RMS_UNITS.items()
            )
            span_s = float(hist["t"][-1] - hist["t"][0])
            text = f"RMS estimation error over the last {span_s:.0f} s: {cells}"
        if text != self._last_rms:
            self._last_rms = text
            self.rms_md.content = text


def _below(x: float) -> float:
    """A round number strictly below ``x > 0`` (three significant digits)."""
    q = 10.0 ** (math.floor(math.log10(x)) - 2)
    v = math.floor(x / q) * q
    return v - q if v >= x else v


def crossover_limit(gyro_rate_hz: float) -> Limit:
    """The crossover's range for a gyro at ``gyro_rate_hz``: ``(0, min(100, rate / (2 pi))``, the upper end
    moved below the validator's strict bound (``k = 2 pi f_c`` times the gyro period below 1)."""
    base = LIMITS["attitude.crossover_hz"]
    return Limit(base.low, min(base.high, _below(gyro_rate_hz / (2.0 * math.pi))), base.unit, low_open=True)


def min_gyro_rate(crossover_hz: float) -> float:
    """The lowest whole gyro rate [Hz] that keeps ``crossover_hz < rate / (2 pi)``."""
    return max(LIMITS["rate_hz"].low, float(math.floor(2.0 * math.pi * crossover_hz) + 1))
