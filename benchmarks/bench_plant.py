"""Benchmark of the plant integrator: Numba RK4 kernel against plain NumPy.

Run from the repository root::

    python3 benchmarks/bench_plant.py           # full run (a minute or two)
    python3 benchmarks/bench_plant.py --quick   # shorter run, noisier figures

Prints, in this order:

1. start-up: ``import nrotor_core`` and the first call of ``nc.integrate`` in
   fresh subprocesses, with a cold Numba cache (new empty ``NUMBA_CACHE_DIR``),
   with the same cache warm, and with the cache location of the caller's
   environment (by default the per-user folder of
   ``nrotor_core._numba_setup``), which is used as it is: not cleared, not
   redirected;
2. the agreement check: ``benchmarks/numpy_plant.py`` against the Numba kernel
   over a few hundred steps; the run aborts (exit status 1) if they differ by
   more than ``AGREE_TOL``;
3. plant-only throughput (RK4 steps per second) of
   ``nrotor_core.kernels.plant.integrate_plant`` and of the NumPy
   implementation, measured in the same process, their ratio, and PASS/MISS
   against the targets. The exit status is 0 whether the targets are met or
   not.

Nothing is pinned to a core; on a small shared machine (2 cores) expect the
figures to move by 10-30 % from run to run, which is why best and median of
several repeats are reported.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PRESET = ROOT / "presets" / "crazyflie2.yaml"
# the caller's environment, before nrotor_core (which sets NUMBA_CACHE_DIR) is imported
ORIGINAL_ENV = dict(os.environ)

TARGET_RATIO = 1_000.0  # Numba steps/s over NumPy steps/s
TARGET_STEPS_PER_S = 2_000_000.0  # Numba, one core
AGREE_TOL = 1e-12  # max |numba - numpy| / max(1, max |numba|), per output array
AGREE_STEPS = 400
DT = 1e-3

CHILD = r"""
import json, time
from pathlib import Path
t0 = time.perf_counter()
import numpy as np
import numba
import nrotor_core as nc
t1 = time.perf_counter()
# plant-kernel index files in the cache folder before anything is compiled or loaded
cache = Path(str(numba.config.CACHE_DIR))
nbi = sum(1 for _ in cache.rglob("plant.*.nbi")) if cache.is_dir() else 0
veh = nc.load_preset(PRESET).vehicle
cmds = np.full((10, veh.n_rotors), veh.weight / veh.n_rotors)
t2 = time.perf_counter()
nc.integrate(veh, np.zeros(12), cmds, 1e-3)
t3 = time.perf_counter()
nc.integrate(veh, np.zeros(12), cmds, 1e-3)
t4 = time.perf_counter()
from nrotor_core.kernels import plant as kp
st = kp.integrate_plant.stats
print(json.dumps(dict(
    import_s=t1 - t0, first_call_s=t3 - t2, second_call_s=t4 - t3,
    cache_dir=str(cache), nbi_before=nbi,
    hits=sum(st.cache_hits.values()), misses=sum(st.cache_misses.values()),
)))
"""


def run_child(env) -> dict:
    env = dict(env)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    code = CHILD.replace("PRESET", repr(str(PRESET)))
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    if out.returncode != 0:
        raise RuntimeError(f"start-up subprocess failed:\n{out.stderr}")
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["process_s"] = wall
    return res


def bench_startup():
    print("== start-up: fresh subprocess, import nrotor_core + first nc.integrate (10 steps) ==")
    rows = []
    with tempfile.TemporaryDirectory(prefix="nrotor-numba-cache-") as tmp:
        env = dict(ORIGINAL_ENV, NUMBA_CACHE_DIR=tmp)
        rows.append(("cold cache (new dir)", run_child(env)))
        rows.append(("warm cache (same dir)", run_child(env)))
    rows.append(("default location, as is", run_child(ORIGINAL_ENV)))
    head = f"{'case':<26}{'import':>9}{'1st call':>10}{'imp+1st':>9}{'2nd call':>10}{'process':>9}  cache hit/miss  plant .nbi before"
    print(head)
    print("-" * len(head))
    for name, r in rows:
        print(
            f"{name:<26}{r['import_s']:>8.3f}s{r['first_call_s']:>9.3f}s{r['import_s'] + r['first_call_s']:>8.3f}s"
            f"{r['second_call_s'] * 1e3:>8.2f}ms{r['process_s']:>8.3f}s  {r['hits']:>5} / {r['misses']:<6}  {r['nbi_before']:>10}"
        )
    print(f"default location: {rows[2][1]['cache_dir']}")
    print("(1st call = Numba compile or cache load + 10 steps; 'process' includes interpreter start-up;")
    print(" hit/miss = integrate_plant's Numba cache statistics in that process;")
    print(" plant .nbi before = index files of kernels/plant.py in the cache folder before the first call)")
    print()
    return rows


def agreement(np, nc, kp, nplant):
    """Numba kernel vs NumPy over AGREE_STEPS steps, two vehicles; returns the worst relative error."""
    base = nc.load_preset(str(PRESET)).vehicle
    stress = base.replace(
        inertia=[[1.66e-5, 1.0e-7, -2.0e-7], [1.0e-7, 1.7e-5, 3.0e-7], [-2.0e-7, 3.0e-7, 2.93e-5]],
        body_drag=(0.01, 0.012, 0.02),
        motor_time_constant=0.03,
        cog_offset=(0.002, -0.001),
    ).with_rotor(2, efficiency=0.7)
    rng = np.random.default_rng(1)
    worst = 0.0
    print(f"== agreement: NumPy vs Numba, {AGREE_STEPS} steps, dt = {DT} s, tolerance {AGREE_TOL:g} ==")
    for name, veh in (("crazyflie2", base), ("crazyflie2 + full J, drag, lag, eff 0.7, CoG", stress)):
        n = veh.n_rotors
        hover = veh.weight / n
        # around hover, with excursions past both thrust limits so saturation acts
        cmds = hover + rng.normal(0.0, 0.6 * hover, size=(AGREE_STEPS, n))
        state0 = np.array([0.1, -0.2, 0.3, 0.5, -0.3, 0.2, 0.2, -0.3, 1.0, 0.5, -0.4, 0.8])
        body, J, J_inv, rotors = veh.plant_arrays()
        errs = {}
        results = []
        for integ in (kp.integrate_plant, nplant.integrate_plant):
            x = np.empty(kp.N_X)
            kp.internal_from_state(state0, x)
            motor = np.clip(cmds[0] * 0.5, rotors[:, kp.R_FMIN], rotors[:, kp.R_FMAX])
            S = np.empty((AGREE_STEPS + 1, 12))
            I = np.empty((AGREE_STEPS + 1, kp.N_X))  # noqa: E741 - the kernel's name for the internal states
            M = np.empty((AGREE_STEPS + 1, n))
            integ(x, motor, cmds, DT, body, J, J_inv, rotors, S, I, M)
            results.append((S, I, M))
        for label, a, b in zip(("states", "internals", "motors"), results[0], results[1], strict=False):
            errs[label] = float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(a)))))
        sat = float(np.mean((cmds < rotors[:, kp.R_FMIN]) | (cmds > rotors[:, kp.R_FMAX])))
        e = max(errs.values())
        worst = max(worst, e)
        detail = ", ".join(f"{k} {v:.1e}" for k, v in errs.items())
        print(f"{name:<46} max rel. diff {e:.1e} ({detail}); {sat:.0%} of commands saturated")
    ok = worst <= AGREE_TOL
    print(f"agreement: {'OK' if ok else 'FAILED'} (worst {worst:.1e}, tolerance {AGREE_TOL:g})")
    print()
    return ok


def make_runner(np, kp, integ, veh, n_steps):
    """A function that integrates ``n_steps`` steps with ``integ`` and returns steps per second."""
    n = veh.n_rotors
    body, J, J_inv, rotors = veh.plant_arrays()
    hover = veh.weight / n
    k = np.arange(n_steps)[:, None]
    # hover with a small periodic pattern per rotor (stays within the thrust limits)
    cmds = np.ascontiguousarray(hover * (1.0 + 0.02 * np.sin(2 * np.pi * k / 977.0 + np.arange(n))))
    x0 = np.empty(kp.N_X)
    kp.internal_from_state(np.zeros(12), x0)
    # outputs allocated and touched once, so page faults stay out of the timing
    S = np.zeros((n_steps + 1, 12))
    I = np.zeros((n_steps + 1, kp.N_X))  # noqa: E741 - the kernel's name for the internal states
    M = np.zeros((n_steps + 1, n))

    def run():
        x = x0.copy()
        motor = cmds[0].copy()
        t = time.perf_counter()
        integ(x, motor, cmds, DT, body, J, J_inv, rotors, S, I, M)
        rate = n_steps / (time.perf_counter() - t)
        if not np.all(np.isfinite(I)):
            raise RuntimeError("trajectory is not finite")
        return rate

    return run


def time_interleaved(runners):
    """Repeats of several runners, interleaved so that all of them see the same load on the machine.

    ``runners`` maps a name to ``(run, repeats)``; returns name -> list of steps/s.
    """
    rates = {name: [] for name in runners}
    for i in range(max(reps for _, reps in runners.values())):
        for name, (run, reps) in runners.items():
            if i < reps:
                rates[name].append(run())
    return rates


def fmt_rate(r):
    return f"{r / 1e6:8.3f} M" if r >= 1e5 else f"{r / 1e3:8.2f} k"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    args = ap.parse_args(argv)
    if args.quick:
        numba_steps, numba_reps, numpy_steps, numpy_reps = 1_000_000, 3, 5_000, 2
    else:
        numba_steps, numba_reps, numpy_steps, numpy_reps = 3_000_000, 7, 20_000, 3

    import numba
    import numpy as np

    print("nrotor_core plant benchmark" + (" (--quick)" if args.quick else ""))
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}, "
        f"{os.cpu_count()} logical CPUs ({platform.processor() or platform.machine()}); "
        "nothing pinned, cores are shared"
    )
    print()

    bench_startup()  # before this process imports nrotor_core, so it cannot warm the user cache first

    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import numpy_plant as nplant

    import nrotor_core as nc
    from nrotor_core.kernels import plant as kp

    if not agreement(np, nc, kp, nplant):
        print("ABORT: the NumPy reference does not match the Numba kernel; no timings taken.")
        return 1

    veh = nc.load_preset(str(PRESET)).vehicle
    print(f"== plant-only throughput: {veh.n_rotors}-rotor Crazyflie, dt = {DT} s, RK4 + output per step ==")
    make_runner(np, kp, kp.integrate_plant, veh, 1000)()  # compile / load from cache
    rates = time_interleaved(
        {
            "numba": (make_runner(np, kp, kp.integrate_plant, veh, numba_steps), numba_reps),
            "numpy": (make_runner(np, kp, nplant.integrate_plant, veh, numpy_steps), numpy_reps),
        }
    )
    nb, npy = rates["numba"], rates["numpy"]
    # end-to-end wrapper, for reference: validation + allocation of fresh outputs each call
    cmds = np.full((numba_steps, veh.n_rotors), veh.weight / veh.n_rotors)
    e2e = []
    for _ in range(3):
        t = time.perf_counter()
        nc.integrate(veh, np.zeros(12), cmds, DT)
        e2e.append(numba_steps / (time.perf_counter() - t))

    nb_best, nb_med = max(nb), statistics.median(nb)
    np_best, np_med = max(npy), statistics.median(npy)
    ratio_best, ratio_med = nb_best / np_best, nb_med / np_med
    head = f"{'integrator':<40}{'steps':>10}{'reps':>6}{'best':>13}{'median':>13}   (steps/s)"
    print(head)
    print("-" * len(head))
    print(
        f"{'numba kernels.plant.integrate_plant':<40}{numba_steps:>10,}{numba_reps:>6}{fmt_rate(nb_best):>13}{fmt_rate(nb_med):>13}"
    )
    print(
        f"{'numpy benchmarks/numpy_plant.py':<40}{numpy_steps:>10,}{numpy_reps:>6}{fmt_rate(np_best):>13}{fmt_rate(np_med):>13}"
    )
    print(
        f"{'numba nc.integrate (allocates outputs)':<40}{numba_steps:>10,}{3:>6}{fmt_rate(max(e2e)):>13}{fmt_rate(statistics.median(e2e)):>13}"
    )
    print(f"per step: numba {1e9 / nb_best:.0f} ns, numpy {1e6 / np_best:.1f} us (best)")
    print()
    print("== targets ==")
    print(
        f"speed-up over NumPy   {ratio_best:>10,.0f}x best / {ratio_med:,.0f}x median   target >= {TARGET_RATIO:,.0f}x   "
        f"{'PASS' if ratio_best >= TARGET_RATIO else 'MISS'}"
    )
    print(
        f"numba steps/s         {nb_best / 1e6:>10.3f} M best / {nb_med / 1e6:.3f} M median   "
        f"target >= {TARGET_STEPS_PER_S / 1e6:.1f} M   {'PASS' if nb_best >= TARGET_STEPS_PER_S else 'MISS'}"
    )
    print("(PASS/MISS judged on the best repeat; the exit status is 0 either way)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
