"""Benchmark of the dashboard's Robustness tab (issue 15); a measurement, not a test.

The issue asks that a sweep run from the dashboard never slows the live engine below real
time: "the engine's real-time factor while it runs stays within 1 % of 1.00". This flies the
Crazyflie in the real Engine and Dashboard (in this process, no browser: the tab's work is
all server-side) and measures the engine's achieved real-time factor (simulated seconds over
wall seconds between two of its snapshots, as bench_engine.py does) in four phases:

1. **first sweep**: the tab's first 10 x 10 (kp, kd) sweep, which also starts its
   low-priority process (an interpreter, nrotor_core, the Numba kernels from the cache);
2. **idle**: no sweep: the engine alone on this box as it is now (the baseline: a busy box
   makes the engine late with no sweep at all);
3. **tab sweeps**: 10 x 10 sweeps through the tab, back to back;
4. **in-process sweeps** (for comparison, what the child process avoids): the same sweeps
   flown by ``nc.sweep`` in a thread of the dashboard's own process (``processes=False``).

Phases 2-4 take ``--seconds`` each, interleaved in ``--rounds`` rounds (idle, tab,
in-process, idle, ...) of fixed wall-time windows, so that a change in the box's load meets
all three alike; each line gives the factor over all its rounds and its worst round. Only
complete sweeps are counted in flights per second.

Targets: phases 2 and 3 within 1 % of 1.0 with no realignment. Phase 4 has none (it is the
counter-example). Each line says PASS or MISS; the script exits 0 whatever the figures. Run
from the repository root::

    python3 benchmarks/bench_robustness.py               # 30 s per phase in 5 rounds
    python3 benchmarks/bench_robustness.py --seconds 10  # shorter, noisier
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np

import nrotor_core as nc

GRID = {"controller.pid.position.x.kp": [float(v) for v in np.linspace(2.0, 20.0, 10)],
        "controller.pid.position.x.kd": [float(v) for v in np.linspace(1.0, 10.0, 10)]}  # fmt: skip
TIMEOUT = 300.0


def wait_until(predicate, timeout=TIMEOUT):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def measure(engine, work) -> dict:
    """The engine's real-time factor and realignments while ``work()`` runs (the first sweep)."""
    r0 = engine.counters.realigned
    s0 = engine.snapshot()
    extra = work()
    s1 = engine.snapshot()
    wall = s1.wall - s0.wall
    return {"rtf": (s1.t - s0.t) / wall, "wall": wall, "realigned": engine.counters.realigned - r0, **(extra or {})}


def measure_window(engine, background, seconds: float) -> dict:
    """The engine's real-time factor over exactly ``seconds`` of wall time while
    ``background(stop)`` runs in a thread (sweeps until ``stop`` is set).

    A fixed window for every phase: a phase that lasted until its sweeps finished would last
    longer when the box is busier (a niced sweep is slowed most), and so would meet more of the
    box's busy moments than the idle phase does."""
    stop, out = threading.Event(), {}
    th = threading.Thread(target=lambda: out.update(background(stop) or {}), daemon=True)
    r0 = engine.counters.realigned
    s0 = engine.snapshot()
    th.start()
    time.sleep(seconds)
    s1 = engine.snapshot()
    realigned = engine.counters.realigned - r0
    stop.set()
    th.join(TIMEOUT)
    wall = s1.wall - s0.wall
    return {"rtf": (s1.t - s0.t) / wall, "wall": wall, "realigned": realigned, **out}


def idle(stop):
    stop.wait()


def tab_sweeps(panel, once: bool = False):
    """10 x 10 sweeps through the tab, one after the other until ``stop`` (the running one is
    stopped through the tab's Stop)."""

    def work(stop=None):
        sweeps, flights = 0, 0
        while True:
            n = panel.drawn
            panel.request_run()
            if not wait_until(lambda n=n: panel.drawn > n or (stop is not None and stop.is_set()), TIMEOUT):
                raise RuntimeError(f"the tab's sweep did not finish: {panel.status.content}")
            if panel.drawn == n:  # stopped meanwhile: stop the sweep and wait for its partial map
                panel._stop_sweep()
                wait_until(lambda n=n: panel.drawn > n)
                return {"sweeps": sweeps, "flights": flights}
            sweeps += 1
            flights += len(panel.result["columns"]["flight"])
            if once or (stop is not None and stop.is_set()):
                return {"sweeps": sweeps, "flights": flights}

    return work


