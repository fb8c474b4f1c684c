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
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from malformed_corpus import Malformed, check_message, corpus_params
from nrotor_core import _numba_setup, cli, userpresets
from test_exercises_templates import SOLUTION as EOM_SOLUTION  # eq. 2.15 as a student writes it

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


@pytest.fixture(autouse=True)
def quiet_compiles():
    """A first run compiles the Numba kernels and says so on stderr: not what these tests read."""
    _numba_setup.show_compile_progress(False)
    yield
    _numba_setup.show_compile_progress(True)


def run(capsys, *argv):
    """``main(argv)`` in-process: (exit code, stdout, stderr)."""
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def strict_json(text):
    """RFC 8259 JSON: NaN, Infinity and -Infinity (which json.dumps writes by default) are refused."""

    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def run_json(capsys, *argv):
    rc, out, err = run(capsys, *argv, "--json")
    assert rc == 0, err
    assert err == ""
    return strict_json(out)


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
    """Eq. 4.1: the thrusts add up to m g and produce no torque (eq. 2.8), within the limits.

    With tilted rotors (thrust f_i along d_i at r_i, drag torque c_i f_i d_i) the same with the
    body force: sum f_i d_i = [0, 0, m g] and sum f_i (r_i x d_i + c_i d_i) = 0."""
    data = run_json(capsys, "trim", path)
    v = nc.load_preset(path).vehicle
    f = np.array(data["thrusts"])
    assert f.shape == (v.n_rotors,)
    d = np.array([r.direction for r in v.rotors])  # (0, 0, 1) for every rotor of the script
    assert d[:, 2] @ f == pytest.approx(v.mass * v.gravity, rel=1e-9)
    assert abs(d[:, 0] @ f) <= 1e-9 * v.mass * v.gravity and abs(d[:, 1] @ f) <= 1e-9 * v.mass * v.gravity
    x = np.array([r.x for r in v.rotors]) - v.cog_offset[0]
    y = np.array([r.y for r in v.rotors]) - v.cog_offset[1]
    c = np.array([r.c for r in v.rotors])
    scale = v.mass * v.gravity * max(np.abs(x).max(), np.abs(y).max(), np.abs(c).max())
    arm = np.column_stack([x, y, np.zeros_like(x)])
    for torque in (np.cross(arm, d) + c[:, None] * d).T @ f:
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


def table_rows(out: str, first: str) -> list[list[str]]:
    """Rows of the text table whose header starts with ``first``: cells split on runs of 2+ spaces; the
    table ends at the first line that is not as wide as its rule."""
    lines = out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.split() and line.split()[0] == first)
    rule = lines[start + 1]
    assert set(rule.replace(" ", "")) == {"-"}, "no rule under the header"
    rows = []
    for line in lines[start + 2 :]:
        if len(line) != len(rule):
            break
        rows.append(re.split(r"\s{2,}", line.strip()))
    return rows


NUMBER = r"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?"
# a quad-x whose rotor 1 has the least headroom: m g / 4 = 1.22625 N each, rotor 1 may give 1.3 N
ROTOR1_LIMITED = """\
name: Rotor 1 limited
vehicle:
  mass: 0.5
  inertia: [0.004, 0.004, 0.007]
  rotors:
    - {x: 0.1, y: -0.1, c: -0.01, thrust_max: 1.3}
    - {x: -0.1, y: -0.1, c: 0.01, thrust_max: 4.0}
    - {x: -0.1, y: 0.1, c: -0.01, thrust_max: 4.0}
    - {x: 0.1, y: 0.1, c: 0.01, thrust_max: 4.0}
"""


@pytest.mark.parametrize("path", SHIPPED, ids=SHIPPED_IDS)
def test_trim_text_output(capsys, path):
    """The printed table holds the weight (eq. 4.1: the thrusts sum to m g), rotors numbered from 1, each
    thrust within its printed limits, and the margin is printed in N as the nearest rotor's distance to a limit."""
    v = nc.load_preset(path).vehicle
    rc, out, err = run(capsys, "trim", path)
    assert rc == 0 and err == ""
    mg = float(re.search(rf"m g = ({NUMBER}) N", out).group(1))
    assert mg == pytest.approx(v.mass * v.gravity, rel=1e-5)
    rows = table_rows(out, "rotor")
    assert [int(r[0]) for r in rows] == list(range(1, v.n_rotors + 1))  # the course numbers rotors from 1
    f, lo, hi = (np.array([float(r[k]) for r in rows]) for k in (1, 3, 4))
    up = np.array([r.direction[2] for r in v.rotors])  # 1 for every rotor of the script (tilted: d_z)
    assert up @ f == pytest.approx(v.mass * v.gravity, rel=1e-5)
    assert np.all(f >= lo - 1e-6 * hi) and np.all(f <= hi * (1 + 1e-6))
    margin = re.search(rf"margin to the nearest thrust limit: ({NUMBER}) N \(rotors ([\d, ]+)\)", out)
    assert margin, out
    assert float(margin.group(1)) == pytest.approx(np.minimum(f - lo, hi - f).min(), rel=1e-4, abs=1e-6 * hi.max())


