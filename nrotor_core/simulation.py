"""Closed-loop simulation: the preset's ``simulation:`` section, :func:`simulate` and its result.

Everything inside the loop (reference, controller, allocation, actuators,
plant, ground) runs in one Numba kernel (:mod:`nrotor_core.kernels.closed_loop`);
this module validates and packs the inputs once, and unpacks the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .changes import apply_event
from .config.controller import controller_vehicle
from .config.simulation import LIMITS, SimulationConfig, simulation_from_dict  # noqa: F401 - re-exported
from .control.pack import ControllerArrays, controller_arrays, initial_memory
from .dynamics import STATE_NAMES
from .errors import PresetError
from .estimation import carry_estimator_memory, estimation_arrays, initial_estimator_memory, rms_errors
from .kernels import closed_loop as kcl
from .kernels import control as kc
from .kernels import plant as kp
from .kernels.reference import reference_at
from .metrics import step_metrics
from .validation import check_number

CRASH_REASONS = {
    kcl.CRASH_NONFINITE: "the state became non-finite (diverged)",
    kcl.CRASH_BOUNDS: "left the simulation box (|p| > {bound:g} m): {value:.4g} m",
    kcl.CRASH_SPEED: "hit the ground at {value:.3g} m/s (touchdown limit {speed:g} m/s)",
    kcl.CRASH_TILT: "touched the ground tilted {deg:.3g} deg (limit {limit_deg:.3g} deg)",
}


def initial_internal_state(sim: SimulationConfig) -> np.ndarray:
    """The kernel's 13-state ``[p, v, q, omega]`` at t = 0: the quaternion of the initial
    Euler angles (sec. 2.3.1) and the body rates as given; ``start: ground`` puts the vehicle
    at rest on z = 0."""
    x = np.empty(kp.N_X)
    x[0:3] = sim.position
    x[3:6] = sim.velocity
    kp.euler_to_quaternion(*sim.attitude, x[6:10])
    x[10:13] = sim.body_rates
    if sim.start == "ground":
        x[2] = 0.0
        x[3:6] = 0.0
        x[10:13] = 0.0
    return x


def initial_state(sim: SimulationConfig) -> np.ndarray:
    """The script's 12-state at t = 0 (Euler rates from the body rates, eq. 2.13)."""
    out = np.empty(12)
    kp.state_from_internal(initial_internal_state(sim), out)
    return out


def kick_impulse(vehicle, event):
    """``(delta_v inertial, delta_omega body)`` of a kick event on ``vehicle``."""
    v = event.value
    dv = np.asarray(v["force"], dtype=float) * v["duration"] / vehicle.mass
    dw = np.linalg.solve(vehicle.inertia, np.asarray(v["torque"], dtype=float) * v["duration"])
    return dv, dw


@dataclass(frozen=True)
class Crash:
    """Why and when a simulation ended early."""

    code: int
    time: float
    value: float
    reason: str


