"""Preset loading, validation and writing (``nrotor_core.presets``).

The malformed presets come from ``tests/malformed_corpus.py`` (shared with the CLI
and dashboard tests): one valid base text, one fault at a time, so each case knows
the field path and YAML line it must be reported at.
Messages are checked for the field path, the line, the value found / the
allowed bound (as numbers in the message) and a key word of the reason, not
for exact wording.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import nrotor_core as nc
from malformed_corpus import (
    BASE,
    DEEP_NESTING_TEXT,
    DUPLICATE_KEYS,
    HUGE_INTEGER_TEXT,
    INVALID_YAML,
    MALFORMED,
    MIB,
    MORE_FIELDS,
    NON_UTF8,
    NOT_A_MAPPING,
    OVER_SIZE_TEXT,
    R1,
    R2,
    R3,
    UNSAFE_TAGS,
    VALUE_NAMED,
    Malformed,
    check_message,
    corpus_params,
    line_containing,
    message_without_location,
    mutate,
    numbers_in,
    unsafe_tag_text,
)
from nrotor_core.validation import LIMITS

MASS_LIMIT = LIMITS["vehicle.mass"]

PRESETS_DIR = Path(__file__).resolve().parent.parent / "presets"
SHIPPED = sorted(PRESETS_DIR.glob("*.yaml"))


def write(tmp_path: Path, text, name: str = "preset.yaml") -> Path:
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    return p


def load_error(path) -> nc.PresetError:
    with pytest.raises(nc.PresetError) as info:
        nc.load_preset(path)
    return info.value


def test_base_preset_is_valid(tmp_path):
    p = nc.load_preset(write(tmp_path, BASE))
    assert p.name == "Test quad"
    assert p.vehicle.n_rotors == 4
    assert p.vehicle.mass == 0.5


def test_preset_error_is_a_value_error():
    assert issubclass(nc.PresetError, ValueError)
    assert issubclass(nc.PresetError, nc.NRotorError)


# ---------------------------------------------------------------- malformed
@pytest.mark.parametrize("old, new, path, words, numbers, anchor", MALFORMED + MORE_FIELDS)
def test_malformed_field_is_reported_with_path_line_and_reason(tmp_path, old, new, path, words, numbers, anchor):
    text = mutate(old, new)
    file = write(tmp_path, text)
    err = load_error(file)
    msg = str(err)

    # field path, as attribute and in the message
    if path.endswith("*"):
        assert err.path is not None and err.path.startswith(path[:-1]), (err.path, msg)
    else:
        assert err.path == path, msg
    assert err.path in msg
    # the YAML line, as attribute and as "(line N)"
    if anchor is not None:
        expected_line = line_containing(text, anchor)
        assert err.line == expected_line, msg
        assert f"(line {expected_line})" in msg
    # the file it came from
    assert str(file) in msg
    # a key word of the reason (regular expressions, case-insensitive)
    for word in words:
        assert re.search(word, msg, re.IGNORECASE), f"{word!r} not in {msg!r}"
    # the value found and the bound allowed, as numbers in the message proper
    found = numbers_in(message_without_location(err))
    for value in numbers:
        assert any(math.isclose(value, f, rel_tol=1e-9, abs_tol=1e-12) for f in found), (value, msg)

    # the same fault in text (no file) gives the same path and line
    with pytest.raises(nc.PresetError) as info:
        nc.parse_preset(text)
    assert (info.value.path, info.value.line) == (err.path, err.line)


@pytest.mark.parametrize("case", corpus_params())
def test_every_corpus_case_is_a_preset_error_from_text_and_file(tmp_path, case: Malformed):
    """The whole corpus (the one the CLI and dashboard tests use) through the API, bytes and file."""
    marker = tmp_path / "executed"
    data = case.data(marker)
    err = preset_error_or_fail(lambda d: nc.parse_preset(d, source="upload.yaml"), data)
    check_message(str(err), case, strip=("upload.yaml",))
    file = write(tmp_path, data, "case.yaml")
    err_file = preset_error_or_fail(nc.load_preset, file)
    check_message(str(err_file), case, strip=(str(file),))
    assert str(file) in str(err_file)
    assert not marker.exists(), "a YAML tag was executed"


@pytest.mark.parametrize("old, new, value", VALUE_NAMED)
def test_error_names_the_value_found(old, new, value):
    """The contract: the message names the value found, for non-numeric fields too."""
    with pytest.raises(nc.PresetError) as info:
        nc.parse_preset(mutate(old, new))
    found = numbers_in(message_without_location(info.value))
    assert value in found, str(info.value)


# ------------------------------------------------------------ duplicate keys
@pytest.mark.parametrize("old, new, key, second", DUPLICATE_KEYS)
def test_duplicate_key_is_rejected_with_its_line(tmp_path, old, new, key, second):
    text = mutate(old, new)
    err = load_error(write(tmp_path, text))
    msg = str(err)
    assert re.search("duplicate", msg, re.IGNORECASE), msg
    assert f"'{key}'" in msg or f'"{key}"' in msg
    expected_line = line_containing(text, second)
    assert err.line == expected_line
    assert re.search(rf"\bline {expected_line}\b", msg), msg


def test_duplicate_key_error_names_the_field_path():
    """The contract: a PresetError's message names the field path, here ``vehicle.rotors[1].x``."""
    text = mutate(R1, R1.replace("y: -0.1", "x: -0.2"))
    with pytest.raises(nc.PresetError) as info:
        nc.parse_preset(text)
    assert "vehicle.rotors[1].x" in str(info.value), str(info.value)


