"""The malformed presets of issue 6: one corpus for the Python API, the CLI and the dashboard upload.

Each case is built from one valid base text (:data:`BASE`) with one fault, or is a whole
document (empty, not a mapping, not UTF-8, over the size limit, unsafe YAML tags, ...), and
knows what its message must say: the field path, the YAML line, key words of the reason and
the numbers (value found, bound allowed). ``tests/test_presets.py`` checks each against
:class:`nrotor_core.PresetError`, ``tests/test_cli.py`` against ``nrotor validate`` (exit 2,
message on stderr, no traceback) and ``tests/test_dashboard_upload.py`` against the
dashboard's upload (an error notification, the flight goes on).

The pytest.param lists (``MALFORMED``, ``DUPLICATE_KEYS``, ...) keep the shapes and ids the
API tests were written with; :data:`CORPUS` flattens all of them into :class:`Malformed`
cases with one generic check, :func:`check_message`, for any text that carries the message.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

import nrotor_core as nc

MIB = 1 << 20

# A valid 0.5 kg quad. Rotor 0 is written in block style (one field a line),
# rotors 1-3 in flow style, so both layouts get line numbers checked.
R1 = "{x: -0.1, y: -0.1, c: 0.01, thrust_min: 0.0, thrust_max: 4.0, efficiency: 1.0}"
R2 = "{x: -0.1, y: 0.1, c: -0.01, thrust_min: 0.0, thrust_max: 4.0, efficiency: 1.0}"
R3 = "{x: 0.1, y: 0.1, c: 0.01, thrust_min: 0.0, thrust_max: 4.0, efficiency: 1.0}"
BASE = f"""\
name: Test quad
version: 1
description: a valid quad, the base of the malformed cases
vehicle:
  mass: 0.5
  gravity: 9.81
  inertia: [0.004, 0.004, 0.007]
  cog_offset: [0.0, 0.0]
  body_drag: [0.0, 0.0, 0.0]
  motor_time_constant: 0.0
  rotors:
    - x: 0.1
      y: -0.1
      c: -0.01
      thrust_min: 0.0
      thrust_max: 4.0
      efficiency: 1.0
    - {R1}
    - {R2}
    - {R3}
