"""Flying a sweep: :func:`sweep` on local threads or a Dask cluster.

A sweep is cut into **chunks** of consecutive flights, each flown by
:func:`nrotor_core.sweeps.chunks.run_chunk` wherever it runs, so every row is the single
flight's, bit for bit, on any runner.

* **Locally** (the default, ``client=None``): one thread per core
  (:func:`nrotor_core.batch.batch_workers`) hands each chunk to one of the set-up
  processes of :func:`nrotor_core.batch.simulate_batch` (fresh interpreters, one per
  core, started in the background for a sweep of 8 flights or more) once they are ready,
  and flies it itself until then (``processes=False``: always). A flight's validation,
  trim and LQR design hold the GIL: in threads of one process only its kernel (which
  releases the GIL) runs in parallel; in the child processes everything does, and the
  calling process (a dashboard's engine thread) keeps its GIL free. Flights that need the
  same design share it (:data:`nrotor_core.packing.DESIGNS`, per process).
* **A Dask cluster** (``client=``, :mod:`nrotor_core.sweeps.cluster`): the chunks are
  tasks. Each worker process loads the Numba kernels on its first chunk and keeps them; a
  worker lost mid-sweep loses no flight (the scheduler runs its chunk again elsewhere).

**Progress and cancellation** (for a dashboard's background thread, or the CLI):
``progress(done, total)`` is called in the thread that called :func:`sweep`, after each
chunk; ``cancel`` (a :class:`threading.Event`, or a callable returning True) is polled
every 0.1 s: once set, no new flight starts, the running ones finish, and :func:`sweep`
returns the table of the flights done (``complete`` False). A ``KeyboardInterrupt``
(Ctrl-C) does the same and raises :class:`SweepInterrupted`, which carries that table.
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import replace

from ..batch import batch_setup, batch_workers, one_blas_thread
from ..errors import PresetError
from .chunks import run_chunk
from .cluster import run_on_cluster
from .metrics import TEXT_COLUMNS
from .plan import MAX_FLIGHTS, SweepPlan, plan_sweep
from .table import SweepTable

__all__ = ["SweepInterrupted", "build_table", "sweep"]

POLL_S = 0.1


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`sweep`: ``table`` holds the flights that finished."""

    def __init__(self, table: SweepTable):
        super().__init__(f"sweep interrupted after {len(table)} of {table.planned} flights")
        self.table = table


def build_table(plan: SweepPlan, results, complete: bool, info: dict) -> SweepTable:
    """The table of the chunk results (any order) of ``plan``."""
    names = ("flight", *plan.keys, *plan.metrics, *TEXT_COLUMNS)
    columns = {name: [] for name in names}
    for r in sorted(results, key=lambda r: r.start):
        for j, row in enumerate(r.rows):
            i = r.start + j
            columns["flight"].append(i)
            for key, value in zip(plan.keys, plan.point(i), strict=True):
                columns[key].append(value)
            for name, value in zip(names[1 + len(plan.keys) :], row, strict=True):
                columns[name].append(value)
    n = len(columns["flight"])
    info = dict(info, chunks=len(results), processes=sorted({r.process for r in results}),
                kernel_loads=sum(r.first for r in results))  # fmt: skip
    seconds = info.get("seconds")
    if seconds:
        info["flights_per_second"] = n / seconds
    return SweepTable(columns, plan.keys, plan.metrics, plan.test, plan.n_flights, complete and n == plan.n_flights,
                      info)  # fmt: skip


def _poll(cancel):
    if cancel is None:
        return lambda: False
    if hasattr(cancel, "is_set"):
        return cancel.is_set
    if callable(cancel):
        return cancel
    raise PresetError(f"must be a threading.Event or a callable, got {type(cancel).__name__}", "cancel")


