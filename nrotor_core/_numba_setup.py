"""Point Numba's on-disk cache at a writable per-user folder.

Numba caches compiled kernels next to the source file by default, which fails
for a package installed into a read-only site-packages. Unless the user has
chosen a folder with ``NUMBA_CACHE_DIR``, the cache goes to
``$XDG_CACHE_HOME/nrotor-lab/numba`` (``~/.cache/nrotor-lab/numba``). This module
must be imported before any kernel is defined; ``nrotor_core.kernels`` does so.
"""

import os
from pathlib import Path


def cache_dir() -> Path:
    """The folder Numba writes its cache to for nrotor_core."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "nrotor-lab" / "numba"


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
