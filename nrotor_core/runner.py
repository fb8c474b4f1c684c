"""The one loop runner: kernel calls, kicks, scenario playback and records of a flight.

:func:`nrotor_core.simulation.simulate` and the real-time engine (:mod:`nrotor_core.engine`)
both fly through a :class:`LoopRunner`, so a flight is the same step for step whatever
the caller asks for at a time: ``advance(n)`` cuts the ``n`` steps itself at every step
where something happens, and nothing happens anywhere else.

**Steps.** Step ``k`` is the plant step from ``k dt`` to ``(k + 1) dt``; a *boundary*
``k`` is the instant before it. The kernel (:func:`nrotor_core.kernels.closed_loop.closed_loop`)
keeps ``k`` global, so the controllers' ``k % n`` decimation and the rows recorded at
``k % record_every == 0`` never depend on how the steps were cut.

**Kicks** (:class:`Kick`: a force ``F`` [N, inertial] and a torque ``tau`` [N m, body]
over ``d`` [s]) are an impulse spread over ``n = max(1, round(d / dt))`` plant steps,
fixed in simulated time from the boundary at which the kick starts (:class:`Pulse`): at
each of the boundaries ``k0 .. k0 + n - 1`` the velocity gains ``F d / (m n)`` and the
body rates ``J^-1 tau d / n`` (true mass and inertia at the start), before that step's
controller update. So the total impulse is exact and no wall clock is involved. The
runner steps one plant step at a time while a pulse is active. A change of ``dt`` during
a pulse keeps its remaining steps (the impulse stays exact).

**Scenario playback.** The runner follows a :class:`~nrotor_core.scenario_player.PlayState`
(:attr:`LoopRunner.play`; its plan holds the configurations packed beforehand, in the
caller's thread). Event ``i`` fires at the boundary ``event_step(t_i, dt) = round(t_i / dt)``
(:func:`nrotor_core.config.scenario.event_step`): a kick starts a :class:`Pulse` there,
any other event swaps in ``plan.after(i + 1)`` (:meth:`LoopRunner.swap`). Events whose
boundary has come fire before the next step and at the end of every :meth:`~LoopRunner.advance`.

**Records.** Rows go into a :class:`Records` (one row layout for everyone,
:data:`RECORD_NAMES`); the saturation flags of each row are computed with the
configuration the row was flown with.

**Crashes and non-finite numbers.** A crash ends the advance with :attr:`LoopRunner.crash`
set. The kernel never records a non-finite number; when the state, the estimate or a
controller output became non-finite, the runner rewinds to the last step whose state and
outputs were finite (replaying that kernel call from its start, which is deterministic),
adds that step's row when it is finite, and stays there: the flight ends at its last
finite state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config.scenario import Event, event_step
from .kernels import closed_loop as kcl
from .packing import InconsistentPacking, Packed, reset_controller_memory
from .scenario_player import FiredEvent, PlayState

__all__ = [
    "CRASH_REASONS",
    "RECORD_NAMES",
    "Crash",
    "Kick",
    "LoopRunner",
    "Pulse",
    "Records",
    "allocate_records",
    "crash_from_status",
    "kick_impulse",
]  # fmt: skip

#: record arrays, in the kernel's order (the engine's history keys; SimulationResult uses plurals)
RECORD_NAMES = ("t", "state", "reference", "commands", "thrusts", "internals", "estimate", "body_rates",
                "attitude_reference")  # fmt: skip
_SAT_TOL = 1e-12

CRASH_REASONS = {
    kcl.CRASH_NONFINITE: "the {what} became non-finite (diverged)",
    kcl.CRASH_BOUNDS: "left the simulation box (|p| > {bound:g} m): {value:.4g} m",
    kcl.CRASH_SPEED: "hit the ground at {value:.3g} m/s (touchdown limit {speed:g} m/s)",
    kcl.CRASH_TILT: "touched the ground tilted {deg:.3g} deg (limit {limit_deg:.3g} deg)",
}
_NONFINITE_WHAT = {kcl.NONFINITE_STATE: "state", kcl.NONFINITE_OUTPUT: "controller's output",
                   kcl.NONFINITE_ESTIMATE: "estimate"}  # fmt: skip


@dataclass(frozen=True)
class Crash:
    """Why and when a flight ended early (``time``: when it happened [s]; ``value``: the
    speed, tilt or position at fault, 0 for a divergence)."""

    code: int
    time: float
    value: float
    reason: str


def crash_from_status(status, sim) -> Crash | None:
    """The :class:`Crash` of a kernel ``status`` (None: none); ``sim`` is the simulation section."""
    code = int(status[0])
    if code == kcl.CRASH_NONE:
        return None
    value = float(status[2])
    if code == kcl.CRASH_NONFINITE:
        reason = CRASH_REASONS[code].format(what=_NONFINITE_WHAT.get(value, "state"))
        value = 0.0
    else:
        reason = CRASH_REASONS[code].format(
            value=value, bound=sim.bounds, speed=sim.touchdown_speed,
            deg=math.degrees(value), limit_deg=math.degrees(sim.touchdown_tilt),
        )  # fmt: skip
    return Crash(code, float(status[1]), value, reason)


def allocate_records(n_rec: int, n: int, *, new=np.zeros) -> tuple:
    """The kernel's record arrays for ``n_rec`` rows and ``n`` rotors, in the order of
    :data:`RECORD_NAMES`: ``(t, state, reference, commands, thrusts, internals, estimate,
    body_rates, attitude_reference)``; made by ``new`` (``np.zeros``; ``np.empty`` where only
    the rows the kernel writes are ever read: it writes every column of each)."""
    return (
        new(n_rec), new((n_rec, 12)), new((n_rec, 4)),
        new((n_rec, n)), new((n_rec, n)), new((n_rec, kcl.N_AUX)), new((n_rec, 12)),
        new((n_rec, 3)), new((n_rec, 3)),
    )  # fmt: skip


class Records:
    """Preallocated rows a runner appends to: the kernel's record arrays and the saturation flags.

    ``rows`` rows are valid and the rest is never read, so the arrays are allocated
    uninitialised (zeroing the 4 MB of a 10 s flight at 1 kHz took half a millisecond, holding
    the GIL); :meth:`clear` starts over (the engine reuses one per chunk).
    """

    def __init__(self, capacity: int, n_rotors: int):
        self.arrays = allocate_records(capacity, n_rotors, new=np.empty)
        self.saturated = np.empty((capacity, n_rotors), dtype=bool)
        self.rows = 0

    @property
    def capacity(self) -> int:
        return self.arrays[0].shape[0]

    @property
    def n_rotors(self) -> int:
        return self.arrays[3].shape[1]

    def clear(self) -> None:
        self.rows = 0

    def columns(self) -> dict:
        """The valid rows by name (:data:`RECORD_NAMES` and ``saturated``), as views."""
        out = {name: a[: self.rows] for name, a in zip(RECORD_NAMES, self.arrays, strict=False)}
        out["saturated"] = self.saturated[: self.rows]
        return out

    def _commit(self, end: int, packed: Packed) -> None:
        if end > self.rows:
            c = self.arrays[3][self.rows : end]
            sat = self.saturated[self.rows : end]
            np.less(c, packed.lo - _SAT_TOL, out=sat)
            sat |= c > packed.hi + _SAT_TOL
        self.rows = end

    def tails(self) -> tuple:
        """The record arrays from the first free row on (the arrays themselves while empty)."""
        r = self.rows
        return self.arrays if r == 0 else tuple(a[r:] for a in self.arrays)


@dataclass(frozen=True)
class Kick:
    """A disturbance: ``force`` [N] (inertial frame) and ``torque`` [N m] (body frame) for ``duration`` s."""

    force: tuple
    torque: tuple
    duration: float

    @classmethod
    def from_event(cls, event: Event) -> Kick:
        v = event.value
        return cls(tuple(float(f) for f in v["force"]), tuple(float(f) for f in v["torque"]), float(v["duration"]))

    def describe(self) -> str:
        f, tq = self.force, self.torque
        return (f"kick: force [{f[0]:g}, {f[1]:g}, {f[2]:g}] N, torque [{tq[0]:g}, {tq[1]:g}, {tq[2]:g}] N m "
                f"for {self.duration * 1e3:g} ms")  # fmt: skip


@dataclass(frozen=True, eq=False)
class Pulse:
    """A kick as plant steps: ``dv`` [m/s] and ``dw`` [rad/s] added at each boundary
    ``first .. first + steps - 1``."""

    first: int
    steps: int
    dv: np.ndarray
    dw: np.ndarray

    @property
    def end(self) -> int:
        return self.first + self.steps


def kick_impulse(vehicle, event) -> tuple:
    """``(delta_v inertial, delta_omega body)`` of a kick event on ``vehicle``: ``F d / m``, ``J^-1 tau d``."""
    v = event.value
    dv = np.asarray(v["force"], dtype=float) * v["duration"] / vehicle.mass
    dw = np.linalg.solve(vehicle.inertia, np.asarray(v["torque"], dtype=float) * v["duration"])
    return dv, dw


class LoopRunner:
    """One flight of the closed loop: the kernel's mutable arrays, the step counter ``k``,
    the configuration flown (:attr:`packed`), pending kick pulses and the scenario played.

    Not thread-safe: one owner advances it (the caller of :func:`~nrotor_core.simulate`, or
    the engine's simulation thread). Others may read :attr:`packed` and :attr:`play`,
    which are replaced whole, never mutated.
    """

    def __init__(self, packed: Packed):
        self.play = PlayState()
        self.load(packed)

    # ------------------------------------------------------------- state
    def load(self, packed: Packed) -> None:
        """Start a new flight of ``packed`` from its initial state (t = 0, no pulses, no crash)."""
        packed.setup.check()
        self.packed = packed
        self.x, self.motor, self.cmd, self.mem, self.emem = packed.setup.initial()
        self.k = 0
        self.pulses: list[Pulse] = []
        self.crash = None
        self._status = np.zeros(3)
        self._backup = None

    @property
    def t(self) -> float:
        """Simulated time of the current boundary [s]."""
        return self.k * self.packed.dt

    def swap(self, packed: Packed) -> None:
        """Fly on with ``packed`` from the current boundary (a live change or a scenario event).

        The flight state stays; a change of controller type (PID <-> LQR) zeroes the
        integrators and derivative filters; the estimators' memory is carried
        (:meth:`~nrotor_core.packing.LoopSetup.carry_estimation`); a new ``dt`` keeps the
        simulated time (``k`` rescaled).

        Raises
        ------
        InconsistentPacking
            ``packed`` has another number of rotors (only :meth:`load` may change it), or
            its arrays disagree.
        """
        old = self.packed
        if packed.n_rotors != old.n_rotors:
            raise InconsistentPacking(f"internal error: a configuration of {packed.n_rotors} rotors cannot replace "
                                      f"one of {old.n_rotors} during a flight")  # fmt: skip
        packed.setup.check()
        if packed.ctrl_type != old.ctrl_type:  # pid <-> lqr: their integrators mean different things
            reset_controller_memory(self.mem)
        packed.setup.carry_estimation(self.emem, old.setup, self.x, self.motor)
        if packed.dt != old.dt:
            k = round(self.k * old.dt / packed.dt)
            self.pulses = [Pulse(k + max(0, p.first - self.k), p.end - max(p.first, self.k), p.dv, p.dw)
                           for p in self.pulses]  # fmt: skip
            self.k = k
        self.packed = packed

    def kick(self, kick: Kick) -> Pulse:
        """Start ``kick`` at the current boundary (see the module notes)."""
        p = self.packed
        n = max(1, round(kick.duration / p.dt))
        d = kick.duration
        dv = np.asarray(kick.force, dtype=float) * (d * p.inv_mass / n)
        dw = (p.J_inv @ np.asarray(kick.torque, dtype=float)) * (d / n)
        pulse = Pulse(self.k, n, dv, dw)
        self.pulses.append(pulse)
        return pulse

    # ---------------------------------------------------------- scenario
    def arm(self, play: PlayState) -> list:
        """Follow ``play`` from now on; fires the events already due (returns them as :meth:`fire_due`)."""
        self.play = play
        return self.fire_due()

    def next_event_step(self) -> int | None:
        """Boundary of the next armed event (None: none)."""
        return self.play.next_step(self.packed.dt)

    def fire_due(self) -> list:
        """Fire the armed events whose boundary has come; returns ``[(FiredEvent, Event), ...]``."""
        st = self.play
        if not st.armed or st.plan is None or self.crash is not None:
            return []
        plan, n, fired = st.plan, st.n, st.fired
        out = []
        while n < len(plan.events):
            e = plan.events[n]
            if self.k < event_step(e.t, self.packed.dt):
                break
            n += 1
            f = FiredEvent(n - 1, self.t, e.describe())
            fired += (f,)
            self.play = PlayState(plan, True, n, fired)
            if e.kind == "kick":
                self.kick(Kick.from_event(e))
            else:
                self.swap(plan.after(n))
            out.append((f, e))
        return out

    # ----------------------------------------------------------- advance
    def advance(self, n: int, records: Records) -> tuple:
        """Fly up to ``n`` plant steps, recording into ``records``; stops early on a crash.

        Returns ``(steps done, [(FiredEvent, Event), ...] fired on the way)``.
        """
        free = records.capacity - records.rows
        every = self.packed.record_every
        if free < -(-n // every) + 1:  # rows at k % every == 0 (at most ceil(n / every)), and one at a crash
            raise RuntimeError(f"internal error: {free} free record rows for {n} steps recorded every "
                               f"{self.packed.record_every}")  # fmt: skip
        done = 0
        fired = []
        while done < n and self.crash is None:
            fired += self.fire_due()
            m = n - done
            nxt = self.next_event_step()
            if nxt is not None and nxt > self.k:
                m = min(m, nxt - self.k)
            if self._apply_pulses():
                m = 1
            done += self._run(m, records)
        fired += self.fire_due()
        return done, fired

    def _apply_pulses(self) -> bool:
        if not self.pulses:
            return False
        k = self.k
        active = False
        for p in self.pulses:
            if p.first <= k < p.end:
                self.x[3:6] += p.dv
                self.x[10:13] += p.dw
                active = True
        self.pulses = [p for p in self.pulses if p.end > k + 1]
        return active

    def _kernel(self, x, motor, cmd, mem, emem, k0, m, records: Records, every: int, status) -> int:
        p = self.packed
        return kcl.closed_loop(x, motor, cmd, mem, emem, k0, m, p.dt, *p.setup.kernel_args(), every,
                               *records.tails(), status)  # fmt: skip

    def _run(self, m: int, records: Records) -> int:
        """One kernel call of ``m`` steps from the current boundary; returns the steps done."""
        p = self.packed
        k0 = self.k
        b = self._backup
        if b is None or b[4].shape != self.motor.shape:
            b = self._backup = [0, 0, self.x.copy(), self.mem.copy(), self.motor.copy(), self.cmd.copy(),
                                self.emem.copy()]  # fmt: skip
        else:
            b[2][:], b[3][:], b[4][:], b[5][:], b[6][:] = self.x, self.mem, self.motor, self.cmd, self.emem
        b[0], b[1] = k0, records.rows
        st = self._status
        st[:] = 0.0
        rows = self._kernel(self.x, self.motor, self.cmd, self.mem, self.emem, k0, m, records, p.record_every, st)
        code = int(st[0])
        if code == kcl.CRASH_NONE:
            records._commit(records.rows + rows, p)
            self.k = k0 + m
            return m
        crash = crash_from_status(st, p.preset.simulation)
        k_crash = round(st[1] / p.dt)
        if code != kcl.CRASH_NONFINITE:  # the state after the crashing step is finite and recorded
            records._commit(records.rows + rows, p)
            self.k = k_crash
        else:
            self._rewind_to_finite(k_crash - 1 if st[2] == kcl.NONFINITE_STATE else k_crash, records)
        self.crash = crash
        self.pulses = []
        return self.k - k0

    def _rewind_to_finite(self, k_good: int, records: Records) -> None:
        """Back to boundary ``k_good`` (its state and the outputs before it finite): replay
        the last kernel call from its start, then add that boundary's row if it is finite."""
        self.restore(records)
        p = self.packed
        st = np.zeros(3)
        if k_good > self.k:
            rows = self._kernel(self.x, self.motor, self.cmd, self.mem, self.emem, self.k, k_good - self.k, records,
                                p.record_every, st)  # fmt: skip
            if st[0] != kcl.CRASH_NONE:  # deterministic: cannot happen before the step that diverged
                raise RuntimeError("internal error: replaying a kernel call did not reproduce it")
            records._commit(records.rows + rows, p)
            self.k = k_good
        # that boundary's row: the controller's update there, on copies (the flight stays before it)
        probe = (self.x.copy(), self.motor.copy(), self.cmd.copy(), self.mem.copy(), self.emem.copy())
        if self._kernel(*probe, self.k, 1, records, 1, st):  # none when that update is what diverged
            records._commit(records.rows + 1, p)

    def restore(self, records: Records | None = None) -> None:
        """Back to the boundary the last kernel call started from (after an exception in it);
        ``records`` drops the rows recorded since."""
        if self._backup is None:
            return
        k, rows, x, mem, motor, cmd, emem = self._backup
        self.k = k
        self.x[:], self.motor[:], self.cmd[:], self.mem[:], self.emem[:] = x, motor, cmd, mem, emem
        if records is not None:
            records.rows = min(records.rows, rows)
