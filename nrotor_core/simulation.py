"""Closed-loop simulation: the preset's ``simulation:`` section, :func:`simulate` and its result.

Everything inside the loop (reference, controller, allocation, actuators,
plant, ground) runs in one Numba kernel (:mod:`nrotor_core.kernels.closed_loop`);
the configurations are packed once (:mod:`nrotor_core.packing`, every scenario
event's too, before the flight), flown by the loop runner the real-time engine
uses as well (:mod:`nrotor_core.runner`), and the rows unpacked here.
:func:`simulate_batch` flies many presets with :func:`simulate` in threads, one per core.
"""

from __future__ import annotations

import functools
import os
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, replace

import numpy as np
from threadpoolctl import ThreadpoolController

from .config.simulation import LIMITS, SimulationConfig, simulation_from_dict  # noqa: F401 - re-exported
from .dynamics import STATE_NAMES
from .estimation import rms_errors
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


def batch_workers() -> int:
    """Threads :func:`simulate_batch` and local sweeps fly on by default: the cores this
    process may run on (``os.sched_getaffinity``, else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


@contextmanager
def one_blas_thread():
    """BLAS (OpenBLAS, MKL) with one thread in the whole process while the block runs.

    Flights set up in several threads at once each design with one BLAS thread
    (:func:`nrotor_core.control.lqr.design_gains`), but that limit is process-wide: two
    overlapping limits would restore each other's setting in the wrong order. Inside this
    block every nested limit finds one thread already and leaves it so; on exit the setting
    the process had is back. (The designs are at most 4 x 4: BLAS threads cost more to wake
    than they save, and would spin on the cores the kernels fly on.)
    """
    with _blas_controller().limit(limits=1, user_api="blas"):
        yield


@functools.cache
def _blas_controller() -> ThreadpoolController:
    return ThreadpoolController()  # scans the loaded libraries once (a few ms)


def simulate_batch(presets, duration: float | None = None, *, workers: int | None = None) -> list[SimulationResult]:
    """:func:`simulate` for many presets at once, spread over the cores.

    Each preset is flown by :func:`simulate` itself, so each result is exactly
    :func:`simulate`'s (scenario events, crashes, divergences and all), for its own duration
    (or ``duration``); presets may differ in anything, rotor count and ``dt`` included.

    The flights run in ``workers`` threads (default :func:`batch_workers`, the cores): a
    flight's set-up (validation, trim, LQR design, packing) is Python holding the GIL, its
    kernel is Numba releasing it, so while one thread sets a flight up the others fly
    theirs. Flights that need the same design share it
    (:data:`nrotor_core.packing.DESIGNS`). BLAS runs with one thread meanwhile
    (:func:`one_blas_thread`).

    Returns
    -------
    list of SimulationResult
        In the order of ``presets``.

    Raises
    ------
    PresetError
        The first preset (in order) that :func:`simulate` refuses; the flights already
        started finish first.
    """
    presets = list(presets)
    if not presets:
        return []
    if duration is not None:
        duration = check_number(duration, "duration", LIMITS["duration"])
    n = min(len(presets), workers or batch_workers())
    if n == 1:
        with one_blas_thread():
            return [simulate(p, duration) for p in presets]
    with one_blas_thread(), ThreadPoolExecutor(n, thread_name_prefix="nrotor-batch") as pool:
        return list(pool.map(lambda p: simulate(p, duration), presets))
