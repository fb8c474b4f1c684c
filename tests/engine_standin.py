"""A small stand-in for :class:`nrotor_core.engine.Engine`, used by the dashboard tests only
while the real engine is not there yet (``tests/test_dashboard.py`` prefers the real one).

It follows the interface contract in ``nrotor_core/engine.py`` closely enough for the
dashboard: a thread runs the closed-loop Numba kernel in chunks paced to the wall clock,
``submit`` validates and packs in the caller's thread and swaps at a chunk boundary, and
``snapshot``/``history`` return copies. Kicks are applied as velocity / body-rate impulses
at the next chunk (an approximation the real engine does properly). Not shipped.
"""

from __future__ import annotations

import copy
import threading
import time
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

import nrotor_core as nc
from nrotor_core.kernels import closed_loop as kcl
from nrotor_core.kernels import plant as kp
from nrotor_core.simulation import crash_from_status, setup_loop

CHUNK_S = 0.004
RECORD_EVERY = 5


@dataclass
class Snapshot:
    t: float
    state: np.ndarray
    quaternion: np.ndarray
    body_rates: np.ndarray
    reference: np.ndarray
    commands: np.ndarray
    thrusts: np.ndarray
    saturated: np.ndarray
    internals: np.ndarray
    integrators: np.ndarray
    config_version: int
    status: str
    crash: str | None
    speed: float
    rtf: float


@dataclass
class Event:
    t: float
    kind: str
    text: str


@dataclass
class Counters:
    steps: int = 0
    chunks: int = 0
    overruns: int = 0
    rtf: float = 0.0
    lateness_p50: float = 0.0
    lateness_p99: float = 0.0


class Change:
    def __init__(self, version):
        self.version = version
        self._done = threading.Event()

    def wait(self, timeout=None) -> bool:
        return self._done.wait(timeout)


def _merge(base, patch):
    out = dict(base)
    for k, v in patch.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else copy.deepcopy(v)
    return out


