"""Estimation tab: sensors (gyro, accelerometer, motion capture), the estimators and their tuning.

Every edit becomes a patch of the preset's ``estimation:`` section
(:mod:`nrotor_core.estimation` documents the fields and their units), so the engine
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
from nrotor_core.estimation import (
    ATTITUDE_ESTIMATORS,
    ATTITUDE_SOURCES,
    LATENCY_RANGE,
    LIMITS,
    MAX_SEED,
    POSITION_ESTIMATORS,
    rms_errors,
)  # fmt: skip

from ..ranges import Limit, add_number, add_slider, configure_slider
from ..state import on_user_change, set_quietly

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
#: the plot window's RMS is shown for these groups, with their units
RMS_UNITS = {"position": ("mm", 1e3), "velocity": ("mm/s", 1e3), "attitude": ("deg", 57.29577951308232),
             "euler_rates": ("deg/s", 57.29577951308232)}  # fmt: skip


class EstimationPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        e = ctx.preset.estimation
        gui.add_markdown(
            "What the controllers see (sec. 4.3.2). With an estimator on, the inner loop runs on the **gyro** and "
            "the outer loop on the **estimate** made from the sensors below; `ideal` gives the true state. "
            "The ghost vehicle in the scene and the dotted lines and error charts of the plots show the estimate."
        )
        self.summary_md = gui.add_markdown("")
        self.rms_md = gui.add_markdown("")

        with gui.add_folder("attitude estimator", expand_by_default=True):
            self.att_est = gui.add_dropdown("attitude estimator (-)", options=ATTITUDE_ESTIMATORS,
                                            initial_value=e.attitude.estimator,
                                            hint="complementary: gyro integration corrected towards the source")  # fmt: skip
            on_user_change(self.att_est, lambda v: self._estimator("attitude", v))
            self.att_src = gui.add_dropdown("roll/pitch source (-)", options=ATTITUDE_SOURCES,
                                            initial_value=e.attitude.source,
                                            hint="what corrects roll and pitch; yaw always from motion capture")  # fmt: skip
            on_user_change(self.att_src, lambda v: self._patch({"attitude": {"source": v}}))
            self.crossover = add_slider(gui, "crossover f_c", crossover_limit(e.gyro.rate_hz),
                                        e.attitude.crossover_hz, fallback=1.0, factor=10.0,
                                        hint="gain k = 2 pi f_c; a constant gyro bias b leaves an error b / k")  # fmt: skip
            on_user_change(self.crossover, self._crossover_changed)

        with gui.add_folder("position estimator", expand_by_default=True):
            self.pos_est = gui.add_dropdown("position estimator (-)", options=POSITION_ESTIMATORS,
                                            initial_value=e.position.estimator,
                                            hint="kalman: [p, v] per axis, corrected by motion capture")  # fmt: skip
            on_user_change(self.pos_est, lambda v: self._estimator("position", v))
            self.q = add_number(gui, "process noise Q", LIMITS["position.process_noise"], e.position.process_noise,
                                step=1e-4, hint="std of the acceleration input per prediction")  # fmt: skip
            on_user_change(self.q, lambda v: self._patch({"position": {"process_noise": float(v)}}))
            self.r = add_number(gui, "measurement noise R", LIMITS["position.measurement_noise"],
                                e.position.measurement_noise, step=1e-6,
                                hint="motion-capture position std the filter assumes")  # fmt: skip
            on_user_change(self.r, lambda v: self._patch({"position": {"measurement_noise": float(v)}}))
            self.use_acc = gui.add_checkbox("accelerometer as input (-)", initial_value=e.position.use_accelerometer,
                                            hint="off: constant-velocity model driven by white acceleration")  # fmt: skip
            on_user_change(self.use_acc, lambda v: self._patch({"position": {"use_accelerometer": bool(v)}}))

        self.sliders = {}  # (sensor, field, axis or None) -> handle
        with gui.add_folder("gyroscope", expand_by_default=False):
            self._rate(gui, "gyro", e.gyro.rate_hz)
            self._noise(gui, "gyro", "noise", e.gyro.noise)
            self._vector(gui, "gyro", "bias", e.gyro.bias)
            self._noise(gui, "gyro", "bias_walk", e.gyro.bias_walk)
        with gui.add_folder("accelerometer", expand_by_default=False):
            self._rate(gui, "accelerometer", e.accelerometer.rate_hz)
            self._noise(gui, "accelerometer", "noise", e.accelerometer.noise)
            self._vector(gui, "accelerometer", "bias", e.accelerometer.bias)
        with gui.add_folder("motion capture", expand_by_default=False):
            self._rate(gui, "mocap", e.mocap.rate_hz)
            self._noise(gui, "mocap", "position_noise", e.mocap.position_noise)
            self._noise(gui, "mocap", "attitude_noise", e.mocap.attitude_noise)
            lo, hi = LATENCY_RANGE
            self.latency = gui.add_slider("latency (samples)", min=lo, max=hi, step=1, initial_value=e.mocap.latency,
                                          hint="each sample arrives this many motion-capture periods late")  # fmt: skip
            on_user_change(self.latency, lambda v: self._patch({"sensors": {"mocap": {"latency": int(v)}}}))
            self.dropout = add_slider(gui, "dropout", DROPOUT_LIMIT, e.mocap.dropout, full=True,
                                      hint="probability that a sample is lost")  # fmt: skip
            on_user_change(self.dropout, lambda v: self._patch({"sensors": {"mocap": {"dropout": float(v)}}}))
        with gui.add_folder("noise seed", expand_by_default=False):
            self.seed = gui.add_number("seed (-)", initial_value=e.seed, min=0, max=MAX_SEED, step=1,
                                       hint="the same seed gives the same noise")  # fmt: skip
            on_user_change(self.seed, lambda v: self._patch({"seed": int(v)}))
        self._last_text = None
        self._last_rms = None
        self._couple(e.gyro.rate_hz, e.attitude.crossover_hz)
        self._enable()
        ctx.syncers.append(self.sync)
        self._update_summary(ctx.preset)

    # ------------------------------------------------------------ building
    def _rate(self, gui, sensor, value):
        h = add_number(gui, f"{sensor} rate", LIMITS["rate_hz"], value, step=1.0,
                       hint="realised as whole plant steps")  # fmt: skip
        if sensor == "gyro":
            self.gyro_rate = h
            on_user_change(h, self._gyro_rate_changed)
        else:
            on_user_change(h, lambda v: self._patch({"sensors": {sensor: {"rate_hz": float(v)}}}))
        self.sliders[(sensor, "rate_hz", None)] = h

    def _noise(self, gui, sensor, name, value):
        key = f"{sensor}.{name}"
        hint = NOISE_HINTS.get(name, "standard deviation of each sample (datasheet density x sqrt(rate))")
        h = add_slider(gui, f"{sensor} {name.replace('_', ' ')}", LIMITS[key], value,
                       fallback=NOISE_FALLBACK[key], factor=4.0, hint=hint)  # fmt: skip
        on_user_change(h, lambda v: self._patch({"sensors": {sensor: {name: float(v)}}}))
        self.sliders[(sensor, name, None)] = h

    def _vector(self, gui, sensor, name, values):
        key = f"{sensor}.{name}"
        hs = []
        for i, axis in enumerate(AXES):
            h = add_slider(gui, f"{sensor} {name} {axis}", LIMITS[key], float(values[i]),
                           fallback=NOISE_FALLBACK[key], factor=4.0)  # fmt: skip
            on_user_change(h, lambda _v: self._patch({"sensors": {sensor: {name: [float(x.value) for x in hs]}}}))
            hs.append(h)
            self.sliders[(sensor, name, i)] = h

    # ------------------------------------------------------------ requests
    def _patch(self, estimation_patch: dict) -> None:
        self.ctx.submitter.patch({"estimation": estimation_patch})

    def _crossover_changed(self, value) -> None:
        self._couple(float(self.gyro_rate.value), float(value))
        self._patch({"attitude": {"crossover_hz": float(value)}})

    def _gyro_rate_changed(self, value) -> None:
        self._couple(float(value), float(self.crossover.value))
        self._patch({"sensors": {"gyro": {"rate_hz": float(value)}}})

    def _couple(self, gyro_rate: float, crossover: float) -> None:
        """Bound each of the two coupled controls by the other's value (module docstring)."""
        self.crossover._nrotor_span["limit"] = crossover_limit(gyro_rate)
        configure_slider(self.crossover, crossover)
        lo = min_gyro_rate(crossover)
        if self.gyro_rate.min != lo:
            self.gyro_rate.min = lo

    def _estimator(self, group: str, value: str) -> None:
        self._enable()
        self._patch({group: {"estimator": value}})

    def _enable(self) -> None:
        """Grey out the tuning of an estimator the dropdowns show as ``ideal`` (it has no effect there)."""
        att_off = self.att_est.value == "ideal"
        pos_off = self.pos_est.value == "ideal"
        for h, off in ((self.att_src, att_off), (self.crossover, att_off), (self.q, pos_off), (self.r, pos_off),
                       (self.use_acc, pos_off)):  # fmt: skip
            if h.disabled != off:
                h.disabled = off

    # ------------------------------------------------------------ showing
    def sync(self, preset) -> None:
        e = preset.estimation
        set_quietly(self.att_est, e.attitude.estimator)
        set_quietly(self.att_src, e.attitude.source)
        set_quietly(self.pos_est, e.position.estimator)
        set_quietly(self.q, e.position.process_noise)
        set_quietly(self.r, e.position.measurement_noise)
        set_quietly(self.use_acc, e.position.use_accelerometer)
        for (sensor, name, axis), h in self.sliders.items():
            value = getattr(getattr(e, sensor), name)
            value = float(value[axis]) if axis is not None else float(value)
            if name == "rate_hz":
                set_quietly(h, value)
            else:
                configure_slider(h, value)
        set_quietly(self.latency, int(e.mocap.latency))
        set_quietly(self.dropout, float(e.mocap.dropout))
        set_quietly(self.seed, int(e.seed))
        self._couple(e.gyro.rate_hz, e.attitude.crossover_hz)
        self._enable()
        self._update_summary(preset)

    def _update_summary(self, preset) -> None:
        e = preset.estimation
        if e.ideal:
            text = "Estimation is **ideal**: the controllers see the true state."
        else:
            m = e.mocap
            delay_ms = 1e3 * m.latency * decimation(m.rate_hz, preset.simulation.dt) * preset.simulation.dt
            text = (f"Attitude: **{e.attitude.estimator}**"
                    + (f" ({e.attitude.source}, f_c = {e.attitude.crossover_hz:g} Hz)"
                       if e.attitude.estimator != "ideal" else "")
                    + f" · position: **{e.position.estimator}** · motion capture {m.rate_hz:g} Hz, "
                    f"latency {m.latency} samples = {delay_ms:.3g} ms")  # fmt: skip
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
            cells = " · ".join(f"{g.replace('_', ' ')} {rms[g] * f:.3g} {u}" for g, (u, f) in RMS_UNITS.items())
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