def _run_local(plan: SweepPlan, workers, chunk, progress, cancelled, processes=None):
    """``(results, complete, interrupted)`` of the plan's flights on local threads."""
    n = plan.n_flights
    size = chunk or max(1, min(16, n // (workers * 8)))
    children = batch_setup(n, workers, processes, whole_flights=True)
    light = replace(plan, sampled=()) if plan.sampled is not None else plan  # a chunk carries its own points
    starts = iter(range(0, n, size))
    stop = threading.Event()
    results, pending = [], set()
    done = 0
    interrupted = False

    def submit_next(pool) -> None:
        s = next(starts, None)
        if s is not None:
            points = plan.points(s, min(s + size, n))
            if children is not None:  # a whole chunk in a child process
                pending.add(pool.submit(children.call, run_chunk, light, s, points))
            else:
                pending.add(pool.submit(run_chunk, plan, s, points, stop.is_set))

    def collect(futures) -> int:
        count = 0
        for f in futures:
            pending.discard(f)
            r = f.result()  # a bug in a flight: raised here, after the others stopped (below)
            results.append(r)
            count += len(r.rows)
        return count

    threads = max(workers, children.ready) if children is not None else workers
    with one_blas_thread(), ThreadPoolExecutor(threads, thread_name_prefix="nrotor-sweep") as pool:
        try:
            for _ in range(2 * threads):
                submit_next(pool)
            while pending:
                finished, _ = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
                done += collect(finished)
                if cancelled():
                    stop.set()
                if not stop.is_set():
                    for _ in finished:
                        submit_next(pool)
                if finished and progress is not None:
                    progress(done, n)
        except KeyboardInterrupt:
            interrupted = True
            stop.set()
            wait(pending)  # each chunk stops before its next flight
            collect(list(pending))
        except BaseException:
            stop.set()
            raise
    complete = not stop.is_set() and sum(len(r.rows) for r in results) == n
    return results, complete, interrupted, 0 if children is None else children.ready


def sweep(preset, vary: dict, *, test: str = "step-x", metrics=None, sample: int | None = None, seed: int = 0,
          duration: float | None = None, client=None, progress=None, cancel=None, workers: int | None = None,
          chunk: int | None = None, processes: bool | None = None,
          max_flights: int | None = MAX_FLIGHTS) -> SweepTable:  # fmt: skip
    """Fly ``preset`` over a grid or a random sample of field values and tabulate each flight.

    Parameters
    ----------
    preset : Preset
        The base configuration.
    vary : dict
        Field path (preset format: ``"vehicle.mass"``, ``"controller.pid.position.x.kp"``,
        ``"vehicle.rotors[2].efficiency"``, ``"estimation.seed"``; or ``"fail_rotor"`` with
        rotor numbers from 1 or None, a failure the controller does not know) -> list of
        values, or :class:`~nrotor_core.sweeps.plan.Uniform` ``(low, high)`` with ``sample``.
        See :mod:`nrotor_core.sweeps.plan`.
    test : str
        ``"step-x"``, ``"step-y"``, ``"step-z"``, ``"step-yaw"`` (standard step), ``"hover"``,
        ``"preset"`` (its own reference) or ``"scenario"`` (its reference and events).
    metrics : sequence of str, optional
        Metric columns (default: all of :data:`~nrotor_core.sweeps.metrics.METRICS`).
    sample : int, optional
        Fly ``sample`` flights drawn at random (uniformly from each key's values or range)
        instead of the full grid.
    seed : int
        Seed of the sample (the same seed draws the same flights).
    duration : float, optional
        Seconds flown (default: the test's; step tests hold the step ``duration - 0.1`` s).
    client : dask.distributed.Client or str, optional
        Fly on a Dask cluster: a client, a scheduler address (``"tcp://host:8786"``) or
        ``"local:N"`` (a LocalCluster of N worker processes, closed afterwards). None: local
        threads.
    progress : callable, optional
        ``progress(done, total)`` after each chunk, in the calling thread.
    cancel : threading.Event or callable, optional
        Set (or returning True): stop after the running flights; returns the partial table.
    workers : int, optional
        Local threads (default: the cores).
    processes : bool, optional
        Local runs: fly whole chunks in the set-up processes of
        :func:`nrotor_core.batch.simulate_batch` (one per core, fresh interpreters)
        once they are ready. None (default): when ready, starting them in the background for
        8 flights or more; True: start them and wait; False: threads in this process only.
    chunk : int, optional
        Flights per chunk (default: about 8 chunks per thread, at most 16
        locally; about 4 per worker thread, at most 250, on a cluster).
    max_flights : int or None
        A larger grid is refused (None: no limit; a sample is never refused).

    Returns
    -------
    SweepTable
        One row per flight (:mod:`nrotor_core.sweeps.table`), in grid or sample order;
        every row equals :func:`nrotor_core.simulate` of that flight's preset.

    Raises
    ------
    PresetError
        Before any flight: a bad field path, a value the validation refuses, an empty list of
        values, an unknown test or metric.
    SweepError
        A grid over ``max_flights``; no Dask installed; a scheduler that cannot be reached.
    SweepInterrupted
        Ctrl-C: its ``table`` has the flights that finished.
    """
    plan = plan_sweep(preset, vary, test=test, metrics=metrics, sample=sample, seed=seed, duration=duration,
                      max_flights=max_flights)  # fmt: skip
    cancelled = _poll(cancel)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise PresetError(f"must be a whole number of threads (1 or more), got {workers!r}", "workers")
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise PresetError(f"must be a whole number of flights (1 or more), got {chunk!r}", "chunk")
    t0 = time.perf_counter()
    if progress is not None:
        progress(0, plan.n_flights)
    if client is None:
        n = workers or batch_workers()
        results, complete, interrupted, children = _run_local(plan, n, chunk, progress, cancelled, processes)
        info = {"runner": "processes" if children else "threads", "workers": children or n}
    else:
        results, complete, interrupted, info = run_on_cluster(plan, client, chunk, progress, cancelled)
    info["seconds"] = time.perf_counter() - t0
    table = build_table(plan, results, complete, info)
    if interrupted:
        raise SweepInterrupted(table)
    return table
