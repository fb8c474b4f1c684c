"""Real-time engine: the closed loop in its own thread, paced to the wall clock.

INTERFACE CONTRACT (issue 4); the dashboard (app/) and tests rely on it.

    eng = Engine(preset, history_seconds=30.0)
    eng.start()                    # starts the simulation thread (running, speed 1.0)
    eng.pause(); eng.resume()
    eng.step(n=1)                  # while paused: advance n plant steps, return when done
    eng.reset(start=None)          # back to the preset's initial state; start "hover"|"ground"|None
    eng.set_speed(2.0)             # 0.1 .. 10 (PresetError outside)
    ch = eng.submit({"controller": {"pid": {"position": {"x": {"kp": 8.0}}}}})
                                   # nested dict in the preset format, deep-merged into the
                                   # current configuration (dicts merge, lists replace), validated
                                   # with nrotor_core.presets.preset_from_dict in the CALLER's thread
                                   # (PresetError raised there, running config untouched), packed
                                   # (trim, LQR design, allocation) in the caller's thread, then
                                   # swapped in whole at the next step boundary.
                                   # Returns a Change: .version (int), .wait(timeout) -> bool
    eng.submit_preset(preset)      # replace the whole configuration (keeps the flight state)
    eng.load_preset(preset)        # replace configuration and reset to its initial state;
                                   # a preset with a scenario starts playing it (see Scenarios)
    eng.kick(force=(fx, fy, fz), torque=(tx, ty, tz), duration=0.05)   # N, N m (body frame for
                                   # torque, inertial for force), applied from the next step
    eng.set_rotor_efficiency(i, value)  # true vehicle only (the controller does not know)
    eng.fail_rotor(i); eng.repair_rotor(i)
    eng.add_mass(dm)               # payload on the true vehicle, kg (may be negative)
    snap = eng.snapshot()          # Snapshot, never blocks the sim thread more than microseconds
    hist = eng.history(seconds=None)   # dict of numpy arrays, decimated (see History)
    eng.events                     # list[Event(t, kind, text)]: every injected event and crash
    eng.counters                   # Counters(steps, chunks, overruns, rtf, lateness_p50, lateness_p99)
    eng.preset                     # the current configuration as a Preset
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
equal to state with ideal estimation; issue 7).

Estimation (issue 7): ``submit({"estimation": {...}})`` changes sensors and estimators
live like any other field. The estimators' memory (``emem``) is carried across changes
(:meth:`nrotor_core.simulation.LoopSetup.carry_estimation`): switching estimation on
from all-ideal, or changing an estimator's type, starts it converged on the current TRUE
state; noise, gains, rates keep the running estimate; a new latency refills the delay
line with the last delivered sample. ``reset`` re-initialises it with the state.

Implementation notes
--------------------
**Thread and pacing.** One daemon thread owns the simulation state (the
kernel's arrays ``x``, ``motor``, ``cmd``, ``mem`` and the global step counter
``k``, kept continuous across chunks and configuration swaps, so the
controller's ``k % n`` decimation never shifts). It advances the loop in
chunks of ``chunk_seconds * speed`` of simulated time (5 ms of wall time per
chunk at any speed; at least one plant step) with
:func:`nrotor_core.kernels.closed_loop.closed_loop`, which runs in Numba with
the GIL released. Chunk ``j`` has the absolute deadline ``anchor_wall + (k_end
- anchor_k) dt / speed`` (``time.perf_counter``), the wall time at which the
simulated time of its end is due; the thread sleeps until that deadline, then
computes the chunk, so the published state is never ahead of the clock and
rounding never accumulates (no drift). A change or kick that arrives while it
waits is applied at once, and the steps already due (at least one) run with
it right away, so it reaches the plant within about a plant step instead of a
chunk. The anchor moves only on start, resume,
speed or ``dt`` changes, reset, and when the engine is more than ``max_lag``
behind (then the lost time is dropped instead of raced through, counted in
``Counters.realigned``). *Lateness* of a chunk is the time its state was
published minus its deadline; an *overrun* is a chunk later than one chunk
period (the engine had fallen a chunk behind). ``start`` lowers the
interpreter's GIL switch interval to ``switch_interval`` (1 ms by default,
process-wide, never raised again): with CPython's default 5 ms a thread doing
pure-Python work (validating a change, an LQR design) could hold the GIL for
5 ms each time the simulation thread wakes up.

**Commands.** Every request (a configuration change, an event, pause, step,
speed...) is put on a FIFO inbox that the simulation thread drains at a step
boundary, before the next chunk; blocking requests (pause, resume, step,
reset, set_speed, load_preset) return once the thread has applied them. When
no thread runs (before :meth:`Engine.start`, after :meth:`Engine.stop`) the
calling thread applies the inbox itself, so an engine can also be stepped
without a clock (tests, scripts).

**Configuration changes** follow the one rule of :mod:`nrotor_core.changes`
(also used by scenarios and the dashboard): the change is merged into the
newest *submitted* configuration with :func:`~nrotor_core.changes.deep_merge`
(mappings merge key by key, anything else - lists included - replaces) and
validated with :func:`~nrotor_core.presets.preset_from_dict`, then packed with
:func:`~nrotor_core.simulation.setup_loop`, all in the caller's thread and
under one lock (so concurrent submitters never lose each other's changes; a
second submitter waits while the first is packed, an LQR design takes about
0.2 s). The result is an immutable object (preset + kernel arrays + version)
that the simulation thread swaps in by reference. Readers
(:attr:`Engine.preset`, :attr:`Engine.configuration`, snapshots) only ever
see such whole objects. A change may not change the number of rotors (use
:meth:`Engine.load_preset`). ``simulation.start`` and
``simulation.initial_state`` take effect at the next reset;
``simulation.duration`` and ``record_every`` are not used by the engine (it
runs until stopped and records at ``record_hz``); the ``scenario`` is played
as described under *Scenarios*; a new ``dt`` keeps the simulated time (``k``
is rescaled to it). A change of controller type (pid <-> lqr) zeroes the
integrator and derivative-filter slots of the controller memory
(:func:`~nrotor_core.simulation.reset_controller_memory`, as ``simulate``
does); every other change keeps the memory (bumpless).

**Events on the true vehicle** (:meth:`~Engine.set_rotor_efficiency`,
:meth:`~Engine.fail_rotor`, :meth:`~Engine.repair_rotor`,
:meth:`~Engine.add_mass`) are the configuration changes of
:func:`~nrotor_core.changes.rotor_efficiency_change` and
:func:`~nrotor_core.changes.add_mass_change`: an empty ``controller.model``
means "the controller believes the true vehicle", so the fields being changed
are first written into the model at their old values
(:func:`~nrotor_core.changes.true_vehicle_change`) and the controller does not
learn of the damage or the payload. The payload is a point mass at the centre
of gravity (inertia and CoG unchanged). Rotor indices are 0-based here (the
scenario format numbers rotors from 1). Each event is logged with the
simulated time at which it was applied.

**Kicks.** ``closed_loop`` and the plant are not changed for them: the engine
applies the impulse to the state from Python at chunk boundaries. A force
``F`` (inertial frame) over ``duration`` changes the velocity by ``F d / m``
and a torque ``tau`` (body frame) the body rates by ``J^-1 tau d`` (true mass
and inertia); each chunk overlapping ``[t0, t0 + duration]`` receives, at its
start, the share of its overlap ``d``, so the total impulse is exact and its
time resolution is the chunk length, which the engine shortens to a tenth of
the kick's duration (at least one step) while a kick is active. (A scenario
kick in ``simulate`` applies the same total impulse at its start time.)

**Scenarios** (:mod:`nrotor_core.scenario_player`). The engine keeps the
scenario's *origin*: the configuration as given to ``Engine(...)`` or
:meth:`~Engine.load_preset` (or a configuration whose change replaced the
``scenario`` list itself), before any scenario event changed it. A *run* is
armed by :meth:`~Engine.play_scenario`, by ``load_preset`` and ``Engine(...)``
of a preset with a scenario (a demo preset starts its demo), and by
:meth:`~Engine.reset` while a run is armed (a reset replays the scenario from
the start; with ``start=`` that start also goes into the origin). Arming
rewinds: the origin configuration (user changes made since are dropped) and
its initial state, ``t = 0``. Event ``i`` fires at the step boundary
``k = round(t_i / dt)`` (:func:`~nrotor_core.scenario.event_step`; late only if
a ``dt`` change jumped past it): the thread ends a chunk exactly there (chunks
are shortened to it, as for kicks), so a run without kicks is step for step
:func:`~nrotor_core.simulation.simulate` of the same preset. Configuration
events are never packed in the simulation thread: arming derives and packs the
configuration after every event in the caller's thread
(:func:`~nrotor_core.scenario_player.derive_chain`, with
:func:`~nrotor_core.scenario.apply_event`, the rule of
:mod:`nrotor_core.changes`), and the thread swaps them in by reference (a
change of controller type zeroes the controller memory, as for any change).
Kicks go the way of :meth:`~Engine.kick` (spread over their duration; in
``simulate`` the same total impulse at once). Each fired event is logged as
kind ``"scenario"``, text ``"t = <t> s: <Event.describe()>"``.
*A live change while a run is armed* (submit, submit_preset, rotor events,
payload) is merged into the configuration after the events fired so far, and
the configurations of the remaining events are derived again on top of it,
in the submitting thread, so the user's change stays and every later event
still applies (if an event fires between the submit and the thread applying
it, the thread takes the configuration that includes that event; the
change's ``version``/``preset`` become the ones applied). So a change during
a run costs one packing per remaining configuration event (an LQR design
each), and a change after which a remaining event cannot be applied is
refused (PresetError naming the event). :meth:`~Engine.stop_scenario` waits
until the thread has disarmed the run; the configuration stays as the fired
events left it. A crash or error
pauses the engine as always; the run stays where it was (reset replays it).
``load_preset`` of a preset without a scenario disarms any run.

**Telemetry.** After every chunk (and after every applied command) the thread
builds an immutable :class:`Snapshot` and publishes it by one reference
assignment; :meth:`Engine.snapshot` just reads that reference (no lock).
History: ``closed_loop`` records every ``record_every``-th step (``record_every
= ceil(1 / (record_hz dt))``, so at most ``record_hz`` rows per simulated
second) into small per-chunk arrays that are copied into a preallocated ring
holding at least ``history_seconds``. The ring is read without a lock: the
writer publishes its row count after writing, and a reader drops the oldest
rows that may have been overwritten while it copied (the ring has spare rows
for that, so in practice nothing is dropped). A reset starts a new ring.

**Crash, divergence, errors.** A crash reported by the kernel (ground impact,
leaving the box, a non-finite state) sets the status to ``"crashed"`` with
:attr:`Engine.crash` (reason and time), logs an event and keeps the history
up to it; after a non-finite divergence the state shown is the last finite
one (the start of the chunk it diverged in). An exception anywhere in the
simulation thread is caught: the state is restored to the last step boundary,
the status becomes ``"error"`` with :attr:`Engine.error` (and the traceback in
:attr:`Engine.error_traceback`, also logged on the ``nrotor_core.engine``
logger), an event is logged, and the thread waits in that clean state for
:meth:`Engine.reset` (back to ``"paused"``) or :meth:`Engine.stop`. Neither
state accepts :meth:`~Engine.resume` or :meth:`~Engine.step` until reset.

**Shutdown.** :meth:`Engine.stop` wakes the thread and joins it (chunks last
microseconds to a millisecond, so this is prompt). The thread is a daemon;
running engines are also stopped at interpreter exit (``atexit``), and
:func:`install_signal_handlers` makes SIGINT/SIGTERM stop every engine first.

**Beyond the contract** (additions, nothing of it changed):
``Engine(..., record_hz=200, chunk_seconds=0.005, max_lag=0.25,
switch_interval=0.001, priority=None)``; ``start(paused=False)``;
``pause()``/``resume()`` return whether they took effect; ``step`` returns the
steps done; ``kick`` returns a :class:`Ticket`; :attr:`Engine.configuration`
(version and preset read together), :attr:`Engine.crash`, :attr:`Engine.error`,
:attr:`Engine.error_traceback`, :attr:`Engine.alive`, :attr:`Engine.speed`,
:meth:`Engine.reset_counters`; :attr:`Engine.scenario_origin`; :class:`Snapshot`
also has ``k``, ``error``, ``wall``; :class:`Counters` also has ``realigned``, ``cpu_seconds``,
``cpu_fraction``, ``changes_applied``, ``sim_time``, ``lateness_max``;
:func:`stop_all`.

Testing hook: ``Engine._inject_exception(exc)`` makes the simulation thread
raise ``exc`` at the next step boundary.

History
-------
:meth:`Engine.history` returns a dict of arrays, one row per recorded step,
oldest first: ``t`` (K,), ``state`` (K, 12), ``reference`` (K, 4),
``commands`` (K, N), ``thrusts`` (K, N), ``saturated`` (K, N) bool,
``internals`` (K, 7) and ``estimate`` (K, 12), with the meaning of the :class:`Snapshot` fields of the
same name (``simulation.SimulationResult`` uses the plural names for the same
columns).
"""

