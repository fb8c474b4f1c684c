"""Changing a configuration: one merge rule and one validator for every caller.

The engine (live changes), scenarios (timed events) and the dashboard all
describe a change as a nested dict in the preset format, e.g.
``{"controller": {"pid": {"position": {"x": {"kp": 8.0}}}}}``. It is merged
into the current configuration - mappings merge key by key, ``None``
deletes a key, :class:`Replace` (``{"model": Replace({})}``) replaces the field
whole, a mapping with integer keys updates those elements of a list
(``{"vehicle": {"rotors": {2: {"efficiency": 0.5}}}}``: the third rotor, 0-based
like every Python index; ``{"inertia": {0: {0: 1.7e-5}}}``), anything else (lists
included) replaces; in ``reference`` a channel signal of
another ``type`` (``step`` to ``sine``) replaces the old one whole, and
``waypoints`` and channel signals replace each other - and the result is
validated by :func:`nrotor_core.preset.build_preset` - exactly the rules a
preset file obeys. :func:`validate` is the one validator of whole presets (files,
uploads, the API): the schema, then every scenario event applied in turn
(:func:`check_scenario_chain`), with the line of the field at fault.

A change made during a flight (a live change, a scenario event) may not change the
number of rotors (:func:`check_rotor_count`): loading a preset may.

Changes of the **true** vehicle (a payload, a damaged propeller) must not
tell the controller: while ``controller.model`` is empty the controller's
belief is a copy of the true vehicle, so a :class:`KeepBelief` vehicle change
(what :func:`true_vehicle_change` makes) first writes the fields being changed,
at their old values, into the model.
"""

from __future__ import annotations

import copy
import re

from .config.scenario import Event
from .errors import PresetError
from .markers import KeepBelief, Replace
from .preset import Preset, build_preset
from .validation import child_path
from .yamlio import line_of


def deep_merge(base: dict, change: dict, path: str = "") -> dict:
    """``base`` with ``change`` merged in (the rules of the module docstring); ``path`` is where
    ``base`` sits in the preset (for messages)."""
    out = copy.deepcopy(base)
    for key, value in change.items():
        old = out.get(key)
        where = child_path(path, key)
        if isinstance(value, Replace):
            out[key] = _plain(value.value)
        elif value is None:
            out.pop(key, None)
        elif isinstance(value, dict) and isinstance(old, dict):
            out[key] = deep_merge(old, value, where)
        elif isinstance(value, dict) and isinstance(old, list) and _is_index_map(value):
            out[key] = _merge_elements(old, value, where)
        else:
            out[key] = _plain(value)
    return out


def _is_index_map(value: dict) -> bool:
    return bool(value) and all(isinstance(k, int) and not isinstance(k, bool) for k in value)


def _merge_elements(old: list, change: dict, path: str) -> list:
    """``old`` with the elements ``change`` names (0-based list positions) merged or replaced."""
    out = list(old)
    for i, value in change.items():
        if not 0 <= i < len(out):
            what = f"rotor {i + 1} (position {i})" if path.endswith("rotors") else f"element {i}"
            raise PresetError(f"{what} does not exist (the list has {len(out)}, positions 0 to {len(out) - 1}"
                              + (f": rotors 1 to {len(out)}" if path.endswith("rotors") else "") + ")", path)  # fmt: skip
        if isinstance(value, dict) and isinstance(out[i], dict):
            out[i] = deep_merge(out[i], value, f"{path}[{i}]")
        elif isinstance(value, dict) and isinstance(out[i], list) and _is_index_map(value):
            out[i] = _merge_elements(out[i], value, f"{path}[{i}]")
        elif value is None:
            raise PresetError(f"element {i} cannot be deleted by a change (replace the whole list)", path)
        else:
            out[i] = _plain(value)
    return out


def _plain(value):
    """``value`` with every :class:`Replace` inside unwrapped (a replaced value is plain data)."""
    if isinstance(value, Replace):
        return _plain(value.value)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return copy.deepcopy(value)


