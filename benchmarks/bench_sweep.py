"""Benchmark of batches and sweeps (issue 15): batch against one by one, LQR design, sweep throughput.

Run from the repository root::

    python3 benchmarks/bench_sweep.py           # 10,000 ten-second flights per runner (several minutes)
    python3 benchmarks/bench_sweep.py --quick   # 400 flights per runner, fewer repeats (about a minute)

Prints, in one run:

1. ``nc.simulate_batch`` of 32 varied flights against ``nc.simulate`` one after the other
   (the batch section of ``bench_closed_loop.py``: whole call, set-up parts, and the flying
   alone), target >= 1.8x on 2 cores;
2. the LQR design of the Crazyflie (7 channel designs with python-control) with BLAS
   limited to one thread (``design_gains``, what every flight uses) and with BLAS as the
   process has it, repeats interleaved; and the real-time engine's ``submit`` of an LQR
   weight change (validation, packing, the design), target: the design under 20 ms;
3. sweep throughput (flights per second) of the same sweep of ten-second flights on local
   threads (``nrotor_core.sweeps.sweep``, the default) and on a Dask ``LocalCluster`` of
   one worker process per core, target: Dask within 15 % of local; both tables must be
   identical (else ABORT, exit status 1);
4. the Dask overhead per chunk (tiny flights, one per chunk, against 50 per chunk) and the
   scaling model the numbers imply for clusters of 8 and 64 workers: an estimate, not a
   measurement.

Nothing is pinned; on the shared 2-core development box figures move by 10-30 % between
runs (more when other work runs: run it twice). Exit status 0 whether targets are met or not.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PRESET = ROOT / "presets" / "crazyflie2.yaml"
DASK_TARGET = 1.15  # local flights/s over Dask flights/s, same cores
SUBMIT_TARGET_MS = 20.0


def sweep_vary(quick: bool) -> dict:
    """The sweep: mass x PID kp x controller type x LQR R (10,000 flights; --quick 400)."""
    import numpy as np

    masses, gains, weights = (10, 4, 5) if quick else (25, 20, 10)
    return {
        "vehicle.mass": [float(m) for m in np.linspace(0.028, 0.036, masses)],
        "controller.pid.position.x.kp": [float(k) for k in np.geomspace(4.0, 30.0, gains)],
        "controller.type": ["pid", "lqr"],
        "controller.lqr.x.R": [float(r) for r in np.geomspace(0.3, 3.0, weights)],
    }


def bench_design(nc, reps):
    import threadpoolctl

    from nrotor_core import packing
    from nrotor_core.control import lqr as lqr_mod
    from nrotor_core.engine import Engine
    from nrotor_core.preset import controller_vehicle

    base = nc.load_preset(str(PRESET))
    preset = base.replace(controller=dataclasses.replace(base.controller, type="lqr", outer_rate_hz=100.0,
                                                          inner_rate_hz=500.0))  # fmt: skip
    vc = controller_vehicle(preset.vehicle, preset.controller)
    cfg, h_out, h_in = preset.controller.lqr, 0.01, 0.002
    blas = [(i["internal_api"], i["num_threads"]) for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
    print(f"== LQR design: 7 channels of {preset.name} (python-control dlqr), BLAS {blas} ==")
    times = {"limited": [], "unlimited": []}
    for _ in range(reps):  # each design from scratch: no channel row kept from an earlier one
        lqr_mod.CHANNEL_GAINS.clear()
        t = time.perf_counter()
        a = lqr_mod.design_gains(cfg, vc, h_out, h_in)
        times["limited"].append(time.perf_counter() - t)
        lqr_mod.CHANNEL_GAINS.clear()
        t = time.perf_counter()
        b = lqr_mod._design_gains(cfg, vc, h_out, h_in)  # BLAS as the process has it
        times["unlimited"].append(time.perf_counter() - t)
    same = bool((a == b).all())
    for key, label in (("limited", "design_gains, one BLAS thread"), ("unlimited", "the same, BLAS threads as set")):
        v = times[key]
        print(f"{label:<36} best {min(v) * 1e3:7.2f} ms   median {statistics.median(v) * 1e3:7.2f} ms   ({reps} reps)")
    ratio = statistics.median(times["unlimited"]) / statistics.median(times["limited"])
    print(f"thread limit: {ratio:.1f}x faster (median); same gains: {same}")

    # the engine's submit of an LQR weight change: a new weight each time, so each designs
    with Engine(preset) as eng:
        eng.start(paused=True)
        total, design = [], []
        wrapped = packing.shared_controller_arrays

        def timed(*args):
            t0 = time.perf_counter()
            try:
                return wrapped(*args)
            finally:
                design.append(time.perf_counter() - t0)

        packing.shared_controller_arrays = timed
        try:
            for i in range(reps):
                t = time.perf_counter()
                eng.submit({"controller": {"lqr": {"x": {"R": 1.0 + 0.01 * (i + 1)}}}})
                total.append(time.perf_counter() - t)
        finally:
            packing.shared_controller_arrays = wrapped
    d, s = statistics.median(design), statistics.median(total)
    print(f"Engine.submit of an LQR weight change: median {s * 1e3:.2f} ms (best {min(total) * 1e3:.2f} ms), "
          f"of which the design (allocation, trim, gains) {d * 1e3:.2f} ms (best {min(design) * 1e3:.2f} ms)   "
          f"target: design < {SUBMIT_TARGET_MS:g} ms   {'PASS' if d * 1e3 < SUBMIT_TARGET_MS else 'MISS'}")  # fmt: skip
    print()


def same_tables(a, b) -> bool:
    if a.names != b.names or len(a) != len(b):
        return False
    for name in a.names:
        for x, y in zip(a.columns[name], b.columns[name], strict=True):
            nan = isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y)
            if not (nan or (type(x) is type(y) and x == y)):
                return False
    return True


def bench_sweeps(nc, quick, reps):
    import numpy as np

    from nrotor_core import batch
    from nrotor_core.sweeps import sweep
    from nrotor_core.sweeps.cluster import connect

    preset = nc.load_preset(str(PRESET))
    vary = sweep_vary(quick)
    n = math.prod(len(v) for v in vary.values())
    workers = batch.batch_workers()
    print(f"== sweep throughput: {n:,} ten-second flights (step-x test, {' x '.join(str(len(v)) for v in vary.values())}"
          f": {', '.join(vary)}), {workers} cores ==")  # fmt: skip
    batch.setup_processes(wait=True)
    small = {"vehicle.mass": [0.03, 0.031, 0.032, 0.033], "controller.type": ["pid", "lqr"]}
    sweep(preset, small, test="step-x", duration=1.0)  # warm: kernels loaded, set-up processes ready
    with connect(f"local:{workers}") as client:  # the cluster `--dask local:N` starts
        t = time.perf_counter()
        sweep(preset, small, test="step-x", duration=1.0, client=client)  # each worker imports and loads the kernels
        print(
            f"Dask LocalCluster: {workers} workers x 1 thread; first sweep (imports, kernels) {time.perf_counter() - t:.1f} s"
        )
        runs = {"local": [], "dask": []}
        tables = {}
        for _ in range(reps):  # interleaved
            for key in runs:
                t = time.perf_counter()
                tables[key] = sweep(preset, vary, test="step-x", duration=10.0,
                                    client=client if key == "dask" else None)  # fmt: skip
                runs[key].append(time.perf_counter() - t)
        if not same_tables(tables["local"], tables["dask"]):
            print("ABORT: the Dask table differs from the local one")
            return None
        info = tables["dask"].info
        # overhead per chunk: tiny flights, one per chunk against fifty per chunk
        tiny = {"vehicle.mass": [float(m) for m in np.linspace(0.028, 0.036, 200)]}
        over = {}
        for chunk in (1, 50, 1, 50):
            t = time.perf_counter()
            sweep(preset, tiny, test="hover", duration=0.2, client=client, chunk=chunk, metrics=["stable"])
            over.setdefault(chunk, []).append(time.perf_counter() - t)
    lw, dw = min(runs["local"]), min(runs["dask"])
    print(f"{'runner':<44}{'reps':>5}{'best':>10}{'median':>10}{'flights/s':>12}")
    for key, label in (("local", f"local threads ({workers}) + set-up processes"),
                       ("dask", f"Dask LocalCluster ({workers} workers), chunk {math.ceil(n / info['chunks'])}")):  # fmt: skip
        v = runs[key]
        print(f"{label:<44}{len(v):>5}{min(v):>9.1f}s{statistics.median(v):>9.1f}s{n / min(v):>12.1f}")
    ratio = dw / lw
    print(f"Dask / local time: {ratio:.2f} (best)   target <= {DASK_TARGET:.2f}   {'PASS' if ratio <= DASK_TARGET else 'MISS'}"
          f"   tables identical: True")  # fmt: skip
    o = max(0.0, (min(over[1]) - min(over[50])) / (200 - 4))  # per chunk, spread over the workers
    per_chunk = o * workers  # seconds of a worker (and of the scheduler) per chunk
    flight = dw * workers / n  # worker-seconds per ten-second flight, on the cluster
    print(f"Dask overhead per chunk: {per_chunk * 1e3:.1f} ms (200 tiny flights: {min(over[1]):.2f} s one per chunk, "
          f"{min(over[50]):.2f} s fifty per chunk); a ten-second flight: {flight * 1e3:.1f} ms of a worker")  # fmt: skip
    print()
    return flight, per_chunk


def scaling_model(flight, per_chunk):
    print("== scaling model (an ESTIMATE from the numbers above, not a measurement) ==")
    print("T(W) = N t_flight / W + (N / c) t_chunk / W, and at least (N / c) t_chunk on the one scheduler;")
    print(f"t_flight = {flight * 1e3:.1f} ms (ten-second flight, one worker), t_chunk = {per_chunk * 1e3:.1f} ms, "
          "c = the default chunk (about 4 chunks per worker, at most 250 flights)")  # fmt: skip
    print(f"{'workers':>8}{'flights':>12}{'chunk':>8}{'tasks/worker':>14}{'T estimate':>13}{'efficiency':>12}")
    for W in (8, 64):
        for N in (10_000, 1_000_000):
            c = max(1, min(250, math.ceil(N / (W * 4))))
            tasks = math.ceil(N / c)
            work = N * flight / W
            T = max(work + tasks * per_chunk / W, tasks * per_chunk)
            print(f"{W:>8}{N:>12,}{c:>8}{tasks / W:>14.1f}{T:>12.1f}s{work / T:>11.0%}")
    print("(a real cluster adds network latency per task and the first chunk's import and kernel load on each")
    print(" worker, about a few seconds once; workers of another machine compile the kernels once, 20-40 s each)")
    print()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="400 flights per runner, fewer repeats")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(HERE))
    import bench_closed_loop as bcl
    import numba
    import numpy as np

    import nrotor_core as nc
    from nrotor_core import simulation as sim

    print("nrotor_core sweep benchmark" + (" (--quick)" if args.quick else ""))
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
        f"{os.cpu_count()} logical CPUs ({platform.processor() or platform.machine()}); nothing pinned, cores shared"
    )
    print()
    bcl.bench_batch(np, nc, sim, 3 if args.quick else 5)
    bench_design(nc, 10 if args.quick else 30)
    measured = bench_sweeps(nc, args.quick, 1 if not args.quick else 2)
    if measured is None:
        return 1
    scaling_model(*measured)
    return 0


if __name__ == "__main__":
    sys.exit(main())