from __future__ import annotations

import atexit
import collections
import logging
import math
import os
import signal
import sys
import threading
import time
import traceback
import weakref
from dataclasses import dataclass, field

import numpy as np

from .changes import add_mass_change, apply_change, merge_change, rotor_efficiency_change
from .errors import PresetError
from .kernels import closed_loop as kcl
from .kernels import control as kc
from .kernels import estimation as ke
from .kernels import plant as kp
from .kernels.reference import reference_at
from .presets import Preset, preset_from_dict
from .config.scenario import event_step
from .scenario_player import (
    FiredEvent,
    Plan,
    PlayState,
    ScenarioStatus,
    derive_chain,
    scenario_status,
)
from .simulation import (
    allocate_records,
    Crash,
    LoopSetup,
    crash_from_status,
    reset_controller_memory,
    setup_loop,
)
from .validation import Limit, check_number, check_vector

__all__ = [
    "Change", "Configuration", "Counters", "Engine", "Event", "FiredEvent", "ScenarioStatus", "Snapshot", "Ticket",
    "install_signal_handlers", "stop_all",
]  # fmt: skip

log = logging.getLogger(__name__)

STATUSES = ("running", "paused", "crashed", "stopped", "error")
SPEED_LIMIT = Limit(0.1, 10.0, "x")
HISTORY_LIMIT = Limit(1.0, 600.0, "s")
RECORD_LIMIT = Limit(1.0, 10000.0, "Hz")
CHUNK_LIMIT = Limit(1.0e-4, 0.1, "s")
LAG_LIMIT = Limit(0.01, 10.0, "s")
KICK_DURATION = Limit(0.0, 10.0, "s", low_open=True)
KICK_FORCE = Limit(-1.0e4, 1.0e4, "N")
KICK_TORQUE = Limit(-1.0e3, 1.0e3, "N m")
PAYLOAD = Limit(-1000.0, 1000.0, "kg")
#: most rows one chunk writes into the history (chunks are shortened to fit)
ROWS_PER_CHUNK = 256
#: chunk lateness samples kept for the percentiles (about 80 s at 200 chunks/s)
LATENESS_SAMPLES = 16384
#: events kept in the log
MAX_EVENTS = 10000
#: pieces a kick is at least cut into (chunk shortening while it is active)
KICK_PIECES = 10
#: window of the achieved real-time factor and CPU share [s of wall time]
RTF_WINDOW = 2.0
_SAT_TOL = 1e-12


