"""Exercise tab: the student's file flying (``nrotor-lab --eom FILE`` / ``--controller FILE``).

Shows what :class:`nrotor_core.exercises.session.ExerciseSession` reports: the file and its
loaded version, whether it runs compiled (Numba) or as Python and why, and the failure that
paused the simulation (file, line, message) until the file is saved fixed. A controller's
declared ``PARAMS`` become sliders (moved live, :meth:`ExerciseSession.set_gain`; rebuilt when
a save declares other gains). With ``--eom`` a chart shows the residual, the student's
derivative minus eq. 2.15's at the same state and thrusts along the flight, so a wrong term
shows up when the manoeuvre that excites it flies.

The panel never integrates anything: it reads the session's status and residual ring in its
own thread (:data:`STATUS_HZ`, :data:`RESIDUAL_HZ`); the handles live on ``server.gui``, so
every browser tab shows the same.
"""

from __future__ import annotations

import contextlib
import logging
import threading

import numpy as np
import viser

from ..context import plain
from ..plots import placeholder

log = logging.getLogger("nrotor-lab")

STATUS_HZ = 4.0
RESIDUAL_HZ = 5.0
#: the residual chart's window [s] and points
RESIDUAL_SECONDS = 10.0
RESIDUAL_POINTS = 600
#: the residual components charted: (column of the 12-state derivative, label, colour)
RESIDUAL_SERIES = ((3, "x_ddot (m/s^2)", "#d62728"), (4, "y_ddot", "#2ca02c"), (5, "z_ddot", "#1f77b4"),
                   (9, "roll_ddot (rad/s^2)", "#ff7f0e"), (10, "pitch_ddot", "#9467bd"), (11, "yaw_ddot", "#8c564b"))  # fmt: skip
TITLES = {"eom": "your equations of motion", "controller": "your controller"}


def status_text(statuses) -> str:
    """The status lines: each file, its version, how it runs."""
    lines = []
    for st in statuses:
        lines.append(f"**Flying {TITLES[st.kind]}**: {plain(st.path)}")  # no code span: it would show the escapes
        if st.version:
            arch = f" ({plain(st.architecture)})" if st.architecture else ""
            lines.append(f"version {st.version}{arch} · runs **{st.how}** · {plain(st.how_text)}")
        else:
            lines.append("no version of the file has loaded yet")
    kinds = [st.kind for st in statuses]
    if kinds == ["eom"]:
        lines.append("The stabilising controller is the lab's black box (sec. 3.1.2): its gains are not shown.")
    elif "eom" in kinds:
        lines.append("Your controller flies your equations of motion.")
    lines.append("Save a file to reload it (within a second, the flight kept).")
    return "  \n".join(lines)


def error_text(statuses) -> str:
    """The failure that paused the simulation, with its file and line."""
    st = next((s for s in statuses if s.error), None)
    if st is None:
        return ""
    at = f" at t = {st.error_t:.4g} s" if st.error_t is not None else ""
    line = f" (line {st.error_line})" if st.error_line else ""
    return (f"**Paused{at}{line}**: {plain(st.error)}  \nFix the file and save it: the flight resumes where it "
            "paused.")  # fmt: skip


