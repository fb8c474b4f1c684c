"""The closed loop of the controller check: a student's controller flown on the non-linear plant.

:func:`fly` closes the loop of a :class:`~.controller_program.StudentController` around the
non-linear plant of :mod:`nrotor_core.kernels.plant` (RK4 on the quaternion state, with the
actuator model: saturation, motor lag, efficiency), one plant step at a time in plain Python,
ending a flight that crashes (ground, box, a flip over, a divergence); the result is a
:class:`Flight`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config.simulation import SimulationConfig
from ..config.vehicle import Vehicle
from ..kernels import plant as kp
from ..packing import initial_internal_state, initial_state
from ..references import reference_values
from .controller_program import StudentController
from .loader import ExerciseError


@dataclass(frozen=True, eq=False)
class Flight:
    """One closed-loop flight, one row per plant step (row 0 at t = 0).

    ``commands`` (K, N) are the commands held over each step (the last row repeats the one
    before); ``crash`` says why the flight ended early (None if it did not), at ``crash_time``.
    """

    label: str
    t: np.ndarray
    states: np.ndarray
    references: np.ndarray
    commands: np.ndarray
    saturated: float
    crash: str | None = None
    crash_time: float | None = None

    @property
    def history(self) -> dict:
        """``{"t", "state", "reference"}`` as :func:`nrotor_core.responses.history_step_responses` takes it."""
        return {"t": self.t, "state": self.states, "reference": self.references}


def _crash(state: np.ndarray, sim: SimulationConfig) -> str | None:
    if not np.all(np.isfinite(state)):
        return "the state became non-finite (diverged)"
    if sim.ground and state[2] < 0.0:
        return f"hit the ground at {math.hypot(*state[3:6]):.3g} m/s"
    if np.max(np.abs(state[0:3])) > sim.bounds:
        return f"left the simulation box (|p| > {sim.bounds:g} m)"
    if math.cos(state[6]) * math.cos(state[7]) < 0.0:
        return "flipped over (tilted more than 90 deg)"
    return None


def fly(controller: StudentController, vehicle: Vehicle, reference, sim: SimulationConfig, duration: float,
        label: str = "flight") -> Flight:  # fmt: skip
    """Fly ``controller`` on the true ``vehicle`` for ``duration`` s from ``sim``'s initial state.

    The plant is :func:`nrotor_core.kernels.plant.integrate_plant`, one RK4 step of ``sim.dt``
    at a time with the command held (saturation, motor lag and efficiency applied there); the
    controller sees the true 12-state. ``reference`` is a
    :class:`~nrotor_core.config.reference.Reference`. A failed or wrong controller output raises
    :class:`ExerciseError` with ``label`` and the time in its message.
    """
    dt = float(sim.dt)
    n = round(duration / dt)
    t = np.arange(n + 1) * dt
    refs = reference_values(reference, t)
    body, J, J_inv, rotors = vehicle.plant_arrays()
    N = vehicle.n_rotors
    x = initial_internal_state(sim)
    states = np.empty((n + 1, 12))
    states[0] = initial_state(sim)
    commands = np.zeros((n + 1, N))
    st, it, mo = np.empty((2, 12)), np.empty((2, kp.N_X)), np.empty((2, N))
    cmd2 = np.empty((1, N))
    motor = None
    lo, hi = vehicle.thrust_min, vehicle.thrust_max
    saturated = 0
    controller.reset()
    end, crash, crash_time = n, None, None
    for k in range(n):
        try:
            cmd = controller.command(k, float(t[k]), states[k], refs[k])
        except ExerciseError as err:
            raise ExerciseError(
                f"during the {label}, at t = {t[k]:.4g} s: {err.detail}", err.source, err.line
            ) from None
        commands[k] = cmd
        saturated += bool(np.any((cmd < lo) | (cmd > hi)))
        if motor is None:
            motor = np.clip(cmd, lo, hi)
        cmd2[0] = cmd
        kp.integrate_plant(x, motor, cmd2, dt, body, J, J_inv, rotors, st, it, mo)
        states[k + 1] = st[1]
        crash = _crash(states[k + 1], sim)
        if crash:
            end, crash_time = k + 1, float(t[k + 1])
            break
    commands[end] = commands[end - 1] if end > 0 else commands[end]
    rows = slice(0, end + 1)
    return Flight(label, t[rows], states[rows], refs[rows], commands[rows], saturated / max(end, 1), crash, crash_time)
