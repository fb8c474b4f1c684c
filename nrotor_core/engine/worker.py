"""The simulation thread's lifecycle and the way requests reach it: start, stop, post, wait.

The :class:`Worker` owns the thread, the inbox and the *run lock*, held by whoever
advances the simulation (the thread, or a caller applying the inbox itself while no
thread runs: then an engine is stepped without a clock, in the caller's thread).
"""

from __future__ import annotations

import gc
import math
import sys
import threading
import time

from .commands import Command, Inbox, Ticket
from .pacing import Clock
from .simulator import Simulation

__all__ = ["Worker", "freeze_heap"]


def freeze_heap() -> None:
    """Collect the garbage there is, then keep every object that exists now out of the garbage
    collector's later passes (:func:`gc.freeze`; process-wide).

    The simulation thread needs the GIL at every chunk, and a full collection holds it while
    it walks every tracked object: with the dashboard's libraries loaded (viser, SciPy,
    python-control, Numba: about 220,000 objects) that took 70 ms on the development box, a
    70 ms stall of the flight now and then (bench_engine.py's lateness max read 91-95 ms). The
    objects that exist when an engine starts are mostly the libraries', alive for good, so
    leaving them out costs nothing; objects made later are collected as usual, and the
    frozen ones are still freed by reference counting when their last reference goes.
    """
    gc.collect()
    gc.freeze()


class Worker:
    """Thread, inbox and run lock of one engine's :class:`~.simulator.Simulation`."""

    def __init__(self, sim: Simulation, clock: Clock, name: str):
        self.sim = sim
        self.name = name
        self.inbox = Inbox(clock.now)
        self.run_lock = threading.Lock()
        self.ctl_lock = threading.RLock()  # start / stop (re-entrant: a signal handler may stop inside start)
        self.thread: threading.Thread | None = None

    @property
    def alive(self) -> bool:
        t = self.thread
        return t is not None and t.is_alive()

    def start(self, paused: bool, switch_interval: float | None, priority: int | None, on_start=None,
              realtime: bool = False) -> None:  # fmt: skip
        with self.ctl_lock:
            if self.alive:
                raise RuntimeError("the engine is already running")
            with self.run_lock:  # no direct (thread-less) drain in progress
                sim = self.sim
                sim.stop_flag = False
                sim.stopped = False
                sim.had_thread = True
                sim.mode = "paused" if paused else "running"
                if switch_interval is not None and sys.getswitchinterval() > switch_interval:
                    sys.setswitchinterval(switch_interval)
                freeze_heap()
                self.thread = threading.Thread(target=self._run, args=(priority, realtime),
                                               name=f"nrotor-engine {self.name}", daemon=True)  # fmt: skip
                if on_start is not None:
                    on_start()
                self.thread.start()

    def _run(self, priority, realtime) -> None:
        with self.run_lock:
            self.sim.run(self.inbox, priority, realtime)

    def stop(self, timeout: float) -> bool:
        with self.ctl_lock:
            sim = self.sim
            sim.stop_flag = True
            self.inbox.wake.set()
            t = self.thread
            if t is not None and t is not threading.current_thread():
                t.join(timeout)
            joined = t is None or not t.is_alive()
            sim.stopped = True
            if joined and self.run_lock.acquire(timeout=0.1):
                try:
                    sim.publish()
                finally:
                    self.run_lock.release()
            return joined

    def post(self, command: Command) -> None:
        """Queue ``command``; without a thread, apply the inbox now (unless someone else does)."""
        self.inbox.put(command)
        if not self.alive and self.run_lock.acquire(blocking=False):
            try:
                self.direct_drain()
            finally:
                self.run_lock.release()

    def service(self, ticket: Ticket, timeout: float | None) -> bool:
        """Wait for ``ticket`` (in real time, whatever the engine's clock); with no simulation
        thread, drain the inbox in this thread."""
        end = math.inf if timeout is None else time.monotonic() + timeout
        while not ticket.done:
            t = self.thread
            if t is not None and t.is_alive():
                if t is threading.current_thread():
                    raise RuntimeError("cannot wait for the engine from its own thread")
                ticket._done.wait(max(0.0, min(0.05, end - time.monotonic())))
            elif self.run_lock.acquire(timeout=max(0.0, min(0.05, end - time.monotonic()))):
                try:
                    if not self.alive:
                        self.direct_drain()
                finally:
                    self.run_lock.release()
            if time.monotonic() >= end:
                break
        return ticket.done

    def direct_drain(self) -> None:
        """Apply the inbox in the calling thread (no simulation thread; run lock held)."""
        try:
            self.sim.drain(self.inbox)
        except Exception as exc:  # noqa: BLE001 - reported, never silenced
            self.sim.fail(exc)