# ---------------------------------------------------------------- data types
@dataclass(frozen=True, eq=False)
class Snapshot:
    """The engine's state after a step boundary. Immutable; its arrays are read-only.

    Attributes
    ----------
    t : float
        Simulated time [s] (``k * dt``).
    state : (12,)
        The script's 12-state ``[p, p_dot, psi, psi_dot]``.
    quaternion : (4,)
        Attitude ``(w, x, y, z)``, body to inertial.
    body_rates : (3,)
        ``omega`` [rad/s].
    reference : (4,)
        ``[x, y, z, yaw]`` reference at ``t``.
    commands : (N,)
        Rotor thrust commands held by the controller [N].
    thrusts : (N,)
        Thrusts produced [N] (after saturation, lag and efficiency).
    saturated : (N,) bool
        Whether each command is outside its rotor's ``[thrust_min, thrust_max]``.
    internals : (7,)
        Held controller outputs ``omega_ref`` (3) [rad/s], ``f_total`` [N], ``tau`` (3) [N m].
    integrators : (9,)
        Controller integrator states in the PID row order (position x y z,
        attitude roll pitch yaw, rate roll pitch yaw; LQR uses the rows of its channels).
    config_version : int
        Version of the configuration this state was computed with.
    status : str
    crash : str or None
        Reason of the crash (see :attr:`Engine.crash` for its time).
    speed : float
        Speed factor asked for.
    rtf : float
        Real-time factor achieved over the last ~2 s of running (0 when not running).
    k : int
        Global plant step.
    error : str or None
        Message of the exception that stopped the simulation (status ``"error"``).
    wall : float
        ``time.perf_counter()`` when it was published.
    estimate : (12,)
        The estimated 12-state the controllers use (equal to ``state`` when ideal).
    """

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
    k: int = 0
    error: str | None = None
    wall: float = 0.0
    estimate: np.ndarray | None = None

    @property
    def position(self) -> np.ndarray:
        return self.state[0:3]

    @property
    def attitude(self) -> np.ndarray:
        """(roll, pitch, yaw) [rad]."""
        return self.state[6:9]


@dataclass(frozen=True)
class Counters:
    """Engine statistics.

    ``lateness_*`` are over the last :data:`LATENESS_SAMPLES` paced chunks [s];
    ``rtf`` and ``cpu_fraction`` over the last ~2 s of running (``cpu_fraction``:
    CPU time of the simulation thread per wall second, 1.0 = one core).
    """

    steps: int
    chunks: int
    overruns: int
    rtf: float
    lateness_p50: float
    lateness_p99: float
    realigned: int = 0
    cpu_seconds: float = 0.0
    cpu_fraction: float = 0.0
    changes_applied: int = 0
    sim_time: float = 0.0
    lateness_max: float = 0.0


@dataclass(frozen=True)
class Event:
    """One entry of the event log: simulated time [s], kind, description."""

    t: float
    kind: str
    text: str
    wall: float = field(default=0.0, compare=False)


