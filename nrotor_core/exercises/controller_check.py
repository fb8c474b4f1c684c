"""Fly a student's controller on a preset and check it against the preset's requirements (sec. 4.3).

A controller file defines either

* ``controller(t, full_state, reference, params, memory) -> thrusts (N,)`` with
  ``RATE_HZ``, called at that rate; or
* ``outer_controller(t, full_state, reference, params, memory) -> [f_total, omega_ref (3)]``
  at ``OUTER_RATE_HZ`` and ``inner_controller(t, full_state, outer_output, params, memory) ->
  thrusts (N,)`` at ``INNER_RATE_HZ``, the cascade of sec. 4.3.2 (the inner loop uses the
  outer loop's latest output),

and optionally ``PARAMS = {name: (default, min, max, unit)}``, its gains
(:func:`~nrotor_core.exercises.params.read_gain_specs`). ``params`` is a named tuple of the
gains and the controller's belief about the vehicle
(:data:`~nrotor_core.exercises.params.CONTROLLER_VEHICLE_FIELDS`); ``memory`` is a dict per
function, empty at the start of a flight. Between calls the thrust commands are held.

:class:`StudentController` calls the functions at their rates and checks every output
(shape, finiteness); :func:`fly` closes the loop around the non-linear plant of
:mod:`nrotor_core.kernels.plant` (RK4 on the quaternion state, with the actuator model:
saturation, motor lag, efficiency), one plant step at a time in plain Python, ending a flight
that crashes (ground, box, a flip over, a divergence). :func:`check_controller` flies:

* the **standard step** of each channel (:func:`nrotor_core.prediction.standard_step`: hover
  at rest, +0.5 m in x, y, z or +45 deg in yaw at 0.1 s, held 4 s), cut and measured as the
  built-in controllers' responses are (:func:`nrotor_core.responses.history_step_responses`,
  metrics of :func:`nrotor_core.metrics.normalised_metrics`) and judged against
  ``preset.requirements[channel]`` (overshoot and 2 % settling time);
* a **hover with mismatch**: the true vehicle :data:`MISMATCH_FACTOR` times as heavy as
  ``params.mass`` (sec. 3.1.3's "_true" versus "_for_controller"), hovering at the resting
  reference for :data:`MISMATCH_DURATION` s; it passes when no crash happens and every
  channel's steady-state error ends within :data:`MISMATCH_BAND` of its standard step (an
  integral action is needed).
"""

from __future__ import annotations

import math
import types
from dataclasses import dataclass, field

import numpy as np

from ..config.controller import RATE_LIMIT
from ..config.reference import CHANNELS, EXCITATION_AMPLITUDE, EXCITATION_HOLD
from ..config.simulation import SimulationConfig
from ..config.vehicle import Vehicle
from ..errors import escape_text
from ..kernels import plant as kp
from ..packing import initial_internal_state, initial_state
from ..prediction import STEP_AT, standard_step
from ..references import reference_values
from ..responses import StepResponse, history_step_responses
from ..validation import Limit
from .compiled import NumbaVariant, numba_memory, try_njit
from .loader import (
    ExerciseError,
    call_checked,
    definition_lines,
    has_function,
    load_exercise,
    require_function,
    source_name,
)  # fmt: skip
from .params import controller_params, gain_values, read_gain_specs, resolve, writable

#: the true vehicle's mass over the controller's belief in the mismatch test
MISMATCH_FACTOR = 1.2
#: length of the mismatch hover [s]
MISMATCH_DURATION = 8.0
#: how long a standard step may be held [s]
HOLD_LIMIT = Limit(0.0, 60.0, "s", low_open=True)
#: the steady-state error allowed at the end of the mismatch hover, as a fraction of each channel's standard step
MISMATCH_BAND = 0.02

SIGNATURES = {
    "controller": ("t", "full_state", "reference", "params", "memory"),
    "outer_controller": ("t", "full_state", "reference", "params", "memory"),
    "inner_controller": ("t", "full_state", "outer_output", "params", "memory"),
}
RATE_NAMES = {"single": ("RATE_HZ",), "cascade": ("OUTER_RATE_HZ", "INNER_RATE_HZ")}
_UNIT = {"x": "m", "y": "m", "z": "m", "yaw": "rad"}


