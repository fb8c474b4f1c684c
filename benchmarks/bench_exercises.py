"""Benchmark of student code in the real-time engine (issue 16); a measurement, not a test.

The Crazyflie preset (1 kHz plant) flown in an :class:`~nrotor_core.engine.Engine` five ways,
one after the other in the same run:

* ``built-in``: the lab's own closed-loop kernel (the baseline);
* ``python controller``: a student PID cascade at 500 Hz (position, attitude, body rates and
  the allocation of eq. 4.9, written with NumPy), as plain Python;
* ``compiled controller``: the same file compiled by Numba (``ExerciseSession(compile=True)``);
* ``python EOM``: a student's eq. 2.15 (NumPy) as the vehicle, 4 calls per plant step (RK4),
  flown by the built-in controller, with the residual against eq. 2.15 at every history row;
* ``compiled EOM``: the same file compiled by Numba;
* ``python both`` / ``compiled both``: the student's controller flying the student's equations
  of motion (``nrotor-lab --controller FILE --eom FILE``).

For each: the real-time factor and the p50 / p99 chunk lateness at 1x over ``--seconds`` of wall
time (the engine's counters, reset after a 1 s settling), the engine thread's CPU per wall
second, and the unpaced throughput: plant steps per wall second and per CPU second of
``engine.step(n)`` with no clock, the latter's ratio to the built-in kernel's, and the share of
one core a real-time flight at 1 kHz needs (1000 / steps per CPU second: below 100 % it keeps
real time on a core of its own; the paced figures say whether it did on the machine as loaded). Targets: real-time factor within 1 % of 1.0 and p99
lateness < 5 ms for the Python cases. The load average is printed with the figures (the box
is shared). Run from the repository root::

    python3 benchmarks/bench_exercises.py               # 20 s per case
    python3 benchmarks/bench_exercises.py --seconds 10
    python3 benchmarks/bench_exercises.py --nice -10    # the engine thread first (needs privileges)
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import nrotor_core as nc
from nrotor_core.engine import Engine
from nrotor_core.exercises.session import ExerciseSession
from nrotor_core.exercises.student_runner import warm_up
from nrotor_core.exercises.watchdog import watchdog

PRESET = ROOT / "presets" / "crazyflie2.yaml"
UNPACED_STEPS = 4000

CONTROLLER = """
import math
import numpy as np

RATE_HZ = 500.0
PARAMS = {
    "kp_xy": (10.0, 0.0, 50.0, "1/s^2"), "kd_xy": (5.0, 0.0, 30.0, "1/s"),
    "kp_z": (64.0, 0.0, 200.0, "1/s^2"), "ki_z": (24.0, 0.0, 200.0, "1/s^3"), "kd_z": (12.0, 0.0, 50.0, "1/s"),
    "kp_att": (10.0, 0.0, 50.0, "1/s"), "kp_yaw": (6.0, 0.0, 30.0, "1/s"), "kp_rate": (80.0, 0.0, 400.0, "1/s"),
}


def controller(t, full_state, reference, params, memory):
    h = 1.0 / RATE_HZ
    roll, pitch, yaw = full_state[6], full_state[7], full_state[8]
    c, s = math.cos(yaw), math.sin(yaw)
    ex0, ey0 = reference[0] - full_state[0], reference[1] - full_state[1]
    ex, ey = c * ex0 + s * ey0, -s * ex0 + c * ey0
    vx, vy = c * full_state[3] + s * full_state[4], -s * full_state[3] + c * full_state[4]
    ez = reference[2] - full_state[2]
    memory["int_z"] = memory.get("int_z", 0.0) + ez * h
    a_z = params.kp_z * ez + params.ki_z * memory["int_z"] - params.kd_z * full_state[5]
    g = params.g
    pitch_ref = min(0.5, max(-0.5, math.atan((params.kp_xy * ex - params.kd_xy * vx) / g)))
    roll_ref = min(0.5, max(-0.5, -math.atan((params.kp_xy * ey - params.kd_xy * vy) / g)))
    e_yaw = (reference[3] - yaw + math.pi) % (2.0 * math.pi) - math.pi
    omega_ref = np.array([params.kp_att * (roll_ref - roll), params.kp_att * (pitch_ref - pitch),
                          params.kp_yaw * e_yaw])
    dr, dp, dy = full_state[9], full_state[10], full_state[11]
    omega = np.array([dr - math.sin(pitch) * dy,
                      math.cos(roll) * dp + math.sin(roll) * math.cos(pitch) * dy,
                      -math.sin(roll) * dp + math.cos(roll) * math.cos(pitch) * dy])
    tau = params.inertia @ (params.kp_rate * (omega_ref - omega))
    f_total = params.mass * (g + a_z) / max(math.cos(roll) * math.cos(pitch), 0.5)
    x, y, cc = params.layout[0], params.layout[1], params.layout[2]
    M = np.vstack((np.ones(x.shape[0]), y, -x, cc)) * params.efficiency
    wrench = np.array([f_total - params.mass * g, tau[0], tau[1], tau[2]])
    return params.hover_thrusts + np.linalg.pinv(M) @ wrench
