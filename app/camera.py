"""Each browser tab's camera: framing the vehicle by its size, and following it (issue 12).

Framing puts the camera on a fixed viewing direction (from behind-left, above) at the
distance where the vehicle's drawn extent (:func:`app.scene.vehicle_extent`: the farthest
rotor disc's edge) spans :data:`FRAME_FRACTION` of the tab's narrower view direction, from
the field of view and aspect the tab reports. A Crazyflie and a 2 kg hexa therefore come up
the same size on screen, in a wide window and in a narrow one. Until the user moves the
camera, a tab whose canvas changes shape (the page laid out, the window resized) is framed
again for its new aspect.

Following keeps the camera's offset from the vehicle: the offset is the framing one until
the user orbits or zooms, then the user's. A tab reports its camera back after every change,
also after one the server made, but what it reports is not always a camera anyone chose:
viser's client eases its camera towards where the server puts it and reports the eased
position with the *final* look-at, and a tab under load reports a framing seconds late (one
answered 20 s late, rendering in software on a loaded machine). So a reported offset is
taken as the user's only when all three hold:

* the tab shows the look-at sent last and nothing was sent for :data:`SETTLE_S` (its camera
  has come to rest where the server put it); a tab at rest looking elsewhere (viser's orbit
  origin can put back a look-at of before) is sent the look-at again;
* it is not the current offset (following, or a framing come back);
* it is none of the last :data:`OLD_OFFSETS` offsets this tab had (framings, earlier user
  offsets, the tab's starting camera), which late reports still carry.

Without the last rule, a tab whose report crossed a framing went back to the old offset
(after a hexa, the Crazyflie came up as a dot); without the first, the easing's offsets were
taken as the user's and a tab could stay looking beside the vehicle. While the vehicle moves
quickly the camera keeps its offset (an orbit waits for the vehicle to settle).
"""

from __future__ import annotations

import logging
import math
import threading
import time

import numpy as np

log = logging.getLogger("nrotor-lab")

#: the vehicle's extent spans this fraction of the narrower view direction when framed
FRAME_FRACTION = 0.35
#: the viewing direction (from the vehicle towards the camera), inertial frame, z up
VIEW_DIRECTION = np.array([-3.2, -4.2, 2.4]) / np.linalg.norm([-3.2, -4.2, 2.4])
#: viser's default vertical field of view [rad] (a tab that has not reported one)
DEFAULT_FOV = math.radians(75.0)
#: reported offsets within this fraction of a known one are that one (a browser keeps float32)
SAME_OFFSET = 0.01
#: how many of a tab's earlier offsets are recognised in its late reports
OLD_OFFSETS = 8
#: a reported look-at within this fraction of the camera's distance is the one sent (a wheel zoom
#: that dollies towards the cursor moves it a little; a tab looking elsewhere is off by far more)
SAME_LOOK = 0.05
#: a report is the user's only after the server has sent this tab nothing for this long [s]
SETTLE_S = 0.5
#: a framed tab whose canvas aspect changes by more than this fraction is framed again
ASPECT_CHANGE = 0.02
#: near clipping plane: this fraction of the vehicle's extent
NEAR_FRACTION = 0.02


def framing_distance(extent: float, fov: float = DEFAULT_FOV, aspect: float = 1.0) -> float:
    """Distance [m] at which a sphere of radius ``extent`` spans :data:`FRAME_FRACTION` of the view.

    ``fov`` is the vertical field of view [rad], ``aspect`` width / height; the narrower of
    the two view directions decides.
    """
    half_v = 0.5 * float(fov)
    half_narrow = math.atan(math.tan(half_v) * min(1.0, float(aspect))) if aspect > 0 else half_v
    return float(extent) / math.tan(FRAME_FRACTION * half_narrow)


def framing_pose(target, extent: float, fov: float = DEFAULT_FOV, aspect: float = 1.0):
    """Camera ``(position, look_at)`` framing a vehicle of ``extent`` at ``target``."""
    target = np.asarray(target, dtype=float)
    return target + VIEW_DIRECTION * framing_distance(extent, fov, aspect), target


def project(point, position, look_at, fov: float, width: float, height: float, up=(0.0, 0.0, 1.0)):
    """Pixel ``(u, v)`` and depth of inertial ``point`` seen by a camera at ``position`` looking at
    ``look_at`` (viser's orbit controls keep ``up`` up): what a tab shows for the camera it reports.

    OpenCV convention as in viser (+z forward, +y down, +x right); ``fov`` is vertical, so the
    focal length is ``(height / 2) / tan(fov / 2)`` pixels. (A tab's reported ``wxyz`` lags a
    position set by the server until the tab reports again; position and look-at do not.)
    """
    position = np.asarray(position, dtype=float)
    forward = np.asarray(look_at, dtype=float) - position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=float))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    pc = np.array([right, down, forward]) @ (np.asarray(point, dtype=float) - position)
    f = 0.5 * height / math.tan(0.5 * fov)
    return f * pc[0] / pc[2] + 0.5 * width, f * pc[1] / pc[2] + 0.5 * height, float(pc[2])


def _view(camera) -> tuple[float, float]:
    """``(vertical fov [rad], aspect)`` a tab reports (viser's defaults before it has)."""
    fov = float(getattr(camera, "fov", DEFAULT_FOV) or DEFAULT_FOV)
    width, height = getattr(camera, "image_width", 0) or 0, getattr(camera, "image_height", 0) or 0
    return fov, (width / height if width and height else 1.0)


