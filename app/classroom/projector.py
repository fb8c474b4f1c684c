""" "Show on projector": one student's vehicle and live plots, mirrored on the instructor's page.

The mirror reads the student's session (:meth:`~app.classroom.sessions.StudentSession.frame`:
the engine's snapshot and history, as the student's own dashboard reads them, from the
session's process when it has one) and draws it with the dashboard's own pieces (:class:`app.scene.VehicleScene`,
:class:`app.plots.LivePlots`) on the instructor's server; it never writes to the session, so
the student keeps control and the projector cannot change anything.
"""

from __future__ import annotations

import logging
import threading

import numpy as np

from ..camera import framing_pose
from ..context import plain
from ..plots import LivePlots
from ..scene import VehicleScene, layout_signature

log = logging.getLogger("nrotor-lab")

POSE_HZ = 20.0
PLOT_EVERY = 2  # plots at POSE_HZ / PLOT_EVERY


class Projector:
    """The mirror on ``server`` (its ``layout``: :class:`app.server.Layout`)."""

    def __init__(self, server, layout, preset):
        self.server = server
        self.scene = VehicleScene(server)
        self.scene.build(preset.vehicle)
        self._vehicle = preset.vehicle
        with layout.plot_tab:
            self.title = server.gui.add_markdown("**On the projector:** nobody yet (choose a student).")
        self.plots = LivePlots(server.gui, layout.plot_tab, preset.vehicle.n_rotors, layout.estimation_tab,
                               estimating=not preset.estimation.ideal)  # fmt: skip
        self.session = None
        self._drawn = (None, None)  # the session and configuration version whose vehicle is drawn
        self._estimating = not preset.estimation.ideal
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="nrotor-lab-projector", daemon=True)
        self.frames = 0  # mirrored frames (tests)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)

    def attach(self, client) -> None:
        self.plots.attach(client)

    def detach(self, client_id) -> None:
        self.plots.detach(client_id)

    def show(self, session) -> None:
        """Mirror ``session`` (None: nobody)."""
        with self._lock:
            self.session = session
            self.frames = 0
        self.title.content = (
            f"**On the projector:** {plain(session.name)}" if session else "**On the projector:** nobody"
        )
        self.plots.clear()
        if session is not None:
            try:
                snap = self._follow(session, session.frame(None)).snapshot
            except Exception as err:  # noqa: BLE001 - its session ended meanwhile (a process of its own)
                self._ended(session, err)
                return
            pos, look = framing_pose(np.asarray(snap.state[:3], dtype=float), self.scene.extent)
            cam = self.server.initial_camera
            cam.position, cam.look_at = pos, look
            for client in self.server.get_clients().values():
                try:
                    client.camera.position, client.camera.look_at = pos, look
                except Exception:
                    log.debug("framing the projector camera failed", exc_info=True)

    def _follow(self, session, frame):
        """Draw ``frame``'s vehicle if its configuration changed (:meth:`StudentSession.frame`)."""
        if frame.vehicle is not None:
            vehicle = frame.vehicle
            if layout_signature(vehicle) != self.scene.signature:
                self.scene.build(vehicle)
                self.plots.build_thrust(vehicle.n_rotors)
            else:
                self.scene.update_vehicle(vehicle)
            self._vehicle, self._estimating = vehicle, frame.estimating
            self._drawn = (session, frame.version)
        return frame

    def _ended(self, session, err) -> None:
        log.warning("the projector stops showing %s (%s)", session.name, err)
        with self._lock:
            if self.session is session:
                self.session = None
        self.title.content = f"**On the projector:** nobody ({plain(session.name)}'s session has ended)"

    def _run(self) -> None:
        k = 0
        while not self._stop.wait(1.0 / POSE_HZ):
            with self._lock:
                session = self.session
            if session is None:
                continue
            if not session.alive:
                self._ended(session, "its process ended")
                continue
            try:
                k += 1
                plot = k % PLOT_EVERY == 0
                drawn, version = self._drawn
                frame = session.frame(
                    self.plots.window_seconds if plot else None, version if drawn is session else None
                )
                self._follow(session, frame)
                self.scene.show_ghost(self._estimating)
                self.scene.update_pose(frame.snapshot)
                if plot:
                    self.plots.update(frame.history, self._vehicle, estimating=self._estimating)
                self.frames += 1
            except Exception as err:
                if not session.alive:  # its process ended during the request
                    self._ended(session, err)
                    continue
                log.exception("the projector's frame failed")
                self._stop.wait(0.5)
