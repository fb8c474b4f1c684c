"""A student's file flying in the real-time engine, reloaded whenever it is saved.

:class:`ExerciseSession` owns an :class:`~nrotor_core.engine.Engine` whose runner is a
:class:`~.student_runner.StudentRunner` reading the session's code, and a watcher thread that
looks at the file(s) every :data:`POLL_S` s. A saved file is loaded again at once (plain Python:
it flies from the next chunk on, the flight and the controller's memory kept), then compiled
with Numba in the background where it can be (:mod:`.watched_file`; the compiled version
replaces the Python one when ready). The session flies one file (``kind`` "controller": the
student's controller on the lab's vehicle; "eom": the lab's controller on the student's
vehicle), or a controller on the student's own equations of motion (``eom=`` a second file).

Failures never stop the engine's thread or the server: a file that does not load, or a call
that fails in flight (an exception, a wrong shape, a NaN, an endless loop stopped by the
:mod:`.watchdog`, a call slower than its loop period), pauses the engine at a step boundary and
is kept as that file's error (an :class:`~.loader.ExerciseError`: file, line, message) for the
dashboard. Saving a fixed file resumes the flight where it paused.
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path

from ..engine import Engine
from .live_code import KINDS
from .loader import ExerciseError
from .student_runner import StudentRunner
from .watched_file import FileStatus, WatchedFile

__all__ = ["POLL_S", "ExerciseSession", "ExerciseStatus"]

log = logging.getLogger("nrotor_core.exercises")

#: how often the file is looked at [s]
POLL_S = 0.1
#: the status of one file (the name the dashboard reads)
ExerciseStatus = FileStatus
#: what each kind of file is, in the event log
TITLES = {"eom": "your equations of motion", "controller": "your controller"}


class ExerciseSession:
    """Fly the student's ``path`` (``kind`` "eom" or "controller") on ``preset`` (see the module notes).

    ``eom`` (with ``kind="controller"``): a second file, the student's equations of motion, as
    the vehicle the controller flies. ``engine_options`` go to :class:`~nrotor_core.engine.Engine`;
    ``compile=False`` keeps the code in plain Python (tests, benchmarks).

    ``engine``: an engine already running (the dashboard's, a file loaded from the page) that the
    session borrows instead of making its own: :meth:`start` makes it fly the student's code from
    the initial state of its configuration (``preset`` is then ignored), :meth:`stop` gives it back
    to its built-in loop, again from the initial state, and leaves it running."""

    def __init__(self, kind: str, path, preset=None, *, eom=None, compile: bool = True, poll_s: float = POLL_S,
                 engine=None, **engine_options):  # fmt: skip
        if kind not in KINDS:
            raise ExerciseError(f"the exercise kind must be one of {', '.join(KINDS)}, got {kind!r:.20}")
        if eom is not None and kind != "controller":
            raise ExerciseError("a second file (eom=) goes with a controller file: your controller flying your "
                                "equations of motion")  # fmt: skip
        self.kind = kind
        self.poll_s = poll_s
        self._stop = threading.Event()
        self._watcher: threading.Thread | None = None
        if engine is not None and engine_options:
            raise ExerciseError(f"engine options ({', '.join(engine_options)}) go with a session that makes its "
                                "own engine, not with engine=")  # fmt: skip
        self._preset0 = engine.preset if engine is not None else preset
        self.engine = None
        self.borrowed = engine is not None  # the engine is someone else's (see the class notes)
        self.runner: StudentRunner | None = None
        self.paused_by_fault = False
        self.files = [WatchedFile(kind, path, compile=compile, preset=self._preset_now)]
        if eom is not None:
            self.files.append(WatchedFile("eom", eom, compile=compile, preset=self._preset_now))
        for f in self.files:
            f.load()
        self.engine = engine if engine is not None else Engine(preset, runner_factory=self._make_runner,
                                                               **engine_options)  # fmt: skip

    def _preset_now(self):
        return self.engine.preset if self.engine is not None else self._preset0

    def _make_runner(self, packed) -> StudentRunner:
        self.runner = StudentRunner(packed, self)
        return self.runner

    # ------------------------------------------------------------ the primary file
    @property
    def main(self) -> WatchedFile:
        return self.files[0]

    @property
    def path(self) -> Path:
        return self.main.path

    @property
    def code(self):
        return self.main.code

    @property
    def values(self) -> dict:
        """The controller's gains flying now (``{name: value}``)."""
        return self.main.values

    @property
    def version(self) -> int:
        return self.main.version

    @property
    def error(self) -> ExerciseError | None:
        """The failure that paused the flight (of any of the files), or None."""
        return next((f.error for f in self.files if f.error is not None), None)

    @property
    def roles(self) -> tuple:
        """What the student's files fly: ``("controller",)``, ``("eom",)`` or both."""
        return tuple(f.kind for f in self.files)

    # ------------------------------------------------------------ the runner's side
    def flying(self) -> dict:
        """``{role: (code, gain values, gains version)}`` flown now (read by the engine's thread)."""
        return {f.kind: f.flying() for f in self.files}

    def fault(self, err: ExerciseError, t: float) -> None:
        """A call failed in flight (the engine's thread; it pauses next)."""
        owner = next((f for f in self.files if str(f.path) == err.source), self.main)
        owner.fault(err, t)
        self.paused_by_fault = True
        log.warning("nrotor exercise: %s (t = %.4g s): the simulation is paused", err, t)

    # ------------------------------------------------------------ lifecycle
    def start(self, paused: bool = False) -> None:
        """Start the engine (paused while a file has an error) and the file watcher; a borrowed
        engine flies the student's code from its configuration's initial state."""
        broken = any(f.code is None for f in self.files)
        if self.borrowed:
            if paused or broken:
                self.engine.pause()
            self.engine.fly_with(self._make_runner, f"{TITLES[self.kind]} ({self.path.name})")
            if not (paused or broken) and self.engine.status == "paused":
                self.engine.resume()
        else:
            self.engine.start(paused=paused or broken)
        self.paused_by_fault = broken
        self._stop.clear()
        self._watcher = threading.Thread(target=self._watch, name="nrotor-exercise-watcher", daemon=True)
        self._watcher.start()

    def stop_watching(self, timeout: float = 2.0) -> None:
        """Stop the file watcher only (the engine flies on with the code loaded last)."""
        self._stop.set()
        if self._watcher is not None:
            self._watcher.join(timeout)

    def stop(self, timeout: float = 2.0) -> bool:
        """Stop watching the file(s); stop the engine, or give a borrowed one back to its built-in
        loop (from the initial state, running). True once done."""
        self.stop_watching(timeout)
        if self.borrowed:
            if self.runner is not None:
                self.engine.fly_with(None, timeout=timeout)
                self.runner = None
                if self.engine.status == "paused":
                    self.engine.resume()
            return True
        return self.engine.stop(timeout)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    # ------------------------------------------------------------ gains
    def set_gain(self, name: str, value: float) -> None:
        """Move one declared gain (``PARAMS``) of the controller live; ExerciseError outside its range."""
        self.main.set_gain(name, value)

    # ------------------------------------------------------------ loading
    def _watch(self) -> None:
        while not self._stop.wait(self.poll_s):
            for f in self.files:
                try:
                    if f.changed():
                        self.reload(f)
                except Exception:  # the watcher must survive anything (logged with its traceback)
                    log.exception("nrotor exercise: watching %s failed", f.path)

    def reload(self, file: WatchedFile | None = None) -> bool:
        """Load a file again now (the watcher does on every save; default: the first); True if it loaded.

        A good load resumes a flight its failure had paused (once no file has an error); a bad one
        pauses the flight."""
        f = file or self.main
        ok = f.load()
        if ok and self.paused_by_fault and self.error is None:
            self.paused_by_fault = False
            if self.engine.status == "paused":
                self.engine.resume()
        elif not ok:
            self.paused_by_fault = True
            self.engine.pause()
        return ok

    # ------------------------------------------------------------ for the dashboard
    def status(self) -> ExerciseStatus:
        """The first file's status (:meth:`statuses`: every file's)."""
        return self.main.status()

    def statuses(self) -> list:
        return [f.status() for f in self.files]

    def residuals(self, seconds: float | None = None):
        """``(t, student - reference)`` along the flight (with an EOM file; empty otherwise)."""
        runner = self.runner
        return runner.residuals.read(seconds) if runner is not None else None
