"""Live plots (viser uPlot): position, attitude, body rates and rotor thrusts; the estimate
and the estimation error per state group (issue 7).

Every update re-sends all arrays (uPlot in viser has no append), so the history is
decimated to at most :data:`MAX_POINTS` per series and updated at about 20 Hz; this
keeps one client's stream near 1 MB/s.

With an estimator on, the position and attitude charts get the estimate as dotted lines
(the charts are rebuilt when estimation is switched on or off, so ideal estimation sends
exactly what it sent before) and the "Estimation" tab's error charts are updated at
``PLOT_HZ / ERROR_EVERY`` with :data:`ERROR_POINTS` points. With ideal estimation the
error charts say so in their title and are not updated at all.
"""

from __future__ import annotations

import contextlib

import numpy as np
import viser

from nrotor_core.estimation import estimation_errors
from nrotor_core.rotation import body_rates_from_euler_rates

MAX_POINTS = 240
#: the error charts: every ERROR_EVERY-th update, at most ERROR_POINTS per series
ERROR_EVERY = 4
ERROR_POINTS = 160
#: the error charts: (title, state columns of the 12-state, unit, factor from SI, series names)
ERROR_CHARTS = (
    ("position", slice(0, 3), "mm", 1e3, ("x", "y", "z")),
    ("velocity", slice(3, 6), "mm/s", 1e3, ("vx", "vy", "vz")),
    ("attitude", slice(6, 9), "deg", 180.0 / np.pi, ("roll", "pitch", "yaw")),
)
WINDOWS = ("5 s", "10 s", "20 s", "30 s")
XYZ = ("#d62728", "#2ca02c", "#1f77b4")
ROTOR_PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                 "#bcbd22", "#17becf")  # fmt: skip
DEG = 180.0 / np.pi


def _pick(hist: dict, *names):
    for name in names:
        if name in hist and hist[name] is not None:
            return np.asarray(hist[name])
    return None


def history_view(hist: dict) -> dict | None:
    """The columns the dashboard plots, from ``Engine.history()`` (``state``, ``reference``,
    ``thrusts``, ``internals``; the plural names of ``SimulationResult`` work too)."""
    t = _pick(hist, "t", "time")
    states = _pick(hist, "states", "state")
    if t is None or states is None or len(t) == 0:
        return None
    n = len(t)
    refs = _pick(hist, "references", "reference")
    thrusts = _pick(hist, "thrusts", "thrust")
    internals = _pick(hist, "internals", "aux")
    rates = _pick(hist, "body_rates", "omega")
    estimate = _pick(hist, "estimate", "estimates")
    return {
        "state": states,
        "estimate": estimate if estimate is not None and len(estimate) == n else None,
        "t": t,
        "position": states[:, 0:3],
        "attitude": states[:, 6:9],
        "body_rates": rates if rates is not None else body_rates_from_euler_rates(states[:, 6:9], states[:, 9:12]),
        "reference": refs if refs is not None else np.full((n, 4), np.nan),
        "rate_reference": internals[:, 0:3] if internals is not None else np.full((n, 3), np.nan),
        "thrusts": thrusts,
    }


