"""Explore tab (issue 14): the rotations explorer (discussion 2.6.3 a-c, 2.6.4 a-b) and the
allocation explorer (2.6.5 a-c) of :mod:`nrotor_core.explore`, the dashboard views of
``nrotor rotation`` and ``nrotor allocate``.

Rotations: roll, pitch and yaw sliders (the intrinsic z-y'-x'' angles of sec. 2.3.1) and, for
them, the single-axis matrices of eq. 2.1-2.3 and Figure 2.6, their product in the script's order
(eq. 2.2) beside the other order with the difference, ``T(psi)`` of eq. 2.11 with ``det T =
cos(pitch)`` and ``T^-1`` of eq. 2.13 (or why it does not exist), and the gimbal-lock check;
the 3D view draws the frames I, A1, A2 and B side by side beside the vehicle.

Allocation: a desired ``[f_total, tau_x, tau_y, tau_z]`` for the flying (true) vehicle's layout
and the thrusts that give it: the solution set (its dimension N - rank, each rotor's range over
it within the limits), the pseudo-inverse (eq. 4.3.1's least-norm choice) with the limits it
breaks beside the max-margin solution, 'no solution' with the nearest attainable actuation, the
closed-form inverse of a symmetric quad (2.6.5 c), and for Figure 2.8's octo the positions the
preset chose for the letters a-d.

Euler-angle equations (2.6.3 f): the loaded preset flown from its start (quaternion attitude,
the physical run) and eq. 2.15 integrated beside it with the same produced thrusts and kicks
(``nrotor_core.simulation.simulate_euler_replay``, as ``nrotor simulate --euler-replay``); a
chart plots both pitches and the angle between the two attitudes, and the text says where the
Euler-angle run parts from the flight (the flip demo: at the lock) or why it stopped.
"""

from __future__ import annotations

import logging
import math
import threading

import numpy as np
import viser

from nrotor_core.actuators import ACTUATORS, WRENCH
from nrotor_core.describe import number_text
from nrotor_core.errors import NRotorError
from nrotor_core.explore.allocation import explore_allocation, figure_2_8_letters, hover_wrench
from nrotor_core.explore.rotations import explore_rotation
from nrotor_core.kernels.plant import euler_to_quaternion

from ..context import plain

log = logging.getLogger("nrotor-lab")

#: the Euler-angle replay flies at most this long [s] (a flight recorded at every plant step)
REPLAY_MAX_S = 20.0
#: points per series of the replay chart
REPLAY_POINTS = 1500

#: the frames drawn in the 3D view, in the order of Figure 2.6
FRAMES = ("I", "A1", "A2", "B")


def _clean(x: float) -> float:
    """``x``, or 0 where it is zero to rounding (cos 90 deg is 6e-17 in floating point)."""
    return 0.0 if abs(x) < 1e-12 else float(x) + 0.0


def matrix_md(M, rows=None, cols=None) -> str:
    """A matrix as a Markdown table (numbers to 4 significant digits, exact zeros as 0)."""
    M = np.asarray(M, dtype=float)
    cols = cols or [""] * M.shape[1]
    rows = rows or [""] * M.shape[0]
    head = "| | " + " | ".join(cols) + " |"
    rule = "|---" * (M.shape[1] + 1) + "|"
    body = ["| " + r + " | " + " | ".join(number_text(_clean(v)) for v in row) + " |"
            for r, row in zip(rows, M, strict=False)]  # fmt: skip
    return "\n".join([head, rule, *body])