"""
ROTORS_BLOCK = BASE[BASE.index("  rotors:") :]
VEHICLE_BLOCK = BASE[BASE.index("vehicle:") :]


def mutate(old: str, new: str, text: str = BASE) -> str:
    assert text.count(old) == 1, f"test bug: {old!r} is not unique in the base preset"
    return text.replace(old, new)


def line_containing(text: str, anchor: str) -> int:
    hits = [i + 1 for i, line in enumerate(text.splitlines()) if anchor in line]
    assert len(hits) == 1, f"test bug: anchor {anchor!r} is on lines {hits}"
    return hits[0]


_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def numbers_in(message: str) -> list[float]:
    return [float(m) for m in _NUMBER.findall(message)]


def message_without_location(err: nc.PresetError, *extra: str) -> str:
    """str(err) minus file, field path and line, so numbers in them cannot satisfy a value check."""
    msg = str(err)
    for part in (err.source, err.path, f"(line {err.line})" if err.line else None, *extra):
        if part:
            msg = msg.replace(str(part), " ")
    return msg


# ---------------------------------------------------------------- malformed fields
def case(id_, old, new, path, words=(), numbers=(), anchor="", line=True):
    """One fault: replace ``old`` by ``new`` in BASE.

    ``anchor`` finds the expected line (default: the first line of ``new``);
    ``line=False``: no line is expected to exist (e.g. a missing top-level key).
    A ``path`` ending in ``*`` matches as a prefix.
    """
    if anchor == "" and new.strip():
        anchor = new.strip().splitlines()[0]
    return pytest.param(old, new, path, words, numbers, anchor if line else None, id=id_)


MISSING = r"missing|required"
UPGRADE = r"upgrade|update|newer|later"
NUMBER = r"number"

MALFORMED = [
    # -- types: a string or boolean (or nothing) where a number belongs
    case("mass-text", "  mass: 0.5", "  mass: heavy", "vehicle.mass", ["heavy", NUMBER]),
    case("mass-boolean", "  mass: 0.5", "  mass: true", "vehicle.mass", ["bool", NUMBER]),
    case("mass-null", "  mass: 0.5", "  mass:", "vehicle.mass", [NUMBER]),
    case("gravity-quoted", "  gravity: 9.81", "  gravity: '9.81'", "vehicle.gravity", [NUMBER], [9.81]),
    case("rotor2-thrust_max-quoted", R2, R2.replace("thrust_max: 4.0", "thrust_max: '4.0'"),
         "vehicle.rotors[2].thrust_max", [NUMBER], [4.0]),
    case("rotor0-efficiency-yes", "      efficiency: 1.0", "      efficiency: yes",
         "vehicle.rotors[0].efficiency", ["bool"]),
    case("rotor1-x-text", R1, R1.replace("x: -0.1", "x: left"), "vehicle.rotors[1].x", ["left", NUMBER]),
    case("inertia-text-element", "  inertia: [0.004, 0.004, 0.007]", "  inertia: [0.004, abc, 0.007]",
         "vehicle.inertia[1]", ["abc", NUMBER]),
    case("cog_offset-text", "  cog_offset: [0.0, 0.0]", "  cog_offset: left", "vehicle.cog_offset", ["left"], [2]),
    # -- ranges: mass > 0, thrust_max > thrust_min >= 0, efficiency in [0, 1], ...
    case("mass-zero", "  mass: 0.5", "  mass: 0", "vehicle.mass", [], [0, 1e-4]),
    case("mass-negative", "  mass: 0.5", "  mass: -0.5", "vehicle.mass", [], [-0.5, 1e-4]),
    case("rotor1-thrust_max-below-min", R1,
         R1.replace("thrust_min: 0.0, thrust_max: 4.0", "thrust_min: 3.0, thrust_max: 2.0"),
         "vehicle.rotors[1].thrust_max", ["thrust_min"], [2.0, 3.0]),
    case("rotor2-thrust_max-equals-min", R2, R2.replace("thrust_min: 0.0", "thrust_min: 4.0"),
         "vehicle.rotors[2].thrust_max", ["thrust_min"], [4.0]),
    case("rotor3-thrust_min-negative", R3, R3.replace("thrust_min: 0.0", "thrust_min: -0.5"),
         "vehicle.rotors[3].thrust_min", [], [-0.5, 0]),
    case("rotor0-thrust_max-zero", "      thrust_max: 4.0", "      thrust_max: 0",
         "vehicle.rotors[0].thrust_max", [], [0]),
    case("rotor0-efficiency-above-1", "      efficiency: 1.0", "      efficiency: 1.5",
         "vehicle.rotors[0].efficiency", [], [1.5, 0, 1]),
    case("rotor3-efficiency-negative", R3, R3.replace("efficiency: 1.0", "efficiency: -0.1"),
         "vehicle.rotors[3].efficiency", [], [-0.1, 0, 1]),
    case("gravity-negative", "  gravity: 9.81", "  gravity: -9.81", "vehicle.gravity", [], [-9.81]),
    case("body_drag-negative", "  body_drag: [0.0, 0.0, 0.0]", "  body_drag: [0.0, 0.0, -0.2]",
         "vehicle.body_drag[2]", [], [-0.2]),
    case("motor_time_constant-negative", "  motor_time_constant: 0.0", "  motor_time_constant: -0.01",
         "vehicle.motor_time_constant", [], [-0.01]),
    # -- inertia: 3 positive values or a symmetric positive-definite 3x3
    case("inertia-principal-zero", "  inertia: [0.004, 0.004, 0.007]", "  inertia: [0.004, 0.0, 0.007]",
         "vehicle.inertia*", [], [0]),
    case("inertia-principal-negative", "  inertia: [0.004, 0.004, 0.007]", "  inertia: [-0.004, 0.004, 0.007]",
         "vehicle.inertia*", [], [-0.004]),
    case("inertia-singular", "  inertia: [0.004, 0.004, 0.007]",
         "  inertia: [[0.004, 0, 0], [0, 0.004, 0], [0, 0, 0]]", "vehicle.inertia", ["positive", "definite"]),
    case("inertia-negative-definite", "  inertia: [0.004, 0.004, 0.007]",
         "  inertia: [[-0.004, 0, 0], [0, -0.004, 0], [0, 0, -0.007]]", "vehicle.inertia", ["positive", "definite"]),
    case("inertia-indefinite", "  inertia: [0.004, 0.004, 0.007]",
         "  inertia: [[0.004, 0.01, 0], [0.01, 0.004, 0], [0, 0, 0.007]]", "vehicle.inertia", ["positive", "definite"]),
    case("inertia-non-symmetric", "  inertia: [0.004, 0.004, 0.007]",
         "  inertia: [[0.004, 0.001, 0], [0, 0.004, 0], [0, 0, 0.007]]", "vehicle.inertia", ["symmetric"]),
    case("inertia-two-values", "  inertia: [0.004, 0.004, 0.007]", "  inertia: [0.004, 0.004]",
         "vehicle.inertia", [r"3\s*[x×]\s*3"]),
    case("inertia-four-values", "  inertia: [0.004, 0.004, 0.007]", "  inertia: [0.004, 0.004, 0.007, 0.001]",
         "vehicle.inertia", [r"3\s*[x×]\s*3"]),
    case("inertia-rows-of-two", "  inertia: [0.004, 0.004, 0.007]", "  inertia: [[0.004, 0], [0, 0.004], [0, 0]]",
         "vehicle.inertia*", [], [3]),
    case("inertia-scalar", "  inertia: [0.004, 0.004, 0.007]", "  inertia: 0.004",
         "vehicle.inertia", [r"3\s*[x×]\s*3"]),
    # -- required fields
    case("missing-mass", "  mass: 0.5\n", "", "vehicle.mass", [MISSING, "mass"], anchor="vehicle:"),
    case("missing-inertia", "  inertia: [0.004, 0.004, 0.007]\n", "", "vehicle.inertia", [MISSING, "inertia"],
         anchor="vehicle:"),
    case("missing-rotors", ROTORS_BLOCK, "", "vehicle.rotors", [MISSING, "rotors"], anchor="vehicle:"),
    case("missing-vehicle", VEHICLE_BLOCK, "", "vehicle", [MISSING, "vehicle"], line=False),
    case("missing-name", "name: Test quad\n", "", "name", [MISSING, "name"], line=False),
    case("rotor0-missing-thrust_max", "      thrust_max: 4.0\n", "", "vehicle.rotors[0].thrust_max",
         [MISSING, "thrust_max"], anchor="    - x: 0.1"),
    case("rotor1-missing-y", R1, R1.replace("y: -0.1, ", ""), "vehicle.rotors[1].y", [MISSING]),
    case("rotor2-missing-x", R2, R2.replace("x: -0.1, ", ""), "vehicle.rotors[2].x", [MISSING]),
    case("rotor3-missing-c", R3, R3.replace("c: 0.01, ", ""), "vehicle.rotors[3].c", [MISSING]),
    # -- unknown keys, with a did-you-mean suggestion
    case("mas", "  mass: 0.5", "  mas: 0.5", "vehicle.mas", ["did you mean 'mass'"]),
    case("inerta", "  inertia: [0.004", "  inerta: [0.004", "vehicle.inerta", ["did you mean 'inertia'"]),
    case("rotor0-thrust_mx", "      thrust_max: 4.0", "      thrust_mx: 4.0", "vehicle.rotors[0].thrust_mx",
         ["did you mean 'thrust_max'"]),
    case("rotor2-efficency", R2, R2.replace("efficiency", "efficency"), "vehicle.rotors[2].efficency",
         ["did you mean 'efficiency'"]),
    case("top-level-vehicel", "vehicle:\n", "vehicel:\n", "vehicel", ["did you mean 'vehicle'"]),
    case("unknown-without-match", "  mass: 0.5\n", "  mass: 0.5\n  colour: red\n", "vehicle.colour",
         ["unknown", "colour"], anchor="colour"),
    # -- non-finite numbers
    case("mass-nan", "  mass: 0.5", "  mass: .nan", "vehicle.mass", ["finite"]),
    case("gravity-inf", "  gravity: 9.81", "  gravity: .inf", "vehicle.gravity", ["finite"]),
    case("rotor2-x-minus-inf", R2, R2.replace("x: -0.1", "x: -.inf"), "vehicle.rotors[2].x", ["finite"]),
    case("rotor0-thrust_max-inf", "      thrust_max: 4.0", "      thrust_max: .inf", "vehicle.rotors[0].thrust_max",
         ["finite"]),
    case("cog_offset-NaN", "  cog_offset: [0.0, 0.0]", "  cog_offset: [.NaN, 0.0]", "vehicle.cog_offset[0]",
         ["finite"]),
    case("inertia-nan-element", "  inertia: [0.004, 0.004, 0.007]", "  inertia: [0.004, 0.004, .nan]",
         "vehicle.inertia*", ["finite"]),
    # -- format version
    case("version-2", "version: 1", "version: 2", "version", [UPGRADE], [2, 1]),
    case("version-0", "version: 1", "version: 0", "version", ["version"], [0, 1]),
    case("version-text", "version: 1", "version: '1'", "version", ["integer"]),
    # -- structure
    case("rotors-empty", ROTORS_BLOCK, "  rotors: []\n", "vehicle.rotors", [r"at least|empty|one"]),
    case("rotors-mapping", ROTORS_BLOCK, "  rotors: {x: 0.1, y: 0.1, c: 0.01, thrust_max: 4.0}\n",
         "vehicle.rotors", ["list"]),
    case("rotor1-a-number", f"    - {R1}", "    - 7", "vehicle.rotors[1]", [r"mapping|dict|fields"]),
    case("vehicle-a-list", VEHICLE_BLOCK, "vehicle: [1, 2]\n", "vehicle", [r"mapping|dict|fields"]),
    case("name-a-number", "name: Test quad", "name: 42", "name", [r"text|string"]),
    case("name-empty", "name: Test quad", "name: ''", "name", [r"text|string|empty"]),
    case("cog_offset-three-values", "  cog_offset: [0.0, 0.0]", "  cog_offset: [0.0, 0.0, 0.0]",
         "vehicle.cog_offset", [], [2]),
    case("body_drag-two-values", "  body_drag: [0.0, 0.0, 0.0]", "  body_drag: [0.0, 0.0]",
         "vehicle.body_drag", [], [3]),
]  # fmt: skip


#: More faults in the sections the engine plays (controller, reference, simulation, scenario)
#: and the flyability check (a vehicle that cannot hover has no feed-forward, eq. 4.1/4.9).
LAST = f"    - {R3}\n"


def appended(id_, section, path, words=(), numbers=(), anchor=""):
    """A fault in a section appended after the vehicle (``anchor``: the line it is on)."""
    return case(id_, LAST, LAST + section, path, words, numbers, anchor)


MORE_FIELDS = [
    appended("controller-type-unknown", "controller:\n  type: mpc\n", "controller.type",
         ["pid", "lqr", "mpc"], anchor="  type: mpc"),
    appended("controller-outer-rate-negative", "controller:\n  outer_rate_hz: -5\n",
         "controller.outer_rate_hz", [], [-5], anchor="outer_rate_hz"),
    appended("controller-model-mass-negative", "controller:\n  model: {mass: -1}\n",
         "controller.model.mass", [], [-1], anchor="model:"),
    appended("reference-type-unknown", "reference:\n  x: {type: warp}\n", "reference.x.type",
         ["warp"], anchor="x: {type: warp}"),
    appended("simulation-dt-zero", "simulation:\n  dt: 0\n", "simulation.dt", [], [0],
         anchor="dt: 0"),
    appended("scenario-rotor-out-of-range", "scenario:\n  - {t: 5.0, rotor_efficiency: {rotor: 9, value: 0.0}}\n",
         "scenario[0].rotor_efficiency.rotor", [], [9, 4], anchor="rotor: 9"),
    appended("scenario-time-negative", "scenario:\n  - {t: -1.0, add_mass: 0.01}\n",
         "scenario[0].t", [], [-1], anchor="t: -1.0"),
    appended("scenario-unknown-event", "scenario:\n  - {t: 1.0, explode: true}\n",
         "scenario[0].explode", ["unknown", "explode"], anchor="explode"),
    case("trim-too-heavy-to-hover", "  mass: 0.5", "  mass: 2.0", "vehicle", ["hover", "heavy"], [19.62, 16],
         anchor="vehicle:"),
    case("layout-rank-deficient-yaw", ROTORS_BLOCK, ROTORS_BLOCK.replace("c: -0.01", "c: 0.01"), "vehicle", ["rank 3", "tau_z"],
         anchor="vehicle:"),
    case("layout-rank-deficient-roll", ROTORS_BLOCK, ROTORS_BLOCK.replace("y: -0.1", "y: 0.0").replace("y: 0.1", "y: 0.0"),
         "vehicle", ["rank 3", "tau_x"], anchor="vehicle:"),
    # -- estimation (issue 7)
    case("estimation-latency-too-long", "version: 1\n", "version: 1\nestimation:\n  sensors:\n    mocap: {latency: 80}\n",
         "estimation.sensors.mocap.latency", ["integer"], [80, 0, 50], anchor="    mocap:"),
    case("estimation-dropout-one", "version: 1\n", "version: 1\nestimation:\n  sensors:\n    mocap:\n      dropout: 1.0\n",
         "estimation.sensors.mocap.dropout", [], [1, 0], anchor="      dropout"),
    case("estimation-gyro-rate-negative", "version: 1\n",
         "version: 1\nestimation:\n  sensors:\n    gyro:\n      rate_hz: -100\n",
         "estimation.sensors.gyro.rate_hz", [], [-100, 1, 10000], anchor="      rate_hz"),
    case("estimation-estimator-typo", "version: 1\n", "version: 1\nestimation:\n  position:\n    estimator: kalmann\n",
         "estimation.position.estimator", ["kalman", "ideal"], anchor="    estimator"),
    case("estimation-crossover-typo", "version: 1\n", "version: 1\nestimation:\n  attitude:\n    crossover: 1.0\n",
         "estimation.attitude.crossover", ["did you mean 'crossover_hz'"], anchor="    crossover"),
    case("layout-single-rotor", ROTORS_BLOCK, ROTORS_BLOCK[: ROTORS_BLOCK.index("    - {")], "vehicle",
         ["hover"], [4.905, 4], anchor="vehicle:"),
]  # fmt: skip

#: Issue 11: values that cannot be physical or that make the arithmetic non-finite, rotor counts
#: that disagree, and YAML features misused (merge keys, recursive aliases, control characters).
FIVE_ROTOR_MODEL = "controller:\n  model:\n    rotors: [" + ", ".join([R1, R2, R3, R1, R2]) + "]\n"
ISSUE_11 = [
    case("gravity-zero", "  gravity: 9.81", "  gravity: 0", "vehicle.gravity", [], [0, 0.1]),
    case("gravity-below-flight", "  gravity: 9.81", "  gravity: 0.01", "vehicle.gravity", [], [0.01, 0.1]),
    case("mass-underflows", "  mass: 0.5", "  mass: 1e-320", "vehicle.mass", [], [1e-4]),
    case("inertia-underflows", "  inertia: [0.004, 0.004, 0.007]", "  inertia: [1e-300, 1e-300, 1e-300]",
         "vehicle.inertia*", [], [1e-10]),
    case("inertia-matrix-underflows", "  inertia: [0.004, 0.004, 0.007]",
         "  inertia: [[1e-20, 0, 0], [0, 1e-20, 0], [0, 0, 1.5e-20]]", "vehicle.inertia", [], [1e-10]),
    appended("controller-model-gravity-zero", "controller:\n  model: {gravity: 0.0}\n",
             "controller.model.gravity", [], [0, 0.1], anchor="model:"),
    case("kalman-measurement-noise-underflows", "version: 1\n",
         "version: 1\nestimation:\n  position:\n    estimator: kalman\n    measurement_noise: 1e-200\n",
         "estimation.position.measurement_noise", [], [1e-6], anchor="    measurement_noise"),
    case("kalman-process-noise-underflows", "version: 1\n",
         "version: 1\nestimation:\n  position:\n    estimator: kalman\n    process_noise: 1e-300\n",
         "estimation.position.process_noise", [], [1e-6], anchor="    process_noise"),
    appended("controller-model-five-rotors", FIVE_ROTOR_MODEL, "controller.model.rotors",
             [r"rotors"], [5, 4], anchor="    rotors: ["),
    appended("scenario-event-changes-rotor-count",
             "scenario:\n  - t: 1.0\n    vehicle:\n      rotors: [" + ", ".join([R1, R2, R3, R1, R2]) + "]\n",
             "scenario[0].vehicle", [r"number of rotors"], [4, 5], anchor="      rotors: ["),
    case("merge-key-not-a-mapping", "  gravity: 9.81\n", "  gravity: 9.81\n  <<: 5\n", "vehicle*",
         [r"merge"], anchor="<<: 5"),
    case("recursive-alias", "  cog_offset: [0.0, 0.0]", "  cog_offset: &loop [0.0, *loop]", "vehicle.cog_offset*",
         [r"recursive"], anchor="cog_offset"),
    case("nul-byte", "description: a valid quad", "description: a valid \x00quad", None,
         [r"U\+0000"], anchor="description"),
    case("bel-byte", R2, R2.replace("efficiency: 1.0", "efficiency: 1.0\x07"), None, [r"U\+0007"]),
    case("escape-byte", "name: Test quad", "name: Test \x1b[31mquad", None, [r"U\+001B"], anchor="name:"),
]  # fmt: skip

# ------------------------------------------------------------ duplicate keys
DUPLICATE_KEYS = [
    pytest.param("  gravity: 9.81\n", "  gravity: 9.81\n  mass: 0.6\n", "mass", "mass: 0.6", id="vehicle-mass"),
    pytest.param("version: 1\n", "version: 1\nname: Other\n", "name", "name: Other", id="top-level-name"),
    pytest.param(R1, R1.replace("y: -0.1", "x: -0.2"), "x", "x: -0.2", id="rotor1-x-flow"),
    pytest.param("      efficiency: 1.0\n", "      efficiency: 1.0\n      c: 0.02\n", "c", "c: 0.02",
                 id="rotor0-c-block"),
]  # fmt: skip

# ------------------------------------------------------------ unsafe YAML tags
#: ``{marker}``: a file the tag would create if it ran (see :meth:`Malformed.data`).
UNSAFE_TAGS = [
    pytest.param("name: !!python/object/apply:os.system ['touch {marker}']\n", "name:", id="apply-os-system"),
    pytest.param("  mass: !!python/object/apply:os.system ['touch {marker}']\n", "mass:", id="apply-in-vehicle"),
    pytest.param("name: !!python/object/new:os.system ['touch {marker}']\n", "name:", id="object-new"),
    pytest.param("name: !!python/name:os.system\n", "name:", id="python-name"),
    pytest.param("  mass: !!python/object/apply:builtins.float ['0.5']\n", "mass:", id="apply-float"),
    pytest.param("name: !!python/tuple [a, b]\n", "name:", id="python-tuple"),
]


def unsafe_tag_text(template: str, marker) -> str:
    line = template.replace("{marker}", str(marker))
    old = "  mass: 0.5\n" if line.startswith("  mass") else "name: Test quad\n"
    return mutate(old, line)


# ------------------------------------------------------------ whole documents
NOT_A_MAPPING = [
    pytest.param("", "empty", id="empty"),
    pytest.param("# only a comment\n\n", "empty", id="comments-only"),
    pytest.param("~\n", "empty", id="null-document"),
    pytest.param("- name: a\n- name: b\n", r"mapping|dict", id="top-level-list"),
    pytest.param("just some text\n", r"mapping|dict", id="top-level-scalar"),
]

INVALID_YAML = [
    pytest.param("name: a\nvehicle: [1, 2\n", 3, id="unclosed-flow-list"),
    pytest.param("name: a\n\tvehicle: {}\n", 2, id="tab-indent"),
    pytest.param("name: a\nvehicle:\n  mass: 1\n mass2: 2\n", 4, id="bad-indent"),
]

NON_UTF8 = [
    pytest.param(mutate("Test quad", "Test quad caf\xe9").encode("latin-1"), id="latin-1"),
    pytest.param(BASE.encode("utf-16"), id="utf-16"),
    pytest.param(b"name: \xff\xfe\x00\n", id="garbage-bytes"),
]

#: The contract: the message names the value found, for non-numeric fields too.
VALUE_NAMED = [
    pytest.param("name: Test quad", "name: 42", 42, id="name-42"),
    pytest.param(ROTORS_BLOCK, "  rotors: 7\n", 7, id="rotors-7"),
]

OVER_SIZE_TEXT = BASE + "#" + "x" * MIB + "\n"  # 1 MiB + the base: over the limit
HUGE_INTEGER_TEXT = mutate("  mass: 0.5", "  mass: 1" + "0" * 400)
DEEP_NESTING_TEXT = "name: a\nvehicle: " + "[" * 2000 + "]" * 2000 + "\n"
SIZE_LIMIT = r"1048576|1 ?MiB"


# ------------------------------------------------------------ the flat corpus
@dataclass(frozen=True)
class Malformed:
    """One malformed preset and what its message must say.

    ``path``: the field path (a trailing ``*`` matches as a prefix), or None where the fault has
    none (a YAML error); ``line``: the 1-based line the message must name, or None;
    ``words``: regular expressions (case-insensitive) the message must match; ``numbers``:
    values that must appear as numbers in the message outside its location; ``bug``: a known
    bug that makes the case fail today (the tests mark it xfail, strict).
    """

    id: str
    content: str | bytes
    path: str | None = None
    line: int | None = None
    words: tuple = ()
    numbers: tuple = ()
    bug: str | None = None

    def data(self, marker: Path | str = "/nonexistent/nrotor-marker") -> bytes:
        """The file's bytes; ``{marker}`` (the file an unsafe tag would create) is filled in."""
        if isinstance(self.content, bytes):
            return self.content
        return self.content.replace("{marker}", str(marker)).encode("utf-8")

    @property
    def marker(self) -> bool:
        return isinstance(self.content, str) and "{marker}" in self.content


