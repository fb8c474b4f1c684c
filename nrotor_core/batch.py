"""Many flights at once: :func:`simulate_batch`, its threads and its set-up processes.

A flight is :func:`nrotor_core.simulation.prepare` (validation, trim, designs, packing: Python
holding the GIL) then :func:`nrotor_core.simulation.fly` (the kernel, releasing it).
:func:`simulate_batch` flies the kernels in threads, one per core, and prepares the flights in
these threads or, where set-ups bound the batches (:func:`setup_bound`), in child processes
(:class:`SetupProcesses`), with BLAS at one thread (:func:`one_blas_thread`); local sweeps
(:mod:`nrotor_core.sweeps`) use the same threads and processes for whole chunks of flights.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import os
import pickle
import queue
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import replace
from multiprocessing.connection import Connection

from threadpoolctl import ThreadpoolController

from .presets import load_preset
from .simulation import LIMITS, Flight, SimulationResult, fly, prepare
from .userpresets import SHIPPED_DIR
from .validation import check_number

__all__ = ["COSTS", "PROCESS_MIN_FLIGHTS", "Costs", "SetupProcesses", "batch_setup", "batch_workers",
           "close_setup_processes", "one_blas_thread", "serve_setups", "setup_bound", "setup_processes",
           "simulate_batch"]  # fmt: skip


def batch_workers() -> int:
    """Threads :func:`simulate_batch` and local sweeps fly on by default: the cores this
    process may run on (``os.sched_getaffinity``, else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


@contextmanager
def one_blas_thread():
    """BLAS (OpenBLAS, MKL) with one thread in the whole process while the block runs.

    Flights set up in several threads at once each design with one BLAS thread
    (:func:`nrotor_core.control.lqr.design_gains`), but that limit is process-wide: two
    overlapping limits would restore each other's setting in the wrong order. Inside this
    block every nested limit finds one thread already and leaves it so; on exit the setting
    the process had is back. (The designs are at most 4 x 4: BLAS threads cost more to wake
    than they save, and would spin on the cores the kernels fly on.)
    """
    with _blas_controller().limit(limits=1, user_api="blas"):
        yield


@functools.cache
def _blas_controller() -> ThreadpoolController:
    return ThreadpoolController()  # scans the loaded libraries once (a few ms)


def simulate_batch(presets, duration: float | None = None, *, workers: int | None = None,
                   processes: bool | None = None) -> list[SimulationResult]:  # fmt: skip
    """:func:`simulate` for many presets at once, spread over the cores.

    Each flight is :func:`simulate`'s own (:func:`prepare`, then :func:`fly`), so each result
    is exactly :func:`simulate`'s (scenario events, crashes, divergences and all), for its own
    duration (or ``duration``); presets may differ in anything, rotor count and ``dt``
    included.

    A flight's set-up (validation, trim, python-control's LQR design, packing) is Python
    holding the GIL; its kernel is Numba releasing it. The kernels fly in ``workers`` threads
    (default :func:`batch_workers`, the cores); the set-ups run in these threads, or in the
    set-up processes (:class:`SetupProcesses`, one per core) where those are used and ready.
    ``processes``: None (default) uses them where set-ups bound the batch: once the set-ups
    measured in this process take more CPU than the flights (:func:`setup_bound`; scenarios
    with rotor failures on a hexa- or octo-rotor, whose trims need a linear programme each),
    starting them in the background for a batch of :data:`PROCESS_MIN_FLIGHTS` or more and
    using them once they are running; where set-ups are cheaper than the kernels (the
    Crazyflie's 1-4 ms against 4 ms) threads alone are faster. True starts them and waits for
    them; False never uses them. Flights that need the same design share it
    (:data:`nrotor_core.packing.DESIGNS`, per process). BLAS runs with one thread meanwhile
    (:func:`one_blas_thread`).

    Returns
    -------
    list of SimulationResult
        In the order of ``presets``.

    Raises
    ------
    PresetError
        The first preset (in order) that :func:`simulate` refuses, after the other flights.
    """
    presets = list(presets)
    if not presets:
        return []
    if duration is not None:
        duration = check_number(duration, "duration", LIMITS["duration"])
    n = max(1, workers or batch_workers())
    pool = batch_setup(len(presets), n, processes)
    children = pool.ready if pool is not None else 0

    def set_up(preset):  # (flight, CPU seconds of its set-up)
        if pool is not None:
            return pool.call(prepare, preset, duration, timed=True)
        t0 = time.thread_time()
        return prepare(preset, duration), time.thread_time() - t0

    results, errors = [None] * len(presets), {}
    jobs, lock, stop = iter(range(len(presets))), threading.Lock(), threading.Event()

    def work():
        while not stop.is_set():
            with lock:
                i = next(jobs, None)
            if i is None:
                return
            try:
                flight, setup_s = set_up(presets[i])
                t0 = time.thread_time()
                results[i] = fly(flight, copy=False)
                COSTS.note(setup_s, time.thread_time() - t0)
            except Exception as err:  # noqa: BLE001 - raised below, in order, once every flight is done
                errors[i] = err

    threads = [threading.Thread(target=work, name=f"nrotor-batch-{k}", daemon=True)
               for k in range(min(len(presets), n + children))]  # fmt: skip
    with one_blas_thread():
        for t in threads:
            t.start()
        try:
            for t in threads:
                while t.is_alive():
                    t.join(0.1)
        except BaseException:  # Ctrl-C: the running flights finish, no new one starts
            stop.set()
            for t in threads:
                t.join()
            raise
    if errors:
        raise errors[min(errors)]
    return results


# ------------------------------------------------------------------ set-ups or kernels
class Costs:
    """Running means of the CPU a flight's set-up and its flying took in this process's batches
    (``time.thread_time`` in the thread or set-up process that did it, so GIL waits do not
    count), over about the last 20 flights."""

    WEIGHT = 0.05

    def __init__(self):
        self._lock = threading.Lock()
        self.setup: float | None = None
        self.fly: float | None = None

    def note(self, setup: float, fly_s: float) -> None:
        """One flight: the CPU seconds of its set-up (here or in a set-up process) and of its flying."""
        with self._lock:
            self.setup = setup if self.setup is None else self.setup + self.WEIGHT * (setup - self.setup)
            self.fly = fly_s if self.fly is None else self.fly + self.WEIGHT * (fly_s - self.fly)

    def clear(self) -> None:
        """Forget what was measured (benchmarks: a warm-up's tiny flights are not a batch's)."""
        with self._lock:
            self.setup = self.fly = None


#: the set-up and flying costs measured in this process (:func:`setup_bound`)
COSTS = Costs()


def setup_bound() -> bool:
    """Whether the set-ups of this process's batches took more CPU than their flights: then the
    set-up processes pay for themselves (a batch's threads set up one at a time, holding the
    GIL, while the kernels fly in parallel); else threads alone are faster. False until both
    were measured."""
    setup, fly_s = COSTS.setup, COSTS.fly
    return setup is not None and fly_s is not None and setup > fly_s


# ------------------------------------------------------------------ set-up processes
#: a set-up-bound batch of this many flights starts the set-up processes (in the background)
PROCESS_MIN_FLIGHTS = 8
_POOL = None
_POOL_LOCK = threading.Lock()
_CHILD_CODE = ("import sys; from nrotor_core.batch import serve_setups; "
               "serve_setups(int(sys.argv[1]), int(sys.argv[2]))")  # fmt: skip


class _Child:
    """One set-up process and its two pipes (jobs in, flights out)."""

    def __init__(self):
        r_job, w_job = os.pipe()
        r_out, w_out = os.pipe()
        path = os.pathsep.join(p for p in sys.path if p)  # this process's nrotor_core, installed or not
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1", OMP_NUM_THREADS="1",
                   PYTHONPATH=path, NROTOR_QUIET="1")  # fmt: skip
        try:
            self.proc = subprocess.Popen([sys.executable, "-c", _CHILD_CODE, str(r_job), str(w_out)],
                                         pass_fds=(r_job, w_out), env=env, stdin=subprocess.DEVNULL,
                                         stdout=subprocess.DEVNULL)  # fmt: skip
        finally:
            os.close(r_job)
            os.close(w_out)
        self.tx = Connection(w_job, readable=False)
        self.rx = Connection(r_out, writable=False)

    def close(self) -> None:
        for c in (self.tx, self.rx):
            with contextlib.suppress(OSError):
                c.close()
        try:
            self.proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            self.proc.kill()