# ------------------------------------------------------------ keys that look like paths
@pytest.mark.parametrize(
    "written, key",
    [('"ma.ss"', "ma.ss"), ('"ma[ss"', "ma[ss"), ('"rotors[0]"', "rotors[0]"), ('"x]"', "x]"), ('"a b"', "a b")]
    + [("'say \"hi\"'", 'say "hi"'), ("5", "5"), ("null", "None"), ("2.5", "2.5")],
)
def test_an_unknown_key_that_looks_like_a_path_is_blamed_on_its_own_line(written, key):
    """A key with a dot, a bracket, a space or a number's text cannot pose as a deeper field or
    send the message to its parent's line: the path quotes it and reads back to it."""
    text = mutate("  gravity: 9.81\n", f"  gravity: 9.81\n  {written}: 1\n")
    with pytest.raises(nc.PresetError) as info:
        nc.parse_preset(text)
    err = info.value
    assert err.line == line_containing(text, f"  {written}: 1"), str(err)
    assert err.path.startswith("vehicle[") and json.loads(err.path[len("vehicle[") : -1]) == key, err.path
    assert "list positions" not in str(err)  # "rotors[0]" inside the key is no rotor position


# ------------------------------------------------------------ unsafe YAML tags
@pytest.mark.parametrize("template, anchor", UNSAFE_TAGS)
def test_object_constructing_tags_are_rejected_and_never_run(tmp_path, template, anchor):
    marker = tmp_path / "executed"
    text = unsafe_tag_text(template, marker)
    err = load_error(write(tmp_path, text))
    assert re.search(r"\btags?\b", str(err), re.IGNORECASE), str(err)
    assert err.line == line_containing(text, anchor)
    assert not marker.exists(), "the YAML tag was executed"


# ------------------------------------------------------------ whole documents
@pytest.mark.parametrize("text, word", NOT_A_MAPPING)
def test_document_that_is_not_a_preset_mapping(tmp_path, text, word):
    err = load_error(write(tmp_path, text))
    assert re.search(word, str(err), re.IGNORECASE), str(err)
    with pytest.raises(nc.PresetError):
        nc.parse_preset(text)


@pytest.mark.parametrize("text, line", INVALID_YAML)
def test_invalid_yaml_is_a_preset_error_with_line(tmp_path, text, line):
    err = load_error(write(tmp_path, text))
    assert re.search("yaml", str(err), re.IGNORECASE), str(err)
    assert err.line == line
    assert re.search(rf"\bline {line}\b", str(err))


