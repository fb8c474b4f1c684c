"""Packing a configuration for the closed-loop kernel: :func:`setup_loop` and :func:`pack`.

The packing boundary between the presets and :mod:`nrotor_core.kernels.closed_loop`:
everything the kernel is handed is built here, in the caller's thread, and checked once
for consistent sizes (:meth:`LoopSetup.check`; the kernels index by these sizes and never
check them). :func:`pack` adds what a runner needs beside the kernel's arguments (a
:class:`Packed` configuration); :mod:`nrotor_core.runner` flies it.

**Shared designs.** Flights that need the same design share it (:data:`DESIGNS`, a
:class:`DesignCache`): the controller's model (:func:`shared_controller_vehicle`, keyed by
the true vehicle and ``controller.model``), the controller's arrays
(:func:`shared_controller_arrays`: allocation, trim feed-forward, torque authority and the
LQR gains, keyed by the controller's model vehicle, the controller type, its rates, limits
and LQR weights, and ``dt``; the PID table is rebuilt for each flight, so a PID gain change
reuses the rest; within an LQR design each channel's row is shared on its own,
:data:`nrotor_core.control.lqr.CHANNEL_GAINS`) and the estimators' initial memory (keyed by the arrays it is computed
from). Keys hold every number bit for bit, and the function that designs (a replaced one
never meets an older design), so a shared design is the one the flight would have computed
itself: a flight is the same whether its design was shared or not. A sweep
over the mass designs once per mass; a live LQR weight change designs once; a sweep over
PID gains or noise seeds designs once in all. Thread-safe: two flights that need a design
no one has yet wait for one computation of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .config.controller import ControllerConfig
from .config.simulation import SimulationConfig
from .config.vehicle import Vehicle
from .control.pack import ControllerArrays, controller_arrays, initial_memory, pid_table
from .design_cache import DesignCache, freeze
from .estimation import carry_estimator_memory, estimation_arrays, initial_estimator_memory
from .kernels import closed_loop as kcl
from .kernels import control as kc
from .kernels import estimation as ke
from .kernels import plant as kp
from .kernels.reference import reference_at
from .preset import controller_vehicle

__all__ = ["DESIGNS", "DesignCache", "InconsistentPacking", "LoopSetup", "Packed", "initial_internal_state",
           "initial_state", "pack", "reset_controller_memory", "setup_loop", "shared_controller_arrays",
           "shared_controller_vehicle"]  # fmt: skip


class InconsistentPacking(RuntimeError):
    """Internal error: the arrays packed for the kernel disagree in size (a bug, never a user's mistake)."""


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


def ground_array(sim: SimulationConfig) -> np.ndarray:
    return np.array([1.0 if sim.ground else 0.0, sim.touchdown_speed, sim.touchdown_tilt, sim.bounds])


def reset_controller_memory(mem: np.ndarray) -> None:
    """Zero the integrators and derivative filters (on a switch between PID and LQR)."""
    mem[kc.M_INT : kc.M_INT + 9] = 0.0
    mem[kc.M_DER : kc.M_DER + 9] = 0.0


@dataclass
class LoopSetup:
    """Packed inputs of the closed-loop kernel for one preset.

    The kernel is called as ``closed_loop(x, motor, cmd, mem, emem, k0, n, dt,
    *setup.kernel_args(), record_every, *records, status)`` with the mutable
    arrays from :meth:`initial` (or carried on from an earlier call) and
    ``records`` from :func:`nrotor_core.runner.allocate_records`. ``mem0`` is the
    controller's memory (``N_MEM``); :meth:`initial` appends the loop's own slots
    (the attitude reference, ``closed_loop.N_LOOP_MEM`` in all).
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
    att0: np.ndarray = None

    @property
    def n_rotors(self) -> int:
        return int(self.plant[3].shape[0])

    def kernel_args(self) -> tuple:
        """The constant arguments of the kernel, after ``dt`` and before ``record_every``."""
        c = self.ctrl
        return (*self.plant, c.cs, c.pid, c.lqr, c.Jc, c.alloc, c.n_inner, c.n_outer, c.h_inner, c.h_outer,
                self.ref[0], self.ref[1], self.ground, self.est)  # fmt: skip

    def initial(self) -> tuple:
        """Fresh copies of the kernel's mutable state ``(x, motor, cmd, mem, emem)`` at t = 0
        (``mem``: the controller's memory, then the attitude reference)."""
        att = self.att0 if self.att0 is not None else np.full(3, np.nan)
        return self.x0.copy(), self.motor0.copy(), self.cmd0.copy(), np.concatenate([self.mem0, att]), self.emem0.copy()

    def fresh_estimator_memory(self, x: np.ndarray, motor: np.ndarray) -> np.ndarray:
        """The estimators' memory converged at the internal state ``x`` (see :mod:`.estimation`)."""
        return initial_estimator_memory(self.est, x, motor, self.plant[0], self.plant[3])

    def carry_estimation(self, emem: np.ndarray, previous: LoopSetup, x: np.ndarray, motor: np.ndarray) -> None:
        """Adapt ``emem`` in place when this setup replaces ``previous`` during a flight."""
        if previous.estimation != self.estimation:
            carry_estimator_memory(emem, previous.estimation, self.estimation, self.fresh_estimator_memory(x, motor))

    def check(self) -> None:
        """Refuse arrays the kernel would index out of bounds: every size against the plant's
        rotor count and the kernels' constants.

        Raises
        ------
        InconsistentPacking
            Naming the array, its shape and the one expected.
        """
        body, J, J_inv, rotors = self.plant
        n = rotors.shape[0] if rotors.ndim == 2 else -1
        c = self.ctrl
        expected = [
            ("plant body", body, (kp.N_BODY,)), ("plant J", J, (3, 3)), ("plant J_inv", J_inv, (3, 3)),
            ("plant rotors", rotors, (n, kp.N_ROTOR_COLS)),
            ("controller cs", c.cs, (kc.N_CS,)), ("controller pid", c.pid, (9, 5)), ("controller lqr", c.lqr, (7, 4)),
            ("controller Jc", c.Jc, (3, 3)), ("allocation", c.alloc, (n, kc.A_EFF + 1)),
            ("reference signals", self.ref[0], (4, _cols(self.ref[0]))),  # one row per channel x, y, z, yaw
            ("reference waypoints", self.ref[1], (_rows(self.ref[1]), 5)),
            ("ground", self.ground, (kcl.G_BOUND + 1,)), ("estimation est", self.est, (ke.N_EST,)),
            ("x0", self.x0, (kp.N_X,)), ("motor0", self.motor0, (n,)), ("cmd0", self.cmd0, (n,)),
            ("controller memory mem0", self.mem0, (kc.N_MEM,)), ("estimator memory emem0", self.emem0, (ke.N_EMEM,)),
        ]  # fmt: skip
        if self.att0 is not None:
            expected.append(("attitude reference att0", self.att0, (kcl.N_LOOP_MEM - kc.N_MEM,)))
        wrong = [f"{name} has shape {getattr(a, 'shape', None)}, expected {shape}"
                 for name, a, shape in expected if not isinstance(a, np.ndarray) or a.shape != shape]  # fmt: skip
        wrong += [f"{name} is {a.dtype}, expected float64" for name, a, _ in expected
                  if isinstance(a, np.ndarray) and a.dtype != np.float64]  # fmt: skip
        if n < 1:
            wrong.append(f"the plant has {n} rotors")
        for name, v in (("n_inner", c.n_inner), ("n_outer", c.n_outer)):
            if not isinstance(v, (int, np.integer)) or v < 1:
                wrong.append(f"{name} is {v!r}, expected a positive integer")
        if not (isinstance(self.dt, float) and self.dt > 0.0 and math.isfinite(self.dt)):
            wrong.append(f"dt is {self.dt!r}, expected a positive float")
        if wrong:
            raise InconsistentPacking("internal error, the closed-loop kernel's arrays disagree (packing of "
                                      f"{n} rotors): " + "; ".join(wrong))  # fmt: skip


def _rows(a) -> int:
    return a.shape[0] if isinstance(a, np.ndarray) and a.ndim == 2 else -1


def _cols(a) -> int:
    return a.shape[1] if isinstance(a, np.ndarray) and a.ndim == 2 else -1


# ------------------------------------------------------------------ shared designs
#: the designs shared by every flight of this process (:func:`setup_loop`)
DESIGNS = DesignCache()


def vehicle_key(vehicle: Vehicle):
    """Every field of ``vehicle`` and of each of its rotors, bit for bit (what a design computed
    from it depends on); a field added to :class:`~nrotor_core.config.vehicle.Vehicle` or
    :class:`~nrotor_core.config.vehicle.Rotor` is part of the key without a change here."""
    return freeze(vehicle)


def shared_controller_vehicle(vehicle: Vehicle, controller: ControllerConfig) -> Vehicle:
    """:func:`~nrotor_core.preset.controller_vehicle`, shared (vehicles are immutable)."""
    make = controller_vehicle  # looked up now: a replaced function (a test's) never meets an older design
    key = ("vehicle_c", make, vehicle_key(vehicle), freeze(controller.model))
    return DESIGNS.get(key, lambda: make(vehicle, controller))


def shared_controller_arrays(controller: ControllerConfig, vehicle_c: Vehicle, dt: float) -> ControllerArrays:
    """:func:`~nrotor_core.control.pack.controller_arrays`, the design shared between flights.

    The stored design is keyed by what it depends on: the controller's model ``vehicle_c``
    (allocation, trim, torque authority, LQR models), the controller type, loop rates and
    output limits, the LQR weights (LQR only) and ``dt``. The PID table is the flight's own
    (:func:`~nrotor_core.control.pack.pid_table`); every array is a fresh copy.
    """
    make = controller_arrays
    lqr = freeze(controller.lqr.to_dict()) if controller.type == "lqr" else None
    key = ("controller", make, controller.type, freeze(controller.inner_rate_hz), freeze(controller.outer_rate_hz),
           freeze(controller.limits.to_dict()), lqr, vehicle_key(vehicle_c), float(dt).hex())  # fmt: skip
    c = DESIGNS.get(key, lambda: make(controller, vehicle_c, dt))
    return ControllerArrays(cs=c.cs.copy(), pid=pid_table(controller), lqr=c.lqr.copy(), Jc=c.Jc.copy(),
                            alloc=c.alloc.copy(), n_inner=c.n_inner, n_outer=c.n_outer, h_inner=c.h_inner,
                            h_outer=c.h_outer)  # fmt: skip


def _shared_estimator_memory(est, x0, motor0, body, rotors) -> np.ndarray:
    """:func:`~nrotor_core.estimation.initial_estimator_memory`, shared (its Kalman covariance is
    iterated in Python, a few ms); a fresh copy."""
    make = initial_estimator_memory
    key = ("emem", make) + tuple(np.ascontiguousarray(a, dtype=float).tobytes() for a in (est, x0, motor0, body,
                                                                                         rotors))  # fmt: skip
    return DESIGNS.get(key, lambda: make(est, x0, motor0, body, rotors)).copy()


def setup_loop(preset, *, vehicle=None, controller=None, reference=None, simulation=None,
               estimation=None) -> LoopSetup:  # fmt: skip
    """Validate and pack everything the kernel needs; each part may be overridden.

    The controller's model, its design and the estimators' initial memory are shared with
    earlier flights that needed the same (:data:`DESIGNS`, module notes).

    Raises
    ------
    InconsistentPacking
        The packed arrays disagree in size (:meth:`LoopSetup.check`), e.g. a controller
        model with another rotor count than the plant's; nothing reaches a kernel then.
    """
    vehicle = vehicle or preset.vehicle
    controller = controller or preset.controller
    reference = reference or preset.reference
    sim = simulation or preset.simulation
    estimation = estimation or preset.estimation
    vehicle_c = shared_controller_vehicle(vehicle, controller)
    ctrl = shared_controller_arrays(controller, vehicle_c, sim.dt)
    plant = vehicle.plant_arrays()
    x0 = initial_internal_state(sim)
    mem0 = initial_memory(ctrl, x0[10:13])
    cmd0 = np.zeros(vehicle.n_rotors)
    ref = reference.arrays()
    if ctrl.alloc.shape[0] != cmd0.size:  # before the probe below indexes by it
        raise InconsistentPacking(f"internal error, the closed-loop kernel's arrays disagree: the allocation has "
                                  f"{ctrl.alloc.shape[0]} rows for {cmd0.size} rotors")  # fmt: skip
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
    emem0 = _shared_estimator_memory(est, x0, motor0, plant[0], plant[3])
    # the attitude reference until the first outer update: level (PID), none (LQR)
    tilt0 = 0.0 if ctrl.cs[kc.C_TYPE] == kc.TYPE_PID else math.nan
    att0 = np.array([tilt0, tilt0, r0[3]])
    setup = LoopSetup(plant, ctrl, ref, ground_array(sim), float(sim.dt), x0, motor0, cmd0, mem0, vehicle_c,
                      est, emem0, estimation, att0)  # fmt: skip
    setup.check()
    return setup


@dataclass(frozen=True, eq=False)
class Packed:
    """A configuration ready to fly: the preset, its :class:`LoopSetup` and what a runner
    derives from it once. Never mutated; the engine swaps whole ones by reference.

    Attributes
    ----------
    version : int
        Configuration version (the engine's counter; 0 in :func:`~nrotor_core.simulate`).
    preset : Preset
    setup : LoopSetup
    dt : float
        Plant step [s].
    record_every : int
        Record a row every this many plant steps.
    n_rotors : int
    ctrl_type : float
        ``cs[C_TYPE]`` (a change of it zeroes the controller's integrators).
    lo, hi, eff : (N,)
        The true rotors' thrust bounds [N] and efficiencies.
    inv_mass : float
        ``1 / m`` of the true vehicle [1/kg].
    J_inv : (3, 3)
        The true inertia's inverse [1/(kg m^2)].
    """

    version: int
    preset: object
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


def record_every_for(record_hz: float, dt: float) -> int:
    """Steps between rows for at most ``record_hz`` rows per simulated second: ``ceil(1 / (record_hz dt))``."""
    return max(1, math.ceil(1.0 / (record_hz * dt) - 1e-9))


def pack(preset, version: int = 0, *, record_every: int | None = None, record_hz: float | None = None) -> Packed:
    """:func:`setup_loop` of ``preset`` and the runner's constants (caller's thread: trim, LQR design).

    ``record_every`` (default: the preset's ``simulation.record_every``) or ``record_hz``
    (:func:`record_every_for`) sets the rows recorded.
    """
    setup = setup_loop(preset)
    body, _J, J_inv, rotors = setup.plant
    dt = float(setup.dt)
    if record_hz is not None:
        every = record_every_for(record_hz, dt)
    else:
        every = int(preset.simulation.record_every if record_every is None else record_every)
    return Packed(
        version=version, preset=preset, setup=setup, dt=dt, record_every=every,
        n_rotors=int(rotors.shape[0]), ctrl_type=float(setup.ctrl.cs[kc.C_TYPE]),
        lo=rotors[:, kp.R_FMIN].copy(), hi=rotors[:, kp.R_FMAX].copy(), eff=rotors[:, kp.R_EFF].copy(),
        inv_mass=1.0 / float(body[kp.B_MASS]), J_inv=np.array(J_inv),
    )  # fmt: skip