class Ticket:
    """Handle of a request to the engine; :meth:`wait` until the engine applied it.

    Times are ``time.perf_counter()`` values: ``submitted`` (the request was
    made), ``queued`` (validated and packed, put on the engine's inbox),
    ``applied`` (the simulation thread applied it, at a step boundary) and
    ``first_step`` (the first chunk after it started computing; ``None`` until
    then).
    """

    def __init__(self, engine, what: str):
        self._engine = weakref.ref(engine)
        self.what = what
        self.submitted = time.perf_counter()
        self.queued: float | None = None
        self.applied: float | None = None
        self.first_step: float | None = None
        self.result = None
        self.error: str | None = None
        self._done = threading.Event()

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the request was applied (or ``timeout`` s); True if it was applied."""
        eng = self._engine()
        if eng is not None and not self._done.is_set():
            eng._service(self, timeout)
        else:
            self._done.wait(timeout)
        return self._done.is_set() and self.error is None

    @property
    def latency(self) -> float | None:
        """Seconds from the request to the start of the first step that used it."""
        return None if self.first_step is None else self.first_step - self.submitted

    def _finish(self, result=None, error: str | None = None):
        if self.applied is None:
            self.applied = time.perf_counter()
        self.result = result
        self.error = error
        self._done.set()

    def __repr__(self):
        state = "done" if self.done else "pending"
        return f"<{type(self).__name__} {self.what} {state}>"


class Change(Ticket):
    """A submitted configuration change: ``version`` is the engine's
    :attr:`~Engine.config_version` once it is applied; ``preset`` the whole
    configuration it installs."""

    def __init__(self, engine, what, version: int, preset: Preset):
        super().__init__(engine, what)
        self.version = version
        self.preset = preset


@dataclass(frozen=True)
class Configuration:
    """A configuration version and its preset, read together."""

    version: int
    preset: Preset


@dataclass(frozen=True, eq=False)
class _Active:
    """A packed configuration: what the simulation thread runs with. Never mutated."""

    version: int
    preset: Preset
    setup: LoopSetup
    dt: float
    record_every: int
    n_rotors: int
    ctrl_type: float
    lo: np.ndarray
    hi: np.ndarray
    eff: np.ndarray
    inv_mass: float
    J_inv: np.ndarray


@dataclass
class _Kick:
    force: np.ndarray
    torque: np.ndarray
    duration: float
    start: float = 0.0

    @property
    def end(self) -> float:
        return self.start + self.duration


# ------------------------------------------------------------------- history
_HISTORY_FIELDS = ("t", "state", "reference", "commands", "thrusts", "internals", "estimate", "saturated")


class _Ring:
    """Preallocated ring of decimated rows; one writer (the simulation thread), lock-free readers."""

    def __init__(self, keep: int, n_rotors: int):
        self.keep = keep
        self.cap = keep + ROWS_PER_CHUNK + 16
        cap = self.cap
        self.arrays = {
            "t": np.zeros(cap),
            "state": np.zeros((cap, 12)),
            "reference": np.zeros((cap, 4)),
            "commands": np.zeros((cap, n_rotors)),
            "thrusts": np.zeros((cap, n_rotors)),
            "internals": np.zeros((cap, kcl.N_AUX)),
            "estimate": np.zeros((cap, 12)),
            "saturated": np.zeros((cap, n_rotors), dtype=bool),
        }
        self.count = 0  # rows ever written; published after the rows

    def write(self, rec, rows: int, lo, hi):
        if rows <= 0:
            return
        t, st, ref, cmd, thr, aux, est, *_new = rec
        c = cmd[:rows]
        sat = (c < lo - _SAT_TOL) | (c > hi + _SAT_TOL)
        cap = self.cap
        i0 = self.count % cap
        first = min(rows, cap - i0)
        for name, src in zip(_HISTORY_FIELDS, (t, st, ref, cmd, thr, aux, est, sat)):
            a = self.arrays[name]
            a[i0 : i0 + first] = src[:first]
            if first < rows:
                a[: rows - first] = src[first:rows]
        self.count += rows

    def read(self, seconds: float | None) -> dict:
        cap = self.cap
        c1 = self.count
        start = c1 - min(c1, self.keep)
        if seconds is not None and c1 > start:
            t_all = self.arrays["t"][np.arange(start, c1) % cap]
            start += int(np.searchsorted(t_all, t_all[-1] - seconds - 1e-9, side="left"))
        idx = np.arange(start, c1) % cap
        out = {name: a[idx] for name, a in self.arrays.items()}
        # rows a concurrent write may have overwritten while we copied (oldest first)
        drop = self.count + ROWS_PER_CHUNK - cap - start
        if drop > 0:
            out = {name: a[drop:] for name, a in out.items()}
        return out


# -------------------------------------------------------------------- engine
class Engine:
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
        Nice value for the simulation thread (Linux; lower runs first, below
        0 needs privileges; a refusal is logged and ignored). On a machine
        whose cores are busy with other programs, a negative value keeps the
        deadlines; None leaves the thread as it is.
    """

    #: newest posted scenario plan while a run is armed (the submit-lock holder's view; None: none armed)
    _sc_posted: Plan | None = None

    def __init__(
        self,
        preset,
        history_seconds: float = 30.0,
        *,
        record_hz: float = 200.0,
        chunk_seconds: float = 0.005,
        max_lag: float = 0.25,
        switch_interval: float | None = 0.001,
        priority: int | None = None,
        name: str | None = None,
    ):
        if isinstance(preset, dict):
            preset = preset_from_dict(preset)
        if not isinstance(preset, Preset):
            raise PresetError(f"must be a Preset or a preset mapping, got {type(preset).__name__}", "preset")
        self._history_seconds = check_number(history_seconds, "history_seconds", HISTORY_LIMIT)
        self._record_hz = check_number(record_hz, "record_hz", RECORD_LIMIT)
        self._chunk_seconds = check_number(chunk_seconds, "chunk_seconds", CHUNK_LIMIT)
        self._max_lag = check_number(max_lag, "max_lag", LAG_LIMIT)
        self._switch_interval = switch_interval
        if priority is not None and (isinstance(priority, bool) or not isinstance(priority, int) or not -20 <= priority <= 19):
            raise PresetError(f"must be an integer nice value in [-20, 19], got {priority!r}", "priority")
        self._priority = priority
        self.name = name or preset.name
        preset = self._revalidate(preset)
        active = self._pack(preset, 0)
        # ---- shared between threads
        self._submit_lock = threading.Lock()  # newest submitted configuration and version counter
        self._run_lock = threading.Lock()  # held by whoever advances the simulation
        self._ctl_lock = threading.RLock()  # start / stop (re-entrant: a signal handler may stop inside start)
        self._inbox: collections.deque = collections.deque()
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self._stop_flag = False
        self._base = preset  # newest submitted configuration
        self._next_version = 1
        # ---- owned by the run-lock holder (read by others as whole objects only)
        self._active = active
        self._mode = "paused"
        self._halt: str | None = None  # "crashed" | "error"
        self._stopped = True  # no thread started yet, or stop() was called
        self._crash: Crash | None = None
        self._error: str | None = None
        self._error_tb: str | None = None
        self._speed = 1.0
        self._events: collections.deque = collections.deque(maxlen=MAX_EVENTS)
        self._kicks: list[_Kick] = []
        self._just_applied: list[Ticket] = []
        self._crash_status = np.zeros(3)
        self._rec_buf = None
        self._in_chunk = False
        self._due_now = False
        self._thread_ident = None
        self._cpu0 = 0.0
        self._cpu = 0.0
        self._rtf = 0.0
        self._cpu_fraction = 0.0
        self._rtf_window: collections.deque = collections.deque()
        self._anchor_wall = time.perf_counter()
        self._anchor_k = 0
        self._reset_counters()
        self._load_state(active)
        self._publish()
        self._init_scenario(preset, active)

    # ------------------------------------------------------------ lifecycle
    def start(self, paused: bool = False) -> None:
        """Start the simulation thread (running at the current speed, or paused)."""
        with self._ctl_lock:
            if self._thread is not None and self._thread.is_alive():
                raise RuntimeError("the engine is already running")
            with self._run_lock:  # no direct (thread-less) drain in progress
                self._stop_flag = False
                self._stopped = False
                self._mode = "paused" if paused else "running"
                if self._switch_interval is not None and sys.getswitchinterval() > self._switch_interval:
                    sys.setswitchinterval(self._switch_interval)
                self._thread = threading.Thread(target=self._run, name=f"nrotor-engine {self.name}", daemon=True)
                _ENGINES.add(self)
                self._thread.start()

    def stop(self, timeout: float = 2.0) -> bool:
        """Stop the simulation thread and join it; True if it has ended."""
        with self._ctl_lock:
            self._stop_flag = True
            self._wake.set()
            t = self._thread
            if t is not None and t is not threading.current_thread():
                t.join(timeout)
            joined = t is None or not t.is_alive()
            self._stopped = True
            if joined and self._run_lock.acquire(timeout=0.1):
                try:
                    self._publish()
                finally:
                    self._run_lock.release()
            return joined

    close = stop

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    @property
    def alive(self) -> bool:
        """Whether the simulation thread runs."""
        t = self._thread
        return t is not None and t.is_alive()

    # ------------------------------------------------------------- controls
    def pause(self, timeout: float | None = 5.0) -> bool:
        """Pause at the next step boundary; True once paused (or halted)."""
        return bool(self._call("pause", None, timeout).result)

    def resume(self, timeout: float | None = 5.0) -> bool:
        """Resume running; False (nothing done) while crashed or in error: reset first."""
        return bool(self._call("resume", None, timeout).result)

    def step(self, n: int = 1, timeout: float | None = None) -> int:
        """Advance ``n`` plant steps (pausing first if running); returns the steps done.

        Fewer than ``n`` on a crash; 0 while crashed or in error.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 100_000_000:
            raise PresetError(f"must be an integer in [1, 100000000], got {n!r}", "steps")
        ticket = self._call("step", int(n), timeout)
        return int(ticket.result or 0)

    def reset(self, start: str | None = None, timeout: float | None = 5.0) -> None:
        """Back to the configuration's initial state (t = 0, controller memory cleared).

        ``start`` ("hover" or "ground") also sets ``simulation.start`` of the
        configuration. Clears a crash or error (status becomes "paused" then),
        pending kicks and the history; keeps running if it was. While a scenario
        run is armed, a reset replays it from the start (:meth:`play_scenario`).
        """
        if start is not None and start not in ("hover", "ground"):
            raise PresetError(f"must be 'hover' or 'ground', got {start!r}", "simulation.start")
        with self._submit_lock:
            if self._sc_posted is not None:  # a scenario run is armed: replay it from the start
                ticket = self._queue_play(self._origin_with_start(start), time.perf_counter(), "reset",
                                          event=("reset", "reset: the scenario plays from the start"))  # fmt: skip
            elif start is not None and start != self._base.simulation.start:
                data = self._base.to_dict()
                data["simulation"]["start"] = start
                preset = self._validate(data, self._base)
                ticket = self._queue_config(preset, time.perf_counter(), "reset", reset=True,
                                            event=("reset", f"reset to the initial state, start: {start}"))  # fmt: skip
            else:
                ticket = Ticket(self, "reset")
                self._post(("reset", ticket, None))
        self._service(ticket, timeout)

    def set_speed(self, speed: float, timeout: float | None = 5.0) -> None:
        """Simulated seconds per wall second, 0.1 .. 10."""
        s = check_number(speed, "speed", SPEED_LIMIT)
        self._call("speed", s, timeout)

    @property
    def speed(self) -> float:
        return self._speed

    # ------------------------------------------------------ configuration
    def submit(self, changes: dict) -> Change:
        """Merge ``changes`` (preset format) into the configuration (:func:`nrotor_core.changes.deep_merge`).

        Raises
        ------
        PresetError
            The merged configuration is invalid or cannot be packed (nothing changes).
        """
        t0 = time.perf_counter()
        if not isinstance(changes, dict):
            raise PresetError(f"a change must be a mapping in the preset format, got {type(changes).__name__}")
        with self._submit_lock:
            base, first = self._base_and_fired()
            data = merge_change(base.to_dict(), changes)
            rotors = data.get("vehicle", {}).get("rotors") if isinstance(data.get("vehicle"), dict) else None
            if isinstance(rotors, list) and len(rotors) != base.vehicle.n_rotors:
                raise PresetError(self._rotor_count_message(base.vehicle.n_rotors, len(rotors)), "vehicle.rotors")
            preset = self._validate(data, base)
            return self._queue_config(preset, t0, "change", fired=first)

    def submit_preset(self, preset: Preset) -> Change:
        """Replace the whole configuration, keeping the flight state (same rotor count)."""
        t0 = time.perf_counter()
        preset = self._revalidate(preset)
        with self._submit_lock:
            return self._queue_config(preset, t0, "preset")

    def load_preset(self, preset: Preset, timeout: float | None = 10.0) -> Change:
        """Replace the configuration and reset to its initial state (any rotor count)."""
        t0 = time.perf_counter()
        preset = self._revalidate(preset)
        with self._submit_lock:
            change = self._queue_play(preset, t0, "load", event=("preset", f"loaded preset {preset.name!r}"))
        self._service(change, timeout)
        return change

    @property
    def preset(self) -> Preset:
        """The configuration in use."""
        return self._active.preset

    @property
    def config_version(self) -> int:
        return self._active.version

    @property
    def configuration(self) -> Configuration:
        """The configuration in use with its version, read together."""
        a = self._active
        return Configuration(a.version, a.preset)

    # --------------------------------------------------------------- events
    def kick(self, force=(0.0, 0.0, 0.0), torque=(0.0, 0.0, 0.0), duration: float = 0.05) -> Ticket:
        """A disturbance: ``force`` [N] (inertial) and ``torque`` [N m] (body) for ``duration`` s."""
        f = np.array(check_vector(force, "kick.force", 3, KICK_FORCE))
        tq = np.array(check_vector(torque, "kick.torque", 3, KICK_TORQUE))
        d = check_number(duration, "kick.duration", KICK_DURATION)
        ticket = Ticket(self, "kick")
        self._post(("kick", ticket, _Kick(f, tq, d)))
        return ticket

    def set_rotor_efficiency(self, index: int, value: float, *, _kind: str = "rotor_efficiency") -> Change:
        """Efficiency of rotor ``index`` (0-based) of the true vehicle; the controller's belief stays."""
        t0 = time.perf_counter()
        v = check_number(value, "rotor efficiency", Limit(0.0, 1.0, ""))
        with self._submit_lock:
            base = self._base
            preset = apply_change(base, rotor_efficiency_change(base, index, v))
            old = base.vehicle.rotors[index].efficiency
            words = {"rotor_failure": "failed", "rotor_repair": "repaired"}.get(_kind, "efficiency")
            text = f"rotor {index} {words}: efficiency {old:g} -> {v:g}"
            return self._queue_config(preset, t0, _kind, event=(_kind, text))

    def fail_rotor(self, index: int) -> Change:
        """Rotor ``index`` (0-based) of the true vehicle stops producing thrust."""
        return self.set_rotor_efficiency(index, 0.0, _kind="rotor_failure")

    def repair_rotor(self, index: int) -> Change:
        """Rotor ``index`` (0-based) of the true vehicle back to efficiency 1."""
        return self.set_rotor_efficiency(index, 1.0, _kind="rotor_repair")

    def add_mass(self, dm: float) -> Change:
        """Payload ``dm`` kg (negative: drop) on the true vehicle, at its CoG; the controller's belief stays."""
        t0 = time.perf_counter()
        dm = check_number(dm, "payload", PAYLOAD)
        with self._submit_lock:
            base = self._base
            preset = apply_change(base, add_mass_change(base, dm))
            text = f"payload {dm:+g} kg: mass {base.vehicle.mass:g} -> {preset.vehicle.mass:g} kg"
            return self._queue_config(preset, t0, "payload", event=("payload", text))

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
        t0 = time.perf_counter()
        with self._submit_lock:
            origin = self._sc_origin
            if not origin.scenario:
                raise PresetError("this configuration has no scenario (a 'scenario:' list of timed events, "
                                  "see presets/README.md)", "scenario")  # fmt: skip
            change = self._queue_play(origin, t0, "scenario",
                                      event=("scenario", f"scenario: play from the start ({len(origin.scenario)} events)"))  # fmt: skip
        self._service(change, timeout)
        return change

    def stop_scenario(self, timeout: float | None = 5.0) -> bool:
        """Disarm the scenario run: no further event fires; the configuration stays as it is.

        Returns once the simulation thread has disarmed it; False if no run was armed.
        """
        with self._submit_lock:
            plan = self._sc_posted
            if plan is None:
                return False
            ticket = Ticket(self, "scenario_stop")
            self._post(("scenario_stop", ticket, None))
            self._service(ticket, timeout)  # the simulation thread never takes the submit lock
            n = ticket.result if ticket.done and ticket.error is None else self._sc.fired_in(plan)
            self._base = plan.after(n).preset
            self._sc_posted = None
        return True

    def scenario_status(self) -> ScenarioStatus:
        """Where the scenario is: timeline, armed/playing, next event and time to it, events fired."""
        return scenario_status(self._sc, self._sc_origin.scenario, self._snap.t)

    @property
    def scenario_origin(self) -> Preset:
        """The configuration the scenario starts from (what :meth:`play_scenario` restores)."""
        return self._sc_origin

    # ------------------------------------------------------------ telemetry
    def snapshot(self) -> Snapshot:
        """The latest published :class:`Snapshot` (no lock)."""
        return self._snap

    def history(self, seconds: float | None = None) -> dict:
        """The last ``seconds`` (default: all kept, at least ``history_seconds``) of decimated rows."""
        if seconds is not None:
            seconds = check_number(seconds, "seconds", Limit(0.0, 1e9, "s"))
        return self._ring.read(seconds)

    @property
    def history_seconds(self) -> float:
        return self._history_seconds

    @property
    def events(self) -> list[Event]:
        return list(self._events)

    @property
    def counters(self) -> Counters:
        n = min(self._lat_count, LATENESS_SAMPLES)
        if n:
            lat = self._lat[:n].copy()
            p50, p99 = (float(v) for v in np.percentile(lat, [50.0, 99.0]))
            lmax = float(lat.max())
        else:
            p50 = p99 = lmax = 0.0
        running = self.status == "running"
        return Counters(
            steps=self._steps, chunks=self._chunks, overruns=self._overruns,
            rtf=self._rtf if running else 0.0, lateness_p50=p50, lateness_p99=p99,
            realigned=self._realigned, cpu_seconds=self._cpu, cpu_fraction=self._cpu_fraction if running else 0.0,
            changes_applied=self._changes_applied, sim_time=self._snap.t, lateness_max=lmax,
        )  # fmt: skip

    def reset_counters(self) -> None:
        """Zero the counters (at the next step boundary)."""
        self._call("reset_counters", None, 5.0)

    @property
    def status(self) -> str:
        if self._stopped and (self._thread is not None or self._halt is None):
            return "stopped"
        return self._halt or self._mode

    @property
    def crash(self) -> Crash | None:
        """Why and when the vehicle crashed (status "crashed"), else None."""
        return self._crash

    @property
    def error(self) -> str | None:
        """Message of the exception that stopped the simulation (status "error"), else None."""
        return self._error

    @property
    def error_traceback(self) -> str | None:
        return self._error_tb

    def __repr__(self):
        return f"<Engine {self.name!r} {self.status} t={self._snap.t:.3f} s v{self.config_version}>"

    # ============================================================ internals
    # ---- caller side
    @staticmethod
    def _validate(data: dict, base: Preset) -> Preset:
        return preset_from_dict(data, source=base.source)

    @staticmethod
    def _revalidate(preset) -> Preset:
        if not isinstance(preset, Preset):
            raise PresetError(f"must be a Preset, got {type(preset).__name__}", "preset")
        return preset_from_dict(preset.to_dict(), source=preset.source)

    @staticmethod
    def _rotor_count_message(old: int, new: int) -> str:
        return (f"a change cannot change the number of rotors ({old} -> {new}) during a flight; "
                "load the preset instead (load_preset resets to its initial state)")  # fmt: skip

    def _pack(self, preset: Preset, version: int) -> _Active:
        """Trim, LQR design, allocation, plant arrays: everything the kernel needs (caller's thread)."""
        try:
            setup = setup_loop(preset)
        except PresetError:
            raise
        except Exception as err:  # noqa: BLE001 - TrimError, LayoutError, a failed LQR design...
            raise PresetError(f"the configuration cannot be applied: {type(err).__name__}: {err}") from None
        body, _J, J_inv, rotors = setup.plant
        dt = float(setup.dt)
        every = max(1, math.ceil(1.0 / (self._record_hz * dt) - 1e-9))
        return _Active(
            version=version, preset=preset, setup=setup, dt=dt, record_every=every,
            n_rotors=rotors.shape[0], ctrl_type=float(setup.ctrl.cs[kc.C_TYPE]),
            lo=rotors[:, kp.R_FMIN].copy(), hi=rotors[:, kp.R_FMAX].copy(), eff=rotors[:, kp.R_EFF].copy(),
            inv_mass=1.0 / float(body[kp.B_MASS]), J_inv=np.array(J_inv),
        )  # fmt: skip

    def _queue_config(self, preset, t0, what, *, reset=False, event=None, fired=None) -> Change:
        """Pack and enqueue a validated configuration. The caller holds ``_submit_lock``.

        ``fired``: while a scenario run is armed, how many of its events had fired in the
        configuration ``preset`` was derived from (default: as many as have fired now); the
        events the thread fires meanwhile are then re-applied on top of ``preset``."""
        if not reset and preset.vehicle.n_rotors != self._base.vehicle.n_rotors:
            raise PresetError(self._rotor_count_message(self._base.vehicle.n_rotors, preset.vehicle.n_rotors),
                              "vehicle.rotors")  # fmt: skip
        if not reset and preset.scenario != self._base.scenario:
            self._sc_origin = preset  # a new timeline starts from the configuration that brought it
        if not reset and self._sc_posted is not None:  # a scenario run is armed: later events go on top
            return self._queue_continuation(preset, t0, what, event, fired)
        version = self._next_version
        active = self._pack(preset, version)
        self._next_version += 1
        self._base = preset
        change = Change(self, what, version, preset)
        change.submitted = t0
        self._post(("config", change, (active, reset, event)))
        return change

    # ---- scenario, caller side (submit-lock holder; see the module notes)
    @property
    def _base(self) -> Preset:
        """The newest submitted configuration, which the next change is merged into; while a
        scenario run is armed, the run's configuration after the events fired so far."""
        plan = self._sc_posted
        if plan is None:
            return self._base_cfg
        return plan.after(self._sc.fired_in(plan)).preset

    def _base_and_fired(self) -> tuple:
        """``(_base, events fired in it)``, read together (fired is None when no run is armed)."""
        plan = self._sc_posted
        if plan is None:
            return self._base_cfg, None
        n = self._sc.fired_in(plan)
        return plan.after(n).preset, n

    @_base.setter
    def _base(self, preset: Preset) -> None:
        self._base_cfg = preset

    def _pack_next(self, preset: Preset) -> _Active:
        """:meth:`_pack` with the next version number (the caller holds ``_submit_lock``)."""
        active = self._pack(preset, self._next_version)
        self._next_version += 1
        return active

    def _init_scenario(self, preset: Preset, active: _Active) -> None:
        """``__init__``: the origin is the preset given; its scenario (if any) is armed at t = 0."""
        self._sc_origin = preset
        self._sc_runs = 0
        self._sc = PlayState()
        if preset.scenario:
            self._sc_runs = 1
            plan = Plan(1, preset.scenario, 0, derive_chain(preset, preset.scenario, 0, self._pack_next, active))
            self._sc_posted = plan
            self._sc = PlayState(plan, True)
            self._scenario_fire()  # events at t = 0

    def _origin_with_start(self, start: str | None) -> Preset:
        origin = self._sc_origin
        if start is None or start == origin.simulation.start:
            return origin
        data = origin.to_dict()
        data["simulation"]["start"] = start
        return self._validate(data, origin)

    def _queue_play(self, origin: Preset, t0: float, what: str, *, event) -> Change:
        """Rewind to ``origin`` and arm its scenario (disarm if it has none): pack the whole
        chain here, then enqueue it. The caller holds ``_submit_lock``."""
        events = origin.scenario
        if events:
            plan = Plan(self._sc_runs + 1, events, 0, derive_chain(origin, events, 0, self._pack_next))
            active = plan.chain[0]
        else:
            plan, active = None, self._pack_next(origin)
        self._sc_runs += 1
        self._sc_origin = origin
        self._base = origin
        self._sc_posted = plan
        change = Change(self, what, active.version, origin)
        change.submitted = t0
        self._post(("play", change, (plan, active, event)))
        return change

    def _queue_continuation(self, preset: Preset, t0: float, what: str, event, fired=None) -> Change:
        """A live change while a run is armed: ``preset`` (the change applied to the
        configuration after the first ``fired`` events) and the remaining events derived on top."""
        plan = self._sc_posted
        first = self._sc.fired_in(plan) if fired is None else max(fired, plan.first)
        new = Plan(plan.run, plan.events, first, derive_chain(preset, plan.events, first, self._pack_next))
        self._sc_posted = new
        change = Change(self, what, new.chain[0].version, preset)
        change.submitted = t0
        self._post(("plan", change, (new, event)))
        return change

    def _post(self, command) -> None:
        command[1].queued = time.perf_counter()
        self._inbox.append(command)
        self._wake.set()
        if not self.alive and self._run_lock.acquire(blocking=False):
            try:
                self._direct_drain()
            finally:
                self._run_lock.release()

    def _call(self, kind, arg, timeout) -> Ticket:
        ticket = Ticket(self, kind)
        self._post((kind, ticket, arg))
        self._service(ticket, timeout)
        return ticket

    def _service(self, ticket: Ticket, timeout: float | None) -> bool:
        """Wait for ``ticket``; with no simulation thread, drain the inbox in this thread."""
        end = math.inf if timeout is None else time.perf_counter() + timeout
        while not ticket.done:
            t = self._thread
            if t is not None and t.is_alive():
                if t is threading.current_thread():
                    raise RuntimeError("cannot wait for the engine from its own thread")
                ticket._done.wait(max(0.0, min(0.05, end - time.perf_counter())))
            elif self._run_lock.acquire(timeout=max(0.0, min(0.05, end - time.perf_counter()))):
                try:
                    if not self.alive:
                        self._direct_drain()
                finally:
                    self._run_lock.release()
            if time.perf_counter() >= end:
                break
        return ticket.done

    def _direct_drain(self) -> None:
        """Apply the inbox in the calling thread (no simulation thread; run lock held)."""
        try:
            self._drain()
        except Exception as exc:  # noqa: BLE001 - reported, never silenced
            self._fail(exc)

    # ---- simulation side (run-lock holder)
    def _run(self) -> None:
        with self._run_lock:
            self._thread_ident = threading.get_ident()
            if self._priority is not None:
                try:
                    os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), self._priority)
                except (OSError, AttributeError) as err:
                    log.warning("nrotor engine %r: cannot set the thread's nice value to %d (%s)", self.name, self._priority, err)
            self._cpu0 = time.thread_time()
            self._realign()
            try:
                self._publish()
                self._loop()
            except BaseException as exc:  # _loop handles Exception; this is the last resort
                self._fail(exc)
                raise
            finally:
                self._thread_ident = None
                try:
                    self._publish()
                except Exception:  # noqa: BLE001, S110 - the state was reported by _fail already
                    pass

    def _loop(self) -> None:
        while not self._stop_flag:
            try:
                self._wake.clear()
                self._drain()
                if self._stop_flag:
                    break
                if self._halt or self._mode != "running":
                    self._wake.wait(0.5)
                    continue
                a = self._active
                n = self._chunk_steps(a, self._chunk_seconds * self._speed)
                if self._due_now:  # a change or kick came in: run the steps already due (at least one) now
                    self._due_now = False
                    elapsed = (time.perf_counter() - self._anchor_wall) * self._speed
                    due = int(elapsed / a.dt + 1e-9) + self._anchor_k - self._k
                    n = min(n, max(1, due))
                deadline = self._anchor_wall + (self._k + n - self._anchor_k) * a.dt / self._speed
                now = time.perf_counter()
                if now < deadline:
                    if self._wake.wait(deadline - now):
                        continue  # a command came in: apply it first, then re-plan
                    now = time.perf_counter()
                if now - deadline > self._max_lag:  # far behind: drop the backlog, keep pacing from now
                    self._realigned += 1
                    self._anchor_wall = now - (n * a.dt / self._speed)
                    self._anchor_k = self._k
                self._advance(n, deadline)  # lateness is measured against the deadline it missed
                self._scenario_fire()
            except Exception as exc:  # noqa: BLE001 - reported, never silenced
                self._fail(exc)

    def _chunk_steps(self, a: _Active, sim_seconds: float | None) -> int:
        """Steps of the next chunk: ``sim_seconds`` of simulated time (None: as many as fit the record buffer)."""
        most = (ROWS_PER_CHUNK - 2) * a.record_every
        n = most if sim_seconds is None else max(1, round(sim_seconds / a.dt))
        if self._kicks:
            shortest = min(k.duration for k in self._kicks)
            n = min(n, max(1, int(shortest / (KICK_PIECES * a.dt))))
        k_event = self._sc.next_step(a.dt)
        if k_event is not None and k_event > self._k:  # end the chunk exactly at the next scenario event
            n = min(n, k_event - self._k)
        return min(n, most)

    def _drain(self) -> None:
        finished = []
        try:
            while True:
                try:
                    kind, ticket, arg = self._inbox.popleft()
                except IndexError:
                    break
                try:
                    result = getattr(self, "_do_" + kind)(ticket, arg)
                except BaseException as exc:
                    ticket._finish(error=f"{type(exc).__name__}: {exc}")
                    raise
                finished.append((ticket, result))
        finally:
            if finished:
                self._publish()
            for ticket, result in finished:
                ticket._finish(result)

    def _do_config(self, change: Change, arg):
        active, reset, event = arg
        old = self._active
        if active.n_rotors != old.n_rotors and not reset:  # guarded in _queue_config already
            raise RuntimeError("a change of the rotor count needs a reset")
        self._active = active
        self._changes_applied += 1
        change.applied = time.perf_counter()
        self._just_applied.append(change)
        if reset:
            self._reset_state(active, *(event or ("reset", "reset to the initial state")))
            return active.version
        if active.ctrl_type != old.ctrl_type:  # pid <-> lqr: their integrators mean different things
            reset_controller_memory(self._mem)
        active.setup.carry_estimation(self._emem, old.setup, self._x, self._motor)
        if active.dt != old.dt:
            self._k = round(self._k * old.dt / active.dt)
            self._realign()
        if event:
            self._add_event(*event)
        self._due_now = True
        return active.version

    # ---- scenario, simulation side (run-lock holder)
    def _do_play(self, change: Change, arg):
        plan, active, event = arg
        self._sc = PlayState(plan, plan is not None)
        version = self._do_config(change, (active, True, event))
        self._scenario_fire()  # events at t = 0
        return version

    def _do_plan(self, change: Change, arg):
        plan, event = arg
        st = self._sc
        n = st.fired_in(plan)
        same = st.plan is not None and st.plan.run == plan.run
        self._sc = PlayState(plan, st.armed if same else True, n, st.fired if same else ())
        active = plan.after(n)  # includes the events that fired since the change was made
        change.version, change.preset = active.version, active.preset
        return self._do_config(change, (active, False, event))

    def _do_scenario_stop(self, ticket, _arg):
        st = self._sc
        if st.armed:
            self._sc = PlayState(st.plan, False, st.n, st.fired)
            self._add_event("scenario", f"scenario stopped after {st.n} of {len(st.plan.events)} events")
        return st.n

    def _scenario_fire(self) -> None:
        """Apply the armed events whose step has come (at a step boundary; only swaps references)."""
        st = self._sc
        if not st.armed or self._halt:
            return
        plan, n, fired = st.plan, st.n, st.fired
        while n < len(plan.events) and not self._halt:
            e = plan.events[n]
            a = self._active
            if self._k < event_step(e.t, a.dt):
                break
            t = self._k * a.dt
            n += 1
            fired += (FiredEvent(n - 1, t, e.describe()),)
            self._sc = PlayState(plan, True, n, fired)
            text = f"t = {e.t:g} s: {e.describe()}"
            if e.kind == "kick":  # the path of kick(): spread over its duration from this step
                v = e.value
                self._kicks.append(_Kick(np.array(v["force"], dtype=float), np.array(v["torque"], dtype=float),
                                         float(v["duration"]), start=t))  # fmt: skip
                self._due_now = True
                self._add_event("scenario", text)
            else:
                active = plan.after(n)
                change = Change(self, "scenario", active.version, active.preset)
                self._do_config(change, (active, False, ("scenario", text)))
                change._finish(active.version)
        if n != st.n:
            self._publish()

    def _do_reset(self, ticket, _arg):
        self._reset_state(self._active, "reset", "reset to the initial state")
        return True

    def _reset_state(self, active: _Active, kind: str, text: str):
        self._add_event(kind, text)
        self._load_state(active)
        self._halt = None
        self._crash = None
        self._error = None
        self._error_tb = None
        if self._mode == "running":
            self._realign()

    def _do_pause(self, ticket, _arg):
        if self._mode != "paused":
            self._mode = "paused"
            self._rtf_window.clear()
        return True

    def _do_resume(self, ticket, _arg):
        if self._halt:
            return False
        if self._mode != "running":
            self._mode = "running"
            self._realign()
        return True

    def _do_speed(self, ticket, speed):
        self._speed = speed
        self._realign()
        return speed

    def _do_kick(self, ticket, kick: _Kick):
        kick.start = self._k * self._active.dt
        self._kicks.append(kick)
        self._due_now = True
        f, tq = kick.force, kick.torque
        self._add_event(
            "kick",
            f"kick: force [{f[0]:g}, {f[1]:g}, {f[2]:g}] N, torque [{tq[0]:g}, {tq[1]:g}, {tq[2]:g}] N m "
            f"for {kick.duration * 1e3:g} ms",
        )
        return True

    def _do_step(self, ticket, n: int):
        if self._halt:
            return 0
        self._do_pause(ticket, None)
        done = 0
        in_thread = self._thread_ident == threading.get_ident()
        while done < n and not self._halt and not (in_thread and self._stop_flag):
            m = min(self._chunk_steps(self._active, None), n - done)
            done += self._advance(m, None)
            self._scenario_fire()
        return done

    def _do_reset_counters(self, ticket, _arg):
        self._reset_counters()
        return True

    def _do_raise(self, ticket, exc):
        raise exc

    def _inject_exception(self, exc: BaseException) -> Ticket:
        """Testing hook: the simulation thread raises ``exc`` at the next step boundary."""
        ticket = Ticket(self, "raise")
        self._post(("raise", ticket, exc))
        return ticket

    def _reset_counters(self):
        self._steps = 0
        self._chunks = 0
        self._overruns = 0
        self._realigned = 0
        self._changes_applied = 0
        self._lat = np.zeros(LATENESS_SAMPLES)
        self._lat_count = 0

    def _load_state(self, active: _Active):
        """The configuration's initial state; new history (the run lock holder, or __init__)."""
        s = active.setup
        self._x, self._motor, self._cmd, self._mem, self._emem = s.initial()
        self._backup = (self._x.copy(), self._motor.copy(), self._cmd.copy(), self._mem.copy(), self._emem.copy())
        self._k = 0
        self._kicks = []
        self._rtf_window.clear()
        keep = math.ceil(self._history_seconds * self._record_hz) + 2
        self._ring = _Ring(keep, active.n_rotors)

    def _records(self, a: _Active, n: int):
        rows = n // a.record_every + 2
        buf = self._rec_buf
        if buf is None or buf[0].shape[0] < rows or buf[3].shape[1] != a.n_rotors:
            size = max(rows, ROWS_PER_CHUNK)
            buf = allocate_records(size, a.n_rotors)
            self._rec_buf = buf
        return buf

    def _realign(self):
        self._anchor_wall = time.perf_counter()
        self._anchor_k = self._k
        self._rtf_window.clear()

    def _apply_kicks(self, a: _Active, t0: float, t1: float):
        keep = []
        for kick in self._kicks:
            overlap = min(t1, kick.end) - max(t0, kick.start)
            if overlap > 0.0:
                self._x[3:6] += kick.force * (overlap * a.inv_mass)
                self._x[10:13] += (a.J_inv @ kick.torque) * overlap
            if kick.end > t1 + 1e-12:
                keep.append(kick)
        self._kicks = keep

    def _advance(self, n: int, deadline: float | None) -> int:
        """Run ``n`` plant steps from ``k``; record, publish. Returns the steps done."""
        a = self._active
        dt = a.dt
        k0 = self._k
        bx, bm, bc, bmem, bemem = self._backup
        bx[:] = self._x
        bm[:] = self._motor
        bc[:] = self._cmd
        bmem[:] = self._mem
        bemem[:] = self._emem
        self._in_chunk = True
        if self._kicks:
            self._apply_kicks(a, k0 * dt, (k0 + n) * dt)
        if self._just_applied:
            now = time.perf_counter()
            for ch in self._just_applied:
                ch.first_step = now
            self._just_applied = []
        st = self._crash_status
        st[:] = 0.0
        rec = self._records(a, n)
        rows = kcl.closed_loop(
            self._x, self._motor, self._cmd, self._mem, self._emem, k0, n, dt, *a.setup.kernel_args(),
            a.record_every, *rec, st,
        )  # fmt: skip
        code = int(st[0])
        done = n
        if code != kcl.CRASH_NONE:
            done = max(1, round(st[1] / dt) - k0)
            if code == kcl.CRASH_NONFINITE:  # show the last finite state, drop the non-finite row
                self._x[:], self._motor[:], self._cmd[:], self._mem[:], self._emem[:] = bx, bm, bc, bmem, bemem
                rows -= 1
                self._k = k0
            else:
                self._k = k0 + done
        else:
            self._k = k0 + n
        self._ring.write(rec, rows, a.lo, a.hi)
        self._steps += done
        self._chunks += 1
        self._in_chunk = False
        if code != kcl.CRASH_NONE:
            self._crash = crash_from_status(st, a.preset.simulation)
            self._halt = "crashed"
            self._mode = "paused"
            self._kicks = []
            self._add_event("crash", f"crash at t = {self._crash.time:.4g} s: {self._crash.reason}", t=self._crash.time)
        now = time.perf_counter()
        if deadline is not None:
            late = now - deadline
            self._lat[self._lat_count % LATENESS_SAMPLES] = late
            self._lat_count += 1
            if late > self._chunk_seconds:
                self._overruns += 1
            if self._thread_ident is not None:
                self._cpu = time.thread_time() - self._cpu0
            self._update_rtf(now)
        self._publish(now)
        return done

    def _update_rtf(self, now: float):
        w = self._rtf_window
        t = self._k * self._active.dt
        w.append((now, t, self._cpu))
        while len(w) > 2 and now - w[0][0] > RTF_WINDOW:
            w.popleft()
        w0 = w[0]
        span = now - w0[0]
        if span > 0.05:
            self._rtf = (t - w0[1]) / span
            self._cpu_fraction = (self._cpu - w0[2]) / span
        else:
            self._rtf = self._speed

    def _add_event(self, kind: str, text: str, t: float | None = None):
        if t is None:
            t = self._k * self._active.dt
        self._events.append(Event(float(t), kind, text, time.time()))

    def _publish(self, now: float | None = None) -> None:
        a = self._active
        x = self._x
        t = self._k * a.dt
        state = np.empty(12)
        kp.state_from_internal(x, state)
        ref = np.empty(4)
        reference_at(a.setup.ref[0], a.setup.ref[1], t, ref)
        cmd = self._cmd.copy()
        thrusts = self._motor * a.eff
        sat = (cmd < a.lo - _SAT_TOL) | (cmd > a.hi + _SAT_TOL)
        arrays = (state, x[6:10].copy(), x[10:13].copy(), ref, cmd, thrusts, sat,
                  self._mem[kc.M_OMEGA_REF : kc.M_OMEGA_REF + kcl.N_AUX].copy(), self._mem[kc.M_INT : kc.M_INT + 9].copy())  # fmt: skip
        estimate = state.copy() if a.setup.estimation.ideal else self._emem[ke.M_EST : ke.M_EST + 12].copy()
        for arr in (*arrays, estimate):
            arr.flags.writeable = False
        status = self.status
        self._snap = Snapshot(
            t, *arrays, config_version=a.version, status=status,
            crash=self._crash.reason if self._crash else None, speed=self._speed,
            rtf=self._rtf if status == "running" else 0.0, k=self._k, error=self._error,
            wall=time.perf_counter() if now is None else now, estimate=estimate,
        )  # fmt: skip

    def _fail(self, exc: BaseException) -> None:
        """Report an exception of the simulation and halt in a clean state."""
        try:
            msg = f"{type(exc).__name__}: {exc}"
            tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
            log.error("nrotor engine %r: the simulation stopped on an exception\n%s", self.name, tb)
            if self._in_chunk:  # back to the last step boundary
                bx, bm, bc, bmem, bemem = self._backup
                self._x[:], self._motor[:], self._cmd[:], self._mem[:], self._emem[:] = bx, bm, bc, bmem, bemem
                self._in_chunk = False
            self._halt = "error"
            self._mode = "paused"
            self._error = msg
            self._error_tb = tb
            self._kicks = []
            self._add_event("error", f"simulation stopped: {msg}")
            self._publish()
        except BaseException:  # never let the reporting itself take the thread down silently
            self._halt = "error"
            self._error = self._error or repr(exc)
            log.exception("nrotor engine: reporting an exception failed")


