"""The preset aggregate: one object holding every section, and the checks on the whole.

A :class:`Preset` is built from plain data by :func:`build_preset`, which checks each
section with its schema (:mod:`nrotor_core.config`) and the preset as a whole
(:func:`check_flyable`). Whether the scenario's events can be applied in turn is a
question of the change language (:func:`nrotor_core.changes.validate`, which is what
:func:`nrotor_core.presets.preset_from_dict` calls); the format is in ``presets/README.md``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from .actuators import actuation_report
from .config.controller import ControllerConfig, controller_from_dict
from .config.estimation import EstimationConfig, estimation_from_dict
from .config.reference import Reference, reference_from_dict
from .config.requirements import Requirements, requirements_from_dict
from .config.scenario import Event, scenario_from_dict
from .config.simulation import SimulationConfig, simulation_from_dict
from .config.vehicle import Vehicle, require_keys, require_mapping, vehicle_from_dict
from .errors import NRotorError, PresetError
from .trim import trim
from .validation import FLIGHT_GRAVITY, Limit, check_number, check_vector, reject_unknown

FORMAT_VERSION = 1
TOP_LEVEL_KEYS = ("name", "version", "description", "vehicle", "controller", "reference", "simulation", "estimation",
                  "requirements", "scenario")  # fmt: skip
MAX_NAME_CHARS = 200


def controller_vehicle(true_vehicle, config: ControllerConfig, path="controller.model"):
    """The controller's belief: the true vehicle with ``config.model`` overrides (the
    "_for_controller" vehicle of the course; two sections meet here, so it lives with the aggregate).

    ``model.efficiency`` (a list, one per rotor) sets the efficiencies the
    controller believes in; ``model.rotors`` replaces the whole rotor list, which must
    hold as many rotors as the true vehicle (the controller commands each of its rotors).
    """
    base = true_vehicle.to_dict()
    overrides = dict(config.model)
    eff = overrides.pop("efficiency", None)
    base.update(overrides)
    veh = vehicle_from_dict(base, path)
    if veh.n_rotors != true_vehicle.n_rotors:
        raise PresetError(f"the controller's model has {veh.n_rotors} rotors but the vehicle has "
                          f"{true_vehicle.n_rotors}: the controller commands each rotor of the vehicle, so the "
                          "counts must be equal", f"{path}.rotors")  # fmt: skip
    if eff is not None:
        values = check_vector(eff, f"{path}.efficiency", veh.n_rotors, Limit(0.0, 1.0, ""))
        for i, e in enumerate(values):
            veh = veh.with_rotor(i, efficiency=e)
    return veh


@dataclass(frozen=True, eq=False)
class Preset:
    """A validated preset.

    Attributes
    ----------
    name : str
    vehicle : Vehicle
        The simulated ("_true") vehicle.
    description : str
    version : int
        Format version the file was written in.
    source : str or None
        Where it was loaded from.
    controller, reference, simulation, estimation, requirements
        The sections of the same name (:mod:`nrotor_core.config`).
    scenario : tuple of Event
        The timed events, sorted by time.
    """

    name: str
    vehicle: Vehicle
    description: str = ""
    version: int = FORMAT_VERSION
    source: str | None = field(default=None, compare=False)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    reference: Reference = field(default_factory=Reference)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    scenario: tuple[Event, ...] = ()
    estimation: EstimationConfig = field(default_factory=EstimationConfig)
    requirements: Requirements = field(default_factory=Requirements)

    @property
    def vehicle_for_controller(self) -> Vehicle:
        """What the controller believes about the vehicle ("_for_controller", sec. 3.1.3)."""
        return controller_vehicle(self.vehicle, self.controller)

    def replace(self, **changes) -> Preset:
        """A copy with some parts changed (vehicle, controller, reference, simulation, name...).

        Where the vehicle, the controller or the scenario changes, the copy is checked to
        agree on the rotor count (:func:`check_rotor_counts`), so no preset the kernels could be
        handed has arrays of different sizes; the other checks of :func:`build_preset` are
        the caller's (``nc.validate`` runs them all).

        Raises
        ------
        PresetError
            Naming the field whose rotor count disagrees with the vehicle's.
        """
        new = dataclasses.replace(self, **changes)
        if changes.keys() & {"vehicle", "controller", "scenario"}:
            check_rotor_counts(new)
        return new

    def to_dict(self) -> dict:
        """Plain data in the preset format; :func:`build_preset` reads it back unchanged."""
        out = {"name": self.name, "version": self.version}
        if self.description:
            out["description"] = self.description
        out["vehicle"] = self.vehicle.to_dict()
        out["controller"] = self.controller.to_dict()
        out["reference"] = self.reference.to_dict()
        out["simulation"] = self.simulation.to_dict()
        out["estimation"] = self.estimation.to_dict()
        out["requirements"] = self.requirements.to_dict()
        if self.scenario:
            out["scenario"] = [e.to_dict() for e in self.scenario]
        return out

    def __eq__(self, other):
        return isinstance(other, Preset) and self.to_dict() == other.to_dict()

    __hash__ = None


def build_preset(data, *, source: str | None = None, flyable: bool = True) -> Preset:
    """A :class:`Preset` from plain data: every section checked by its schema, then
    :func:`check_flyable` unless ``flyable=False``. Scenario events are not applied here.

    Raises
    ------
    PresetError
        Naming the field path (without a line: :func:`nrotor_core.changes.validate` adds it).
    """
    if data is None:
        raise PresetError("the preset is empty")
    data = require_mapping(data, "")
    version = data.get("version", FORMAT_VERSION)
    if isinstance(version, bool) or not isinstance(version, int):
        raise PresetError(f"must be the integer {FORMAT_VERSION}, got {version!r:.40}", "version")
    if version != FORMAT_VERSION:
        raise PresetError(
            f"this preset is written in format version {version}, but this nrotor-lab reads version "
            f"{FORMAT_VERSION}; "
            + (
                "upgrade nrotor-lab to load it" if version > FORMAT_VERSION else "set 'version: 1' and check its fields"
            ),
            "version",
        )
    reject_unknown(data, TOP_LEVEL_KEYS, "")
    require_keys(data, ("name", "vehicle"), "")
    name = data["name"]
    if not isinstance(name, str) or not name.strip() or len(name) > MAX_NAME_CHARS:
        raise PresetError(f"must be a non-empty text of at most {MAX_NAME_CHARS} characters, got {name!r:.60}",
                          "name")  # fmt: skip
    description = data.get("description", "")
    if not isinstance(description, str):
        raise PresetError("must be text", "description")
    vehicle = vehicle_from_dict(data["vehicle"])
    preset = Preset(
        name=name, vehicle=vehicle, description=description, version=version, source=source,
        controller=controller_from_dict(data.get("controller")),
        reference=reference_from_dict(data.get("reference")),
        simulation=simulation_from_dict(data.get("simulation")),
        scenario=scenario_from_dict(data.get("scenario"), n_rotors=vehicle.n_rotors),
        estimation=estimation_from_dict(data.get("estimation")),
        requirements=requirements_from_dict(data.get("requirements")),
    )  # fmt: skip
    if flyable:
        check_flyable(preset)
    return preset


def check_rotor_counts(preset: Preset) -> None:
    """The controller's model (:func:`controller_vehicle`: its rotor list, its efficiencies) and
    every scenario event that names a rotor agree with the vehicle's rotor count."""
    controller_vehicle(preset.vehicle, preset.controller)
    scenario_from_dict([e.to_dict() for e in preset.scenario], n_rotors=preset.vehicle.n_rotors)


