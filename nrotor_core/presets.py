"""YAML presets: loading, validation with field paths and line numbers, and writing.

Format version 1 (documented in ``presets/README.md``)::

    name: Crazyflie 2.1 (x)
    version: 1                 # optional
    description: ...           # optional
    vehicle:
      mass: 0.032              # kg
      gravity: 9.81            # optional, m/s^2
      inertia: [1.66e-5, 1.66e-5, 2.93e-5]   # kg m^2, or a 3x3 list
      cog_offset: [0.0, 0.0]   # optional, m
      body_drag: [0.0, 0.0, 0.0]   # optional, N s^2/m^2
      motor_time_constant: 0.0 # optional, s
      rotors:
        - {x: 0.0325, y: -0.0325, c: -0.006, thrust_min: 0.0, thrust_max: 0.15, efficiency: 1.0}

Files are read with a safe loader only (no YAML tags that build objects);
duplicate keys, unknown keys (with a did-you-mean suggestion), wrong types,
non-finite numbers and out-of-range values are errors that name the field
path and its line.
"""

from __future__ import annotations

import dataclasses
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .control.config import ControllerConfig, controller_from_dict, controller_vehicle
from .errors import NRotorError, PresetError
from .estimation import EstimationConfig, estimation_from_dict
from .references import Reference, reference_from_dict
from .scenario import Event, scenario_from_dict
from .simulation import SimulationConfig, simulation_from_dict
from .validation import describe_value, reject_unknown
from .vehicle import Rotor, Vehicle

FORMAT_VERSION = 1
#: Largest preset file accepted [bytes].
MAX_PRESET_BYTES = 1 << 20

TOP_LEVEL_KEYS = ("name", "version", "description", "vehicle", "controller", "reference", "simulation", "estimation",
                  "scenario")  # fmt: skip