class SetupProcesses:
    """Child interpreters that :func:`prepare` flights for :func:`simulate_batch`.

    A set-up holds the GIL, so threads cannot spread set-ups over the cores; these
    processes do, while this process flies the kernels (and a local sweep runs whole chunks of
    flights in them, :mod:`nrotor_core.sweeps`). Each is a fresh ``python -c`` interpreter
    started with :data:`sys.executable` (this process is never forked, so its threads and the
    libraries' thread pools cannot deadlock a child, and the user's script is never run
    again), with BLAS at one thread, talking over a pipe: a function and its arguments in
    (pickled; :meth:`prepare`: a preset and a duration), its result out (:class:`Flight`). A
    child is *ready* once it has imported nrotor_core and loaded the kernels (from the Numba
    cache), a few seconds; until then the work is done in this process. Work a child refuses
    is done again here (so the error raised is the genuine one); a child that dies is
    dropped. A child runs the code as installed: a function replaced in this process (a
    test's monkeypatch) is not replaced there (use ``processes=False``). The children end with
    this process (their pipes close) or :meth:`close`. ``NROTOR_SETUP_PROCESSES=0`` in the
    environment turns them off.
    """

    def __init__(self, n: int):
        self._idle: queue.Queue = queue.Queue()
        self._lock = threading.Lock()
        self._children = [_Child() for _ in range(n)]
        self._ready = 0
        self._starting = len(self._children)
        self._changed = threading.Condition(self._lock)
        for c in self._children:
            threading.Thread(target=self._wait_ready, args=(c,), name="nrotor-setup-start", daemon=True).start()

    @property
    def ready(self) -> int:
        """Children ready for work (busy or not)."""
        return self._ready

    def wait(self, timeout: float = 120.0) -> int:
        """Wait until no child is still starting (at most ``timeout`` s); returns :attr:`ready`."""
        with self._changed:
            self._changed.wait_for(lambda: self._starting == 0, timeout)
            return self._ready

    def _wait_ready(self, child: _Child) -> None:
        try:
            ok = child.rx.recv() == "ready"
        except (EOFError, OSError, TypeError):  # TypeError: closed (at exit) while this thread waited
            ok = False
        with self._changed:
            self._starting -= 1
            if ok:
                self._ready += 1
                self._idle.put(child)
            self._changed.notify_all()
        if not ok:
            child.close()

    def _drop(self, child: _Child) -> None:
        with self._changed:
            self._ready -= 1
            self._changed.notify_all()
        child.close()

    def call(self, function, *args, timed: bool = False):
        """``function(*args)`` in a child process (``function`` a module-level function of
        nrotor_core, pickled by name; the child imports its module); runs it here instead
        when no child is left, and when the child raised (so the error raised is the
        genuine one). ``timed``: ``(result, CPU seconds it took where it ran)``."""
        child = None
        while child is None and self._ready > 0:
            with contextlib.suppress(queue.Empty):
                child = self._idle.get(timeout=0.1)
        if child is not None:
            try:
                child.tx.send((function, args))
                kind, value, cpu = child.rx.recv()
            except (EOFError, OSError, pickle.PicklingError):
                self._drop(child)
            else:
                self._idle.put(child)
                if kind == "ok":
                    return (value, cpu) if timed else value
        t0 = time.thread_time()
        value = function(*args)
        return (value, time.thread_time() - t0) if timed else value

    def prepare(self, preset, duration: float | None = None) -> Flight:
        """:func:`prepare` in a child process (see :meth:`call`)."""
        return self.call(prepare, preset, duration)

    def close(self) -> None:
        """End the children (they finish their current set-up first)."""
        with self._changed:
            self._ready = 0
        for c in self._children:
            c.close()


