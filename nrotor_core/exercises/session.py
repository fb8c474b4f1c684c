"""A student's file flying in the real-time engine, reloaded whenever it is saved.

:class:`ExerciseSession` owns an :class:`~nrotor_core.engine.Engine` whose runner is a
:class:`~.student_runner.StudentRunner` reading the session's code, and a watcher thread that
looks at the file every :data:`POLL_S` s. A saved file is loaded again at once (plain Python:
it flies from the next chunk on, the flight and the controller's memory kept), then compiled
with Numba in the background where it can be (:func:`~.live_code.compile_live`; the compiled
version replaces the Python one when ready).

Failures never stop the engine's thread or the server: a file that does not load, or a call
that fails in flight (an exception, a wrong shape, a NaN, an endless loop stopped by the
:mod:`.watchdog`, a call slower than its loop period), pauses the engine at a step boundary and
is kept as :attr:`ExerciseSession.error` (an :class:`~.loader.ExerciseError`: file, line,
message) for the dashboard. Saving a fixed file resumes the flight where it paused.
"""

from __future__ import annotations

import hashlib
import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from ..engine import Engine
from .live_code import KINDS, compile_live, load_live
from .loader import ExerciseError
from .params import controller_params, gain_values
from .student_runner import StudentRunner

__all__ = ["POLL_S", "ExerciseSession", "ExerciseStatus"]

log = logging.getLogger("nrotor_core.exercises")

#: how often the file is looked at [s]
POLL_S = 0.1


@dataclass(frozen=True)
class ExerciseStatus:
    """What the dashboard shows of a session.

    ``version`` counts the loads that succeeded; ``how`` is "compiled" or "Python" and
    ``how_text`` the reason; ``error`` the failure (None while flying) with ``error_line``;
    ``gains`` ``{name: GainSpec}`` and ``values`` ``{name: float}`` of a controller."""

    kind: str
    path: str
    version: int
    loads: int
    how: str
    how_text: str
    error: str | None
    error_line: int | None
    error_t: float | None
    gains: dict
    values: dict
    architecture: str | None