VEHICLE_KEYS = ("mass", "gravity", "inertia", "cog_offset", "body_drag", "motor_time_constant", "rotors")
VEHICLE_REQUIRED = ("mass", "inertia", "rotors")
ROTOR_KEYS = ("x", "y", "c", "thrust_min", "thrust_max", "efficiency")
ROTOR_REQUIRED = ("x", "y", "c", "thrust_max")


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

    @property
    def vehicle_for_controller(self) -> Vehicle:
        """What the controller believes about the vehicle ("_for_controller", sec. 3.1.3)."""
        return controller_vehicle(self.vehicle, self.controller)

    def replace(self, **changes) -> "Preset":
        """A copy with some parts changed (vehicle, controller, reference, simulation, name...)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """Plain data in the preset format; :func:`preset_from_dict` reads it back unchanged."""
        out = {"name": self.name, "version": self.version}
        if self.description:
            out["description"] = self.description
        out["vehicle"] = self.vehicle.to_dict()
        out["controller"] = self.controller.to_dict()
        out["reference"] = self.reference.to_dict()
        out["simulation"] = self.simulation.to_dict()
        out["estimation"] = self.estimation.to_dict()
        if self.scenario:
            out["scenario"] = [e.to_dict() for e in self.scenario]
        return out

    def __eq__(self, other):
        return isinstance(other, Preset) and self.to_dict() == other.to_dict()

    __hash__ = None


# ---------------------------------------------------------------- YAML layer
class _LineDict(dict):
    """A mapping that remembers the line of each key."""

    lines: dict


class _LineList(list):
    """A sequence that remembers the line of each item."""

    lines: list


class _Loader(yaml.SafeLoader):
    """Safe loader that records lines, rejects duplicate keys and reads ``1e-5`` as a float."""


def _construct_mapping(loader, node):
    loader.flatten_mapping(node)
    out = _LineDict()
    out.lines = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise PresetError("a mapping key must be plain text", line=key_node.start_mark.line + 1) from None
        out[key] = loader.construct_object(value_node, deep=True)
        out.lines[key] = key_node.start_mark.line + 1
    return out


def _construct_sequence(loader, node):
    out = _LineList(loader.construct_object(child, deep=True) for child in node.value)
    out.lines = [child.start_mark.line + 1 for child in node.value]
    return out


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)
_EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+0123456789"))


class _Dumper(yaml.SafeDumper):
    """Safe dumper that knows ``1e-5`` is a float too, so it quotes text such as ``'0E0'``."""


_Dumper.add_implicit_resolver("tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+0123456789"))


#: most YAML nodes a preset may expand to, counting every alias at each use (a shipped
#: preset has a few hundred): refuses "billion laughs" alias bombs in linear time
MAX_EXPANDED_NODES = 100_000
#: longest number literal [characters]; Python refuses ints over 4300 digits with ValueError
MAX_NUMBER_CHARS = 100
_SURROGATE = re.compile("[\ud800-\udfff]")


def _check_nodes(root, path=""):
    """Check the composed YAML before anything is built (errors name the field path and line).

    Rejects a key given twice in one mapping, a number literal longer than
    :data:`MAX_NUMBER_CHARS`, text with lone UTF-16 surrogates (not encodable: a dashboard
    could not send it to a browser), and documents whose aliases expand to more than
    :data:`MAX_EXPANDED_NODES` nodes. Each node is visited once, however often it is aliased.
    """
    size = {}  # id(node) -> nodes it expands to
    stack = [(root, path, False)]
    while stack:
        node, path, done = stack.pop()
        key = id(node)
        if done:
            children = _children(node)
            size[key] = 1 + sum(size[id(c)] for c, _ in children)
            if size[key] > MAX_EXPANDED_NODES:
                raise PresetError(f"the YAML expands to more than {MAX_EXPANDED_NODES} values (aliases used "
                                  "inside aliases?)", line=node.start_mark.line + 1)  # fmt: skip
            continue
        if key in size:
            continue
        size[key] = 0  # visiting; an alias cycle counts as 0 here and is refused by the constructor
        if isinstance(node, yaml.ScalarNode):
            _check_scalar(node, path)
            size[key] = 1
            continue
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _value in node.value:
                k = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
                mark = key_node.start_mark
                if k is not None and k in seen:
                    raise PresetError(
                        f"duplicate key '{k}' (first given on line {seen[k].line + 1}, column "
                        f"{seen[k].column + 1}; again at column {mark.column + 1})",
                        f"{path}.{k}" if path else str(k),
                        mark.line + 1,
                    )
                seen[k] = mark
        stack.append((node, path, True))
        stack.extend((c, p) + (False,) for c, p in _children(node, path) if id(c) not in size)


def _children(node, path=""):
    if isinstance(node, yaml.MappingNode):
        out = []
        for key_node, value_node in node.value:
            k = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
            where = f"{path}.{k}" if path else str(k)
            out += [(key_node, where), (value_node, where)]
        return out
    if isinstance(node, yaml.SequenceNode):
        return [(child, f"{path}[{i}]") for i, child in enumerate(node.value)]
    return []


def _check_scalar(node, path):
    line = node.start_mark.line + 1
    if node.tag.endswith((":int", ":float")) and len(node.value) > MAX_NUMBER_CHARS:
        raise PresetError(f"a number of {len(node.value)} characters; at most {MAX_NUMBER_CHARS} are accepted",
                          path or None, line)  # fmt: skip
    bad = _SURROGATE.search(node.value)
    if bad:
        raise PresetError(f"the text contains the lone surrogate U+{ord(bad.group()):04X}, which is not a "
                          "character; use the character itself (UTF-8)", path or None, line)  # fmt: skip


def parse_yaml(text: str | bytes):
    """Parse preset text safely; YAML errors become :class:`PresetError` with the line."""
    if isinstance(text, bytes):
        if len(text) > MAX_PRESET_BYTES:
            raise PresetError(f"the file is {len(text)} bytes; presets may be at most {MAX_PRESET_BYTES} bytes")
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as err:
            raise PresetError(f"the file is not UTF-8 text ({err.reason} at byte {err.start})") from None
    if len(text) > MAX_PRESET_BYTES:
        raise PresetError(f"the text is {len(text)} characters; presets may be at most {MAX_PRESET_BYTES}")
    try:
        loader = _Loader(text)
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            _check_nodes(node)
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except RecursionError:
        raise PresetError(f"the YAML is nested too deeply (more than {sys.getrecursionlimit() // 4} levels)") from None
    except yaml.constructor.ConstructorError as err:
        line = err.problem_mark.line + 1 if err.problem_mark else None
        raise PresetError(f"YAML tags that construct objects are not allowed ({err.problem})", line=line) from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        line = mark.line + 1 if mark else None
        problem = getattr(err, "problem", None) or str(err)
        raise PresetError(f"not valid YAML: {problem}", line=line) from None


_PATH_TOKEN = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def line_of(tree, path: str) -> int | None:
    """The YAML line of ``path`` (e.g. ``vehicle.rotors[2].x``) in a parsed tree, or of its nearest parent."""
    line = None
    node = tree
    for name, index in _PATH_TOKEN.findall(path or ""):
        key = name if name else int(index)
        if isinstance(node, _LineDict) and key in node:
            line = node.lines[key]
            node = node[key]
        elif isinstance(node, _LineList) and isinstance(key, int) and key < len(node):
            line = node.lines[key]
            node = node[key]
        else:
            break
    return line


# ---------------------------------------------------------- dict <-> objects
def _require_mapping(value, path):
    if not isinstance(value, dict):
        raise PresetError(f"must be a mapping of fields, got {describe_value(value)}", path or None)
    return value


def _require(mapping, keys, path):
    for k in keys:
        if k not in mapping:
            raise PresetError(f"missing required field '{k}'", f"{path}.{k}" if path else k)


def vehicle_from_dict(data, path: str = "vehicle") -> Vehicle:
    """A :class:`Vehicle` from the plain data of a preset's ``vehicle:`` section."""
    data = _require_mapping(data, path)
    reject_unknown(data, VEHICLE_KEYS, path)
    _require(data, VEHICLE_REQUIRED, path)
    rotors_data = data["rotors"]
    if not isinstance(rotors_data, list) or not rotors_data:
        raise PresetError(f"must be a list of at least one rotor, got {rotors_data!r:.60}", f"{path}.rotors")
    rotors = []
    for i, r in enumerate(rotors_data):
        rpath = f"{path}.rotors[{i}]"
        r = _require_mapping(r, rpath)
        reject_unknown(r, ROTOR_KEYS, rpath)
        _require(r, ROTOR_REQUIRED, rpath)
        rotors.append(Rotor(**{k: r[k] for k in ROTOR_KEYS if k in r}))
    kwargs = {k: data[k] for k in VEHICLE_KEYS if k in data and k != "rotors"}
    try:
        return Vehicle(rotors=tuple(rotors), **kwargs)
    except PresetError as err:  # Vehicle names its fields vehicle.*; say where they really are
        if path != "vehicle" and err.path and err.path.startswith("vehicle"):
            raise PresetError(err.detail, path + err.path[len("vehicle") :]) from None
        raise