def preset_error_or_fail(func, arg) -> nc.PresetError:
    """Call ``func(arg)``, expecting a PresetError; any other exception fails with a one-line message."""
    leaked = "no exception"
    try:
        func(arg)
    except nc.PresetError as err:
        return err
    except Exception as err:  # noqa: BLE001 - the point: which exception leaked
        leaked = f"{type(err).__name__}: {str(err)[:200]}"
    pytest.fail(f"expected PresetError, got {leaked}", pytrace=False)


def test_huge_integer_is_a_preset_error_not_a_crash():
    """`mass: 1000...0` (401 digits) is a number out of range, not an OverflowError."""
    text = HUGE_INTEGER_TEXT
    err = preset_error_or_fail(nc.parse_preset, text)
    assert err.path == "vehicle.mass"
    assert err.line == line_containing(text, "mass:")


def test_deeply_nested_yaml_is_a_preset_error_not_a_crash(tmp_path):
    """A 4 kB file of nested brackets must be rejected as bad input, not raise RecursionError."""
    preset_error_or_fail(nc.load_preset, write(tmp_path, DEEP_NESTING_TEXT))


# ------------------------------------------------------------------- files
def test_missing_file(tmp_path):
    path = tmp_path / "no_such_preset.yaml"
    err = load_error(path)
    assert str(path) in str(err)
    assert re.search(r"cannot read|no such|not found|does not exist", str(err), re.IGNORECASE)


def test_directory_instead_of_file(tmp_path):
    err = load_error(tmp_path)
    assert str(tmp_path) in str(err)


def test_file_over_1_mib_is_rejected(tmp_path):
    text = OVER_SIZE_TEXT
    path = write(tmp_path, text)
    assert path.stat().st_size > MIB
    err = load_error(path)
    assert str(path) in str(err)
    assert re.search(r"1048576|1 ?MiB", str(err)), str(err)
    with pytest.raises(nc.PresetError):
        nc.parse_preset(text.encode())


def test_file_of_exactly_1_mib_is_accepted(tmp_path):
    pad = MIB - len(BASE.encode()) - 2
    path = write(tmp_path, BASE + "#" + "x" * pad + "\n")
    assert path.stat().st_size == MIB
    assert nc.load_preset(path).name == "Test quad"


@pytest.mark.parametrize("data", NON_UTF8)
def test_non_utf8_file_is_rejected(tmp_path, data):
    path = write(tmp_path, data)
    err = load_error(path)
    assert str(path) in str(err)
    assert re.search(r"utf-?8", str(err), re.IGNORECASE), str(err)
    with pytest.raises(nc.PresetError):
        nc.parse_preset(data)


# --------------------------------------------------------- accepted inputs
@pytest.mark.parametrize(
    "old, new, get, expected",
    [
        pytest.param("  mass: 0.5", "  mass: 5e-1", lambda v: v.mass, 0.5, id="5e-1"),
        pytest.param("  mass: 0.5", "  mass: 5E-1", lambda v: v.mass, 0.5, id="5E-1"),
        pytest.param("  gravity: 9.81", "  gravity: 1e1", lambda v: v.gravity, 10.0, id="1e1"),
        pytest.param("  gravity: 9.81", "  gravity: 1e+1", lambda v: v.gravity, 10.0, id="1e+1"),
        pytest.param("  inertia: [0.004, 0.004, 0.007]", "  inertia: [4e-3, 4e-3, 7e-3]",
                     lambda v: np.diag(v.inertia).tolist(), [0.004, 0.004, 0.007], id="inertia-4e-3"),
        pytest.param("  motor_time_constant: 0.0", "  motor_time_constant: 2e-2",
                     lambda v: v.motor_time_constant, 0.02, id="2e-2"),
        pytest.param("      thrust_max: 4.0", "      thrust_max: 4e0", lambda v: v.rotors[0].thrust_max, 4.0,
                     id="4e0"),
        pytest.param(R3, R3.replace("c: 0.01", "c: 1e-2"), lambda v: v.rotors[3].c, 0.01, id="rotor-1e-2"),
        pytest.param("  mass: 0.5", "  mass: 1.5e0", lambda v: v.mass, 1.5, id="1.5e0"),
    ],
)  # fmt: skip
def test_exponent_floats_without_dot_parse_as_numbers(old, new, get, expected):
    v = nc.parse_preset(mutate(old, new)).vehicle
    assert get(v) == expected


