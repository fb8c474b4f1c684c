"""Vehicle designer (issue 14; discussion 2.6.1 b, 2.6.2 d, 2.6.4 d): rotors added, removed,
moved, spun and tilted, with what the layout can do shown live beside them.

The designer edits a draft rotor list that starts from the flying vehicle, drawn in a top view
(x, y; colour the spin). With 'drag rotors in the 3D view' on, a rotor disc of the 3D vehicle is
moved by dragging it with the left mouse button (in the vehicle's rotor plane,
:func:`drag_to_body`); the edit flies when the button is released.

For the selected rotor: x, y [m], the spin (the sign of c in tau_i = c_i f_i, eq. 2.7), |c| [m], the thrust limits and the thrust direction as two tilt angles (``nrotor_core.config.vehicle.tilt_direction``:
about body x, then body y; 0, 0 is +z). Every edit redraws the report (computed with the
core's functions on the draft, never a flight):

* M_layout of eq. 2.17 (4 x N), or M_wrench (6 x N: force x, y, z and torque x, y, z) once a
  rotor tilts, its rank and the actuation missing (``nrotor_core.actuators.actuation_report``);
* the hover trim of eq. 4.1 and its margin (``nrotor_core.trim.trim``), or why there is none;
* the torque each axis can get at hover (``torque_ranges``) and the single-failure table
  (``single_failure_report``);
* how many rotors a layout needs (4 for f_total and three torques, 6 for the whole wrench).

With 'fly each edit' on (the default), every edit flies at once and the 3D vehicle follows: an
edit that keeps the rotor count is sent to the engine in flight (the true vehicle's rotors
replaced, the controller's per-rotor beliefs dropped so it knows the new layout); adding or
removing a rotor restarts the flight with the new count. With it off, 'fly this design' flies
the draft. A design the validation refuses (rank < 4,
no trim) is not flown: the report says why and the vehicle flies on as before. 'save design'
writes the current configuration with the draft's rotors as a preset (the Presets tab lists it).
"""

from __future__ import annotations

import copy
import logging
import math
import threading

import numpy as np
import viser

from nrotor_core.actuators import ACTUATORS, WRENCH, actuation_report
from nrotor_core.config.vehicle import tilt_direction, vehicle_from_dict
from nrotor_core.describe import number_text
from nrotor_core.errors import NRotorError
from nrotor_core.rotation import quaternion_to_rotation
from nrotor_core.trim import single_failure_report, torque_ranges, trim
from nrotor_core.userpresets import check_name, save_user_preset

from ..context import plain
from .vehicle import fly_rotors

log = logging.getLogger("nrotor-lab")

#: a new rotor's place: this far beyond the farthest one, at the next free angle [fraction of the arm]
NEW_ROTOR_ARM = 1.0


def drag_to_body(grab, pointer, camera, rotation) -> np.ndarray:
    """``(dx, dy)`` [m]: how far a drag moved a rotor in the vehicle's x-y plane.

    viser reports the pointer (``pointer``, inertial) on the plane through the grab point
    (``grab``) that faces the camera; a rotor moves in the plane of the rotors, normal to the
    body's z axis. So the ray from the camera (at ``camera``) through the pointer is carried to
    that plane, and the displacement from the grab point is turned into the body frame with
    ``R(B)^T`` (``rotation`` is ``(I)R(B)``, eq. 2.3). A ray along the plane (or one that meets it
    behind the camera) keeps viser's point.
    """
    R = np.asarray(rotation, dtype=float)
    g, e, c = (np.asarray(a, dtype=float) for a in (grab, pointer, camera))
    normal, ray = R[:, 2], e - c
    along = float(ray @ normal)
    hit = e
    if abs(along) > 1e-9 * max(float(np.linalg.norm(ray)), 1e-12):
        s = float((g - c) @ normal) / along
        if s > 0:
            hit = c + s * ray
    return (R.T @ (hit - g))[:2]


def tilt_angles(direction) -> tuple[float, float]:
    """``(about_x, about_y)`` [rad] of a unit thrust direction (the inverse of ``tilt_direction``)."""
    dx, dy, dz = (float(v) for v in direction)
    about_x = math.asin(max(-1.0, min(1.0, -dy)))
    about_y = math.atan2(dx, dz)
    return about_x, about_y


