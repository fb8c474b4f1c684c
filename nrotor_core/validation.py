"""The one set of validation rules, shared by presets, the Python API, the CLI and the GUI.

Each physical field has a :class:`Limit` (allowed range and unit) in
:data:`LIMITS`; the dashboard takes its slider ranges from the same table.
The ``check_*`` helpers raise :class:`~nrotor_core.errors.PresetError` naming
the field path, the value found and what is allowed.
"""

from __future__ import annotations

import difflib
import json
import math
import numbers
import re
from dataclasses import dataclass

import numpy as np

from .errors import PresetError


@dataclass(frozen=True)
class Limit:
    """Allowed closed range ``[low, high]`` of a field (``low_open``: ``low`` itself excluded)."""

    low: float
    high: float
    unit: str
    low_open: bool = False

    def describe(self) -> str:
        lo = "(" if self.low_open else "["
        unit = f" {self.unit}" if self.unit else ""
        return f"{lo}{self.low:g}, {self.high:g}]{unit}"

    def contains(self, value: float) -> bool:
        above = value > self.low if self.low_open else value >= self.low
        return above and value <= self.high


#: Allowed range and unit of every numeric field, keyed by its generic path
#: (``rotor.*`` applies to each entry of ``vehicle.rotors``).
LIMITS: dict[str, Limit] = {
    # lower bounds keep the arithmetic finite: 1/m and J^-1 of eq. 2.15 must not overflow
    "vehicle.mass": Limit(1.0e-4, 1000.0, "kg"),
    "vehicle.gravity": Limit(0.0, 100.0, "m/s^2"),
    "vehicle.inertia": Limit(-1000.0, 1000.0, "kg m^2"),
    "vehicle.inertia.principal": Limit(1.0e-10, 1000.0, "kg m^2"),
    "vehicle.cog_offset": Limit(-10.0, 10.0, "m"),
    "vehicle.body_drag": Limit(0.0, 100.0, "N s^2/m^2"),
    "vehicle.motor_time_constant": Limit(0.0, 1.0, "s"),
    "rotor.x": Limit(-20.0, 20.0, "m"),
    "rotor.y": Limit(-20.0, 20.0, "m"),
    "rotor.c": Limit(-1.0, 1.0, "m"),
    "rotor.thrust_min": Limit(0.0, 1.0e4, "N"),
    "rotor.thrust_max": Limit(0.0, 1.0e4, "N", low_open=True),
    "rotor.efficiency": Limit(0.0, 1.0, ""),
}

#: Most rotors a vehicle may have.
MAX_ROTORS = 64
#: Gravity a flight needs [m/s^2]: the controller turns accelerations into tilts by ``a / g``
#: and hovers against ``m g`` (eq. 4.1); a vehicle on its own may have 0 (torque-free motion).
FLIGHT_GRAVITY = Limit(0.1, 100.0, "m/s^2")


def describe_value(value) -> str:
    """A short description of a value's kind for error messages."""
    if isinstance(value, bool):
        return "a boolean"
    if value is None:
        return "nothing (null)"
    if isinstance(value, str):
        return f"the text {value!r}"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


def check_number(value, path: str, limit: Limit | None = None) -> float:
    """A finite real number within ``limit``, as float."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        want = f"a number in {limit.describe()}" if limit else "a number"
        raise PresetError(f"must be {want}, got {describe_value(value)}", path)
    try:
        v = float(value)
    except OverflowError:
        raise PresetError(f"must be a finite number, got an integer of {int(value).bit_length()} bits", path) from None
    if not math.isfinite(v):
        raise PresetError(f"must be a finite number, got {value}", path)
    if limit is not None and not limit.contains(v):
        raise PresetError(f"must be in {limit.describe()}, got {v:g}", path)
    return v


def check_vector(value, path: str, length: int, limit: Limit | None = None) -> tuple[float, ...]:
    """A list of ``length`` numbers, each within ``limit``."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise PresetError(f"must be a list of {length} numbers, got {describe_value(value)}", path)
    return tuple(check_number(v, f"{path}[{i}]", limit) for i, v in enumerate(value))


def check_inertia(value, path: str = "vehicle.inertia") -> np.ndarray:
    """Inertia as 3 principal values or a 3x3 symmetric positive-definite matrix.

    Also checks the triangle inequality of a rigid body's principal moments
    (``J1 + J2 >= J3`` for every ordering): a planar vehicle sits at its edge
    (``Jz ~ Jx + Jy``), anything beyond it is no physical body.
    """
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)) and len(value) == 3 and all(not isinstance(v, (list, tuple)) for v in value):
        diag = check_vector(value, path, 3, LIMITS["vehicle.inertia.principal"])
        J = np.diag(diag)
    elif isinstance(value, (list, tuple)) and len(value) == 3:
        rows = [check_vector(r, f"{path}[{i}]", 3, LIMITS["vehicle.inertia"]) for i, r in enumerate(value)]
        J = np.array(rows, dtype=float)
        scale = np.max(np.abs(J))
        if not np.allclose(J, J.T, rtol=0.0, atol=1e-9 * scale):
            raise PresetError(f"must be symmetric, got {J.tolist()}", path)
        J = 0.5 * (J + J.T)
    else:
        raise PresetError(
            f"must be 3 principal values [Jx, Jy, Jz] or a 3x3 matrix in kg m^2, got {describe_value(value)}", path
        )
    eig = np.linalg.eigvalsh(J)
    if eig[0] <= 1e-12 * max(eig[-1], 1e-300):
        raise PresetError(
            f"must be positive definite (every principal moment > 0), its eigenvalues are "
            f"{', '.join(f'{e:.4g}' for e in eig)} kg m^2",
            path,
        )
    principal = LIMITS["vehicle.inertia.principal"]
    if not (principal.contains(eig[0]) and principal.contains(eig[-1])):
        raise PresetError(f"principal moments {', '.join(f'{e:.4g}' for e in eig)} kg m^2 must each be in "
                          f"{principal.describe()}", path)  # fmt: skip
    if eig[0] + eig[1] < eig[2] * (1.0 - 1e-6):
        raise PresetError(
            f"principal moments {', '.join(f'{e:.4g}' for e in eig)} kg m^2 break the rigid-body "
            f"triangle inequality (the two smaller must add up to at least the largest)",
            path,
        )
    return J


#: a key that can stand bare in a field path: anything else is written ``["..."]``
_BARE_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def child_path(path: str, key) -> str:
    """The field path of ``key`` under ``path``: ``vehicle.mass``, or ``vehicle["ma.ss"]``.

    A key that is not a plain name (a dot, a bracket, a space, a number, any other
    character) is quoted, so the path reads back to the same key and no key can pose as
    a deeper field (:func:`nrotor_core.yamlio.line_of` reads both forms).
    """
    if isinstance(key, str) and _BARE_KEY.fullmatch(key):
        return f"{path}.{key}" if path else key
    return f"{path}[{json.dumps(str(key), ensure_ascii=False)}]"


def reject_unknown(mapping: dict, allowed, path: str) -> None:
    """Raise for the first key of ``mapping`` not in ``allowed``, suggesting the nearest."""
    for key in mapping:
        if key not in allowed:
            where = child_path(path, key)
            close = difflib.get_close_matches(str(key), [str(a) for a in allowed], n=1, cutoff=0.6)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise PresetError(f"unknown key '{key}'{hint} (allowed: {', '.join(sorted(allowed))})", where)