# ---------------------------------------------------------------- process
_ENGINES: weakref.WeakSet = weakref.WeakSet()


def stop_all(timeout: float = 2.0) -> None:
    """Stop every started engine of this process."""
    for eng in list(_ENGINES):
        try:
            eng.stop(timeout)
        except Exception:  # stopping the others matters more than this one
            log.exception("stopping engine %r failed", getattr(eng, "name", "?"))


atexit.register(stop_all, 1.0)


def install_signal_handlers(signals=(signal.SIGINT, signal.SIGTERM)) -> dict:
    """Stop every engine on SIGINT/SIGTERM, then carry on as the previous handler would.

    SIGINT then raises ``KeyboardInterrupt``; SIGTERM calls the previous
    Python handler if there was one, else raises ``SystemExit(128 + 15)`` (so
    ``finally`` blocks and ``atexit`` run). Must be called from the main
    thread. Returns the previous handlers, ``{signum: handler}``.
    """
    if threading.current_thread() is not threading.main_thread():
        raise RuntimeError("install_signal_handlers must be called from the main thread")
    previous = {}

    def handler(signum, frame):
        stop_all()
        prev = previous.get(signum)
        if callable(prev) and prev is not signal.default_int_handler:
            return prev(signum, frame)
        if prev == signal.SIG_IGN:
            return None
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)

    for s in signals:
        previous[s] = signal.signal(s, handler)
    return previous
