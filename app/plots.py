"""Live plots (viser uPlot): position, attitude, body rates and rotor thrusts; the estimate
and the estimation error per state group (issue 7).

Every browser tab has its own charts (``client.gui`` handles nested in the shared plot
panel's tabs, :class:`TabCharts`) because the plot window is that tab's view state
(issue 12): :class:`LivePlots` keeps one :class:`TabCharts` per connected tab and feeds them
all from one history read, computing each distinct window's arrays once.

Every update re-sends all arrays (uPlot in viser has no append), so the history is
decimated to at most :data:`MAX_POINTS` per series, sent as float32 (:func:`send_data`:
viser's ``data`` setter casts to float64, twice the bytes for digits no chart shows) and
updated at the render loop's plot rate (``PLOT_HZ = 16``: the 30 Hz loop's ticks are scheduled
from their due times, so the charts are redrawn 16 times a second, over the 15 the issue asks
and within its 300 kB/s per tab); a chart whose history has not moved is not re-sent. Measured
with all charts live: 0.83 MB/s per tab at 240 float64 points (before issue 13), see
benchmarks/README.md for after. Each tab's stream is encoded separately anyway.

A chart is never removed while the dashboard runs: a new rotor count (the thrust chart) or
estimation switched on or off (the position and attitude charts) re-configures the same
chart, its series, title and data in one atomic update. viser's client applies a batch's
GUI updates after its removals, so an update still in flight for a removed chart was logged
as "Tried to update non-existent component" at every such preset load.

With an estimator on, the position and attitude charts get the estimate as dotted lines
and the "Estimation error" tab's charts are updated at ``PLOT_HZ / ERROR_EVERY`` with
:data:`ERROR_POINTS` points. With ideal estimation the error charts say so in their title
and are not updated at all.

The value axis of every chart is made wide enough for its longest tick label
(:func:`value_axis_size`): uPlot's default 50 px clipped the left end of labels such as
"-0.004", so negative ticks lost their minus sign.
"""

from __future__ import annotations

import contextlib
import math
import threading

import numpy as np
import viser

from nrotor_core.estimation import estimation_errors
from nrotor_core.rotation import body_rates_from_euler_rates

from .viser_threads import connection_closed

