"""One student file as the lab flies it: the version loaded last, its gains, its error, its compilation.

A :class:`WatchedFile` loads its file (:func:`~.live_code.load_live`) when asked
(:meth:`~WatchedFile.load`) and says when the file changed on disk (:meth:`~WatchedFile.changed`:
the modification time and size first, then a hash of the content, so a save that changes
nothing reloads nothing). After each good load it compiles the code with Numba in a background
thread where it can (:func:`~.live_code.compile_live`), and the compiled version replaces the
Python one when no newer save came meanwhile. Everything the engine's thread reads
(:meth:`~WatchedFile.flying`) is replaced whole under a lock.
"""

from __future__ import annotations

import hashlib
import logging
import threading
from dataclasses import dataclass
from pathlib import Path

from ..files import FileRefused, read_regular_file
from .live_code import compile_live, load_live
from .loader import MAX_SOURCE_BYTES, ExerciseError
from .params import controller_params, gain_values

__all__ = ["FileStatus", "WatchedFile"]

log = logging.getLogger("nrotor_core.exercises")


@dataclass(frozen=True)
class FileStatus:
    """What the dashboard shows of one file.

    ``version`` counts the loads that succeeded; ``how`` is "compiled" or "Python" and
    ``how_text`` the reason; ``error`` the failure (None while flying) with ``error_line`` and
    the simulated time ``error_t`` of a failure in flight; ``gains`` ``{name: GainSpec}`` and
    ``values`` ``{name: float}`` of a controller."""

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


class WatchedFile:
    """The student's ``path`` of ``kind`` ("eom" or "controller"); ``compile`` tries Numba after each load.

    ``preset()`` returns the configuration flying now (the believed vehicle a controller is
    compiled with)."""

    def __init__(self, kind: str, path, *, compile: bool, preset):
        self.kind = kind
        self.path = Path(path)
        self.compile = compile
        self._preset = preset
        self._lock = threading.RLock()
        self.code = None
        self.values: dict = {}
        self.gains_version = 0
        self.version = 0
        self.loads = 0  # load attempts, failed ones included
        self.error: ExerciseError | None = None
        self.error_t: float | None = None
        self._fingerprint = None

    # ------------------------------------------------------------ the engine's side
    def flying(self) -> tuple:
        """``(code, gain values, gains version)``."""
        with self._lock:
            return self.code, self.values, self.gains_version

    def fault(self, err: ExerciseError, t: float) -> None:
        with self._lock:
            self.error, self.error_t = err, t

    def set_gain(self, name: str, value: float) -> None:
        """Move one declared gain (``PARAMS``); ExerciseError outside its range."""
        with self._lock:
            specs = self.code.gains if self.code is not None else {}
            values = gain_values(specs, {**self.values, name: value})
            self.values = {n: values[n] for n in specs}
            self.gains_version += 1

    # ------------------------------------------------------------ the file
    def _read_fingerprint(self):
        try:
            st = self.path.stat()
            quick = (st.st_mtime_ns, st.st_size)
        except OSError:
            return None
        if self._fingerprint is not None and self._fingerprint[0] == quick:
            return self._fingerprint
        try:  # a regular file only, capped: a pipe or a device named here must not hang or fill the memory
            return quick, hashlib.sha1(read_regular_file(self.path, MAX_SOURCE_BYTES)).hexdigest()
        except FileRefused:
            return None  # load() says why (read_source)

    def changed(self) -> bool:
        """Whether the file's content differs from the one loaded last."""
        fp = self._read_fingerprint()
        if fp is None:
            return False
        if self._fingerprint is not None and fp[1] == self._fingerprint[1]:
            self._fingerprint = fp  # touched, not changed
            return False
        return True

    def load(self) -> bool:
        """Load the file now; True if it loaded (else :attr:`error` says why)."""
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
            preset = self._preset()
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
    def status(self) -> FileStatus:
        with self._lock:
            code, err = self.code, self.error
            values = dict(self.values)
        if code is None:
            how, how_text = "-", "no valid code loaded yet"
        else:
            how = "compiled" if code.is_compiled else "Python"
            how_text = code.how if self.compile or code.is_compiled else "Python: compiling with Numba is off"
        return FileStatus(
            kind=self.kind, path=str(self.path), version=self.version, loads=self.loads, how=how, how_text=how_text,
            error=None if err is None else str(err), error_line=None if err is None else err.line,
            error_t=self.error_t, gains=dict(code.gains) if code is not None else {}, values=values,
            architecture=None if code is None else code.architecture,
        )  # fmt: skip
