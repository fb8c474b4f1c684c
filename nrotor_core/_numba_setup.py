"""Point Numba's on-disk cache at a writable per-user folder.

Numba caches compiled kernels next to the source file by default, which fails
for a package installed into a read-only site-packages. Unless the user has
chosen a folder with ``NUMBA_CACHE_DIR``, the cache goes to
``$XDG_CACHE_HOME/nrotor-lab/numba/<hash>`` (``~/.cache/nrotor-lab/numba/<hash>``).

``<hash>`` digests the source of every kernel module (and of the modules whose
constants they compile in). Numba checks only the
timestamp of the file a cached function is defined in, not of the kernels it
calls from other files, so without it an edited or upgraded kernel could run
stale machine code. This module must be imported before any kernel is
defined; ``nrotor_core.kernels`` does so. It also announces each kernel compiled on a
cache miss on stderr (:class:`CompileProgress`), from the Python API as from the CLI.
"""

import contextlib
import hashlib
import os
import sys
import threading
import time
from pathlib import Path

import numba
from numba.core import event

_KERNELS = Path(__file__).parent / "kernels"
#: modules outside kernels/ whose constants the kernels compile in
_CONSTANTS = (Path(__file__).parent / "config" / "estimation.py", Path(__file__).parent / "config" / "reference.py")


def _source_digest() -> str:
    h = hashlib.sha1()
    for f in sorted(_KERNELS.glob("*.py")) + list(_CONSTANTS):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """The folder Numba writes its cache to for nrotor_core."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "nrotor-lab" / "numba" / _source_digest()


def _configure():
    path = cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # Numba falls back to its own locations; kernels still run uncached.
    os.environ.setdefault("NUMBA_CACHE_DIR", str(path))
    if not numba.config.CACHE_DIR:
        numba.config.CACHE_DIR = str(path)


class CompileProgress(event.Listener):
    """Says on stderr when a kernel of nrotor_core is compiled (a cache miss: the first run, or
    after an upgrade) and how long it took, so a first ``nc.simulate`` that takes 20-40 s is
    not mistaken for a hang. Kernels loaded from the cache say nothing. Switch it off with
    :func:`show_compile_progress` (the dashboard shows its own progress)."""

    enabled = os.environ.get("NROTOR_QUIET", "") in ("", "0")

    def __init__(self, stream=None):
        self.stream = stream
        self._local = threading.local()

    def on_start(self, ev):
        depth = getattr(self._local, "depth", 0)
        self._local.depth = depth + 1
        name = _kernel_name(ev.data.get("dispatcher"))
        if depth == 0 and name and self.enabled:  # kernels compiled inside another are part of it
            self._local.t0 = time.perf_counter()
            self._local.name = name
            self._say(f"nrotor_core: compiling the Numba kernel {name} (once; later runs load it from "
                      f"{cache_dir()}) ...")  # fmt: skip

    def on_end(self, ev):
        self._local.depth = getattr(self._local, "depth", 1) - 1
        if self._local.depth == 0 and getattr(self._local, "name", None):
            self._say(f"nrotor_core: compiled {self._local.name} in {time.perf_counter() - self._local.t0:.1f} s")
            self._local.name = None

    def _say(self, text):
        stream = self.stream or sys.stderr
        with contextlib.suppress(OSError, ValueError):  # a closed stream must not break a compile
            print(text, file=stream, flush=True)


def _kernel_name(dispatcher) -> str | None:
    func = getattr(dispatcher, "py_func", None)
    module = getattr(func, "__module__", "") or ""
    if not module.startswith("nrotor_core."):
        return None
    return f"{module.rsplit('.', 1)[-1]}.{func.__name__}"


#: the one listener of this process (numba calls it for every compile)
PROGRESS = CompileProgress()


def show_compile_progress(on: bool = True) -> None:
    """Whether compiling a kernel is announced on stderr (default on; ``NROTOR_QUIET=1`` turns it off)."""
    CompileProgress.enabled = bool(on)


_configure()
event.register("numba:compile", PROGRESS)
