"""Benchmark of the closed loop: Numba kernel against plain NumPy, whole flights, the parallel batch.

Run from the repository root::

    python3 benchmarks/bench_closed_loop.py           # full run (about a minute)
    python3 benchmarks/bench_closed_loop.py --quick   # shorter run, noisier figures

The configuration throughout is the Crazyflie preset (``presets/crazyflie2.yaml``)
with the plant and the inner loop at 1 kHz (``dt = 0.001``, ``inner_rate_hz =
1000``, one controller update per plant step) and the outer loop at 100 Hz, for
the PID and the LQR controller. Prints, in this order:

1. the agreement check: ``benchmarks/numpy_closed_loop.py`` against
   ``nrotor_core.kernels.closed_loop.closed_loop`` over 2000 steps (in two
   chunks) on a few flights of the preset (its step reference, large steps in
   all channels, a landing that rests on the ground, an upset recovery with a
   damaged rotor, a fall that crashes); the run aborts (exit status 1) if any
   recorded array or final state differs by more than ``AGREE_TOL``, or rows
   or crash status differ;
2. closed-loop throughput (steps per second: reference, controller,
   allocation, RK4 plant, ground rule and one recorded row per step) of the
   Numba kernel and of the NumPy implementation, measured in the same
   process, their ratio, and PASS/MISS against the targets (on one core);
3. the wall time of a whole 10 s flight through ``nc.simulate``;
4. the batch: ``nc.simulate_batch`` on ``BATCH`` variants of the preset (set-ups in
   the set-up processes, kernels in one thread per core; and with threads only), total
   closed-loop steps per second, and the speed-up over running the same variants one by
   one with ``nc.simulate``, each split into setup, kernel and result parts, and the
   flying alone (prepared flights, threads against one after the other).

The exit status is 0 whether the targets are met or not. Nothing is pinned to
a core; on a small shared machine (2 cores) expect the figures to move by
10-30 % from run to run, which is why best and median of several repeats are
reported.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import statistics
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PRESET = ROOT / "presets" / "crazyflie2.yaml"

TARGET_RATIO = 1_000.0  # Numba closed-loop steps/s over NumPy closed-loop steps/s
TARGET_STEPS_PER_S = 1_000_000.0  # Numba, one core
AGREE_TOL = 1e-9  # max |numba - numpy| / max(1, max |numba|), per recorded array and final state
AGREE_STEPS = 2000
AGREE_CHUNKS = (700, 1300)  # the second chunk starts at global step 700 (not a multiple of n_outer)
INNER_HZ = 1000.0
CHUNK = 100_000  # Numba timing: steps per kernel call, one reused record buffer of this many rows
BATCH = 32
FLIGHT_S = 10.0
CONTROLLERS = ("pid", "lqr")


def configure(preset, kind):
    """The benchmark's configuration of ``preset``: controller ``kind``, inner loop at 1 kHz."""
    return preset.replace(controller=dataclasses.replace(preset.controller, type=kind, inner_rate_hz=INNER_HZ))


ESTIMATION_PRESET = ROOT / "presets" / "crazyflie2_estimation.yaml"


def kernel_args(su):
    """The kernel arguments after ``dt`` and before ``record_every`` of a :class:`LoopSetup`."""
    return su.kernel_args()


def numpy_loop(ncl_loop):
    """The NumPy loop (ideal estimation only) behind the kernel's signature: it takes no ``emem``
    nor ``est`` and records no estimate, which for ideal estimation is the true state, nor the
    body rates and attitude reference (compared only for the kernel's own rows)."""

    def loop(x, motor, cmd, mem, emem, k0, n, dt, *rest):
        args, record_every, recs, rec_est, status = rest[:16], rest[17], rest[18:24], rest[24], rest[-1]
        if rest[16][0] != 0.0:
            raise ValueError("the NumPy closed loop has ideal estimation only")
        rows = ncl_loop(x, motor, cmd, mem, k0, n, dt, *args, record_every, *recs, status)
        rec_est[:rows] = recs[1][:rows]
        return rows

    return loop