def inprocess_sweeps(engine):
    """The same sweeps by ``nc.sweep`` in this process's own threads, until ``stop``."""

    def work(stop):
        sweeps, flights = 0, 0
        while not stop.is_set():
            t = nc.sweep(engine.preset, GRID, test="step-x", processes=False, cancel=stop)
            if t.complete:
                sweeps, flights = sweeps + 1, flights + len(t)
        return {"sweeps": sweeps, "flights": flights}

    return work


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="wall seconds of each of phases 2-4 (default 30)")
    ap.add_argument("--rounds", type=int, default=5, help="phases 2-4 interleaved in this many rounds (default 5)")
    args = ap.parse_args()
    os.environ.setdefault("NROTOR_PRESET_DIR", tempfile.mkdtemp(prefix="nrotor-bench-"))
    from app.robustness_job import NICE
    from app.server import Dashboard, make_server, stop_server
    from nrotor_core.engine import Engine

    preset = nc.load_preset(ROOT / "presets" / "crazyflie2.yaml")
    nc.simulate(preset, duration=0.01)  # kernels loaded before any clock runs
    engine = Engine(preset)
    engine.start()
    server = make_server("127.0.0.1", 0)
    dash = Dashboard(server, engine, ROOT / "presets")
    dash.start()
    panel = dash.robustness
    panel.p1.value, panel.lo1.value, panel.hi1.value, panel.n1.value = "controller.pid.position.x.kp", 2.0, 20.0, 10
    panel.p2.value, panel.lo2.value, panel.hi2.value, panel.n2.value = "controller.pid.position.x.kd", 1.0, 10.0, 10
    try:
        wait_until(lambda: engine.snapshot().t > 1.0)
        load0 = os.getloadavg()[0]
        first = measure(engine, tab_sweeps(panel, once=True))
        window = args.seconds / args.rounds
        kinds = {"idle (no sweep)": idle, "tab sweeps, back to back": tab_sweeps(panel),
                 "in-process sweeps (comparison)": inprocess_sweeps(engine)}  # fmt: skip
        rounds = {name: [] for name in kinds}
        for _ in range(args.rounds):  # interleaved: a change of the box's load hits every phase alike
            for name, work in kinds.items():
                rounds[name].append(measure_window(engine, work, window))
        load1 = os.getloadavg()[0]
        nice = os.getpriority(os.PRIO_PROCESS, panel.process.pid)
    finally:
        dash.stop()
        engine.stop()
        stop_server(server)
    phases = [("first sweep (starts the process)", first, True)]
    for name, ms in rounds.items():
        total = {k: sum(m.get(k, 0) for m in ms) for k in ("wall", "realigned", "sweeps", "flights")}
        total["rtf"] = sum(m["rtf"] * m["wall"] for m in ms) / total["wall"]
        total["worst"] = min(m["rtf"] for m in ms)
        phases.append((name, total, not name.startswith("in-process")))
    print(f"Crazyflie at 1x in the Engine and Dashboard; 10 x 10 (kp, kd) sweeps of step-x; {os.cpu_count()} cores, "
          f"load average {load0:.1f} at the start, {load1:.1f} at the end; sweep process nice {nice} "
          f"(NICE = {NICE})")  # fmt: skip
    print(
        f"{'phase':<36}{'wall s':>8}{'sweeps':>8}{'flights/s':>11}{'engine RTF':>12}{'worst':>8}{'realigned':>11}  target"
    )
    print("-" * 100)
    for name, m, target in phases:
        ok = abs(m["rtf"] - 1.0) <= 0.01 and m["realigned"] == 0
        rate = m.get("flights", 0) / m["wall"] if m.get("flights") else float("nan")
        mark = ("PASS" if ok else "MISS") if target else ""
        print(f"{name:<36}{m['wall']:>8.1f}{m.get('sweeps', 0):>8}{rate:>11.1f}{m['rtf']:>12.4f}{m.get('worst', m['rtf']):>8.3f}{m['realigned']:>11}  "
              + (f"within 1 % of 1.00, no realignment: {mark}" if target else "none (what the child process avoids)"))  # fmt: skip
    print("\n(RTF: simulated seconds per wall second between two engine snapshots; a realignment is the pacing")
    print(" dropping more than max_lag = 0.25 s of backlog. Compare the tab's sweeps with the idle line of the")
    print(" same run: on a shared box the engine can miss with no sweep at all.)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