def preset_from_dict(data, *, source: str | None = None, flyable: bool = True, check_scenario: bool = True) -> Preset:
    """Validate plain data (as parsed from YAML) into a :class:`Preset`.

    With ``check_scenario`` each scenario event is applied, in time order, to the
    configuration the previous ones left (:func:`check_scenario_chain`), so an event that
    would be refused when it fires is reported now, with its path and line.

    ``flyable=False`` skips :func:`check_flyable` (hover and full actuation), for tools
    that analyse why a layout cannot fly (``nrotor layout``); nothing may fly such a preset.

    Raises
    ------
    PresetError
        Naming the field path, and its line when ``data`` came from
        :func:`parse_yaml`.
    """
    try:
        preset = _preset_from_dict(data, source, flyable)
        if check_scenario and flyable:
            check_scenario_chain(preset, data.get("scenario"))
        return preset
    except PresetError as err:
        if err.line is None and err.path:
            raise PresetError(err.detail, err.path, line_of(data, err.path)) from None
        raise


def _preset_from_dict(data, source, flyable=True):
    if data is None:
        raise PresetError("the preset is empty")
    data = _require_mapping(data, "")
    version = data.get("version", FORMAT_VERSION)
    if isinstance(version, bool) or not isinstance(version, int):
        raise PresetError(f"must be the integer {FORMAT_VERSION}, got {version!r}", "version")
    if version != FORMAT_VERSION:
        raise PresetError(
            f"this preset is written in format version {version}, but this nrotor-lab reads version "
            f"{FORMAT_VERSION}; "
            + ("upgrade nrotor-lab to load it" if version > FORMAT_VERSION else "set 'version: 1' and check its fields"),
            "version",
        )
    reject_unknown(data, TOP_LEVEL_KEYS, "")
    _require(data, ("name", "vehicle"), "")
    name = data["name"]
    if not isinstance(name, str) or not name.strip() or len(name) > 200:
        raise PresetError(f"must be a non-empty text of at most 200 characters, got {name!r:.60}", "name")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise PresetError("must be text", "description")
    vehicle = vehicle_from_dict(data["vehicle"])
    controller = controller_from_dict(data.get("controller"))
    reference = reference_from_dict(data.get("reference"))
    simulation = simulation_from_dict(data.get("simulation"))
    estimation = estimation_from_dict(data.get("estimation"))
    scenario = scenario_from_dict(data.get("scenario"), n_rotors=vehicle.n_rotors)
    preset = Preset(name=name, vehicle=vehicle, description=description, version=version, source=source,
                    controller=controller, reference=reference, simulation=simulation, scenario=scenario,
                    estimation=estimation)  # fmt: skip
    if flyable:
        check_flyable(preset)
    return preset


