"""The ``nrotor`` command line (``nrotor_core.cli``).

Most cases call ``nrotor_core.cli.main(argv)`` in-process; three run the
installed console script to prove the entry point, the exit codes and that
no traceback reaches the user. JSON output is checked against physics
(eq. 2.8, 2.15, 2.17, 4.1, 4.8 / A.10, A.13, A.24), not against numbers
copied from the program.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from malformed_corpus import CORPUS, Malformed, check_message, corpus_params

import nrotor_core as nc
from nrotor_core import cli

PRESETS_DIR = Path(__file__).resolve().parent.parent / "presets"
CRAZYFLIE = PRESETS_DIR / "crazyflie2.yaml"
HEXA = PRESETS_DIR / "hexa_x.yaml"
SHIPPED = sorted(PRESETS_DIR.glob("*.yaml"))
SHIPPED_IDS = [p.stem for p in SHIPPED]

HOVER_STATE = [0.0, 0.0, 1.0] + [0.0] * 9

BAD_MASS_PRESET = """\
name: Bad quad
vehicle:
  mass: -1.0
  inertia: [0.004, 0.004, 0.007]
  rotors:
    - {x: 0.1, y: -0.1, c: -0.01, thrust_max: 4.0}
    - {x: -0.1, y: -0.1, c: 0.01, thrust_max: 4.0}
    - {x: -0.1, y: 0.1, c: -0.01, thrust_max: 4.0}
    - {x: 0.1, y: 0.1, c: 0.01, thrust_max: 4.0}