def decimate(n: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ``max_points`` evenly spread samples, always keeping the last one."""
    if n <= max_points:
        return np.arange(n)
    idx = np.linspace(0, n - 1, max_points).round().astype(int)
    return np.unique(idx)


def _series(label, stroke, dash=False, width=1.5):
    """A line; ``dash=True`` dashed (references), or a ``(on, off)`` pattern (``DOTTED``: estimates)."""
    s = viser.uplot.Series(label=label, stroke=stroke, width=width)
    if dash:
        s["dash"] = (6.0, 4.0) if dash is True else dash
    return s


DOTTED = (2.0, 3.0)


def _time_axis():
    return viser.uplot.Series(label="t (s)")


class LivePlots:
    """The four charts and the window selector in ``container``; the estimation error charts in
    ``error_container`` (none: no error charts)."""

    def __init__(self, gui, container, n_rotors: int, error_container=None, estimating: bool = False):
        self.gui = gui
        self.container = container  # to add the thrust chart to the right place when rebuilt later
        with container:
            self.window = gui.add_dropdown("window (s)", options=WINDOWS, initial_value="10 s")
            scales = {"x": viser.uplot.Scale(time=False, auto=True)}
            empty = lambda k: tuple(np.zeros(2) for _ in range(k))
            self.estimating = bool(estimating)
            self.position = self._add_position(order=None)
            self.attitude = self._add_attitude(order=None)
            self.rates = gui.add_uplot(
                empty(7),
                (_time_axis(), _series("p (deg/s)", XYZ[0]), _series("q (deg/s)", XYZ[1]), _series("r (deg/s)", XYZ[2]),
                 _series("p ref", XYZ[0], True), _series("q ref", XYZ[1], True), _series("r ref", XYZ[2], True)),
                title="body rates vs reference (deg/s)", scales=scales, aspect=1.6,
            )  # fmt: skip
            self.thrust = None
            self.n_rotors = 0
            self.build_thrust(n_rotors, enter=False)
        self.error_container = error_container
        self.errors = {}
        self._n_updates = 0
        if error_container is not None:
            with error_container:
                self.error_note = gui.add_markdown("")
                for name, _cols, unit, _f, axes in ERROR_CHARTS:
                    series = [_time_axis()] + [_series(f"{a} ({unit})", XYZ[i]) for i, a in enumerate(axes)]
                    self.errors[name] = gui.add_uplot(
                        empty(4), tuple(series), title=self._error_title(name, unit, ideal=not self.estimating),
                        scales=scales, aspect=1.6,
                    )  # fmt: skip
            if self.estimating:
                self._show_estimating_errors()
            else:
                self._show_ideal_errors()

    # ------------------------------------------------------------ building
    def _scales(self):
        return {"x": viser.uplot.Scale(time=False, auto=True)}

    def _add_position(self, order):
        series = [_time_axis(), _series("x (m)", XYZ[0]), _series("y (m)", XYZ[1]), _series("z (m)", XYZ[2]),
                  _series("x ref", XYZ[0], True), _series("y ref", XYZ[1], True), _series("z ref", XYZ[2], True)]
        title = "position vs reference (m)"
        if self.estimating:
            series += [_series(f"{a} est", XYZ[i], DOTTED) for i, a in enumerate("xyz")]
            title = "position vs reference (m); estimate dotted"
        return self.gui.add_uplot(tuple(np.zeros(2) for _ in series), tuple(series), title=title,
                                  scales=self._scales(), aspect=1.6, order=order)  # fmt: skip

    def _add_attitude(self, order):
        series = [_time_axis(), _series("roll (deg)", XYZ[0]), _series("pitch (deg)", XYZ[1]),
                  _series("yaw (deg)", XYZ[2]), _series("yaw ref", XYZ[2], True)]  # fmt: skip
        title = "attitude (deg); yaw vs reference"
        if self.estimating:
            series += [_series(f"{a} est", XYZ[i], DOTTED) for i, a in enumerate(("roll", "pitch", "yaw"))]
            title = "attitude (deg); yaw vs reference; estimate dotted"
        return self.gui.add_uplot(tuple(np.zeros(2) for _ in series), tuple(series), title=title,
                                  scales=self._scales(), aspect=1.6, order=order)  # fmt: skip

    @staticmethod
    def _error_title(name, unit, ideal):
        return f"{name} estimation error ({unit})" + (": ideal, none" if ideal else "; estimate - truth")

    def _show_ideal_errors(self):
        if not self.errors:
            return
        self.error_note.content = ("Estimation is **ideal**: the controllers see the true state, so there is no "
                                   "estimation error. Choose an estimator in the Estimation tab.")  # fmt: skip
        for name, _cols, unit, _f, _axes in ERROR_CHARTS:
            chart = self.errors[name]
            chart.title = self._error_title(name, unit, ideal=True)
            chart.data = tuple(np.array([0.0, 1.0]) if i == 0 else np.full(2, np.nan) for i in range(4))

    def set_estimating(self, on: bool) -> None:
        """Estimate series in the position and attitude charts, and live error charts, or not."""
        on = bool(on)
        if on == self.estimating:
            return
        self.estimating = on
        with self.container:
            for name, add in (("position", self._add_position), ("attitude", self._add_attitude)):
                old = getattr(self, name)
                order = old.order
                old.remove()
                setattr(self, name, add(order=order))
        if on:
            self._show_estimating_errors()
        else:
            self._show_ideal_errors()

    def _show_estimating_errors(self):
        if not self.errors:
            return
        self.error_note.content = ("Estimate minus truth per state (Euler angles wrapped); the RMS per group "
                                   "is in the Estimation tab.")  # fmt: skip
        for name, _cols, unit, _f, _axes in ERROR_CHARTS:
            self.errors[name].title = self._error_title(name, unit, ideal=False)

    def build_thrust(self, n_rotors: int, enter: bool = True) -> None:
        """(Re)build the thrust chart for ``n_rotors`` series plus the limit lines."""
        if self.thrust is not None and n_rotors == self.n_rotors:
            return
        if self.thrust is not None:
            self.thrust.remove()
        self.n_rotors = n_rotors
        series = [_time_axis()]
        series += [_series(f"f{i + 1} (N)", ROTOR_PALETTE[i % len(ROTOR_PALETTE)]) for i in range(n_rotors)]
        series += [_series("min (N)", "#444444", True, 1.0), _series("max (N)", "#444444", True, 1.0)]
        with self.container if enter else contextlib.nullcontext():
            self.thrust = self.gui.add_uplot(
                tuple(np.zeros(2) for _ in series), tuple(series), title="rotor thrust and limits (N)",
                scales={"x": viser.uplot.Scale(time=False, auto=True)}, aspect=1.6, order=self.rates.order + 0.01,
            )  # fmt: skip

    @property
    def window_seconds(self) -> float:
        return float(self.window.value.split()[0])

    def update(self, hist: dict, vehicle, estimating: bool = False) -> None:
        """Send the decimated history to the charts; ``estimating``: an estimator is on."""
        view = history_view(hist)
        if view is None:
            return
        self.set_estimating(estimating)
        est = view["estimate"] if self.estimating else None
        idx = decimate(len(view["t"]))
        t = view["t"][idx]
        pos, ref = view["position"][idx], view["reference"][idx]
        att = view["attitude"][idx] * DEG
        rates = view["body_rates"][idx] * DEG
        rref = view["rate_reference"][idx] * DEG
        pos_data = (t, pos[:, 0], pos[:, 1], pos[:, 2], ref[:, 0], ref[:, 1], ref[:, 2])
        att_data = (t, att[:, 0], att[:, 1], att[:, 2], ref[:, 3] * DEG)
        if self.estimating:
            if est is None:  # an engine without estimates: gaps
                e_pos = e_att = np.full((len(t), 3), np.nan)
            else:
                e_pos, e_att = est[idx, 0:3], est[idx, 6:9] * DEG
            pos_data += (e_pos[:, 0], e_pos[:, 1], e_pos[:, 2])
            att_data += (e_att[:, 0], e_att[:, 1], e_att[:, 2])
        self.position.data = pos_data
        self.attitude.data = att_data
        self.rates.data = (t, rates[:, 0], rates[:, 1], rates[:, 2], rref[:, 0], rref[:, 1], rref[:, 2])
        thrusts = view["thrusts"]
        if thrusts is not None and thrusts.shape[1] == self.n_rotors:
            th = thrusts[idx]
            fmin = np.full(len(t), float(np.min(vehicle.thrust_min)))
            fmax = np.full(len(t), float(np.max(vehicle.thrust_max)))
            self.thrust.data = (t, *th.T, fmin, fmax)
        self._n_updates += 1
        if self.estimating and est is not None and self.errors and self._n_updates % ERROR_EVERY == 0:
            self._update_errors(view)

    def _update_errors(self, view) -> None:
        idx = decimate(len(view["t"]), ERROR_POINTS)
        t = view["t"][idx]
        err = estimation_errors(view["state"][idx], view["estimate"][idx])
        for name, cols, _unit, factor, _axes in ERROR_CHARTS:
            e = err[:, cols] * factor
            self.errors[name].data = (t, e[:, 0], e[:, 1], e[:, 2])