def test_trim_names_the_limiting_rotor_from_1(capsys, tmp_path):
    """Rotor 1 (the first in the file) has 1.3 N for its 1.22625 N share: the margin is 0.07375 N, at rotor 1."""
    path = write(tmp_path, ROTOR1_LIMITED)
    assert run_json(capsys, "trim", path)["limiting_rotors"] == [1]
    rc, out, err = run(capsys, "trim", path)
    assert rc == 0 and err == ""
    assert re.search(r"margin to the nearest thrust limit: 0\.07375 N \(rotors 1\)", out), out
    rc, out, err = run(capsys, "layout", path)
    assert rc == 0 and "trim margin: 0.07375 N (rotors at it: 1)" in out, out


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
    # zero by physics, so zero as printed: what rounding leaves (1e-16 of the terms) is not a derivative
    assert np.all(d == 0.0), d


def test_eom_text_prints_zero_to_rounding_as_zero(capsys):
    """The README example: four equal thrusts of 0.08 N on the level Crazyflie at rest.

    By symmetry (eq. 2.8) every torque is zero, so only d(vz)/dt = (4 x 0.08 N - m g) / m is not zero;
    the printed table says 0 for the others, not the 1e-16 that rounding leaves in the yaw torque."""
    v = nc.load_preset(CRAZYFLIE).vehicle
    rc, out, err = run(capsys, "eom", CRAZYFLIE, "--state", *floats(HOVER_STATE), "--thrusts", *["0.08"] * 4)
    assert rc == 0 and err == ""
    values = dict(line.split() for line in out.splitlines() if line.strip().startswith("d("))
    assert len(values) == 12
    for name, value in values.items():
        if name == "d(vz)/dt":
            assert float(value) == pytest.approx((0.32 - v.mass * v.gravity) / v.mass, rel=1e-5)
        else:
            assert value == "0", (name, value)


def test_eom_rounding_keeps_a_small_real_derivative(capsys):
    """Rounding to zero is relative to the terms' scale (about g here), so 1 uN of extra thrust, a real
    acceleration of 1e-6 / m = 3.1e-5 m/s^2 far above the arithmetic's 1e-15 m/s^2, is still printed."""
    v = nc.load_preset(CRAZYFLIE).vehicle
    f = np.full(4, v.mass * v.gravity / 4)
    f[0] += 1e-6
    d = eom(capsys, CRAZYFLIE, HOVER_STATE, f)
    assert d[5] == pytest.approx(1e-6 / v.mass, rel=1e-6)
    assert v.rotors[0].y != 0  # so rotor 1's extra thrust rolls the vehicle
    assert d[9] == pytest.approx(v.rotors[0].y * 1e-6 / v.inertia[0, 0], rel=1e-6)  # eq. 2.8: tau_x = y_1 df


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
    up = np.array([r.direction[2] for r in v.rotors])  # 1 for every rotor of the script (tilted: d_z)
    assert up @ np.array(data["trim"]["thrusts"]) == pytest.approx(v.mass * v.gravity, rel=1e-9)


def test_layout_text_output(capsys):
    """Rotors are numbered from 1 as in the course: M_layout's columns f1..f6 and the failure table's rows."""
    v = nc.load_preset(HEXA).vehicle
    rc, out, err = run(capsys, "layout", HEXA)
    assert rc == 0 and err == ""
    header = next(line for line in out.splitlines() if line.split()[:1] == ["f1"])
    assert header.split() == [f"f{i}" for i in range(1, v.n_rotors + 1)]
    rows = table_rows(out, "rotor")
    assert [int(r[0]) for r in rows] == list(range(1, v.n_rotors + 1))
    # the rotors a failure leaves at a limit are named from 1 too (the same numbers as the JSON)
    data = run_json(capsys, "layout", HEXA)
    for row, case in zip(rows, data["single_failure"], strict=False):
        assert int(row[0]) == case["rotor"]
        named = re.search(r"rotor\(s\) ([\d, ]+) at a thrust limit", row[-1])
        if named:
            assert all(1 <= int(k) <= v.n_rotors for k in named.group(1).split(", "))
            assert named.group(1) in case["reason"]