def _merge_reference(base: dict, change: dict) -> dict:
    channels = ("x", "y", "z", "yaw")
    if "waypoints" in change or ("waypoints" in base and any(k in change for k in channels)):
        base = {}
    base = dict(base)
    for c in channels:  # a signal of another type starts from scratch
        new, old = change.get(c), base.get(c)
        if isinstance(new, Replace):
            new = new.value
        if isinstance(new, dict) and isinstance(old, dict) and new.get("type", old.get("type")) != old.get("type"):
            base.pop(c)
    return deep_merge(base, change)


def apply_change(preset: Preset, change: dict) -> Preset:
    """The validated configuration after ``change``.

    The scenario's events are not re-applied here (the engine checks the events still to
    come when it re-derives a playing scenario, :mod:`nrotor_core.scenario_player`).

    Raises
    ------
    PresetError
        Naming the field path; ``preset`` itself is never modified.
    """
    return build_preset(merge_change(preset.to_dict(), change), source=preset.source)


def merge_change(current: dict, change: dict) -> dict:
    """The plain data of ``current`` (a preset's ``to_dict()``) with ``change`` merged in, not yet
    validated: the merge of :func:`deep_merge` plus the reference rules of the module docstring."""
    if not isinstance(change, dict):
        raise PresetError(f"a change must be a mapping in the preset format, got {type(change).__name__}")
    if isinstance(change.get("vehicle"), KeepBelief):
        change = _pin_belief(current, change)
    merged = deep_merge(current, {k: v for k, v in change.items() if k != "reference"})
    if isinstance(change.get("reference"), dict):
        merged["reference"] = _merge_reference(current.get("reference", {}), change["reference"])
    elif "reference" in change:
        merged["reference"] = _plain(change["reference"])
    return merged


def _pin_belief(current: dict, change: dict) -> dict:
    """``change`` with its :class:`KeepBelief` vehicle change unwrapped and the model pins added."""
    vehicle_change = change["vehicle"].value
    old_vehicle = current.get("vehicle", {})
    model = dict(current.get("controller", {}).get("model") or {})
    pins = {k: copy.deepcopy(old_vehicle[k]) for k in vehicle_change if k not in model and k in old_vehicle}
    out = {**change, "vehicle": vehicle_change}
    if pins:
        controller = dict(out.get("controller") or {})
        model_change = controller.get("model")
        if isinstance(model_change, Replace):
            return out  # the change sets the whole belief itself
        controller["model"] = {**pins, **(model_change or {})}
        out["controller"] = controller
    return out


def true_vehicle_change(preset: Preset, vehicle_change: dict) -> dict:
    """A change of the true vehicle's fields that leaves the controller's belief as it was
    (:class:`KeepBelief`; ``preset`` is not needed for it any more and kept for callers)."""
    return {"vehicle": KeepBelief(vehicle_change)}


def rotor_efficiency_change(preset: Preset, rotor: int, value: float) -> dict:
    """Change for rotor ``rotor`` (a 0-based Python index; rotor number ``rotor + 1``) of the true
    vehicle to ``value`` efficiency."""
    n = preset.vehicle.n_rotors
    if isinstance(rotor, bool) or not isinstance(rotor, int) or not 0 <= rotor < n:
        raise PresetError(f"rotor index (0-based) must be an integer in [0, {n - 1}] (rotor numbers 1 to {n}), "
                          f"got {rotor!r}", "rotor")  # fmt: skip
    return true_vehicle_change(preset, {"rotors": {rotor: {"efficiency": value}}})


def add_mass_change(preset: Preset, dm: float) -> dict:
    """Change adding ``dm`` kg (a payload; negative drops it) to the true vehicle."""
    if isinstance(dm, bool) or not isinstance(dm, (int, float)):
        raise PresetError(f"must be a number of kg, got {dm!r}", "add_mass")
    return true_vehicle_change(preset, {"mass": preset.vehicle.mass + float(dm)})


def check_rotor_count(before: Preset, after: Preset) -> None:
    """A change during a flight keeps the number of rotors (the kernel's arrays are sized by
    it; loading a preset, which resets the flight, may change it)."""
    old, new = before.vehicle.n_rotors, after.vehicle.n_rotors
    if new != old:
        raise PresetError(_rotor_count_message(old, new), "vehicle.rotors")


