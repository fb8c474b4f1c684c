"""The exercise templates: the files a student starts from (``nrotor exercise new eom|controller``).

Each template is a Python file in :mod:`nrotor_core.exercises.template_sources`, valid on its
own, whose comments are the exercise's documentation (the script's sections and equations);
the functions to write raise ``NotImplementedError``. Regions between ``# >>> name`` and
``# <<< name`` lines are filled from a preset:

* ``eom`` (``variant="all-in-one"``, sec. 3.1.3, or ``"block-by-block"``, sec. 3.1.4): the
  ``VEHICLE`` that ``python3 FILE`` evaluates (the preset's true vehicle: mass, g, inertia,
  layout relative to the CoG, hover thrusts of eq. 4.1);
* ``controller`` (``architecture="cascade"``, outer and inner loop at two rates, sec. 4.3.2,
  or ``"single"``, one function at one rate): the rates and the ``PARAMS`` gains with their
  slider ranges, taken from the preset's controller section (its PID gains, limits and loop
  rates).

:func:`write_template` writes a text to a file and refuses to replace an existing one unless
asked.
"""

from __future__ import annotations

import re
from pathlib import Path

from ..preset import Preset
from ..trim import equilibrium_thrusts
from .loader import ExerciseError
from .params import DEFAULT_PRESET, resolve, vehicle_layout

SOURCES = Path(__file__).resolve().parent / "template_sources"
EOM_VARIANTS = {"all-in-one": "eom.py", "block-by-block": "eom_blocks.py"}
CONTROLLER_ARCHITECTURES = {"cascade": "controller_cascade.py", "single": "controller_single.py"}
KINDS = ("eom", "controller")

#: the gains of the controller templates: (name, (group, channel, field) of the preset's PID or
#: ("limits", name), slider min, slider max, unit), by group with its comment
GAIN_GROUPS = (
    ("position loops (Figure 4.3): desired acceleration [m/s^2] per m of error (heading frame for x, y)", (
        ("kp_x", ("position", "x", "kp"), 0.0, 50.0, "1/s^2"),
        ("ki_x", ("position", "x", "ki"), 0.0, 20.0, "1/s^3"),
        ("kd_x", ("position", "x", "kd"), 0.0, 30.0, "1/s"),
        ("kp_y", ("position", "y", "kp"), 0.0, 50.0, "1/s^2"),
        ("ki_y", ("position", "y", "ki"), 0.0, 20.0, "1/s^3"),
        ("kd_y", ("position", "y", "kd"), 0.0, 30.0, "1/s"),
        ("kp_z", ("position", "z", "kp"), 0.0, 200.0, "1/s^2"),
        ("ki_z", ("position", "z", "ki"), 0.0, 200.0, "1/s^3"),
        ("kd_z", ("position", "z", "kd"), 0.0, 50.0, "1/s"),
    )),
    ("attitude loops (Figure 4.3): body-rate reference [rad/s] per rad of error", (
        ("kp_roll", ("attitude", "roll", "kp"), 0.0, 50.0, "1/s"),
        ("ki_roll", ("attitude", "roll", "ki"), 0.0, 50.0, "1/s^2"),
        ("kp_pitch", ("attitude", "pitch", "kp"), 0.0, 50.0, "1/s"),
        ("ki_pitch", ("attitude", "pitch", "ki"), 0.0, 50.0, "1/s^2"),
        ("kp_yaw", ("attitude", "yaw", "kp"), 0.0, 30.0, "1/s"),
        ("ki_yaw", ("attitude", "yaw", "ki"), 0.0, 30.0, "1/s^2"),
    )),
    ("rate loops (Figure 4.4): angular acceleration [rad/s^2] per rad/s of error", (
        ("kp_rate_roll", ("rate", "roll", "kp"), 0.0, 400.0, "1/s"),
        ("kp_rate_pitch", ("rate", "pitch", "kp"), 0.0, 400.0, "1/s"),
        ("kp_rate_yaw", ("rate", "yaw", "kp"), 0.0, 400.0, "1/s"),
    )),
    ("limits on what the outer loop asks for", (
        ("max_tilt", ("limits", "max_tilt"), 0.01, 1.5, "rad"),
        ("max_rate", ("limits", "max_rate"), 0.1, 100.0, "rad/s"),
        ("max_yaw_rate", ("limits", "max_yaw_rate"), 0.1, 100.0, "rad/s"),
    )),
)  # fmt: skip

