"""Closed-loop simulation: the preset's ``simulation:`` section, :func:`simulate` and its result.

Everything inside the loop (reference, controller, allocation, actuators,
plant, ground) runs in one Numba kernel (:mod:`nrotor_core.kernels.closed_loop`);
the configurations are packed once (:mod:`nrotor_core.packing`, every scenario
event's too, before the flight), flown by the loop runner the real-time engine
uses as well (:mod:`nrotor_core.runner`), and the rows unpacked here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .config.simulation import LIMITS, SimulationConfig, simulation_from_dict  # noqa: F401 - re-exported
from .dynamics import STATE_NAMES
from .errors import PresetError
from .estimation import rms_errors
from .kernels import closed_loop as kcl
from .kernels import plant as kp
from .metrics import step_metrics
from .packing import (  # noqa: F401 - re-exported (the packing boundary used to live here)
    InconsistentPacking, LoopSetup, Packed, ground_array, initial_internal_state, initial_state, pack,
    reset_controller_memory, setup_loop,
)  # fmt: skip
from .runner import (  # noqa: F401 - re-exported
    CRASH_REASONS, Crash, LoopRunner, Records, allocate_records, crash_from_status, kick_impulse,
)  # fmt: skip
from .scenario_player import Plan, PlayState, derive_chain
from .validation import check_number

_allocate_records = allocate_records  # the old private name (benchmarks)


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
        """Write the run as CSV: t, the 12-state, ref_x..ref_yaw, f1..fN (produced thrusts).

        After a crash the last row is the state at the crash (after a divergence: the
        last finite one); every number is finite.
        """
        n = self.thrusts.shape[1]
        header = ["t", *STATE_NAMES, "ref_x", "ref_y", "ref_z", "ref_yaw", *[f"f{i + 1}" for i in range(n)]]
        data = np.column_stack([self.t, self.states, self.references, self.thrusts])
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
    sim = overrides.get("simulation") or preset.simulation
    if duration is not None:
        sim = replace(sim, duration=check_number(duration, "duration", LIMITS["duration"]))
        overrides["simulation"] = sim
    current = preset.replace(**overrides) if overrides else preset
    n_steps = int(round(sim.duration / sim.dt))
    events = tuple(e for e in current.scenario if e.t <= sim.duration)

    def packer(p):
        return pack(p, record_every=sim.record_every)

    chain = derive_chain(current, events, 0, packer)
    runner = LoopRunner(chain[0])
    records = Records(n_steps // sim.record_every + 2, chain[0].n_rotors)
    log = [(f.t, f.text) for f, _e in runner.arm(PlayState(Plan(0, events, 0, chain), True))]
    _done, fired = runner.advance(n_steps + 1, records)
    log += [(f.t, f.text) for f, _e in fired]
    return _result(records, runner.crash, preset.name, tuple(log))


def _result(records: Records, crash, name, events=()) -> SimulationResult:
    c = {key: a.copy() for key, a in records.columns().items()}
    return SimulationResult(c["t"], c["state"], c["reference"], c["commands"], c["thrusts"], c["internals"],
                            c["saturated"], crash, name, events, estimates=c["estimate"],
                            body_rates=c["body_rates"], attitude_references=c["attitude_reference"])  # fmt: skip


def simulate_batch(presets, duration: float | None = None) -> list[SimulationResult]:
    """:func:`simulate` for many presets at once, in parallel over the cores (Numba ``prange``).

    All presets must have the same number of rotors, plant step and
    ``record_every``; the longest duration (or ``duration``) is run for all. A preset
    with scenario events, and one whose flight diverges, is flown by :func:`simulate`
    (so each result is :func:`simulate`'s).
    """
    presets = list(presets)
    if not presets:
        return []
    sims = [p.simulation if duration is None else replace(p.simulation, duration=duration) for p in presets]
    setups = [setup_loop(p, simulation=s) for p, s in zip(presets, sims)]
    n = setups[0].motor0.size
    dt, every = sims[0].dt, sims[0].record_every
    for p, s, su in zip(presets, sims, setups):
        if su.motor0.size != n or s.dt != dt or s.record_every != every:
            raise PresetError(f"{p.name}: a batch needs equal rotor count, dt and record_every")
    n_steps = int(round(max(s.duration for s in sims) / dt))
    B = len(presets)
    n_rec = n_steps // every + 2
    stack = lambda arrs: np.ascontiguousarray(np.stack(arrs))  # noqa: E731
    W = max(su.ref[1].shape[0] for su in setups)
    # pad every waypoint table to W rows; NaN times are ignored by the kernel
    wps = [np.vstack([su.ref[1], np.full((W - su.ref[1].shape[0], 5), np.nan)]) for su in setups]
    # np.full writes every page here: first-touch page faults taken by two threads at once in the
    # kernel contend in the OS and made the batch kernel slower than one flight after the other
    rec = [np.full((B,) + a.shape, 0.0) for a in allocate_records(n_rec, n)]
    status = np.zeros((B, 3))
    rows = np.zeros(B, dtype=np.int64)
    kcl.closed_loop_batch(
        stack([su.x0 for su in setups]), stack([su.motor0 for su in setups]),
        stack([su.cmd0 for su in setups]), stack([su.initial()[3] for su in setups]),
        stack([su.emem0 for su in setups]), n_steps + 1, dt,
        *(stack([su.plant[i] for su in setups]) for i in range(4)),
        stack([su.ctrl.cs for su in setups]), stack([su.ctrl.pid for su in setups]),
        stack([su.ctrl.lqr for su in setups]), stack([su.ctrl.Jc for su in setups]),
        stack([su.ctrl.alloc for su in setups]),
        np.array([su.ctrl.n_inner for su in setups]), np.array([su.ctrl.n_outer for su in setups]),
        np.array([su.ctrl.h_inner for su in setups]), np.array([su.ctrl.h_outer for su in setups]),
        stack([su.ref[0] for su in setups]), stack(wps), stack([su.ground for su in setups]),
        stack([su.est for su in setups]), every, *rec, status, rows,
    )  # fmt: skip
    out = []
    for b, (p, s, su) in enumerate(zip(presets, sims, setups)):
        own = int(round(s.duration / dt))
        if status[b, 0] == kcl.CRASH_NONFINITE or any(e.t <= s.duration for e in p.scenario):
            out.append(simulate(p, s.duration))
            continue
        # the batch flies the longest duration: a crash after this flight's own end is not its crash
        crashed = status[b, 0] != kcl.CRASH_NONE and status[b, 1] <= (own + 1) * dt * (1 + 1e-12)
        r = int(rows[b]) if crashed else int(min(rows[b], own // every + 1))
        records = Records(0, n)
        records.arrays = tuple(a[b] for a in rec)
        records.saturated = (records.arrays[3] < su.plant[3][:, kp.R_FMIN] - 1e-12) | (
            records.arrays[3] > su.plant[3][:, kp.R_FMAX] + 1e-12)  # fmt: skip
        records.rows = r
        out.append(_result(records, crash_from_status(status[b], s) if crashed else None, p.name))
    return out
