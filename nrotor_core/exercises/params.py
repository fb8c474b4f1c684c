"""What the lab passes to a student's functions as ``params``, and the gains a controller declares.

* :class:`EomParams` is the ``params`` of the equations of motion: the script's five
  parameters of sec. 3.1.3 (``g``, ``nrotor_vehicle_mass_true``, ``..._inertia_true``,
  ``..._inertia_true_inverse``, ``..._layout_true``), read as ``params.g``, ``params.mass``...
* A controller's ``params`` is a named tuple of its own gains (declared in its file as
  ``PARAMS = {name: (default, min, max, unit)}``, :func:`read_gain_specs`) and of what the
  controller believes about the vehicle ("_for_controller", sec. 3.1.3):
  :data:`CONTROLLER_VEHICLE_FIELDS`.

Both are named tuples, so a student reads ``params.mass`` in plain Python and in Numba alike
(:mod:`nrotor_core.exercises.compiled`). The arrays in them are read-only: a function that
writes into them is told so at once instead of changing what every later call sees.
"""

from __future__ import annotations

import collections
import keyword
import math
import numbers
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..config.vehicle import Vehicle
from ..errors import PresetError
from ..preset import Preset
from ..presets import load_preset
from ..trim import equilibrium_thrusts
from ..userpresets import resolve_preset
from .loader import ExerciseError, definition_lines, source_name

#: the preset a template is filled from when none is named
DEFAULT_PRESET = "crazyflie2"


class EomParams(NamedTuple):
    """The vehicle parameters of the equations of motion (the script's 5 constants, sec. 3.1.3).

    Attributes
    ----------
    mass : float
        ``m`` [kg].
    g : float
        Acceleration due to gravity [m/s^2] (it acts along ``-z^(I)``, sec. 2.1).
    inertia : (3, 3) ndarray
        ``J`` about the CoG in body axes [kg m^2] (may have products of inertia).
    inertia_inv : (3, 3) ndarray
        ``J^-1``, for convenience.
    layout : (3, N) ndarray
        One column per rotor ``i``: ``[x_i, y_i, c_i]``, the rotor's position relative to the
        **centre of gravity** in body axes [m] and its torque-to-thrust ratio ``tau_i = c_i
        f_i`` [m] (sec. 2.2; the sign of ``c_i`` is the spin direction). Row 0 is x, row 1 y,
        row 2 c, as ``layout(1,:)``, ``layout(2,:)``, ``layout(3,:)`` in the script's Figure 3.20.
    """

    mass: float
    g: float
    inertia: np.ndarray
    inertia_inv: np.ndarray
    layout: np.ndarray


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def vehicle_layout(vehicle: Vehicle) -> np.ndarray:
    """(3, N) ``[x_i; y_i; c_i]`` of ``vehicle``, positions relative to its CoG (eq. 2.8, 2.17)."""
    arms = vehicle.lever_arms
    return np.vstack([arms[:, 0], arms[:, 1], vehicle.torque_ratios])


def eom_params(vehicle: Vehicle) -> EomParams:
    """The :class:`EomParams` of ``vehicle`` (read-only arrays)."""
    return EomParams(float(vehicle.mass), float(vehicle.gravity), _frozen(vehicle.inertia),
                     _frozen(np.linalg.inv(vehicle.inertia)), _frozen(vehicle_layout(vehicle)))  # fmt: skip


def writable(params: tuple) -> tuple:
    """A copy of a params named tuple with writable arrays (Numba compiles for writable ones)."""
    return type(params)(*(np.array(v) if isinstance(v, np.ndarray) else v for v in params))


# ----------------------------------------------------------------------------- presets
def resolve(preset) -> Preset:
    """``preset`` as a :class:`~nrotor_core.preset.Preset`: a Preset, a shipped or saved name, or a file.

    Raises
    ------
    PresetError
        Nothing of that name, or the file is not a valid preset.
    """
    if isinstance(preset, Preset):
        return preset
    if isinstance(preset, (str, Path)):
        return load_preset(resolve_preset(preset))
    raise PresetError(f"must be a preset, a preset name or a preset file, got {type(preset).__name__}", "preset")


# ----------------------------------------------------------------------------- controller gains
#: what a controller's ``params`` holds besides its own gains: the controller's belief about
#: the vehicle ("_for_controller", sec. 3.1.3)
CONTROLLER_VEHICLE_FIELDS = {
    "mass": "m [kg]",
    "g": "g [m/s^2]",
    "inertia": "J (3, 3) [kg m^2]",
    "inertia_inv": "J^-1 (3, 3)",
    "layout": "(3, N) [x_i; y_i; c_i] relative to the CoG [m] (eq. 2.17)",
    "thrust_min": "(N,) smallest thrust command [N]",
    "thrust_max": "(N,) largest thrust command [N]",
    "efficiency": "(N,) produced thrust / command (1 healthy, 0 failed)",
    "hover_thrusts": "(N,) thrust commands that hold hover, eq. 4.1 (the feed-forward of eq. 4.9) [N]",
}