def _rotor_count_message(old: int, new: int) -> str:
    return (f"a change during a flight cannot change the number of rotors ({old} -> {new}); "
            "load a preset with the new layout instead (it starts from its initial state)")  # fmt: skip


def apply_event(preset: Preset, event: Event) -> Preset:
    """The configuration after scenario ``event`` (kicks change no configuration: returns ``preset``).

    Rotor numbers in events count from 1 (the course's convention). An event is a change
    during a flight: it may not change the number of rotors (:func:`check_rotor_count`).
    """
    kind, v = event.kind, event.value
    if kind == "kick":
        return preset
    if kind == "rotor_efficiency":
        change = rotor_efficiency_change(preset, v["rotor"] - 1, v["value"])
    elif kind == "fail_rotor":
        change = rotor_efficiency_change(preset, v - 1, 0.0)
    elif kind == "repair_rotor":
        change = rotor_efficiency_change(preset, v - 1, 1.0)
    elif kind == "add_mass":
        change = add_mass_change(preset, v)
    elif kind == "vehicle":
        change = true_vehicle_change(preset, v)
    else:
        change = {kind: v}
    data = merge_change(preset.to_dict(), change)
    rotors = data["vehicle"].get("rotors") if isinstance(data.get("vehicle"), dict) else None
    if isinstance(rotors, list) and len(rotors) != preset.vehicle.n_rotors:
        raise PresetError(_rotor_count_message(preset.vehicle.n_rotors, len(rotors)), "vehicle.rotors")
    after = build_preset(data, source=preset.source)
    check_rotor_count(preset, after)
    return after


def check_scenario_chain(preset: Preset, raw_events=None) -> None:
    """Apply every scenario event in time order; a refused one raises with its path
    ``scenario[i].<action>...`` (``i`` its position in the file, from ``raw_events``)."""
    order = sorted(range(len(raw_events)), key=lambda i: raw_events[i]["t"]) if raw_events else []
    current = preset
    for j, event in enumerate(preset.scenario):
        where = f"scenario[{order[j] if j < len(order) else j}].{event.kind}"
        try:
            current = apply_event(current, event)
        except PresetError as err:
            sub = err.path or ""
            sections = ("controller", "vehicle", "reference", "estimation")
            suffix = sub[len(event.kind) :] if event.kind in sections and sub.startswith(event.kind) else ""
            raise PresetError(f"this event (t = {event.t:g} s) cannot be applied: {err.detail}",
                              where + suffix) from None  # fmt: skip


def validate(data, *, source: str | None = None, flyable: bool = True, check_scenario: bool = True) -> Preset:
    """Validate plain data (as parsed from YAML) into a :class:`~nrotor_core.preset.Preset`.

    The schema of every section and the whole (:func:`~nrotor_core.preset.build_preset`);
    then, with ``check_scenario``, each scenario event applied in time order to the
    configuration the previous ones left (:func:`check_scenario_chain`), so an event that
    would be refused when it fires is reported now, with its path and line.
    ``flyable=False`` skips :func:`~nrotor_core.preset.check_flyable` (hover and full
    actuation) and the events, for tools that analyse why a layout cannot fly
    (``nrotor layout``); nothing may fly such a preset.

    Raises
    ------
    PresetError
        Naming the field path, and its line when ``data`` came from
        :func:`nrotor_core.yamlio.parse_yaml`.
    """
    try:
        preset = build_preset(data, source=source, flyable=flyable)
        if check_scenario and flyable:
            check_scenario_chain(preset, data.get("scenario"))
        return preset
    except PresetError as err:
        rotor = _ROTOR_POSITION.search(err.path or "")
        if rotor and "rotor " not in err.detail:  # [2] is a list position; people call it rotor 3
            detail = f"{err.detail} (rotor {int(rotor.group(1)) + 1}: list positions count from 0)"
            raise PresetError(detail, err.path, err.line or line_of(data, err.path), err.source) from None
        if err.line is None and err.path:
            raise PresetError(err.detail, err.path, line_of(data, err.path)) from None
        raise


_ROTOR_POSITION = re.compile(r"(?:^|\.)rotors\[(\d+)\]")
