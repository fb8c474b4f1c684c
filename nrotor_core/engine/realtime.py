"""Real-time scheduling of a simulation thread, where the operating system permits it.

Under CPU load a sleeping thread that wakes for its deadline can wait several milliseconds
for a core behind the other threads of the machine (the scheduler's wake-up granularity);
a nice value does not change that, a real-time policy does. :func:`enter` asks for
``SCHED_FIFO`` at :data:`RT_PRIORITY` for the calling thread (Linux: as root, with
``CAP_SYS_NICE``, or within ``ulimit -r``); where that is refused the thread keeps its normal
scheduling and the refusal is logged once per process.

A real-time thread that never sleeps would keep a core from everything else, so the engine
leaves (:func:`leave_if_busy`) when its thread uses more than :data:`MAX_CPU_FRACTION` of a core
(a preset too heavy for real time at its speed): it goes on, normally scheduled.

The engine's thread takes the GIL at every chunk (5 ms), so a real-time policy is only as
good as the process's other threads: one that holds the GIL and waits for a core delays the
engine with it. The dashboard raises its process's share of the CPU for that
(:mod:`app.cpu_share`).
"""

from __future__ import annotations

import logging
import os

__all__ = ["MAX_CPU_FRACTION", "RT_PRIORITY", "enter", "leave", "leave_if_busy"]

log = logging.getLogger("nrotor_core.engine")

#: the FIFO priority asked for (1-99; low: above every normal thread, below the system's own)
RT_PRIORITY = 10
#: a real-time simulation thread using more of a core than this goes back to normal scheduling
MAX_CPU_FRACTION = 0.5

_refusal_logged = False


def enter(name: str) -> bool:
    """``SCHED_FIFO`` for the calling thread; whether it was granted."""
    global _refusal_logged
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))  # 0: this thread (Linux)
    except (AttributeError, OSError) as err:
        if not _refusal_logged:
            _refusal_logged = True
            log.info("nrotor engine %r: real-time scheduling not permitted (%s); the simulation threads keep "
                     "normal scheduling (allow it with CAP_SYS_NICE or `ulimit -r %d`)", name, err, RT_PRIORITY)  # fmt: skip
        return False
    return True


def leave(name: str, why: str) -> None:
    """Back to normal scheduling for the calling thread."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError) as err:  # leaving a policy one was granted is always permitted
        log.warning("nrotor engine %r: could not leave real-time scheduling (%s)", name, err)
        return
    log.warning("nrotor engine %r: left real-time scheduling (%s)", name, why)


def leave_if_busy(name: str, cpu_fraction: float) -> bool:
    """:func:`leave` if the thread used more than :data:`MAX_CPU_FRACTION` of a core; whether it left."""
    if cpu_fraction <= MAX_CPU_FRACTION:
        return False
    leave(name, f"it used {100 * cpu_fraction:.0f} % of a core")
    return True
