"""Configuration changes said in words, and the one notation for units and numbers.

:func:`describe_change` turns a change (a scenario event's ``kind`` and ``value``, or a
change in the preset format) into one line of plain text a student reads in a timeline,
e.g. ``"controller: outer loop rate 20 Hz; LQR z R 0.01"``; :func:`unit_text` and
:func:`number_text` are the notation the dashboard writes every unit and number in
(``m/s²``, ``kg m²``, ``1.66e-5``), so the two never differ.

A leaf module: it imports only :mod:`nrotor_core.validation` (the units of the vehicle's
fields) and reads the estimation section's units on first use, so the schema modules may
call it.
"""

from __future__ import annotations

import math

from .config.estimation import LIMITS as ESTIMATION_LIMITS
from .markers import KeepBelief, Replace
from .validation import LIMITS

__all__ = ["PID_GAIN_UNITS", "describe_change", "field_words", "number_text", "unit_text"]

#: units of each PID gain per loop: gains are in acceleration units (nrotor_core/config/controller.py)
PID_GAIN_UNITS = {
    "position": {"kp": "1/s^2", "ki": "1/s^3", "kd": "1/s", "filter": "s", "integral_limit": "m/s^2"},
    "attitude": {"kp": "1/s", "ki": "1/s^2", "kd": "", "filter": "s", "integral_limit": "rad/s"},
    "rate": {"kp": "1/s", "ki": "1/s^2", "kd": "", "filter": "s", "integral_limit": "rad/s^2"},
}

_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


def unit_text(unit: str) -> str:
    """A unit in the dashboard's one notation: powers as superscripts (``m/s^2`` -> ``m/s²``,
    ``kg m^2`` -> ``kg m²``), ``sqrt(s)`` as ``√s``; already written units pass unchanged."""
    out, i = [], 0
    unit = unit.replace("sqrt(s)", "√s")
    while i < len(unit):
        if unit[i] == "^":
            j = i + 1
            while j < len(unit) and (unit[j].isdigit() or (j == i + 1 and unit[j] == "-")):
                j += 1
            out.append(unit[i + 1 : j].translate(_SUPERSCRIPT))
            i = j
        else:
            out.append(unit[i])
            i += 1
    return "".join(out)


def number_text(x, digits: int = 4) -> str:
    """``x`` with ``digits`` significant digits and a short exponent: 0.032, 1.66e-5, 2.5e5, 500."""
    if isinstance(x, bool):
        return "on" if x else "off"
    if not isinstance(x, (int, float)):
        return str(x)
    x = float(x)
    if math.isinf(x):
        return "∞" if x > 0 else "-∞"
    if math.isnan(x):
        return "nan"
    text = f"{x:.{digits}g}"
    if "e" in text:
        mant, exp = text.split("e")
        text = f"{mant}e{int(exp)}"
    return text


def _with_unit(value, unit: str) -> str:
    text = number_text(value)
    return f"{text} {unit_text(unit)}" if unit else text


# ------------------------------------------------------------------ words of each field
_VEHICLE = {
    "mass": ("mass", LIMITS["vehicle.mass"].unit),
    "gravity": ("gravity", LIMITS["vehicle.gravity"].unit),
    "inertia": ("inertia", LIMITS["vehicle.inertia"].unit),
    "cog_offset": ("CoG offset", LIMITS["vehicle.cog_offset"].unit),
    "body_drag": ("body drag", LIMITS["vehicle.body_drag"].unit),
    "motor_time_constant": ("motor time constant", LIMITS["vehicle.motor_time_constant"].unit),
    "efficiency": ("rotor efficiencies", ""),
    "rotors": ("rotors", ""),
}
_ROTOR = {k: (k.replace("_", " "), LIMITS[f"rotor.{k}"].unit) for k in ("x", "y", "c", "thrust_min", "thrust_max",
                                                                         "efficiency")}  # fmt: skip
_CONTROLLER = {
    "type": ("type", ""),
    "inner_rate_hz": ("inner loop rate", "Hz"),
    "outer_rate_hz": ("outer loop rate", "Hz"),
}
_LIMITS = {
    "max_tilt": ("max tilt", "rad"),
    "max_rate": ("max rate", "rad/s"),
    "max_yaw_rate": ("max yaw rate", "rad/s"),
}
_SENSORS = {"gyro": "gyro", "accelerometer": "accelerometer", "mocap": "motion capture"}
_SENSOR_FIELDS = {"rate_hz": "rate", "noise": "noise", "bias": "bias", "bias_walk": "bias walk",
                  "position_noise": "position noise", "attitude_noise": "attitude noise", "latency": "latency",
                  "dropout": "dropout"}  # fmt: skip
_ESTIMATORS = {
    ("attitude", "estimator"): ("attitude estimator", ""),
    ("attitude", "source"): ("roll/pitch source", ""),
    ("attitude", "crossover_hz"): ("attitude crossover", "Hz"),
    ("position", "estimator"): ("position estimator", ""),
    ("position", "process_noise"): ("position process noise", "m/s^2"),
    ("position", "measurement_noise"): ("position measurement noise", "m"),
    ("position", "use_accelerometer"): ("accelerometer input", ""),
}
_REFERENCE_UNITS = {"x": "m", "y": "m", "z": "m", "yaw": "rad"}


