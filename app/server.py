"""Wiring: the viser server's layout, the panels, and the fixed-rate render loop.

Three parts, kept apart (see the panels for the first two):

1. build the GUI (``server.gui``: shared by every browser tab, so an edit in one tab
   shows in all, and a tab opened later gets the current state); each tab's own view
   (camera follow, trail length, plot window: :mod:`app.views`) is built on ``client.gui``
   when it connects;
2. bind callbacks: each turns an event into a request for :class:`~app.state.Submitter`;
3. :class:`Dashboard`'s render loop: at fixed rates it reads the engine's latest
   snapshot and history and updates the scene and plots. It never integrates physics
   and never waits for the simulation thread.

Threads: :func:`make_server` makes the server safe to call from any thread
(:mod:`app.viser_threads`), so the render loop, the Submitter's worker, background workers,
timers and viser's callback pool all update handles directly.
"""

from __future__ import annotations

import contextlib
import io
import logging
import threading
import time
from pathlib import Path
from typing import ClassVar

import numpy as np
import viser

from nrotor_core.userpresets import SHIPPED_DIR

from .background import Background
from .camera import TabCamera, framing_pose
from .chart_content import history_view
from .context import Context
from .page_style import install as install_page_style
from .panels.analysis import AnalysisPanel
from .panels.controller import ControllerPanel
from .panels.designer import DesignerPanel
from .panels.estimation import EstimationPanel
from .panels.exercise import ExercisePanel
from .panels.explore import ExplorePanel
from .panels.presets import PresetsPanel
from .panels.reference import ReferencePanel
from .panels.robustness import RobustnessPanel
from .panels.rotors import RotorsPanel
from .panels.scenario import ScenarioPanel
from .panels.simulation import SimulationPanel
from .panels.tuning import TuningPanel
from .panels.vehicle import VehiclePanel
from .plots import LivePlots
from .scene import VehicleScene, add_trail, layout_signature, update_trail
from .state import Submitter
from .views import TabView
from .viser_threads import connection_closed, make_thread_safe

log = logging.getLogger("nrotor-lab")

#: render loop rates [Hz]
POSE_HZ = 30.0
PLOT_HZ = 16.0  # (app/plots.py: >= 15 redraws a second within 300 kB/s per tab)
TRAIL_HZ = 10.0
STATUS_HZ = 4.0
CAMERA_HZ = 15.0
SCENARIO_HZ = 10.0  # the next event's countdown
ESTIMATION_HZ = 2.0  # the Estimation tab's RMS line
TUNING_HZ = 4.0  # the Tuning tab's step responses (issue 13)
#: width of the plots panel docked left [px]: with the controls' "medium" width right, the 3D
#: view keeps about half of a 1280 px window (at 420 px and "large" it had a third)
PLOT_PANEL_PX = 340
#: at most this many points of each tab's trail
TRAIL_POINTS = 150  # (each point is sent twice, as segment ends: 300 points at 10 Hz were 72 kB/s per tab)
#: a following camera moves once the vehicle has moved this fraction of its extent
FOLLOW_TOLERANCE = 0.02


def make_server(host: str = "127.0.0.1", port: int = 8080) -> viser.ViserServer:
    """A viser server bound to ``host`` (loopback unless asked) with the share button hidden.

    viser prints a banner with the URL; nrotor-lab prints its own line instead. Every
    thread may call the server and its handles (:func:`app.viser_threads.make_thread_safe`).
    """
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host=host, port=port, verbose=False)
    make_thread_safe(server)
    server.gui.configure_theme(show_share_button=False, control_width="medium", dark_mode=False,
                               brand_color=(40, 110, 200))  # fmt: skip
    server.gui.set_panel_label("nrotor-lab")
    return server


def stop_server(server) -> None:
    """``server.stop()`` without viser's 'Server stopped' line."""
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


class Layout:
    """The page's frame: controls docked right, a plots panel docked left.

    Made before any browser connects (see :func:`show_preparing`): uPlot charts added to a
    panel that a connected browser is only just laying out can come up zero-width.
    """

    def __init__(self, server):
        gui = server.gui
        gui.main_panel.dock_right()
        self.plot_panel = gui.add_panel()
        self.plot_tab = self.plot_panel.add_tab("Live plots", viser.Icon.CHART_LINE)
        self.estimation_tab = self.plot_panel.add_tab("Estimation error", viser.Icon.GHOST)
        self.plot_panel.dock_left()
        self.plot_panel.set_width(PLOT_PANEL_PX)
        self.notes: list = []


