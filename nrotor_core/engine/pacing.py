"""Pacing the simulation thread against a clock: deadlines, lateness, catch-up, realignment.

Time is passed in (a :class:`Clock`), so the pacing can be tested without sleeping: with
a :class:`ManualClock` a test moves time itself and waits on the engine's state.

Chunk ``j`` of the simulation thread has the absolute deadline ``anchor_wall + (k_end -
anchor_k) dt / speed``: the wall time at which the simulated time of its end is due. The
thread sleeps until that deadline, then computes the chunk, so the published state is
never ahead of the clock and rounding never accumulates (no drift). A chunk whose
deadline has passed runs at once: the thread *catches up* chunk after chunk. When it is
more than ``max_lag`` behind, the backlog is dropped instead of raced through (the
anchor moves to now: a *realignment*, counted). *Lateness* of a chunk is the time its
state was published minus its deadline; an *overrun* is a chunk later than one chunk
period. The anchor also moves on start, resume, speed or ``dt`` changes and reset.
"""

from __future__ import annotations

import collections
import threading
import time

import numpy as np

__all__ = ["Clock", "ManualClock", "Pacer", "SystemClock"]

#: chunk lateness samples kept for the percentiles (about 80 s at 200 chunks/s)
LATENESS_SAMPLES = 16384
#: window of the achieved real-time factor and CPU share [s of wall time]
RTF_WINDOW = 2.0


class Clock:
    """What the engine needs of time: ``now()`` [s, monotonic] and ``wait(event, timeout)``
    (block until ``event`` is set or ``timeout`` s of this clock have passed; True if set)."""

    def now(self) -> float:  # pragma: no cover - interface
        raise NotImplementedError

    def wait(self, event: threading.Event, timeout: float) -> bool:  # pragma: no cover - interface
        raise NotImplementedError


class SystemClock(Clock):
    """``time.perf_counter`` and ``threading.Event.wait``."""

    def now(self) -> float:
        return time.perf_counter()

    def wait(self, event: threading.Event, timeout: float) -> bool:
        return event.wait(max(0.0, timeout))


class ManualClock(Clock):
    """A clock that only moves when told (:meth:`advance`), for tests.

    ``wait`` blocks the waiting thread (polling ``event`` every few real milliseconds, as
    ``threading.Event`` has no callback) until the event is set or this clock has been
    advanced past the timeout.
    """

    def __init__(self, start: float = 1000.0):
        self._t = float(start)
        self._cond = threading.Condition()

    def now(self) -> float:
        return self._t

    def advance(self, seconds: float) -> None:
        with self._cond:
            self._t += seconds
            self._cond.notify_all()

    def wait(self, event: threading.Event, timeout: float) -> bool:
        with self._cond:
            target = self._t + max(0.0, timeout)
            while not event.is_set() and self._t < target:
                self._cond.wait(0.002)
        return event.is_set()


class Pacer:
    """Deadlines of the chunks and the statistics of how well they were kept (module notes)."""

    def __init__(self, clock: Clock, chunk_seconds: float, max_lag: float):
        self.clock = clock
        self.chunk_seconds = chunk_seconds
        self.max_lag = max_lag
        self.anchor_wall = clock.now()
        self.anchor_k = 0
        self.rtf = 0.0
        self.cpu_fraction = 0.0
        self._window: collections.deque = collections.deque()
        self.reset_counters()

    def reset_counters(self) -> None:
        self.overruns = 0
        self.realigned = 0
        self._lat = np.zeros(LATENESS_SAMPLES)
        self._lat_count = 0

    # ----------------------------------------------------------- deadlines
    def realign(self, k: int) -> None:
        """Pace from now on, with boundary ``k`` due now."""
        self.anchor_wall = self.clock.now()
        self.anchor_k = k
        self._window.clear()

    def deadline(self, k_end: int, dt: float, speed: float) -> float:
        """Wall time at which boundary ``k_end`` is due."""
        return self.anchor_wall + (k_end - self.anchor_k) * dt / speed

    def due_steps(self, k: int, dt: float, speed: float) -> int:
        """Steps from boundary ``k`` that are already due now (may be 0 or negative)."""
        elapsed = (self.clock.now() - self.anchor_wall) * speed
        return int(elapsed / dt + 1e-9) + self.anchor_k - k

    def catch_up(self, now: float, deadline: float, n: int, dt: float, speed: float, k: int) -> bool:
        """Before computing a chunk of ``n`` steps from ``k`` due at ``deadline``: if the thread
        is more than ``max_lag`` behind, drop the backlog (re-anchor so this chunk is due
        now). Returns whether it realigned."""
        if now - deadline <= self.max_lag:
            return False
        self.realigned += 1
        self.anchor_wall = now - n * dt / speed
        self.anchor_k = k
        return True

    def chunk_done(self, now: float, deadline: float) -> float:
        """Record a paced chunk published at ``now``; returns its lateness [s]."""
        late = now - deadline
        self._lat[self._lat_count % LATENESS_SAMPLES] = late
        self._lat_count += 1
        if late > self.chunk_seconds:
            self.overruns += 1
        return late

    # ------------------------------------------------------- statistics
    def update_rtf(self, now: float, t: float, cpu: float, speed: float) -> None:
        """Achieved real-time factor and CPU share over the last :data:`RTF_WINDOW` s."""
        w = self._window
        w.append((now, t, cpu))
        while len(w) > 2 and now - w[0][0] > RTF_WINDOW:
            w.popleft()
        w0 = w[0]
        span = now - w0[0]
        if span > 0.05:
            self.rtf = (t - w0[1]) / span
            self.cpu_fraction = (cpu - w0[2]) / span
        else:
            self.rtf = speed

    def pause(self) -> None:
        self._window.clear()

    def lateness(self) -> tuple:
        """``(p50, p99, max, samples)`` of the kept lateness samples [s] (zeros without any)."""
        n = min(self._lat_count, LATENESS_SAMPLES)
        if not n:
            return 0.0, 0.0, 0.0, 0
        lat = self._lat[:n].copy()
        p50, p99 = (float(v) for v in np.percentile(lat, [50.0, 99.0]))
        return p50, p99, float(lat.max()), n