@dataclass(frozen=True, eq=False)
class ControllerProgram:
    """A loaded controller file.

    Attributes
    ----------
    source : str
    module : module
    architecture : "single" or "cascade"
    functions : dict
        ``{"controller": f}`` or ``{"outer_controller": f, "inner_controller": g}``.
    rates : dict
        ``{"RATE_HZ": hz}`` or ``{"OUTER_RATE_HZ": hz, "INNER_RATE_HZ": hz}`` as declared.
    gains : dict
        ``{name: GainSpec}`` from ``PARAMS``: what a dashboard shows as sliders.
    """

    source: str
    module: types.ModuleType
    architecture: str
    functions: dict
    rates: dict
    gains: dict


def _read_rate(module, name: str) -> float:
    source = source_name(module)
    line = definition_lines(module).get(name)
    if not hasattr(module, name):
        raise ExerciseError(f"declares no {name}: say how often the lab calls the controller, e.g. {name} = 500.0 "
                            f"(Hz, within {RATE_LIMIT.describe()})", source)  # fmt: skip
    value = getattr(module, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not RATE_LIMIT.contains(float(value)):
        raise ExerciseError(f"{name}: must be a number in {RATE_LIMIT.describe()}, got {value!r:.40}", source, line)
    return float(value)


def load_controller(source) -> ControllerProgram:
    """Load a controller file (or module) and check its functions, rates and ``PARAMS``.

    Raises
    ------
    ExerciseError
        The file does not load, defines neither ``controller`` nor both ``outer_controller``
        and ``inner_controller`` (with the arguments above), or declares a rate or a gain
        that is not valid (naming it and its range).
    """
    module = load_exercise(source)
    src = source_name(module)
    if has_function(module, "controller"):
        architecture, names = "single", ("controller",)
    elif has_function(module, "outer_controller") or has_function(module, "inner_controller"):
        architecture, names = "cascade", ("outer_controller", "inner_controller")
    else:
        raise ExerciseError("defines neither controller(t, full_state, reference, params, memory) nor "
                            "outer_controller(...) and inner_controller(...) (the cascade of sec. 4.3.2): start "
                            "from `nrotor exercise new controller`", src)  # fmt: skip
    functions = {n: require_function(module, n, SIGNATURES[n]) for n in names}
    rates = {n: _read_rate(module, n) for n in RATE_NAMES[architecture]}
    return ControllerProgram(src, module, architecture, functions, rates, read_gain_specs(module))


def _steps(rate_hz: float, dt: float) -> int:
    return max(1, round(1.0 / (rate_hz * dt)))


class StudentController:
    """Calls a controller program at its rates, with its memory, checking every output.

    Parameters
    ----------
    program : ControllerProgram
    params : named tuple
        :func:`~nrotor_core.exercises.params.controller_params`.
    dt : float
        Plant step [s]. A rate is realised as a whole number of plant steps (the nearest, at
        least one), as the built-in controllers' rates are.
    n_rotors : int
    functions : dict, optional
        Replacements for the program's functions (the Numba-compiled ones); their memory is
        then a ``numba.typed.Dict`` of floats.
    """

    def __init__(self, program: ControllerProgram, params, dt: float, n_rotors: int, *, functions=None):
        self.program = program
        self.params = params
        self.dt = float(dt)
        self.n_rotors = int(n_rotors)
        self.functions = dict(functions or program.functions)
        self._memory = numba_memory if functions else dict
        if program.architecture == "single":
            self.every = {"controller": _steps(program.rates["RATE_HZ"], dt)}
        else:
            self.every = {"outer_controller": _steps(program.rates["OUTER_RATE_HZ"], dt),
                          "inner_controller": _steps(program.rates["INNER_RATE_HZ"], dt)}  # fmt: skip
        self.reset()

    @property
    def effective_rates(self) -> dict:
        """``{function: Hz}`` as realised on the plant step."""
        return {n: 1.0 / (k * self.dt) for n, k in self.every.items()}

    def reset(self) -> None:
        """Empty memories; the next call starts the loops afresh."""
        self.memory = {n: self._memory() for n in self.functions}
        self.outer_output = None
        self.command_now = None

    def _call(self, name, args, shape, what, shown):
        return call_checked(self.functions[name], name, args, shape, source=self.program.source, shown=shown,
                            what=what, copy=False)  # fmt: skip

    def command(self, k: int, t: float, state: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """The thrust commands (N,) to hold over plant step ``k`` (time ``t``), calling the
        functions that are due. Raises :class:`ExerciseError` for a failed call or a wrong output."""
        n = self.n_rotors
        thrusts_what = f"{n} thrust commands [N], one per rotor"
        if self.program.architecture == "single":
            if k % self.every["controller"] == 0 or self.command_now is None:
                self.command_now = self._call(
                    "controller", (float(t), state.copy(), reference.copy(), self.params, self.memory["controller"]),
                    (n,), thrusts_what, {"t": t, "full_state": state, "reference": reference})  # fmt: skip
            return self.command_now
        if k % self.every["outer_controller"] == 0 or self.outer_output is None:
            self.outer_output = self._call(
                "outer_controller",
                (float(t), state.copy(), reference.copy(), self.params, self.memory["outer_controller"]), (4,),
                "4 numbers [f_total, omega_ref_x, omega_ref_y, omega_ref_z] (sec. 4.3.2)",
                {"t": t, "full_state": state, "reference": reference})  # fmt: skip
        if k % self.every["inner_controller"] == 0 or self.command_now is None:
            self.command_now = self._call(
                "inner_controller",
                (float(t), state.copy(), self.outer_output.copy(), self.params, self.memory["inner_controller"]),
                (n,), thrusts_what, {"t": t, "full_state": state, "outer_output": self.outer_output})  # fmt: skip
        return self.command_now


# ----------------------------------------------------------------------------- the closed loop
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


# ----------------------------------------------------------------------------- report
@dataclass(frozen=True, eq=False)
class StepCheck:
    """The standard step of one channel.

    Attributes
    ----------
    channel : str
    passed : bool
    reason : str
        One line: the metrics against the requirement, or why it failed.
    requirement : StepRequirement
        ``preset.requirements[channel]``.
    response : StepResponse or None
        The response cut out as the built-in controllers' are (None if the flight crashed
        before the step).
    flight : Flight
    """

    channel: str
    passed: bool
    reason: str
    requirement: object
    response: StepResponse | None
    flight: Flight

    @property
    def metrics(self) -> dict | None:
        """Rise time, overshoot, 2 % settling, steady-state error, IAE (:func:`~nrotor_core.metrics.normalised_metrics`)."""
        return None if self.response is None else self.response.metrics

    def to_dict(self) -> dict:
        return {"channel": self.channel, "passed": self.passed, "reason": self.reason,
                "requirement": self.requirement.to_dict(), "metrics": self.metrics, "crash": self.flight.crash,
                "crash_time": self.flight.crash_time, "saturated_fraction": self.flight.saturated}  # fmt: skip


@dataclass(frozen=True, eq=False)
class MismatchCheck:
    """The hover with the true vehicle heavier than the controller believes.

    Attributes
    ----------
    passed : bool
    reason : str
    mass_true, mass_believed : float
        [kg].
    final_errors : dict
        ``{channel: steady-state error}`` at the end (reference minus response, mean over the
        last 10 %, at least 0.2 s, as :mod:`nrotor_core.metrics` defines it) [m or rad].
    max_sag : float
        Largest drop below the altitude reference [m].
    flight : Flight
    """

    passed: bool
    reason: str
    mass_true: float
    mass_believed: float
    final_errors: dict
    max_sag: float
    flight: Flight

    def to_dict(self) -> dict:
        return {"passed": self.passed, "reason": self.reason, "mass_true": self.mass_true,
                "mass_believed": self.mass_believed, "final_errors": self.final_errors, "max_sag": self.max_sag,
                "crash": self.flight.crash, "crash_time": self.flight.crash_time}  # fmt: skip


@dataclass(frozen=True, eq=False)
class ControllerReport:
    """The result of :func:`check_controller`.

    Attributes
    ----------
    source : str
    preset : str
        The preset's name.
    passed : bool
        Every standard step met its requirement and the mismatch hover passed.
    architecture : str or None
    rates : dict
        ``{function: Hz}`` as realised on the plant step.
    gains : dict
        ``{name: value}`` flown.
    steps : dict
        ``{channel: StepCheck}``.
    mismatch : MismatchCheck or None
    error : str or None
        Why the check stopped: the file does not load, or a call failed or returned
        something wrong (the message says which function, when, with which input).
    numba : NumbaVariant or None
        With ``numba=True``: whether the controller compiled (it was flown compiled if so).
    """

    source: str
    preset: str
    passed: bool
    architecture: str | None = None
    rates: dict = field(default_factory=dict)
    gains: dict = field(default_factory=dict)
    steps: dict = field(default_factory=dict)
    mismatch: MismatchCheck | None = None
    error: str | None = None
    numba: NumbaVariant | None = None

    def lines(self) -> list[str]:
        """The report as printable lines."""
        out = [f"Controller check of {self.source} on preset {self.preset!r}: {'PASSED' if self.passed else 'FAILED'}"]
        if self.architecture:
            rates = ", ".join(f"{n} at {hz:g} Hz" for n, hz in self.rates.items())
            out.append(f"{self.architecture} controller: {rates}")
        if self.numba is not None:
            out.append(f"Numba: {self.numba.message}")
        for c, s in self.steps.items():
            out.append(f"{c} step: {'ok' if s.passed else 'FAILED'}: {s.reason}")
        if self.mismatch is not None:
            m = self.mismatch
            out.append(f"hover with the vehicle {MISMATCH_FACTOR:g} x as heavy as believed ({m.mass_true:.4g} kg, "
                       f"believed {m.mass_believed:.4g} kg): {'ok' if m.passed else 'FAILED'}: {m.reason}")  # fmt: skip
        if self.error:
            out.append(f"error: {self.error}")
        return [escape_text(line) for line in out]

    def text(self) -> str:
        return "\n".join(self.lines())

    def to_dict(self) -> dict:
        return {"source": self.source, "preset": self.preset, "passed": self.passed,
                "architecture": self.architecture, "rates": self.rates, "gains": self.gains,
                "steps": {c: s.to_dict() for c, s in self.steps.items()},
                "mismatch": None if self.mismatch is None else self.mismatch.to_dict(), "error": self.error,
                "numba": None if self.numba is None else self.numba.to_dict()}  # fmt: skip


def _fmt_time(v) -> str:
    return "-" if v is None else f"{v:.3g} s"


def judge_step(channel: str, flight: Flight, requirement, hold: float) -> StepCheck:
    """Cut the standard step of ``channel`` out of ``flight`` and judge it against ``requirement``."""
    cuts = history_step_responses(flight.history, hold=hold)[channel]
    response = cuts[0] if cuts else None
    crashed = f"crashed at t = {flight.crash_time:.3g} s: {flight.crash}" if flight.crash else ""
    if response is None:
        return StepCheck(channel, False, crashed or "no step response could be cut out", requirement, None, flight)
    m = response.metrics
    size = f"{response.size:+.3g} {_UNIT[channel]}" if channel != "yaw" else f"{math.degrees(response.size):+.3g} deg"
    shape = (f"step {size}: rise {_fmt_time(m['rise_time'])}, overshoot {m['overshoot_percent']:.3g} % (at most "
             f"{requirement.overshoot:g} %), settling {_fmt_time(m['settling_time'])} (at most "
             f"{requirement.settling:g} s), steady-state error {100 * m['steady_state_error']:.3g} % of the step, "
             f"IAE {m['iae']:.3g} s")  # fmt: skip
    if crashed:
        return StepCheck(channel, False, f"{crashed}; before that: {shape}", requirement, response, flight)
    problems = []
    if m["overshoot_percent"] > requirement.overshoot:
        problems.append(f"overshoot {m['overshoot_percent']:.3g} % > {requirement.overshoot:g} %")
    if m["settling_time"] is None:
        problems.append(f"not settled to 2 % within {hold:g} s")
    elif m["settling_time"] > requirement.settling:
        problems.append(f"settling {m['settling_time']:.3g} s > {requirement.settling:g} s")
    if not response.complete:
        problems.append("the response is not complete")
    reason = ("; ".join(problems) + f" ({shape})") if problems else shape
    return StepCheck(channel, not problems, reason, requirement, response, flight)


def _steady_error(flight: Flight, channel: str) -> float:
    col = {"x": 0, "y": 1, "z": 2, "yaw": 8}[channel]
    ref_col = {"x": 0, "y": 1, "z": 2, "yaw": 3}[channel]
    t = flight.t
    tail = t >= t[-1] - max(0.1 * (t[-1] - t[0]), 0.2)
    err = flight.references[tail, ref_col] - flight.states[tail, col]
    if channel == "yaw":
        err = (err + math.pi) % (2 * math.pi) - math.pi
    return float(np.mean(err))


def judge_mismatch(flight: Flight, mass_true: float, mass_believed: float) -> MismatchCheck:
    """Judge the mismatch hover (see the module docstring)."""
    errors = {c: _steady_error(flight, c) for c in CHANNELS}
    sag = float(np.max(flight.references[:, 2] - flight.states[:, 2]))
    if flight.crash:
        reason = f"crashed at t = {flight.crash_time:.3g} s: {flight.crash}"
        return MismatchCheck(False, reason, mass_true, mass_believed, errors, sag, flight)
    band = {c: MISMATCH_BAND * EXCITATION_AMPLITUDE[c] for c in CHANNELS}
    bad = [c for c in CHANNELS if abs(errors[c]) > band[c]]
    z = flight.references[:, 2] - flight.states[:, 2]
    outside = np.flatnonzero(np.abs(z) > band["z"])
    back = None if len(outside) and outside[-1] == len(z) - 1 else (float(flight.t[outside[-1] + 1]) if len(outside)
                                                                     else 0.0)  # fmt: skip
    finals = ", ".join(f"{c} {1000 * errors[c]:.3g} mm" if c != "yaw" else f"yaw {math.degrees(errors[c]):.3g} deg"
                       for c in CHANNELS)  # fmt: skip
    summary = (f"sagged {100 * sag:.3g} cm, back within {100 * band['z']:.3g} cm " +
               (f"after {back:.3g} s" if back is not None else "never") + f"; final errors {finals}")  # fmt: skip
    if bad:
        reason = (f"steady-state error beyond {100 * MISMATCH_BAND:g} % of the standard step in {', '.join(bad)} "
                  f"after {flight.t[-1]:.3g} s (an integral action removes it, sec. 3.1.3): {summary}")  # fmt: skip
        return MismatchCheck(False, reason, mass_true, mass_believed, errors, sag, flight)
    return MismatchCheck(True, summary, mass_true, mass_believed, errors, sag, flight)


def numba_controller(program: ControllerProgram, params, n_steps: int = 5) -> NumbaVariant:
    """Try to compile the program's functions with Numba: each called ``n_steps`` times on a
    slightly disturbed hover (with a Numba typed dict as memory), compared with plain Python."""
    n = params.layout.shape[1]
    state = np.array([0.01, -0.02, 0.98, 0.05, -0.03, 0.02, 0.02, -0.01, 0.1, 0.1, -0.2, 0.05])
    reference = np.array([0.0, 0.0, 1.0, 0.0])
    wparams = writable(params)

    def run(functions, compiled):
        memory = {k: (numba_memory() if compiled else {}) for k in functions}
        out = []
        for k in range(n_steps):
            t = 0.01 * k
            if program.architecture == "single":
                out.append(functions["controller"](t, state.copy(), reference.copy(), wparams, memory["controller"]))
            else:
                o = np.asarray(functions["outer_controller"](t, state.copy(), reference.copy(), wparams,
                                                             memory["outer_controller"]), dtype=float)  # fmt: skip
                out.append(o)
                out.append(
                    functions["inner_controller"](t, state.copy(), o.copy(), wparams, memory["inner_controller"])
                )
        for f in out:
            if np.shape(f) not in ((4,), (n,)):
                raise ValueError(f"returned shape {np.shape(f)}")
        return out

    return try_njit(program.module, tuple(program.functions), run, program.source)


def check_controller(source, preset, *, gains: dict | None = None, hold: float = EXCITATION_HOLD,
                     channels=CHANNELS, mismatch: bool = True, numba: bool = False) -> ControllerReport:  # fmt: skip
    """Fly the controller in ``source`` on ``preset`` (see the module docstring).

    Parameters
    ----------
    source : path or module
        The student's controller file.
    preset : Preset, preset name or file
        The true vehicle, plant step, requirements; the controller's params hold
        ``preset.vehicle_for_controller``.
    gains : dict, optional
        Values for some of the file's ``PARAMS`` (e.g. a dashboard's sliders), each within its
        declared range.
    hold : float
        How long each standard step is flown after the step [s].
    channels : sequence of str
        The standard steps to fly (default all of x, y, z, yaw).
    mismatch : bool
        Also fly the hover with the heavier vehicle.
    numba : bool
        Try to compile the controller with Numba and fly the compiled one if it compiled and
        agrees with the plain-Python one.

    Returns
    -------
    ControllerReport
        Never raises for anything in the student's file (a call that fails or returns a
        wrong shape or a NaN stops the check and is its ``error``).

    Raises
    ------
    PresetError
        ``preset`` names no valid preset.
    ExerciseError
        ``gains`` names an undeclared parameter or a value outside its range, a channel is
        unknown, or ``hold`` is outside :data:`HOLD_LIMIT`.
    """
    p = resolve(preset)
    if isinstance(hold, bool) or not isinstance(hold, (int, float)) or not HOLD_LIMIT.contains(float(hold)):
        raise ExerciseError(f"hold: must be in {HOLD_LIMIT.describe()}, got {hold!r:.20}")
    for c in channels:
        if c not in CHANNELS:
            raise ExerciseError(f"channels: must be among {', '.join(CHANNELS)}, got {c!r:.20}")
    name = str(source) if not hasattr(source, "__name__") else source_name(source)
    try:
        program = load_controller(source)
    except ExerciseError as err:
        return ControllerReport(name, p.name, False, error=str(err))
    values = gain_values(program.gains, gains)
    believed = p.vehicle_for_controller
    params = controller_params(believed, values)
    variant, functions = None, None
    if numba:
        variant = numba_controller(program, params)
        if variant.compiled and variant.agrees:
            functions = variant.functions
            params = writable(params)
    runner = StudentController(program, params, p.simulation.dt, p.vehicle.n_rotors, functions=functions)
    common = {"architecture": program.architecture, "rates": runner.effective_rates, "gains": values, "numba": variant}
    steps = {}
    try:
        for c in channels:
            sp = standard_step(p, c, hold=hold)
            flight = fly(runner, sp.vehicle, sp.reference, sp.simulation, STEP_AT + hold, f"standard {c} step")
            steps[c] = judge_step(c, flight, p.requirements[c], hold)
        check = None
        if mismatch:
            sp = standard_step(p, "z", amplitude=0.0, hold=MISMATCH_DURATION - STEP_AT)
            heavy = sp.vehicle.replace(mass=MISMATCH_FACTOR * believed.mass)
            flight = fly(runner, heavy, sp.reference, sp.simulation, MISMATCH_DURATION, "mismatch hover")
            check = judge_mismatch(flight, heavy.mass, believed.mass)
    except ExerciseError as err:
        return ControllerReport(program.source, p.name, False, steps=steps, error=str(err), **common)
    passed = all(s.passed for s in steps.values()) and (check is None or check.passed)
    return ControllerReport(program.source, p.name, passed, steps=steps, mismatch=check, **common)