class ExerciseSession:
    """Fly the student's ``path`` (``kind`` "eom" or "controller") on ``preset`` (see the module notes).

    ``engine_options`` go to :class:`~nrotor_core.engine.Engine`; ``compile=False`` keeps the
    code in plain Python (tests, benchmarks)."""

    def __init__(self, kind: str, path, preset, *, compile: bool = True, poll_s: float = POLL_S, **engine_options):
        if kind not in KINDS:
            raise ExerciseError(f"the exercise kind must be one of {', '.join(KINDS)}, got {kind!r:.20}")
        self.kind = kind
        self.path = Path(path)
        self.compile = compile
        self.poll_s = poll_s
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._watcher: threading.Thread | None = None
        self.code = None
        self.values: dict = {}
        self.gains_version = 0
        self.version = 0
        self.loads = 0  # load attempts, failed ones included
        self.error: ExerciseError | None = None
        self.error_t: float | None = None
        self.paused_by_fault = False
        self.runner: StudentRunner | None = None
        self._fingerprint = None
        self._load(initial=True)
        self.engine = Engine(preset, runner_factory=self._make_runner, **engine_options)

    def _make_runner(self, packed) -> StudentRunner:
        self.runner = StudentRunner(packed, self)
        return self.runner

    # ------------------------------------------------------------ the runner's side
    def flying(self) -> tuple:
        """``(code, gain values, gains version)`` flown now (read by the engine's thread)."""
        with self._lock:
            return self.code, self.values, self.gains_version

    def fault(self, err: ExerciseError, t: float) -> None:
        """A call failed in flight (the engine's thread; it pauses next)."""
        with self._lock:
            self.error, self.error_t = err, t
            self.paused_by_fault = True
        log.warning("nrotor exercise: %s (t = %.4g s): the simulation is paused", err, t)

    # ------------------------------------------------------------ lifecycle
    def start(self, paused: bool = False) -> None:
        """Start the engine (paused while the file has an error) and the file watcher."""
        self.engine.start(paused=paused or self.code is None)
        if self.code is None:
            self.paused_by_fault = True
        self._stop.clear()
        self._watcher = threading.Thread(target=self._watch, name="nrotor-exercise-watcher", daemon=True)
        self._watcher.start()

    def stop(self, timeout: float = 2.0) -> bool:
        self._stop.set()
        if self._watcher is not None:
            self._watcher.join(timeout)
        return self.engine.stop(timeout)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    # ------------------------------------------------------------ gains
    def set_gain(self, name: str, value: float) -> None:
        """Move one declared gain (``PARAMS``) live; ExerciseError outside its range."""
        with self._lock:
            code = self.code
            specs = code.gains if code is not None else {}
            values = gain_values(specs, {**self.values, name: value})
            self.values = {n: values[n] for n in specs}
            self.gains_version += 1

    # ------------------------------------------------------------ loading
    def _read_fingerprint(self):
        try:
            st = self.path.stat()
            quick = (st.st_mtime_ns, st.st_size)
        except OSError:
            return None
        if self._fingerprint is not None and self._fingerprint[0] == quick:
            return self._fingerprint
        try:
            digest = hashlib.sha1(self.path.read_bytes()).hexdigest()
        except OSError:
            return None
        return quick, digest

    def _watch(self) -> None:
        while not self._stop.wait(self.poll_s):
            try:
                fp = self._read_fingerprint()
                if fp is not None and (self._fingerprint is None or fp[1] != self._fingerprint[1]):
                    self.reload()
                elif fp is not None:
                    self._fingerprint = fp
            except Exception:
                log.exception("nrotor exercise: watching %s failed", self.path)

    def reload(self) -> bool:
        """Load the file again now (the watcher does on every save); True if it loaded."""
        ok = self._load(initial=False)
        if ok and self.paused_by_fault:
            self.paused_by_fault = False
            if self.engine.status == "paused":
                self.engine.resume()
        elif not ok:
            self.paused_by_fault = True
            self.engine.pause()
        return ok

    def _load(self, initial: bool) -> bool:
        self._fingerprint = self._read_fingerprint()
        self.loads += 1
        try:
            code = load_live(self.kind, self.path)
        except ExerciseError as err:
            with self._lock:
                self.error, self.error_t = err, None
            log.warning("nrotor exercise: %s", err)
            return False
        with self._lock:
            old = self.values
            keep = {n: v for n, v in old.items() if n in code.gains and code.gains[n].low <= v <= code.gains[n].high}
            self.values = {n: keep.get(n, spec.default) for n, spec in code.gains.items()}
            self.gains_version += 1
            self.code = code
            self.version += 1
            self.error, self.error_t = None, None
        if self.compile:
            threading.Thread(target=self._compile, args=(code,), name="nrotor-exercise-compile", daemon=True).start()
        return True

    def _compile(self, code) -> None:
        try:
            preset = self.engine.preset if hasattr(self, "engine") else None
            while preset is None and not self._stop.is_set():  # the engine is made right after the first load
                time.sleep(0.05)
                preset = self.engine.preset if hasattr(self, "engine") else None
            params = None
            if code.kind == "controller":
                with self._lock:
                    values = dict(self.values)
                params = controller_params(preset.vehicle_for_controller, gain_values(code.gains, values))
            done = compile_live(code, preset, params)
        except Exception as err:  # noqa: BLE001 - a failed compilation leaves the Python code flying
            log.warning("nrotor exercise: compiling %s failed: %s", self.path, err)
            return
        with self._lock:
            if self.code is code:  # no newer save meanwhile
                self.code = done

    # ------------------------------------------------------------ for the dashboard
    def status(self) -> ExerciseStatus:
        with self._lock:
            code, err = self.code, self.error
            values = dict(self.values)
        if code is None:
            how, how_text = "-", "no valid code loaded yet"
        else:
            how = "compiled" if code.is_compiled else "Python"
            how_text = code.how if self.compile or code.is_compiled else "Python: compiling with Numba is off"
        return ExerciseStatus(
            kind=self.kind, path=str(self.path), version=self.version, loads=self.loads, how=how, how_text=how_text,
            error=None if err is None else str(err), error_line=None if err is None else err.line,
            error_t=self.error_t, gains=dict(code.gains) if code is not None else {}, values=values,
            architecture=None if code is None else code.architecture,
        )  # fmt: skip

    def residuals(self, seconds: float | None = None):
        """``(t, student - reference)`` along the flight (EOM only; empty for a controller)."""
        runner = self.runner
        return runner.residuals.read(seconds) if runner is not None else None
