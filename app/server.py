"""Wiring: the viser server's layout, the panels, and the fixed-rate render loop.

Three parts, kept apart (see the panels for the first two):

1. build the GUI (``server.gui``: shared by every browser tab, so an edit in one tab
   shows in all, and a tab opened later gets the current state);
2. bind callbacks: each turns an event into a request for :class:`~app.state.Submitter`;
3. :class:`Dashboard`'s render loop: at fixed rates it reads the engine's latest
   snapshot and history and updates the scene and plots. It never integrates physics
   and never waits for the simulation thread.
"""

from __future__ import annotations

import contextlib
import io
import logging
import threading
import time
from pathlib import Path

import numpy as np
import viser

from nrotor_core.userpresets import SHIPPED_DIR

from .background import Background
from .context import Context
from .panels.analysis import AnalysisPanel
from .panels.controller import ControllerPanel
from .panels.estimation import EstimationPanel
from .panels.presets import PresetsPanel
from .panels.reference import ReferencePanel
from .panels.rotors import RotorsPanel
from .panels.scenario import ScenarioPanel
from .panels.simulation import SimulationPanel
from .panels.vehicle import VehiclePanel
from .plots import LivePlots, history_view
from .scene import VehicleScene, layout_signature
from .state import Submitter

log = logging.getLogger("nrotor-lab")

#: render loop rates [Hz]
POSE_HZ = 30.0
PLOT_HZ = 20.0
TRAIL_HZ = 10.0
STATUS_HZ = 4.0
CAMERA_HZ = 15.0
SCENARIO_HZ = 10.0  # the next event's countdown
ESTIMATION_HZ = 2.0  # the Estimation tab's RMS line



