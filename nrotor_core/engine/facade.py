"""Real-time engine: the closed loop in its own thread, paced to the wall clock.

INTERFACE CONTRACT (issue 4); the dashboard (app/) and tests rely on it.

    eng = Engine(preset, history_seconds=30.0)
    eng.start()                    # starts the simulation thread (running, speed 1.0)
    eng.pause(); eng.resume()
    eng.step(n=1)                  # while paused: advance n plant steps, return when done
    eng.reset(start=None)          # back to the preset's initial state; start "hover"|"ground"|None
    eng.set_speed(2.0)             # 0.1 .. 10 (PresetError outside)
    ch = eng.submit({"controller": {"pid": {"position": {"x": {"kp": 8.0}}}}})
                                   # nested dict in the preset format, merged into the newest
                                   # submitted configuration (nrotor_core.changes: dicts merge,
                                   # lists replace, Replace(...) replaces, integer keys update
                                   # list elements), validated with nrotor_core.presets.preset_from_dict
                                   # in the CALLER's thread (PresetError raised there, running
                                   # config untouched), packed (trim, LQR design, allocation) in
                                   # the caller's thread, then swapped in whole at the next step
                                   # boundary. Returns a Change: .version (int), .wait(timeout) -> bool
    eng.submit_preset(preset)      # replace the whole configuration (keeps the flight state)
    eng.load_preset(preset)        # replace configuration and reset to its initial state;
                                   # a preset with a scenario starts playing it (see Scenarios)
    eng.kick(force=(fx, fy, fz), torque=(tx, ty, tz), duration=0.05)   # N, N m (body frame for
                                   # torque, inertial for force), from the step it is applied at
    eng.set_rotor_efficiency(i, value)  # true vehicle only (the controller does not know)
    eng.fail_rotor(i); eng.repair_rotor(i)   # i: Python index, 0-based
    eng.add_mass(dm)               # payload on the true vehicle, kg (may be negative)
    snap = eng.snapshot()          # Snapshot, never blocks the sim thread more than microseconds
    hist = eng.history(seconds=None)   # dict of numpy arrays, decimated (see History)
    eng.events                     # list[Event(t, kind, text)]: every injected event and crash
    eng.counters                   # Counters(steps, chunks, overruns, rtf, lateness_p50, lateness_p99)
    eng.preset                     # the current configuration as a Preset
    eng.submitted                  # the newest submitted one (what the next change merges into)
    eng.config_version             # int, increments with every applied change
    eng.status                     # "running" | "paused" | "crashed" | "stopped" | "error"
    eng.stop(timeout=2.0)          # join the thread

    eng.play_scenario()            # rewind: the configuration the scenario starts from, the
                                   # initial state, events armed; they fire at their t (simulated
                                   # s since this rewind). PresetError if there is no scenario.
                                   # Returns a Change (the rewind); the mode (running/paused) stays
    eng.stop_scenario()            # disarm (the configuration stays as it is); False if none armed
    st = eng.scenario_status()     # ScenarioStatus: events, armed, playing, t, next_index, next_t,
                                   # next_text, time_to_next, fired (FiredEvent(index, t, text)...)

Snapshot fields: t, state (12,), quaternion (4,), body_rates (3,), reference (4,),
commands (N,), thrusts (N,) produced, saturated (N,) bool, internals (7,)
(omega_ref, f_total, tau), integrators (9,), config_version, status, crash (str or None),
speed, rtf, estimate (12,) (the state the controllers' estimators made of the sensors,
equal to state with ideal estimation; issue 7), attitude_reference (3,) (roll, pitch,
yaw reference of the attitude loop; roll and pitch NaN under LQR).

Estimation (issue 7): ``submit({"estimation": {...}})`` changes sensors and estimators
live like any other field. The estimators' memory is carried across changes
(:meth:`nrotor_core.packing.LoopSetup.carry_estimation`): switching estimation on from
all-ideal, or changing an estimator's type, starts it converged on the current TRUE
state; noise, gains, rates keep the running estimate; a new latency refills the delay
line with the last delivered sample. ``reset`` re-initialises it with the state.

Implementation notes
--------------------
The package, one responsibility per module: this facade; :mod:`.commands` (tickets and one
typed command per request); :mod:`.configurator` (validates, merges and packs in the
caller's thread); :mod:`.simulator` (the simulation thread's loop and the commands'
effects); :mod:`.pacing` (deadlines against an injectable clock); :mod:`.history` (the
ring); :mod:`.telemetry` (snapshots, counters, events); :mod:`.signals` (process-level
shutdown). The flight is a :class:`nrotor_core.runner.LoopRunner`, the loop
:func:`~nrotor_core.simulate` runs too: kicks, scenario events and the kernel calls are
the same code, so a real-time flight equals ``simulate()`` of the same preset with the
same events (at their steps) whatever the speed, the load or the chunking.

**Thread and pacing** (:mod:`.pacing`). One daemon thread owns the flight (the runner's
arrays and the global step ``k``, continuous across chunks and configuration swaps). It
flies chunks of ``chunk_seconds * speed`` of simulated time (at least one plant step), each
computed once its absolute deadline has come, so the published state is never ahead of the
clock; more than ``max_lag`` behind, the lost time is dropped (``Counters.realigned``). A
change or kick that arrives while it waits is applied at once, and the steps already due
run with it right away. ``start`` lowers the interpreter's GIL switch interval to
``switch_interval`` (process-wide, never raised again). ``clock=`` replaces the clock
(:class:`~.pacing.ManualClock` in tests).

**Commands** (:mod:`.commands`). Every request is a typed command on a FIFO inbox that
the thread drains at a step boundary; blocking requests (pause, resume, step, reset,
set_speed, load_preset) return once it has applied them. Without a thread (before
:meth:`Engine.start`, after :meth:`Engine.stop`) the caller applies the inbox itself, so
an engine can also be stepped without a clock.

**Configuration changes** (:mod:`.configurator`) follow the one rule of
:mod:`nrotor_core.changes`, merged into the newest *submitted* configuration, validated and
packed in the caller's thread under one lock (a second submitter waits while the first is
packed). A change may not change the number of rotors
(:func:`~nrotor_core.changes.check_rotor_count`; use :meth:`Engine.load_preset`).
``simulation.start`` and ``simulation.initial_state`` take effect at the next reset;
``simulation.duration`` and ``record_every`` are not used by the engine (it runs until
stopped and records at ``record_hz``); a new ``dt`` keeps the simulated time (``k`` is
rescaled). A change of controller type (pid <-> lqr) zeroes the integrator and
derivative-filter slots of the controller memory; every other change keeps it (bumpless).

**Events on the true vehicle** (:meth:`~Engine.set_rotor_efficiency`,
:meth:`~Engine.fail_rotor`, :meth:`~Engine.repair_rotor`, :meth:`~Engine.add_mass`) are the
changes of :func:`~nrotor_core.changes.rotor_efficiency_change` and
:func:`~nrotor_core.changes.add_mass_change`: the controller does not learn of the damage
or the payload (a point mass at the centre of gravity). Rotor *indices* of the Python API
are 0-based like every Python index; the event log's texts number rotors from 1, as the
course and the scenario format do ("rotor 1 failed" is ``fail_rotor(0)``). Each event is
logged with the simulated time at which it was applied.

**Kicks** (:class:`nrotor_core.runner.Kick`): an impulse ``F d / m`` on the velocity and
``J^-1 tau d`` on the body rates (true mass and inertia), spread evenly over ``max(1,
round(d / dt))`` plant steps from the step boundary at which the engine applies it; fixed
in simulated time, never in wall-clock chunks. Scenario kicks are the same.

**Scenarios** (:mod:`nrotor_core.scenario_player`). The engine keeps the scenario's
*origin*: the configuration as given to ``Engine(...)`` or :meth:`~Engine.load_preset` (or
a configuration whose change replaced the ``scenario`` list itself). A *run* is armed by
:meth:`~Engine.play_scenario`, by ``load_preset`` and ``Engine(...)`` of a preset with a
scenario, and by :meth:`~Engine.reset` while a run is armed (a reset replays the scenario;
with ``start=`` that start also goes into the origin). Arming rewinds to the origin and its
initial state, ``t = 0``. Event ``i`` fires at the step boundary ``k = round(t_i / dt)``
(:func:`~nrotor_core.config.scenario.event_step`), as in ``simulate``. Arming derives and
packs the configuration after every event in the caller's thread
(:func:`~nrotor_core.scenario_player.derive_chain`); the thread swaps them in by reference.
Each fired event is logged as kind ``"scenario"``, text ``"t = <t> s: <Event.describe()>"``.
*A live change while a run is armed* is merged into the configuration after the events
fired so far, and the remaining events are derived again on top of it, so the user's
change stays and every later event still applies, even when an event fires between the
change's validation and its application. A change after which a remaining event cannot be
applied is refused (PresetError naming the event). :meth:`~Engine.stop_scenario` waits
until the thread has disarmed the run; the configuration stays as the fired events left
it. ``load_preset`` of a preset without a scenario disarms any run.

**Loading after a crash** (the rule): ``load_preset`` always starts clean (the loaded
preset's initial state, crash or error cleared) and then *runs* when the engine was
running, or was running when it crashed or failed, or the loaded preset has a scenario
(a demo plays at once, so its status never says "playing" at a standstill); otherwise it
stays paused. (Without a thread, "runs" takes effect at :meth:`Engine.start`.) ``reset``
and ``play_scenario`` keep the mode (after a crash: paused).

**Telemetry** (:mod:`.telemetry`, :mod:`.history`): an immutable snapshot published by
one reference assignment after every chunk and command; history rows are the runner's
records (every ``ceil(1 / (record_hz dt))``-th step) in a lock-free ring of at least
``history_seconds``; a reset starts a new ring.

**Crash, divergence, errors.** A crash (ground impact, leaving the box, a non-finite
state, estimate or controller output) sets the status to ``"crashed"`` with
:attr:`Engine.crash` (reason and time), logs an event and keeps the history up to it; no
non-finite number reaches a snapshot or the history: after a divergence the state shown
is the last finite one. An exception in the simulation thread is caught: the state is
restored to the last step boundary, the status becomes ``"error"`` with
:attr:`Engine.error` (and :attr:`Engine.error_traceback`, also logged on the
``nrotor_core.engine`` logger), an event is logged, and the thread waits for
:meth:`Engine.reset` (back to ``"paused"``) or :meth:`Engine.stop`. Neither state accepts
:meth:`~Engine.resume` or :meth:`~Engine.step` until reset (or a load).

**Shutdown** (:mod:`.signals`). :meth:`Engine.stop` wakes the thread and joins it. The
thread is a daemon; running engines are also stopped at interpreter exit, and
:func:`install_signal_handlers` makes SIGINT/SIGTERM stop every engine first.

**Beyond the contract** (additions, nothing of it changed):
``Engine(..., record_hz=200, chunk_seconds=0.005, max_lag=0.25, switch_interval=0.001,
priority=None, realtime=False, clock=None)``; :attr:`Engine.realtime`; ``start(paused=False)``; ``pause()``/``resume()`` return
whether they took effect; ``step`` returns the steps done; ``kick`` returns a
:class:`~.commands.Ticket` (``.step``/``.t``: where it was applied, as for every ticket);
:attr:`Engine.configuration`, :attr:`Engine.crash`, :attr:`Engine.error`,
:attr:`Engine.error_traceback`, :attr:`Engine.alive`, :attr:`Engine.speed`,
:meth:`Engine.reset_counters`; :attr:`Engine.scenario_origin`; :class:`~.telemetry.Snapshot`
also has ``k``, ``error``, ``wall``; :class:`~.telemetry.Counters` also has ``realigned``,
``cpu_seconds``, ``cpu_fraction``, ``changes_applied``, ``sim_time``, ``lateness_max``;
:func:`stop_all`.

Testing hooks: ``Engine._inject_exception(exc)`` makes the simulation thread raise ``exc``
at the next step boundary; ``Engine._configurator.hook`` is called while a live change is
between its validation and its application.

History
-------
:meth:`Engine.history` returns a dict of arrays, one row per recorded step, oldest first:
``t`` (K,), ``state`` (K, 12), ``reference`` (K, 4), ``commands`` (K, N), ``thrusts``
(K, N), ``saturated`` (K, N) bool, ``internals`` (K, 7), ``estimate`` (K, 12),
``body_rates`` (K, 3) (the true body rates as integrated, rad/s) and
``attitude_reference`` (K, 3) (roll, pitch, yaw reference of the attitude loop, rad;
PID's tilt the position loops ask for; roll and pitch NaN under LQR, which has none), with
the meaning of the :class:`~.telemetry.Snapshot` fields of the same name
(``simulation.SimulationResult`` uses the plural names for the same columns).
"""

