"""The dashboard process's share of the CPU against the other sessions of the machine.

The engine's thread runs real-time where permitted (:mod:`nrotor_core.engine.realtime`), but it
takes the GIL at every chunk (5 ms): a thread of the dashboard that holds the GIL and waits for a
core delays the engine with it. Linux shares the CPU between sessions (autogroups) before
threads count, and a browser on the same machine runs in sessions of its own (Chromium starts
several), so the dashboard's whole process, the engine's GIL included, gets one session's share
and no more. :func:`session_weight` raises that share while the dashboard serves, where the
system permits it. Measured on the 2-core development box (Chromium showing the dashboard, a gain
suggestion searching, ``benchmarks/bench_tuning.py``): the engine's p99 lateness 7.6 ms at
the default weight, 1.8 ms at :data:`SESSION_NICE`.
"""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path

__all__ = ["SESSION_NICE", "session_weight"]

log = logging.getLogger("app.cpu_share")

#: the nice value of the dashboard's session (autogroup) while it serves: CPU weight 3121 against
#: 1024 for each other session, so another busy session still gets a quarter of a contested core
SESSION_NICE = -5
AUTOGROUP = Path("/proc/self/autogroup")

_refusal_logged = False


def _autogroup_nice() -> int:
    """The nice value of this process's autogroup (``/autogroup-25 nice 0``)."""
    return int(AUTOGROUP.read_text().rsplit("nice", 1)[1])


@contextlib.contextmanager
def session_weight(nice: int = SESSION_NICE):
    """While inside, this process's session (its Linux autogroup) at ``nice``, where that raises
    its share and the system permits it (``CAP_SYS_NICE``, as for the engine's real-time
    policy); the value it had is put back on leaving, unless something else changed it
    meanwhile. Yields whether the weight was raised. Everything started in the same session
    (the terminal's shell and its jobs, the classroom's session processes) shares the weight
    while it lasts."""
    global _refusal_logged
    try:
        before = _autogroup_nice()
    except (OSError, ValueError, IndexError):  # no autogroups here (not Linux, or disabled)
        yield False
        return
    if before <= nice:
        yield False
        return
    try:
        AUTOGROUP.write_text(str(nice))
    except OSError as err:
        if not _refusal_logged:
            _refusal_logged = True
            log.info("nrotor-lab: raising its session's CPU weight is not permitted (%s); a busy browser on "
                     "this machine can then delay the simulation by milliseconds", err)  # fmt: skip
        yield False
        return
    try:
        yield True
    finally:
        with contextlib.suppress(OSError, ValueError, IndexError):
            if _autogroup_nice() == nice:
                AUTOGROUP.write_text(str(before))