def make_server(host: str = "127.0.0.1", port: int = 8080) -> viser.ViserServer:
    """A viser server bound to ``host`` (loopback unless asked) with the share button hidden.

    viser prints a banner with the URL; nrotor-lab prints its own line instead.
    """
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host=host, port=port, verbose=False)
    server.gui.configure_theme(show_share_button=False, control_width="large", dark_mode=False,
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
        self.plot_panel.set_width(420)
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
    """

    def __init__(self, server, engine, shipped_dir=SHIPPED_DIR, layout: Layout | None = None):
        self.server = server
        self.engine = engine
        self.submitter = Submitter(engine, self._on_error)
        self.ctx = Context(server=server, engine=engine, submitter=self.submitter, shipped_dir=Path(shipped_dir))
        self._stop = threading.Event()
        self._render_thread = None
        self.frame_times: list = []  # wall seconds per render iteration (benchmark)
        self.render_cpu_s = 0.0  # CPU time of the render thread so far (benchmark)
        self._camera_offsets: dict = {}  # client id -> camera position minus look-at (follow mode)
        self._camera_sent: dict = {}  # client id -> (target, offset) last sent
        preset = engine.preset
        self.layout = layout or Layout(server)
        for note in self.layout.notes:
            note.remove()
        self.scene = VehicleScene(server)
        self.scene.show_ghost(not preset.estimation.ideal)
        self.scene.build(preset.vehicle)
        self._build_gui(preset)
        self.background = Background(engine, self.analysis, self.rotors)
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(lambda client: self._camera_offsets.pop(client.client_id, None))
        pos, look = self.scene.camera_pose(preset.simulation.position)
        server.initial_camera.position = pos
        server.initial_camera.look_at = look
        server.initial_camera.near = max(1e-3, 0.02 * self.scene.L)

    # ------------------------------------------------------------ GUI
    def _build_gui(self, preset) -> None:
        gui = self.server.gui
        ctx = self.ctx
        self.header = gui.add_markdown(f"**{preset.name}**")
        self.error_md = gui.add_markdown("", visible=False)
        tabs = gui.add_tab_group()
        with tabs.add_tab("Controller", viser.Icon.ADJUSTMENTS):
            self.controller = ControllerPanel(ctx)
        with tabs.add_tab("Estimation", viser.Icon.GHOST):
            self.estimation = EstimationPanel(ctx)
        with tabs.add_tab("Vehicle", viser.Icon.DRONE):
            self.vehicle = VehiclePanel(ctx)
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
        with tabs.add_tab("Presets", viser.Icon.FILE):
            self.presets = PresetsPanel(ctx)
        self.simulation.frame_camera.on_click(lambda e: self._frame_camera(e.client))
        self.plots = LivePlots(gui, self.layout.plot_tab, preset.vehicle.n_rotors, self.layout.estimation_tab,
                               estimating=not preset.estimation.ideal)  # fmt: skip
        ctx.syncers.append(lambda p: self._set_header(p))

    def _set_header(self, preset) -> None:
        self.header.content = f"**{preset.name}**"

    #: after a refused change, controls go back to what flies once no edit came for this long [s]
    REVERT_AFTER_S = 1.5

    def _on_error(self, err: Exception, what: str) -> None:
        """The engine refused a change: say why everywhere, then show what is really flying.

        The controls are put back only after a pause in editing: viser sends a number box at
        every key, so typing 0.05 passes through an invalid 0 that must not undo the typing.
        """
        text = str(err)
        self.error_md.content = f"**{what}** (still flying the last valid configuration): {text}"
        self.error_md.visible = True
        self.ctx.notify(what, text, error=True)
        seen = self.submitter.events_in

        def revert():
            if self.submitter.events_in == seen and not self._stop.is_set():
                self.ctx.sync_all(self.engine.preset)
                self.error_md.visible = False

        timer = threading.Timer(self.REVERT_AFTER_S, revert)
        timer.daemon = True
        timer.start()

    def _on_connect(self, client) -> None:
        self._frame_camera(client)

        async def moved(camera) -> None:  # the user orbits or zooms: follow at that offset
            self._camera_offsets[client.client_id] = np.asarray(camera.position) - np.asarray(camera.look_at)

        client.camera.on_update(moved)

    def _frame_camera(self, client) -> None:
        """Put ``client``'s camera at the framing distance from the vehicle (scaled to its size)."""
        if client is None:
            return
        snap = self.engine.snapshot()
        target = snap.state[:3] if snap is not None else self.engine.preset.simulation.position
        pos, look = self.scene.camera_pose(target)
        self._camera_offsets[client.client_id] = pos - look
        with client.atomic():
            client.camera.position = pos
            client.camera.look_at = look

    # ------------------------------------------------------------ render loop
    def start(self) -> None:
        self.background.start()
        self._render_thread = threading.Thread(target=self._render_loop, name="nrotor-lab-render", daemon=True)
        self._render_thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._render_thread is not None:
            self._render_thread.join(2.0)
        self.background.stop()
        self.submitter.stop()

    def _render_loop(self) -> None:
        period = 1.0 / POSE_HZ
        due = {"plot": 0.0, "trail": 0.0, "status": 0.0, "camera": 0.0, "scenario": 0.0, "estimation": 0.0}
        every = {"plot": 1 / PLOT_HZ, "trail": 1 / TRAIL_HZ, "status": 1 / STATUS_HZ, "camera": 1 / CAMERA_HZ,
                 "scenario": 1 / SCENARIO_HZ, "estimation": 1 / ESTIMATION_HZ}  # fmt: skip
        next_frame = time.perf_counter()
        cpu0 = time.thread_time()
        last_version = None
        last_vehicle = None
        while not self._stop.is_set():
            t0 = time.perf_counter()
            try:
                snap = self.engine.snapshot()
                if snap is not None:
                    if snap.config_version != last_version or t0 >= due["status"]:
                        preset = self.engine.preset
                        vehicle = preset.vehicle
                        if last_vehicle is None or vehicle is not last_vehicle:
                            self._vehicle_changed(vehicle)
                            last_vehicle = vehicle
                        self.scene.show_ghost(not preset.estimation.ideal)
                        last_version = snap.config_version
                    self.scene.update_pose(snap)
                    for name, when in list(due.items()):
                        if t0 >= when:
                            due[name] = t0 + every[name]
                            getattr(self, f"_tick_{name}")(snap)
            except Exception:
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

    def _vehicle_changed(self, vehicle) -> None:
        if layout_signature(vehicle) != self.scene.signature:
            with self.ctx.rebuild_lock:
                self.scene.build(vehicle)
                self.plots.build_thrust(vehicle.n_rotors)
                for fn in self.ctx.layout_listeners:
                    fn(vehicle)
        else:
            self.scene.update_vehicle(vehicle)

    def _tick_plot(self, snap) -> None:
        hist = self.engine.history(seconds=self.plots.window_seconds)
        preset = self.engine.preset
        self.plots.update(hist, preset.vehicle, estimating=not preset.estimation.ideal)

    def _tick_trail(self, snap) -> None:
        seconds = float(self.simulation.trail.value)
        if seconds <= 0:
            self.scene.update_trail(np.zeros((2, 3)))
            return
        view = history_view(self.engine.history(seconds=seconds))
        if view is not None:
            pos = view["position"]
            step = max(1, len(pos) // 300)
            self.scene.update_trail(np.vstack([pos[::step], snap.state[None, :3]]))

    def _tick_status(self, snap) -> None:
        self.simulation.tick(snap, getattr(self.engine, "counters", None))
        self.controller.tick(self.engine.preset)

    def _tick_scenario(self, snap) -> None:
        status = getattr(self.engine, "scenario_status", None)
        if status is not None:
            self.scenario.tick(status())

    def _tick_estimation(self, snap) -> None:
        preset = self.engine.preset
        hist = None if preset.estimation.ideal else self.engine.history(seconds=self.plots.window_seconds)
        self.estimation.tick(preset, hist)

    def _tick_camera(self, snap) -> None:
        if not self.simulation.follow.value:
            return
        p = np.asarray(snap.state[:3], dtype=float)
        for cid, client in list(self.server.get_clients().items()):
            offset = self._camera_offsets.get(cid)
            if offset is None:
                continue
            last = self._camera_sent.get(cid)
            if last is not None and np.allclose(last[0], p, atol=1e-3 * self.scene.L) and np.array_equal(last[1], offset):
                continue  # nothing moved: send nothing
            self._camera_sent[cid] = (p, offset)
            try:
                cam = client.camera
                with client.atomic():
                    cam.look_at = p
                    cam.position = p + offset
            except Exception:
                log.debug("camera update for client %s failed", cid, exc_info=True)