from __future__ import annotations

import threading

from ..presets import Preset
from ..runner import LoopRunner
from .arguments import check_efficiency, check_options, check_payload, check_speed, check_start, check_steps, make_kick
from .commands import (
    ApplyKick,
    Change,
    Command,
    Pause,
    Raise,
    ResetCounters,
    Resume,
    SetSpeed,
    Step,
    Ticket,
    UseRunner,
)
from .configurator import Configurator, revalidate
from .pacing import Clock, SystemClock
from .signals import register
from .simulator import Simulation
from .telemetry import Readouts
from .worker import Worker

__all__ = ["Engine"]


class Engine(Readouts):
    """The closed loop of a preset, run in real time in its own thread (see the module notes).

    Parameters
    ----------
    preset : Preset or dict
        The configuration (a dict is validated with :func:`preset_from_dict`).
    history_seconds : float, default 30
        Simulated time the history ring holds, at least [1, 600] s.
    record_hz : float, default 200
        Highest rate of history rows per simulated second.
    chunk_seconds : float, default 0.005
        Wall time per chunk; a chunk simulates ``chunk_seconds * speed``.
    max_lag : float, default 0.25
        How far [s] the engine may fall behind its deadlines before it drops the
        backlog and re-anchors its clock.
    switch_interval : float or None, default 0.001
        GIL switch interval set (if lower than the current one) on start; None leaves it.
    priority : int or None, default None
        Nice value for the simulation thread (Linux; lower runs first, below 0 needs
        privileges; a refusal is logged and ignored). None leaves the thread as it is.
    realtime : bool, default False
        Ask for real-time scheduling of the simulation thread (:mod:`.realtime`: Linux
        ``SCHED_FIFO``, where permitted; a refusal is logged once and ignored; left again if
        the thread uses more than half a core). Classroom sessions use it, so each flight
        keeps its deadlines on a server busy with many.
    clock : Clock or None
        Time source of the pacing and of the tickets' times (default: ``time.perf_counter``).
    runner_factory : callable or None
        ``runner_factory(packed)`` makes the flight's runner in place of
        :class:`~nrotor_core.runner.LoopRunner` (a subclass: the student-code runner of
        :mod:`nrotor_core.exercises.student_runner`); its ``advance`` may raise
        :class:`~.simulator.PauseRequest` to pause the engine with the flight kept.
    """

    def __init__(self, preset, history_seconds: float = 30.0, *, record_hz: float = 200.0,
                 chunk_seconds: float = 0.005, max_lag: float = 0.25, switch_interval: float | None = 0.001,
                 priority: int | None = None, realtime: bool = False, name: str | None = None,
                 clock: Clock | None = None,
                 runner_factory=None):  # fmt: skip
        preset, history_seconds, record_hz, chunk_seconds, max_lag = check_options(
            preset, history_seconds, record_hz, chunk_seconds, max_lag, priority
        )
        self._priority = priority
        self._realtime = bool(realtime)
        self._switch_interval = switch_interval
        self._clock = clock or SystemClock()
        self.name = name or preset.name
        self._history_seconds = history_seconds
        self._sim: Simulation | None = None
        self._configurator = Configurator(
            revalidate(preset), post=self._post, service=self._service, play=lambda: self._sim.runner.play,
            record_hz=record_hz, engine=self, now=self._clock.now,
        )  # fmt: skip
        self._sim = Simulation(self._configurator.first, history_seconds=history_seconds, record_hz=record_hz,
                               chunk_seconds=chunk_seconds, max_lag=max_lag, clock=self._clock, name=self.name,
                               **({"runner_factory": runner_factory} if runner_factory else {}))  # fmt: skip
        self._worker = Worker(self._sim, self._clock, self.name)
        with self._worker.run_lock:
            self._sim.log_fired(self._sim.runner.arm(self._configurator.initial_play()))  # events at t = 0
            self._sim.publish()

    # ------------------------------------------------------------ lifecycle
    def start(self, paused: bool = False) -> None:
        """Start the simulation thread (running at the current speed, or paused).

        The objects that exist by then are left out of the garbage collector's full passes
        (:func:`~.worker.freeze_heap`), which would otherwise stall the flight for tens of ms.
        """
        self._worker.start(paused, self._switch_interval, self._priority, on_start=lambda: register(self),
                           realtime=self._realtime)  # fmt: skip

    def stop(self, timeout: float = 2.0) -> bool:
        """Stop the simulation thread and join it; True if it has ended."""
        return self._worker.stop(timeout)

    close = stop

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    @property
    def alive(self) -> bool:
        """Whether the simulation thread runs."""
        return self._worker.alive

    # ------------------------------------------------------------- controls
    def pause(self, timeout: float | None = 5.0) -> bool:
        """Pause at the next step boundary; True once paused (or halted)."""
        return bool(self._call(Pause, timeout).result)

    def resume(self, timeout: float | None = 5.0) -> bool:
        """Resume running; False (nothing done) while crashed or in error: reset first."""
        return bool(self._call(Resume, timeout).result)

    def step(self, n: int = 1, timeout: float | None = None) -> int:
        """Advance ``n`` plant steps (pausing first if running); returns the steps done.

        Fewer than ``n`` on a crash; 0 while crashed or in error.
        """
        return int(self._call(Step, timeout, check_steps(n)).result or 0)

    def reset(self, start: str | None = None, timeout: float | None = 5.0) -> None:
        """Back to the configuration's initial state (t = 0, controller memory cleared).

        ``start`` ("hover" or "ground") also sets ``simulation.start`` of the
        configuration. Clears a crash or error (status becomes "paused" then),
        pending kicks and the history; keeps running if it was. While a scenario
        run is armed, a reset replays it from the start (:meth:`play_scenario`).
        """
        self._service(self._configurator.reset(check_start(start)), timeout)

    def fly_with(self, runner_factory=None, what: str = "the built-in loop", timeout: float | None = 5.0) -> None:
        """Fly from now on with the runner ``runner_factory(packed)`` makes (as the constructor's
        ``runner_factory``; None: the built-in :class:`~nrotor_core.runner.LoopRunner`), the flight
        restarted from the configuration's initial state as by :meth:`reset`; ``what`` names the
        runner in the event log. A student's file loaded from the dashboard flies this way
        (:class:`~nrotor_core.exercises.session.ExerciseSession` with ``engine=``)."""
        factory = runner_factory or LoopRunner
        self._call(UseRunner, timeout, factory, ("code", f"flying {what} from the initial state"))
        self.reset(timeout=timeout)

    def set_speed(self, speed: float, timeout: float | None = 5.0) -> None:
        """Simulated seconds per wall second, 0.1 .. 10."""
        self._call(SetSpeed, timeout, check_speed(speed))

    # ------------------------------------------------------ configuration
    def submit(self, changes: dict) -> Change:
        """Merge ``changes`` (preset format) into the newest submitted configuration
        (:func:`nrotor_core.changes.merge_change`).

        Raises
        ------
        PresetError
            The merged configuration is invalid, changes the number of rotors, or cannot
            be packed (nothing changes).
        """
        return self._configurator.submit(changes)

    def submit_preset(self, preset: Preset) -> Change:
        """Replace the whole configuration, keeping the flight state (same rotor count)."""
        return self._configurator.submit_preset(preset)

    def load_preset(self, preset: Preset, timeout: float | None = 10.0) -> Change:
        """Replace the configuration and start its flight from its initial state (any rotor
        count); runs afterwards by the rule of the module notes (*Loading after a crash*)."""
        change = self._configurator.load(preset)
        self._service(change, timeout)
        return change

    @property
    def submitted(self) -> Preset:
        """The newest submitted configuration, which the next change is merged into (ahead of
        :attr:`preset` until the simulation thread takes it; a whole new preset built for
        :meth:`load_preset` starts from this one, so no change still on its way is lost)."""
        with self._configurator.lock:
            return self._configurator.base

    # --------------------------------------------------------------- events
    def kick(self, force=(0.0, 0.0, 0.0), torque=(0.0, 0.0, 0.0), duration: float = 0.05) -> Ticket:
        """A disturbance: ``force`` [N] (inertial) and ``torque`` [N m] (body) for ``duration`` s,
        spread over the plant steps of ``duration`` from the step it is applied at."""
        kick = make_kick(force, torque, duration)
        ticket = Ticket(self, "kick", now=self._clock.now)
        self._post(ApplyKick(ticket, kick))
        return ticket

    def set_rotor_efficiency(self, index: int, value: float, *, _kind: str = "rotor_efficiency") -> Change:
        """Efficiency of rotor ``index`` of the true vehicle; the controller's belief stays.

        ``index`` is a Python index, 0-based (the event log numbers rotors from 1).
        """
        return self._configurator.rotor_efficiency(index, check_efficiency(value), _kind)

    def fail_rotor(self, index: int) -> Change:
        """Rotor ``index`` (a 0-based Python index) of the true vehicle stops producing thrust."""
        return self.set_rotor_efficiency(index, 0.0, _kind="rotor_failure")

    def repair_rotor(self, index: int) -> Change:
        """Rotor ``index`` (a 0-based Python index) of the true vehicle back to efficiency 1."""
        return self.set_rotor_efficiency(index, 1.0, _kind="rotor_repair")

    def add_mass(self, dm: float) -> Change:
        """Payload ``dm`` kg (negative: drop) on the true vehicle, at its CoG; the controller's belief stays."""
        return self._configurator.add_mass(check_payload(dm))

    # ------------------------------------------------------------ scenario
    def play_scenario(self, timeout: float | None = 10.0) -> Change:
        """Play the scenario from the start (see the module notes, *Scenarios*).

        Restores :attr:`scenario_origin` (the configuration before any scenario event),
        resets to its initial state (t = 0) and arms every event; packs the configuration
        after each event in this thread first. Keeps running or paused as it was.

        Raises
        ------
        PresetError
            The configuration has no scenario, or an event cannot be applied (nothing changes).
        """
        change = self._configurator.play()
        self._service(change, timeout)
        return change

    def stop_scenario(self, timeout: float | None = 5.0) -> bool:
        """Disarm the scenario run: no further event fires; the configuration stays as it is.

        Returns once the simulation thread has disarmed it; False if no run was armed.
        """
        return self._configurator.stop(timeout)

    @property
    def scenario_origin(self) -> Preset:
        """The configuration the scenario starts from (what :meth:`play_scenario` restores)."""
        return self._configurator.origin

    # ------------------------- telemetry (its lock-free reads, preset and speed too: .telemetry.Readouts)
    def reset_counters(self) -> None:
        """Zero the counters (at the next step boundary)."""
        self._call(ResetCounters, 5.0)

    def __repr__(self):
        return f"<Engine {self.name!r} {self.status} t={self._sim.snap.t:.3f} s v{self.config_version}>"

    # ============================================================ internals
    def _post(self, command: Command) -> None:
        self._worker.post(command)

    def _service(self, ticket: Ticket, timeout: float | None) -> bool:
        return self._worker.service(ticket, timeout)

    @property
    def _run_lock(self) -> threading.Lock:
        return self._worker.run_lock

    def _call(self, kind, timeout, *args) -> Ticket:
        ticket = Ticket(self, kind.__name__.lower(), now=self._clock.now)
        self._post(kind(ticket, *args))
        self._service(ticket, timeout)
        return ticket

    def _inject_exception(self, exc: BaseException) -> Ticket:
        """Testing hook: the simulation thread raises ``exc`` at the next step boundary."""
        ticket = Ticket(self, "raise", now=self._clock.now)
        self._post(Raise(ticket, exc))
        return ticket
