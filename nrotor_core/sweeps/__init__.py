"""Parameter sweeps and robustness maps (issue 15): many flights of one preset, one row each.

::

    import nrotor_core as nc
    from nrotor_core.sweeps import sweep

    preset = nc.load_preset("presets/crazyflie2.yaml")
    table = sweep(preset, vary={"vehicle.mass": [0.026, 0.030, 0.034],
                                "controller.pid.position.x.kp": [5.0, 10.0, 20.0]}, test="step-x")
    table.to_parquet("sweep.parquet")      # or .to_csv; table["overshoot_percent"], table.rows()

* :mod:`.plan` - field paths, values, tests, and each flight's preset (:func:`plan_sweep`
  checks it all before any flight);
* :mod:`.metrics` - what a row reports about its flight;
* :mod:`.chunks` - one chunk of flights, the same on a thread and on a cluster worker;
* :mod:`.cluster` - the chunks on a Dask distributed cluster;
* :mod:`.run` - :func:`sweep` itself, progress and cancellation;
* :mod:`.table` - :class:`SweepTable`, CSV and Parquet.
"""

from __future__ import annotations

from .chunks import ChunkResult, fly_point, run_chunk
from .metrics import METRICS, TEXT_COLUMNS, flight_metrics
from .plan import (
    FAIL_ROTOR,
    MAX_FLIGHTS,
    TESTS,
    SweepError,
    SweepPlan,
    Uniform,
    apply_test,
    field_change,
    parse_path,
    plan_sweep,
)
from .run import SweepInterrupted, sweep
from .table import SweepTable

__all__ = ["FAIL_ROTOR", "MAX_FLIGHTS", "METRICS", "TESTS", "TEXT_COLUMNS", "ChunkResult", "SweepError",
           "SweepInterrupted", "SweepPlan", "SweepTable", "Uniform", "apply_test", "field_change", "flight_metrics",
           "fly_point", "parse_path", "plan_sweep", "run_chunk", "sweep"]  # fmt: skip
