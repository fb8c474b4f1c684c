"""The 3D scene: built from the vehicle's layout, posed from engine snapshots.

Everything is sized from one length, the vehicle's radius ``L`` (the farthest rotor from
the centre), so a 3 cm Crazyflie and a 1 m octo-rotor look alike; each tab's camera frames
the vehicle's drawn extent (:func:`vehicle_extent`, :mod:`app.camera`).
The body frame ``/vehicle`` sits at the centre of gravity (sec. 2.1); its children
(body, arms, rotor discs, thrust arrows, axes, labels) follow it. A tilted rotor's disc is
turned square to its thrust direction and its arrow points along it (issue 14). The reference marker
and the ground grid live in the inertial frame (z up), shared by every tab; the trail is
each tab's own (``client.scene``, :func:`add_trail`), as long as that tab asks for.

The ghost ``/ghost`` (translucent body, arms and rotor discs, no arrows) is posed from the
estimate the controllers fly on (``Snapshot.estimate``, issue 7); it is shown only while
an estimator is on (:meth:`VehicleScene.show_ghost`).

No physics here: colours, arrow lengths and poses are read off the snapshot and the
engine's current vehicle.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from nrotor_core.kernels.plant import euler_to_quaternion

log = logging.getLogger("nrotor-lab")

SPIN_COLOURS = {  # sign of c = spin direction (sec. 2.2)
    -1: np.array([40, 120, 230]),  # c < 0
    1: np.array([240, 140, 30]),  # c > 0
}
DAMAGED = np.array([220, 30, 30])
FAILED = np.array([130, 130, 130])
THRUST_OK = (60, 190, 90)
THRUST_SATURATED = (230, 30, 30)
REFERENCE_COLOUR = (250, 200, 0)
TRAIL_COLOUR = (120, 60, 200)
GHOST_COLOUR = (0, 180, 200)
GHOST_OPACITY = 0.35
#: ground grid size in cells (a cell is about the vehicle's diameter)
GRID_CELLS = 60


def _disc_mesh(segments: int = 32):
    """A flat cylinder of radius 1 and height 1 centred at the origin (scaled per instance)."""
    a = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)])
    top = np.column_stack([ring, np.full(segments, 0.5)])
    bot = np.column_stack([ring, np.full(segments, -0.5)])
    verts = np.vstack([top, bot, [[0, 0, 0.5], [0, 0, -0.5]]]).astype(np.float32)
    ct, cb = 2 * segments, 2 * segments + 1
    faces = []
    for i in range(segments):
        j = (i + 1) % segments
        faces += [[ct, i, j], [cb, segments + j, segments + i], [i, segments + i, segments + j], [i, segments + j, j]]
    return verts, np.array(faces, dtype=np.uint32)


def _box_mesh():
    """Unit cube centred at the origin."""
    v = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], dtype=np.float32)
    f = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]  # fmt: skip
    return v, np.array(f, dtype=np.uint32)


def _yaw_quat(angle: float):
    return (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))


def estimate_pose(estimate) -> tuple[np.ndarray, np.ndarray]:
    """``(position, wxyz)`` of an estimated 12-state ``[p, v, roll/pitch/yaw, Euler rates]``.

    The quaternion is the plant kernel's :func:`~nrotor_core.kernels.plant.euler_to_quaternion`
    (intrinsic z-y'-x'', sec. 2.3.1), whose rotation matrix is ``(I)R(B)`` of eq. 2.3.
    """
    e = np.asarray(estimate, dtype=float)
    q = np.empty(4)
    euler_to_quaternion(e[6], e[7], e[8], q)
    return e[0:3].copy(), q


def vehicle_scale(vehicle) -> float:
    """``L``: distance of the farthest rotor from the geometric centre [m] (at least 1 cm)."""
    return max(float(np.max(np.hypot(*vehicle.positions.T))), 0.01)


def disc_radius(vehicle) -> float:
    """Rotor disc radius: 42 % of the closest rotor spacing, at most 0.6 L."""
    pos = vehicle.positions
    L = vehicle_scale(vehicle)
    if len(pos) < 2:
        return 0.4 * L
    d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
    d[d == 0] = np.inf
    return float(min(0.42 * np.min(d), 0.6 * L))


def vehicle_extent(vehicle) -> float:
    """Radius [m] around the centre of gravity that holds the drawn vehicle: the farthest rotor
    disc's outer edge (the body and the thrust arrows lie within it)."""
    arms = np.asarray(vehicle.lever_arms, dtype=float)
    reach = float(np.max(np.hypot(arms[:, 0], arms[:, 1]))) if len(arms) else 0.0
    return max(reach + disc_radius(vehicle), vehicle_scale(vehicle))


def add_trail(client_scene):
    """A tab's trail (line segments in ``client_scene``, that tab's ``client.scene``)."""
    return client_scene.add_line_segments("/trail", np.zeros((1, 2, 3)), colors=TRAIL_COLOUR, thickness=2.0,
                                          thickness_units="screen")  # fmt: skip


def update_trail(trail, positions: np.ndarray) -> None:
    """``trail`` (from :func:`add_trail`) along ``positions``, (K, 3) inertial; fewer than 2: unchanged."""
    if positions is None or len(positions) < 2:
        return
    pts = np.asarray(positions, dtype=np.float32)
    trail.points = np.stack([pts[:-1], pts[1:]], axis=1)


def stack_heights(vehicle) -> np.ndarray:
    """(N,) 0, 1, 2... for rotors that share a position (co-axial pairs are drawn stacked)."""
    pos = np.round(vehicle.positions, 6)
    out = np.zeros(len(pos))
    for i in range(len(pos)):
        out[i] = sum(1 for j in range(i) if np.array_equal(pos[j], pos[i]))
    return out


def layout_signature(vehicle) -> tuple:
    """What the scene's geometry depends on (not efficiencies, mass, ...): positions, spins,
    thrust limits, thrust directions and the CoG."""
    table = np.column_stack([vehicle.positions, np.sign(vehicle.torque_ratios), vehicle.thrust_max,
                             vehicle.directions])  # fmt: skip
    return tuple(np.round(table, 9).ravel()) + tuple(np.round(vehicle.cog_offset, 9))


def tilt_quaternion(direction) -> np.ndarray:
    """``wxyz`` of the shortest rotation taking the body's +z onto the unit ``direction``: how a
    rotor disc whose thrust points along ``direction`` (eq. 2.5 with tilted rotors) is turned."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    axis = np.array([-d[1], d[0], 0.0])  # e_z x d
    s = float(np.linalg.norm(axis))
    if s < 1e-12:  # along +z (no turn) or -z (half a turn about x)
        return np.array([1.0, 0.0, 0.0, 0.0]) if d[2] > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    angle = math.atan2(s, float(d[2]))
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis / s])


def rotor_colours(vehicle) -> np.ndarray:
    """(N, 3) uint8: spin colour, shading to red as efficiency drops, grey when failed."""
    out = []
    for r in vehicle.rotors:
        base = SPIN_COLOURS[1 if r.c > 0 else -1]
        if r.efficiency <= 0.0:
            out.append(FAILED)
        else:
            damage = 1.0 - r.efficiency
            out.append(base + (DAMAGED - base) * min(1.0, 0.25 + damage) if damage > 1e-9 else base)
    return np.clip(np.array(out), 0, 255).astype(np.uint8)


def rotor_label(i: int, rotor) -> str:
    if rotor.efficiency <= 0.0:
        return f"{i + 1} FAILED"
    if rotor.efficiency < 1.0:
        return f"{i + 1} damaged {rotor.efficiency:.0%}"
    return f"{i + 1}"


class VehicleScene:
    """Scene nodes of one vehicle. ``build`` on a layout change, ``update`` at the frame rate."""

    def __init__(self, server):
        self.server = server
        self.scene = server.scene
        self.L = 0.1
        self.extent = 0.1  # vehicle_extent of the vehicle built [m]
        self.signature = None
        self._nodes = []
        self._labels = []
        self._label_text = []
        self._colours = None
        self.frame = None
        self.ground = None
        self.reference = None
        self.rotors = None
        self.thrust = None
        self._thrust_max = None
        self._arrow_len = 1.0
        self._directions = None
        self.ghost = None
        self.ghost_visible = False
        #: callables(scene) run after every build (its nodes are new: e.g. the designer's drag callbacks)
        self.build_listeners: list = []

    # -------------------------------------------------------------- building
    def build(self, vehicle) -> None:
        """(Re)build every node from ``vehicle``'s layout."""
        sc = self.scene
        for node in self._nodes:
            try:
                node.remove()
            except Exception:
                log.debug("scene node already removed", exc_info=True)
        self._nodes, self._labels, self._label_text = [], [], []
        L = self.L = vehicle_scale(vehicle)
        self.extent = vehicle_extent(vehicle)
        self.signature = layout_signature(vehicle)
        cog = np.array([*vehicle.cog_offset, 0.0])
        arms = vehicle.lever_arms  # rotor positions relative to the CoG (body origin)
        n = vehicle.n_rotors
        r_disc = disc_radius(vehicle)

        cell = 10.0 ** round(math.log10(2 * L))
        # a modest grid without shadows: software WebGL pays for every pixel it covers
        self.ground = sc.add_grid("/ground", width=GRID_CELLS * cell, height=GRID_CELLS * cell, plane="xy",
                                  cell_size=cell, section_size=10 * cell, fade_distance=30 * cell,
                                  shadow_opacity=0.0)  # fmt: skip
        self.frame = sc.add_frame("/vehicle", show_axes=True, axes_length=0.9 * L, axes_radius=0.03 * L,
                                  origin_radius=0.06 * L)  # fmt: skip
        sc.add_box("/vehicle/body", dimensions=(0.45 * L, 0.45 * L, 0.14 * L), color=(70, 70, 80),
                          position=tuple(-cog), cast_shadow=False, receive_shadow=False)  # fmt: skip
        # arms: one batched box per rotor from the geometric centre to the rotor
        centre = -cog[:2]
        vec = arms - centre
        length = np.hypot(vec[:, 0], vec[:, 1])
        mid = centre + 0.5 * vec
        bv, bf = _box_mesh()
        sc.add_batched_meshes_simple(
            "/vehicle/arms", bv, bf,
            batched_wxyzs=np.array([_yaw_quat(math.atan2(v[1], v[0])) for v in vec]),
            batched_positions=np.column_stack([mid, np.zeros(n)]),
            batched_scales=np.column_stack([length, np.full(n, 0.07 * L), np.full(n, 0.05 * L)]),
            batched_colors=(90, 90, 100), cast_shadow=False, receive_shadow=False,
        )  # fmt: skip
        dv, df = _disc_mesh()
        rotor_pos = np.column_stack([arms, 0.09 * L + stack_heights(vehicle) * 0.12 * L])
        self._colours = rotor_colours(vehicle)
        self._directions = np.asarray(vehicle.directions, dtype=float)
        tilts = np.array([tilt_quaternion(d) for d in self._directions])  # each disc square to its thrust
        self.rotors = sc.add_batched_meshes_simple(
            "/vehicle/rotors", dv, df,
            batched_wxyzs=tilts,
            batched_positions=rotor_pos,
            batched_scales=np.column_stack([np.full(n, r_disc), np.full(n, r_disc), np.full(n, 0.02 * L)]),
            batched_colors=self._colours, side="double", cast_shadow=False, receive_shadow=False,
        )  # fmt: skip
        # thrust indicators: an arrow per rotor along its thrust direction, full length 1.2 L at thrust_max
        self._arrow_len = 1.2 * L
        self._thrust_max = np.maximum(vehicle.thrust_max, 1e-12)
        self._rotor_pos = rotor_pos
        pts = np.stack([rotor_pos, rotor_pos + 1e-6 * self._directions], axis=1)
        self.thrust = sc.add_arrows("/vehicle/thrust", pts, colors=THRUST_OK, shaft_radius=0.03 * L,
                                    head_radius=0.07 * L, head_length=0.12 * L)  # fmt: skip
        for i, rotor in enumerate(vehicle.rotors):
            text = rotor_label(i, rotor)
            lab = sc.add_label(f"/vehicle/label_{i}", text, position=tuple(rotor_pos[i] + [0, 0, 0.15 * L]),
                               anchor="bottom-center", font_screen_scale=0.8)  # fmt: skip
            self._labels.append(lab)
            self._label_text.append(text)
        self._build_ghost(vehicle, cog, arms, centre, vec, length, mid, rotor_pos, r_disc, tilts)
        self.reference = sc.add_icosphere("/reference", radius=0.12 * L, color=REFERENCE_COLOUR, opacity=0.7,
                                          cast_shadow=False, receive_shadow=False)  # fmt: skip
        # removing /vehicle removes its children (body, arms, rotors, arrows, labels) too
        self._nodes = [self.ground, self.frame, self.ghost, self.reference]
        for fn in list(self.build_listeners):
            try:
                fn(self)
            except Exception:
                log.exception("a scene build listener failed")

    def _build_ghost(self, vehicle, cog, arms, centre, vec, length, mid, rotor_pos, r_disc, tilts) -> None:
        """The estimate's vehicle: the same body, arms and discs, translucent, one colour."""
        sc, L, n = self.scene, self.L, vehicle.n_rotors
        common = {"color": GHOST_COLOUR, "opacity": GHOST_OPACITY, "cast_shadow": False, "receive_shadow": False}
        self.ghost = sc.add_frame("/ghost", show_axes=False, visible=self.ghost_visible)
        sc.add_box("/ghost/body", dimensions=(0.45 * L, 0.45 * L, 0.14 * L), position=tuple(-cog), **common)
        bv, bf = _box_mesh()
        sc.add_batched_meshes_simple(
            "/ghost/arms", bv, bf,
            batched_wxyzs=np.array([_yaw_quat(math.atan2(v[1], v[0])) for v in vec]),
            batched_positions=np.column_stack([mid, np.zeros(n)]),
            batched_scales=np.column_stack([length, np.full(n, 0.07 * L), np.full(n, 0.05 * L)]),
            batched_colors=GHOST_COLOUR, opacity=GHOST_OPACITY, cast_shadow=False, receive_shadow=False,
        )  # fmt: skip
        dv, df = _disc_mesh()
        sc.add_batched_meshes_simple(
            "/ghost/rotors", dv, df,
            batched_wxyzs=tilts,
            batched_positions=rotor_pos,
            batched_scales=np.column_stack([np.full(n, r_disc), np.full(n, r_disc), np.full(n, 0.02 * L)]),
            batched_colors=GHOST_COLOUR, opacity=GHOST_OPACITY, side="double", cast_shadow=False,
            receive_shadow=False,
        )  # fmt: skip

    def show_ghost(self, visible: bool) -> None:
        """Show the estimate's ghost (an estimator is on) or hide it (ideal: it would sit inside the vehicle)."""
        visible = bool(visible)
        if visible != self.ghost_visible:
            self.ghost_visible = visible
            if self.ghost is not None:
                self.ghost.visible = visible

    def show_rotor_at(self, index: int, lever_arm) -> None:
        """Draw rotor ``index``'s disc at body ``lever_arm`` (x, y from the CoG [m]) until the next
        build: a rotor being dragged in the designer, before its layout flies."""
        if self.rotors is None or not 0 <= index < len(self._rotor_pos):
            return
        pos = np.array(self.rotors.batched_positions, dtype=np.float32)
        pos[index, :2] = lever_arm
        self.rotors.batched_positions = pos

    # -------------------------------------------------------------- updating
    def update_vehicle(self, vehicle) -> None:
        """Colours and labels after an efficiency change (the layout is unchanged)."""
        colours = rotor_colours(vehicle)
        if self._colours is None or not np.array_equal(colours, self._colours):
            self._colours = colours
            self.rotors.batched_colors = colours
        for i, rotor in enumerate(vehicle.rotors):
            text = rotor_label(i, rotor)
            if i < len(self._labels) and text != self._label_text[i]:
                self._labels[i].text = text
                self._label_text[i] = text

    @property
    def colours(self) -> np.ndarray | None:
        """The rotor colours last sent to the browsers, (N, 3) uint8."""
        return None if self._colours is None else self._colours.copy()

    def update_pose(self, snap) -> None:
        """Vehicle pose, thrust arrows, reference marker from one snapshot."""
        p = np.asarray(snap.state[:3], dtype=float)
        thrusts = np.asarray(snap.thrusts, dtype=float)
        if thrusts.shape[0] != self._rotor_pos.shape[0]:
            return  # layout change in flight; the next build catches up
        frac = np.clip(thrusts / self._thrust_max, 0.0, 1.0)
        top = self._rotor_pos + np.maximum(frac * self._arrow_len, 1e-6)[:, None] * self._directions
        sat = np.asarray(snap.saturated, dtype=bool)
        colours = np.where(sat[:, None], THRUST_SATURATED, THRUST_OK).astype(np.uint8)
        ref = np.asarray(snap.reference, dtype=float)
        estimate = getattr(snap, "estimate", None)
        ghost = estimate_pose(estimate) if self.ghost_visible and estimate is not None else None
        with self.server.atomic():
            self.frame.position = p
            self.frame.wxyz = np.asarray(snap.quaternion, dtype=float)
            self.thrust.points = np.stack([self._rotor_pos, top], axis=1)
            self.thrust.colors = colours
            self.reference.position = ref[:3]
            if ghost is not None:
                self.ghost.position, self.ghost.wxyz = ghost