def matrix_table(M: np.ndarray, rows: tuple) -> str:
    """``M`` as a Markdown table: one row per actuation, one column per rotor (numbered from 1)."""
    n = M.shape[1]
    head = "| | " + " | ".join(f"rotor {i + 1}" for i in range(n)) + " |"
    rule = "|---" * (n + 1) + "|"
    body = [
        f"| {name} | " + " | ".join(number_text(float(v)) for v in row) + " |"
        for name, row in zip(rows, M, strict=True)
    ]
    return "\n".join([head, rule, *body])


def design_report(rotors: list[dict], vehicle_data: dict) -> tuple[str, object | None]:
    """``(markdown, vehicle)``: what the layout ``rotors`` can do on the vehicle ``vehicle_data``
    (its other fields); ``vehicle`` is None when the draft is not a valid vehicle at all (the
    text says which field)."""
    data = copy.deepcopy(vehicle_data)
    data["rotors"] = rotors
    try:
        v = vehicle_from_dict(data)
    except NRotorError as err:
        return f"**Not a vehicle:** {plain(err)}", None
    rep = actuation_report(v)
    n = v.n_rotors
    lines = []
    if rep.tilted:
        lines += ["**M_wrench** (force and torque per newton of thrust, eq. 2.4 and 2.8 with tilted directions):",
                  "", matrix_table(rep.wrench_matrix, WRENCH), "",
                  f"rank {rep.wrench_rank} of 6" + (f"; missing: {plain(', '.join(rep.wrench_missing))}"
                                                     if rep.wrench_missing else " (every force and torque)")]  # fmt: skip
    lines += ["", "**M_layout** (eq. 2.17):", "", matrix_table(rep.matrix, ACTUATORS), "",
              f"rank {rep.rank} of 4" + (f"; **missing: {plain(', '.join(rep.missing))}**" if rep.missing
                                          else " (f_total, tau_x, tau_y, tau_z independent)")]  # fmt: skip
    if not rep.missing:
        lines += ["", f"condition number {number_text(rep.condition_number)}; scaled (torques per arm length, "
                      f"the same for every size of one shape) {number_text(rep.scaled_condition_number)}"]  # fmt: skip
    need = (
        "A layout needs at least 4 rotors for f_total and three torques (rank 4) and 6 "
        "tilted ones for the whole wrench (rank 6)"
    )
    lines += ["", f"{need}; this one has {n}."]
    try:
        t = trim(v)
        at = ", ".join(str(i + 1) for i in t.limiting)
        lines += ["", "**trim** (eq. 4.1): " + ", ".join(number_text(float(f)) for f in t.thrusts)
                  + f" N; margin {number_text(t.margin)} N (rotors at it: {at})"]  # fmt: skip
    except NRotorError as err:
        lines += ["", f"**trim: none**: {plain(err)}"]
    try:
        ranges = torque_ranges(v)
        rows = ["| torque at hover | min (N m) | max (N m) |", "|---|---|---|"]
        for k, (a, b) in ranges.items():
            rows.append(f"| {k} | {'-' if a is None else number_text(a)} | {'-' if b is None else number_text(b)} |")
        lines += ["", *rows]
    except NRotorError:
        pass
    try:
        rows = ["| rotor failed | can hover | margin (N) | why not |", "|---|---|---|---|"]
        for c in single_failure_report(v):
            rows.append(f"| {c.number} | {'yes' if c.can_hover and c.full_actuation else 'no'} | "
                        f"{'-' if c.margin is None else number_text(c.margin)} | {plain(c.reason) or '-'} |")  # fmt: skip
        lines += ["", *rows]
    except NRotorError:
        pass
    return "\n".join(lines).strip(), v


def top_view(rotors: list[dict], selected: int) -> tuple:
    """The top view's data: x sorted, y of the + spins, of the - spins, and of the selected rotor."""
    if not rotors:
        return (np.zeros(1), np.full(1, np.nan), np.full(1, np.nan), np.full(1, np.nan))
    order = sorted(range(len(rotors)), key=lambda i: rotors[i]["x"])
    x = np.array([float(rotors[i]["x"]) for i in order])
    y = np.array([float(rotors[i]["y"]) for i in order])
    plus = np.array([float(rotors[i]["c"]) >= 0 for i in order])
    sel = np.array([i == selected for i in order])
    return (x, np.where(plus, y, np.nan), np.where(~plus, y, np.nan), np.where(sel, y, np.nan))