def show_preparing(server, text: str) -> Layout:
    """The 'preparing' state (a note and a progress bar) until :class:`Dashboard` replaces it."""
    layout = Layout(server)
    gui = server.gui
    layout.notes.append(gui.add_markdown(f"**Preparing the simulation** ... {text}"))
    layout.notes.append(gui.add_progress_bar(25.0, animated=True))
    with layout.plot_tab:
        layout.notes.append(gui.add_markdown("The live plots start when the simulation is ready."))
    return layout


class Dashboard:
    """The whole browser dashboard for one engine.

    Parameters
    ----------
    server : viser.ViserServer
    engine
        An object with the interface of :class:`nrotor_core.engine.Engine`, started.
    shipped_dir : path
        The presets offered in the Presets and Vehicle tabs.
    exercise : ExerciseSession or None
        A student's file flying for the life of the server (``nrotor-lab --eom/--controller``):
        the Exercise tab shows it, the built-in gains are hidden.
    user_dir : path or None
        Where the Presets tab saves and lists user presets (a classroom student's own folder).
    own_code : bool, default True
        Without ``exercise``: an Exercise tab that flies a file of this computer named in the
        page (False where other people's browsers reach the server).
    """

    def __init__(self, server, engine, shipped_dir=SHIPPED_DIR, layout: Layout | None = None, exercise=None,
                 user_dir=None, own_code: bool = True):  # fmt: skip
        self.server = server
        self.engine = engine
        self.exercise_session = exercise  # an ExerciseSession flying a student's file (nrotor-lab --eom/--controller)
        self.own_code = own_code  # the Exercise tab may fly a file of this computer (not for remote classroom tabs)
        self.exercise = None
        self.submitter = Submitter(engine, self._on_error)
        self.ctx = Context(server=server, engine=engine, submitter=self.submitter, shipped_dir=Path(shipped_dir),
                           user_dir=None if user_dir is None else Path(user_dir))  # fmt: skip
        self._stop = threading.Event()
        self._render_thread = None
        self.frame_times: list = []  # wall seconds per render iteration (benchmark)
        self.render_cpu_s = 0.0  # CPU time of the render thread so far (benchmark)
        self.render_failures = 0  # render-loop iterations that raised (logged)
        self.views: dict = {}  # client id -> TabView: each browser tab's own view
        self._views_lock = threading.Lock()
        self._fresh_start = threading.Event()  # a preset load: fresh plots, cameras re-framed
        make_thread_safe(server)  # (make_server did; a server made elsewhere gets it here)
        install_page_style(server.gui)  # slider number boxes wide enough for their values
        preset = engine.preset
        self.layout = layout or Layout(server)
        for note in self.layout.notes:
            note.remove()
        self.scene = VehicleScene(server)
        self.scene.show_ghost(not preset.estimation.ideal)
        self.scene.build(preset.vehicle)
        self._build_gui(preset)
        self.designer.attach_scene(self.scene)  # rotors dragged in the 3D view
        self.background = Background(engine, self.analysis, self.rotors)
        self.analysis.listeners.append(self.controller.show_analysis)  # the summaries under the gains
        self.presets.loaded.append(lambda _preset: self._fresh_start.set())
        self.presets.loaded.append(lambda _preset: self.designer.start_from(self.engine.preset))
        self.presets.loaded.append(self.robustness.on_preset_loaded)
        self._set_initial_camera(preset.simulation.position)
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)

    # ------------------------------------------------------------ GUI
    def _build_gui(self, preset) -> None:
        from .bindings import Follower
        from .context import header_text

        gui = self.server.gui
        ctx = self.ctx
        self.header = gui.add_markdown(header_text(preset))
        self.error_md = gui.add_markdown("", visible=False)
        tabs = gui.add_tab_group()
        if self.exercise_session is not None:
            with tabs.add_tab("Exercise", viser.Icon.SCHOOL) as tab:
                self.exercise = ExercisePanel(ctx, self.exercise_session, container=tab)
        kind = self.exercise_session.kind if self.exercise is not None else None
        # the built-in controller's gains are hidden where they do not fly as shown: the EOM exercise's
        # stabilising controller is a black box (sec. 3.1.2), and a student's controller replaces it
        hidden = kind is not None
        self.code_notes = []  # shown while a file loaded in the Exercise tab flies (_on_code)
        with tabs.add_tab("Controller", viser.Icon.ADJUSTMENTS):
            if kind is None:
                self.code_notes.append(gui.add_markdown("", visible=False))
            if kind == "eom":
                gui.add_markdown("The lab's stabilising controller flies your equations of motion; its design and "
                                 "gains are not shown (sec. 3.1.2).")  # fmt: skip
            elif kind == "controller":
                gui.add_markdown("Your controller file flies the vehicle: its PARAMS are sliders in the Exercise "
                                 "tab. The built-in controller's gains are hidden: they do not fly.")  # fmt: skip
            with gui.add_folder("controller", visible=False) if hidden else contextlib.nullcontext():
                self.controller = ControllerPanel(ctx)
            if hidden:  # (the Tuning tab previews and suggests the built-in controller's gains)
                with gui.add_folder("tuning", visible=False):
                    self.tuning = TuningPanel(ctx, self.layout.plot_panel)
        if not hidden:
            with tabs.add_tab("Tuning", viser.Icon.ADJUSTMENTS_HORIZONTAL):
                self.code_notes.append(gui.add_markdown("", visible=False))
                self.tuning = TuningPanel(ctx, self.layout.plot_panel)
        with tabs.add_tab("Estimation", viser.Icon.GHOST):
            self.estimation = EstimationPanel(ctx)
        with tabs.add_tab("Vehicle", viser.Icon.DRONE):
            self.vehicle = VehiclePanel(ctx)
            self.designer = DesignerPanel(ctx)
        with tabs.add_tab("Rotors", viser.Icon.PROPELLER):
            self.rotors = RotorsPanel(ctx)
        with tabs.add_tab("Reference", viser.Icon.TARGET):
            self.reference = ReferencePanel(ctx)
        with tabs.add_tab("Sim", viser.Icon.PLAYER_PLAY):
            self.simulation = SimulationPanel(ctx)
        with tabs.add_tab("Scenario", viser.Icon.TIMELINE):
            self.scenario = ScenarioPanel(ctx)
        with tabs.add_tab("Analysis", viser.Icon.CHART_DOTS):
            self.analysis = AnalysisPanel(ctx)
        with tabs.add_tab("Explore", viser.Icon.COMPASS):
            self.explore = ExplorePanel(ctx)
        with tabs.add_tab("Robustness", viser.Icon.GRID_DOTS):
            self.robustness = RobustnessPanel(ctx)
        with tabs.add_tab("Presets", viser.Icon.FILE):
            self.presets = PresetsPanel(ctx)
        if self.exercise is None and self.own_code:
            with tabs.add_tab("Exercise", viser.Icon.SCHOOL) as tab:
                self.exercise = ExercisePanel(ctx, container=tab, on_session=self._on_code)
        self.simulation.frame_camera.on_click(lambda e: self._frame_camera(e.client))
        self.plots = LivePlots(gui, self.layout.plot_tab, preset.vehicle.n_rotors, self.layout.estimation_tab,
                               estimating=not preset.estimation.ideal)  # fmt: skip
        ctx.syncers.append(lambda p: self._set_header(p))
        # every control shows the engine's configuration whenever its version changes (app/bindings.py)
        self.follower = Follower(self.engine, ctx.bindings, ctx.syncers, self._stop)
        self.follower.start()

    #: what the Controller and Tuning tabs say while a file from the Exercise tab flies
    CODE_NOTES: ClassVar[dict] = {
        "controller": "**Your controller file flies** (Exercise tab): the built-in gains below do not fly "
                      "until *back to the lab's loop*.",
        "eom": "**Your equations of motion are the vehicle** (Exercise tab): this controller flies them.",
    }  # fmt: skip

    def _on_code(self, session) -> None:
        """A file from the Exercise tab flies (``session``), or the lab's loop again (None)."""
        text = "" if session is None else self.CODE_NOTES[session.kind]
        for note in self.code_notes:
            note.content = text
            note.visible = bool(text)

    def _set_header(self, preset) -> None:
        from .context import header_text

        text = header_text(preset)
        if self.header.content != text:
            self.header.content = text

    #: after a refused change, controls go back to what flies once no edit came for this long [s]
    REVERT_AFTER_S = 1.5

    def _on_error(self, err: Exception, what: str) -> None:
        """The engine refused a change: say why everywhere, then show what is really flying.

        The controls are put back only after a pause in editing: viser sends a number box at
        every key, so typing 0.05 passes through an invalid 0 that must not undo the typing.
        """
        from .context import plain

        text = str(err)
        self.error_md.content = f"**{plain(what)}** (still flying the last valid configuration): {plain(text)}"
        self.error_md.visible = True
        self.ctx.notify(what, text, error=True)
        seen = self.submitter.events_in

        def revert():
            if self.submitter.events_in == seen and not self._stop.is_set():
                self.ctx.sync_all()  # edits held since the refusal are forgotten: the engine's values show
                self.error_md.visible = False

        timer = threading.Timer(self.REVERT_AFTER_S, revert)
        timer.daemon = True
        timer.start()

    # ------------------------------------------------------------ each tab's own view
    def _on_connect(self, client) -> None:
        """A tab connected: its own view controls, charts and trail, and its camera framed."""
        view = TabView(client=client, controls=self.simulation.add_view(client), charts=self.plots.attach(client),
                       trail=add_trail(client.scene), camera=TabCamera(client))  # fmt: skip
        with self._views_lock:
            self.views[client.client_id] = view
        view.camera.listen()
        self._frame_camera(client)

    def _on_disconnect(self, client) -> None:
        with self._views_lock:
            view = self.views.pop(client.client_id, None)
            if view is not None:
                view.closed = True
        self.plots.detach(client.client_id)

    def _tab_views(self) -> list:
        """The views of the tabs connected now."""
        with self._views_lock:
            return [v for v in self.views.values() if not (v.closed or connection_closed(v.client))]

    def _frame_camera(self, client) -> None:
        """Put ``client``'s camera at the framing distance from the vehicle (scaled to its size)."""
        if client is None:
            return
        with self._views_lock:
            view = self.views.get(client.client_id)
        if view is not None:
            view.camera.frame(self._vehicle_position(), self.scene.extent)

    def _vehicle_position(self) -> np.ndarray:
        snap = self.engine.snapshot()
        return np.asarray(snap.state[:3] if snap is not None else self.engine.preset.simulation.position, dtype=float)

    def _set_initial_camera(self, target) -> None:
        """Where a tab opened later starts (then it is framed with its own field of view)."""
        pos, look = framing_pose(target, self.scene.extent)
        cam = self.server.initial_camera
        cam.position, cam.look_at = pos, look
        cam.near = max(1e-3, 0.02 * self.scene.extent)

    def _reframe_all(self) -> None:
        """Every tab's camera framed on the vehicle (after a preset load or a new layout)."""
        target = self._vehicle_position()
        self._set_initial_camera(target)
        for view in self._tab_views():
            try:
                view.camera.frame(target, self.scene.extent)
            except Exception:
                log.debug("framing the camera of client %s failed", view.client.client_id, exc_info=True)

    # ------------------------------------------------------------ render loop
    def start(self) -> None:
        self.background.start()
        if self.exercise is not None:
            self.exercise.start()
        self._render_thread = threading.Thread(target=self._render_loop, name="nrotor-lab-render", daemon=True)
        self._render_thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._render_thread is not None:
            self._render_thread.join(2.0)
        self.background.stop()
        self.tuning.stop()
        self.submitter.stop()
        if self.exercise is not None:
            self.exercise.stop()
        self.robustness.close()

    def _render_loop(self) -> None:
        period = 1.0 / POSE_HZ
        due = {
            "plot": 0.0,
            "trail": 0.0,
            "status": 0.0,
            "camera": 0.0,
            "scenario": 0.0,
            "estimation": 0.0,
            "tuning": 0.0,
        }
        every = {"plot": 1 / PLOT_HZ, "trail": 1 / TRAIL_HZ, "status": 1 / STATUS_HZ, "camera": 1 / CAMERA_HZ,
                 "scenario": 1 / SCENARIO_HZ, "estimation": 1 / ESTIMATION_HZ, "tuning": 1 / TUNING_HZ}  # fmt: skip
        next_frame = time.perf_counter()
        cpu0 = time.thread_time()
        last_version = None
        self._last_vehicle = None
        while not self._stop.is_set():
            t0 = time.perf_counter()
            try:
                snap = self.engine.snapshot()
                if self._fresh_start.is_set():  # a preset load: the new vehicle, fresh plots, cameras framed
                    self._fresh_start.clear()
                    self._follow_vehicle()
                    self.plots.clear()
                    self._reframe_all()
                    last_version = None  # the status path runs in this iteration too
                if snap is not None:
                    if snap.config_version != last_version or t0 >= due["status"]:
                        preset = self._follow_vehicle()
                        self.scene.show_ghost(not preset.estimation.ideal)
                        last_version = snap.config_version
                    self.scene.update_pose(snap)
                    for name, when in list(due.items()):
                        if t0 >= when:
                            # from the due time, not from now: 20 Hz on 30 Hz frames stays 20 Hz (from now, every
                            # tick waited for the next frame after its period and ran at 15 Hz); a tick late by
                            # more than a period starts afresh
                            due[name] = when + every[name] if t0 - when < every[name] else t0 + every[name]
                            getattr(self, f"_tick_{name}")(snap)
            except Exception:
                self.render_failures += 1
                log.exception("render loop iteration failed")
                time.sleep(0.2)
            self.frame_times.append(time.perf_counter() - t0)
            self.render_cpu_s = time.thread_time() - cpu0
            if len(self.frame_times) > 2000:
                del self.frame_times[:1000]
            next_frame += period
            delay = next_frame - time.perf_counter()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_frame = time.perf_counter()

    def _follow_vehicle(self):
        """The engine's preset; the scene, charts and layout listeners follow a new vehicle first."""
        preset = self.engine.preset
        if self._last_vehicle is None or preset.vehicle is not self._last_vehicle:
            self._vehicle_changed(preset.vehicle)
            self._last_vehicle = preset.vehicle
        return preset

    def _vehicle_changed(self, vehicle) -> None:
        if layout_signature(vehicle) != self.scene.signature:
            extent = self.scene.extent
            with self.ctx.rebuild_lock:
                self.scene.build(vehicle)
                self.plots.build_thrust(vehicle.n_rotors)
                for fn in self.ctx.layout_listeners:
                    fn(vehicle)
            if self.scene.extent != extent:
                self._reframe_all()  # another size: every tab sees it framed again
        else:
            self.scene.update_vehicle(vehicle)

    def _tick_plot(self, snap) -> None:
        hist = self.engine.history(seconds=self.plots.window_seconds)
        preset = self.engine.preset
        self.plots.update(hist, preset.vehicle, estimating=not preset.estimation.ideal)

    def _tick_trail(self, snap) -> None:
        """Each tab's trail, as long as that tab asks for (one history read for all)."""
        views = self._tab_views()
        longest = max((v.trail_seconds for v in views), default=0.0)
        hist = history_view(self.engine.history(seconds=longest)) if longest > 0 else None
        here = np.asarray(snap.state[None, :3], dtype=float)
        done: dict = {}
        for view in views:
            seconds = view.trail_seconds
            if seconds not in done:
                if seconds <= 0 or hist is None:
                    done[seconds] = np.zeros((2, 3))  # no trail: one segment of zero length
                else:
                    t, pos = hist["t"], hist["position"]
                    pos = pos[int(np.searchsorted(t, t[-1] - seconds)) :]
                    step = max(1, -(-len(pos) // TRAIL_POINTS))
                    done[seconds] = np.vstack([pos[::step], here])
            try:
                update_trail(view.trail, done[seconds])
            except RuntimeError:  # the tab has gone meanwhile (viser refuses writes to its removed nodes)
                log.debug("trail of client %s not updated", view.client.client_id, exc_info=True)

    def _tick_status(self, snap) -> None:
        self.simulation.tick(snap, getattr(self.engine, "counters", None))
        self.controller.tick(self.engine.preset)

    def _tick_scenario(self, snap) -> None:
        status = getattr(self.engine, "scenario_status", None)
        if status is not None:
            self.scenario.tick(status())

    def _tick_tuning(self, snap) -> None:
        self.tuning.tick(snap)

    def _tick_estimation(self, snap) -> None:
        preset = self.engine.preset
        hist = None if preset.estimation.ideal else self.engine.history(seconds=self.plots.window_seconds)
        self.estimation.tick(preset, hist)

    def _tick_camera(self, snap) -> None:
        """Tabs whose camera follows the vehicle keep their offset from it."""
        p = np.asarray(snap.state[:3], dtype=float)
        for view in self._tab_views():
            if not view.follows:
                continue
            try:
                # a hovering vehicle's jitter moves no camera (the user's orbit waits for the camera to rest)
                view.camera.follow(p, tolerance=FOLLOW_TOLERANCE * self.scene.extent)
            except Exception:
                log.debug("camera update for client %s failed", view.client.client_id, exc_info=True)