def serve_setups(fd_in: int, fd_out: int) -> None:
    """The loop of a set-up process (:class:`SetupProcesses`): ``(function, args)`` in,
    ``("ok", function(*args), CPU seconds)`` or ``("error", text, 0.0)`` out, until its pipe closes."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; the pipe ends us
    rx, tx = Connection(fd_in, writable=False), Connection(fd_out, readable=False)
    with contextlib.suppress(Exception):  # load the kernels (set-up and flight) before saying ready
        cf = load_preset(SHIPPED_DIR / "crazyflie2.yaml")
        for kind in ("pid", "lqr"):
            fly(prepare(cf.replace(controller=replace(cf.controller, type=kind)), 0.01))
    try:
        tx.send("ready")
    except OSError:  # the parent went while the kernels loaded
        return
    while True:
        try:
            function, args = rx.recv()
        except (EOFError, OSError):
            return
        t0 = time.thread_time()
        try:
            value = function(*args)
            tx.send(("ok", value, time.thread_time() - t0))
        except Exception as err:  # noqa: BLE001 - the parent runs it again and raises the genuine error
            tx.send(("error", f"{type(err).__name__}: {err}", 0.0))


def setup_processes(n: int | None = None, *, wait: bool = False) -> SetupProcesses | None:
    """The set-up processes of this process (started with ``n`` children, default the cores,
    on the first call); None where they are turned off (``NROTOR_SETUP_PROCESSES=0``).
    ``wait``: until they are ready."""
    global _POOL
    if os.environ.get("NROTOR_SETUP_PROCESSES", "1") == "0" or not sys.executable:
        return None
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = SetupProcesses(n or batch_workers())
            atexit.register(close_setup_processes)
        pool = _POOL
    if wait:
        pool.wait()
    return pool


def batch_setup(n_flights: int, workers: int, processes: bool | None = None, *, whole_flights: bool = False):
    """The set-up processes to use for a batch of ``n_flights`` on ``workers`` threads: with
    ``processes`` None, those of :func:`setup_processes` once ready (started, in the
    background, for :data:`PROCESS_MIN_FLIGHTS` flights or more) where set-ups bound the
    batches (:func:`setup_bound`) or the children fly ``whole_flights`` (a local sweep's
    chunks: set-up, kernel and metrics, all in parallel); with True, those (started and waited
    for); else None (set up in this process)."""
    if processes is False or workers < 2 or n_flights < 2:
        return None
    if processes is None and not (whole_flights or setup_bound()):
        return None
    pool = _POOL
    if processes or n_flights >= PROCESS_MIN_FLIGHTS or pool is not None:
        pool = setup_processes(workers, wait=bool(processes))
    if pool is None or pool.ready == 0:
        return None  # still starting: this batch sets up here
    return pool


def close_setup_processes() -> None:
    """End the set-up processes (a later batch starts new ones)."""
    global _POOL
    with _POOL_LOCK:
        pool, _POOL = _POOL, None
    if pool is not None:
        pool.close()