def _estimation_unit(sensor: str, name: str) -> str:
    if name == "rate_hz":
        return "Hz"
    if name == "latency":
        return "samples"
    limit = ESTIMATION_LIMITS.get(f"{sensor}.{name}")
    return limit.unit if limit is not None else ""


def field_words(section: str, path: tuple) -> tuple[str, str]:
    """``(words, unit)`` of the field at ``path`` inside ``section`` ("controller", "vehicle",
    "estimation"); unknown fields are named by their path."""
    path = tuple(path)
    if len(path) >= 2 and _is_index(path[-1]) and not (section == "vehicle" and path[0] == "rotors"):
        return _element_words(section, path)
    p = tuple(str(k) for k in path)
    if section == "vehicle" and p:
        if len(p) >= 3 and p[0] == "rotors" and _is_index(path[1]):
            words, unit = _ROTOR.get(p[2], (p[2], ""))
            return f"rotor {int(path[1]) + 1} {words}", unit
        return _VEHICLE.get(p[0], (p[0].replace("_", " "), ""))
    if section == "controller" and p:
        if p[0] in _CONTROLLER:
            return _CONTROLLER[p[0]]
        if p[0] == "limits" and len(p) == 2:
            return _LIMITS.get(p[1], (p[1], ""))
        if p[0] == "pid" and len(p) == 4:
            return f"PID {p[1]} {p[2]} {p[3].replace('_', ' ')}", PID_GAIN_UNITS.get(p[1], {}).get(p[3], "")
        if p[0] == "lqr" and len(p) == 4 and p[1] == "rate":
            return f"LQR {p[2]} rate {p[3]}", ""
        if p[0] == "lqr" and len(p) == 3:
            return f"LQR {p[1]} {p[2]}", ""
        if p[0] == "model" and len(p) >= 2:
            words, unit = field_words("vehicle", path[1:])
            return f"model {words}", unit
    if section == "estimation" and p:
        if p[0] == "seed":
            return "noise seed", ""
        if p[0] == "sensors" and len(p) == 3:
            return f"{_SENSORS.get(p[1], p[1])} {_SENSOR_FIELDS.get(p[2], p[2])}", _estimation_unit(p[1], p[2])
        if p[:2] in _ESTIMATORS:
            return _ESTIMATORS[p[:2]]
    return ".".join(p), ""


def _is_index(key) -> bool:
    return isinstance(key, int) and not isinstance(key, bool)


_AXES = "xyz"


def _element_words(section: str, path: tuple) -> tuple[str, str]:
    """Words of one element of a list field (an element update ``{"inertia": {0: {0: v}}}``)."""
    n = 0
    while n < len(path) and _is_index(path[len(path) - 1 - n]):
        n += 1
    base, idx = path[: len(path) - n], path[len(path) - n :]
    words, unit = field_words(section, base)
    name = str(base[-1]) if base else ""
    if name == "inertia":
        axes = "".join(_AXES[i] if i < 3 else str(i) for i in idx)
        return (
            words.replace("inertia", f"J{axes}") if len(idx) == 1 else words.replace("inertia", f"inertia J{axes}")
        ), unit
    if name == "efficiency":
        return words.replace("rotor efficiencies", f"rotor {idx[0] + 1} efficiency"), unit
    if name in ("cog_offset", "body_drag", "bias") and len(idx) == 1 and idx[0] < 3:
        return f"{words} {_AXES[idx[0]]}", unit
    return words + "".join(f"[{i + 1}]" for i in idx), unit


# ------------------------------------------------------------------ describing a change
def _unwrap(value):
    """The plain value of a :class:`~nrotor_core.markers.Replace` or
    :class:`~nrotor_core.markers.KeepBelief`."""
    while isinstance(value, (Replace, KeepBelief)):
        value = value.value
    return value


def _is_index_map(value) -> bool:
    return isinstance(value, dict) and bool(value) and all(isinstance(k, int) and not isinstance(k, bool)
                                                           for k in value)  # fmt: skip


def _leaves(tree, path=()):
    """``(path, value)`` of every leaf of a change: a mapping is walked (element updates too),
    anything else (a number, a list, a replaced field) is a leaf."""
    tree = _unwrap(tree)
    if isinstance(tree, dict) and tree and not _is_index_map(tree):
        for key, value in tree.items():
            if isinstance(value, (Replace, KeepBelief)):
                yield path + (key,), _unwrap(value)
            else:
                yield from _leaves(value, path + (key,))
    elif _is_index_map(tree):
        for key, value in tree.items():
            yield from _leaves(value, path + (key,))
    else:
        yield path, tree