def check_flyable(preset: Preset) -> None:
    """What every flight needs: gravity (:data:`~nrotor_core.validation.FLIGHT_GRAVITY`, for the
    vehicle and the controller's model), the controller's model (with as many rotors as the vehicle,
    :func:`controller_vehicle`) can hover (its trim is the
    feed-forward, eq. 4.9), and the layout actuates thrust and all three torques:
    ``M_layout`` of eq. 2.17 of full rank, counting every rotor whatever its efficiency (a
    failed rotor is a state of the flight, a missing torque a fault of the design)."""
    check_number(preset.vehicle.gravity, "vehicle.gravity", FLIGHT_GRAVITY)
    vc = controller_vehicle(preset.vehicle, preset.controller)
    check_number(vc.gravity, "controller.model.gravity" if "gravity" in preset.controller.model else
                 "vehicle.gravity", FLIGHT_GRAVITY)  # fmt: skip
    try:
        trim(vc)
    except NRotorError as err:
        path = "controller.model" if preset.controller.model else "vehicle"
        raise PresetError(f"the controller's model cannot hover, so it has no feed-forward: {err}", path) from None
    report = actuation_report(preset.vehicle)
    if not report.full_rank:
        raise PresetError(f"the rotor layout cannot be controlled: M_layout (eq. 2.17) has rank {report.rank} "
                          f"of 4; {'; '.join(report.missing)}", "vehicle")  # fmt: skip
