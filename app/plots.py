"""Live plots (viser uPlot): position, attitude, body rates and rotor thrusts.

Every update re-sends all arrays (uPlot in viser has no append), so the history is
decimated to at most :data:`MAX_POINTS` per series and updated at about 20 Hz; this
keeps one client's stream near 1 MB/s.
"""

from __future__ import annotations

import contextlib

import numpy as np
import viser

from nrotor_core.rotation import body_rates_from_euler_rates

MAX_POINTS = 240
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
    return {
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
    s = viser.uplot.Series(label=label, stroke=stroke, width=width)
    if dash:
        s["dash"] = (6.0, 4.0)
    return s


def _time_axis():
    return viser.uplot.Series(label="t (s)")


class LivePlots:
    """The four charts and the window selector, built in the current GUI container."""

    def __init__(self, gui, container, n_rotors: int):
        self.gui = gui
        self.container = container  # to add the thrust chart to the right place when rebuilt later
        with container:
            self.window = gui.add_dropdown("window (s)", options=WINDOWS, initial_value="10 s")
            scales = {"x": viser.uplot.Scale(time=False, auto=True)}
            empty = lambda k: tuple(np.zeros(2) for _ in range(k))
            self.position = gui.add_uplot(
                empty(7),
                (_time_axis(), _series("x (m)", XYZ[0]), _series("y (m)", XYZ[1]), _series("z (m)", XYZ[2]),
                 _series("x ref", XYZ[0], True), _series("y ref", XYZ[1], True), _series("z ref", XYZ[2], True)),
                title="position vs reference (m)", scales=scales, aspect=1.6,
            )  # fmt: skip
            self.attitude = gui.add_uplot(
                empty(5),
                (_time_axis(), _series("roll (deg)", XYZ[0]), _series("pitch (deg)", XYZ[1]),
                 _series("yaw (deg)", XYZ[2]), _series("yaw ref", XYZ[2], True)),
                title="attitude (deg); yaw vs reference", scales=scales, aspect=1.6,
            )  # fmt: skip
            self.rates = gui.add_uplot(
                empty(7),
                (_time_axis(), _series("p (deg/s)", XYZ[0]), _series("q (deg/s)", XYZ[1]), _series("r (deg/s)", XYZ[2]),
                 _series("p ref", XYZ[0], True), _series("q ref", XYZ[1], True), _series("r ref", XYZ[2], True)),
                title="body rates vs reference (deg/s)", scales=scales, aspect=1.6,
            )  # fmt: skip
            self.thrust = None
            self.n_rotors = 0
            self.build_thrust(n_rotors, enter=False)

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

    def update(self, hist: dict, vehicle) -> None:
        """Send the decimated history to the charts."""
        view = history_view(hist)
        if view is None:
            return
        idx = decimate(len(view["t"]))
        t = view["t"][idx]
        pos, ref = view["position"][idx], view["reference"][idx]
        att = view["attitude"][idx] * DEG
        rates = view["body_rates"][idx] * DEG
        rref = view["rate_reference"][idx] * DEG
        self.position.data = (t, pos[:, 0], pos[:, 1], pos[:, 2], ref[:, 0], ref[:, 1], ref[:, 2])
        self.attitude.data = (t, att[:, 0], att[:, 1], att[:, 2], ref[:, 3] * DEG)
        self.rates.data = (t, rates[:, 0], rates[:, 1], rates[:, 2], rref[:, 0], rref[:, 1], rref[:, 2])
        thrusts = view["thrusts"]
        if thrusts is not None and thrusts.shape[1] == self.n_rotors:
            th = thrusts[idx]
            fmin = np.full(len(t), float(np.min(vehicle.thrust_min)))
            fmax = np.full(len(t), float(np.max(vehicle.thrust_max)))
            self.thrust.data = (t, *th.T, fmin, fmax)