def _same(a, b) -> bool:
    """Two offsets equal up to :data:`SAME_OFFSET` of the second's length."""
    b = np.asarray(b, dtype=float)
    return bool(np.linalg.norm(np.asarray(a, dtype=float) - b) <= SAME_OFFSET * max(float(np.linalg.norm(b)), 1e-9))


class TabCamera:
    """One tab's camera: :meth:`frame` it on the vehicle, :meth:`follow` the vehicle.

    ``client`` is the tab's viser ``ClientHandle``; ``clock`` gives seconds (monotonic).
    :meth:`listen` registers :meth:`on_report` for the tab's camera reports.
    """

    def __init__(self, client, clock=time.monotonic):
        self.client = client
        self._clock = clock
        self._lock = threading.Lock()
        self._sent_at = -math.inf  # when the server last moved this tab's camera
        self._strayed = False  # the tab, at rest, looks elsewhere than it was sent: send it again
        self.offset: np.ndarray | None = None  # camera position minus look-at
        self._old: list = []  # offsets this tab had before the current one, newest last
        self._sent = None  # (target, offset) last sent by follow()
        self._framing = None  # (extent, fov, aspect) of the framing the camera still has; None once the user moved it

    def frame(self, target, extent: float) -> None:
        """Frame the vehicle (``extent`` [m]) at ``target`` with this tab's field of view and aspect."""
        cam = self.client.camera
        fov, aspect = _view(cam)
        pos, look = framing_pose(target, extent, fov, aspect)
        shown = np.asarray(cam.position, dtype=float) - np.asarray(cam.look_at, dtype=float)  # last reported or set
        with self._lock:
            for old in (shown, self.offset):
                self._retire(old)
            self.offset = pos - look
            self._framing = (float(extent), fov, aspect)
            self._sent = (np.asarray(look, dtype=float), self.offset.copy())
            self._sent_at = self._clock()
        with self.client.atomic():
            cam.near = max(1e-3, NEAR_FRACTION * extent)
            cam.look_at = look
            cam.position = pos

    def listen(self) -> None:
        """Take the tab's camera reports as they arrive (viser's loop, in order).

        The report message itself is read, not ``client.camera``: the render thread's
        :meth:`follow` writes into that handle's state, and a look-at written there between
        viser storing a report and this reading it gave an offset nobody chose.
        """
        from viser import _messages

        conn = getattr(self.client, "_websock_connection", None)
        if conn is not None and hasattr(conn, "register_handler"):
            conn.register_handler(_messages.ViewerCameraMessage, lambda _client_id, message: self.on_report(message))
            return

        async def reported(camera) -> None:  # another viser: the handle (the race above remains)
            self.on_report(camera)

        self.client.camera.on_update(reported)

    def on_report(self, camera) -> None:
        """The tab reported its camera (``position``, ``look_at``): after the framing came back, a
        user's orbit or zoom sets the offset."""
        look = np.asarray(camera.look_at, dtype=float)
        offset = np.asarray(camera.position, dtype=float) - look
        with self._lock:
            if self._framing is not None and getattr(camera, "image_height", 0):  # still framed: a new canvas shape?
                extent, fov0, aspect0 = self._framing
                fov, aspect = _view(camera)
                if abs(aspect - aspect0) > ASPECT_CHANGE * aspect0 or abs(fov - fov0) > ASPECT_CHANGE * fov0:
                    self._retire(self.offset)
                    self.offset = VIEW_DIRECTION * framing_distance(extent, fov, aspect)
                    self._framing = (extent, fov, aspect)  # follow() sends it
            at_rest = self._clock() - self._sent_at >= SETTLE_S
            sent = self._sent
            if sent is not None and np.linalg.norm(look - sent[0]) > SAME_LOOK * max(
                float(np.linalg.norm(offset)), 1e-9
            ):
                self._strayed = at_rest  # on its way (the easing), or at rest looking elsewhere: sent again
                return
            if self.offset is not None and _same(offset, self.offset):
                return  # the current offset: following, or a framing come back
            if any(_same(offset, old) for old in self._old):
                return  # a report from before the tab had applied a change of ours
            if not at_rest:
                return  # the tab is still on its way to what was sent last
            self._retire(self.offset)
            self.offset = offset  # the user orbited or zoomed
            self._framing = None
            # the tab already shows it: following sends nothing until the vehicle moves (sending it back
            # would fight the rest of the user's gesture, whose later reports then never came to rest)
            self._sent = (look if sent is None else sent[0], offset.copy())

    def _retire(self, offset) -> None:
        """Remember ``offset`` as one this tab had (late reports of it are not the user's)."""
        if offset is None or (self.offset is not None and offset is not self.offset and _same(offset, self.offset)):
            return
        kept = [o for o in self._old if not _same(o, offset)]
        self._old = kept[len(kept) - OLD_OFFSETS + 1 :] + [np.array(offset, dtype=float)]

    def follow(self, target, tolerance: float) -> bool:
        """Keep the offset from the vehicle at ``target``; True if something was sent.

        Nothing is sent while the target moved less than ``tolerance`` [m] and the offset is
        unchanged, unless the tab was found at rest looking elsewhere.
        """
        p = np.asarray(target, dtype=float)
        with self._lock:
            offset = None if self.offset is None else self.offset.copy()
            last = self._sent
            if offset is None:
                return False
            unchanged = last is not None and np.allclose(last[0], p, atol=tolerance) and np.array_equal(last[1], offset)
            if unchanged and not self._strayed:
                return False
            self._strayed = False
            self._sent = (p, offset)
            self._sent_at = self._clock()
        cam = self.client.camera
        with self.client.atomic():
            cam.look_at = p
            cam.position = p + offset
        return True