def check_scenario_chain(preset: Preset, raw_events=None) -> None:
    """Apply every scenario event in time order; a refused one raises with its path
    ``scenario[i].<action>...`` (``i`` its position in the file, from ``raw_events``)."""
    from .scenario import apply_event

    order = sorted(range(len(raw_events)), key=lambda i: raw_events[i]["t"]) if raw_events else []
    current = preset
    for j, event in enumerate(preset.scenario):
        where = f"scenario[{order[j] if j < len(order) else j}].{event.kind}"
        try:
            current = apply_event(current, event)
        except PresetError as err:
            sub = err.path or ""
            suffix = sub[len(event.kind):] if event.kind in ("controller", "vehicle", "reference", "estimation") and \
                sub.startswith(event.kind) else ""
            raise PresetError(f"this event (t = {event.t:g} s) cannot be applied: {err.detail}",
                              where + suffix) from None  # fmt: skip


def check_flyable(preset: Preset) -> None:
    """The controller's model must be able to hover (its trim is the feed-forward, eq. 4.9),
    and the layout must actuate thrust and all three torques: ``M_layout`` of eq. 2.17 of
    full rank, counting every rotor whatever its efficiency (a failed rotor is a state of
    the flight, a missing torque a fault of the design)."""
    from .actuators import actuation_report
    from .trim import trim

    vc = controller_vehicle(preset.vehicle, preset.controller)
    try:
        trim(vc)
    except NRotorError as err:
        path = "controller.model" if preset.controller.model else "vehicle"
        raise PresetError(f"the controller's model cannot hover, so it has no feed-forward: {err}", path) from None
    report = actuation_report(preset.vehicle)
    if not report.full_rank:
        raise PresetError(f"the rotor layout cannot be controlled: M_layout (eq. 2.17) has rank {report.rank} "
                          f"of 4; {'; '.join(report.missing)}", "vehicle")  # fmt: skip


def parse_preset(text: str | bytes, *, source: str | None = None, flyable: bool = True) -> Preset:
    """A :class:`Preset` from YAML text (e.g. an upload); ``flyable`` as in :func:`preset_from_dict`."""
    return preset_from_dict(parse_yaml(text), source=source, flyable=flyable)


def load_preset(path, *, flyable: bool = True) -> Preset:
    """Load and validate a preset file (``flyable`` as in :func:`preset_from_dict`).

    Raises
    ------
    PresetError
        The file cannot be read, is not valid YAML, or a field is invalid; the
        message starts with the file name and names the field and line.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_PRESET_BYTES:
            raise PresetError(f"the file is {size} bytes; presets may be at most {MAX_PRESET_BYTES}", source=str(p))
        data = p.read_bytes()
    except OSError as err:
        raise PresetError(f"cannot read the preset ({err.strerror})", source=str(p)) from None
    try:
        return parse_preset(data, source=str(p), flyable=flyable)
    except PresetError as err:
        raise PresetError(err.detail, err.path, err.line, source=str(p)) from None


def dump_preset(preset: Preset) -> str:
    """YAML text of a preset; :func:`parse_preset` reads it back to an equal preset."""
    return yaml.dump(preset.to_dict(), Dumper=_Dumper, sort_keys=False, default_flow_style=None, width=100)