"""
BAD_MASS_LINE = 3


def rotors_preset(rotors: list[tuple[float, float, float]], mass=0.5, thrust_max=4.0, name="Test") -> str:
    lines = [f"name: {name}", "vehicle:", f"  mass: {mass}", "  inertia: [0.004, 0.004, 0.007]", "  rotors:"]
    lines += [f"    - {{x: {x}, y: {y}, c: {c}, thrust_max: {thrust_max}}}" for x, y, c in rotors]
    return "\n".join(lines) + "\n"


def run(capsys, *argv):
    """``main(argv)`` in-process: (exit code, stdout, stderr)."""
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def run_json(capsys, *argv):
    rc, out, err = run(capsys, *argv, "--json")
    assert rc == 0, err
    assert err == ""
    return json.loads(out)


def run_bad(capsys, *argv):
    """A bad-input run: exit 2, a message on stderr, nothing on stdout, no traceback."""
    rc, out, err = run(capsys, *argv)
    assert rc == 2, (rc, out, err)
    assert err.strip(), "no message on stderr"
    assert "Traceback" not in err
    assert out == ""
    return err


def write(tmp_path, text, name="preset.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def floats(values):
    """Exact decimal text without an exponent (argparse takes '-1e-05' for an option)."""
    return [np.format_float_positional(float(v), unique=True, trim="0") for v in values]


def eom(capsys, preset, state, thrusts):
    data = run_json(capsys, "eom", preset, "--state", *floats(state), "--thrusts", *floats(thrusts))
    return np.array(data["state_dot"])


def trim_thrusts(capsys, preset):
    return np.array(run_json(capsys, "trim", preset)["thrusts"])


def attitude_block(g, a):
    """d p_ddot / d (roll, pitch, yaw) at hover with yaw a, eq. A.10."""
    return g * np.array([[math.sin(a), math.cos(a), 0.0], [-math.cos(a), math.sin(a), 0.0], [0.0, 0.0, 0.0]])


# ------------------------------------------------------------------ validate
@pytest.mark.parametrize("path", SHIPPED, ids=SHIPPED_IDS)
def test_validate_shipped_presets(capsys, path):
    data = run_json(capsys, "validate", path)
    preset = nc.load_preset(path)
    assert data["valid"] is True
    assert data["name"] == preset.name
    assert data["rotors"] == preset.vehicle.n_rotors
    assert data["mass"] == preset.vehicle.mass


def test_validate_text_output_names_the_preset(capsys):
    rc, out, err = run(capsys, "validate", CRAZYFLIE)
    assert rc == 0 and err == ""
    assert nc.load_preset(CRAZYFLIE).name in out


# ---------------------------------------------------------------------- trim
@pytest.mark.parametrize("path", SHIPPED, ids=SHIPPED_IDS)
def test_trim_thrusts_hold_hover(capsys, path):
    """Eq. 4.1: the thrusts add up to m g and produce no torque (eq. 2.8), within the limits."""
    data = run_json(capsys, "trim", path)
    v = nc.load_preset(path).vehicle
    f = np.array(data["thrusts"])
    assert f.shape == (v.n_rotors,)
    assert f.sum() == pytest.approx(v.mass * v.gravity, rel=1e-9)
    x = np.array([r.x for r in v.rotors]) - v.cog_offset[0]
    y = np.array([r.y for r in v.rotors]) - v.cog_offset[1]
    c = np.array([r.c for r in v.rotors])
    scale = v.mass * v.gravity * max(np.abs(x).max(), np.abs(y).max(), np.abs(c).max())
    for torque in (y @ f, x @ f, c @ f):
        assert abs(torque) <= 1e-9 * scale
    lo = np.array([r.thrust_min for r in v.rotors])
    hi = np.array([r.thrust_max for r in v.rotors])
    assert np.all(f >= lo) and np.all(f <= hi)
    # the margin is the distance of the nearest rotor to a limit, and positive for a vehicle that hovers
    assert data["margin"] == pytest.approx(np.minimum(f - lo, hi - f).min(), rel=1e-9)
    assert data["margin"] > 0


def test_trim_crazyflie_thrusts_are_equal(capsys):
    """A symmetric quad-x shares the weight equally: m g / 4 each."""
    v = nc.load_preset(CRAZYFLIE).vehicle
    f = trim_thrusts(capsys, CRAZYFLIE)
    assert f == pytest.approx(np.full(4, v.mass * v.gravity / 4), rel=1e-12)


def test_trim_text_output(capsys):
    rc, out, err = run(capsys, "trim", CRAZYFLIE)
    assert rc == 0 and err == "" and out.strip()


def test_trim_of_a_vehicle_too_heavy_to_hover_is_bad_input(capsys, tmp_path):
    """4 x 0.15 N cannot lift 1 kg (9.81 N)."""
    text = rotors_preset([(0.03, -0.03, -0.006), (-0.03, -0.03, 0.006), (-0.03, 0.03, -0.006), (0.03, 0.03, 0.006)],
                         mass=1.0, thrust_max=0.15)  # fmt: skip
    run_bad(capsys, "trim", write(tmp_path, text))


# ----------------------------------------------------------------------- eom
@pytest.mark.parametrize("path", SHIPPED, ids=SHIPPED_IDS)
def test_eom_hover_with_trim_thrusts_is_at_rest(capsys, path):
    """Eq. 2.15 at hover (any position and yaw) with the trim thrusts: every derivative is zero."""
    f = trim_thrusts(capsys, path)
    state = [0.3, -0.2, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.7, 0.0, 0.0, 0.0]
    d = eom(capsys, path, state, f)
    assert d.shape == (12,)
    assert np.abs(d).max() < 1e-9


def test_eom_kinematics(capsys):
    """d p / dt = p_dot and d psi / dt = psi_dot (the state holds Euler-angle rates)."""
    f = trim_thrusts(capsys, CRAZYFLIE)
    v = [0.1, -0.2, 0.3]
    rates = [0.01, -0.02, 0.03]
    d = eom(capsys, CRAZYFLIE, [1.0, 2.0, 3.0, *v, 0.05, -0.04, 0.2, *rates], f)
    assert d[0:3] == pytest.approx(v, abs=1e-15)
    assert d[6:9] == pytest.approx(rates, abs=1e-15)


def test_eom_free_fall_and_vertical_thrust(capsys):
    """Level and at rest: no thrust falls at g; extra thrust dF accelerates up by dF / m."""
    veh = nc.load_preset(CRAZYFLIE).vehicle
    d0 = eom(capsys, CRAZYFLIE, HOVER_STATE, [0.0] * 4)
    assert d0[3:6] == pytest.approx([0.0, 0.0, -veh.gravity], abs=1e-12)
    assert d0[9:12] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    d1 = eom(capsys, CRAZYFLIE, HOVER_STATE, [0.05] * 4)
    assert d1[5] - d0[5] == pytest.approx(0.2 / veh.mass, rel=1e-12)


@pytest.mark.parametrize("count", [3, 5])
def test_eom_wrong_number_of_thrusts(capsys, count):
    err = run_bad(capsys, "eom", CRAZYFLIE, "--state", *floats(HOVER_STATE), "--thrusts", *["0.08"] * count)
    assert "thrusts" in err
    assert re.search(r"\b4\b", err.replace(str(CRAZYFLIE), "")), err  # how many the Crazyflie needs


def test_eom_accepts_negative_numbers_in_exponent_notation(capsys):
    """`--state ... -1e-3 ...` is a state like any other: pitch -0.001 rad, same as `-0.001`."""
    f = ["0.07848"] * 4
    plain = run_json(capsys, "eom", CRAZYFLIE, "--state", *["0"] * 7, "-0.001", *["0"] * 4, "--thrusts", *f)
    argv = ["eom", str(CRAZYFLIE), "--state", *["0"] * 7, "-1e-3", *["0"] * 4, "--thrusts", *f, "--json"]
    try:
        rc = cli.main(argv)
    except SystemExit as exit_:
        rc = f"SystemExit({exit_.code})"
    out, err = capsys.readouterr()
    assert rc == 0, f"exit {rc}: {err.strip()}"
    assert json.loads(out) == plain


def test_eom_at_gimbal_lock_is_bad_input(capsys):
    """Pitch 90 deg: the Euler-angle form of eq. 2.15 is singular (sec. 2.3.2)."""
    state = [0.0] * 7 + [math.pi / 2] + [0.0] * 4
    run_bad(capsys, "eom", CRAZYFLIE, "--state", *floats(state), "--thrusts", *["0.08"] * 4)


def test_eom_non_finite_state_is_bad_input(capsys):
    run_bad(capsys, "eom", CRAZYFLIE, "--state", "nan", *["0"] * 11, "--thrusts", *["0.08"] * 4)


# ----------------------------------------------------------------- linearize
@pytest.mark.parametrize("yaw", [0.0, 0.3, -1.2, 2.5])
def test_linearize_attitude_block_follows_yaw(capsys, yaw):
    """A[3:6, 6:9] = g [[sin a, cos a, 0], [-cos a, sin a, 0], [0, 0, 0]] (eq. A.10); kinematic identities."""
    v = nc.load_preset(CRAZYFLIE).vehicle
    data = run_json(capsys, "linearize", CRAZYFLIE, "--yaw", repr(yaw))
    A, B = np.array(data["A"]), np.array(data["B"])
    assert A.shape == (12, 12)
    assert B.shape == (12, 4)
    assert len(data["states"]) == 12
    assert len(data["inputs"]) == 4
    np.testing.assert_allclose(A[3:6, 6:9], attitude_block(v.gravity, yaw), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(A[0:3, 3:6], np.eye(3))
    np.testing.assert_array_equal(A[6:9, 9:12], np.eye(3))


def test_linearize_default_is_yaw_zero(capsys):
    default = run_json(capsys, "linearize", CRAZYFLIE)
    zero = run_json(capsys, "linearize", CRAZYFLIE, "--yaw", "0")
    assert default == zero
    g = nc.load_preset(CRAZYFLIE).vehicle.gravity
    np.testing.assert_allclose(np.array(default["A"])[3:6, 6:9], attitude_block(g, 0.0), atol=1e-12)


def test_linearize_input_matrix_physics(capsys):
    """12 x N for the hexa: d vz_dot / d f_i = 1 / m (A.13), d omega_dot / d f = J^-1 [y; -x; c] (A.24)."""
    v = nc.load_preset(HEXA).vehicle
    data = run_json(capsys, "linearize", HEXA)
    B = np.array(data["B"])
    assert B.shape == (12, 6)
    assert len(data["inputs"]) == 6
    np.testing.assert_allclose(B[5], np.full(6, 1.0 / v.mass), rtol=1e-12)
    arms = np.array([[r.y for r in v.rotors], [-r.x for r in v.rotors], [r.c for r in v.rotors]])
    np.testing.assert_allclose(B[9:12], np.linalg.solve(v.inertia, arms), rtol=1e-9, atol=1e-12)
    others = np.delete(B, [5, 9, 10, 11], axis=0)
    np.testing.assert_array_equal(others, 0.0)


def test_linearize_matches_finite_differences_of_eom(capsys):
    """The linearisation is the Jacobian of eq. 2.15 at hover: check it with central differences."""
    yaw, h = 0.4, 1e-5
    data = run_json(capsys, "linearize", CRAZYFLIE, "--yaw", repr(yaw))
    A, B = np.array(data["A"]), np.array(data["B"])
    f0 = trim_thrusts(capsys, CRAZYFLIE)
    x0 = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw, 0.0, 0.0, 0.0])
    for j in (3, 6, 7, 8, 9):  # a velocity, roll, pitch, yaw and a rate
        e = np.zeros(12)
        e[j] = h
        col = (eom(capsys, CRAZYFLIE, x0 + e, f0) - eom(capsys, CRAZYFLIE, x0 - e, f0)) / (2 * h)
        np.testing.assert_allclose(col, A[:, j], rtol=1e-6, atol=1e-6)
    for i in range(4):
        df = np.zeros(4)
        df[i] = 1e-3
        col = (eom(capsys, CRAZYFLIE, x0, f0 + df) - eom(capsys, CRAZYFLIE, x0, f0 - df)) / 2e-3
        np.testing.assert_allclose(col, B[:, i], rtol=1e-6, atol=1e-6 * np.abs(B).max())


def test_linearize_other_models(capsys):
    v = nc.load_preset(CRAZYFLIE).vehicle
    hover = run_json(capsys, "linearize", CRAZYFLIE, "--yaw", "0.3")
    A_h, B_h = np.array(hover["A"]), np.array(hover["B"])
    M = np.array(run_json(capsys, "layout", CRAZYFLIE)["M_layout"])
    # actuators (A.26): same A, and B_hover = B_act M_layout
    act = run_json(capsys, "linearize", CRAZYFLIE, "--yaw", "0.3", "--model", "actuators")
    np.testing.assert_allclose(np.array(act["A"]), A_h, atol=1e-15)
    assert np.array(act["B"]).shape == (12, 4) and len(act["inputs"]) == 4
    np.testing.assert_allclose(np.array(act["B"]) @ M, B_h, rtol=1e-9, atol=1e-9 * np.abs(B_h).max())
    # outer (4.10): the upper-left 9 x 9 of A_hover, states p, p_dot, psi
    outer = run_json(capsys, "linearize", CRAZYFLIE, "--yaw", "0.3", "--model", "outer")
    np.testing.assert_allclose(np.array(outer["A"]), A_h[:9, :9], atol=1e-15)
    assert outer["states"] == hover["states"][:9]
    assert np.array(outer["B"]).shape == (9, len(outer["inputs"]))
    # inner (4.11): omega_dot = J^-1 tau
    inner = run_json(capsys, "linearize", CRAZYFLIE, "--model", "inner")
    np.testing.assert_array_equal(np.array(inner["A"]), np.zeros((3, 3)))
    np.testing.assert_allclose(np.array(inner["B"]), np.linalg.inv(v.inertia), rtol=1e-12)
    assert len(inner["states"]) == 3 and len(inner["inputs"]) == 3


@pytest.mark.parametrize("model", ["thrusts", "actuators", "outer", "inner"])
def test_linearize_text_output(capsys, model):
    rc, out, err = run(capsys, "linearize", CRAZYFLIE, "--model", model)
    assert rc == 0 and err == "" and out.strip()


# -------------------------------------------------------------------- layout
def test_layout_crazyflie(capsys):
    """Eq. 2.17: rows [1; y; -x; c] of the rotors about the CoG, rank 4; a quad cannot hover on three rotors."""
    v = nc.load_preset(CRAZYFLIE).vehicle
    data = run_json(capsys, "layout", CRAZYFLIE)
    M = np.array(data["M_layout"])
    expected = np.array([[1.0] * 4, [r.y for r in v.rotors], [-r.x for r in v.rotors], [r.c for r in v.rotors]])
    np.testing.assert_allclose(M, expected, atol=1e-15)
    assert data["rank"] == 4
    assert data["missing_actuation"] == []
    failures = data["single_failure"]
    assert [c["rotor"] for c in failures] == [1, 2, 3, 4]
    assert all(c["can_hover"] is False for c in failures)


@pytest.mark.parametrize(
    "rotors, rank",
    [
        pytest.param([(0.2, 0.0, 0.01), (-0.2, 0.0, -0.01)], 2, id="bi-rotor"),
        pytest.param([(0.1, -0.1, 0.0), (-0.1, -0.1, 0.0), (-0.1, 0.1, 0.0), (0.1, 0.1, 0.0)], 3, id="quad-no-yaw"),
        pytest.param([(0.1, -0.1, -0.01), (-0.1, -0.1, 0.01), (-0.1, 0.1, -0.01), (0.1, 0.1, 0.01)], 4, id="quad-x"),
    ],
)
def test_layout_rank(capsys, tmp_path, rotors, rank):
    """The rank of M_layout is that of [1; y; -x; c]; anything below 4 lists missing actuation."""
    data = run_json(capsys, "layout", write(tmp_path, rotors_preset(rotors)))
    M = np.array([[1.0] * len(rotors), [y for _, y, _ in rotors], [-x for x, _, _ in rotors], [c for *_, c in rotors]])
    assert np.linalg.matrix_rank(M) == rank  # the case is what it claims
    assert data["rank"] == rank
    assert (data["missing_actuation"] == []) == (rank == 4)


@pytest.mark.parametrize("path", SHIPPED, ids=SHIPPED_IDS)
def test_layout_shipped_presets(capsys, path):
    v = nc.load_preset(path).vehicle
    data = run_json(capsys, "layout", path)
    assert np.array(data["M_layout"]).shape == (4, v.n_rotors)
    assert data["rank"] == 4
    assert [c["rotor"] for c in data["single_failure"]] == list(range(1, v.n_rotors + 1))
    assert all(isinstance(c["can_hover"], bool) for c in data["single_failure"])
    assert sum(data["trim"]["thrusts"]) == pytest.approx(v.mass * v.gravity, rel=1e-9)


def test_layout_text_output(capsys):
    rc, out, err = run(capsys, "layout", HEXA)
    assert rc == 0 and err == "" and out.strip()


# --------------------------------------------------------------- bad input
COMMANDS = {
    "validate": [],
    "layout": [],
    "trim": [],
    "linearize": ["--yaw", "0.2"],
    "eom": ["--state", *floats(HOVER_STATE), "--thrusts", "1", "1", "1", "1"],
}


@pytest.mark.parametrize("command", COMMANDS)
def test_bad_preset_is_reported_with_path_and_line(capsys, tmp_path, command):
    path = write(tmp_path, BAD_MASS_PRESET)
    err = run_bad(capsys, command, path, *COMMANDS[command])
    assert "vehicle.mass" in err
    assert f"(line {BAD_MASS_LINE})" in err


@pytest.mark.parametrize("command", COMMANDS)
def test_missing_file_is_bad_input(capsys, tmp_path, command):
    path = tmp_path / "no_such_preset.yaml"
    err = run_bad(capsys, command, path, *COMMANDS[command])
    assert str(path) in err


@pytest.mark.parametrize(
    "text, words",
    [
        pytest.param("name: a\nvehicle:\n  mas: 1\n", ["vehicle.mas", "did you mean 'mass'"], id="did-you-mean"),
        pytest.param("name: !!python/object/apply:os.system ['true']\n", ["line 1"], id="python-tag"),
        pytest.param("", ["empty"], id="empty-file"),
        pytest.param("version: 2\nname: a\n", ["version", "(line 1)"], id="version-2"),
    ],
)
def test_validate_bad_presets(capsys, tmp_path, text, words):
    err = run_bad(capsys, "validate", write(tmp_path, text))
    for word in words:
        assert word in err


@pytest.mark.parametrize("case", corpus_params())
def test_validate_malformed_corpus(capsys, tmp_path, case: Malformed):
    """Every malformed preset of the shared corpus: exit 2, the API's message on stderr, no traceback."""
    marker = tmp_path / "executed"
    path = tmp_path / "preset.yaml"
    path.write_bytes(case.data(marker))
    err = run_bad(capsys, "validate", path)
    with pytest.raises(nc.PresetError) as api:
        nc.load_preset(path)
    assert str(api.value) in err  # the same specific message as nc.PresetError
    check_message(err, case, strip=(str(path),))
    assert not marker.exists(), "a YAML tag was executed"


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param([], id="no-command"),
        pytest.param(["validate"], id="no-preset"),
        pytest.param(["eom", str(CRAZYFLIE), "--state", *["0"] * 11, "--thrusts", "0.08"], id="state-of-11"),
        pytest.param(["eom", str(CRAZYFLIE), "--thrusts", "0.08"], id="no-state"),
        pytest.param(["linearize", str(CRAZYFLIE), "--model", "bogus"], id="unknown-model"),
        pytest.param(["linearize", str(CRAZYFLIE), "--yaw", "north"], id="yaw-not-a-number"),
        pytest.param(["fly", str(CRAZYFLIE)], id="unknown-command"),
    ],
)
def test_usage_errors_exit_2(capsys, argv):
    with pytest.raises(SystemExit) as info:
        cli.main(argv)
    assert info.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.strip() and "Traceback" not in err