"""

EOM = """
import math
import numpy as np


def state_derivative(full_state, thrusts, params):
    roll, pitch, yaw = full_state[6], full_state[7], full_state[8]
    dr, dp, dy = full_state[9], full_state[10], full_state[11]
    cg, sg = math.cos(roll), math.sin(roll)
    cb, sb = math.cos(pitch), math.sin(pitch)
    ca, sa = math.cos(yaw), math.sin(yaw)
    R = np.array([[ca * cb, ca * sb * sg - sa * cg, ca * sb * cg + sa * sg],
                  [sa * cb, sa * sb * sg + ca * cg, sa * sb * cg - ca * sg],
                  [-sb, cb * sg, cb * cg]])
    p_ddot = R @ np.array([0.0, 0.0, np.sum(thrusts)]) / params.mass - np.array([0.0, 0.0, params.g])
    tau = np.array([np.sum(thrusts * params.layout[1]), -np.sum(thrusts * params.layout[0]),
                    np.sum(thrusts * params.layout[2])])
    T = np.array([[1.0, 0.0, -sb], [0.0, cg, sg * cb], [0.0, -sg, cg * cb]])
    T_inv = np.array([[1.0, sg * sb / cb, cg * sb / cb], [0.0, cg, -sg], [0.0, sg / cb, cg / cb]])
    T_dot = np.array([[0.0, 0.0, -cb * dp], [0.0, -sg * dr, cg * cb * dr - sg * sb * dp],
                      [0.0, -cg * dr, -sg * cb * dr - cg * sb * dp]])
    psi_dot = full_state[9:12]
    omega = T @ psi_dot
    h = params.inertia @ omega
    gyro = np.array([omega[1] * h[2] - omega[2] * h[1], omega[2] * h[0] - omega[0] * h[2],
                     omega[0] * h[1] - omega[1] * h[0]])
    omega_dot = params.inertia_inv @ (tau - gyro)
    psi_ddot = T_inv @ (omega_dot - T_dot @ psi_dot)
    out = np.empty(12)
    out[0:3] = full_state[3:6]
    out[3:6] = p_ddot
    out[6:9] = psi_dot
    out[9:12] = psi_ddot
    return out
"""


def _loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "n/a"


def paced(engine, seconds: float) -> dict:
    """Real time at 1x: the engine's counters over ``seconds`` after 1 s of settling."""
    engine.start()
    time.sleep(1.0)
    engine.reset_counters()
    w0 = time.perf_counter()
    t0 = engine.snapshot().t
    time.sleep(seconds)
    w1 = time.perf_counter()
    c = engine.counters
    t1 = engine.snapshot().t
    status = engine.status
    engine.stop()
    return {"rtf": (t1 - t0) / (w1 - w0), "p50": c.lateness_p50, "p99": c.lateness_p99, "lmax": c.lateness_max,
            "cpu": c.cpu_fraction, "realigned": c.realigned, "status": status}  # fmt: skip


def unpaced(engine) -> tuple:
    """``(plant steps per wall second, per CPU second of this thread)`` of ``engine.step`` without a
    clock (no thread: the steps run in the calling thread). The CPU figure hardly depends on the
    machine's load: its inverse is the share of one core a real-time flight needs."""
    engine.step(200)
    w0, c0 = time.perf_counter(), time.thread_time()
    done = engine.step(UNPACED_STEPS)
    return done / (time.perf_counter() - w0), done / (time.thread_time() - c0)


