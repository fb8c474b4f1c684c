"""Background work of the Tuning tab (issue 13): the ghost prediction and the gain suggestion.

Neither may block a GUI callback, the render loop or the engine: each runs in a
:class:`LatestWorker`, one daemon thread that runs the newest job handed to it; a job handed
over while another waits replaces it (during a slider drag only the latest candidate value is
flown). The flights themselves are :func:`nrotor_core.prediction.predict_step` (the
non-linear closed loop of the live flight, about 10-20 ms for the Crazyflie) and
:func:`nrotor_core.tuning.suggest_gains` (differential evolution over batches of flights).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

log = logging.getLogger("nrotor-lab")


class LatestWorker:
    """A daemon thread running the latest job :meth:`submit` gave it (older waiting ones dropped)."""

    def __init__(self, name: str):
        self._cond = threading.Condition()
        self._job: Callable[[], None] | None = None
        self._busy = False
        self._stopping = False
        self.done = 0  # jobs run (tests)
        self.dropped = 0  # jobs replaced before they ran
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, job: Callable[[], None]) -> None:
        """Run ``job()`` in the worker as soon as it is free (never blocks)."""
        with self._cond:
            if self._job is not None:
                self.dropped += 1
            self._job = job
            self._cond.notify_all()

    @property
    def busy(self) -> bool:
        with self._cond:
            return self._busy or self._job is not None

    def wait_idle(self, timeout: float = 10.0) -> bool:
        """Wait until no job runs or waits (tests)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._busy or self._job is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
        return True

    def stop(self, timeout: float = 2.0) -> None:
        with self._cond:
            self._stopping = True
            self._job = None
            self._cond.notify_all()
        self._thread.join(timeout)

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._job is None and not self._stopping:
                    self._cond.wait()
                if self._stopping:
                    return
                job, self._job = self._job, None
                self._busy = True
            try:
                job()
            except Exception:
                log.exception("background tuning job failed")
            finally:
                with self._cond:
                    self._busy = False
                    self.done += 1
                    self._cond.notify_all()