# ------------------------------------------------ the installed console script
def nrotor(*args, cwd):
    exe = shutil.which("nrotor")
    assert exe is not None, "the nrotor console script is not installed (pip install -e .)"
    return subprocess.run([exe, *map(str, args)], check=False, capture_output=True, text=True, timeout=60, cwd=cwd)


def test_console_script_trim_json(tmp_path):
    p = nrotor("trim", CRAZYFLIE, "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    v = nc.load_preset(CRAZYFLIE).vehicle
    assert sum(json.loads(p.stdout)["thrusts"]) == pytest.approx(v.mass * v.gravity, rel=1e-9)


def test_console_script_bad_preset_exits_2_without_traceback(tmp_path):
    path = write(tmp_path, BAD_MASS_PRESET)
    p = nrotor("validate", path, cwd=tmp_path)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert "vehicle.mass" in p.stderr and f"(line {BAD_MASS_LINE})" in p.stderr
    assert p.stdout == ""


CONSOLE_CASES = ["tag-apply-os-system", "size-over-1-MiB", "encoding-latin-1", "version-2", "deep-nesting"]


def test_console_script_malformed_corpus_sample_exits_2_without_traceback(tmp_path):
    """A sample of the corpus through the installed script (the rest run in-process above)."""
    marker = tmp_path / "executed"
    for case in (c for c in CORPUS if c.id in CONSOLE_CASES):
        path = tmp_path / "preset.yaml"
        path.write_bytes(case.data(marker))
        p = nrotor("validate", path, cwd=tmp_path)
        assert p.returncode == 2, (case.id, p.returncode, p.stderr)
        assert "Traceback" not in p.stderr and p.stdout == "", case.id
        check_message(p.stderr, case, strip=(str(path),))
    assert not marker.exists(), "a YAML tag was executed"


def test_console_script_wrong_thrust_count_exits_2_without_traceback(tmp_path):
    p = nrotor("eom", CRAZYFLIE, "--state", *floats(HOVER_STATE), "--thrusts", "0.08", "0.08", cwd=tmp_path)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert "thrusts" in p.stderr