def run_chunks(np, sim, loop, su, chunks, record_every=1):
    """Run ``loop`` (kernel or NumPy) over consecutive chunks from the setup's initial state."""
    n = su.motor0.size
    rec = sim._allocate_records(sum(chunks) // record_every + 2, n)
    x, motor, cmd, mem, emem = su.initial()
    status = np.zeros(3)
    k = rows = 0
    args = kernel_args(su)
    for m in chunks:
        rows += loop(x, motor, cmd, mem, emem, k, m, su.dt, *args, record_every, *(a[rows:] for a in rec), status)
        k += m
        if status[0] != 0:
            break
    # the rows the NumPy loop records too, and the controller's memory (not the loop's own slots)
    return {"rows": rows, "status": status, "rec": [a[:rows] for a in rec[:7]],
            "final": [x, motor, cmd, mem[: su.mem0.size]]}  # fmt: skip


def agreement_cases(nc, Reference, Signal, preset):
    def step(a, b, t):
        return Signal("step", {"initial": a, "final": b, "time": t})

    sim = preset.simulation
    return [
        ("preset reference (x step at 1 s)", preset),
        ("steps x 2, y -1, z +1 m, yaw 3 rad at 0.2 s",
         preset.replace(reference=Reference(x=step(0, 2, 0.2), y=step(0, -1, 0.2), z=step(1, 2, 0.2),
                                            yaw=step(0, 3.0, 0.2)))),
        ("landing from 0.1 m, rests on the ground",
         preset.replace(reference=Reference(z=step(0.1, -0.03, 0.2)),
                        simulation=dataclasses.replace(sim, position=(0.0, 0.0, 0.1)))),
        ("upset recovery, rotor 2 at 70 % (unknown)",
         preset.replace(vehicle=preset.vehicle.with_rotor(1, efficiency=0.7),
                        simulation=dataclasses.replace(sim, position=(0.0, 0.0, 2.0), attitude=(0.9, -0.6, 0.3),
                                                       body_rates=(8.0, -6.0, 3.0)))),
        ("fall from 3 m to z_ref = -50 m, crashes",
         preset.replace(reference=Reference(z=Signal("constant", {"value": -50.0})),
                        simulation=dataclasses.replace(sim, position=(0.0, 0.0, 3.0)))),
    ]  # fmt: skip


def agreement(np, nc, sim, kcl, ncl):
    """Numba kernel vs NumPy over AGREE_STEPS steps on several flights, both controllers."""
    from nrotor_core.references import Reference, Signal

    base = nc.load_preset(str(PRESET))
    print(
        f"== agreement: NumPy vs Numba closed loop, {AGREE_STEPS} steps in chunks {AGREE_CHUNKS}, "
        f"tolerance {AGREE_TOL:g} =="
    )
    print(
        f"{'controller / flight':<52}{'rows':>6}  {'crash':>5}{'max rel. diff':>15}"
        "   allocation updates with: roll/pitch scaled, yaw scaled, collective clamped; resting steps"
    )
    worst, ok = 0.0, True
    names = ("t", "states", "refs", "cmds", "thrusts", "aux", "estimates", "x", "motor", "cmd", "mem")
    for kind in CONTROLLERS:
        for name, preset in agreement_cases(nc, Reference, Signal, base):
            su = sim.setup_loop(configure(preset, kind))
            a = run_chunks(np, sim, kcl.closed_loop, su, AGREE_CHUNKS)
            b = run_chunks(np, sim, numpy_loop(ncl.closed_loop), su, AGREE_CHUNKS)
            same = a["rows"] == b["rows"] and np.array_equal(a["status"], b["status"])
            errs = {}
            if same:
                for label, u, v in zip(names, a["rec"] + a["final"], b["rec"] + b["final"], strict=False):
                    errs[label] = float(
                        np.max(np.abs(u - v), initial=0.0) / max(1.0, float(np.max(np.abs(u), initial=0.0)))
                    )
            e = max(errs.values()) if same else math.inf
            worst = max(worst, e)
            ok = ok and same and e <= AGREE_TOL
            # what the flight exercised: the allocation's priorities (recomputed from the recorded
            # request [f_total, tau]) and the ground rule
            ctrl = ncl.NumpyController(su.ctrl.cs, su.ctrl.pid, su.ctrl.lqr, su.ctrl.Jc, su.ctrl.alloc)
            aux = a["rec"][5]
            shares = [ctrl.shares(r[3], r[4:7]) for r in aux]
            rp = np.mean([s[1] < 1.0 for s in shares])
            yaw = np.mean([s[2] < 1.0 for s in shares])
            coll = np.mean([abs(s[0] - r[3]) > 1e-15 for s, r in zip(shares, aux, strict=False)])
            rest = np.mean(a["rec"][1][:, 2] == 0.0)
            crash = int(a["status"][0])
            verdict = (
                ""
                if same
                else f"   rows/status differ: numba {a['rows']} {a['status']}, numpy {b['rows']} {b['status']}"
            )
            print(
                f"{kind + ' ' + name:<52}{a['rows']:>6}  {crash if crash else '-':>5}{e:>15.1e}"
                f"   {rp:>4.0%} {yaw:>4.0%} {coll:>4.0%}; {rest:>4.0%}{verdict}"
            )
    print(f"agreement: {'OK' if ok else 'FAILED'} (worst {worst:.1e}, tolerance {AGREE_TOL:g})")
    print("(crash codes: 3 = touchdown too fast; max rel. diff over t, state, reference, commands, thrusts,")
    print(" controller outputs of every recorded row and the final x, motors, commands, controller memory)")
    print()
    return ok


def make_runner(np, sim, loop, su, n_steps, chunk, record_every=1):
    """A function that runs ``n_steps`` closed-loop steps with ``loop`` and returns steps per second.

    Steps are taken in calls of ``chunk`` steps (the global step index carries on from call to
    call, as in the engine), each recording into the same buffer, allocated and touched once so
    that page faults stay out of the timing.
    """
    rec = sim._allocate_records(chunk // record_every + 2, su.motor0.size)
    for a in rec:
        a.fill(1.0)
    args = kernel_args(su)

    def run():
        x, motor, cmd, mem, emem = su.initial()
        status = np.zeros(3)
        k = 0
        t = time.perf_counter()
        while k < n_steps:
            m = min(chunk, n_steps - k)
            loop(x, motor, cmd, mem, emem, k, m, su.dt, *args, record_every, *rec, status)
            k += m
        rate = n_steps / (time.perf_counter() - t)
        if status[0] != 0 or not np.all(np.isfinite(x)):
            raise RuntimeError(f"the timed flight crashed or diverged: status {status}")
        return rate

    return run


def bench_throughput(np, nc, sim, kcl, ncl, bp, numba_steps, numba_reps, numpy_steps, numpy_reps):
    base = nc.load_preset(str(PRESET))
    su0 = sim.setup_loop(configure(base, "pid"))
    c = su0.ctrl
    print(
        f"== closed-loop throughput: {su0.motor0.size}-rotor Crazyflie, dt = {su0.dt} s, "
        f"inner loop every {c.n_inner} step ({1 / c.h_inner:.0f} Hz), outer every {c.n_outer} ({1 / c.h_outer:.0f} Hz), "
        "one recorded row per step, one core =="
    )
    print("(flight: the preset's reference, x step at 1 s and yaw step at 5 s, then hover; "
          f"Numba in calls of {CHUNK:,} steps)")  # fmt: skip
    runners, results = {}, {}
    for kind in CONTROLLERS:
        su = sim.setup_loop(configure(base, kind))
        make_runner(np, sim, kcl.closed_loop, su, 1000, 1000)()  # compile / load from cache
        runners[f"numba {kind}"] = (make_runner(np, sim, kcl.closed_loop, su, numba_steps, CHUNK), numba_reps)
        runners[f"numpy {kind}"] = (make_runner(np, sim, numpy_loop(ncl.closed_loop), su, numpy_steps, numpy_steps),
                                    numpy_reps)  # fmt: skip
        # sensors and both estimators on (crazyflie2_estimation.yaml's estimation section)
        su_e = sim.setup_loop(configure(base, kind), estimation=nc.load_preset(str(ESTIMATION_PRESET)).estimation)
        make_runner(np, sim, kcl.closed_loop, su_e, 1000, 1000)()
        runners[f"numba {kind}, estimation"] = (make_runner(np, sim, kcl.closed_loop, su_e, numba_steps, CHUNK),
                                                numba_reps)  # fmt: skip
        # for reference: the kernel without recording (record_every larger than the flight)
        runners[f"numba {kind}, no rows"] = (
            make_runner(np, sim, kcl.closed_loop, su, numba_steps, CHUNK, record_every=10**9),
            max(2, numba_reps // 2),
        )
    rates = bp.time_interleaved(runners)
    head = f"{'loop':<52}{'steps':>11}{'reps':>6}{'best':>13}{'median':>13}   (steps/s)"
    print(head)
    print("-" * len(head))
    labels = {
        "numba {}": "numba kernels.closed_loop.closed_loop, {}",
        "numpy {}": "numpy benchmarks/numpy_closed_loop.py, {}",
        "numba {}, no rows": "numba closed_loop, {}, nothing recorded",
        "numba {}, estimation": "numba closed_loop, {}, sensors + estimators",
    }
    for kind in CONTROLLERS:
        for key, label in labels.items():
            name = key.format(kind)
            r = rates[name]
            steps = numpy_steps if name.startswith("numpy") else numba_steps
            print(
                f"{label.format(kind.upper()):<52}{steps:>11,}{len(r):>6}{bp.fmt_rate(max(r)):>13}{bp.fmt_rate(statistics.median(r)):>13}"
            )
    for kind in CONTROLLERS:
        nb, npy, nr = rates[f"numba {kind}"], rates[f"numpy {kind}"], rates[f"numba {kind}, no rows"]
        print(
            f"per step, {kind.upper()}: numba {1e9 / max(nb):.0f} ns ({1e9 / max(nr):.0f} ns without the row), "
            f"numpy {1e6 / max(npy):.1f} us (best)"
        )
        results[kind] = (nb, npy)
    for kind in CONTROLLERS:
        nb, ne = rates[f"numba {kind}"], rates[f"numba {kind}, estimation"]
        ratio = max(nb) / max(ne)
        print(
            f"{kind.upper()} with sensors + complementary + Kalman: {1e9 / max(ne):.0f} ns/step, "
            f"{ratio:.2f}x the ideal-state step time (best; median {statistics.median(nb) / statistics.median(ne):.2f}x)   "
            f"target <= 3x   {'PASS' if ratio <= 3.0 else 'MISS'}"
        )
    print()
    return results


def print_targets(results):
    print("== targets (one core) ==")
    for kind, (nb, npy) in results.items():
        nb_best, nb_med = max(nb), statistics.median(nb)
        ratio_best, ratio_med = nb_best / max(npy), nb_med / statistics.median(npy)
        print(
            f"{kind.upper()} speed-up over NumPy   {ratio_best:>8,.0f}x best / {ratio_med:,.0f}x median   "
            f"target >= {TARGET_RATIO:,.0f}x   {'PASS' if ratio_best >= TARGET_RATIO else 'MISS'}"
        )
        print(
            f"{kind.upper()} numba steps/s         {nb_best / 1e6:>8.3f} M best / {nb_med / 1e6:.3f} M median   "
            f"target >= {TARGET_STEPS_PER_S / 1e6:.1f} M   {'PASS' if nb_best >= TARGET_STEPS_PER_S else 'MISS'}"
        )
    print("(PASS/MISS judged on the best repeat; the exit status is 0 either way)")
    print()


def bench_flight(np, nc, sim, reps):
    base = nc.load_preset(str(PRESET))
    print(f"== a whole {FLIGHT_S:g} s flight: nc.simulate (setup, LQR design, kernel, result arrays) ==")
    head = f"{'controller':<12}{'steps':>8}{'reps':>6}{'best':>11}{'median':>11}{'of which setup_loop':>22}{'steps/s (best)':>17}"
    print(head)
    print("-" * len(head))
    for kind in CONTROLLERS:
        preset = configure(base, kind)
        nc.simulate(preset, 0.01)  # compile / load from cache
        walls, setups = [], []
        for _ in range(reps):
            t = time.perf_counter()
            res = nc.simulate(preset, FLIGHT_S)
            walls.append(time.perf_counter() - t)
            t = time.perf_counter()
            sim.setup_loop(preset)
            setups.append(time.perf_counter() - t)
        if res.crash is not None or res.t.size != round(FLIGHT_S / preset.simulation.dt) + 1:
            raise RuntimeError(f"the {kind} flight did not run to the end: {res.crash}")
        n = res.t.size
        print(
            f"{kind.upper():<12}{n:>8,}{reps:>6}{min(walls) * 1e3:>9.2f}ms{statistics.median(walls) * 1e3:>9.2f}ms"
            f"{statistics.median(setups) * 1e3:>20.2f}ms{n / min(walls) / 1e6:>15.3f} M"
        )
    print("(steps = recorded rows = steps of the flight + 1; setup_loop timed separately, median)")
    print()


def batch_variants(nc, Reference, Signal, base):
    """BATCH variants: PID and LQR alternately, mass -10 % .. +10 %, x step 0.5 .. 2 m, yaw step 0 .. 1.5 rad."""
    out = []
    for i in range(BATCH):
        f = i / (BATCH - 1)
        kind = CONTROLLERS[i % 2]
        veh = base.vehicle.replace(mass=base.vehicle.mass * (0.9 + 0.2 * f))
        ref = Reference(
            x=Signal("step", {"initial": 0.0, "final": 0.5 + 1.5 * f, "time": 1.0}),
            yaw=Signal("step", {"initial": 0.0, "final": 1.5 * f, "time": 5.0}),
        )
        out.append(configure(base, kind).replace(name=f"variant {i} ({kind})", vehicle=veh, reference=ref))
    return out


class PartTimer:
    """Adds up the time spent in some functions while active (summed over threads: thread-seconds).

    The functions are looked up as module attributes at call time, so wrapping them there
    splits a ``simulate`` or ``simulate_batch`` wall time into its parts; restored on exit.
    Set-ups done in the set-up processes are not seen here (they run in other processes).
    """

    def __init__(self, sim, packing, kcl):
        self.targets = [(packing, "setup_loop"), (kcl, "closed_loop"), (sim, "_result")]
        self.total = {}
        self.lock = threading.Lock()

    def _wrap(self, name, f):
        def timed(*args, **kwargs):
            t = time.perf_counter()
            try:
                return f(*args, **kwargs)
            finally:
                with self.lock:
                    self.total[name] = self.total.get(name, 0.0) + time.perf_counter() - t

        return timed

    def __enter__(self):
        self.saved = [(mod, name, getattr(mod, name)) for mod, name in self.targets]
        for mod, name, f in self.saved:
            setattr(mod, name, self._wrap(name, f))
        return self

    def __exit__(self, *exc):
        for mod, name, f in self.saved:
            setattr(mod, name, f)

    def parts(self):
        """(setup_loop here, kernel, result arrays) in thread-seconds."""
        t = self.total
        return t.get("setup_loop", 0.0), t.get("closed_loop", 0.0), t.get("_result", 0.0)


def fresh(variants, k):
    """``variants`` with every mass and every LQR weight ``R`` scaled by ``1 + 1e-9 k``: for each
    ``k`` a set of flights no earlier one shares a design with (in this process or a set-up
    process; neither a flight's design nor one channel's LQR row), so that every repeat of every
    row designs all its flights, as 32 really different flights would. Within one set the
    flights share what such flights share: the LQR rows of the channels the mass does not enter."""
    s = 1.0 + 1e-9 * k

    def scaled(lqr):
        w = {c: dataclasses.replace(lqr.weights(c), R=lqr.weights(c).R * s) for c in ("x", "y", "z", "yaw")}
        rate = {a: dataclasses.replace(w_a, R=w_a.R * s) for a, w_a in lqr.rate.items()}
        return dataclasses.replace(lqr, rate=rate, **w)

    return [p.replace(vehicle=p.vehicle.replace(mass=p.vehicle.mass * s),
                      controller=dataclasses.replace(p.controller, lqr=scaled(p.controller.lqr)))
            for p in variants]  # fmt: skip


BATCH_TARGET = 1.8  # simulate_batch of the 32 variants over one flight after the other, whole call, 2 cores


def bench_batch(np, nc, sim, reps):
    import numba

    from nrotor_core import batch, packing
    from nrotor_core.kernels import closed_loop as kcl
    from nrotor_core.references import Reference, Signal

    base = nc.load_preset(str(PRESET))
    variants = batch_variants(nc, Reference, Signal, base)
    workers = batch.batch_workers()
    print(
        f"== batch: nc.simulate_batch on {BATCH} variants ({FLIGHT_S:g} s flights, PID and LQR alternately, "
        f"mass +-10 %, x steps 0.5-2 m), {workers} threads, {os.cpu_count()} logical CPUs, "
        f"numba {numba.__version__} =="
    )
    t = time.perf_counter()
    pool = batch.setup_processes(wait=True)
    print(f"set-up processes: {pool.ready if pool else 0} ready after {time.perf_counter() - t:.2f} s "
          "(started once per process; a child interpreter each)")  # fmt: skip
    t = time.perf_counter()
    nc.simulate_batch(variants, duration=0.01, processes=True)  # compile / load from cache, both ways
    nc.simulate_batch(variants[:2], duration=0.01, processes=False)
    print(f"first simulate_batch calls of this process (kernels from the cache): {time.perf_counter() - t:.2f} s")
    batch.COSTS.clear()  # what the warm-up's tiny flights measured: the default decides on the timed ones
    rows = {
        "default": ("nc.simulate_batch (default)", lambda v: nc.simulate_batch(v, FLIGHT_S)),
        "procs": ("nc.simulate_batch(processes=True)", lambda v: nc.simulate_batch(v, FLIGHT_S, processes=True)),
        "threads": ("nc.simulate_batch(processes=False)", lambda v: nc.simulate_batch(v, FLIGHT_S, processes=False)),
        "single": ("nc.simulate, one after the other", lambda v: [nc.simulate(p, FLIGHT_S) for p in v]),
    }
    runs = {key: [] for key in rows}  # (wall, parts) per repeat
    flights = {key: [] for key in ("fly2", "fly1")}
    k = 0
    results = {}
    for _ in range(reps):  # interleaved, so that all see the same load
        for key, (_label, run) in rows.items():
            k += 1
            v = fresh(variants, k)
            with PartTimer(sim, packing, kcl) as pt:
                t = time.perf_counter()
                results[key] = run(v)
                runs[key].append((time.perf_counter() - t, pt.parts()))
        # the flying alone (runner, kernel, rows), the set-ups done beforehand
        k += 1
        prepared = [sim.prepare(p, FLIGHT_S) for p in fresh(variants, k)]
        with ThreadPoolExecutor(workers) as ex:
            t = time.perf_counter()
            list(ex.map(lambda f: sim.fly(f, copy=False), prepared))
            flights["fly2"].append(time.perf_counter() - t)
        t = time.perf_counter()
        [sim.fly(f, copy=False) for f in prepared]
        flights["fly1"].append(time.perf_counter() - t)
    steps = sum(r.t.size for r in results["single"])
    if any(r.crash is not None for r in results["single"]) or steps != BATCH * (
        round(FLIGHT_S / base.simulation.dt) + 1
    ):
        raise RuntimeError("a batch flight did not run to the end")
    # the same flights every way (the timed rows each flew their own masses)
    same = fresh(variants, 0)
    single = [nc.simulate(p, FLIGHT_S) for p in same]
    diff = max(float(np.max(np.abs(a.states - b.states))) for processes in (None, True, False)
               for a, b in zip(nc.simulate_batch(same, FLIGHT_S, processes=processes), single, strict=True))  # fmt: skip
    head = (f"{'run':<40}{'reps':>5}{'best':>10}{'median':>10}{'steps/s':>10}   "
            f"{'setup_loop here':>15}{'kernel':>8}{'results':>9}   (thread-seconds, best repeat)")  # fmt: skip
    print(head)
    print("-" * len(head))
    best = {}
    for key, (label, _run) in rows.items():
        walls = [w for w, _ in runs[key]]
        wall, (setup, kernel, res) = min(runs[key])
        best[key] = (wall, statistics.median(walls))
        print(f"{label:<40}{reps:>5}{wall * 1e3:>8.1f}ms{statistics.median(walls) * 1e3:>8.1f}ms"
              f"{steps / wall / 1e6:>8.3f} M   {setup * 1e3:>13.1f}ms{kernel * 1e3:>6.1f}ms{res * 1e3:>7.1f}ms")  # fmt: skip
    f2, f1 = min(flights["fly2"]), min(flights["fly1"])
    print(f"{'fly 32 prepared flights, ' + str(workers) + ' threads':<40}{reps:>5}{f2 * 1e3:>8.1f}ms"
          f"{statistics.median(flights['fly2']) * 1e3:>8.1f}ms{steps / f2 / 1e6:>8.3f} M")  # fmt: skip
    print(f"{'fly 32 prepared flights, one thread':<40}{reps:>5}{f1 * 1e3:>8.1f}ms"
          f"{statistics.median(flights['fly1']) * 1e3:>8.1f}ms{steps / f1 / 1e6:>8.3f} M")  # fmt: skip
    (dw, dm), (pw, pm), (tw, tm), (sw, sm) = best["default"], best["procs"], best["threads"], best["single"]
    ratio = sw / dw
    way = "set-up processes" if batch.setup_bound() else "threads: the set-ups cost less than the flights"
    print(f"speed-up over one by one, whole call: {ratio:.2f}x best ({sm / dm:.2f}x median) as called by default "
          f"({way}); {sw / pw:.2f}x ({sm / pm:.2f}x) with set-up processes, {sw / tw:.2f}x ({sm / tm:.2f}x) threads "
          f"only; flying alone {f1 / f2:.2f}x on {workers} threads   target >= {BATCH_TARGET}x   "
          f"{'PASS' if ratio >= BATCH_TARGET else 'MISS'}")  # fmt: skip
    print("(every repeat of every row flies 32 flights that share no design with any earlier one; setup_loop here =")
    print(" set-ups done in this process (validation, trim, LQR design, packing), the rest ran in the set-up")
    print(" processes; kernel = closed_loop calls; results = copying out the SimulationResults, which")
    print(" simulate_batch skips: it keeps the kernel's rows)")
    print(f"batch vs one by one: max |state difference| {diff:.1e}")
    print(f"this machine's own ceiling: {compute_scaling(workers):.2f}x for {workers} threads of pure arithmetic "
          "(a Numba loop without memory traffic, best of 5) over one: no batch can beat it")  # fmt: skip
    print()
    return ratio


def compute_scaling(workers: int, reps: int = 5) -> float:
    """Speed-up of ``workers`` threads each running the same arithmetic loop (Numba, no GIL, no
    memory traffic) over one thread running it ``workers`` times: what the cores give at best
    (on a virtual machine, cores shared with others give less than ``workers``)."""
    import numba

    @numba.njit(nogil=True)
    def spin(n):
        s = 0.0
        for i in range(n):
            s += (i % 7) * 1e-3
        return s

    n = 20_000_000
    spin(10)
    best = 0.0
    for _ in range(reps):
        t = time.perf_counter()
        for _ in range(workers):
            spin(n)
        one = time.perf_counter() - t
        threads = [threading.Thread(target=spin, args=(n,)) for _ in range(workers)]
        t = time.perf_counter()
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        best = max(best, one / (time.perf_counter() - t))
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    ap.add_argument("--batch-only", type=int, metavar="REPS", help="only the batch section, REPS repeats")
    args = ap.parse_args(argv)
    if args.batch_only:
        import numpy as np

        sys.path.insert(0, str(ROOT))
        import nrotor_core as nc
        from nrotor_core import simulation as sim

        bench_batch(np, nc, sim, args.batch_only)
        return 0
    if args.quick:
        numba_steps, numba_reps, numpy_steps, numpy_reps, flight_reps, batch_reps = 1_000_000, 3, 3_000, 2, 3, 2
    else:
        numba_steps, numba_reps, numpy_steps, numpy_reps, flight_reps, batch_reps = 3_000_000, 5, 10_000, 3, 7, 5

    import numba
    import numpy as np

    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(HERE))
    import bench_plant as bp  # timing helpers (time_interleaved, fmt_rate)
    import numpy_closed_loop as ncl

    import nrotor_core as nc
    from nrotor_core import simulation as sim
    from nrotor_core.kernels import closed_loop as kcl

    print("nrotor_core closed-loop benchmark" + (" (--quick)" if args.quick else ""))
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
        f"{os.cpu_count()} logical CPUs ({platform.processor() or platform.machine()}); "
        "nothing pinned, cores are shared"
    )
    print()

    t = time.perf_counter()
    nc.simulate(configure(nc.load_preset(str(PRESET)), "pid"), 0.01)
    print(f"first nc.simulate of this process (closed_loop compile or cache load): {time.perf_counter() - t:.2f} s")
    print()

    if not agreement(np, nc, sim, kcl, ncl):
        print("ABORT: the NumPy reference does not match the Numba kernel; no timings taken.")
        return 1

    results = bench_throughput(np, nc, sim, kcl, ncl, bp, numba_steps, numba_reps, numpy_steps, numpy_reps)
    print_targets(results)
    bench_flight(np, nc, sim, flight_reps)
    bench_batch(np, nc, sim, batch_reps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
