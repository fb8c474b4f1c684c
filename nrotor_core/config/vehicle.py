"""The preset's ``vehicle:`` section: rigid body, rotors and their actuators (sec. 2.1, 2.2).

A :class:`Vehicle` describes either the simulated vehicle (the script's
"_true" parameters) or what a controller believes about it ("_for_controller");
both use this one type. Instances are immutable and validated on
construction; derive changed copies with :meth:`Vehicle.replace` and
:meth:`Vehicle.with_rotor`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import PresetError
from ..validation import (
    LIMITS,
    MAX_ROTORS,
    Limit,
    check_inertia,
    check_number,
    check_vector,
    describe_value,
    reject_unknown,
)  # fmt: skip

VEHICLE_KEYS = ("mass", "gravity", "inertia", "cog_offset", "body_drag", "motor_time_constant", "rotors")
VEHICLE_REQUIRED = ("mass", "inertia", "rotors")
ROTOR_KEYS = ("x", "y", "c", "thrust_min", "thrust_max", "efficiency", "direction")
ROTOR_REQUIRED = ("x", "y", "c", "thrust_max")
#: the thrust direction of the script's rotors (sec. 2.1 ii): along +z of the body frame
UP = (0.0, 0.0, 1.0)
#: each component of a rotor's ``direction`` (normalised to unit length afterwards)
DIRECTION_COMPONENT = Limit(-1.0, 1.0, "")
#: shortest ``direction`` accepted before normalising: anything shorter has no direction to speak of
DIRECTION_MIN_NORM = 1.0e-3
#: a direction this close to unit length is kept as it is (normalising it again could move the
#: last bit, and a vehicle copied through its dict form must be the same bit for bit)
_UNIT_TOLERANCE = 1.0e-12


def normalised_direction(value, path: str = "rotor.direction") -> tuple[float, float, float]:
    """A rotor's thrust direction as a unit vector in the body frame, checked.

    Three finite numbers, each in [-1, 1], not (nearly) the zero vector; normalised to unit
    length unless already unit to 1e-12 (so normalising twice changes nothing).

    Raises
    ------
    PresetError
        Naming ``path`` (``vehicle.rotors[2].direction``).
    """
    d = check_vector(value, path, 3, DIRECTION_COMPONENT)
    norm = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if norm < DIRECTION_MIN_NORM:
        raise PresetError(f"must be a direction, not (nearly) the zero vector: got length {norm:.3g} (at least "
                          f"{DIRECTION_MIN_NORM:g}; it is normalised to unit length)", path)  # fmt: skip
    if abs(norm - 1.0) <= _UNIT_TOLERANCE:
        return d
    return (d[0] / norm, d[1] / norm, d[2] / norm)


def tilt_direction(about_x: float, about_y: float) -> tuple[float, float, float]:
    """The unit thrust direction of a rotor tilted from +z by ``about_x`` about the body x axis,
    then by ``about_y`` about the body y axis [rad]: ``R_y(about_y) R_x(about_x) e_z``.

    ``tilt_direction(a, 0) = (0, -sin a, cos a)`` (a positive angle about x tips the thrust
    towards -y, right-hand rule); ``tilt_direction(0, b) = (sin b, 0, cos b)``.
    """
    sa, ca = math.sin(about_x), math.cos(about_x)
    sb, cb = math.sin(about_y), math.cos(about_y)
    return (sb * ca, -sa, cb * ca)


@dataclass(frozen=True)
class Rotor:
    """One propeller: position, spin, thrust limits and thrust direction.

    Parameters
    ----------
    x, y : float
        Position of the rotor axis in the body frame, relative to the
        vehicle's geometric centre [m].
    c : float
        Torque-to-thrust ratio ``tau_i = c_i f_i`` [m]; its sign is the spin
        direction (sec. 2.2).
    thrust_max : float
        Largest thrust the rotor can be commanded [N].
    thrust_min : float, default 0
        Smallest thrust [N].
    efficiency : float in [0, 1], default 1
        Produced thrust and drag torque are ``efficiency`` times the command:
        1 is a healthy propeller, 0 a failed one.
    direction : (float, float, float), default (0, 0, 1)
        The rotor's axis: the unit vector ``d_i`` in the body frame along which its thrust
        ``f_i d_i`` acts (normalised on construction; each component in [-1, 1]). The script's
        vehicles have every rotor along +z (sec. 2.1 ii); a tilted one generalises eq. 2.4 to
        the thrust force ``sum f_i d_i`` and eq. 2.8 to the torque ``sum f_i (r_i x d_i + c_i
        d_i)``: the drag torque ``c_i f_i`` acts about the rotor's own axis (see
        :func:`nrotor_core.actuators.wrench_matrix`).
    """

    x: float
    y: float
    c: float
    thrust_max: float
    thrust_min: float = 0.0
    efficiency: float = 1.0
    direction: tuple[float, float, float] = UP

    def validated(self, path: str = "rotor") -> Rotor:
        values = {
            name: check_number(getattr(self, name), f"{path}.{name}", LIMITS[f"rotor.{name}"])
            for name in ("x", "y", "c", "thrust_min", "thrust_max", "efficiency")
        }
        if values["thrust_max"] <= values["thrust_min"]:
            raise PresetError(
                f"must be greater than thrust_min ({values['thrust_min']:g} N), got {values['thrust_max']:g} N",
                f"{path}.thrust_max",
            )
        values["direction"] = normalised_direction(self.direction, f"{path}.direction")
        return Rotor(**values)

    @property
    def failed(self) -> bool:
        return self.efficiency == 0.0

    @property
    def tilted(self) -> bool:
        """Whether the thrust direction is anything but +z of the body frame."""
        return tuple(self.direction) != UP

    @property
    def tilt(self) -> float:
        """Angle between the thrust direction and +z of the body frame [rad]."""
        return math.acos(max(-1.0, min(1.0, float(self.direction[2]))))

    def to_dict(self) -> dict:
        """Plain-data form, as in a preset; ``direction`` only when it is not +z (the format's default)."""
        out = {name: getattr(self, name) for name in ("x", "y", "c", "thrust_max", "thrust_min", "efficiency")}
        if self.tilted:
            out["direction"] = list(self.direction)
        return out


@dataclass(frozen=True, eq=False)
class Vehicle:
    """Rigid body with N >= 1 rotors in one plane (sec. 2.1).

    Parameters
    ----------
    mass : float
        ``m`` [kg].
    inertia : array_like
        ``J`` about the CoG in body axes [kg m^2]: 3 principal values or a
        symmetric positive-definite 3x3 matrix. Stored as 3x3.
    rotors : sequence of Rotor
    gravity : float, default 9.81
        ``g`` [m/s^2].
    cog_offset : (float, float), default (0, 0)
        Position of the centre of gravity relative to the geometric centre in
        the body x-y plane [m]. The body frame sits at the CoG (sec. 2.1), so
        every rotor's lever arm is its position minus this offset.
    body_drag : (float, float, float), default (0, 0, 0)
        ``(c_d,x, c_d,y, c_d,z)`` [N s^2/m^2]: the body drag force of eq. 2.4,
        ``-c_d,j v_j |v_j|`` on the body-frame velocity.
    motor_time_constant : float, default 0
        First-order lag from commanded to produced thrust [s]; 0 means the
        thrust follows the command at once.

    Raises
    ------
    PresetError
        Any field out of its range (see :data:`nrotor_core.validation.LIMITS`).
    """

    mass: float
    inertia: np.ndarray
    rotors: tuple[Rotor, ...]
    gravity: float = 9.81
    cog_offset: tuple[float, float] = (0.0, 0.0)
    body_drag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    motor_time_constant: float = 0.0
    _arrays: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "mass", check_number(self.mass, "vehicle.mass", LIMITS["vehicle.mass"]))
        set_(self, "gravity", check_number(self.gravity, "vehicle.gravity", LIMITS["vehicle.gravity"]))
        J = check_inertia(self.inertia)
        J.setflags(write=False)
        set_(self, "inertia", J)
        set_(self, "cog_offset", check_vector(self.cog_offset, "vehicle.cog_offset", 2, LIMITS["vehicle.cog_offset"]))
        set_(self, "body_drag", check_vector(self.body_drag, "vehicle.body_drag", 3, LIMITS["vehicle.body_drag"]))
        set_(
            self,
            "motor_time_constant",
            check_number(
                self.motor_time_constant, "vehicle.motor_time_constant", LIMITS["vehicle.motor_time_constant"]
            ),
        )
        rotors = self.rotors
        if isinstance(rotors, Rotor) or not hasattr(rotors, "__len__") or len(rotors) < 1:
            raise PresetError("must be a list of at least one rotor", "vehicle.rotors")
        if len(rotors) > MAX_ROTORS:
            raise PresetError(f"at most {MAX_ROTORS} rotors are supported, got {len(rotors)}", "vehicle.rotors")
        checked = []
        for i, r in enumerate(rotors):
            if not isinstance(r, Rotor):
                raise PresetError(f"must be a Rotor, got {type(r).__name__}", f"vehicle.rotors[{i}]")
            checked.append(r.validated(f"vehicle.rotors[{i}]"))
        set_(self, "rotors", tuple(checked))
        set_(self, "_arrays", None)

    # ----------------------------------------------------------------- views
    @property
    def n_rotors(self) -> int:
        """``N``, the number of rotors."""
        return len(self.rotors)

    @property
    def weight(self) -> float:
        """``m g`` [N], the total thrust hover needs (eq. 4.1)."""
        return self.mass * self.gravity

    def _column(self, name: str) -> np.ndarray:
        return np.array([getattr(r, name) for r in self.rotors], dtype=float)

    @property
    def positions(self) -> np.ndarray:
        """(N, 2) rotor positions relative to the geometric centre [m]."""
        return np.column_stack([self._column("x"), self._column("y")])

    @property
    def lever_arms(self) -> np.ndarray:
        """(N, 2) rotor positions ``(x_i, y_i)`` relative to the CoG [m], as used in eq. 2.8 and 2.17."""
        return self.positions - np.asarray(self.cog_offset)

    @property
    def torque_ratios(self) -> np.ndarray:
        """(N,) the ``c_i`` of ``tau_i = c_i f_i`` [m]."""
        return self._column("c")

    @property
    def thrust_min(self) -> np.ndarray:
        return self._column("thrust_min")

    @property
    def thrust_max(self) -> np.ndarray:
        return self._column("thrust_max")

    @property
    def efficiency(self) -> np.ndarray:
        return self._column("efficiency")

    @property
    def directions(self) -> np.ndarray:
        """(N, 3) unit thrust directions ``d_i`` in the body frame (rows ``(0, 0, 1)`` when untilted)."""
        return np.array([r.direction for r in self.rotors], dtype=float)

    @property
    def tilted(self) -> bool:
        """Whether any rotor's thrust is not along +z of the body frame (sec. 2.1 ii relaxed, 2.6.4 d)."""
        return any(r.tilted for r in self.rotors)

    @property
    def inertia_inv(self) -> np.ndarray:
        return np.linalg.inv(self.inertia)

    def plant_arrays(self):
        """``(body, J, J_inv, rotors)``: the arrays the Numba kernels take (see :mod:`nrotor_core.kernels.plant`).

        ``rotors`` has the columns ``R_*`` of the plant kernel: ``[x, y, c, thrust_min, thrust_max,
        efficiency]`` (lever arm about the CoG), then the rotor's unit wrench per newton of thrust,
        ``[d (3), r x d + c d (3)]`` (eq. 2.4 and 2.8 generalised; ``[0, 0, 1, y, -x, c]`` for a
        rotor along +z, written as exactly those numbers).
        """
        if self._arrays is None:
            body = np.array([self.mass, self.gravity, *self.body_drag, self.motor_time_constant], dtype=float)
            arms = self.lever_arms
            rotors = np.column_stack(
                [arms[:, 0], arms[:, 1], self.torque_ratios, self.thrust_min, self.thrust_max, self.efficiency,
                 unit_wrenches(self).T]
            )  # fmt: skip
            J = np.array(self.inertia, dtype=float)
            arrays = (body, J, np.linalg.inv(J), np.ascontiguousarray(rotors))
            for a in arrays:
                a.setflags(write=False)
            object.__setattr__(self, "_arrays", arrays)
        return self._arrays

    # --------------------------------------------------------------- changes
    def replace(self, **changes) -> Vehicle:
        """A validated copy with some fields changed (``rotors`` must then be a full list)."""
        return dataclasses.replace(self, **changes)

    def with_rotor(self, index: int, **changes) -> Vehicle:
        """A copy with rotor ``index`` changed, e.g. ``with_rotor(2, efficiency=0.0)``.

        ``index`` is a Python index into :attr:`rotors`, from 0 (``with_rotor(2)`` changes
        the rotor people call rotor 3: the CLI, the dashboard and scenario events number
        rotors from 1, as the course does).
        """
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < self.n_rotors:
            raise PresetError(f"rotor index (0-based) must be an integer in [0, {self.n_rotors - 1}] (rotor numbers "
                              f"1 to {self.n_rotors}), got {index!r}", "vehicle.rotors")  # fmt: skip
        rotors = list(self.rotors)
        rotors[index] = dataclasses.replace(rotors[index], **changes)
        return self.replace(rotors=tuple(rotors))

    def to_dict(self) -> dict:
        """Plain-data form, as written to a preset's ``vehicle:`` section."""
        J = self.inertia
        inertia = [float(v) for v in np.diag(J)] if np.count_nonzero(J - np.diag(np.diag(J))) == 0 else J.tolist()
        return {
            "mass": self.mass,
            "gravity": self.gravity,
            "inertia": inertia,
            "cog_offset": list(self.cog_offset),
            "body_drag": list(self.body_drag),
            "motor_time_constant": self.motor_time_constant,
            "rotors": [r.to_dict() for r in self.rotors],
        }

    def __eq__(self, other):
        return isinstance(other, Vehicle) and self.to_dict() == other.to_dict()

    __hash__ = None