def _value_text(value, unit: str) -> str:
    value = _unwrap(value)
    if value is None:
        return "removed"
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, str):
        return value.upper() if value in ("pid", "lqr") else value
    if isinstance(value, (list, tuple)):
        if value and all(isinstance(v, (list, tuple)) for v in value):  # a matrix
            rows = "; ".join(", ".join(number_text(x) for x in row) for row in value)
            return f"[{rows}]" + (f" {unit_text(unit)}" if unit else "")
        if value and all(isinstance(v, dict) for v in value):
            return f"{len(value)} given"
        return ", ".join(number_text(x) for x in value) + (f" {unit_text(unit)}" if unit else "")
    if isinstance(value, dict):
        return "cleared" if not value else ", ".join(f"{k} {_value_text(v, '')}" for k, v in value.items())
    return _with_unit(value, unit)


def _phrase(section: str, path: tuple, value) -> str:
    value = _unwrap(value)
    if section == "controller" and path == ("model",) and value == {}:
        return "model matches the true vehicle"
    if section == "controller" and path and path[0] == "lqr" and path[-1] == "integral" and isinstance(value, bool):
        words, _ = field_words(section, path[:-1] + ("",))
        return f"{words.rstrip()} integral action {'on' if value else 'off'}"
    words, unit = field_words(section, path)
    if section == "controller" and path in (("inner_rate_hz",), ("outer_rate_hz",)) and value == "continuous":
        return f"{words} continuous"
    return f"{words} {_value_text(value, unit)}"


def _signal_text(channel: str, signal) -> str:
    signal = _unwrap(signal)
    unit = unit_text(_REFERENCE_UNITS.get(channel, ""))
    if not isinstance(signal, dict):
        return f"{channel} constant {_with_unit(signal, unit)}"
    kind = signal.get("type")
    p = {k: number_text(_unwrap(v)) for k, v in signal.items() if k != "type"}
    if kind == "constant" or (kind is None and set(p) == {"value"}):
        return f"{channel} constant {p.get('value', '?')} {unit}"
    if kind == "step":
        return (f"{channel} step {p.get('initial', '…')} → {p.get('final', '…')} {unit} "
                f"at {p.get('time', '…')} s")  # fmt: skip
    if kind in ("sine", "sawtooth"):
        return (f"{channel} {kind} offset {p.get('offset', '…')} {unit}, amplitude {p.get('amplitude', '…')} {unit}, "
                f"period {p.get('period', '…')} s")  # fmt: skip
    fields = ", ".join(f"{k} {v}" for k, v in p.items())
    return f"{channel} {fields}".rstrip()


def _reference_text(value) -> str:
    value = _unwrap(value)
    if not isinstance(value, dict):
        return "reference replaced"
    parts = []
    if "waypoints" in value:
        wp = _unwrap(value["waypoints"]) or []
        parts.append(f"{len(wp)} waypoints" + (f" over {number_text(wp[-1].get('t', 0))} s" if wp else ""))
    parts += [_signal_text(c, value[c]) for c in ("x", "y", "z", "yaw") if c in value]
    return "; ".join(parts) or "reference unchanged"


def describe_change(kind: str, value) -> str:
    """One line of plain text saying what a change does.

    Parameters
    ----------
    kind : str
        A scenario action (:data:`nrotor_core.config.scenario.ACTIONS`: ``rotor_efficiency``,
        ``fail_rotor``, ``repair_rotor``, ``add_mass``, ``kick``, or a section ``controller``,
        ``vehicle``, ``reference``, ``estimation``), or ``"change"`` for a whole change in the
        preset format (``{"controller": {...}, "vehicle": {...}}``).
    value
        The action's payload as the preset format has it (rotors numbered from 1 in the
        rotor actions; a section's fields otherwise, element updates and
        :class:`~nrotor_core.changes.Replace` allowed).

    Returns
    -------
    str
        E.g. ``"controller: outer loop rate 20 Hz; LQR z R 0.01"``, ``"payload +10 g"``,
        ``"fail rotor 1"``, ``"vehicle: mass 0.04 kg"``. No markup: show it as text.
    """
    value = _unwrap(value)
    if kind == "rotor_efficiency":
        return f"rotor {value['rotor']} efficiency → {number_text(value['value'])}"
    if kind in ("fail_rotor", "repair_rotor"):
        return f"{'fail' if kind == 'fail_rotor' else 'repair'} rotor {value}"
    if kind == "add_mass":
        return f"payload {float(value) * 1000:+g} g"
    if kind == "kick":
        force = ", ".join(number_text(x) for x in value.get("force", (0, 0, 0)))
        torque = ", ".join(number_text(x) for x in value.get("torque", (0, 0, 0)))
        return f"kick: force ({force}) N, torque ({torque}) N m for {number_text(value.get('duration', 0.05))} s"
    if kind == "change":
        if not isinstance(value, dict) or not value:
            return "no change"
        return "; ".join(describe_change(k, v) for k, v in value.items())
    if kind == "reference":
        return f"reference: {_reference_text(value)}"
    if kind in ("controller", "vehicle", "estimation"):
        if not isinstance(value, dict) or not value:
            return f"{kind}: {_value_text(value, '')}"
        phrases = [_phrase(kind, path, v) for path, v in _leaves(value)]
        return f"{kind}: " + "; ".join(phrases)
    return f"{kind}: {_value_text(value, '')}"