# --------------------------------------------------------------- bad input
COMMANDS = {
    "validate": [],
    "layout": [],
    "allocate": [],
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


# ------------------------------------------------------------ preset names
ALL_COMMANDS = {**COMMANDS, "simulate": ["--duration", "0.05"], "analyse": []}


@pytest.mark.parametrize("command", ALL_COMMANDS)
def test_every_command_takes_a_shipped_preset_by_name(capsys, command):
    """`nrotor trim hexa_x` finds the shipped preset as `nrotor-lab hexa_x` does: the same output as its file."""
    argv = ALL_COMMANDS[command]
    if command == "eom":
        argv = ["--state", *floats(HOVER_STATE), "--thrusts", *["1"] * 6]
    assert run_json(capsys, command, "hexa_x", *argv) == run_json(capsys, command, HEXA, *argv)


@pytest.mark.parametrize("name", ["hexa_x.yaml", "HEXA_X", "Hexa_X.yaml"])
def test_preset_name_with_suffix_or_other_case(capsys, name):
    assert run_json(capsys, "trim", name) == run_json(capsys, "trim", HEXA)


def test_every_command_takes_a_saved_preset_by_name(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("NROTOR_PRESET_DIR", str(tmp_path / "mine"))
    heavy = nc.load_preset(CRAZYFLIE)
    heavy = heavy.replace(name="heavy", vehicle=heavy.vehicle.replace(mass=0.04))
    userpresets.save_user_preset(heavy, "heavy cf")
    for command in ("validate", "trim", "layout", "linearize"):
        assert run_json(capsys, command, "heavy cf") == run_json(capsys, command, tmp_path / "mine" / "heavy cf.yaml")
    assert run_json(capsys, "validate", "heavy cf.yaml")["mass"] == 0.04
    assert sum(run_json(capsys, "trim", "heavy cf")["thrusts"]) == pytest.approx(0.04 * heavy.vehicle.gravity)


@pytest.mark.parametrize("command", ALL_COMMANDS)
def test_unknown_preset_name_lists_the_known_ones(capsys, tmp_path, monkeypatch, command):
    monkeypatch.setenv("NROTOR_PRESET_DIR", str(tmp_path / "mine"))
    userpresets.save_user_preset(nc.load_preset(CRAZYFLIE), "my tune")
    argv = ALL_COMMANDS[command]
    err = run_bad(capsys, command, "hexa", *argv)
    assert len(err.splitlines()) == 1
    assert "No such file or directory" not in err
    assert "hexa" in err and "no such preset file" in err
    for name in SHIPPED_IDS:
        assert re.search(rf"\b{re.escape(name)}\b", err), name
    assert "my tune (saved)" in err


# ---------------------------------------------------------------------- help
@pytest.mark.parametrize("command", [None, *ALL_COMMANDS])
def test_help_is_plain_text(capsys, command):
    """`nrotor --help` and `nrotor COMMAND --help` show no reStructuredText (``x``, :func:`x`, `x`_)."""
    with pytest.raises(SystemExit) as info:
        cli.main([command, "--help"] if command else ["--help"])
    assert info.value.code == 0
    out, err = capsys.readouterr()
    assert out.startswith("usage: nrotor") and err == ""
    assert "`" not in out, out
    assert not re.search(r":[a-z]+:|\.\. [a-z]+::|\*\*", out), out
    if command:
        assert "shipped or saved preset" in " ".join(out.split())  # what PRESET may be
    else:
        assert all(c in out for c in ALL_COMMANDS)


# ------------------------------------------------------------------ analyse
def analyse_json(capsys, tmp_path, pitch_gain_factor=1.0):
    """``nrotor analyse --json`` of the Crazyflie with its pitch attitude gains (kp, ki) scaled."""
    data = nc.load_preset(CRAZYFLIE).to_dict()
    pitch = data["controller"]["pid"]["attitude"]["pitch"]
    for key in ("kp", "ki"):
        pitch[key] = pitch[key] * pitch_gain_factor
    path = write(tmp_path, json.dumps(data), f"pitch_x{pitch_gain_factor:g}.yaml")  # JSON is YAML
    return run_json(capsys, "analyse", path)


def test_analyse_gain_margin_in_db_is_a_gain_reduction_margin(capsys, tmp_path):
    """The x channel's gain margin (loop broken at the pitch-rate command, sec. 4.3) is below 0 dB:
    a gain-reduction margin. Checked on the loop itself: the pitch attitude PI's gains scale that loop gain,
    so 25 % more than the margin's reduction keeps x stable and 25 % less destabilises it
    (python-control's stability_margins: GM = 1 / |L| at the phase crossover, as a ratio)."""
    data = analyse_json(capsys, tmp_path)
    x = data["channels"]["x"]
    gm = x["gain_margin"]
    assert x["stable"] and 0 < gm < 1
    assert x["gain_margin_db"] == pytest.approx(20 * math.log10(gm), rel=1e-12)
    assert x["gain_margin_db"] < 0
    assert x["conditionally_stable"] is True
    for name, ch in data["channels"].items():  # the keys scripts already read are still there
        assert {"eigenvalues", "stable", "gain_margin", "phase_margin_deg"} <= set(ch), name
        assert ch["conditionally_stable"] == (ch["stable"] and ch["gain_margin"] is not None and ch["gain_margin"] < 1)
    assert analyse_json(capsys, tmp_path, 1.25 * gm)["channels"]["x"]["stable"] is True
    assert analyse_json(capsys, tmp_path, 0.8 * gm)["channels"]["x"]["stable"] is False


def test_analyse_text_prints_margins_with_units(capsys):
    data = run_json(capsys, "analyse", CRAZYFLIE)
    rc, out, err = run(capsys, "analyse", CRAZYFLIE)
    assert rc == 0 and err == ""
    assert "gain margin [dB]" in out and "phase margin [deg]" in out
    rows = {r[0]: r for r in table_rows(out, "channel")}
    assert set(rows) == set(data["channels"])
    for name, ch in data["channels"].items():
        gm_cell, pm_cell = rows[name][2], rows[name][3]
        if ch["gain_margin"] is None:
            assert gm_cell == "-"
        else:
            db = float(re.match(NUMBER, gm_cell).group(0))
            assert db == pytest.approx(20 * math.log10(ch["gain_margin"]), abs=0.05)  # dB, not the bare ratio
        assert float(pm_cell) == pytest.approx(ch["phase_margin_deg"], rel=1e-5)
        if ch["conditionally_stable"]:
            note = next(line for line in out.splitlines() if line.startswith(f"{name}: conditionally stable"))
            assert f"{-20 * math.log10(ch['gain_margin']):.3g} dB" in note and "reduction" in note


@pytest.mark.parametrize("argv, field", [
    (("linearize", "{cf}", "--yaw", "nan"), "--yaw"),
    (("linearize", "{cf}", "--yaw", "1e308"), "--yaw"),
    (("eom", "{cf}", "--state", *["0"] * 11, "inf", "--thrusts", *["0.08"] * 4), "--state[11]"),
    (("eom", "{cf}", "--state", *["0"] * 12, "--thrusts", "0.08", "0.08", "0.08", "1e308"), "--thrusts (rotor 4)"),
    (("rotation", "--roll", "1e308"), "--roll"),
    (("rotation", "--pitch=-inf", "--deg"), "--pitch"),
    (("allocate", "{cf}", "--wrench", "nan", "0", "0", "0"), "--wrench[0]"),
])  # fmt: skip
def test_number_arguments_must_be_finite_and_of_a_size_the_equations_take(capsys, argv, field):
    """Issue 11: a NaN, an infinity or a number so large it overflows the equations (an angle of 1e308 rad,
    a thrust of 1e308 N) is refused up front with the argument's name and range, never printed as nan/inf."""
    err = run_bad(capsys, *(str(CRAZYFLIE) if a == "{cf}" else a for a in argv))
    assert field in err and ("finite" in err or "must be in" in err), err
    assert "nan" not in err.split(field)[0].lower()


# --------------------------------------------------------------- strict JSON
def diverging_preset(tmp_path) -> Path:
    """A Crazyflie with a tiny inertia (1, 2, 3 mg cm^2: the rigid-body triangle inequality's edge), its four
    rotors failed at 0.4 s and a 10 kN m torque kick in roll and pitch at 0.5 s, no ground. The kick spins it
    up to about 1e8 rad/s, where the gyroscopic term of eq. 2.8 (omega x J omega) changes the rates by
    orders of magnitude within one 1 ms RK4 step: the integration overflows to inf and NaN within steps."""
    data = nc.load_preset(CRAZYFLIE).to_dict()
    data["vehicle"]["inertia"] = [1e-6, 2e-6, 3e-6]
    data["simulation"].update(ground=False, duration=1.0)
    data["scenario"] = [*({"t": 0.4, "fail_rotor": i} for i in (1, 2, 3, 4)),
                        {"t": 0.5, "kick": {"force": [0, 0, 0], "torque": [1e4, 1e4, 0], "duration": 0.1}}]  # fmt: skip
    return write(tmp_path, json.dumps(data), "diverging.yaml")


def test_simulate_json_of_a_diverging_flight_is_strict_json(capsys, tmp_path):
    data = run_json(capsys, "simulate", diverging_preset(tmp_path))  # strict: no NaN or Infinity
    assert data["crashed"] is True
    for note in data.get("non_finite", []):  # each replaced value is null where it was
        node = data
        for part in re.findall(r"[^.\[\]]+", note["field"]):
            node = node[int(part)] if isinstance(node, list) else node[part]
        assert node is None and note["value"] in ("nan", "inf", "-inf")


def test_eom_refuses_a_state_whose_terms_would_overflow(capsys, tmp_path):
    """1e200 m/s with body drag: eq. 2.4's v |v| would overflow. The state is refused up front, naming
    the value (before, the JSON carried null for the overflowed terms); a state of sane size is fine."""
    data = nc.load_preset(CRAZYFLIE).to_dict()
    data["vehicle"]["body_drag"] = [0.1, 0.1, 0.1]
    path = write(tmp_path, json.dumps(data))
    state = [0.0, 0.0, 1.0, 1e200] + [0.0] * 8
    err = run_bad(capsys, "eom", path, "--state", *map(repr, state), "--thrusts", *["0.08"] * 4)
    assert "--state[3]" in err and "1e+200" in err
    state[3] = 1e5
    out = run_json(capsys, "eom", path, "--state", *map(repr, state), "--thrusts", *["0.08"] * 4)
    assert out["state_dot"][0] == 1e5 and out["state_dot"][3] == pytest.approx(-0.1 * 1e10 / data["vehicle"]["mass"])


@pytest.mark.parametrize("command", ALL_COMMANDS)
def test_every_command_json_is_strict(capsys, command):
    run_json(capsys, command, CRAZYFLIE, *ALL_COMMANDS[command])  # run_json parses strictly


# ------------------------------------------------- layout: scaled condition, Figure 2.8
def quad_x_preset(arm, c, name):
    """A quad-x with rotors at +-arm / sqrt(2) on both axes (arm from the centre) and |c_i| = c."""
    a = arm / math.sqrt(2)
    return rotors_preset([(a, -a, -c), (-a, -a, c), (-a, a, -c), (a, a, c)], name=name)


def test_layout_scaled_condition_number_reads_the_same_for_a_quad_scaled_10x(capsys, tmp_path):
    """M_layout's rows mix N and N m, so its condition number changes with the size; with the torques over the
    arm length L the rows of a quad-x are orthogonal with norms 2, sqrt(2), sqrt(2) and 2 c / L, whatever L."""
    small = run_json(capsys, "layout", write(tmp_path, quad_x_preset(0.1, 0.01, "small"), "small.yaml"))
    big = run_json(capsys, "layout", write(tmp_path, quad_x_preset(1.0, 0.1, "big"), "big.yaml"))
    assert small["condition_number"] != pytest.approx(big["condition_number"], rel=0.01)
    assert small["arm_length"] == pytest.approx(0.1) and big["arm_length"] == pytest.approx(1.0)
    norms = [2.0, math.sqrt(2), math.sqrt(2), 2 * 0.01 / 0.1]
    want = max(norms) / min(norms)
    assert small["scaled_condition_number"] == pytest.approx(want, rel=1e-9)
    assert big["scaled_condition_number"] == pytest.approx(want, rel=1e-9)
    v = nc.load_preset(tmp_path / "big.yaml").vehicle  # the same numbers from the Python API
    rep = nc.actuation_report(v)
    assert rep.scaled_condition_number == pytest.approx(want, rel=1e-9) and rep.arm_length == pytest.approx(1.0)
    np.testing.assert_allclose(rep.scaled_matrix[1:], rep.matrix[1:] / 1.0)
    rc, out, err = run(capsys, "layout", tmp_path / "big.yaml")
    assert rc == 0 and err == "" and "scaled:" in out and "arm length L = 1 m" in out


def test_layout_of_a_rank_deficient_layout_has_no_scaled_condition_number(capsys, tmp_path):
    data = run_json(capsys, "layout", write(tmp_path, rotors_preset([(0.2, 0.0, 0.01), (-0.2, 0.0, -0.01)])))
    assert data["rank"] == 2 and data["scaled_condition_number"] is None and data["condition_number"] is None


def test_layout_of_the_smiley_octo_shows_the_letters_of_figure_2_8(capsys):
    path = PRESETS_DIR / "smiley_octo.yaml"
    rotors = nc.load_preset(path).vehicle.rotors
    data = run_json(capsys, "layout", path)
    letters = data["figure_2_8"]
    assert letters["a"] == rotors[0].y == rotors[1].y and letters["b"] == rotors[1].x
    assert letters["c"] == [r.x for r in rotors[2:]] and letters["d"] == [r.y for r in rotors[2:]]
    rc, out, err = run(capsys, "layout", path)
    assert rc == 0 and err == "" and "Figure 2.8" in out
    assert f"a = {rotors[0].y:.4g} m, b = {rotors[1].x:.4g} m" in out
    rows = {int(r[0]): r for r in table_rows(out, "#")}
    assert [rows[k][1] for k in (1, 2, 3, 8)] == ["0.2", "b", "c", "c"]
    assert "figure_2_8" not in run_json(capsys, "layout", HEXA)


# ---------------------------------------------------------- simulate: yaw wrap
def test_simulate_says_a_full_turn_yaw_step_wrapped(capsys, tmp_path):
    """A yaw reference of 0 -> 2 pi is the same heading: no turn to measure, and the text says why."""
    data = nc.load_preset(CRAZYFLIE).to_dict()
    data["reference"] = {"z": 1.0, "yaw": {"type": "step", "initial": 0.0, "final": 2 * math.pi, "time": 0.5}}
    path = write(tmp_path, json.dumps(data), "full_turn.yaml")
    m = run_json(capsys, "simulate", path, "--duration", "2")["metrics"]["yaw"]
    assert m["wrapped"] is True and m["rise_time"] is None and m["reference_step_size"] == pytest.approx(2 * math.pi)
    rc, out, err = run(capsys, "simulate", path, "--duration", "2")
    assert rc == 0 and err == "" and "yaw: the reference jumped by +6.28 rad, the same heading" in out


# ------------------------------------------------------------------ rotation
def rotation_json(capsys, *argv):
    return run_json(capsys, "rotation", *argv)


def test_rotation_is_eq_2_3_and_degrees_are_radians(capsys):
    g, b, a = 0.3, -0.5, 1.2
    data = rotation_json(capsys, "--roll", g, "--pitch", b, "--yaw", a)
    sg, cg, sb, cb, sa, ca = math.sin(g), math.cos(g), math.sin(b), math.cos(b), math.sin(a), math.cos(a)
    eq_2_3 = [[ca * cb, -sa * cg + ca * sb * sg, sa * sg + ca * sb * cg],
              [sa * cb, ca * cg + sa * sb * sg, -ca * sg + sa * sb * cg],
              [-sb, cb * sg, cb * cg]]  # fmt: skip
    np.testing.assert_allclose(data["I_R_B"], eq_2_3, atol=1e-14)
    product = np.array(data["R_roll"]) @ data["R_pitch"] @ data["R_yaw"]  # eq. 2.2
    np.testing.assert_allclose(product, np.array(eq_2_3).T, atol=1e-14)
    assert data["det_T"] == pytest.approx(cb) and data["commute"] is False
    deg = rotation_json(capsys, *("--roll", math.degrees(g), "--pitch", math.degrees(b)), "--yaw", math.degrees(a),
                        "--deg")  # fmt: skip
    np.testing.assert_allclose(deg["I_R_B"], eq_2_3, atol=1e-12)
    assert deg["angles_deg"]["yaw"] == pytest.approx(math.degrees(a))


def test_rotation_at_pitch_90_deg_reports_gimbal_lock(capsys):
    data = rotation_json(capsys, "--roll", "10", "--pitch", "90", "--yaw", "30", "--deg")
    assert data["T_inv"] is None and data["gimbal_lock"]["locked"] is True
    assert data["gimbal_lock"]["combination"] == "roll - yaw"
    rc, out, err = run(capsys, "rotation", "--pitch", "-90", "--deg")
    assert rc == 0 and err == ""
    assert "T^-1(psi) does not exist" in out and "gimbal lock" in out and "roll + yaw" in out
    assert "6.12323e-17" not in out  # cos(pi / 2) in floating point prints as 0


def test_rotation_angles_must_be_finite_numbers(capsys):
    err = run_bad(capsys, "rotation", "--roll", "nan")
    assert "--roll" in err and len(err.splitlines()) == 1
    with pytest.raises(SystemExit) as info:
        cli.main(["rotation", "--yaw", "north"])
    assert info.value.code == 2


# ------------------------------------------------------------------ allocate
def test_allocate_defaults_to_hover_and_takes_the_max_margin_trim(capsys):
    v = nc.load_preset(PRESETS_DIR / "smiley_octo.yaml").vehicle
    data = run_json(capsys, "allocate", "smiley_octo")  # a shipped preset by name
    assert data["wrench"] == {"f_total": pytest.approx(v.mass * v.gravity), "tau_x": 0.0, "tau_y": 0.0, "tau_z": 0.0}
    M = np.array(data["M_layout"])
    for key in ("max_margin", "pseudo_inverse"):
        np.testing.assert_allclose(M @ data[key], [v.mass * v.gravity, 0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(data["max_margin"], nc.trim(v).thrusts, atol=1e-12)
    assert data["null_dimension"] == 4 and np.array(data["null_basis"]).shape == (8, 4)
    assert {x["rotor"] for x in data["pseudo_inverse_violations"]} >= {1, 2}  # sec. 4.3.1
    rc, out, err = run(capsys, "allocate", "smiley_octo")
    assert rc == 0 and err == "" and "breaks the limits" in out and "4-dimensional" in out


def test_allocate_without_a_solution_says_so_and_gives_the_nearest(capsys):
    data = run_json(capsys, "allocate", CRAZYFLIE, "--wrench", "0.3", "0", "-1e-4", "0.01")
    assert data["feasible"] is False and data["max_margin"] is None
    M = np.array(data["M_layout"])
    np.testing.assert_allclose(M @ data["nearest"], data["attainable"], atol=1e-15)
    np.testing.assert_allclose(np.array(data["attainable"]) + data["shortfall"], [0.3, 0, -1e-4, 0.01], atol=1e-15)
    assert np.all(np.array(data["nearest"]) >= -1e-12) and np.all(np.array(data["nearest"]) <= 0.15 + 1e-12)
    rc, out, err = run(capsys, "allocate", CRAZYFLIE, "--wrench", "0.3", "0", "0", "0.01")
    assert rc == 0 and err == "" and "NO SOLUTION" in out and "nearest attainable" in out


def test_allocate_a_symmetric_quad_prints_the_closed_form(capsys):
    data = run_json(capsys, "allocate", CRAZYFLIE, "--wrench", "0.3", "1e-3", "-1e-3", "1e-4")
    np.testing.assert_allclose(data["closed_form_inverse"], np.linalg.inv(data["M_layout"]), rtol=1e-12)
    np.testing.assert_allclose(data["closed_form"], data["max_margin"], atol=1e-12)  # the one solution
    rc, out, err = run(capsys, "allocate", CRAZYFLIE)
    assert rc == 0 and err == "" and "symmetric quad" in out


def test_allocate_needs_four_numbers(capsys):
    with pytest.raises(SystemExit) as info:
        cli.main(["allocate", str(CRAZYFLIE), "--wrench", "0.3", "0"])
    assert info.value.code == 2
    err = run_bad(capsys, "allocate", CRAZYFLIE, "--wrench", "inf", "0", "0", "0")
    assert "--wrench" in err


# ------------------------------------------------------------------ exercises
#: a mistake planted into the solution: (B)R(I) of eq. 2.2 where (I)R(B) of eq. 2.3 belongs
TRANSPOSED = "    R = R.T  # planted\n"


def new_eom(capsys, path, *extra):
    rc, _out, err = run(capsys, "exercise", "new", "eom", "-o", path, *extra)
    assert rc == 0, err
    return path.read_text()


def filled_eom(text, planted=""):
    start = text.index("    p_ddot = np.zeros(3)  # replace")
    end = text.index("\n", text.index("    raise NotImplementedError", start)) + 1
    body = EOM_SOLUTION.replace("    p_ddot = (R @", planted + "    p_ddot = (R @") if planted else EOM_SOLUTION
    return text[:start] + body + text[end:]


def test_exercise_new_writes_a_template_and_never_over_a_file_unless_forced(capsys, tmp_path):
    path = tmp_path / "mine.py"
    text = new_eom(capsys, path)
    assert "def state_derivative(full_state, thrusts, params)" in text and "raise NotImplementedError" in text
    err = run_bad(capsys, "exercise", "new", "eom", "-o", path)
    assert "exists already" in err and "--force" in err and len(err.splitlines()) == 1
    path.write_text("mine\n")
    assert new_eom(capsys, path, "--force") == text
    data = run_json(capsys, "exercise", "new", "controller", "hexa_x", "--variant", "single", "-o", tmp_path / "c.py")
    assert data["variant"] == "single" and data["preset"] == nc.load_preset(HEXA).name
    assert "RATE_HZ" in (tmp_path / "c.py").read_text()
    assert "architecture" in run_bad(capsys, "exercise", "new", "controller", "--variant", "block-by-block")
    assert "no such preset" in run_bad(capsys, "exercise", "new", "eom", "no_such_vehicle", "-o", tmp_path / "x.py")


def test_exercise_new_without_a_file_name_takes_the_default(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    data = run_json(capsys, "exercise", "new", "eom", "--variant", "block-by-block")
    assert data["path"] == "my_eom_blocks.py" and (tmp_path / "my_eom_blocks.py").is_file()


def test_a_students_prints_do_not_break_the_json(capsys, tmp_path):
    path = tmp_path / "talks.py"
    text = new_eom(capsys, tmp_path / "my_eom.py")
    talking = "    print('{not json')\n    return np.concatenate("
    path.write_text(filled_eom(text).replace("    return np.concatenate(", talking))
    data = run_json(capsys, "exercise", "check", "eom", path)
    assert data["passed"] is True


def test_exercise_check_bad_input_exits_2(capsys, tmp_path):
    assert "no such file" in run_bad(capsys, "exercise", "check", "eom", tmp_path / "none.py")
    path = tmp_path / "x.py"
    path.write_text("X = 1\n")
    assert "--timeout" in run_bad(capsys, "exercise", "check", "eom", path, "--timeout", "0")
    assert "no such preset" in run_bad(capsys, "exercise", "check", "controller", path, "no_such_vehicle")
    with pytest.raises(SystemExit) as info:
        cli.main(["exercise", "check", "dynamics", str(path)])
    assert info.value.code == 2


def test_exercise_check_help_states_the_exit_status(capsys):
    with pytest.raises(SystemExit):
        cli.main(["exercise", "check", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "Exit status 0 when the check passed, 1 when it did not" in out and "2 on bad input" in out


def test_the_euler_replay_is_written_beside_the_run_until_it_stopped(capsys, tmp_path):
    """Issue 14: `simulate --euler-replay --out run.csv` also writes run_euler_replay.csv, the replay of
    eq. 2.15 row by row with its errors against the flight, every number finite (issue 11): the rows
    end where it stopped (the flip demo's second flip, which has a little yaw)."""
    flip = Path(__file__).resolve().parent.parent / "presets" / "demo_crazyflie_flip_gimbal_lock.yaml"
    out = tmp_path / "run.csv"
    data = run_json(capsys, "simulate", flip, "--euler-replay", "--out", out)
    rep = data["euler_replay"]
    assert rep["csv"] == str(tmp_path / "run_euler_replay.csv")
    header = (tmp_path / "run_euler_replay.csv").read_text().splitlines()[0].split(",")
    table = np.loadtxt(tmp_path / "run_euler_replay.csv", delimiter=",", skiprows=1)
    flight = np.loadtxt(out, delimiter=",", skiprows=1)
    assert header[:3] == ["t", "euler_px", "euler_py"] and header[-2:] == ["attitude_error_deg", "position_error"]
    assert np.isfinite(table).all() and table[-1, 0] <= rep["stopped_at"] + 1e-9 < flight[-1, 0]
    np.testing.assert_allclose(table[0, 1:13], flight[0, 1:13], atol=1e-12)  # from the flight's start
    before = table[:, 0] < rep["parted_at"]
    assert table[before, -2].max() < 1.0  # together (attitude within a degree) until they part