class StandInEngine:
    def __init__(self, preset, history_seconds=30.0):
        self._lock = threading.RLock()
        self._wake = threading.Condition(self._lock)
        self._preset = preset
        self._latest = preset
        self._version = 0
        self._submitted = 0
        self._pending = None
        self._speed = 1.0
        self._status = "paused"
        self._run = False
        self._stop = False
        self._thread = None
        self._kick = None
        self._saved_eff = {}
        self.events = []
        self.counters = Counters()
        n_hist = int(history_seconds / (preset.simulation.dt * RECORD_EVERY)) + 1
        self._hist = deque(maxlen=n_hist)
        self._init_state(preset)

    # ------------------------------------------------------------- internals
    def _init_state(self, preset, start=None):
        sim = preset.simulation if start is None else replace(preset.simulation, start=start)
        self._setup = setup_loop(preset, simulation=sim)
        s = self._setup
        self._x, self._motor, self._cmd, self._mem = s.x0.copy(), s.motor0.copy(), s.cmd0.copy(), s.mem0.copy()
        self._k = 0
        self._crash = None
        self._status_arr = np.zeros(3)
        self._hist.clear()
        self._snap = None
        self._run_steps(1, record=True, advance=False)

    def _run_steps(self, n, record=True, advance=True):
        s = self._setup
        c = s.ctrl
        nr = self._motor.size
        rows = n + 2
        rec = (np.zeros(rows), np.zeros((rows, 12)), np.zeros((rows, 4)), np.zeros((rows, nr)),
               np.zeros((rows, nr)), np.zeros((rows, kcl.N_AUX)))  # fmt: skip
        if self._kick is not None:
            f, tau, _ = self._kick
            m = self._preset.vehicle.mass
            self._x[3:6] += np.asarray(f) * 0.05 / m
            self._x[10:13] += self._preset.vehicle.inertia_inv @ np.asarray(tau) * 0.05
            self._kick = None
        x_before = self._x.copy()
        r = kcl.closed_loop(self._x, self._motor, self._cmd, self._mem, self._k, n if advance else 0, s.dt,
                            *s.plant, c.cs, c.pid, c.lqr, c.Jc, c.alloc, c.n_inner, c.n_outer, c.h_inner,
                            c.h_outer, s.ref[0], s.ref[1], s.ground, 1, *rec, self._status_arr)  # fmt: skip
        if advance:
            self._k += n if self._status_arr[0] == 0 else max(r - 1, 0)
        t, states, refs, cmds, thrusts, aux = rec
        if not advance:
            state = np.empty(12)
            kp.state_from_internal(x_before, state)
            ref = np.empty(4)
            from nrotor_core.kernels.reference import reference_at

            reference_at(s.ref[0], s.ref[1], 0.0, ref)
            rows_it = [(0.0, state, ref, self._cmd.copy(), self._motor * s.plant[3][:, 5], self._mem[21:28].copy())]
        else:
            rows_it = [(t[i], states[i], refs[i], cmds[i], thrusts[i], aux[i]) for i in range(r)
                       if (self._k - n + i) % RECORD_EVERY == 0]  # fmt: skip
        for row in rows_it:
            tt, st, rf, cm, th, ax = row
            xi = np.empty(kp.N_X)
            kp.internal_from_state(st, xi)
            self._hist.append((tt, st.copy(), rf.copy(), cm.copy(), th.copy(), ax.copy(), xi[10:13].copy()))
        if self._status_arr[0] != 0 and self._crash is None:
            self._crash = crash_from_status(self._status_arr, self._preset.simulation).reason
            self._status = "crashed"
            self._run = False
            self.events.append(Event(self.t, "crash", self._crash))
        self._make_snapshot(refs[r - 1] if advance and r else None)

    def _make_snapshot(self, ref=None):
        s = self._setup
        state = np.empty(12)
        kp.state_from_internal(self._x, state)
        if ref is None:
            ref = self._hist[-1][2] if self._hist else np.zeros(4)
        rot = s.plant[3]
        thrust = self._motor * rot[:, 5]
        self._snap = Snapshot(
            t=self.t, state=state, quaternion=self._x[6:10].copy(), body_rates=self._x[10:13].copy(),
            reference=np.asarray(ref).copy(), commands=self._cmd.copy(), thrusts=thrust,
            saturated=(self._cmd > rot[:, 4] + 1e-12) | (self._cmd < rot[:, 3] - 1e-12),
            internals=self._mem[21:28].copy(), integrators=self._mem[0:9].copy(),
            config_version=self._version, status=self._status, crash=self._crash,
            speed=self._speed, rtf=self.counters.rtf)  # fmt: skip

    def _apply_pending(self):
        if self._pending is None:
            return
        preset, setup, change = self._pending
        self._pending = None
        n_old = self._motor.size
        self._preset = preset
        self._setup = setup
        if setup.motor0.size != n_old:
            self._motor, self._cmd = setup.motor0.copy(), setup.cmd0.copy()
        self._version = change.version
        change._done.set()

    def _loop(self):
        dt = self._preset.simulation.dt
        n = max(1, int(round(CHUNK_S / dt)))
        wall0, sim0, rtf_w, rtf_s = time.perf_counter(), self.t, time.perf_counter(), self.t
        while True:
            with self._lock:
                if self._stop:
                    return
                self._apply_pending()
                if not self._run:
                    self._wake.wait(0.05)
                    wall0, sim0 = time.perf_counter(), self.t
                    rtf_w, rtf_s = wall0, sim0
                    continue
                target = sim0 + (time.perf_counter() - wall0) * self._speed
                if self.t < target:
                    self._run_steps(n)
                    self.counters.steps += n
                    self.counters.chunks += 1
                    behind = target - self.t
                    if behind > 0.25 * self._speed:  # too far behind: give up on catching up
                        wall0, sim0 = time.perf_counter(), self.t
                        self.counters.overruns += 1
                    now = time.perf_counter()
                    if now - rtf_w > 0.5:
                        self.counters.rtf = (self.t - rtf_s) / (now - rtf_w)
                        rtf_w, rtf_s = now, self.t
                    continue
            time.sleep(min(0.002, max(0.0, (self.t - target) / self._speed)))

    # ---------------------------------------------------------------- contract
    @property
    def t(self):
        return self._k * self._setup.dt

    def start(self):
        self._run, self._status = True, "running"
        self._thread = threading.Thread(target=self._loop, name="standin-engine", daemon=True)
        self._thread.start()

    def pause(self):
        with self._lock:
            self._run = False
            if self._status == "running":
                self._status = "paused"
            self._make_snapshot()

    def resume(self):
        with self._lock:
            if self._status != "crashed":
                self._run, self._status = True, "running"
            self._wake.notify_all()

    def step(self, n=1):
        with self._lock:
            self._apply_pending()
            if self._status != "crashed":
                self._run_steps(int(n))

    def reset(self, start=None):
        with self._lock:
            self._apply_pending()
            self._init_state(self._preset, start)
            self._status = "running" if self._run else "paused"
            self.events.append(Event(0.0, "reset", "reset"))
            self._make_snapshot()

    def set_speed(self, speed):
        if not 0.1 <= speed <= 10.0:
            raise nc.PresetError(f"speed must be in [0.1, 10], got {speed:g}")
        with self._lock:
            self._speed = float(speed)

    def submit(self, patch):
        with self._lock:
            base = self._latest.to_dict()
        preset = nc.preset_from_dict(_merge(base, patch))
        return self.submit_preset(preset)

    def submit_preset(self, preset):
        setup = setup_loop(preset)
        with self._lock:
            self._submitted = max(self._submitted, self._version) + 1
            change = Change(self._submitted)
            self._latest = preset
            self._pending = (preset, setup, change)
            if not self._run:
                self._apply_pending()
                self._make_snapshot()
            return change

    def load_preset(self, preset):
        setup_loop(preset)
        with self._lock:
            self._pending = None
            self._latest = self._preset = preset
            self._submitted = self._version = max(self._submitted, self._version) + 1
            self._init_state(preset)
            if self._status == "crashed":
                self._status = "running"
                self._run = True
            self._make_snapshot()

    def kick(self, force=(0, 0, 0), torque=(0, 0, 0), duration=0.05):
        with self._lock:
            self._kick = (force, torque, duration)
            self.events.append(Event(self.t, "kick", f"force {force} N, torque {torque} N m"))

    def _vehicle_change(self, vehicle, pin):
        p = self._latest
        model = dict(p.controller.model)
        for k, v in pin.items():
            model.setdefault(k, v)
        self.submit_preset(p.replace(vehicle=vehicle, controller=replace(p.controller, model=model)))

    def set_rotor_efficiency(self, i, value):
        v = self._latest.vehicle
        self._vehicle_change(v.with_rotor(i, efficiency=value), {"efficiency": [float(e) for e in v.efficiency]})

    def fail_rotor(self, i):
        v = self._latest.vehicle
        self._saved_eff[i] = v.rotors[i].efficiency or 1.0
        self.set_rotor_efficiency(i, 0.0)

    def repair_rotor(self, i):
        self.set_rotor_efficiency(i, self._saved_eff.pop(i, 1.0))

    def add_mass(self, dm):
        v = self._latest.vehicle
        self._vehicle_change(v.replace(mass=v.mass + dm), {"mass": v.mass})

    def snapshot(self):
        with self._lock:
            return self._snap

    def history(self, seconds=None):
        with self._lock:
            rows = list(self._hist)
        if seconds is not None and rows:
            t_end = rows[-1][0]
            rows = [r for r in rows if r[0] >= t_end - seconds]
        if not rows:
            n = self._motor.size
            return {"t": np.zeros(0), "states": np.zeros((0, 12)), "references": np.zeros((0, 4)),
                    "commands": np.zeros((0, n)), "thrusts": np.zeros((0, n)), "internals": np.zeros((0, 7)),
                    "body_rates": np.zeros((0, 3))}  # fmt: skip
        cols = list(zip(*rows))
        return {"t": np.array(cols[0]), "states": np.array(cols[1]), "references": np.array(cols[2]),
                "commands": np.array(cols[3]), "thrusts": np.array(cols[4]), "internals": np.array(cols[5]),
                "body_rates": np.array(cols[6])}  # fmt: skip

    @property
    def preset(self):
        return self._latest

    @property
    def config_version(self):
        return self._version

    @property
    def status(self):
        return self._status

    def stop(self, timeout=2.0):
        with self._lock:
            self._stop = True
            self._wake.notify_all()
        if self._thread is not None:
            self._thread.join(timeout)
        self._status = "stopped"
