"""What the engine publishes: :class:`Snapshot`, :class:`Counters` and the event log's :class:`Event`,
and :class:`Readouts`, the :class:`~.facade.Engine`'s reads of them.

A snapshot is built after every chunk and every applied command and published by one
reference assignment; readers never lock. Its arrays are read-only copies.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..kernels import closed_loop as kcl
from ..kernels import control as kc
from ..kernels import estimation as ke
from ..kernels import plant as kp
from ..kernels.reference import reference_at
from ..presets import Preset
from ..scenario_player import ScenarioStatus, scenario_status
from .arguments import check_history_seconds
from .commands import Configuration

__all__ = ["Counters", "Event", "Readouts", "Snapshot", "build_snapshot"]

_SAT_TOL = 1e-12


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
        The engine's clock (``time.perf_counter()``) when it was published.
    estimate : (12,)
        The estimated 12-state the controllers use (equal to ``state`` when ideal).
    attitude_reference : (3,)
        ``[roll, pitch, yaw]`` reference of the attitude loop held from its last update
        [rad]; roll and pitch NaN under LQR (it has none).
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
    attitude_reference: np.ndarray | None = None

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

    ``lateness_*`` are over the last ``pacing.LATENESS_SAMPLES`` paced chunks [s];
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


def build_snapshot(runner, *, status: str, crash, speed: float, rtf: float, error, wall: float) -> Snapshot:
    """The :class:`Snapshot` of a :class:`nrotor_core.runner.LoopRunner` at its current boundary."""
    p = runner.packed
    x, mem = runner.x, runner.mem
    t = runner.t
    state = np.empty(12)
    kp.state_from_internal(x, state)
    ref = np.empty(4)
    reference_at(p.setup.ref[0], p.setup.ref[1], t, ref)
    cmd = runner.cmd.copy()
    thrusts = runner.motor * p.eff
    sat = (cmd < p.lo - _SAT_TOL) | (cmd > p.hi + _SAT_TOL)
    internals = mem[kc.M_OMEGA_REF : kc.M_OMEGA_REF + kcl.N_AUX].copy()
    integrators = mem[kc.M_INT : kc.M_INT + 9].copy()
    estimate = state.copy() if p.setup.estimation.ideal else runner.emem[ke.M_EST : ke.M_EST + 12].copy()
    att = mem[kcl.M_ATT_REF : kcl.M_ATT_REF + 3].copy()
    arrays = (state, x[6:10].copy(), x[10:13].copy(), ref, cmd, thrusts, sat, internals, integrators)
    for arr in (*arrays, estimate, att):
        arr.flags.writeable = False
    return Snapshot(
        t, *arrays, config_version=p.version, status=status, crash=crash.reason if crash else None, speed=speed,
        rtf=rtf if status == "running" else 0.0, k=runner.k, error=error, wall=wall, estimate=estimate,
        attitude_reference=att,
    )  # fmt: skip


class Readouts:
    """The :class:`~.facade.Engine`'s reads of what its simulation side publishes, from any thread
    and without a lock: whole objects read by reference (the snapshot, the runner's ``packed``
    and ``play``, the event log, the history ring's rows). The engine provides ``_sim`` (its
    :class:`~.simulator.Simulation`), ``_configurator`` and ``_history_seconds``.
    """

    @property
    def speed(self) -> float:
        return self._sim.speed

    # ------------------------------------------------ configuration in use
    @property
    def preset(self) -> Preset:
        """The configuration in use."""
        return self._sim.runner.packed.preset

    @property
    def config_version(self) -> int:
        return self._sim.runner.packed.version

    @property
    def configuration(self) -> Configuration:
        """The configuration in use with its version, read together."""
        p = self._sim.runner.packed
        return Configuration(p.version, p.preset)

    def scenario_status(self) -> ScenarioStatus:
        """Where the scenario is: timeline, armed/playing, next event and time to it, events fired."""
        return scenario_status(self._sim.runner.play, self._configurator.origin.scenario, self._sim.snap.t)

    # ------------------------------------------------------------ telemetry
    def snapshot(self) -> Snapshot:
        """The latest published :class:`Snapshot` (no lock)."""
        return self._sim.snap

    def history(self, seconds: float | None = None) -> dict:
        """The last ``seconds`` (default: all kept, at least ``history_seconds``) of decimated rows."""
        return self._sim.ring.read(check_history_seconds(seconds))

    @property
    def history_seconds(self) -> float:
        return self._history_seconds

    @property
    def events(self) -> list[Event]:
        return list(self._sim.events)

    @property
    def counters(self) -> Counters:
        return self._sim.counters()

    @property
    def status(self) -> str:
        return self._sim.status

    @property
    def realtime(self) -> bool:
        """Whether the simulation thread runs under real-time scheduling now (``realtime=True``
        asked for it, the system granted it, and the thread has not left it)."""
        return self._sim.realtime

    @property
    def crash(self):
        """Why and when the vehicle crashed (status "crashed"), else None (a :class:`nrotor_core.runner.Crash`)."""
        return self._sim.crash

    @property
    def error(self) -> str | None:
        """Message of the exception that stopped the simulation (status "error"), else None."""
        return self._sim.error

    @property
    def error_traceback(self) -> str | None:
        return self._sim.error_tb
