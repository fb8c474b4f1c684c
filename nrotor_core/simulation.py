"""Closed-loop simulation: the preset's ``simulation:`` section, :func:`simulate` and its result.

Everything inside the loop (reference, controller, allocation, actuators,
plant, ground) runs in one Numba kernel (:mod:`nrotor_core.kernels.closed_loop`);
the configurations are packed once (:mod:`nrotor_core.packing`, every scenario
event's too, before the flight), flown by the loop runner the real-time engine
uses as well (:mod:`nrotor_core.runner`), and the rows unpacked here.
A flight is :func:`prepare` (validation, packing, designs: Python) then :func:`fly` (the
runner and the kernel). :func:`nrotor_core.batch.simulate_batch` flies many presets that way:
set-ups in child processes, kernels in threads, one per core.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

import numpy as np

from .config.simulation import LIMITS, SimulationConfig, simulation_from_dict  # noqa: F401 - re-exported
from .dynamics import STATE_NAMES, euler_angle_replay
from .estimation import rms_errors
from .metrics import step_metrics
from .packing import (  # noqa: F401 - re-exported (the packing boundary used to live here)
    InconsistentPacking,
    LoopSetup,
    Packed,
    ground_array,
    initial_internal_state,
    initial_state,
    pack,
    reset_controller_memory,
    setup_loop,
)  # fmt: skip
from .runner import (  # noqa: F401 - re-exported
    CRASH_REASONS,
    Crash,
    LoopRunner,
    Records,
    allocate_records,
    crash_from_status,
    kick_impulse,
)  # fmt: skip
from .scenario_player import Plan, PlayState, derive_chain
from .validation import check_number

_allocate_records = allocate_records  # the old private name (benchmarks)

#: the CSV's first columns (:meth:`SimulationResult.to_csv`): the state's Euler-angle rates
#: named as such (``roll_dot``: d(roll)/dt), not as the body rates they are not
CSV_COLUMNS = ("t", *STATE_NAMES[:9], "roll_dot", "pitch_dot", "yaw_dot", "ref_x", "ref_y", "ref_z", "ref_yaw")
#: the CSV's last columns: the body rates omega of eq. 2.8 [rad/s]
CSV_BODY_RATES = ("omega_x", "omega_y", "omega_z")


@dataclass(frozen=True)
class SimulationResult:
    """A closed-loop run, one row per recorded step.

    Every array is finite, except the roll and pitch columns of ``attitude_references``
    under LQR (NaN: that controller has no attitude reference). After a crash the last
    row is the state at the crash; after a divergence (a non-finite state, estimate or
    controller output) it is the last step whose numbers were all finite.

    Attributes
    ----------
    t : (K,) s
    states : (K, 12)
        The script's 12-state (Euler-angle rates in the last three columns).
    references : (K, 4)
        ``[x, y, z, yaw]`` reference.
    commands : (K, N)
        Rotor thrust commands of the controller [N].
    thrusts : (K, N)
        Thrusts produced [N] (after saturation, lag and efficiency).
    internals : (K, 7)
        Controller outputs: ``omega_ref`` (3) [rad/s], ``f_total`` [N], ``tau`` (3) [N m].
    saturated : (K, N) bool
        Whether each command was outside the rotor's ``[thrust_min, thrust_max]``.
    crash : Crash or None
    events : tuple of (time, description)
        Scenario events applied during the run.
    estimates : (K, 12)
        The 12-state the controllers' estimators made of the sensors
        (:mod:`nrotor_core.estimation`); equal to ``states`` with ideal estimation.
    body_rates : (K, 3)
        The true body rates ``omega`` [rad/s], as the kernel integrates them (no
        conversion from the Euler rates, which is singular at pitch 90 deg).
    attitude_references : (K, 3)
        ``[roll, pitch, yaw]`` reference of the attitude loop [rad]: PID's tilt the
        position loops asked for (held between outer updates) and the yaw reference;
        under LQR roll and pitch are NaN (it commands body rates, no angles).
    """

    t: np.ndarray
    states: np.ndarray
    references: np.ndarray
    commands: np.ndarray
    thrusts: np.ndarray
    internals: np.ndarray
    saturated: np.ndarray
    crash: Crash | None = None
    preset_name: str = ""
    events: tuple = ()
    estimates: np.ndarray | None = None
    body_rates: np.ndarray | None = None
    attitude_references: np.ndarray | None = None

    def metrics(self) -> dict:
        """Step-response metrics per channel (see :mod:`nrotor_core.metrics`)."""
        return step_metrics(self)

    def estimation_metrics(self) -> dict:
        """RMS estimation error per state group (norm of the group's error vector):
        ``position`` [m], ``velocity`` [m/s], ``attitude`` [rad, wrapped], ``euler_rates`` [rad/s]."""
        return rms_errors(self.states, self.states if self.estimates is None else self.estimates)

    def to_csv(self, path) -> None:
        """Write the run as CSV: :data:`CSV_COLUMNS` and f1..fN, then omega_x..omega_z.

        Columns: t; the 12-state of eq. 2.15 [p, p_dot, psi, psi_dot] with the Euler-angle
        rates named ``roll_dot, pitch_dot, yaw_dot`` (d/dt of the angles, not body rates);
        ref_x..ref_yaw; the produced thrusts f1..fN [N]; and the body rates ``omega_x,
        omega_y, omega_z`` [rad/s] of eq. 2.8 (omega = T(psi) psi_dot, eq. 2.11). After a
        crash the last row is the state at the crash (after a divergence: the last finite
        one); every number is finite.
        """
        n = self.thrusts.shape[1]
        header = [*CSV_COLUMNS, *[f"f{i + 1}" for i in range(n)], *CSV_BODY_RATES]
        omega = self.body_rates if self.body_rates is not None else np.full((len(self.t), 3), np.nan)
        data = np.column_stack([self.t, self.states, self.references, self.thrusts, omega])
        np.savetxt(path, data, delimiter=",", header=",".join(header), comments="", fmt="%.9g")


def simulate(preset, duration: float | None = None, **overrides) -> SimulationResult:
    """Fly ``preset``'s reference with its controller for ``duration`` s (default: the preset's).

    Parameters
    ----------
    preset : Preset
    duration : float, optional
    **overrides
        ``vehicle=``, ``controller=``, ``reference=``, ``simulation=`` or
        ``estimation=`` to replace that part of the preset for this run.

    Returns
    -------
    SimulationResult
        Ends early, with ``crash`` set, on a crash; never contains a non-finite number
        (see :class:`SimulationResult`). The preset's scenario events
        (:mod:`nrotor_core.config.scenario`) are applied at their steps ``round(t / dt)``
        and listed in ``events``; kicks are spread over their duration
        (:mod:`nrotor_core.runner`, the loop the real-time engine runs too).

    Raises
    ------
    PresetError
        A scenario event cannot be applied to the configuration it meets (checked,
        with every configuration packed, before the flight starts).
    """
    return fly(prepare(preset, duration, **overrides))


@dataclass(frozen=True, eq=False)
class Flight:
    """A flight of :func:`simulate` set up and ready for the kernel (:func:`prepare`; flown by :func:`fly`).

    Attributes
    ----------
    name : str
        The preset's name (the result's ``preset_name``).
    chain : tuple of Packed
        The configuration at the start, then after each scenario event
        (:func:`nrotor_core.scenario_player.derive_chain`).
    events : tuple of Event
        The scenario events within the flight's duration.
    n_steps : int
        Plant steps flown.
    record_every : int
    process : int
        The id of the process that set it up (:class:`SetupProcesses` or this one).
    """

    name: str
    chain: tuple
    events: tuple
    n_steps: int
    record_every: int
    process: int = 0


def prepare(preset, duration: float | None = None, **overrides) -> Flight:
    """Everything :func:`simulate` does before its kernel runs: the overrides applied, every
    configuration validated and packed (trim, LQR design, every scenario event's).
    Parameters and errors are :func:`simulate`'s."""
    sim = overrides.get("simulation") or preset.simulation
    if duration is not None:
        sim = replace(sim, duration=check_number(duration, "duration", LIMITS["duration"]))
        overrides["simulation"] = sim
    current = preset.replace(**overrides) if overrides else preset
    n_steps = round(sim.duration / sim.dt)
    events = tuple(e for e in current.scenario if e.t <= sim.duration)

    def packer(p):
        return pack(p, record_every=sim.record_every)

    return Flight(preset.name, derive_chain(current, events, 0, packer), events, n_steps, sim.record_every,
                  os.getpid())  # fmt: skip


def fly(flight: Flight, *, copy: bool = True) -> SimulationResult:
    """Fly a :func:`prepare`-d flight: the loop runner (:mod:`nrotor_core.runner`) and its result.

    ``copy=False``: the result's arrays are the rows of the records the kernel wrote (views
    keeping one spare row), not copies of them: the same numbers without copying them again."""
    chain, events = flight.chain, flight.events
    runner = LoopRunner(chain[0])
    records = Records(flight.n_steps // flight.record_every + 2, chain[0].n_rotors)
    log = [(f.t, f.text) for f, _e in runner.arm(PlayState(Plan(0, events, 0, chain), True))]
    _done, fired = runner.advance(flight.n_steps + 1, records)
    log += [(f.t, f.text) for f, _e in fired]
    return _result(records, runner.crash, flight.name, tuple(log), copy)


def _result(records: Records, crash, name, events=(), copy: bool = True) -> SimulationResult:
    c = {key: a.copy() if copy else a for key, a in records.columns().items()}
    return SimulationResult(c["t"], c["state"], c["reference"], c["commands"], c["thrusts"], c["internals"],
                            c["saturated"], crash, name, events, estimates=c["estimate"],
                            body_rates=c["body_rates"], attitude_references=c["attitude_reference"])  # fmt: skip


def simulate_euler_replay(preset, duration: float | None = None):
    """``(result, replay)``: ``preset`` flown recorded at every plant step, and its Euler-angle
    replay (:func:`nrotor_core.dynamics.euler_angle_replay`: eq. 2.15 integrated with the same
    produced thrusts and the scenario's kicks, discussion 2.6.3 f)."""
    from dataclasses import replace as _replace

    sim = preset.simulation if preset.simulation.record_every == 1 else _replace(preset.simulation, record_every=1)
    result = simulate(preset, duration, simulation=sim)
    end = float(result.t[-1]) if len(result.t) else 0.0
    kicks = [(e.t, e.value["force"], e.value["torque"], e.value["duration"]) for e in preset.scenario
             if e.kind == "kick" and e.t <= end]  # fmt: skip
    return result, euler_angle_replay(preset.vehicle, result, kicks=kicks)