def check_message(msg: str, case: Malformed, *, strip=()) -> None:
    """Assert that ``msg`` (a notification, stderr, ``str(err)``) says what ``case`` expects.

    ``strip``: texts (the file name, its folder) removed before numbers are looked for, so
    digits in them cannot stand in for the value found or the bound.
    """
    if case.path:
        assert case.path.rstrip("*") in msg, f"field path {case.path!r} not in {msg!r}"
    if case.line:
        assert re.search(rf"\(line {case.line}\)|\bline {case.line}\b", msg), f"line {case.line} not in {msg!r}"
    for word in case.words:
        assert re.search(word, msg, re.IGNORECASE), f"{word!r} not in {msg!r}"
    if case.numbers:
        rest = msg
        for part in (*strip, f"(line {case.line})" if case.line else None):
            if part:
                rest = rest.replace(str(part), " ")
        rest = re.sub(r"[A-Za-z_][\w.]*\[\d+\][\w.\[\]]*", " ", rest)  # field paths with indices
        found = numbers_in(rest)
        for value in case.numbers:
            assert any(math.isclose(value, f, rel_tol=1e-9, abs_tol=1e-12) for f in found), (value, msg)


def _from_params(params, build):
    return [build(p.id, *p.values) for p in params]


def _field(id_, old, new, path, words, numbers, anchor):
    text = mutate(old, new)
    return Malformed(id_, text, path, line_containing(text, anchor) if anchor else None, tuple(words),
                     tuple(numbers))  # fmt: skip