@dataclass(frozen=True)
class SimulationResult:
    """A closed-loop run, one row per recorded step.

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

    def metrics(self) -> dict:
        """Step-response metrics per channel (see :mod:`nrotor_core.metrics`)."""
        return step_metrics(self)

    def estimation_metrics(self) -> dict:
        """RMS estimation error per state group (norm of the group's error vector):
        ``position`` [m], ``velocity`` [m/s], ``attitude`` [rad, wrapped], ``euler_rates`` [rad/s]."""
        return rms_errors(self.states, self.states if self.estimates is None else self.estimates)

    def to_csv(self, path) -> None:
        """Write the run as CSV: t, the 12-state, ref_x..ref_yaw, f1..fN (produced thrusts).

        After a crash the last row is the state at the crash.
        """
        n = self.thrusts.shape[1]
        header = ["t", *STATE_NAMES, "ref_x", "ref_y", "ref_z", "ref_yaw", *[f"f{i + 1}" for i in range(n)]]
        data = np.column_stack([self.t, self.states, self.references, self.thrusts])
        np.savetxt(path, data, delimiter=",", header=",".join(header), comments="", fmt="%.9g")


@dataclass
class LoopSetup:
    """Packed inputs of the closed-loop kernel for one preset (also used by the engine).

    The kernel is called as ``closed_loop(x, motor, cmd, mem, emem, k0, n, dt,
    *setup.kernel_args(), record_every, *records, status)`` with the mutable
    arrays from :meth:`initial` (or carried on from an earlier call) and
    ``records`` from :func:`allocate_records`.
    """

    plant: tuple
    ctrl: ControllerArrays
    ref: tuple
    ground: np.ndarray
    dt: float
    x0: np.ndarray
    motor0: np.ndarray
    cmd0: np.ndarray
    mem0: np.ndarray
    vehicle_c: object = field(repr=False, default=None)
    est: np.ndarray = None
    emem0: np.ndarray = None
    estimation: object = None

    def kernel_args(self) -> tuple:
        """The constant arguments of the kernel, after ``dt`` and before ``record_every``."""
        c = self.ctrl
        return (*self.plant, c.cs, c.pid, c.lqr, c.Jc, c.alloc, c.n_inner, c.n_outer, c.h_inner, c.h_outer,
                self.ref[0], self.ref[1], self.ground, self.est)  # fmt: skip

    def initial(self) -> tuple:
        """Fresh copies of the kernel's mutable state ``(x, motor, cmd, mem, emem)`` at t = 0."""
        return self.x0.copy(), self.motor0.copy(), self.cmd0.copy(), self.mem0.copy(), self.emem0.copy()

    def fresh_estimator_memory(self, x: np.ndarray, motor: np.ndarray) -> np.ndarray:
        """The estimators' memory converged at the internal state ``x`` (see :mod:`.estimation`)."""
        return initial_estimator_memory(self.est, x, motor, self.plant[0], self.plant[3])

    def carry_estimation(self, emem: np.ndarray, previous: "LoopSetup", x: np.ndarray, motor: np.ndarray) -> None:
        """Adapt ``emem`` in place when this setup replaces ``previous`` during a flight."""
        if previous.estimation != self.estimation:
            carry_estimator_memory(emem, previous.estimation, self.estimation, self.fresh_estimator_memory(x, motor))


def ground_array(sim: SimulationConfig) -> np.ndarray:
    return np.array([1.0 if sim.ground else 0.0, sim.touchdown_speed, sim.touchdown_tilt, sim.bounds])


def setup_loop(preset, *, vehicle=None, controller=None, reference=None, simulation=None,
               estimation=None) -> LoopSetup:  # fmt: skip
    """Validate and pack everything the kernel needs; each part may be overridden."""
    vehicle = vehicle or preset.vehicle
    controller = controller or preset.controller
    reference = reference or preset.reference
    sim = simulation or preset.simulation
    estimation = estimation or preset.estimation
    vehicle_c = controller_vehicle(vehicle, controller)
    ctrl = controller_arrays(controller, vehicle_c, sim.dt)
    plant = vehicle.plant_arrays()
    x0 = initial_internal_state(sim)
    mem0 = initial_memory(ctrl, x0[10:13])
    cmd0 = np.zeros(vehicle.n_rotors)
    ref = reference.arrays()
    # one controller update at t = 0 so the motors start in steady state on the first command
    meas = np.empty(kc.N_MEAS)
    kcl.measure(x0, np.empty(12), meas)
    r0 = np.empty(4)
    reference_at(ref[0], ref[1], 0.0, r0)
    mem_probe = mem0.copy()
    kc.outer_update(meas, r0, ctrl.cs, ctrl.pid, ctrl.lqr, mem_probe, ctrl.h_outer)
    kc.inner_update(meas, ctrl.cs, ctrl.pid, ctrl.lqr, ctrl.Jc, mem_probe, ctrl.h_inner)
    kc.allocate(mem_probe[kc.M_F_TOTAL], *mem_probe[kc.M_TAU : kc.M_TAU + 3], ctrl.alloc, np.empty_like(cmd0), cmd0)
    motor0 = np.clip(cmd0, plant[3][:, kp.R_FMIN], plant[3][:, kp.R_FMAX])
    if sim.start == "ground":
        motor0[:] = 0.0
    est = estimation_arrays(estimation, sim.dt, vehicle_c.gravity)
    emem0 = initial_estimator_memory(est, x0, motor0, plant[0], plant[3])
    return LoopSetup(plant, ctrl, ref, ground_array(sim), sim.dt, x0, motor0, cmd0, mem0, vehicle_c,
                     est, emem0, estimation)  # fmt: skip


def crash_from_status(status, sim: SimulationConfig) -> Crash | None:
    code = int(status[0])
    if code == kcl.CRASH_NONE:
        return None
    value = float(status[2])
    reason = CRASH_REASONS[code].format(
        value=value, bound=sim.bounds, speed=sim.touchdown_speed,
        deg=math.degrees(value), limit_deg=math.degrees(sim.touchdown_tilt),
    )  # fmt: skip
    return Crash(code, float(status[1]), value, reason)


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
        Ends early, with ``crash`` set, on a crash; never contains NaN. The
        preset's scenario events (:mod:`nrotor_core.scenario`) are applied at
        their times and listed in ``events``.
    """
    sim = overrides.get("simulation") or preset.simulation
    if duration is not None:
        sim = replace(sim, duration=check_number(duration, "duration", LIMITS["duration"]))
        overrides["simulation"] = sim
    current = preset.replace(**overrides) if overrides else preset
    setup = setup_loop(current)
    n_steps = int(round(sim.duration / sim.dt))
    every = sim.record_every
    rec = allocate_records(n_steps // every + 2, setup.motor0.size)
    status = np.zeros(3)
    x, motor, cmd, mem, emem = setup.initial()
    events = [e for e in current.scenario if e.t <= sim.duration]
    log = []
    k, rows = 0, 0
    for event in events + [None]:
        k_end = n_steps + 1 if event is None else min(int(round(event.t / sim.dt)), n_steps + 1)
        rows += kcl.closed_loop(
            x, motor, cmd, mem, emem, k, k_end - k, sim.dt, *setup.kernel_args(), every,
            *(a[rows:] for a in rec), status,
        )  # fmt: skip
        k = k_end
        if status[0] != kcl.CRASH_NONE or event is None:
            break
        log.append((k * sim.dt, event.describe()))
        if event.kind == "kick":
            dv, dw = kick_impulse(current.vehicle, event)
            x[3:6] += dv
            x[10:13] += dw
            continue
        previous_type = current.controller.type
        current = apply_event(current, event)
        previous_setup, setup = setup, setup_loop(current)
        setup.carry_estimation(emem, previous_setup, x, motor)
        if current.controller.type != previous_type:
            reset_controller_memory(mem)
    result = _result(rec, rows, status, sim, setup.plant[3], preset.name)
    return replace(result, events=tuple(log))


def reset_controller_memory(mem: np.ndarray) -> None:
    """Zero the integrators and derivative filters (on a switch between PID and LQR)."""
    mem[kc.M_INT : kc.M_INT + 9] = 0.0
    mem[kc.M_DER : kc.M_DER + 9] = 0.0


def allocate_records(n_rec, n):
    """The kernel's record arrays for ``n_rec`` rows and ``n`` rotors:
    ``(t, state, reference, commands, thrusts, internals, estimate)``."""
    return (
        np.zeros(n_rec), np.zeros((n_rec, 12)), np.zeros((n_rec, 4)),
        np.zeros((n_rec, n)), np.zeros((n_rec, n)), np.zeros((n_rec, kcl.N_AUX)), np.zeros((n_rec, 12)),
    )  # fmt: skip


_allocate_records = allocate_records  # the old private name (benchmarks)


def _result(rec, rows, status, sim, rotors, name) -> SimulationResult:
    t, st, ref, cmd, thr, aux, est = (a[:rows].copy() for a in rec)
    sat = (cmd < rotors[:, kp.R_FMIN] - 1e-12) | (cmd > rotors[:, kp.R_FMAX] + 1e-12)
    return SimulationResult(t, st, ref, cmd, thr, aux, sat, crash_from_status(status, sim), name, estimates=est)


def simulate_batch(presets, duration: float | None = None) -> list[SimulationResult]:
    """:func:`simulate` for many presets at once, in parallel over the cores (Numba ``prange``).

    All presets must have the same number of rotors, plant step and
    ``record_every``; the longest duration (or ``duration``) is run for all.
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
        stack([su.cmd0 for su in setups]), stack([su.mem0 for su in setups]),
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
        r = int(min(rows[b], int(round(s.duration / dt)) // every + 1)) if status[b, 0] == 0 else int(rows[b])
        out.append(_result([a[b] for a in rec], r, status[b], s, su.plant[3], p.name))
    return out