def test_optional_fields_default():
    text = """\
name: Minimal
vehicle:
  mass: 1.0
  inertia: [0.01, 0.01, 0.018]
  rotors:
    - {x: 0.2, y: 0.0, c: 0.01, thrust_max: 5.0}
    - {x: 0.0, y: 0.2, c: -0.01, thrust_max: 5.0}
    - {x: -0.2, y: 0.0, c: 0.01, thrust_max: 5.0}
    - {x: 0.0, y: -0.2, c: -0.01, thrust_max: 5.0}
"""
    p = nc.parse_preset(text)
    v = p.vehicle
    assert v.gravity == 9.81
    assert tuple(v.cog_offset) == (0.0, 0.0)
    assert tuple(v.body_drag) == (0.0, 0.0, 0.0)
    assert v.motor_time_constant == 0.0
    for r in v.rotors:
        assert r.thrust_min == 0.0
        assert r.efficiency == 1.0
    assert p.version == 1
    assert p.description == ""


def test_inertia_forms():
    principal = nc.parse_preset(BASE).vehicle.inertia
    np.testing.assert_array_equal(principal, np.diag([0.004, 0.004, 0.007]))
    J = [[0.004, 0.0005, -0.0002], [0.0005, 0.0045, 0.0001], [-0.0002, 0.0001, 0.007]]
    text = mutate("  inertia: [0.004, 0.004, 0.007]", f"  inertia: {J}")
    np.testing.assert_array_equal(nc.parse_preset(text).vehicle.inertia, np.array(J))


def test_preset_fields(tmp_path):
    p = nc.load_preset(write(tmp_path, BASE))
    assert p.name == "Test quad"
    assert p.description == "a valid quad, the base of the malformed cases"
    v = p.vehicle
    assert isinstance(v, nc.Vehicle)
    assert [(r.x, r.y, r.c) for r in v.rotors] == [
        (0.1, -0.1, -0.01), (-0.1, -0.1, 0.01), (-0.1, 0.1, -0.01), (0.1, 0.1, 0.01)
    ]  # fmt: skip


# ------------------------------------------------------------ shipped presets
def test_presets_are_shipped():
    assert len(SHIPPED) >= 4, SHIPPED


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_preset_validates_and_round_trips(path):
    p = nc.load_preset(path)
    assert isinstance(p.name, str) and p.name.strip()
    v = p.vehicle
    assert v.n_rotors >= 1
    assert v.mass > 0
    assert np.all(np.linalg.eigvalsh(v.inertia) > 0)
    assert nc.parse_preset(nc.dump_preset(p)) == p


# --------------------------------------------------------------- round trip
def assert_round_trip(preset: nc.Preset) -> None:
    text = nc.dump_preset(preset)
    assert isinstance(yaml.safe_load(text), dict)  # plain YAML, no Python tags
    back = nc.parse_preset(text)
    assert back == preset
    assert back.name == preset.name
    assert back.description == preset.description
    np.testing.assert_array_equal(back.vehicle.inertia, preset.vehicle.inertia)
    assert back.vehicle.rotors == preset.vehicle.rotors
    assert back.estimation == preset.estimation


def octo_vehicle() -> nc.Vehicle:
    """A 6 kg octo-x, 0.5 m arms, spins alternating, 15 N per rotor (explicit numbers)."""
    rotors = []
    for k in range(8):
        angle = math.radians(-22.5 + 45.0 * k)
        rotors.append(nc.Rotor(x=0.5 * math.cos(angle), y=0.5 * math.sin(angle), c=0.02 * (-1) ** (k + 1),
                               thrust_max=15.0))  # fmt: skip
    return nc.Vehicle(mass=6.0, inertia=[0.2, 0.2, 0.36], rotors=tuple(rotors))


