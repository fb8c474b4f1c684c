"""YAML presets: loading, validation with field paths and line numbers, and writing.

Format version 1 (every field, unit and default in ``presets/README.md``)::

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

This module is the front door; the layers behind it, bottom to top: the section schemas
(:mod:`nrotor_core.config`), the aggregate (:mod:`nrotor_core.preset`), the YAML reader and
writer (:mod:`nrotor_core.yamlio`: safe loader only, duplicate keys, alias bombs, lines) and
the change language with the one validator (:mod:`nrotor_core.changes`). Unknown keys (with a
did-you-mean suggestion), wrong types, non-finite numbers, out-of-range values and scenario
events that cannot be applied are errors that name the field path and its line.
"""

from __future__ import annotations

from .changes import validate
from .config.vehicle import vehicle_from_dict
from .errors import PresetError
from .preset import FORMAT_VERSION, Preset, build_preset, check_flyable  # noqa: F401 - re-exported
from .yamlio import MAX_PRESET_BYTES, dump_yaml, line_of, parse_yaml, read_preset_bytes  # noqa: F401

__all__ = ["FORMAT_VERSION", "MAX_PRESET_BYTES", "Preset", "dump_preset", "load_preset", "parse_preset",
           "parse_yaml", "preset_from_dict", "vehicle_from_dict"]  # fmt: skip


def preset_from_dict(data, *, source: str | None = None, flyable: bool = True, check_scenario: bool = True) -> Preset:
    """Validate plain data (as parsed from YAML) into a :class:`Preset` (:func:`nrotor_core.changes.validate`).

    Raises
    ------
    PresetError
        Naming the field path, and its line when ``data`` came from :func:`parse_yaml`.
    """
    return validate(data, source=source, flyable=flyable, check_scenario=check_scenario)


def parse_preset(text: str | bytes, *, source: str | None = None, flyable: bool = True) -> Preset:
    """A :class:`Preset` from YAML text (e.g. an upload); ``flyable`` as in :func:`preset_from_dict`."""
    return preset_from_dict(parse_yaml(text), source=source, flyable=flyable)


def load_preset(path, *, flyable: bool = True) -> Preset:
    """Load and validate a preset file (``flyable`` as in :func:`preset_from_dict`).

    Only a regular file of at most :data:`MAX_PRESET_BYTES` is read (a named pipe or a device
    is refused at once).

    Raises
    ------
    PresetError
        The file cannot be read, is not valid YAML, or a field is invalid; the
        message starts with the file name and names the field and line.
    """
    data = read_preset_bytes(path)
    try:
        return parse_preset(data, source=str(path), flyable=flyable)
    except PresetError as err:
        raise PresetError(err.detail, err.path, err.line, source=str(path)) from None


def dump_preset(preset: Preset) -> str:
    """YAML text of a preset; :func:`parse_preset` reads it back to an equal preset."""
    return dump_yaml(preset.to_dict())