def unit_wrenches(vehicle: Vehicle) -> np.ndarray:
    """(6, N): per rotor, the body-frame force and torque about the CoG of one newton of its thrust.

    Column ``i`` is ``[d_i, r_i x d_i + c_i d_i]`` with ``d_i`` the rotor's unit direction and
    ``r_i = (x_i, y_i, 0)`` its lever arm about the CoG (the rotors sit in the body's x-y plane,
    sec. 2.1 i): the thrust ``f_i d_i`` acts at ``r_i`` (moment ``r_i x f_i d_i``) and the drag
    torque ``c_i f_i`` acts about the rotor's own axis (sec. 2.2). For a rotor along +z this is
    ``[0, 0, 1, y_i, -x_i, c_i]``, eq. 2.16's column; those entries are written exactly (no
    arithmetic), so an untilted vehicle's numbers are today's bit for bit.
    """
    arms = vehicle.lever_arms
    out = np.empty((6, vehicle.n_rotors))
    for i, r in enumerate(vehicle.rotors):
        x, y = float(arms[i, 0]), float(arms[i, 1])
        if not r.tilted:
            out[:, i] = (0.0, 0.0, 1.0, y, -x, r.c)
            continue
        dx, dy, dz = r.direction
        out[:, i] = (dx, dy, dz, y * dz + r.c * dx, -x * dz + r.c * dy, x * dy - y * dx + r.c * dz)
    return out