def test_round_trip_non_diagonal_inertia_cog_offset_damaged_rotors():
    v = octo_vehicle().replace(
        inertia=[[0.2, 0.01, -0.003], [0.01, 0.21, 0.002], [-0.003, 0.002, 0.36]],
        cog_offset=(0.012, -0.007),
        body_drag=(0.1, 0.2, 0.3),
        motor_time_constant=0.025,
        gravity=9.80665,
    )
    # rotor 1 failed, rotor 4 at 70 % with a raised minimum thrust: an octo still hovers on the rest
    v = v.with_rotor(0, efficiency=0.0).with_rotor(3, efficiency=0.7, thrust_min=0.3)
    preset = nc.Preset(name="Damaged: rotor 1 off, rotor 4 at 70 %", vehicle=v, description="two\nlines")
    assert_round_trip(preset)
    back = nc.parse_preset(nc.dump_preset(preset)).vehicle
    assert back.rotors[0].efficiency == 0.0
    assert back.rotors[3].efficiency == 0.7
    assert back.rotors[3].thrust_min == 0.3
    assert tuple(back.cog_offset) == (0.012, -0.007)
    assert back.inertia[0, 1] == back.inertia[1, 0] == 0.01
    assert back.inertia[0, 2] == -0.003


def finite(lo, hi, **kw):
    return st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False, **kw)


@st.composite
def inertias(draw):
    """Principal moments that form a rigid body (J1 + J2 > J3), as 3 values or rotated to a full 3x3."""
    a = draw(finite(1e-6, 100.0))
    b = draw(finite(0.2 * a, min(5.0 * a, 1000.0)))
    lo, hi = abs(a - b), a + b
    c = draw(finite(lo + 0.01 * (hi - lo), hi - 0.01 * (hi - lo)))
    if draw(st.booleans()):
        return [a, b, c]
    q = np.array(draw(st.lists(finite(-1, 1), min_size=4, max_size=4)))
    if np.linalg.norm(q) < 0.1:
        q = np.array([1.0, 0.2, 0.3, 0.4])
    w, x, y, z = q / np.linalg.norm(q)
    R = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip
    J = R @ np.diag([a, b, c]) @ R.T
    return (0.5 * (J + J.T)).tolist()


@st.composite
def hoverable_vehicles(draw):
    """Random valid vehicles that can hover and actuate every torque (a preset must be flyable).

    Rotors come in groups of four about the CoG: (p, c), (-p, c), (q, -c), (-q, -c),
    so equal produced thrusts ``f`` balance every torque; every rotor's limits
    (scaled by its efficiency in [0.5, 1]) contain ``f``, and the mass is ``N f / g``.
    The whole pattern is shifted by a random CoG offset.
    """
    g = draw(finite(1.0, 100.0))
    f = draw(finite(1e-3, 50.0))
    cog = (draw(finite(-10, 10)), draw(finite(-10, 10)))
    rotors = []
    for _ in range(draw(st.integers(1, 3))):
        c = draw(finite(0.0, 1.0))
        for sign_c in (1.0, -1.0):
            px, py = draw(finite(-10, 10)), draw(finite(-10, 10))
            for sign_p in (1.0, -1.0):
                t_min = draw(st.one_of(st.just(0.0), finite(0.0, f)))
                t_max = draw(finite(2.0 * f, 1.0e4))
                eff = draw(st.one_of(st.just(1.0), finite(0.5, 1.0)))
                rotors.append(nc.Rotor(x=cog[0] + sign_p * px, y=cog[1] + sign_p * py, c=sign_c * c,
                                       thrust_min=t_min, thrust_max=t_max, efficiency=eff))  # fmt: skip
    assume(MASS_LIMIT.contains(len(rotors) * f / g))
    vehicle = nc.Vehicle(
        mass=len(rotors) * f / g,
        gravity=g,
        inertia=draw(inertias()),
        rotors=tuple(rotors),
        cog_offset=cog,
        body_drag=tuple(draw(st.lists(finite(0, 100), min_size=3, max_size=3))),
        motor_time_constant=draw(finite(0.0, 1.0)),
    )
    # rank 4 needs some p, q not parallel and c != 0 (a preset must actuate every torque)
    assume(nc.actuation_report(vehicle).full_rank)
    return vehicle


