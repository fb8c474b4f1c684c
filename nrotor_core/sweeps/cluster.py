"""Flying a sweep's chunks on a Dask distributed cluster (``client=`` of :func:`~nrotor_core.sweeps.sweep`).

``client`` is a ``dask.distributed.Client``, a scheduler address (``"tcp://host:8786"``)
or ``"local:N"``: a ``LocalCluster`` of N worker processes with one thread each, started
for the sweep and closed after it, without Dask's sampling profiler in the workers (it takes
each worker's GIL every 10 ms to read the stacks: about a tenth of a sweep's time on the
2-core development box, for a profile no one reads). Dask is optional (``pip install 'nrotor-lab[sweep]'``);
it is imported only here, when a cluster is asked for.

Each chunk is a task (:func:`nrotor_core.sweeps.chunks.run_chunk`) carrying the plan
(without the sample's points) and its own flights' values; about 4 chunks per worker thread
by default (at most 250 flights each: a task costs the client and the scheduler a few ms),
at most 4 per thread queued at a time, the next submitted as each finishes. A worker process imports
nrotor_core and loads the Numba kernels (from its cache, or compiling them) on its first
chunk and keeps them for the next ones. When a worker dies mid-chunk the scheduler runs
that chunk again on another worker (after ``distributed.scheduler.allowed-failures``
losses of the same chunk it gives up: a :class:`~nrotor_core.sweeps.plan.SweepError`);
the flights are deterministic, so the rows are the same as a local run's.
"""

from __future__ import annotations

import contextlib
import logging
import math
import re
import uuid
from dataclasses import replace

from .chunks import run_chunk
from .plan import SweepError, SweepPlan

__all__ = ["connect", "run_on_cluster"]

_LOCAL = re.compile(r"local:(\d+)")


def _distributed():
    try:
        import distributed
    except ImportError:
        raise SweepError("a Dask cluster needs dask.distributed: python3 -m pip install 'dask[distributed]' "
                         "(or pip install 'nrotor-lab[sweep]')") from None  # fmt: skip
    return distributed


@contextlib.contextmanager
def connect(spec):
    """A ``Client`` for ``spec`` (a client, ``"local:N"`` or a scheduler address); one this
    function made (and its LocalCluster) is closed on exit."""
    if not isinstance(spec, str):
        yield spec
        return
    d = _distributed()
    local = _LOCAL.fullmatch(spec)
    if local:
        n = int(local.group(1))
        if not 1 <= n <= 1024:
            raise SweepError(f"local:N needs 1 to 1024 workers, got {n}")
        import dask

        with dask.config.set({"distributed.worker.profile.enabled": False}):  # the workers take it at their start
            cluster = d.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                     silence_logs=logging.ERROR)  # fmt: skip
        with cluster, d.Client(cluster) as client:
            yield client
        return
    try:
        client = d.Client(spec)  # waits distributed.comm.timeouts.connect (Dask's configuration) at most
    except (OSError, TimeoutError, ValueError) as err:
        raise SweepError(f"cannot reach the Dask scheduler at {spec!r}: {err}") from None
    with client:
        yield client


def run_on_cluster(plan: SweepPlan, spec, chunk, progress, cancelled):
    """``(results, complete, interrupted, info)`` of the plan's flights on a Dask cluster."""
    d = _distributed()
    with connect(spec) as client:
        threads = max(1, sum(client.nthreads().values()))
        n = plan.n_flights
        size = chunk or max(1, min(250, math.ceil(n / (threads * 4))))
        light = replace(plan, sampled=()) if plan.sampled is not None else plan  # each chunk carries its points
        starts = iter(range(0, n, size))
        token = uuid.uuid4().hex[:12]
        pending, results = set(), []
        done = 0
        stopped = interrupted = False

        def submit_next(done_iter) -> None:
            s = next(starts, None)
            if s is not None:
                points = plan.points(s, min(s + size, n))
                f = client.submit(run_chunk, light, s, points, key=f"nrotor-sweep-{token}-{s}", pure=False)
                pending.add(f)
                done_iter.add(f)

        def collect(futures) -> int:
            count = 0
            for f in futures:
                pending.discard(f)
                try:
                    r = f.result()
                except d.KilledWorker as err:
                    raise SweepError(f"the cluster lost a worker each time it flew the chunk of flights "
                                     f"{f.key.rsplit('-', 1)[-1]}... ({err}); the flights done so far are lost "
                                     "with this error") from None  # fmt: skip
                results.append(r)
                count += len(r.rows)
            return count

        done_iter = d.as_completed()  # woken by each finished chunk (a Ctrl-C interrupts its wait)
        try:
            for _ in range(4 * threads + 4):  # enough queued that no worker waits for the next chunk
                submit_next(done_iter)
            for f in done_iter:
                done += collect([f])
                if progress is not None:
                    progress(done, n)
                if cancelled():
                    stopped = True
                    client.cancel(list(pending))
                    pending.clear()
                    break
                submit_next(done_iter)
        except KeyboardInterrupt:
            interrupted = stopped = True
            client.cancel(list(pending))
        info = {"runner": "dask", "workers": len(client.nthreads()), "threads": threads,
                "scheduler": client.scheduler.address}  # fmt: skip
    complete = not stopped and sum(len(r.rows) for r in results) == n
    return results, complete, interrupted, info
