"""Live plots (viser uPlot): the charts of every browser tab, fed from the engine's history.

Every browser tab has its own charts (``client.gui`` handles nested in the shared plot
panel's tabs, :class:`TabCharts`) because the plot window is that tab's view state
(issue 12): :class:`LivePlots` keeps one :class:`TabCharts` per connected tab and feeds them
all from one history read, computing each distinct window's arrays once. What each chart
shows is :mod:`app.chart_content`'s; the decimation, float32 sending and value axis widths
are :mod:`app.uplot_data`'s.

Every update re-sends all arrays (uPlot in viser has no append), so the history is
decimated to at most :data:`~app.uplot_data.MAX_POINTS` per series, sent as float32
(:func:`~app.uplot_data.send_data`) and updated at the render loop's plot rate (``PLOT_HZ = 16``:
the 30 Hz loop's ticks are scheduled from their due times, so the charts are redrawn 16 times a
second, over the 15 the issue asks and within its 300 kB/s per tab); a chart whose history has
not moved is not re-sent. Measured with all charts live: 0.83 MB/s per tab at 240 float64 points
(before issue 13), see benchmarks/README.md for after. Each tab's stream is encoded separately
anyway.

A chart is never removed while the dashboard runs: a new rotor count (the thrust chart) or
estimation switched on or off (the position and attitude charts) re-configures the same
chart, its series, title and data in one atomic update. viser's client applies a batch's
GUI updates after its removals, so an update still in flight for a removed chart was logged
as "Tried to update non-existent component" at every such preset load.

With an estimator on, the "Estimation error" tab's charts are updated at
``PLOT_HZ / ERROR_EVERY``. With ideal estimation they are not updated at all.
"""

from __future__ import annotations

import contextlib
import threading

import viser

from .chart_content import (
    ERROR_CHARTS,
    attitude_spec,
    chart_data,
    error_data,
    error_spec,
    error_title,
    history_view,
    position_spec,
    rates_spec,
    thrust_spec,
)
from .uplot_data import AXIS_MIN_PX, AXIS_SHRINK_PX, placeholder, send_data, value_axis_size
from .viser_threads import connection_closed

#: the error charts are updated every ERROR_EVERY-th update
ERROR_EVERY = 4
WINDOWS = ("5 s", "10 s", "20 s", "30 s")


def _axes(size: int):
    return (viser.uplot.Axis(), viser.uplot.Axis(size=float(size)))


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
