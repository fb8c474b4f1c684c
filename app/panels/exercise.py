"""Exercise tab: the student's file flying (``nrotor-lab --eom FILE`` / ``--controller FILE``,
or a file named in the tab itself).

Shows what :class:`nrotor_core.exercises.session.ExerciseSession` reports: the file and its
loaded version, whether it runs compiled (Numba) or as Python and why, and the failure that
paused the simulation (file, line, message) until the file is saved fixed. A controller's
declared ``PARAMS`` become sliders (moved live, :meth:`ExerciseSession.set_gain`; rebuilt when
a save declares other gains). With ``--eom`` a chart shows the residual, the student's
derivative minus eq. 2.15's at the same state and thrusts along the flight, so a wrong term
shows up when the manoeuvre that excites it flies.

Without a file on the command line the tab offers to fly one: its path (on the computer that
runs nrotor-lab), what it is, and "fly this file"; the session then borrows the dashboard's
engine (the flight restarts with the student's code) until "back to the lab's loop".

The panel never integrates anything: it reads the session's status and residual ring in its
own thread (:data:`STATUS_HZ`, :data:`RESIDUAL_HZ`); the handles live on ``server.gui``, so
every browser tab shows the same.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from pathlib import Path

import numpy as np
import viser

from nrotor_core.exercises.loader import ExerciseError, read_source
from nrotor_core.exercises.session import TITLES, ExerciseSession

from ..context import plain
from ..uplot_data import placeholder

log = logging.getLogger("nrotor-lab")

STATUS_HZ = 4.0
RESIDUAL_HZ = 5.0
#: the residual chart's window [s] and points
RESIDUAL_SECONDS = 10.0
RESIDUAL_POINTS = 600
#: the residual components charted: (column of the 12-state derivative, label, colour)
RESIDUAL_SERIES = ((3, "x_ddot (m/s^2)", "#d62728"), (4, "y_ddot", "#2ca02c"), (5, "z_ddot", "#1f77b4"),
                   (9, "roll_ddot (rad/s^2)", "#ff7f0e"), (10, "pitch_ddot", "#9467bd"), (11, "yaw_ddot", "#8c564b"))  # fmt: skip
#: the file kinds the tab offers to fly, as its dropdown shows them
KIND_LABELS = {"controller": "a controller", "eom": "equations of motion"}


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
    """The Exercise tab: the student's file flying.

    ``session``: an ExerciseSession started by ``nrotor-lab --eom/--controller FILE``; it flies
    for the life of the server. Without one, the tab offers to fly a file from this computer
    (:meth:`fly_file`: a session that borrows the dashboard's engine) and to go back to the
    lab's loop (:meth:`back_to_lab`); ``on_session(session or None)`` is told of each switch.
    ``container``: the tab (gain sliders rebuilt later from the panel's thread go there)."""

    def __init__(self, ctx, session=None, *, container=None, on_session=None):
        self.ctx = ctx
        self.session = session
        self.container = None  # (set below: the tab's `with` block is still open while it builds)
        self.on_session = on_session or (lambda _session: None)
        self.loaded = session is None  # sessions are this panel's own: it flies and stops them
        self.gain_folder = None
        self.sliders: dict = {}
        self._gain_key = None
        self._lock = threading.RLock()
        self.residual = None
        self.residual_md = None
        self.live = None  # the folder of the flying session's status (a loaded session)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        gui = ctx.gui
        if self.loaded:
            self._build_loader(gui)
        else:
            self._build_live(gui, session)
            self.tick()
        self.container = container

    # ------------------------------------------------------------ flying a file from the page
    def _build_loader(self, gui) -> None:
        gui.add_markdown("Fly your own code (the course's exercises, sec. 3.1): start from a template, "
                         "`nrotor exercise new controller -o my_controller.py` (or `eom`), check it with "
                         "`nrotor exercise check controller my_controller.py`, then fly it here. The file is "
                         "read on the computer that runs nrotor-lab and flies again whenever you save it.")  # fmt: skip
        self.kind = gui.add_dropdown("your file is (kind)", tuple(KIND_LABELS.values()),
                                     initial_value=KIND_LABELS["controller"],
                                     hint="a controller flies the lab's vehicle; equations of motion are the "
                                          "vehicle the lab's controller flies")  # fmt: skip
        self.path = gui.add_text("file (path)", "", hint="the .py file, e.g. my_controller.py (~ is your home folder)")
        self.eom_path = gui.add_text("with your equations of motion (path)", "",
                                     hint="optional: your controller flies your own equations of motion")  # fmt: skip
        self.fly = gui.add_button("fly this file", icon=viser.Icon.PLAYER_PLAY,
                                  hint="the flight restarts from the initial state with your code")  # fmt: skip
        self.back = gui.add_button("back to the lab's loop", visible=False,
                                   hint="the built-in controller and vehicle fly again, from the initial state")  # fmt: skip
        self.loader_md = gui.add_markdown("", visible=False)
        self.kind.on_update(lambda _e: self._show_eom_path())
        self.fly.on_click(lambda _e: self._fly_clicked())
        self.back.on_click(lambda _e: self.back_to_lab())

    def _show_eom_path(self) -> None:
        self.eom_path.visible = self.kind.value == KIND_LABELS["controller"]

    def _say(self, markdown: str, error: str | None = None) -> None:
        """Show ``markdown`` under the buttons; ``error``: also a notification of this plain text."""
        self.loader_md.content = markdown
        self.loader_md.visible = bool(markdown)
        if error:
            self.ctx.notify("your file", error, error=True)

    def _fly_clicked(self) -> None:
        kind = next(k for k, label in KIND_LABELS.items() if label == self.kind.value)
        eom = self.eom_path.value.strip() if kind == "controller" else ""
        try:
            self.fly_file(kind, self.path.value, eom or None)
        except ExerciseError as err:
            self._say(f"**Not flown** (the flight goes on as before): {plain(str(err))}", error=str(err))

    def fly_file(self, kind: str, path, eom=None) -> None:
        """Fly the student's ``path`` (``kind`` "controller" or "eom"; ``eom``: a second file with a
        controller) on the dashboard's engine from the initial state; ExerciseError, with nothing
        changed, when a path names no file here."""
        files = [("file", path)] + ([("equations of motion", eom)] if eom else [])
        checked = [_existing_file(what, p) for what, p in files]
        with self._lock:  # (made first: a session that cannot be made leaves the one flying as it is)
            session = ExerciseSession(kind, checked[0], eom=checked[1] if eom else None, engine=self.ctx.engine)
            self._end_session()
            session.start()
            self.session = session
            self._attach(session)
        self.back.visible = True
        self._say("")
        self.on_session(session)

    def back_to_lab(self) -> None:
        """The lab's own loop flies again (from the initial state); the file is no longer watched."""
        with self._lock:
            self._end_session()
        self.back.visible = False
        self._say("The lab's built-in loop flies again, from the initial state.")
        self.on_session(None)

    def _end_session(self) -> None:
        session, self.session = self.session, None
        if session is None:
            return
        session.stop()
        with self.ctx.rebuild_lock:
            if self.live is not None:
                self.live.remove()
            self.live = self.gain_folder = self.residual = self.residual_md = None
            self.sliders, self._gain_key = {}, None

    def _attach(self, session) -> None:
        with self.ctx.rebuild_lock:
            if self.container is not None:
                with self.container:
                    self.live = self.ctx.gui.add_folder("flying")
            else:
                self.live = self.ctx.gui.add_folder("flying")
            with self.live:
                self._build_live(self.ctx.gui, session)
        self.tick()

    # ------------------------------------------------------------ what the session shows
    def _build_live(self, gui, session) -> None:
        self.status_md = gui.add_markdown(status_text(session.statuses()))
        self.error_md = gui.add_markdown("", visible=False)
        if "eom" in session.roles:
            series = (viser.uplot.Series(label="t (s)"),) + tuple(
                viser.uplot.Series(label=label, stroke=colour, width=1.5) for _c, label, colour in RESIDUAL_SERIES
            )
            self.residual = gui.add_uplot(placeholder(len(series)), series, aspect=1.4,
                                          title="residual: your model - eq. 2.15, same state and thrusts",
                                          scales={"x": viser.uplot.Scale(time=False, auto=True)})  # fmt: skip
            self.residual_md = gui.add_markdown("")

    # ------------------------------------------------------------ gains
    def _gain_box(self):
        """Where the gain sliders go: the live folder, else the tab."""
        return self.live if self.live is not None else (self.container or contextlib.nullcontext())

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
            with self._gain_box():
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
            session = self.session
            if session is None:
                return
            value = float(self.sliders[name].value) if name in self.sliders else float(event.target.value)
            try:
                session.set_gain(name, value)
            except Exception as err:  # noqa: BLE001 - out of range after a reload narrowed it
                self.ctx.notify(f"gain {name}", str(err), error=True)

        return update

    # ------------------------------------------------------------ updates
    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="nrotor-lab-exercise", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the panel's thread; a session loaded from the page stops watching its file (the
        engine is left as it is: the dashboard is closing)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self.loaded and self.session is not None:
            self.session.stop_watching()

    def _loop(self) -> None:
        n = 0
        every = max(1, round(RESIDUAL_HZ / STATUS_HZ))
        while not self._stop.wait(1.0 / (STATUS_HZ * every)):
            n += 1
            try:
                with self._lock:
                    if self.session is None:
                        continue
                    if n % every == 0:
                        self.tick()
                    self.tick_residual()
            except Exception:
                log.exception("exercise panel update failed")

    def tick(self) -> None:
        with self._lock:
            if self.session is None:
                return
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
        if self.residual is None or self.session is None:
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


def _existing_file(what: str, path) -> Path:
    """``path`` (text from the page) as a readable student file here (:func:`read_source`'s
    checks); ExerciseError naming ``what`` if it is none."""
    text = str(path).strip()
    if not text:
        raise ExerciseError(f"{what}: type the path of your .py file (e.g. my_controller.py)")
    p = Path(text).expanduser()
    p = p if p.is_absolute() else Path.cwd() / p
    try:
        read_source(p)
    except ExerciseError as err:
        raise ExerciseError(f"{what}: {err}") from None
    return p