def _session(kind, path, preset, compiled: bool, eom=None, nice=None):
    s = ExerciseSession(kind, path, preset, compile=compiled, history_seconds=30.0, eom=eom, priority=nice)
    if compiled:
        end = time.monotonic() + 120.0
        while any(st.how != "compiled" for st in s.statuses()) and time.monotonic() < end:
            time.sleep(0.1)
    return s


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="wall time at 1x per case")
    ap.add_argument("--nice", type=int, default=None,
                    help="nice value for the engine thread (Engine(priority=...); below 0 needs privileges)")  # fmt: skip
    args = ap.parse_args(argv)
    preset = nc.load_preset(PRESET)
    warm_up(preset)
    tmp = Path(tempfile.mkdtemp(prefix="nrotor-bench-"))
    ctrl, eom = tmp / "bench_controller.py", tmp / "bench_eom.py"
    ctrl.write_text(textwrap.dedent(CONTROLLER))
    eom.write_text(textwrap.dedent(EOM))

    def cases():
        nice = args.nice
        yield "built-in", "-", lambda: Engine(preset, history_seconds=30.0, priority=nice)
        for compiled in (False, True):
            label = "compiled" if compiled else "python"
            yield f"{label} controller", "", lambda c=compiled: _session("controller", ctrl, preset, c, nice=nice)
            yield f"{label} EOM", "", lambda c=compiled: _session("eom", eom, preset, c, nice=nice)
            yield f"{label} both", "", lambda c=compiled: _session("controller", ctrl, preset, c, eom=eom, nice=nice)

    rows = []
    for name, _how, make in cases():
        print(f"  {name} ...", end=" ", flush=True)
        obj = make()
        engine = obj.engine if isinstance(obj, ExerciseSession) else obj
        how = ("; ".join(st.how_text for st in obj.statuses()) if isinstance(obj, ExerciseSession) else
               "the closed-loop kernel")  # fmt: skip
        rate, cpu_rate = unpaced(engine)
        engine.reset()
        p = paced(engine, args.seconds)
        if isinstance(obj, ExerciseSession):
            err = obj.error
            obj.stop()
            if err:
                how += f" (ERROR: {err})"
        rows.append((name, rate, cpu_rate, p, how))
        print(f"done ({p['status']})")

    base = rows[0][2]
    print()
    print(f"Crazyflie, 1 kHz plant, 1x for {args.seconds:g} s per case; {os.cpu_count()} cores; Python "
          f"{sys.version.split()[0]}; engine thread nice value: {'unchanged' if args.nice is None else args.nice}; "
          f"load average at the end: {_loadavg()}; watchdog fired {watchdog.fired} times")  # fmt: skip
    print("RTF, lateness, CPU %: paced at 1x in the engine's thread; steps/s: unpaced, per wall second and per CPU")
    print("second; 'core at 1x' = 1000 / (steps per CPU s): the share of one core a 1 kHz real-time flight needs")
    print(f"{'case':<22}{'RTF':>8}{'p50 ms':>9}{'p99 ms':>9}{'max ms':>9}{'CPU %':>7}{'steps/s':>10}{'/CPU s':>10}"
          f"{'vs built-in':>12}{'core at 1x':>11}  RTF within 1 %, p99 < 5 ms")  # fmt: skip
    print("-" * 132)
    for name, rate, cpu_rate, p, how in rows:
        ok = abs(p["rtf"] - 1.0) <= 0.01 and p["p99"] < 5e-3
        print(f"{name:<22}{p['rtf']:>8.4f}{p['p50'] * 1e3:>9.3f}{p['p99'] * 1e3:>9.3f}{p['lmax'] * 1e3:>9.2f}"
              f"{p['cpu'] * 100:>7.1f}{rate:>10.0f}{cpu_rate:>10.0f}{cpu_rate / base:>11.4f}x{1000.0 / cpu_rate:>10.1%}"
              f"  {'PASS' if ok else 'MISS'}  {how[:44]}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
