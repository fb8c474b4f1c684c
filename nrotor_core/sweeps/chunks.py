"""One chunk of a sweep's flights, flown the same on a local thread and on a Dask worker.

Each flight's preset is built from its values (:meth:`~nrotor_core.sweeps.plan.SweepPlan.flight`),
flown as :func:`nrotor_core.simulation.simulate` flies it (:func:`~nrotor_core.simulation.prepare`,
then :func:`~nrotor_core.simulation.fly`) and reduced to its metrics (:func:`nrotor_core.sweeps.metrics.flight_metrics`): a row is that single flight's,
bit for bit, wherever it ran.
"""

from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass

import numpy as np

from ..errors import PresetError
from ..simulation import fly, prepare
from .metrics import flight_metrics
from .plan import SweepPlan

__all__ = ["ChunkResult", "fly_point", "run_chunk"]

#: chunks this process has flown (its first one loads the Numba kernels, compiled or from the cache)
_chunks_run = 0
_count_lock = threading.Lock()


@dataclass(frozen=True)
class ChunkResult:
    """What a chunk returns: its first flight's index, one row per flight done (the plan's
    metrics, then ``crash`` and ``error``), the id of the process that flew it, and whether
    it was that process's first chunk."""

    start: int
    rows: list
    process: int
    first: bool


def fly_point(plan: SweepPlan, point) -> tuple:
    """The row of one flight: the plan's metrics, then ``crash`` and ``error``."""
    try:
        flown = plan.flight(point)
    except PresetError as err:  # a combination the validation refuses: a row that says why
        return tuple(False if m == "stable" else math.nan for m in plan.metrics) + ("", str(err))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        m = flight_metrics(fly(prepare(flown), copy=False), flown, plan.test)
    return tuple(m[name] for name in plan.metrics) + (m["crash"], "")


def run_chunk(plan: SweepPlan, start: int, points, stop=None) -> ChunkResult:
    """Fly ``points`` (the values of flights ``start, start + 1, ...``); ``stop()`` True ends
    the chunk before its next flight."""
    global _chunks_run
    with _count_lock:
        first = _chunks_run == 0
        _chunks_run += 1
    rows = []
    for point in points:
        if stop is not None and stop():
            break
        rows.append(fly_point(plan, point))
    return ChunkResult(start, rows, os.getpid(), first)