def _duplicate(id_, old, new, key, second):
    text = mutate(old, new)
    return Malformed(f"duplicate-{id_}", text, None, line_containing(text, second), ("duplicate", f"'{key}'"))


def _tag(id_, template, anchor):
    text = unsafe_tag_text(template, "{marker}")
    return Malformed(f"tag-{id_}", text, None, line_containing(text, anchor), (r"\btags?\b",))


CORPUS: list[Malformed] = [
    *_from_params(MALFORMED, _field),
    *_from_params(MORE_FIELDS, _field),
    *_from_params(ISSUE_11, _field),
    *_from_params(DUPLICATE_KEYS, _duplicate),
    *_from_params(UNSAFE_TAGS, _tag),
    *_from_params(NOT_A_MAPPING, lambda id_, text, word: Malformed(f"document-{id_}", text, words=(word,))),
    *_from_params(INVALID_YAML, lambda id_, text, line: Malformed(f"yaml-{id_}", text, line=line, words=("yaml",))),
    *_from_params(NON_UTF8, lambda id_, data: Malformed(f"encoding-{id_}", data, words=(r"utf-?8",))),
    *_from_params(VALUE_NAMED, lambda id_, old, new, value: Malformed(f"value-{id_}", mutate(old, new),
                                                                      numbers=(value,))),
    Malformed("size-over-1-MiB", OVER_SIZE_TEXT.encode(), words=(SIZE_LIMIT,)),
    Malformed("huge-integer", HUGE_INTEGER_TEXT, "vehicle.mass", line_containing(HUGE_INTEGER_TEXT, "mass:")),
    Malformed("deep-nesting", DEEP_NESTING_TEXT, words=("nested",)),
    Malformed("integer-over-4300-digits", mutate("  mass: 0.5", "  mass: 1" + "0" * 5000), "vehicle.mass",
              line_containing(BASE, "  mass: 0.5"), words=("characters",)),
    Malformed("name-lone-surrogate", mutate("name: Test quad", 'name: "quad \\ud800"'), "name",
              line_containing(BASE, "name: Test quad"), words=("surrogate",)),
]  # fmt: skip

assert len({c.id for c in CORPUS}) == len(CORPUS), "corpus ids must be unique"


def corpus_params(cases=CORPUS):
    """``pytest.param(case, id=case.id)`` for each case, known bugs marked xfail (strict)."""
    return [pytest.param(c, id=c.id, marks=[pytest.mark.xfail(strict=True, reason=c.bug)] if c.bug else [])
            for c in cases]  # fmt: skip
