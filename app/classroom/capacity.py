"""How many student sessions this machine holds in real time, measured while they run.

The model: the CPU of the classroom's processes (``cpu``: this process's ``time.process_time``
and, when every session has a process of its own, theirs) per wall second, less what it used
with no session running (:meth:`Capacity.calibrate`), divided by the sessions running, is one
session's cost in cores; the machine holds ``cores * HEADROOM`` of it. A new session is
refused when that model says it would not fit, when the limit given (``--max-students``) is
reached, or when real time is already breaking: a running engine whose real-time factor over
its last seconds is below :data:`MIN_RTF` or whose p99 lateness is above :data:`MAX_P99_S`
(``Engine.counters``). A flight that only just started is not judged (its counters are young).
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass

#: what "real time" means for the admission rule and the load test
MIN_RTF = 0.99
MAX_P99_S = 0.005
#: the fraction of the cores the sessions may use (the rest: the lobby, viser's loops, the OS)
HEADROOM = 0.85
#: a running engine is judged once it has flown this long [s of wall time]
SETTLE_S = 3.0


def cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


@dataclass(frozen=True)
class Verdict:
    ok: bool
    reason: str = ""


class Capacity:
    """Per-session cost from measured process CPU; the admission rule (see the module notes)."""

    def __init__(self, max_sessions: int | None = None, n_cores: int | None = None, check_realtime: bool = True,
                 clock=time.monotonic, cpu=time.process_time):  # fmt: skip
        self.max_sessions = max_sessions
        self.cores = n_cores or cores()
        self.check_realtime = check_realtime
        self._clock, self._cpu = clock, cpu
        self._lock = threading.Lock()
        self.base_cores = 0.0  # process CPU with no session running [cores]
        self.per_session = None  # measured cost of one running session [cores], None until measured
        self.process_cores = 0.0  # the last sample [cores]
        self._last = (clock(), cpu())

    def calibrate(self, seconds: float = 0.5) -> float:
        """The process's CPU with no session running (call before the first session)."""
        c0, t0 = self._cpu(), self._clock()
        time.sleep(seconds)
        self.base_cores = max(0.0, (self._cpu() - c0) / max(1e-6, self._clock() - t0))
        self._last = (self._clock(), self._cpu())
        return self.base_cores

    def sample(self, running: int) -> None:
        """One measurement (the pool calls it every second or so) with ``running`` sessions flying."""
        now, cpu = self._clock(), self._cpu()
        with self._lock:
            t0, c0 = self._last
            self._last = (now, cpu)
            if now - t0 < 0.2:
                return
            self.process_cores = (cpu - c0) / (now - t0)
            if running > 0:
                cost = max(0.0, self.process_cores - self.base_cores) / running
                # smoothed: one busy second (an LQR redesign, a compile) does not decide the model
                self.per_session = cost if self.per_session is None else 0.7 * self.per_session + 0.3 * cost

    def holds(self) -> int | None:
        """Sessions this machine holds by the model (None until a session has been measured)."""
        if not self.per_session:
            return self.max_sessions
        n = int(max(0.0, self.cores * HEADROOM - self.base_cores) / self.per_session + 1e-9)
        return min(n, self.max_sessions) if self.max_sessions else n

    def admit(self, sessions: int, running) -> Verdict:
        """Whether one more session may start next to ``sessions`` (``running``: ``(counters,
        running for [s])`` of the flights now running, their ``Engine.counters``)."""
        if self.max_sessions is not None and sessions >= self.max_sessions:
            return Verdict(False, f"the class is full: this server takes {self.max_sessions} students")
        if self.check_realtime:
            for c, flying_s in running:
                if flying_s < SETTLE_S:
                    continue
                if c.rtf < MIN_RTF or c.lateness_p99 > MAX_P99_S:
                    return Verdict(False, "this server is at its limit: the running simulations are falling "
                                          f"behind real time (real-time factor {c.rtf:.2f}, p99 lateness "
                                          f"{1e3 * c.lateness_p99:.1f} ms), so a new session would slow everyone")  # fmt: skip
            held = self.holds()
            if self.per_session and held is not None and sessions >= held:
                return Verdict(False, f"this server holds {held} sessions in real time (each takes "
                                      f"{100 * self.per_session:.0f} % of a core, {self.cores} cores) and they are taken")  # fmt: skip
        return Verdict(True)

    def describe(self, sessions: int, running: int) -> str:
        """One line for the instructor: what the machine holds and what it does now."""
        held = self.holds()
        now = f"Sessions: {sessions}, {running} flying; the process uses {100 * self.process_cores:.0f} % of a core."
        if not self.per_session:
            limit = f" (at most {held} by --max-students)" if held is not None else ""
            return (f"How many sessions this machine ({self.cores} cores) holds in real time is measured once a "
                    f"session flies{limit}. {now}")  # fmt: skip
        return (f"This machine holds about **{held} sessions** in real time ({self.cores} cores, "
                f"{100 * self.per_session:.0f} % of a core per running session). {now}")  # fmt: skip
