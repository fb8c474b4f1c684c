"""Simulation tab: play, pause, step, reset, speed, disturbance kicks, and the run's status."""

from __future__ import annotations

import numpy as np

from nrotor_core.validation import Limit

from ..context import SPEED_RANGE
from ..ranges import add_slider
from ..state import on_user_change

KICK_DURATION_S = 0.05
#: a push is this many g of horizontal acceleration, a twist this angular acceleration [rad/s^2] per unit strength
PUSH_G = 2.0
TWIST_RAD_S2 = 60.0


class SimulationPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        eng = ctx.engine
        call = ctx.submitter.call
        self.status_md = gui.add_markdown("")
        self.crash_md = gui.add_markdown("", visible=False)
        buttons = gui.add_button_group("run (-)", options=("play", "pause", "step", "reset"))
        buttons.on_click(lambda e: self._button(e.target.value))
        self.steps = gui.add_number("steps per 'step' (plant steps)", initial_value=1, min=1, max=10000, step=1)
        self.reset_to = gui.add_dropdown("reset to (-)", options=("preset start", "hover", "ground"),
                                         initial_value="preset start")  # fmt: skip
        self.speed = add_slider(gui, "speed", Limit(SPEED_RANGE[0], SPEED_RANGE[1], "x"), 1.0, full=True,
                                hint="simulated seconds per wall-clock second")  # fmt: skip
        self.speed.step = 0.1
        on_user_change(self.speed, lambda v: call("speed", lambda: eng.set_speed(float(v))))
        with gui.add_folder("disturbance", expand_by_default=True):
            self.strength = add_slider(gui, "kick strength", Limit(0.0, 5.0, "-"), 1.0, full=True,
                                       hint=f"1 = a {PUSH_G:g} g push or a {TWIST_RAD_S2:g} rad/s² twist for "
                                            f"{KICK_DURATION_S * 1e3:g} ms")  # fmt: skip
            self.strength.step = 0.1
            push = gui.add_button("kick: push (+x)")
            twist = gui.add_button("kick: twist (roll)")
            push.on_click(lambda _e: self._kick("push"))
            twist.on_click(lambda _e: self._kick("twist"))
        with gui.add_folder("view", expand_by_default=True):
            self.follow = gui.add_checkbox("camera follows vehicle (-)", initial_value=True)
            self.trail = add_slider(gui, "trail length", Limit(0.0, 30.0, "s"), 5.0, full=True)
            self.trail.step = 0.5
            self.frame_camera = gui.add_button("frame the vehicle", hint="put this tab's camera near the vehicle")
        self._last = None

    def _button(self, which: str) -> None:
        eng, call = self.ctx.engine, self.ctx.submitter.call
        if which == "play":
            call("run", eng.resume)
        elif which == "pause":
            call("run", eng.pause)
        elif which == "step":
            n = int(self.steps.value)
            call(("step", object()), lambda: eng.step(n=n))  # every click counts: unique key
        elif which == "reset":
            start = {"preset start": None, "hover": "hover", "ground": "ground"}[self.reset_to.value]
            call("reset", lambda: eng.reset(start=start))

    def _kick(self, kind: str) -> None:
        v = self.ctx.preset.vehicle
        s = float(self.strength.value)
        if kind == "push":
            force, torque = (s * PUSH_G * v.weight, 0.0, 0.0), (0.0, 0.0, 0.0)
        else:
            force, torque = (0.0, 0.0, 0.0), tuple(float(x) for x in v.inertia @ np.array([s * TWIST_RAD_S2, 0, 0]))
        eng = self.ctx.engine
        self.ctx.submitter.call(("kick", object()), lambda: eng.kick(force=force, torque=torque, duration=KICK_DURATION_S))

    def tick(self, snap, counters) -> None:
        """Status line, a few times a second."""
        if snap is None:
            return
        rtf = getattr(counters, "rtf", None)
        rtf = getattr(snap, "rtf", rtf) if rtf is None else rtf
        text = (f"**{snap.status}** · simulated t = {snap.t:.2f} s · speed {snap.speed:.3g}x · "
                f"achieved real-time factor {rtf:.2f}" if rtf is not None else f"**{snap.status}** · t = {snap.t:.2f} s")  # fmt: skip
        overruns = getattr(counters, "overruns", 0)
        if overruns:
            text += f" · {overruns} overruns"
        if text != self._last:
            self._last = text
            self.status_md.content = text
        crash = snap.crash
        self.crash_md.visible = bool(crash)
        if crash and self.crash_md.content != f"**Crashed:** {crash}. Reset to fly again.":
            self.crash_md.content = f"**Crashed:** {crash}. Reset to fly again."