def rotation_md(roll_deg: float, pitch_deg: float, yaw_deg: float) -> str:
    """The rotations explorer's text for the angles [deg]."""
    r = explore_rotation(math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg))
    parts = [
        "**(A1)R(I)**, yaw about z^(I) (eq. 2.1)", matrix_md(r.R_yaw),
        "**(A2)R(A1)**, pitch about y^(A1)", matrix_md(r.R_pitch),
        "**(B)R(A2)**, roll about x^(A2)", matrix_md(r.R_roll),
        "**(B)R(I) = (B)R(A2) (A2)R(A1) (A1)R(I)** (eq. 2.2; (I)R(B) is its transpose, eq. 2.3)", matrix_md(r.B_R_I),
        "**the other order** (roll, then pitch, then yaw)", matrix_md(r.B_R_I_other),
        "**difference**: " + ("zero: these angles commute (at most one turns)" if r.commute
                             else "not zero: rotations do not commute (2.6.3 b)"),
        matrix_md(r.difference),
        f"**T(psi)** (eq. 2.11, omega = T psi_dot), det T = cos(pitch) = {number_text(_clean(r.det_T))}", matrix_md(r.T),
        "**T^-1(psi)** (eq. 2.13)", matrix_md(r.T_inv) if r.T_inv is not None else f"none: {plain(r.T_inv_reason)}",
        f"**gimbal lock**: {plain(r.gimbal_lock.text)}",
    ]  # fmt: skip
    return "\n\n".join(parts)


def allocation_md(vehicle, wrench) -> str:
    """The allocation explorer's text for ``vehicle`` and ``wrench`` (4 numbers)."""
    try:
        r = explore_allocation(vehicle, wrench)
    except NRotorError as err:
        return f"**Not allocated:** {plain(err)}"
    names = WRENCH if len(r.wrench) == 6 else ACTUATORS
    mname = "M_wrench" if len(r.wrench) == 6 else "M_layout"
    sol = (f"the solutions form a {r.null_dimension}-dimensional set (N - rank = {r.n_rotors} - {r.rank})"
           if r.null_dimension else "at most one solution (no null space)")  # fmt: skip
    lines = [f"{mname} f = w, w = [" + ", ".join(f"{a} {number_text(float(x))}" for a, x in zip(names, r.wrench, strict=False))
             + "] (N, N m)", "", f"rank {r.rank} of {len(names)}: {sol}", "",
             "within the thrust limits: " + (f"yes (max margin {number_text(r.margin)} N, rotors at it: "
                                              f"{', '.join(map(str, r.limiting_rotors))})" if r.feasible
                                              else "**no solution**")]  # fmt: skip
    cols = r.rotor_columns()
    head = ["rotor", *(f"{heading} (N)" for heading, _ in cols)]
    table = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    table += ["| " + " | ".join([str(i + 1), *(number_text(float(c[i])) for _, c in cols)]) + " |"
              for i in range(r.n_rotors)]  # fmt: skip
    lines += ["", *table, ""]
    if r.pseudo_inverse_violations:
        lines.append("**The pseudo-inverse breaks the limits** (sec. 4.3.1): "
                     + plain("; ".join(v.text() for v in r.pseudo_inverse_violations)))  # fmt: skip
    else:
        lines.append("The pseudo-inverse (least norm) is within the limits.")
    if not r.feasible:
        lines += ["", f"No solution: {plain(r.reason)}", "",
                  "| actuator | wanted | attainable | short by |", "|---|---|---|---|"]  # fmt: skip
        lines += [f"| {a} | {number_text(float(r.wrench[k]))} | {number_text(float(r.attainable[k]))} | "
                  f"{number_text(float(r.shortfall[k]))} |" for k, a in enumerate(names)]  # fmt: skip
    if r.closed_form_inverse is not None:
        lines += ["", "Symmetric quad (2.6.5 c): M_layout^-1 in closed form,",
                  matrix_md(r.closed_form_inverse, [f"f{i + 1}" for i in range(r.n_rotors)], list(ACTUATORS))]  # fmt: skip
    letters = figure_2_8_letters(vehicle)
    if letters is not None:
        lines += ["", f"Figure 2.8's letters in this preset: a = {number_text(letters['a'])} m, "
                      f"b = {number_text(letters['b'])} m; rotors 3-8 (c, d): "
                      + ", ".join(f"({number_text(x + 0.0)}, {number_text(y + 0.0)})" for x, y in zip(letters['c'], letters['d'], strict=False))]  # fmt: skip
    return "\n".join(lines)


class ExplorePanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        with gui.add_folder("rotations (2.6.3, 2.6.4)", expand_by_default=True):
            self.roll = gui.add_slider("roll (deg)", min=-180.0, max=180.0, step=1.0, initial_value=10.0)
            self.pitch = gui.add_slider("pitch (deg)", min=-90.0, max=90.0, step=1.0, initial_value=20.0)
            self.yaw = gui.add_slider("yaw (deg)", min=-180.0, max=180.0, step=1.0, initial_value=30.0)
            self.frames_on = gui.add_checkbox("show frames I, A1, A2, B in 3D (-)", initial_value=False)
            self.rotation_md = gui.add_markdown("")
        with gui.add_folder("allocation (2.6.5)", expand_by_default=False):
            gui.add_markdown("Thrusts for a wanted actuation on the flying vehicle's layout (hover by default).")
            self.wrench = [gui.add_number(f"{a} ({u})", initial_value=0.0, step=0.001)
                           for a, u in zip(ACTUATORS, ("N", "N m", "N m", "N m"), strict=False)]  # fmt: skip
            self.hover = gui.add_button("hover (eq. 4.1)")
            self.allocation_md = gui.add_markdown("")
        with gui.add_folder("Euler-angle equations (2.6.3 f)", expand_by_default=False):
            gui.add_markdown("Fly the loaded preset from its start and integrate eq. 2.15 (Euler angles) beside "
                             "it with the same thrusts: try the flip demo for 12 s (the replay follows its first, "
                             "pure pitch flip and breaks at the second, which has a little yaw).")  # fmt: skip
            self.replay_s = gui.add_number("replay duration (s)", initial_value=5.0, min=0.1, max=REPLAY_MAX_S,
                                           step=0.1)  # fmt: skip
            self.replay = gui.add_button("fly and replay")
            self.replay_md = gui.add_markdown("")
            self.replay_chart = gui.add_uplot(
                (np.array([0.0, 1.0]), *(np.full(2, np.nan) for _ in range(3))),
                (viser.uplot.Series(label="t (s)"),
                 viser.uplot.Series(label="pitch, flight (deg)", stroke="#1f77b4", width=2.0),
                 viser.uplot.Series(label="pitch, eq. 2.15 (deg)", stroke="#d62728", width=1.5, dash=(6.0, 4.0)),
                 viser.uplot.Series(label="attitude apart (deg)", stroke="#7f7f7f", width=1.0)),
                title="quaternion flight vs Euler-angle replay", aspect=1.6,
                scales={"x": viser.uplot.Scale(time=False, auto=True)})  # fmt: skip
        self.replay.on_click(lambda _e: self._start_replay())
        self._replaying = threading.Lock()
        self._frames = None
        for h in (self.roll, self.pitch, self.yaw):
            h.on_update(lambda _e: self._rotations())
        self.frames_on.on_update(lambda _e: self._rotations())
        for h in self.wrench:
            h.on_update(lambda _e: self._allocation())
        self.hover.on_click(lambda _e: self._set_hover(ctx.engine.preset.vehicle))
        self._vehicle = None
        ctx.syncers.append(self.sync)
        self._rotations()
        self.sync(ctx.bindings.view.preset)

    # ------------------------------------------------------------ rotations
    def _rotations(self) -> None:
        text = rotation_md(self.roll.value, self.pitch.value, self.yaw.value)
        if self.rotation_md.content != text:
            self.rotation_md.content = text
        self._draw_frames()

    def _draw_frames(self) -> None:
        """Figure 2.6's frames side by side (I, A1, A2, B), beside where the vehicle started."""
        scene = self.ctx.server.scene
        if not self.frames_on.value:
            if self._frames is not None:
                for h in self._frames:
                    h.visible = False
            return
        preset = self.ctx.engine.preset
        L = max(0.05, float(np.max(np.hypot(*preset.vehicle.positions.T))))
        base = np.asarray(preset.simulation.position, dtype=float) + np.array([0.0, 4.0 * L, 0.0])
        if self._frames is None:
            self._frames = []
            for k, name in enumerate(FRAMES):
                f = scene.add_frame(f"/explore/{name}", axes_length=1.5 * L, axes_radius=0.06 * L,
                                    position=base + np.array([3.0 * L * (k - 1.5), 0.0, 0.0]))  # fmt: skip
                scene.add_label(f"/explore/{name}/label", name, position=(0.0, 0.0, 1.8 * L))
                self._frames.append(f)
        quats = frame_quaternions(math.radians(self.roll.value), math.radians(self.pitch.value),
                                  math.radians(self.yaw.value))  # fmt: skip
        for f, name in zip(self._frames, FRAMES, strict=False):
            f.wxyz = quats[name]
            f.visible = True

    # ------------------------------------------------------------ allocation
    def _set_hover(self, vehicle) -> None:
        w = hover_wrench(vehicle)
        w4 = w[2:] if len(w) == 6 else w
        for h, x in zip(self.wrench, w4, strict=False):
            h.value = float(round(x, 12))
        self._allocation()

    def _allocation(self) -> None:
        v = self._vehicle or self.ctx.engine.preset.vehicle
        text = allocation_md(v, [float(h.value) for h in self.wrench])
        if self.allocation_md.content != text:
            self.allocation_md.content = text

    # ------------------------------------------------------------ Euler-angle replay
    def _start_replay(self) -> None:
        if not self._replaying.acquire(blocking=False):
            return  # one at a time
        preset = self.ctx.engine.preset
        seconds = min(max(float(self.replay_s.value), 0.1), REPLAY_MAX_S)
        self.replay_md.content = f"flying {plain(preset.name)} for {seconds:g} s and replaying it ..."
        threading.Thread(target=self._replay, args=(preset, seconds), name="nrotor-lab-replay", daemon=True).start()

    def _replay(self, preset, seconds: float) -> None:
        from nrotor_core.simulation import simulate_euler_replay

        try:
            result, rep = simulate_euler_replay(preset, seconds)
            self.replay_md.content = plain(replay_words(result, rep))
            t = np.asarray(result.t, dtype=float)
            k = np.unique(np.linspace(0, len(t) - 1, min(len(t), REPLAY_POINTS)).astype(int))
            pitch = np.degrees(result.states[k, 7])
            other = np.degrees(rep.states[k, 7])
            apart = np.degrees(rep.attitude_error[k])
            self.replay_chart.data = (t[k], pitch, np.where(np.isfinite(other), other, np.nan), apart)
        except NRotorError as err:
            self.replay_md.content = f"**Not replayed:** {plain(err)}"
        except Exception as err:  # a bug must not kill the thread silently
            log.exception("Euler-angle replay failed")
            self.replay_md.content = f"**Not replayed:** {plain(type(err).__name__)}: {plain(err)}"
        finally:
            self._replaying.release()

    def sync(self, preset) -> None:
        """A new true vehicle: its layout is the one allocated for (hover if it is new)."""
        v = preset.vehicle
        if self._vehicle is None or v.rotors != self._vehicle.rotors or v.mass != self._vehicle.mass:
            fresh = self._vehicle is None or v.weight != self._vehicle.weight
            self._vehicle = v
            if fresh:
                self._set_hover(v)
            else:
                self._allocation()


def replay_words(result, rep) -> str:
    """What the replay shows, in words: where it parts from the flight, or that it follows."""
    words = rep.summary(result.states)
    if result.crash is not None:
        words += f"; the flight crashed at t = {result.crash.time:.3f} s"
    return words[0].upper() + words[1:] + "."


def frame_quaternions(roll: float, pitch: float, yaw: float) -> dict:
    """``{"I", "A1", "A2", "B"}`` -> ``(w, x, y, z)``: each frame of Figure 2.6 turned from I by
    the angles [rad] applied so far (A1: yaw; A2: yaw, then pitch; B: all three, eq. 2.2)."""
    angles = {"I": (0.0, 0.0, 0.0), "A1": (0.0, 0.0, yaw), "A2": (0.0, pitch, yaw), "B": (roll, pitch, yaw)}
    out = {}
    for name, (r, p, y) in angles.items():
        q = np.zeros(4)
        euler_to_quaternion(r, p, y, q)
        out[name] = tuple(float(v) for v in q)
    return out