class GainSpec(NamedTuple):
    """One entry of a controller's ``PARAMS``: a gain and the range a slider may move it in."""

    name: str
    default: float
    low: float
    high: float
    unit: str

    def describe_range(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"[{self.low:g}, {self.high:g}]{unit}"


def _real(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(float(v))


def read_gain_specs(module) -> dict:
    """The module's ``PARAMS`` as ``{name: GainSpec}``, each entry checked.

    ``PARAMS = {"kp_z": (64.0, 0.0, 200.0, "1/s^2"), ...}``: a name (a Python identifier that
    is not one of :data:`CONTROLLER_VEHICLE_FIELDS`) mapped to ``(default, min, max, unit)``
    with ``min <= default <= max``. A file without ``PARAMS`` has no gains.

    Raises
    ------
    ExerciseError
        An entry that is not of that form, at the line of ``PARAMS``.
    """
    source = source_name(module)
    raw = getattr(module, "PARAMS", None)
    if raw is None:
        return {}
    line = definition_lines(module).get("PARAMS")
    form = 'name: (default, min, max, unit), e.g. "kp_z": (64.0, 0.0, 200.0, "1/s^2")'
    if not isinstance(raw, dict):
        raise ExerciseError(f"PARAMS must be a dict {{{form}}}, got {type(raw).__name__}", source, line)
    specs = {}
    for name, entry in raw.items():
        where = f"PARAMS[{name!r}]"
        if not isinstance(name, str) or not name.isidentifier() or keyword.iskeyword(name) or name.startswith("_"):
            raise ExerciseError(f"{where}: a parameter name must be a Python name (letters, digits, _; not starting "
                                "with _), as the controller reads it as params.<name>", source, line)  # fmt: skip
        if name in CONTROLLER_VEHICLE_FIELDS:
            raise ExerciseError(f"{where}: the name {name} is taken by the vehicle's params.{name} "
                                f"({CONTROLLER_VEHICLE_FIELDS[name]}); choose another", source, line)  # fmt: skip
        if not (isinstance(entry, tuple) and len(entry) == 4 and all(_real(v) for v in entry[:3])
                and isinstance(entry[3], str)):  # fmt: skip
            raise ExerciseError(f"{where} must be (default, min, max, unit) with finite numbers and a unit text, "
                                f"got {entry!r:.80}", source, line)  # fmt: skip
        default, low, high = (float(v) for v in entry[:3])
        if not low <= default <= high:
            raise ExerciseError(f"{where}: the default {default:g} must lie in [min, max] = [{low:g}, {high:g}]",
                                source, line)  # fmt: skip
        specs[name] = GainSpec(name, default, low, high, entry[3])
    return specs


def gain_values(specs: dict, gains: dict | None = None) -> dict:
    """``{name: value}``: the defaults of ``specs`` with ``gains`` (e.g. a dashboard's sliders) applied.

    Raises
    ------
    ExerciseError
        ``gains`` names a parameter the file does not declare, or a value lies outside its
        declared range (the message names ``gains.<name>`` and the range).
    """
    values = {name: spec.default for name, spec in specs.items()}
    for name, value in (gains or {}).items():
        if name not in specs:
            known = ", ".join(specs) or "none"
            raise ExerciseError(f"gains.{name}: the controller declares no such parameter in PARAMS (it declares: "
                                f"{known})")  # fmt: skip
        spec = specs[name]
        if not _real(value) or not spec.low <= float(value) <= spec.high:
            raise ExerciseError(f"gains.{name}: must be in {spec.describe_range()}, got {value!r:.40}")
        values[name] = float(value)
    return values


_PARAM_TYPES: dict = {}


def params_type(gain_names: tuple) -> type:
    """The named tuple type ``ControllerParams`` with the gains first, then the vehicle fields."""
    names = tuple(gain_names) + tuple(CONTROLLER_VEHICLE_FIELDS)
    if names not in _PARAM_TYPES:
        _PARAM_TYPES[names] = collections.namedtuple("ControllerParams", names)
    return _PARAM_TYPES[names]


def hover_commands(vehicle: Vehicle) -> np.ndarray:
    """(N,) thrust commands that hold ``vehicle`` in hover (eq. 4.1 divided by each efficiency)."""
    produced = equilibrium_thrusts(vehicle)
    eff = vehicle.efficiency
    return np.divide(produced, eff, out=np.zeros_like(produced), where=eff > 0.0)


def controller_params(vehicle: Vehicle, values: dict):
    """The controller's ``params``: gain ``values`` and the believed ``vehicle``'s fields (read-only)."""
    vehicle_fields = {
        "mass": float(vehicle.mass),
        "g": float(vehicle.gravity),
        "inertia": _frozen(vehicle.inertia),
        "inertia_inv": _frozen(np.linalg.inv(vehicle.inertia)),
        "layout": _frozen(vehicle_layout(vehicle)),
        "thrust_min": _frozen(vehicle.thrust_min),
        "thrust_max": _frozen(vehicle.thrust_max),
        "efficiency": _frozen(vehicle.efficiency),
        "hover_thrusts": _frozen(hover_commands(vehicle)),
    }
    return params_type(tuple(values))(**values, **vehicle_fields)