def residual_arrays(t: np.ndarray, r: np.ndarray, points: int = RESIDUAL_POINTS) -> tuple:
    """The chart's data: time and the charted residual columns, decimated to ``points``."""
    if len(t) < 2:
        return placeholder(len(RESIDUAL_SERIES) + 1)
    step = max(1, -(-len(t) // points))
    idx = np.arange(len(t) - 1, -1, -step)[::-1]
    return (t[idx],) + tuple(r[idx, col] for col, _label, _c in RESIDUAL_SERIES)


class ExercisePanel:
    """The Exercise tab's controls for ``session`` (an ExerciseSession, started)."""

    def __init__(self, ctx, session):
        self.ctx = ctx
        self.session = session
        gui = ctx.gui
        self.status_md = gui.add_markdown(status_text(session.statuses()))
        self.error_md = gui.add_markdown("", visible=False)
        self.gain_folder = None
        self.sliders: dict = {}
        self._gain_key = None
        self._lock = threading.Lock()
        self.residual = None
        if "eom" in session.roles:
            series = (viser.uplot.Series(label="t (s)"),) + tuple(
                viser.uplot.Series(label=label, stroke=colour, width=1.5) for _c, label, colour in RESIDUAL_SERIES
            )
            self.residual = gui.add_uplot(placeholder(len(series)), series, aspect=1.4,
                                          title="residual: your model - eq. 2.15, same state and thrusts",
                                          scales={"x": viser.uplot.Scale(time=False, auto=True)})  # fmt: skip
            self.residual_md = gui.add_markdown("")
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.tick()

    # ------------------------------------------------------------ gains
    def _rebuild_gains(self, st) -> None:
        key = tuple((n, g.low, g.high) for n, g in st.gains.items())
        if key == self._gain_key:
            return
        self._gain_key = key
        with self.ctx.rebuild_lock:
            if self.gain_folder is not None:
                self.gain_folder.remove()
            self.sliders = {}
            if not st.gains:
                self.gain_folder = None
                return
            self.gain_folder = self.ctx.gui.add_folder("Your gains (PARAMS in the file)")
            with self.gain_folder:
                for name, spec in st.gains.items():
                    step = (spec.high - spec.low) / 200.0 or 1.0
                    unit = f" ({spec.unit})" if spec.unit else ""
                    slider = self.ctx.gui.add_slider(f"{name}{unit}", min=spec.low, max=spec.high, step=step,
                                                     initial_value=st.values.get(name, spec.default))  # fmt: skip
                    slider.on_update(self._on_slider(name))
                    self.sliders[name] = slider

    def _on_slider(self, name):
        def update(event):
            value = float(self.sliders[name].value) if name in self.sliders else float(event.target.value)
            try:
                self.session.set_gain(name, value)
            except Exception as err:  # noqa: BLE001 - out of range after a reload narrowed it
                self.ctx.notify(f"gain {name}", str(err), error=True)

        return update

    # ------------------------------------------------------------ updates
    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="nrotor-lab-exercise", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)

    def _loop(self) -> None:
        n = 0
        every = max(1, round(RESIDUAL_HZ / STATUS_HZ))
        while not self._stop.wait(1.0 / (STATUS_HZ * every)):
            n += 1
            try:
                if n % every == 0:
                    self.tick()
                self.tick_residual()
            except Exception:
                log.exception("exercise panel update failed")

    def tick(self) -> None:
        with self._lock:
            statuses = self.session.statuses()
            st = statuses[0]
            text = status_text(statuses)
            if self.status_md.content != text:
                self.status_md.content = text
            err = error_text(statuses)
            if self.error_md.content != err:
                self.error_md.content = err
            if self.error_md.visible != bool(err):
                self.error_md.visible = bool(err)
            if st.kind == "controller":
                self._rebuild_gains(st)

    def tick_residual(self) -> None:
        if self.residual is None:
            return
        got = self.session.residuals(RESIDUAL_SECONDS)
        if got is None:
            return
        t, r = got
        with contextlib.suppress(RuntimeError):
            self.residual.data = residual_arrays(t, r)
        worst = float(np.max(np.abs(r[:, 3:6]))) if len(t) else 0.0
        worst_rot = float(np.max(np.abs(r[:, 9:12]))) if len(t) else 0.0
        text = (f"largest |residual| in the last {RESIDUAL_SECONDS:g} s: {worst:.3g} m/s^2 (translation), "
                f"{worst_rot:.3g} rad/s^2 (rotation)")  # fmt: skip
        if self.residual_md.content != text:
            self.residual_md.content = text