_NOQA = re.compile(r"^# ruff: noqa.*\n", re.MULTILINE)


def _source(name: str) -> str:
    return (SOURCES / name).read_text(encoding="utf-8")


def _fill(text: str, region: str, body: str) -> str:
    """``text`` with the lines between ``# >>> region`` and ``# <<< region`` replaced by ``body``."""
    start = f"# >>> {region}\n"
    end = f"# <<< {region}\n"
    i = text.index(start) + len(start)
    j = text.index(end, i)
    return text[:i] + body + text[j:]


def _number(v: float) -> str:
    return repr(float(v))


def _preset(preset) -> Preset:
    return resolve(DEFAULT_PRESET if preset is None else preset)


def _origin(p: Preset) -> str:
    return f"# Filled in from the preset {p.name!r}" + (f" ({Path(p.source).name})" if p.source else "") + ".\n"


def vehicle_block(p: Preset) -> str:
    """The ``VEHICLE = {...}`` region of the EOM templates for preset ``p``'s true vehicle."""
    v = p.vehicle
    rows = ", ".join("[" + ", ".join(_number(a) for a in row) + "]" for row in vehicle_layout(v))
    inertia = ", ".join("[" + ", ".join(_number(a) for a in row) + "]" for row in v.inertia)
    hover = ", ".join(f"{f:.6g}" for f in equilibrium_thrusts(v))
    return (
        _origin(p) + "# The vehicle `python3 THIS_FILE` evaluates (the check brings its own vehicles, and this\n"
        "# one with PRESET). layout: one column per rotor, rows x_i, y_i (relative to the CoG) and c_i.\n"
        "VEHICLE = {\n"
        f'    "g": {_number(v.gravity)},\n'
        f'    "mass": {_number(v.mass)},\n'
        f'    "inertia": [{inertia}],\n'
        f'    "layout": [{rows}],\n'
        f'    "hover_thrusts": [{hover}],  # eq. 4.1 [N]\n'
        "}\n"
    )


def _rate(p: Preset, value) -> float:
    return 1.0 / p.simulation.dt if value == "continuous" else float(value)


def gain_defaults(p: Preset) -> dict:
    """``{name: (default, min, max, unit)}`` of the controller templates, defaults from ``p``'s
    PID gains and limits (a default above the slider's max widens the range to twice it)."""
    out = {}
    for _comment, gains in GAIN_GROUPS:
        for name, where, low, high, unit in gains:
            if where[0] == "limits":
                value = getattr(p.controller.limits, where[1])
            else:
                value = getattr(p.controller.pid.gains(where[0], where[1]), where[2])
            out[name] = (float(value), low, max(high, 2.0 * float(value)), unit)
    return out


def params_block(p: Preset) -> str:
    """The ``PARAMS = {...}`` region of the controller templates for preset ``p``."""
    values = gain_defaults(p)
    lines = [_origin(p).rstrip("\n"),
             "# Your gains: name: (default, min, max, unit). A dashboard shows each as a slider in its range.",
             "# Gains in acceleration units (as the lab's built-in PID), so they read the same on any vehicle.",
             "PARAMS = {"]  # fmt: skip
    for comment, gains in GAIN_GROUPS:
        lines.append(f"    # {comment}")
        for name, *_rest in gains:
            d, lo, hi, unit = values[name]
            lines.append(f'    "{name}": ({_number(d)}, {_number(lo)}, {_number(hi)}, "{unit}"),')
    lines.append("}")
    return "\n".join(lines) + "\n"


