"""The simulation side of the engine: the thread's loop, the commands applied at step
boundaries, chunks flown by the loop runner, crashes, errors and telemetry.

Everything here runs in the thread that holds the engine's run lock (the simulation
thread, or a caller draining the inbox when no thread runs). The flight itself is a
:class:`nrotor_core.runner.LoopRunner` (the loop :func:`~nrotor_core.simulate` uses), so
this module only decides *how many* steps to fly when (:mod:`.pacing`) and what to do
with the requests (:mod:`.commands`) between them. Readers in other threads see whole
objects only: the :class:`~.telemetry.Snapshot`, the runner's ``packed`` and ``play``,
the history ring's rows.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import math
import os
import threading
import time
import traceback

from ..packing import Packed
from ..runner import LoopRunner, Records
from ..scenario_player import PlayState
from .commands import (
    ApplyKick,
    Continue,
    Inbox,
    Install,
    Pause,
    Play,
    Raise,
    Reset,
    ResetCounters,
    Resume,
    SetSpeed,
    Step,
    StopScenario,
    Ticket,
    UseRunner,
)
from .history import ROWS_PER_CHUNK, HistoryRing
from .pacing import Clock, Pacer
from .realtime import enter as enter_realtime
from .realtime import leave_if_busy
from .telemetry import Counters, Event, build_snapshot

__all__ = ["MAX_EVENTS", "PauseRequest", "Simulation"]

log = logging.getLogger("nrotor_core.engine")

#: events kept in the log
MAX_EVENTS = 10000


class PauseRequest(Exception):
    """Raised by a runner's advance (a student's code failed, :mod:`nrotor_core.exercises`): the
    simulation pauses at the step boundary the runner was restored to, the flight kept, and
    resumes from there (unlike an error, which waits for a reset)."""


class Simulation:
    """The flight, its mode and its telemetry; applies :mod:`.commands` (see the engine's notes)."""

    def __init__(self, packed: Packed, *, history_seconds: float, record_hz: float, chunk_seconds: float,
                 max_lag: float, clock: Clock, name: str, runner_factory=LoopRunner):  # fmt: skip
        self.name = name
        self.clock = clock
        self.history_seconds = history_seconds
        self.record_hz = record_hz
        self.chunk_seconds = chunk_seconds
        self.pacer = Pacer(clock, chunk_seconds, max_lag)
        self.runner = runner_factory(packed)
        self.mode = "paused"
        self.halt: str | None = None  # "crashed" | "error"
        self.resume_after_halt = False  # it was running when it crashed or failed
        self.stopped = True  # no thread started yet, or stop() was called
        self.had_thread = False
        self.stop_flag = False
        self.thread_ident = None
        self.realtime = False  # the thread runs under real-time scheduling (.realtime)
        self.crash = None
        self.error: str | None = None
        self.error_tb: str | None = None
        self.speed = 1.0
        self.events: collections.deque = collections.deque(maxlen=MAX_EVENTS)
        self.records = Records(ROWS_PER_CHUNK, packed.n_rotors)
        self.just_applied: list = []
        self.due_now = False
        self.cpu0 = 0.0
        self.cpu = 0.0
        self.reset_counters()
        self.ring = self._new_ring(packed)
        self._handlers = {
            Pause: self._pause, Resume: self._resume, Step: self._step, Reset: self._reset,
            SetSpeed: self._speed, ResetCounters: self._reset_counters, ApplyKick: self._kick,
            Install: self._install, Play: self._play, Continue: self._continue,
            StopScenario: self._stop_scenario, Raise: self._raise, UseRunner: self._use_runner,
        }  # fmt: skip
        self.publish()

    # ---------------------------------------------------------- status
    @property
    def status(self) -> str:
        if self.stopped and (self.had_thread or self.halt is None):
            return "stopped"
        return self.halt or self.mode

    def reset_counters(self) -> None:
        self.steps = 0
        self.chunks = 0
        self.changes_applied = 0
        self.pacer.reset_counters()

    def counters(self) -> Counters:
        p50, p99, lmax, _n = self.pacer.lateness()
        running = self.status == "running"
        return Counters(
            steps=self.steps, chunks=self.chunks, overruns=self.pacer.overruns,
            rtf=self.pacer.rtf if running else 0.0, lateness_p50=p50, lateness_p99=p99,
            realigned=self.pacer.realigned, cpu_seconds=self.cpu,
            cpu_fraction=self.pacer.cpu_fraction if running else 0.0,
            changes_applied=self.changes_applied, sim_time=self.snap.t, lateness_max=lmax,
        )  # fmt: skip

    # ------------------------------------------------------ the thread
    def run(self, inbox: Inbox, priority: int | None, realtime: bool = False) -> None:
        """The simulation thread's body (its caller holds the run lock)."""
        self.thread_ident = threading.get_ident()
        if priority is not None:
            try:
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), priority)
            except (OSError, AttributeError) as err:
                log.warning("nrotor engine %r: cannot set the thread's nice value to %d (%s)", self.name, priority, err)
        self.realtime = bool(realtime) and enter_realtime(self.name)
        self.cpu0 = time.thread_time()
        self.pacer.realign(self.runner.k)
        try:
            self.publish()
            self._loop(inbox)
        except BaseException as exc:  # _loop handles Exception; this is the last resort
            self.fail(exc)
            raise
        finally:
            self.thread_ident = None
            with contextlib.suppress(Exception):  # the state was reported by fail already
                self.publish()

    def _loop(self, inbox: Inbox) -> None:
        clock, pacer = self.clock, self.pacer
        while not self.stop_flag:
            try:
                inbox.wake.clear()
                self.drain(inbox)
                if self.stop_flag:
                    break
                if self.halt or self.mode != "running":
                    clock.wait(inbox.wake, 0.5)
                    continue
                runner = self.runner  # (a command may have replaced it: UseRunner)
                p = runner.packed
                n = self.chunk_steps(p, self.chunk_seconds * self.speed)
                if self.due_now:  # a change or kick came in: run the steps already due (at least one) now
                    self.due_now = False
                    n = min(n, max(1, pacer.due_steps(runner.k, p.dt, self.speed)))
                deadline = pacer.deadline(runner.k + n, p.dt, self.speed)
                now = clock.now()
                if now < deadline:
                    if clock.wait(inbox.wake, deadline - now):
                        continue  # a command came in: apply it first, then re-plan
                    now = clock.now()
                pacer.catch_up(now, deadline, n, p.dt, self.speed, runner.k)
                self.advance(n, deadline)  # lateness is measured against the deadline it missed
                if self.realtime and leave_if_busy(self.name, pacer.cpu_fraction):
                    self.realtime = False
            except Exception as exc:  # noqa: BLE001 - reported, never silenced
                self.fail(exc)

    def chunk_steps(self, p: Packed, sim_seconds: float | None) -> int:
        """Steps of the next chunk: ``sim_seconds`` of simulated time (None: as many as the
        record buffer holds). The runner cuts them further where kicks and events need it."""
        most = (ROWS_PER_CHUNK - 2) * p.record_every
        n = most if sim_seconds is None else max(1, round(sim_seconds / p.dt))
        return min(n, most)

    def drain(self, inbox: Inbox) -> None:
        """Apply every queued command, in order; publish once, then finish their tickets."""
        finished = []
        try:
            while (cmd := inbox.pop()) is not None:
                try:
                    result = self._handlers[type(cmd)](cmd)
                except BaseException as exc:
                    cmd.ticket._finish(error=f"{type(exc).__name__}: {exc}")
                    raise
                finished.append((cmd.ticket, result))
        finally:
            if finished:
                self.publish()
            for ticket, result in finished:
                ticket._finish(result)

    # ---------------------------------------------------------- flying
    def advance(self, n: int, deadline: float | None) -> int:
        """Fly ``n`` plant steps; record, log, publish. Returns the steps done."""
        runner = self.runner
        if self.records.n_rotors != runner.packed.n_rotors:
            self.records = Records(ROWS_PER_CHUNK, runner.packed.n_rotors)
        rec = self.records
        rec.clear()
        if self.just_applied:
            now = self.clock.now()
            for ticket in self.just_applied:
                ticket.first_step = now
            self.just_applied = []
        try:
            done, fired = runner.advance(n, rec)
        except BaseException:
            runner.restore(rec)  # back to the last step boundary, keeping the rows before it
            self.ring.write(rec)
            raise
        self.ring.write(rec)
        self.log_fired(fired)
        self.steps += done
        self.chunks += 1
        if runner.crash is not None:
            self.crash = runner.crash
            self._halt("crashed")
            self.add_event("crash", f"crash at t = {self.crash.time:.4g} s: {self.crash.reason}", t=self.crash.time)
        now = self.clock.now()
        if deadline is not None:
            self.pacer.chunk_done(now, deadline)
            if self.thread_ident is not None:
                self.cpu = time.thread_time() - self.cpu0
            self.pacer.update_rtf(now, runner.t, self.cpu, self.speed)
        self.publish(now)
        return done

    def log_fired(self, fired) -> None:
        for f, e in fired:
            self.add_event("scenario", f"t = {e.t:g} s: {e.describe()}", t=f.t)
            if e.kind != "kick":
                self.changes_applied += 1

    def _halt(self, why: str) -> None:
        self.resume_after_halt = self.mode == "running"
        self.halt = why
        self.mode = "paused"
        self.runner.pulses = []

    def _new_ring(self, packed: Packed) -> HistoryRing:
        return HistoryRing(math.ceil(self.history_seconds * self.record_hz) + 2, packed.n_rotors)

    def add_event(self, kind: str, text: str, t: float | None = None) -> None:
        self.events.append(Event(float(self.runner.t if t is None else t), kind, text, time.time()))

    def publish(self, now: float | None = None) -> None:
        self.snap = build_snapshot(
            self.runner, status=self.status, crash=self.crash, speed=self.speed, rtf=self.pacer.rtf,
            error=self.error, wall=self.clock.now() if now is None else now,
        )  # fmt: skip

    def fail(self, exc: BaseException) -> None:
        """Report an exception of the simulation and halt at a step boundary (a
        :class:`PauseRequest` only pauses)."""
        if isinstance(exc, PauseRequest):
            self._pause(None)
            self.add_event("paused", str(exc))
            self.publish()
            return
        try:
            msg = f"{type(exc).__name__}: {exc}"
            tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
            log.error("nrotor engine %r: the simulation stopped on an exception\n%s", self.name, tb)
            self._halt("error")
            self.error = msg
            self.error_tb = tb
            self.add_event("error", f"simulation stopped: {msg}")
            self.publish()
        except BaseException:  # never let the reporting itself take the thread down silently
            self.halt = "error"
            self.error = self.error or repr(exc)
            log.exception("nrotor engine: reporting an exception failed")

    # ------------------------------------------------------- commands
    def _applied(self, ticket: Ticket) -> None:
        ticket.applied = self.clock.now()
        ticket.step = self.runner.k
        ticket.t = self.runner.t

    def _install(self, cmd: Install):
        runner = self.runner
        old = runner.packed
        self.changes_applied += 1
        if cmd.reset:
            self._reset_state(cmd.packed, *(cmd.event or ("reset", "reset to the initial state")))
        else:
            runner.swap(cmd.packed)
            if cmd.packed.dt != old.dt:
                self.pacer.realign(runner.k)
            if cmd.event:
                self.add_event(*cmd.event)
            self.due_now = True
        self._applied(cmd.ticket)
        self.just_applied.append(cmd.ticket)
        return cmd.packed.version

    def _play(self, cmd: Play):
        was_running = self.mode == "running" or (self.halt is not None and self.resume_after_halt)
        # the scenario first: whoever reads the new configuration (another thread) finds its scenario armed
        self.runner.play = PlayState(cmd.plan, cmd.plan is not None)
        version = self._install(Install(cmd.ticket, cmd.packed, True, cmd.event))
        self.log_fired(self.runner.fire_due())  # events at t = 0
        if cmd.load and (was_running or cmd.plan is not None) and self.mode != "running":
            self.mode = "running"  # a load runs what ran before a crash, and a scenario it brings
            self.pacer.realign(self.runner.k)
        return version

    def _continue(self, cmd: Continue):
        runner = self.runner
        st = runner.play
        n = st.fired_in(cmd.plan)
        same = st.plan is not None and st.plan.run == cmd.plan.run
        runner.play = PlayState(cmd.plan, st.armed if same else True, n, st.fired if same else ())
        packed = cmd.plan.after(n)  # includes the events that fired since the change was made
        cmd.ticket.version, cmd.ticket.preset = packed.version, packed.preset
        return self._install(Install(cmd.ticket, packed, False, cmd.event))

    def _stop_scenario(self, _cmd):
        st = self.runner.play
        if st.armed:
            self.runner.play = PlayState(st.plan, False, st.n, st.fired)
            self.add_event("scenario", f"scenario stopped after {st.n} of {len(st.plan.events)} events")
        return st.n

    def _use_runner(self, cmd: UseRunner):
        old = self.runner
        runner = cmd.factory(old.packed)
        runner.play = old.play  # (the reset that follows replays an armed scenario from its start)
        self.runner = runner
        self._reset_state(old.packed, *cmd.event)
        return True

    def _reset(self, _cmd):
        self._reset_state(self.runner.packed, "reset", "reset to the initial state")
        return True

    def _reset_state(self, packed: Packed, kind: str, text: str) -> None:
        self.add_event(kind, text)
        self.runner.load(packed)
        self.ring = self._new_ring(packed)
        self.halt = None
        self.resume_after_halt = False
        self.crash = None
        self.error = None
        self.error_tb = None
        self.pacer.pause()
        if self.mode == "running":
            self.pacer.realign(0)

    def _pause(self, _cmd):
        if self.mode != "paused":
            self.mode = "paused"
            self.pacer.pause()
        return True

    def _resume(self, _cmd):
        if self.halt:
            return False
        if self.mode != "running":
            self.mode = "running"
            self.pacer.realign(self.runner.k)
        return True

    def _speed(self, cmd: SetSpeed):
        self.speed = cmd.speed
        self.pacer.realign(self.runner.k)
        return cmd.speed

    def _kick(self, cmd: ApplyKick):
        self.runner.kick(cmd.kick)
        self.due_now = True
        self._applied(cmd.ticket)
        self.add_event("kick", cmd.kick.describe())
        return True

    def _step(self, cmd: Step):
        if self.halt:
            return 0
        self._pause(cmd)
        done = 0
        in_thread = self.thread_ident == threading.get_ident()
        while done < cmd.n and not self.halt and not (in_thread and self.stop_flag):
            m = min(self.chunk_steps(self.runner.packed, None), cmd.n - done)
            done += self.advance(m, None)
        return done

    def _reset_counters(self, _cmd):
        self.reset_counters()
        return True

    def _raise(self, cmd: Raise):
        raise cmd.exc