@st.composite
def estimations(draw):
    """Random valid ``estimation:`` sections (issue 7)."""
    from nrotor_core.config import estimation as ne

    vec = lambda lim: st.lists(finite(lim.low, lim.high), min_size=3, max_size=3).map(tuple)  # noqa: E731
    rate = finite(1.0, 10000.0)
    gyro = ne.GyroConfig(draw(rate), draw(finite(0, 10)), draw(vec(ne.LIMITS["gyro.bias"])), draw(finite(0, 1)))
    acc = ne.AccelerometerConfig(draw(rate), draw(finite(0, 100)), draw(vec(ne.LIMITS["accelerometer.bias"])))
    mocap = ne.MocapConfig(draw(rate), draw(finite(0, 1)), draw(finite(0, 1)), draw(st.integers(0, 50)),
                           draw(finite(0, 1, exclude_max=True)))  # fmt: skip
    top = gyro.rate_hz / (2 * math.pi)
    att = ne.AttitudeEstimatorConfig(draw(st.sampled_from(ne.ATTITUDE_ESTIMATORS)),
                                     draw(st.sampled_from(ne.ATTITUDE_SOURCES)),
                                     draw(finite(0, min(100.0, top), exclude_min=True, exclude_max=True)))  # fmt: skip
    q, r = ne.LIMITS["position.process_noise"], ne.LIMITS["position.measurement_noise"]
    pos = ne.PositionEstimatorConfig(draw(st.sampled_from(ne.POSITION_ESTIMATORS)),
                                     draw(finite(q.low, q.high)), draw(finite(r.low, r.high)),
                                     draw(st.booleans()))  # fmt: skip
    return ne.EstimationConfig(draw(st.integers(0, ne.MAX_SEED)), gyro, acc, mocap, att, pos)


@st.composite
def presets(draw):
    name = draw(st.text(min_size=1, max_size=40).filter(lambda s: s.strip()))
    description = draw(st.text(max_size=80))
    return nc.Preset(name=name, vehicle=draw(hoverable_vehicles()), description=description,
                     estimation=draw(estimations()))  # fmt: skip


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(presets())
def test_round_trip_random_valid_vehicles(preset):
    assert_round_trip(preset)


# ------------------------------------------------------------ special files (issue 11)
def _load_in_child(path: str, timeout: float = 60.0):
    """``nc.load_preset(path)`` in a child process: returns (error text or None, seconds); a
    hang or a run-away read fails the test instead of the whole suite."""
    code = ("import sys, time, resource, nrotor_core as nc\n"
            "resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))\n"  # reading /dev/zero to the end dies here
            "t0 = time.perf_counter()\n"
            "try:\n    nc.load_preset(sys.argv[1]); print('LOADED')\n"
            "except nc.PresetError as err:\n    print(err)\n")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code, path], capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_a_named_pipe_is_refused_at_once(tmp_path):
    fifo = tmp_path / "preset.yaml"
    os.mkfifo(fifo)  # no writer: opening it for reading blocks forever unless refused
    msg = _load_in_child(str(fifo))
    assert str(fifo) in msg and "named pipe" in msg and "regular file" in msg


@pytest.mark.parametrize("path, kind", [("/dev/zero", "device"), ("/dev/null", "device"), ("/", "directory")])
def test_devices_and_folders_are_refused_without_reading_them(path, kind):
    msg = _load_in_child(path)
    assert path in msg and kind in msg and "regular file" in msg


