"""The engine's runner when a student's code flies: a Python step loop around the compiled pieces.

:class:`StudentRunner` is a :class:`~nrotor_core.runner.LoopRunner` (kicks, scenario events,
crashes, records, rewinds are the runner's, unchanged) whose kernel call is a Python loop over
the plant steps that calls the student's function where the built-in kernel would call its
own code, and the compiled pieces of :mod:`nrotor_core.kernels.stepwise` for everything else:

* ``"controller"``: the student's ``controller`` (or ``outer_controller`` /
  ``inner_controller``) at its declared rate(s), on the global step ``k`` like the built-in
  loops (``k % n == 0``), seeing the 12-state the built-in controllers see (the true state, or
  the estimate when estimation is on) and the believed vehicle (``vehicle_for_controller``:
  mismatch and damage work as for the built-in controllers); the reference plant flies.
* ``"eom"``: the built-in (black-box) controller flies a vehicle whose motion is the student's
  ``state_derivative``: one RK4 step of the 12-state per plant step, with the actuator model
  of the reference plant (saturation, motor lag, efficiency: the thrust produced at each RK4
  stage time) and the same ground. At every history row the student's derivative is compared
  with eq. 2.15 (:func:`~nrotor_core.kernels.stepwise.reference_derivative`) at the same state
  and thrusts: the :attr:`StudentRunner.residuals`.

Which code flies is read from the ``source`` (an :class:`~.session.ExerciseSession`) at every
kernel call, so a reload or a gain change takes effect at the next chunk with the flight kept.
A failed call (:class:`~.loader.ExerciseError`) is handed to ``source.fault`` and becomes a
:class:`~nrotor_core.engine.simulator.PauseRequest`: the engine restores the last step
boundary and pauses.
"""

from __future__ import annotations

import copy
import math
import threading
import types

import numpy as np

from ..engine.simulator import PauseRequest
from ..kernels import closed_loop as kcl
from ..kernels import control as kc
from ..kernels import stepwise as ks
from ..packing import pack
from ..runner import LoopRunner, Records
from .controller_program import controller_steps
from .live_code import (
    CALL_LIMIT_S,
    FIRST_CALL_LIMIT_S,
    CallStats,
    LiveCode,
    checked_call,
    compiled_memory,
    compiled_params,
)
from .loader import ExerciseError
from .params import EomParams, controller_params, gain_values

__all__ = ["ResidualRing", "StudentRunner", "controller_steps", "warm_up"]

THRUSTS_WHAT = "{n} thrust commands [N], one per rotor"
OUTER_WHAT = "4 numbers [f_total, omega_ref_x, omega_ref_y, omega_ref_z] (sec. 4.3.2)"
EOM_WHAT = "12 numbers [p_dot, p_ddot, psi_dot, psi_ddot] (eq. 2.15)"


def _copied(memory):
    """A copy of one function's memory: a plain dict (whatever it holds) or a Numba typed dict."""
    return copy.deepcopy(memory) if isinstance(memory, dict) else memory.copy()


class ResidualRing:
    """The last ``capacity`` rows of ``(t, student - reference)`` (12 columns); one writer, any readers."""

    def __init__(self, capacity: int = 6000):
        self.t = np.zeros(capacity)
        self.r = np.zeros((capacity, 12))
        self.n = 0  # rows written in all
        self._lock = threading.Lock()

    def clear(self) -> None:
        with self._lock:
            self.n = 0

    def add(self, t: float, row: np.ndarray) -> None:
        i = self.n % self.t.shape[0]
        self.t[i] = t
        self.r[i] = row
        self.n += 1

    def read(self, seconds: float | None = None) -> tuple:
        """``(t (K,), residual (K, 12))``, oldest first."""
        with self._lock:
            n, cap = self.n, self.t.shape[0]
            if n <= cap:
                t, r = self.t[:n].copy(), self.r[:n].copy()
            else:
                i = n % cap
                t = np.concatenate([self.t[i:], self.t[:i]])
                r = np.concatenate([self.r[i:], self.r[:i]])
        order = np.argsort(t, kind="stable")  # a rewind may have written an earlier time after a later one
        t, r = t[order], r[order]
        if seconds is not None and len(t):
            keep = t >= t[-1] - seconds
            t, r = t[keep], r[keep]
        return t, r