class DesignerPanel:
    """The 'vehicle designer' folder (in the Vehicle tab)."""

    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        preset = ctx.bindings.view.preset
        self.draft: list[dict] = []
        self._vehicle_data: dict = {}
        self._quiet = False  # set while the panel itself writes its controls
        with gui.add_folder("vehicle designer", expand_by_default=False):
            gui.add_markdown("Add, remove, move, spin and tilt rotors; what the layout can do shows below.")
            self.top = gui.add_uplot(
                (np.zeros(1), np.full(1, np.nan), np.full(1, np.nan), np.full(1, np.nan)),
                (viser.uplot.Series(label="x (m)"),
                 viser.uplot.Series(label="spin +", stroke="#1f77b4", width=0, points={"show": True, "size": 9}),
                 viser.uplot.Series(label="spin -", stroke="#d62728", width=0, points={"show": True, "size": 9}),
                 viser.uplot.Series(label="selected", stroke="#000000", width=0, points={"show": True, "size": 15})),
                title="top view: y (m) against x (m)", aspect=1.0,
                scales={"x": viser.uplot.Scale(time=False, auto=True)})  # fmt: skip
            self.rotor = gui.add_dropdown("rotor (-)", options=("1",), initial_value="1")
            self.x = gui.add_number("x (m)", initial_value=0.0, step=0.001)
            self.y = gui.add_number("y (m)", initial_value=0.0, step=0.001)
            self.spin = gui.add_dropdown("spin: sign of c (-)", options=("+", "-"), initial_value="+",
                                         hint="tau_i = c_i f_i (eq. 2.7): the drag torque's sign")  # fmt: skip
            self.c = gui.add_number("|c| (m)", initial_value=0.01, min=0.0, step=0.0001)
            self.fmin = gui.add_number("thrust min (N)", initial_value=0.0, min=0.0, step=0.01)
            self.fmax = gui.add_number("thrust max (N)", initial_value=1.0, min=0.0, step=0.01)
            self.tilt_x = gui.add_number("tilt about x (deg)", initial_value=0.0, min=-80.0, max=80.0, step=1.0)
            self.tilt_y = gui.add_number("tilt about y (deg)", initial_value=0.0, min=-80.0, max=80.0, step=1.0)
            self.add = gui.add_button("add rotor")
            self.remove = gui.add_button("remove this rotor")
            self.drag = gui.add_checkbox("drag rotors in the 3D view (-)", initial_value=False,
                                         hint="left-drag a rotor disc to move it in the vehicle's plane; it flies "
                                              "when released (elsewhere a drag turns the camera)")  # fmt: skip
            self.live = gui.add_checkbox("fly each edit (-)", initial_value=True,
                                         hint="every edit flies at once (a new rotor count restarts the flight)")  # fmt: skip
            self.fly = gui.add_button("fly this design")
            self.restart = gui.add_button("start again from the flying vehicle")
            self.save_name = gui.add_text("save design as (name)", initial_value="",
                                          hint="letters, digits, space, _ . - (1-64)")  # fmt: skip
            self.save = gui.add_button("save design")
            self.status = gui.add_markdown("")
            self.report = gui.add_markdown("")
        self.rotor.on_update(lambda _e: self._show_selected())
        for h in (self.x, self.y, self.spin, self.c, self.fmin, self.fmax, self.tilt_x, self.tilt_y):
            h.on_update(lambda e: self._edited(e))
        self.add.on_click(lambda _e: self._add())
        self.remove.on_click(lambda _e: self._remove())
        self.fly.on_click(lambda _e: self._fly(restart_ok=True))
        self.restart.on_click(lambda _e: self.start_from(self.ctx.engine.preset))
        self.save.on_click(lambda _e: self._save(self.save_name.value))
        self._scene = None
        self._grab = None  # (rotor, grab point, x0, y0, R) while a rotor is dragged
        self._drag_lock = threading.Lock()
        self.drag.on_update(lambda _e: self._drag_mode())
        self.start_from(preset)

    # ------------------------------------------------------------ dragging in the 3D view
    def attach_scene(self, scene) -> None:
        """Let the rotor discs of ``scene`` (an :class:`app.scene.VehicleScene`) be dragged while
        'drag rotors' is on, the scene's rebuilds included."""
        self._scene = scene
        scene.build_listeners.append(lambda _scene: self._drag_mode())
        self._drag_mode()

    def _drag_mode(self) -> None:
        """The discs answer a left drag only while 'drag rotors' is on (a drag on them does not
        turn the camera then). Called by the checkbox (viser's pool) and after every scene build
        (the render thread): the lock makes the later call see the newest discs."""
        with self._drag_lock:
            rotors = getattr(self._scene, "rotors", None)
            if rotors is None:
                return
            try:
                rotors.remove_drag_callback("all")
                if self.drag.value:
                    rotors.on_drag(self._dragged)
            except Exception:  # removed by a rebuild meanwhile: the rebuild's own call binds the new discs
                log.warning("rotor drag binding skipped", exc_info=True)

    async def _dragged(self, event) -> None:
        """A drag of rotor disc ``event.instance_index`` (on viser's loop, phases in order): the disc
        and the x, y boxes follow the pointer; at release the report is redrawn and the edit flies."""
        i = event.instance_index
        if i is None or not self.drag.value:
            return
        if event.phase == "start":
            self._grab = None
            if i >= len(self.draft):
                return
            snap = self.ctx.engine.snapshot()
            r = self.draft[i]
            self._grab = (i, np.asarray(event.start_position, dtype=float), float(r["x"]), float(r["y"]),
                          quaternion_to_rotation(np.asarray(snap.quaternion, dtype=float)))  # fmt: skip
            self._set_options(i)
            return
        if self._grab is None or self._grab[0] != i:
            return
        _, grab, x0, y0, R = self._grab
        dx, dy = drag_to_body(grab, event.end_position, event.client.camera.position, R)
        r = self.draft[i]
        r["x"], r["y"] = round(x0 + float(dx), 6), round(y0 + float(dy), 6)
        self._show_selected()
        cog = self.ctx.engine.preset.vehicle.cog_offset
        self._scene.show_rotor_at(i, (r["x"] - cog[0], r["y"] - cog[1]))
        if event.phase == "end":
            self._grab = None
            self._redraw("")
            if self.live.value and len(self.draft) == self.ctx.engine.preset.vehicle.n_rotors:
                self._fly(restart_ok=False)

    # ------------------------------------------------------------ the draft
    def start_from(self, preset) -> None:
        data = preset.vehicle.to_dict()
        self._vehicle_data = {k: v for k, v in data.items() if k != "rotors"}
        self.draft = copy.deepcopy(data["rotors"])
        self._set_options(0)
        self._redraw("")

    def _set_options(self, index: int) -> None:
        self._quiet = True
        try:
            options = tuple(str(i + 1) for i in range(len(self.draft)))
            self.rotor.options = options
            self.rotor.value = options[min(index, len(options) - 1)]
        finally:
            self._quiet = False
        self._show_selected()

    @property
    def selected(self) -> int:
        return int(self.rotor.value) - 1

    def _show_selected(self) -> None:
        if self._quiet or not self.draft:
            return
        r = self.draft[min(self.selected, len(self.draft) - 1)]
        ax, ay = tilt_angles(r.get("direction", (0.0, 0.0, 1.0)))
        self._quiet = True
        try:
            self.x.value, self.y.value = float(r["x"]), float(r["y"])
            self.spin.value = "+" if float(r["c"]) >= 0 else "-"
            self.c.value, self.fmax.value = abs(float(r["c"])), float(r["thrust_max"])
            self.fmin.value = float(r.get("thrust_min", 0.0))
            self.tilt_x.value, self.tilt_y.value = round(math.degrees(ax), 6), round(math.degrees(ay), 6)
        finally:
            self._quiet = False
        self.top.data = top_view(self.draft, self.selected)

    def _edited(self, _event) -> None:
        if self._quiet or not self.draft:
            return
        r = self.draft[self.selected]
        r["x"], r["y"] = float(self.x.value), float(self.y.value)
        r["c"] = (1.0 if self.spin.value == "+" else -1.0) * abs(float(self.c.value))
        r["thrust_max"] = float(self.fmax.value)
        r["thrust_min"] = float(self.fmin.value)
        ax, ay = math.radians(float(self.tilt_x.value)), math.radians(float(self.tilt_y.value))
        if ax == 0.0 and ay == 0.0:
            r.pop("direction", None)  # along +z: the untilted model, bit for bit
        else:
            r["direction"] = list(tilt_direction(ax, ay))
        self._redraw("")
        if self.live.value and len(self.draft) == self.ctx.engine.preset.vehicle.n_rotors:
            self._fly(restart_ok=False)

    def _add(self) -> None:
        """A rotor like the selected one (spin reversed), on the arm circle at the next free angle."""
        base = copy.deepcopy(self.draft[self.selected]) if self.draft else {"x": 0.1, "y": 0.0, "c": 0.01,
                                                                           "thrust_max": 1.0, "thrust_min": 0.0}  # fmt: skip
        arm = max((math.hypot(r["x"], r["y"]) for r in self.draft), default=0.1) * NEW_ROTOR_ARM
        angles = sorted(math.atan2(r["y"], r["x"]) for r in self.draft)
        gaps = (
            [(b - a, a) for a, b in zip(angles, angles[1:] + [angles[0] + 2 * math.pi], strict=True)]
            if angles
            else [(0, 0)]
        )
        width, start = max(gaps)
        phi = start + 0.5 * width
        base.update(x=round(arm * math.cos(phi), 6), y=round(arm * math.sin(phi), 6), c=-float(base["c"]))
        self.draft.append(base)
        self._set_options(len(self.draft) - 1)
        self._redraw("Added: 'fly this design' restarts the flight with it.")
        if self.live.value:  # a new rotor count: the flight restarts with it
            self._fly(restart_ok=True)

    def _remove(self) -> None:
        if len(self.draft) <= 1:
            self._redraw("A vehicle keeps at least one rotor.")
            return
        del self.draft[self.selected]
        self._set_options(self.selected)
        self._redraw("Removed: 'fly this design' restarts the flight without it.")
        if self.live.value:
            self._fly(restart_ok=True)

    # ------------------------------------------------------------ showing and flying
    def _redraw(self, note: str) -> None:
        text, _v = design_report(self.draft, self._vehicle_data)
        if self.report.content != text:
            self.report.content = text
        self.top.data = top_view(self.draft, self.selected if self.draft else -1)
        self._say(note)

    def _save(self, name) -> None:
        """Write the current configuration with the draft's rotors as a preset (the Presets tab lists it)."""
        import nrotor_core as nc

        name = name.strip() if isinstance(name, str) else name
        try:
            check_name(name)
            tree = self.ctx.engine.preset.to_dict()
            tree["vehicle"]["rotors"] = copy.deepcopy(self.draft)
            tree["controller"]["model"].pop("rotors", None)
            tree["controller"]["model"].pop("efficiency", None)
            tree["name"] = name
            preset = nc.preset_from_dict(tree)
            path = save_user_preset(preset, name, shipped_dir=self.ctx.shipped_dir, user_dir=self.ctx.user_dir)
        except NRotorError as err:
            self._say(f"**Not saved:** {plain(err)}")
            return
        self._say(f"Saved the design as '{plain(name)}' ({plain(path)}); the Presets tab loads it.")

    def _say(self, note: str) -> None:
        if self.status.content != note:
            self.status.content = note

    def _fly(self, *, restart_ok: bool) -> None:
        """Send the draft's rotors to the engine (in flight when the count is the same; a restart
        when ``restart_ok`` and it is not); a refusal is said, and nothing else changes."""

        eng = self.ctx.engine
        rotors = copy.deepcopy(self.draft)

        def run():
            try:
                return send()
            except NRotorError as err:  # refused: said here, and (raised on) in the error line
                self._say(f"**Not flown** (the vehicle flies on as before): {plain(err)}")
                raise

        def send():
            change = fly_rotors(eng, rotors, restart=restart_ok)
            if change is None:
                return None
            ok = change.wait(2.0) if hasattr(change, "wait") else True
            error = getattr(change, "error", None)
            if error is not None:
                self._say(f"**Not flown** (the vehicle flies on as before): {plain(error)}")
            elif ok:
                self._say(f"Flying this design ({len(rotors)} rotors).")
            return change

        self.ctx.submitter.call("designer", run, what="design not flown")
