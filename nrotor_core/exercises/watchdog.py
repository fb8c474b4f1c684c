"""A watchdog for calls into a student's code: an infinite loop is stopped, a slow call is named.

How it works. A thread that calls student code marks the call (:meth:`Watchdog.enter` /
:meth:`Watchdog.leave`, or ``with watchdog.guard(name):``: a few attribute stores, nothing
measured in the calling thread). One daemon thread, the watchdog, wakes every :data:`POLL_S`
seconds and reads the CPU-time clock of each thread in a call (``pthread_getcpuclockid``); a
call that has used more CPU than its limit since the watchdog first saw it gets a
:class:`StudentTimeout` *raised inside it*, in the calling thread, with CPython's
``PyThreadState_SetAsyncExc``. CPU time, not wall time: on a loaded machine a thread may wait
hundreds of milliseconds for a core (measured here under a load average of 16 on 2 cores), and a
call the machine did not run is not an endless loop. The interpreter delivers such an exception at the next bytecode
boundary of that thread, so a ``while True:`` loop, a recursion or a slow pure-Python loop in
the student's file ends there with a traceback that points at the line it was running. The
engine's thread, the server and the other tabs carry on.

Race-free by construction: the watchdog raises only while the call it times is still marked as
running, and it marks the call as being fired on before it looks; :meth:`leave` clears the
running mark and, only when the watchdog is at that call, waits for it (the lock) and cancels an
exception that was raised but not yet delivered (``SetAsyncExc(id, NULL)``), so the exception
can never land in the lab's own code after the student's call returned. The common path takes
no lock (a lock per call cost tens of microseconds on a loaded machine). Each call is fired at
most once.

What it cannot stop: code that never returns to the interpreter, i.e. a call blocked inside C
(``time.sleep(1e9)``, one enormous NumPy operation) or a Numba-compiled loop. The first is
delivered when the C call returns; the second is avoided: :mod:`.live_code` never compiles a
function whose code has a ``while`` loop or calls itself, so such a function runs as Python,
where the watchdog reaches it.
"""

from __future__ import annotations

import ctypes
import threading
import time
from contextlib import contextmanager

__all__ = ["POLL_S", "StudentTimeout", "Watchdog", "watchdog"]

#: how often the watchdog looks at the calls in flight [s]
POLL_S = 0.02

_SetAsyncExc = ctypes.pythonapi.PyThreadState_SetAsyncExc  # (unsigned long id, PyObject *exc or NULL)


def _set_async_exc(tid: int, exc) -> int:
    """Raise ``exc`` in thread ``tid`` at its next bytecode boundary; ``None`` cancels a pending one."""
    return _SetAsyncExc(ctypes.c_ulong(tid), None if exc is None else ctypes.py_object(exc))


class StudentTimeout(BaseException):
    """Raised inside a student's call that ran past its deadline (a BaseException, so a bare
    ``except Exception`` in the student's code does not swallow it)."""


class _Call:
    __slots__ = ("clock", "fired", "firing", "limit", "name", "number", "running", "seen", "seen_cpu")

    def __init__(self, clock: int):
        self.clock = clock  # the calling thread's CPU-time clock
        self.running = False
        self.fired = False
        self.firing = False
        self.name = ""
        self.limit = 0.0
        self.number = 0
        self.seen = -1  # the call number the watchdog has started timing
        self.seen_cpu = 0.0


class Watchdog:
    """Deadlines for calls into student code, per thread (see the module notes)."""

    def __init__(self, poll_s: float = POLL_S):
        self.poll_s = poll_s
        self._lock = threading.Lock()
        self._calls: dict[int, _Call] = {}
        self._local = threading.local()
        self._thread: threading.Thread | None = None
        self.fired = 0  # exceptions raised so far (tests, diagnostics)

    def _ensure_thread(self) -> None:
        if self._thread is None or not self._thread.is_alive():
            self._thread = threading.Thread(target=self._watch, name="nrotor-student-watchdog", daemon=True)
            self._thread.start()

    def enter(self, name: str, limit_s: float) -> None:
        """Mark a call of ``name`` in this thread, to be stopped once it has used ``limit_s`` seconds
        of CPU (a thread the machine does not run meanwhile is not stopped for it)."""
        call = getattr(self._local, "call", None)  # per thread object: thread ids are reused, these are not
        if call is None:
            tid = threading.get_ident()
            with self._lock:
                call = self._local.call = self._calls[tid] = _Call(time.pthread_getcpuclockid(tid))
                self._ensure_thread()
        call.name = name
        call.limit = limit_s
        call.number += 1
        call.fired = False
        call.running = True

    def leave(self) -> bool:
        """The call of this thread ended; True if the watchdog fired on it (the exception is then
        either being raised already or cancelled here).

        Lock-free unless the watchdog is at this call: it marks ``firing`` before it looks at
        ``running`` (both under the GIL), so either it sees the call ended and leaves it, or this
        thread sees ``firing``/``fired`` and waits on the lock until the watchdog is done, then
        cancels what it raised."""
        call = getattr(self._local, "call", None)
        if call is None or not call.running:
            return False
        call.running = False
        if not (call.firing or call.fired):
            return False
        with self._lock:  # the watchdog has finished with this call
            if call.fired:
                _set_async_exc(threading.get_ident(), None)  # cancel it if it has not been delivered yet
                return True
        return False

    @contextmanager
    def guard(self, name: str, limit_s: float):
        """``with watchdog.guard("controller", 0.5): ...``; raises :class:`StudentTimeout` past ``limit_s``."""
        self.enter(name, limit_s)
        try:
            yield
        finally:
            fired = self.leave()
        if fired:
            raise StudentTimeout(name)

    def _watch(self) -> None:
        while True:
            time.sleep(self.poll_s)
            with self._lock:
                for tid, call in list(self._calls.items()):
                    if not call.running or call.fired:
                        continue
                    try:
                        cpu = time.clock_gettime(call.clock)
                    except OSError:  # the thread has ended
                        if self._calls.get(tid) is call:
                            del self._calls[tid]
                        continue
                    number = call.number
                    if call.seen != number:  # a call not timed yet: from now on
                        call.seen, call.seen_cpu = number, cpu
                        continue
                    if call.running and cpu - call.seen_cpu > call.limit:
                        call.firing = True
                        if call.running and call.number == number:  # looked at again after marking: see leave()
                            call.fired = True
                            self.fired += 1
                            _set_async_exc(tid, StudentTimeout)
                        call.firing = False


#: the process's watchdog (one thread for every engine and loader)
watchdog = Watchdog()