def test_an_oversized_file_is_refused_without_reading_it_whole(tmp_path):
    big = tmp_path / "big.yaml"
    with open(big, "wb") as f:
        f.truncate(5 * MIB)  # sparse: 5 MiB of zeros the reader must not take in
    with pytest.raises(nc.PresetError, match=r"1048576") as exc:
        nc.load_preset(big)
    assert exc.value.source == str(big)


def test_a_scenario_element_change_names_the_rotor_by_number_and_position():
    """presets/README.md: an element change counts list positions from 0 (position 1 is rotor 2); a
    position past the end is named as both, with the rotors the vehicle has (issue 11)."""
    from nrotor_core.changes import apply_change

    cf = nc.load_preset(PRESETS_DIR / "crazyflie2.yaml")
    after = apply_change(cf, {"vehicle": {"rotors": {1: {"efficiency": 0.9}}}})
    assert [rotor.efficiency for rotor in after.vehicle.rotors] == [1.0, 0.9, 1.0, 1.0]  # rotor 2
    data = cf.to_dict()
    data["scenario"] = [{"t": 1.0, "vehicle": {"rotors": {4: {"efficiency": 0.5}}}}]
    with pytest.raises(nc.PresetError, match=r"rotor 5 \(position 4\) does not exist .*rotors 1 to 4"):
        nc.preset_from_dict(data)


def test_a_rotor_field_message_names_the_rotor_as_people_count_it():
    text = mutate(R2, R2.replace("thrust_max: 4.0", "thrust_max: -1"))
    with pytest.raises(nc.PresetError) as exc:
        nc.parse_preset(text)
    assert exc.value.path == "vehicle.rotors[2].thrust_max" and "rotor 3" in str(exc.value)


def test_preset_replace_keeps_every_rotor_count_equal_to_the_vehicles():
    """The API's ``Preset.replace`` applies the rule the files and the engine apply: a controller
    model, a belief of efficiencies or a scenario event for another rotor count is refused at
    once, naming the field, not left for a kernel to read past an array's end."""
    import dataclasses

    from nrotor_core.config.scenario import Event

    cf = nc.load_preset(PRESETS_DIR / "crazyflie2.yaml")
    hexa = nc.load_preset(PRESETS_DIR / "hexa_x.yaml")
    six = {"rotors": hexa.vehicle.to_dict()["rotors"]}
    with pytest.raises(nc.PresetError, match="model has 6 rotors but the vehicle has 4") as info:
        cf.replace(controller=dataclasses.replace(cf.controller, model=six))
    assert info.value.path == "controller.model.rotors"
    with pytest.raises(nc.PresetError, match="list of 4 numbers, got a list of 3") as info:
        cf.replace(controller=dataclasses.replace(cf.controller, model={"efficiency": [1.0, 1.0, 0.5]}))
    assert info.value.path == "controller.model.efficiency"
    with_model = cf.replace(controller=dataclasses.replace(cf.controller, model={"efficiency": [1.0, 0.5, 1.0, 1.0]}))
    with pytest.raises(nc.PresetError, match="list of 6 numbers, got a list of 4"):
        with_model.replace(vehicle=hexa.vehicle)  # a hexa under a quad's belief of efficiencies
    failing_six = hexa.replace(scenario=(Event(1.0, "fail_rotor", 6),))
    with pytest.raises(nc.PresetError, match="rotor"):
        failing_six.replace(vehicle=cf.vehicle)  # rotor 6 of a quad
    assert cf.replace(vehicle=hexa.vehicle).vehicle.n_rotors == 6  # a model that follows the vehicle: any count


def test_a_bad_value_in_an_element_change_names_its_own_line():
    """``rotors: {1: ...}`` in a scenario event is an index map: the field's line is found by the
    number, through the map, not left at the event's."""
    text = BASE + "scenario:\n  - t: 1.0\n    vehicle:\n      rotors:\n        1:\n          efficiency: 5\n"
    with pytest.raises(nc.PresetError) as info:
        nc.parse_preset(text)
    assert info.value.path == "scenario[0].vehicle.rotors[1].efficiency"
    assert info.value.line == line_containing(text, "efficiency: 5"), str(info.value)