#: points per series of the live charts (a 300 px wide chart: about 2.3 px per segment)
MAX_POINTS = 130
#: the error charts: every ERROR_EVERY-th update, at most ERROR_POINTS per series
ERROR_EVERY = 4
ERROR_POINTS = 120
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
    att_ref = _pick(hist, "attitude_reference", "attitude_references")
    return {
        "state": states,
        "estimate": estimate if estimate is not None and len(estimate) == n else None,
        "t": t,
        "position": states[:, 0:3],
        "attitude": states[:, 6:9],
        "body_rates": rates if rates is not None else body_rates_from_euler_rates(states[:, 6:9], states[:, 9:12]),
        "reference": refs if refs is not None else np.full((n, 4), np.nan),
        "attitude_reference": att_ref if att_ref is not None and len(att_ref) == n else np.full((n, 3), np.nan),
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


# ------------------------------------------------------------------ value axis width
#: uPlot's value axis (its defaults): tick length and gap from tick to label, minimum width [px]
AXIS_TICK_PX, AXIS_GAP_PX, AXIS_MIN_PX = 10, 5, 50
#: character widths of uPlot's 12 px axis font, rounded up from Chromium's DejaVu Sans [px]
_DIGIT_PX, _SIGN_PX, _POINT_PX = 7.7, 4.4, 3.9
#: the fewest pixels uPlot leaves between value-axis ticks (its ``space``) and the shortest plot
#: height assumed, so the finest tick step is at least the span / _MAX_TICKS
_MAX_TICKS = 8
#: the axis is widened at once, narrowed only when this much narrower (each change redraws the chart) [px]
AXIS_SHRINK_PX = 12


def _nice_step(raw: float) -> tuple[float, int]:
    """uPlot's tick increment (1, 2, 2.5 or 5 x 10^k) at least ``raw``, and its decimals."""
    k = math.floor(math.log10(raw))
    for m, extra in ((1.0, 0), (2.0, 0), (2.5, 1), (5.0, 0), (10.0, 0)):
        step = m * 10.0**k
        if step >= raw * (1 - 1e-12):
            return step, max(0, -k - (1 if m == 10.0 else 0)) + extra
    raise AssertionError("unreachable")


def longest_tick_label(lo: float, hi: float) -> str:
    """The longest value label uPlot can draw on a scale fitted to data in ``[lo, hi]``.

    uPlot formats ticks with ``Intl.NumberFormat`` (thousands grouped, at most 3 decimals) at
    multiples of a step of 1, 2, 2.5 or 5 x 10^k; its auto range pads the data by 10 % and
    rounds out to a step. The longest label has the largest magnitude, the sign if the scale
    has negative values, and the step's decimals.
    """
    span = hi - lo
    if not span > 0:
        span = abs(hi) * 0.2 or 1.0
    step, decimals = _nice_step(span / _MAX_TICKS)
    decimals = min(decimals, 3)
    low, high = lo - 0.1 * span - step, hi + 0.1 * span + step
    magnitude = max(abs(low), abs(high))
    text = f"{magnitude:,.{decimals}f}"
    return ("-" if lo < 0 else "") + text  # uPlot's padding stops at zero for data that does not cross it


def label_width(text: str) -> float:
    """Pixels of ``text`` in uPlot's axis font (rounded up)."""
    return sum(_DIGIT_PX if c.isdigit() else _SIGN_PX if c == "-" else _POINT_PX for c in text)


def value_axis_size(arrays) -> int:
    """Width [px] of a value axis that shows every tick label of ``arrays``' values whole."""
    lo, hi = math.inf, -math.inf
    for a in arrays:
        a = np.asarray(a, dtype=float)
        finite = a[np.isfinite(a)]
        if finite.size:
            lo, hi = min(lo, float(finite.min())), max(hi, float(finite.max()))
    if lo > hi:
        return AXIS_MIN_PX
    width = label_width(longest_tick_label(lo, hi)) + AXIS_TICK_PX + AXIS_GAP_PX + 3
    return max(AXIS_MIN_PX, math.ceil(width))


def _axes(size: int):
    return (viser.uplot.Axis(), viser.uplot.Axis(size=float(size)))


# ------------------------------------------------------------------ what each chart shows
def position_spec(estimating: bool):
    series = [_time_axis(), _series("x (m)", XYZ[0]), _series("y (m)", XYZ[1]), _series("z (m)", XYZ[2]),
              _series("x ref", XYZ[0], True), _series("y ref", XYZ[1], True), _series("z ref", XYZ[2], True)]  # fmt: skip
    title = "position vs reference (m)"
    if estimating:
        series += [_series(f"{a} est", XYZ[i], DOTTED) for i, a in enumerate("xyz")]
        title = "position vs reference (m); estimate dotted"
    return tuple(series), title


def attitude_spec(estimating: bool):
    """Roll, pitch and yaw against the attitude loop's references (roll and pitch: the tilt the
    position loops ask for, sec. 4.3; none under LQR, which commands body rates)."""
    series = [_time_axis(), _series("roll (deg)", XYZ[0]), _series("pitch (deg)", XYZ[1]),
              _series("yaw (deg)", XYZ[2]), _series("roll ref", XYZ[0], True), _series("pitch ref", XYZ[1], True),
              _series("yaw ref", XYZ[2], True)]  # fmt: skip
    title = "attitude vs reference (deg)"
    if estimating:
        series += [_series(f"{a} est", XYZ[i], DOTTED) for i, a in enumerate(("roll", "pitch", "yaw"))]
        title = "attitude vs reference (deg); estimate dotted"
    return tuple(series), title


def rates_spec():
    series = (_time_axis(), _series("p (deg/s)", XYZ[0]), _series("q (deg/s)", XYZ[1]), _series("r (deg/s)", XYZ[2]),
              _series("p ref", XYZ[0], True), _series("q ref", XYZ[1], True), _series("r ref", XYZ[2], True))  # fmt: skip
    return series, "body rates vs reference (deg/s)"


def thrust_spec(n_rotors: int):
    series = [_time_axis()]
    series += [_series(f"f{i + 1} (N)", ROTOR_PALETTE[i % len(ROTOR_PALETTE)]) for i in range(n_rotors)]
    series += [_series("min (N)", "#444444", True, 1.0), _series("max (N)", "#444444", True, 1.0)]
    return tuple(series), "rotor thrust and limits (N)"


def error_title(name, unit, ideal):
    return f"{name} estimation error ({unit})" + (": ideal, none" if ideal else "; estimate - truth")


def error_spec(name: str, unit: str, axes, ideal: bool):
    series = [_time_axis()] + [_series(f"{a} ({unit})", XYZ[i]) for i, a in enumerate(axes)]
    return tuple(series), error_title(name, unit, ideal)


#: decimals the charts keep: rounding noise (roll and pitch of 1e-14 deg on a vehicle that holds them
#: level) is drawn as the 0 it is, not blown up to the chart's height with axis labels "-0, 0, 0"
DISPLAY_DECIMALS = 9


def send_data(chart, arrays) -> None:
    """``chart.data = arrays``, rounded to :data:`DISPLAY_DECIMALS` and sent as float32 (half the
    bytes of viser's float64; the charts show 3-4 significant digits, and float32 resolves a time
    of 10^4 s to 1 ms).

    viser 1.1's ``GuiUplotHandle.data`` setter casts every array to float64; its client reads
    whatever dtype the binary frame says (``BinaryMessageDecode.ts``: ``<f4`` -> Float32Array),
    and uPlot draws typed arrays alike. So the update is queued as the setter does
    (``_queue_update``), with float32 arrays. Where the handle lacks that, the setter is used.
    """
    # (+ 0.0: no negative zero, which uPlot writes as "-0")
    data = tuple(
        np.ascontiguousarray(np.round(np.asarray(a, dtype=float), DISPLAY_DECIMALS) + 0.0, dtype=np.float32)
        for a in arrays
    )
    impl, queue = getattr(chart, "_impl", None), getattr(chart, "_queue_update", None)
    if impl is None or queue is None or not hasattr(impl, "props"):
        chart.data = data
        return
    if getattr(impl, "removed", False):
        raise RuntimeError("Cannot assign to 'data' on a removed chart.")  # as viser's setter says
    impl.props.data = data
    queue("data", data)


def placeholder(k: int) -> tuple:
    """Data of ``k`` arrays that draws nothing (a fresh chart, or one whose run was replaced)."""
    return (np.array([0.0, 1.0]),) + tuple(np.full(2, np.nan) for _ in range(k - 1))


def window_rows(t: np.ndarray, seconds: float, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices of the rows of the last ``seconds`` of ``t``, decimated to ``max_points``."""
    start = int(np.searchsorted(t, t[-1] - seconds - 1e-9))
    return start + decimate(len(t) - start, max_points)


def chart_data(view: dict, seconds: float, vehicle, estimating: bool) -> dict:
    """What the position, attitude, rates and thrust charts show for a window of ``seconds``."""
    est = view["estimate"] if estimating else None
    idx = window_rows(view["t"], seconds)
    t = view["t"][idx]
    pos, ref = view["position"][idx], view["reference"][idx]
    att = view["attitude"][idx] * DEG
    rates = view["body_rates"][idx] * DEG
    rref = view["rate_reference"][idx] * DEG
    pos_data = (t, pos[:, 0], pos[:, 1], pos[:, 2], ref[:, 0], ref[:, 1], ref[:, 2])
    aref = view["attitude_reference"][idx] * DEG
    att_data = (t, att[:, 0], att[:, 1], att[:, 2], aref[:, 0], aref[:, 1], ref[:, 3] * DEG)
    if estimating:
        if est is None:  # an engine without estimates: gaps
            e_pos = e_att = np.full((len(t), 3), np.nan)
        else:
            e_pos, e_att = est[idx, 0:3], est[idx, 6:9] * DEG
        pos_data += (e_pos[:, 0], e_pos[:, 1], e_pos[:, 2])
        att_data += (e_att[:, 0], e_att[:, 1], e_att[:, 2])
    out = {"position": pos_data, "attitude": att_data,
           "rates": (t, rates[:, 0], rates[:, 1], rates[:, 2], rref[:, 0], rref[:, 1], rref[:, 2])}  # fmt: skip
    thrusts = view["thrusts"]
    if thrusts is not None:
        th = thrusts[idx]
        fmin = np.full(len(t), float(np.min(vehicle.thrust_min)))
        fmax = np.full(len(t), float(np.max(vehicle.thrust_max)))
        out["thrust"] = (t, *th.T, fmin, fmax)
    return out


def error_data(view: dict, seconds: float) -> dict:
    """What the estimation error charts show for a window of ``seconds`` (an estimate is in ``view``),
    by chart name (``"position error"``, ...)."""
    idx = window_rows(view["t"], seconds, ERROR_POINTS)
    t = view["t"][idx]
    err = estimation_errors(view["state"][idx], view["estimate"][idx])
    out = {}
    for name, cols, _unit, factor, _axes in ERROR_CHARTS:
        e = err[:, cols] * factor
        out[f"{name} error"] = (t, e[:, 0], e[:, 1], e[:, 2])
    return out


# ------------------------------------------------------------------ one tab's charts
class TabCharts:
    """The charts of one browser tab: its own window selector and charts (``client.gui`` handles)
    in the shared plot panel's ``container`` and ``error_container`` (none: no error charts).

    ``atomic``: the tab's ``client.atomic`` (a chart's series and data change together).
    """

    def __init__(self, gui, container, n_rotors: int, error_container=None, estimating: bool = False,
                 atomic=contextlib.nullcontext, window: str = "10 s"):  # fmt: skip
        self.gui = gui
        self._atomic = atomic
        self.estimating = bool(estimating)
        self.n_rotors = int(n_rotors)
        self.axis_size: dict = {}
        self.cleared = True  # showing placeholders
        self._shown = None  # what the charts show: (history stamp, window), see show()
        with container:
            self.window = gui.add_dropdown("window (s)", options=WINDOWS, initial_value=window)
            self.position = self._add("position", *position_spec(self.estimating))
            self.attitude = self._add("attitude", *attitude_spec(self.estimating))
            self.rates = self._add("rates", *rates_spec())
            self.thrust = self._add("thrust", *thrust_spec(self.n_rotors))
        self.errors: dict = {}
        self.error_note = None
        if error_container is not None:
            with error_container:
                self.error_note = gui.add_markdown("")
                for name, _cols, unit, _f, axes in ERROR_CHARTS:
                    self.errors[name] = self._add(f"{name} error", *error_spec(name, unit, axes,
                                                                               ideal=not self.estimating))  # fmt: skip
            self._show_error_mode()

    def _add(self, name, series, title):
        self.axis_size[name] = AXIS_MIN_PX
        return self.gui.add_uplot(placeholder(len(series)), series, title=title, aspect=1.6, axes=_axes(AXIS_MIN_PX),
                                  scales={"x": viser.uplot.Scale(time=False, auto=True)})  # fmt: skip

    @property
    def charts(self) -> dict:
        """Every chart of this tab by name: position, attitude, rates, thrust, and "position error" ..."""
        return {"position": self.position, "attitude": self.attitude, "rates": self.rates, "thrust": self.thrust,
                **{f"{name} error": chart for name, chart in self.errors.items()}}  # fmt: skip

    @property
    def window_seconds(self) -> float:
        return float(self.window.value.split()[0])

    # ------------------------------------------------------------ re-configuring in place
    def _reconfigure(self, chart, series, title) -> None:
        """New series and title for ``chart``, its data emptied to match, in one update."""
        with self._atomic():
            chart.series = series
            chart.title = title
            chart.data = placeholder(len(series))

    def set_rotors(self, n_rotors: int) -> None:
        """The thrust chart for ``n_rotors`` series plus the limit lines."""
        if n_rotors != self.n_rotors:
            self.n_rotors = int(n_rotors)
            self._reconfigure(self.thrust, *thrust_spec(self.n_rotors))
            self._shown = None

    def set_estimating(self, on: bool) -> None:
        """Estimate series in the position and attitude charts, and live error charts, or not."""
        on = bool(on)
        if on == self.estimating:
            return
        self.estimating = on
        self._shown = None
        self._reconfigure(self.position, *position_spec(on))
        self._reconfigure(self.attitude, *attitude_spec(on))
        self._show_error_mode()

    def _show_error_mode(self) -> None:
        if not self.errors:
            return
        if self.estimating:
            self.error_note.content = ("Estimate minus truth per state (Euler angles wrapped); the RMS per group "
                                       "is in the Estimation tab.")  # fmt: skip
        else:
            self.error_note.content = ("Estimation is **ideal**: the controllers see the true state, so there is "
                                       "no estimation error. Choose an estimator in the Estimation tab.")  # fmt: skip
        for name, _cols, unit, _f, _axes in ERROR_CHARTS:
            chart = self.errors[name]
            chart.title = error_title(name, unit, ideal=not self.estimating)
            if not self.estimating:
                chart.data = placeholder(4)

    # ------------------------------------------------------------ data
    def show(self, data: dict, stamp=None) -> None:
        """Send ``data`` (chart name -> arrays) to the charts, widening value axes that need it.

        ``stamp`` identifies the history ``data`` was made from: the same stamp (and window) as
        the last time sends nothing (a paused flight would re-send the same arrays 20 times a
        second, and a browser that lags behind would never catch up).
        """
        key = (stamp, self.window.value)
        if stamp is not None and key == self._shown:
            return
        charts = self.charts
        for name, arrays in data.items():
            chart = charts.get(name)
            if chart is None:
                continue  # (a tab without error charts)
            if len(arrays) != len(chart.series):
                continue  # a layout change in flight; the next update matches
            size = value_axis_size(arrays[1:])
            old = self.axis_size.get(name, AXIS_MIN_PX)
            if size > old or size <= old - AXIS_SHRINK_PX:
                self.axis_size[name] = size
                chart.axes = _axes(size)
            send_data(chart, arrays)
        self.cleared = False
        self._shown = key

    def clear(self) -> None:
        """Every chart emptied (a new run: nothing of the old one stays)."""
        if self.cleared:
            return
        with self._atomic():
            for chart in self.charts.values():
                chart.data = placeholder(len(chart.series))
        self.cleared = True
        self._shown = None


# ------------------------------------------------------------------ every tab's charts
class LivePlots:
    """The live charts of every browser tab, fed from one history read.

    Made with the shared containers (the plot panel's tabs); :meth:`attach` gives a tab that
    connects its own :class:`TabCharts` there, :meth:`detach` forgets it. ``gui`` is the
    shared ``server.gui`` the containers belong to.
    """

    #: the window shown while no tab is connected, and a new tab's first one
    DEFAULT_WINDOW = "10 s"

    def __init__(self, gui, container, n_rotors: int, error_container=None, estimating: bool = False):
        self.gui = gui
        self.container = container
        self.error_container = error_container
        self.n_rotors = int(n_rotors)
        self.estimating = bool(estimating)
        self.tabs: dict = {}  # client id -> TabCharts
        self._clients: dict = {}  # client id -> its viser ClientHandle
        self._lock = threading.RLock()  # the tab registry and what every tab shows change together
        self._n_updates = 0

    def attach(self, client) -> TabCharts:
        """Build ``client``'s charts (current rotor count and estimation) and feed them from now on."""
        with self._lock:
            charts = TabCharts(client.gui, self.container, self.n_rotors, self.error_container,
                               estimating=self.estimating, atomic=client.atomic, window=self.DEFAULT_WINDOW)  # fmt: skip
            self.tabs[client.client_id] = charts
            self._clients[client.client_id] = client
        return charts

    def detach(self, client_id) -> None:
        """Stop feeding a tab that has gone (viser has dropped its handles)."""
        with self._lock:
            self.tabs.pop(client_id, None)
            self._clients.pop(client_id, None)

    def _each_tab(self, fn) -> None:
        """``fn(tab)`` for every tab; a tab that has gone meanwhile (viser refuses writes to its
        removed handles) is forgotten, and the others are served all the same."""
        for client_id, tab in list(self.tabs.items()):
            client = self._clients.get(client_id)
            if client is not None and connection_closed(client):
                continue  # disconnected; on_client_disconnect will detach it
            try:
                fn(tab)
            except RuntimeError:
                if not any(getattr(c._impl, "removed", False) for c in tab.charts.values()):
                    raise
                self.detach(client_id)

    def build_thrust(self, n_rotors: int) -> None:
        """Every tab's thrust chart for ``n_rotors`` rotors (the chart is kept, its series change)."""
        with self._lock:
            self.n_rotors = int(n_rotors)
            self._each_tab(lambda tab: tab.set_rotors(self.n_rotors))

    def set_estimating(self, on: bool) -> None:
        with self._lock:
            self.estimating = bool(on)
            self._each_tab(lambda tab: tab.set_estimating(self.estimating))

    @property
    def window_seconds(self) -> float:
        """The longest window any tab shows (the history to read for :meth:`update`)."""
        with self._lock:
            windows = [tab.window_seconds for tab in self.tabs.values()]
        return max(windows, default=float(self.DEFAULT_WINDOW.split()[0]))

    def update(self, hist: dict, vehicle, estimating: bool = False) -> None:
        """Send the decimated history to every tab's charts; ``estimating``: an estimator is on.

        An empty history (a new run that has not started) empties the charts.
        """
        view = history_view(hist)
        with self._lock:
            if estimating != self.estimating:
                self.set_estimating(estimating)
            if view is None:
                self.clear()
                return
            self._n_updates += 1
            with_errors = self.estimating and view["estimate"] is not None and self._n_updates % ERROR_EVERY == 0
            # the history these arrays come from: its length, last time, and what the charts hold
            stamp = (len(view["t"]), float(view["t"][-1]), self.estimating, self.n_rotors)
            done: dict = {}

            def feed(tab) -> None:
                seconds = tab.window_seconds
                if seconds not in done:
                    data = chart_data(view, seconds, vehicle, self.estimating)
                    if data.get("thrust") is not None and len(data["thrust"]) != self.n_rotors + 3:
                        del data["thrust"]  # a rotor count change in flight
                    if with_errors:
                        data.update(error_data(view, seconds))
                    done[seconds] = data
                tab.show(done[seconds], stamp)

            self._each_tab(feed)

    def clear(self) -> None:
        """Every tab's charts emptied."""
        with self._lock:
            self._each_tab(lambda tab: tab.clear())