class StudentRunner(LoopRunner):
    """A :class:`~nrotor_core.runner.LoopRunner` flying a student's code (see the module notes).

    Parameters
    ----------
    packed : Packed
    source
        Has ``flying()`` -> ``{role: (LiveCode or None, gains dict, version)}`` with the roles
        ``"controller"`` and/or ``"eom"`` it flies (both: the student's controller flies the
        student's vehicle), and ``fault(err, t)``.
    """

    def __init__(self, packed, source):
        self.source = source
        self.residuals = ResidualRing()
        self._prepared = None
        self._memory_backup = None  # (memory, outer output) at the boundary the last kernel call started from
        self.flown_how = None  # "compiled" / "Python" of the code flown last
        super().__init__(packed)

    def load(self, packed) -> None:
        super().load(packed)
        self.reset_student()

    def reset_student(self) -> None:
        """A new flight: the student's memory empty, the outer loop's output forgotten."""
        self.memory: dict = {}
        self.outer_output = None
        self._memory_backup = None
        self.residuals.clear()
        self._prepared = None

    # ------------------------------------------------------------------ rewinding the student's memory
    def _keep_memory(self) -> None:
        """Copy the student's memory at the boundary a kernel call starts from: a call that fails,
        a crash replayed to its last finite step, or the probe of that step's row go back to it."""
        self._memory_backup = ({name: _copied(mem) for name, mem in self.memory.items()},
                               None if self.outer_output is None else self.outer_output.copy())  # fmt: skip

    def _restore_memory(self) -> None:
        if self._memory_backup is not None:
            memory, outer = self._memory_backup
            self.memory = {name: _copied(mem) for name, mem in memory.items()}
            self.outer_output = None if outer is None else outer.copy()

    def restore(self, records=None) -> None:
        """Back to the last kernel call's starting boundary, the student's memory with it (a
        failed call must not leave its integrators half-updated for the flight that resumes)."""
        super().restore(records)
        self._restore_memory()

    def _rewind_to_finite(self, k_good: int, records) -> None:
        super()._rewind_to_finite(k_good, records)
        self._restore_memory()  # the probe of the last row ran the controller once more on copies

    # ------------------------------------------------------------------ what flies
    def _prepare(self) -> dict:
        """``{role: prepared}`` for the code, gains and configuration flying now (see :meth:`_prepare_role`)."""
        flying = self.source.flying()
        p = self.packed
        key = tuple((role, id(code), version) for role, (code, _g, version) in sorted(flying.items())) + (p.version,)
        prep = self._prepared
        if prep is not None and prep[0] == key:
            return prep[1]
        roles = {}
        for role, (code, gains, _version) in flying.items():
            if code is None:
                raise PauseRequest("no valid student code is loaded: fix the file and save it")
            roles[role] = self._prepare_role(code, gains)
        self._prepared = (key, roles)
        self.flown_how = "compiled" if all(r[0].is_compiled for r in roles.values()) else "Python"
        return roles

    def _prepare_role(self, code, gains) -> tuple:
        """``(code, calls, params, steps between calls, call stats)`` of one student file."""
        p = self.packed
        compiled = code.is_compiled
        if code.kind == "controller":
            params = controller_params(p.preset.vehicle_for_controller, gain_values(code.gains, gains))
        else:
            body, J, J_inv, rotors = p.setup.plant
            layout = np.ascontiguousarray(rotors[:, :3].T)  # C order: the type Numba compiled for
            params = EomParams(float(body[0]), float(body[1]), _frozen(J), _frozen(J_inv), _frozen(layout))
        if compiled:
            params = compiled_params(params)
        names = tuple(code.functions)
        for name in names:  # the memory carries over a reload; its kind follows the code
            mem = self.memory.get(name, {})
            if compiled and isinstance(mem, dict):
                self.memory[name] = compiled_memory(mem)
            elif not compiled and not isinstance(mem, dict):
                self.memory[name] = {k: float(v) for k, v in mem.items()}
            else:
                self.memory[name] = mem
        dt = p.dt
        first = FIRST_CALL_LIMIT_S if compiled else CALL_LIMIT_S
        if code.kind == "controller":
            periods = ({"controller": code.rates["RATE_HZ"]} if code.architecture == "single" else
                       {"outer_controller": code.rates["OUTER_RATE_HZ"],
                        "inner_controller": code.rates["INNER_RATE_HZ"]})  # fmt: skip
            every = {n: controller_steps(hz, dt) for n, hz in periods.items()}
            stats = {n: CallStats(n, every[n] * dt, f"{1.0 / (every[n] * dt):.4g} Hz", first) for n in every}
        else:
            every = {}
            stats = {n: CallStats(n, dt / 4.0, f"4 calls per {dt * 1e3:g} ms plant step", first) for n in names}
        return code, code.calls(), params, every, stats

    # ------------------------------------------------------------------ the kernel
    def _kernel(self, x, motor, cmd, mem, emem, k0, m, records, every, status) -> int:
        roles = self._prepare()
        self._keep_memory()
        try:
            return self._fly(roles.get("controller"), roles.get("eom"), x, motor, cmd, mem, emem, k0, m, records,
                             every, status)  # fmt: skip
        except ExerciseError as err:
            t = getattr(self, "_t_now", k0 * self.packed.dt)
            self.source.fault(err, t)
            raise PauseRequest(f"t = {t:.4g} s: {err}") from None

    def _controller_step(self, ctrl, k, t, meas, ref, cmd, mem, rotors, n) -> None:
        """The student controller's calls due at step ``k`` (``cmd`` and the internals' slots written)."""
        code, calls, params, steps, stats = ctrl
        src = code.source
        memory = self.memory
        if code.architecture == "single":
            if k % steps["controller"] == 0:
                seen = meas[:12].copy()
                cmd[:] = checked_call(calls["controller"], "controller", (t, seen, ref.copy(), params,
                                      memory["controller"]), (n,), source=src, what=THRUSTS_WHAT.format(n=n),
                                      stats=stats["controller"],
                                      shown=lambda: {"t": t, "full_state": seen, "reference": ref})  # fmt: skip
                ks.command_wrench(cmd, rotors, mem)
            return
        if k % steps["outer_controller"] == 0 or self.outer_output is None:
            seen = meas[:12].copy()
            out = checked_call(calls["outer_controller"], "outer_controller", (t, seen, ref.copy(), params,
                               memory["outer_controller"]), (4,), source=src, what=OUTER_WHAT,
                               stats=stats["outer_controller"],
                               shown=lambda: {"t": t, "full_state": seen, "reference": ref})  # fmt: skip
            self.outer_output = out.copy()
            mem[kc.M_OMEGA_REF : kc.M_OMEGA_REF + 3] = out[1:4]
        if k % steps["inner_controller"] == 0:
            seen = meas[:12].copy()
            oo = self.outer_output
            cmd[:] = checked_call(calls["inner_controller"], "inner_controller", (t, seen, oo.copy(), params,
                                  memory["inner_controller"]), (n,), source=src, what=THRUSTS_WHAT.format(n=n),
                                  stats=stats["inner_controller"],
                                  shown=lambda: {"t": t, "full_state": seen, "outer_output": oo})  # fmt: skip
            ks.command_wrench(cmd, rotors, mem)

    @staticmethod
    def _derivative(eom):
        """``f(s, thrusts) -> (12,)``: the student's equations of motion, checked."""
        code, calls, params, _steps, stats = eom
        src = code.source
        if code.architecture == "all-in-one":
            f, st = calls["state_derivative"], stats["state_derivative"]

            def derivative(s, thrusts):
                return checked_call(f, "state_derivative", (s, thrusts, params), (12,), source=src, what=EOM_WHAT,
                                    stats=st, shown=lambda: {"full_state": s, "thrusts": thrusts})  # fmt: skip

            return derivative
        ft, fr = calls["translation"], calls["rotation"]
        st_t, st_r = stats["translation"], stats["rotation"]

        def blocks(s, thrusts):
            shown = lambda: {"full_state": s, "thrusts": thrusts}  # noqa: E731
            a = checked_call(ft, "translation", (s.copy(), thrusts.copy(), params), (3,), source=src,
                             what="3 numbers p_ddot (eq. 2.5)", stats=st_t, shown=shown)  # fmt: skip
            b = checked_call(fr, "rotation", (s.copy(), thrusts, params), (3,), source=src,
                             what="3 numbers psi_ddot (eq. 2.14)", stats=st_r, shown=shown)  # fmt: skip
            return np.concatenate((s[3:6], a, s[9:12], b))

        return blocks

    def _fly(self, ctrl, eom, x, motor, cmd, mem, emem, k0, m, records, every, status) -> int:
        """``m`` plant steps from ``k0``: the student's controller (``ctrl``) or the built-in one, the
        student's equations of motion (``eom``) or the reference plant; as the closed-loop kernel."""
        p = self.packed
        dt = p.dt
        body, J, J_inv, rotors = p.setup.plant
        c = p.setup.ctrl
        ref_s, ref_w = p.setup.ref
        ground, est = p.setup.ground, p.setup.est
        n = rotors.shape[0]
        state, meas, ref = np.empty(12), np.empty(kc.N_MEAS), np.empty(4)
        hold = ctrl is None and mem.shape[0] >= kcl.N_LOOP_MEM  # the built-in loop's attitude reference
        att = np.array(mem[kcl.M_ATT_REF : kcl.M_ATT_REF + 3]) if hold else np.full(3, math.nan)
        if ctrl is not None and ctrl[0].architecture == "single":
            mem[kc.M_OMEGA_REF : kc.M_OMEGA_REF + 3] = math.nan  # one loop: no body-rate reference
        scratch, target, work = np.empty(n), np.empty(n), np.empty((5, 13))
        thr, refd = np.empty((3, n)), np.empty(12)
        rec = records.tails()
        cap = rec[0].shape[0]
        if eom is not None:
            derivative = self._derivative(eom)
            mass, g, layout = float(body[0]), float(body[1]), np.ascontiguousarray(rotors[:, :3].T)
        h2, h6 = 0.5 * dt, dt / 6.0
        rows = 0
        try:
            for j in range(m):
                k = k0 + j
                t = k * dt
                self._t_now = t
                if not ks.sense(k, dt, x, motor, body, rotors, ref_s, ref_w, est, emem, state, meas, ref):
                    status[0], status[1], status[2] = kcl.CRASH_NONFINITE, t, kcl.NONFINITE_ESTIMATE
                    return rows
                if ctrl is not None:
                    self._controller_step(ctrl, k, t, meas, ref, cmd, mem, rotors, n)
                elif not ks.builtin_control(k, meas, ref, c.cs, c.pid, c.lqr, c.Jc, c.alloc, c.n_inner, c.n_outer,
                                            c.h_inner, c.h_outer, mem, cmd, att, scratch):  # fmt: skip
                    status[0], status[1], status[2] = kcl.CRASH_NONFINITE, t, kcl.NONFINITE_OUTPUT
                    return rows
                recorded = k % every == 0 and rows < cap
                if recorded:
                    ks.record(rows, t, state, meas, ref, cmd, motor, rotors, mem, x, att, *rec)
                    rows += 1
                if eom is None:
                    ok = ks.plant_step(x, motor, cmd, dt, body, J, J_inv, rotors, work, target, ground, status, t + dt)
                else:
                    ks.stage_thrusts(motor, cmd, dt, body, rotors, target, thr)
                    s = state.copy()
                    f0, f1, f2 = thr[0].copy(), thr[1].copy(), thr[2].copy()
                    k1 = derivative(s.copy(), f0)
                    if recorded:
                        ks.reference_derivative(s, f0, mass, g, J, J_inv, layout, refd)
                        self.residuals.add(t, k1 - refd)
                    k2 = derivative(s + h2 * k1, f1)
                    k3 = derivative(s + h2 * k2, f1.copy())
                    k4 = derivative(s + dt * k3, f2)
                    new = s + h6 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                    ok = ks.finish_student_step(new, x, motor, target, dt, body, ground, status, t + dt)
                if not ok:
                    if status[0] != kcl.CRASH_NONFINITE and rows < cap:
                        ks.crash_state(x, est, state, meas)
                        ks.record(rows, t + dt, state, meas, ref, cmd, motor, rotors, mem, x, att, *rec)
                        rows += 1
                    return rows
            return rows
        finally:
            if hold:
                mem[kcl.M_ATT_REF : kcl.M_ATT_REF + 3] = att


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class _WarmUpSource:
    """A stand-in student: hover thrusts, and a vehicle that keeps its velocity (warm-up only)."""

    def __init__(self, kind: str):
        self.kind = kind
        module = types.ModuleType("nrotor_warm_up")
        module.__file__ = "<warm-up>"
        if kind == "controller":

            def controller(t, full_state, reference, params, memory):
                return np.array(params.hover_thrusts)

            self.code = LiveCode(kind, "<warm-up>", module, {"controller": controller}, "single", {"RATE_HZ": 500.0})
        else:

            def state_derivative(full_state, thrusts, params):
                return np.concatenate((full_state[3:6], np.zeros(3), full_state[9:12], np.zeros(3)))

            self.code = LiveCode(kind, "<warm-up>", module, {"state_derivative": state_derivative}, "all-in-one")

    def flying(self):
        return {self.kind: (self.code, {}, 0)}

    def fault(self, err, t):
        raise err


def warm_up(preset) -> None:
    """Compile (first start) or load (from the cache) the pieces of :mod:`~nrotor_core.kernels.stepwise`:
    a few steps of each kind on ``preset``, outside any engine."""
    packed = pack(preset, record_every=1)
    ks.crash_state(packed.setup.x0.copy(), packed.setup.est, np.empty(12), np.empty(kc.N_MEAS))  # no crash flown here
    for kind in ("controller", "eom"):
        runner = StudentRunner(packed, _WarmUpSource(kind))
        runner.advance(4, Records(8, packed.n_rotors))