def rates_block(p: Preset, architecture: str) -> str:
    c = p.controller
    inner, outer = _rate(p, c.inner_rate_hz), _rate(p, c.outer_rate_hz)
    if architecture == "single":
        return _origin(p) + f"RATE_HZ = {_number(inner)}  # how often the lab calls controller() [Hz]\n"
    return (_origin(p)
            + f"OUTER_RATE_HZ = {_number(outer)}  # the position and attitude loop (motion capture: up to 200 Hz, "
              "sec. 4.3.2)\n"
            + f"INNER_RATE_HZ = {_number(inner)}  # the body-rate loop (gyroscope: up to 1000 Hz, sec. 4.3.2)\n")  # fmt: skip


def _choice(value, allowed: dict, field: str) -> str:
    if value not in allowed:
        raise ExerciseError(f"{field}: must be one of {', '.join(allowed)}, got {value!r:.40}")
    return value


def eom_template(preset=None, *, variant: str = "all-in-one") -> str:
    """The text of the equations-of-motion template, its ``VEHICLE`` from ``preset`` (default the Crazyflie).

    ``variant``: ``"all-in-one"`` (one ``state_derivative``, sec. 3.1.3) or ``"block-by-block"``
    (one function per block, each checked on its own, sec. 3.1.4).
    """
    name = EOM_VARIANTS[_choice(variant, EOM_VARIANTS, "variant")]
    return _NOQA.sub("", _fill(_source(name), "vehicle", vehicle_block(_preset(preset))))


def controller_template(preset=None, *, architecture: str = "cascade") -> str:
    """The text of the controller template, rates and ``PARAMS`` from ``preset`` (default the Crazyflie).

    ``architecture``: ``"cascade"`` (``outer_controller`` and ``inner_controller`` at two
    rates, sec. 4.3.2) or ``"single"`` (one ``controller`` at one rate).
    """
    name = CONTROLLER_ARCHITECTURES[_choice(architecture, CONTROLLER_ARCHITECTURES, "architecture")]
    p = _preset(preset)
    text = _fill(_fill(_source(name), "rates", rates_block(p, architecture)), "params", params_block(p))
    return _NOQA.sub("", text)


def template_text(kind: str, preset=None, *, variant: str | None = None) -> str:
    """:func:`eom_template` (``kind="eom"``) or :func:`controller_template` (``"controller"``);
    ``variant`` is the EOM variant or the controller architecture (each with its default)."""
    _choice(kind, dict.fromkeys(KINDS), "kind")
    if kind == "eom":
        return eom_template(preset, variant=variant or "all-in-one")
    return controller_template(preset, architecture=variant or "cascade")


def write_template(path, text: str, *, overwrite: bool = False) -> Path:
    """Write ``text`` to ``path``; an existing file is replaced only with ``overwrite``.

    Raises
    ------
    ExerciseError
        The file exists (and ``overwrite`` is false), its folder does not exist, or it
        cannot be written.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise ExerciseError("exists already: choose another name, or overwrite it (--force)", path)
    if path.exists() and not path.is_file():
        raise ExerciseError("is not a regular file", path)
    if not path.parent.is_dir():
        raise ExerciseError(f"cannot be written: the folder {path.parent} does not exist", path)
    try:
        with open(path, "w" if overwrite else "x", encoding="utf-8", newline="\n") as f:
            f.write(text)
    except FileExistsError:
        raise ExerciseError("exists already: choose another name, or overwrite it (--force)", path) from None
    except OSError as err:
        raise ExerciseError(f"cannot be written: {err.strerror or err}", path) from None
    return path


def new_exercise(kind: str, path, preset=None, *, variant: str | None = None, overwrite: bool = False) -> Path:
    """Write the template of ``kind`` (``"eom"`` or ``"controller"``) for ``preset`` to ``path``.

    What ``nrotor exercise new eom|controller [PRESET] [-o FILE]`` does; returns the path.
    """
    return write_template(path, template_text(kind, preset, variant=variant), overwrite=overwrite)


def default_filename(kind: str, variant: str | None = None) -> str:
    """A file name for a new exercise: ``my_eom.py``, ``my_eom_blocks.py``, ``my_controller.py``."""
    if kind == "eom":
        return "my_eom_blocks.py" if variant == "block-by-block" else "my_eom.py"
    return "my_controller_single.py" if variant == "single" else "my_controller.py"
