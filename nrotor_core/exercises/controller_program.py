"""A student's controller file as the lab calls it: loaded and checked, called at its rates, compiled.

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

:func:`load_controller` reads such a file into a :class:`ControllerProgram`;
:class:`StudentController` calls the functions at their rates and checks every output
(shape, finiteness); :func:`numba_controller` tries to compile them with Numba.
"""

from __future__ import annotations

import types
from dataclasses import dataclass

import numpy as np

from ..config.controller import RATE_LIMIT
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
from .params import read_gain_specs, writable

SIGNATURES = {
    "controller": ("t", "full_state", "reference", "params", "memory"),
    "outer_controller": ("t", "full_state", "reference", "params", "memory"),
    "inner_controller": ("t", "full_state", "outer_output", "params", "memory"),
}
RATE_NAMES = {"single": ("RATE_HZ",), "cascade": ("OUTER_RATE_HZ", "INNER_RATE_HZ")}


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


def controller_steps(rate_hz: float, dt: float) -> int:
    """Plant steps between two calls of a controller declared at ``rate_hz`` (the nearest, at least 1)."""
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
            self.every = {"controller": controller_steps(program.rates["RATE_HZ"], dt)}
        else:
            self.every = {"outer_controller": controller_steps(program.rates["OUTER_RATE_HZ"], dt),
                          "inner_controller": controller_steps(program.rates["INNER_RATE_HZ"], dt)}  # fmt: skip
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
