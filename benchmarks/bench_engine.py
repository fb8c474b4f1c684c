"""Benchmark of the real-time engine (nrotor_core.engine); a measurement, not a test.

Runs the Crazyflie preset in an :class:`~nrotor_core.engine.Engine` at 1x for
``--seconds`` of wall time while one thread polls snapshots at 60 Hz (as a
dashboard would) and another submits a PID gain change every 100 ms, then
the same at 10x for half as long, and prints:

* achieved real-time factor (simulated s per wall s over the whole phase,
  divided by the speed asked for); target within 1 % of 1.0
* p50 / p99 lateness of the chunk deadlines (the time a chunk's state was
  published minus the wall time its simulated end was due); target p99 < 5 ms
* CPU time of the engine thread per wall second at 1x; target < 10 % of one core
* latency from calling ``submit`` to the start of the first step that uses the
  change (includes validating and packing the change in the submitting
  thread, about 5 ms of Python here; the part after it was queued is printed
  too); target p99 < 10 ms
* at 10x, whether it keeps up (real-time factor within 1 % of 10, no time
  dropped by a re-anchoring of the clock)

Before any timing, a correctness check: the engine stepped in uneven chunks
must reproduce ``simulate()`` bit for bit; if not, ``ABORT`` and exit 1.
Otherwise the script exits 0 whatever the figures (``MISS`` marks a missed
target). Run from the repository root::

    python3 benchmarks/bench_engine.py               # 60 s at 1x, 30 s at 10x
    python3 benchmarks/bench_engine.py --seconds 20  # shorter, noisier
    python3 benchmarks/bench_engine.py --quick       # 20 s at 1x, 10 s at 10x
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np

import nrotor_core as nc
from nrotor_core.engine import Engine
from nrotor_core.simulation import simulate

PRESET = ROOT / "presets" / "crazyflie2.yaml"
READ_HZ = 60.0
SUBMIT_PERIOD = 0.1


def correctness_check(preset) -> bool:
    sim = replace(preset.simulation, record_every=5)
    ref = simulate(preset.replace(simulation=sim), duration=2.0)
    eng = Engine(preset, record_hz=200.0)
    done, sizes, i = 0, (1, 3, 50, 7, 333, 5), 0
    while done < 2000:
        n = min(sizes[i % len(sizes)], 2000 - done)
        done += eng.step(n)
        i += 1
    h = eng.history()
    rows = h["t"].size
    ok = rows == 400 and all(
        np.array_equal(h[a], getattr(ref, b)[:rows])
        for a, b in (
            ("t", "t"),
            ("state", "states"),
            ("commands", "commands"),
            ("thrusts", "thrusts"),
            ("body_rates", "body_rates"),
        )
    )
    eng.stop()
    return ok


def run_phase(eng: Engine, speed: float, seconds: float) -> dict:
    eng.set_speed(speed)
    time.sleep(0.5)  # settle at the new speed
    stop = threading.Event()
    reads, read_costs, backwards = [], [], [0]
    changes = []

    def reader():
        period = 1.0 / READ_HZ
        nxt = time.perf_counter()
        last_t = -1.0
        while not stop.is_set():
            t0 = time.perf_counter()
            snap = eng.snapshot()
            read_costs.append(time.perf_counter() - t0)
            _ = float(snap.state[2]) + float(snap.thrusts.sum())  # use it as a dashboard would
            if snap.t < last_t:
                backwards[0] += 1
            last_t = snap.t
            reads.append(snap.t)
            nxt += period
            time.sleep(max(0.0, nxt - time.perf_counter()))

    def submitter():
        nxt = time.perf_counter()
        i = 0
        while not stop.is_set():
            kp = 10.0 + 0.5 * (i % 2)
            changes.append(eng.submit({"controller": {"pid": {"position": {"x": {"kp": kp}, "y": {"kp": kp}}}}}))
            i += 1
            nxt += SUBMIT_PERIOD
            time.sleep(max(0.0, nxt - time.perf_counter()))

    eng.reset_counters()
    c0 = eng.counters
    snap0 = eng.snapshot()
    w0 = time.perf_counter()
    threads = [threading.Thread(target=reader, daemon=True), threading.Thread(target=submitter, daemon=True)]
    for t in threads:
        t.start()
    time.sleep(seconds)
    snap1 = eng.snapshot()
    w1 = time.perf_counter()
    c1 = eng.counters
    stop.set()
    for t in threads:
        t.join(2.0)
    for ch in changes:
        ch.wait(1.0)
    applied = [ch for ch in changes if ch.first_step is not None]
    lat = np.array([ch.latency for ch in applied])
    lat_q = np.array([ch.first_step - ch.queued for ch in applied])
    # the snapshots' own publication times bound the window exactly
    rtf = (snap1.t - snap0.t) / (snap1.wall - snap0.wall)

    def pct(a, q):
        return float(np.percentile(a, q)) if len(a) else float("nan")

    return {
        "speed": speed, "seconds": w1 - w0, "rtf": rtf, "rtf_rel": rtf / speed,
        "p50": c1.lateness_p50, "p99": c1.lateness_p99, "lmax": c1.lateness_max,
        "cpu": (c1.cpu_seconds - c0.cpu_seconds) / (w1 - w0),
        "chunks": c1.chunks, "overruns": c1.overruns, "realigned": c1.realigned,
        "n_changes": len(changes), "n_applied": len(applied),
        "lat_p50": pct(lat, 50), "lat_p99": pct(lat, 99), "lat_max": pct(lat, 100), "latq_p99": pct(lat_q, 99),
        "reads": len(reads), "read_p99": pct(read_costs, 99), "backwards": backwards[0], "status": eng.status,
    }  # fmt: skip


def _loadavg():
    try:
        return Path("/proc/loadavg").read_text().split()[:3]
    except OSError:
        return ["n/a"]


def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="wall time at 1x (10x runs half as long, 5..30 s)")
    ap.add_argument("--quick", action="store_true", help="as --seconds 20")
    ap.add_argument("--nice", type=int, default=None,
                    help="nice value for the engine thread (Engine(priority=...)); default: leave it")  # fmt: skip
    args = ap.parse_args(argv)
    if args.quick:
        args.seconds = 20.0
    preset = nc.load_preset(PRESET)

    print("correctness: engine stepped in uneven chunks vs simulate(), 2000 steps ...", end=" ", flush=True)
    if not correctness_check(preset):
        print("ABORT: the engine's rows differ from simulate()'s")
        return 1
    print("identical")

    eng = Engine(preset, history_seconds=30.0, priority=args.nice)
    eng.start()
    try:
        one = run_phase(eng, 1.0, args.seconds)
        ten = run_phase(eng, 10.0, min(30.0, max(5.0, args.seconds / 2)))
    finally:
        eng.stop()

    ms = 1e3
    print()
    print(f"Crazyflie, 1x for {one['seconds']:.1f} s, snapshot reader at {READ_HZ:g} Hz, "
          f"a gain change every {SUBMIT_PERIOD * 1e3:g} ms; Python {sys.version.split()[0]}, "
          f"GIL switch interval {sys.getswitchinterval() * 1e3:g} ms")  # fmt: skip
    print(f"engine thread nice value: {'unchanged' if args.nice is None else args.nice}; "
          f"load average at the end: {' '.join(_loadavg())}")  # fmt: skip
    print(f"{'figure':<44}{'value':>14}  {'target':<22}")
    print("-" * 86)
    rows = [
        (
            "achieved real-time factor at 1x",
            f"{one['rtf_rel']:.5f}",
            "within 1% of 1.0",
            abs(one["rtf_rel"] - 1.0) <= 0.01,
        ),
        ("chunk deadline lateness p50 at 1x", f"{one['p50'] * ms:.3f} ms", "", None),
        ("chunk deadline lateness p99 at 1x", f"{one['p99'] * ms:.3f} ms", "p99 < 5 ms", one["p99"] < 5e-3),
        ("chunk deadline lateness max at 1x", f"{one['lmax'] * ms:.3f} ms", "", None),
        ("engine thread CPU at 1x", f"{one['cpu'] * 100:.2f} %", "< 10% of one core", one["cpu"] < 0.10),
        ("submit -> first step using it, p50", f"{one['lat_p50'] * ms:.3f} ms", "", None),
        ("submit -> first step using it, p99", f"{one['lat_p99'] * ms:.3f} ms", "p99 < 10 ms", one["lat_p99"] < 10e-3),
        ("  (of which queued -> first step, p99)", f"{one['latq_p99'] * ms:.3f} ms", "", None),
        ("submit -> first step using it, max", f"{one['lat_max'] * ms:.3f} ms", "", None),
        (
            "chunks / overruns / re-anchorings at 1x",
            f"{one['chunks']} / {one['overruns']} / {one['realigned']}",
            "",
            None,
        ),
        ("changes submitted / applied at 1x", f"{one['n_changes']} / {one['n_applied']}", "", None),
        ("snapshot reads at 1x / p99 cost", f"{one['reads']} / {one['read_p99'] * 1e6:.1f} us", "", None),
    ]
    keeps_up = abs(ten["rtf_rel"] - 1.0) <= 0.01 and ten["realigned"] == 0
    rows += [
        (
            f"10x for {ten['seconds']:.1f} s: achieved factor / 10",
            f"{ten['rtf_rel']:.5f}",
            "keeps up (within 1%,",
            keeps_up,
        ),
        ("10x: re-anchorings (time dropped)", f"{ten['realigned']}", " none dropped)", None),
        ("10x: lateness p50 / p99", f"{ten['p50'] * ms:.3f} / {ten['p99'] * ms:.3f} ms", "", None),
        ("10x: engine thread CPU", f"{ten['cpu'] * 100:.2f} %", "", None),
        ("10x: submit -> first step p99", f"{ten['lat_p99'] * ms:.3f} ms", "", None),
        ("10x: chunks / overruns", f"{ten['chunks']} / {ten['overruns']}", "", None),
    ]
    for name, value, target, ok in rows:
        mark = "" if ok is None else verdict(ok)
        print(f"{name:<44}{value:>14}  {target:<22}{mark}")
    if one["backwards"] or ten["backwards"]:
        print(f"note: snapshot time went backwards {one['backwards'] + ten['backwards']} times (it should not)")
    if one["status"] != "running" or ten["status"] != "running":
        print(f"note: engine status at the end of a phase: {one['status']} / {ten['status']}")
    print("\n(lateness = publication of a chunk's state minus the wall time its simulated end was due;")
    print(" CPU = thread CPU time of the engine thread per wall second; latency measured from the")
    print(" submit() call, so it includes validating and packing the change in the submitting thread)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
