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
defined; ``nrotor_core.kernels`` does so.
"""

import hashlib
import os
from pathlib import Path

_KERNELS = Path(__file__).parent / "kernels"
#: modules outside kernels/ whose constants the kernels compile in
_CONSTANTS = (Path(__file__).parent / "config" / "estimation.py",)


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
    import numba

    if not numba.config.CACHE_DIR:
        numba.config.CACHE_DIR = str(path)


_configure()