# ------------------------------------------------------------------ parsing
def require_mapping(value, path):
    """``value`` if it is a mapping, else :class:`PresetError` at ``path``."""
    if not isinstance(value, dict):
        raise PresetError(f"must be a mapping of fields, got {describe_value(value)}", path or None)
    return value


def require_keys(mapping, keys, path):
    """:class:`PresetError` for the first of ``keys`` missing from ``mapping``."""
    for k in keys:
        if k not in mapping:
            raise PresetError(f"missing required field '{k}'", f"{path}.{k}" if path else k)


def vehicle_from_dict(data, path: str = "vehicle") -> Vehicle:
    """A :class:`Vehicle` from the plain data of a preset's ``vehicle:`` section."""
    data = require_mapping(data, path)
    reject_unknown(data, VEHICLE_KEYS, path)
    require_keys(data, VEHICLE_REQUIRED, path)
    rotors_data = data["rotors"]
    if not isinstance(rotors_data, list) or not rotors_data:
        raise PresetError(f"must be a list of at least one rotor, got {rotors_data!r:.60}", f"{path}.rotors")
    rotors = []
    for i, r in enumerate(rotors_data):
        rpath = f"{path}.rotors[{i}]"
        r = require_mapping(r, rpath)
        reject_unknown(r, ROTOR_KEYS, rpath)
        require_keys(r, ROTOR_REQUIRED, rpath)
        rotors.append(Rotor(**{k: r[k] for k in ROTOR_KEYS if k in r}))
    kwargs = {k: data[k] for k in VEHICLE_KEYS if k in data and k != "rotors"}
    try:
        return Vehicle(rotors=tuple(rotors), **kwargs)
    except PresetError as err:  # Vehicle names its fields vehicle.*; say where they really are
        if path != "vehicle" and err.path and err.path.startswith("vehicle"):
            raise PresetError(err.detail, path + err.path[len("vehicle") :]) from None
        raise
