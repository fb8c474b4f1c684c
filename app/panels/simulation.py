"""Simulation tab: play, pause, step, reset, speed, disturbance kicks, the run's status, and
each browser tab's own view (camera follow and trail length: :meth:`SimulationPanel.add_view`).

The status line shows the engine's overruns (chunks that finished later than their wall-clock
deadline) as a rate over the last :data:`OVERRUN_WINDOW_S` and as a count since the run
restarted (:class:`OverrunRate`): the engine's counter only grows, so its total could not tell
a student a passing load spike from a simulation that cannot keep up.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from nrotor_core.validation import Limit

from ..context import SPEED_RANGE
from ..ranges import add_slider
from ..state import on_user_change

KICK_DURATION_S = 0.05
#: a push is this many g of horizontal acceleration, a twist this angular acceleration [rad/s^2] per unit strength
PUSH_G = 2.0
TWIST_RAD_S2 = 60.0
#: overruns are shown per second over this recent window [s]
OVERRUN_WINDOW_S = 5.0


class OverrunRate:
    """Overruns per second over the last :data:`OVERRUN_WINDOW_S`, and the count since the run restarted.

    Fed the engine's cumulative counter with the wall time it was read (``now``, seconds) and
    the simulated time; simulated time going back (a reset, a preset load) restarts the count.
    """

    def __init__(self, window_s: float = OVERRUN_WINDOW_S):
        self.window_s = float(window_s)
        self._samples: deque = deque()  # (now, cumulative overruns)
        self._base = None  # cumulative overruns when the run restarted
        self._t = None

    def update(self, now: float, t: float, overruns: int) -> tuple[float, int]:
        """``(rate per second over the window, count since the run restarted)``."""
        overruns = int(overruns)
        if self._base is None or (self._t is not None and t < self._t) or overruns < self._base:
            self._base = overruns  # a new run (or the engine's counters were zeroed)
            self._samples.clear()
        self._t = t
        self._samples.append((now, overruns))
        while len(self._samples) > 2 and self._samples[1][0] <= now - self.window_s:
            self._samples.popleft()
        t0, n0 = self._samples[0]
        rate = (overruns - n0) / max(now - t0, 1e-9) if now > t0 else 0.0
        return rate, overruns - self._base

    def text(self, now: float, t: float, overruns: int) -> str:
        """The status line's part, empty while the run has had none."""
        rate, since = self.update(now, t, overruns)
        if since <= 0:
            return ""
        window = f"{self.window_s:g} s"
        recent = f"{rate:.3g} overruns/s over the last {window}" if rate > 0 else f"no overruns in the last {window}"
        return f" · {recent} ({since} since the run started)"


@dataclass
class ViewControls:
    """One browser tab's own view controls (``client.gui`` handles in the Sim tab's 'view' folder)."""

    follow: object  # checkbox: the camera follows the vehicle
    trail: object  # slider: trail length [s]

    @property
    def trail_seconds(self) -> float:
        return float(self.trail.value)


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
        # each tab's view controls are added to this folder when the tab connects (add_view)
        self.view_folder = gui.add_folder("view (this browser tab)", expand_by_default=True)
        with self.view_folder:
            self.frame_camera = gui.add_button("frame the vehicle", hint="put this tab's camera near the vehicle")
        self._last = None
        self.overruns = OverrunRate()

    def add_view(self, client) -> ViewControls:
        """``client``'s own camera-follow checkbox and trail slider, above 'frame the vehicle'."""
        gui = client.gui
        order = self.frame_camera.order
        with self.view_folder:
            follow = gui.add_checkbox("camera follows vehicle (-)", initial_value=True, order=order - 0.2,
                                      hint="this browser tab only")  # fmt: skip
            trail = add_slider(gui, "trail length", Limit(0.0, 30.0, "s"), 5.0, full=True,
                               hint="this browser tab only")  # fmt: skip
            trail.order = order - 0.1
            trail.step = 0.5
        return ViewControls(follow=follow, trail=trail)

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
        self.ctx.submitter.call(
            ("kick", object()), lambda: eng.kick(force=force, torque=torque, duration=KICK_DURATION_S)
        )

    def tick(self, snap, counters, now: float | None = None) -> None:
        """Status line, a few times a second; ``now``: wall seconds (default ``time.monotonic()``)."""
        if snap is None:
            return
        now = time.monotonic() if now is None else now
        rtf = getattr(counters, "rtf", None)
        rtf = getattr(snap, "rtf", rtf) if rtf is None else rtf
        text = (f"**{snap.status}** · simulated t = {snap.t:.2f} s · speed {snap.speed:.3g}x · "
                f"achieved real-time factor {rtf:.2f}" if rtf is not None else f"**{snap.status}** · t = {snap.t:.2f} s")  # fmt: skip
        overruns = getattr(counters, "overruns", None)
        if overruns is not None:
            text += self.overruns.text(now, float(snap.t), overruns)
        if text != self._last:
            self._last = text
            self.status_md.content = text
        crash = snap.crash
        self.crash_md.visible = bool(crash)
        if crash and self.crash_md.content != f"**Crashed:** {crash}. Reset to fly again.":
            self.crash_md.content = f"**Crashed:** {crash}. Reset to fly again."
