"""Each browser tab's camera: framing the vehicle by its size, and following it (issue 12).

Framing puts the camera on a fixed viewing direction (from behind-left, above) at the
distance where the vehicle's drawn extent (:func:`app.scene.vehicle_extent`: the farthest
rotor disc's edge) spans :data:`FRAME_FRACTION` of the tab's narrower view direction, from
the field of view and aspect the tab reports. A Crazyflie and a 2 kg hexa therefore come up
the same size on screen, in a wide window and in a narrow one.

Following keeps the camera's offset from the vehicle: the offset is the framing one until
the user orbits or zooms, then the user's. A tab reports its camera back after every change,
also after one the server made; reports made before it had applied a framing still carry
the camera it had before, and while it moves there it may report the way in between. So
after a framing no report is taken as the user's until one shows the framing's offset (or
:data:`ECHO_TIMEOUT_S` has passed). Without this, a tab whose report crossed the framing went
back to the old offset: after a hexa, the Crazyflie came up as a dot (a browser rendering in
software on a loaded machine lags by seconds, so the timeout is long).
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
#: after a framing, reports count as the user's again after this long even if none showed it [s]
ECHO_TIMEOUT_S = 15.0
#: a reported offset within this fraction of the framing's is the framing come back
ECHO_TOLERANCE = 0.01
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


class TabCamera:
    """One tab's camera: :meth:`frame` it on the vehicle, :meth:`follow` the vehicle.

    ``client`` is the tab's viser ``ClientHandle``; ``clock`` gives seconds (monotonic).
    Register :meth:`on_report` with ``client.camera.on_update``.
    """

    def __init__(self, client, clock=time.monotonic):
        self.client = client
        self._clock = clock
        self._lock = threading.Lock()
        self.offset: np.ndarray | None = None  # camera position minus look-at
        self._expect = None  # (the framing's offset, until): reports before it came back are old
        self._sent = None  # (target, offset) last sent by follow()

    def frame(self, target, extent: float) -> None:
        """Frame the vehicle (``extent`` [m]) at ``target`` with this tab's field of view and aspect."""
        cam = self.client.camera
        fov = float(getattr(cam, "fov", DEFAULT_FOV) or DEFAULT_FOV)
        width, height = getattr(cam, "image_width", 0) or 0, getattr(cam, "image_height", 0) or 0
        aspect = width / height if width and height else 1.0
        pos, look = framing_pose(target, extent, fov, aspect)
        with self._lock:
            self.offset = pos - look
            self._expect = (self.offset.copy(), self._clock() + ECHO_TIMEOUT_S)
            self._sent = (np.asarray(look, dtype=float), self.offset.copy())
        with self.client.atomic():
            cam.near = max(1e-3, NEAR_FRACTION * extent)
            cam.look_at = look
            cam.position = pos

    def on_report(self, camera) -> None:
        """The tab reported its camera: after the framing came back, a user's orbit or zoom sets the offset."""
        offset = np.asarray(camera.position, dtype=float) - np.asarray(camera.look_at, dtype=float)
        with self._lock:
            if self._expect is not None:
                want, until = self._expect
                back = np.linalg.norm(offset - want) <= ECHO_TOLERANCE * max(float(np.linalg.norm(want)), 1e-9)
                if not back and self._clock() < until:
                    return  # sent before the tab had applied the framing, or on its way there
                self._expect = None
            self.offset = offset

    def follow(self, target, tolerance: float) -> bool:
        """Keep the offset from the vehicle at ``target``; True if something was sent.

        Nothing is sent while the target moved less than ``tolerance`` [m] and the offset is unchanged.
        """
        p = np.asarray(target, dtype=float)
        with self._lock:
            offset = None if self.offset is None else self.offset.copy()
            last = self._sent
            if offset is None:
                return False
            if last is not None and np.allclose(last[0], p, atol=tolerance) and np.array_equal(last[1], offset):
                return False
            self._sent = (p, offset)
        cam = self.client.camera
        with self.client.atomic():
            cam.look_at = p
            cam.position = p + offset
        return True
