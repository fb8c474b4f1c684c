"""The exercise templates and the loading of students' files (issue 16).

A template is the exercise's documentation and its starting point: it must load, have the
signatures the checks call, carry the chosen preset's numbers, and, once its gaps are filled
with the script's equations, pass the check.
"""

from __future__ import annotations

import ast
import dataclasses
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core.exercises import (
    ExerciseError,
    check_controller,
    check_eom,
    controller_template,
    eom_template,
    load_exercise,
    new_exercise,
    read_gain_specs,
    template_text,
    write_template,
)  # fmt: skip
from nrotor_core.exercises.loader import call_checked

PRESETS = Path(__file__).resolve().parent.parent / "presets"


@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


@pytest.fixture(scope="module")
def hexa():
    return nc.load_preset(PRESETS / "hexa_x.yaml")


def _module_constant(text: str, name: str):
    """The value of a module-level constant, read from the text (not by running it)."""
    for node in ast.parse(text).body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"{name} not in the template")


# ----------------------------------------------------------------------------- the templates as written


@pytest.mark.parametrize(("kind", "variant"), [("eom", "all-in-one"), ("eom", "block-by-block"),
                                               ("controller", "cascade"), ("controller", "single")])  # fmt: skip
def test_every_template_loads_and_its_check_says_what_is_not_written_yet(tmp_path, cf, kind, variant):
    path = new_exercise(kind, tmp_path / "mine.py", cf, variant=variant)
    text = path.read_text()
    assert "ruff: noqa" not in text
    module = load_exercise(path)
    if kind == "eom":
        report = check_eom(path)
        assert not report.passed and report.error is None
        errors = [f.error for f in report.functions]
        assert errors and all("is not written yet" in e for e in errors)
        # the message points at the `raise NotImplementedError` line of the student's file
        line = int(errors[0].split(":")[1])
        assert "raise NotImplementedError" in text.splitlines()[line - 1]
    else:
        report = check_controller(path, cf)
        assert not report.passed and "is not written yet" in report.error
        line = int(report.error.split(":")[1])
        assert "raise NotImplementedError" in text.splitlines()[line - 1]
        assert read_gain_specs(module)  # the declared gains are valid
    assert module.__doc__ and "sec. " in module.__doc__


def test_the_eom_template_documents_the_conventions_and_equations():
    text = eom_template()
    for cited in ("sec. 2.1", "sec. 2.3.1", "sec. 3.1.2", "sec. 3.1.3", "eq. 2.3", "eq. 2.5", "eq. 2.8", "eq. 2.10",
                  "eq. 2.11", "eq. 2.13", "eq. 2.14", "eq. A.6", "z-y'-x''", "[p_dot, p_ddot, psi_dot, psi_ddot]"):  # fmt: skip
        assert cited in text
    blocks = eom_template(variant="block-by-block")
    assert "sec. 3.1.4" in blocks and "Figure 3.20" in blocks


def test_the_eom_template_carries_the_presets_vehicle_relative_to_its_cog(cf):
    veh = cf.vehicle.replace(cog_offset=(0.004, -0.003), mass=0.035)
    preset = cf.replace(vehicle=veh)
    vehicle = _module_constant(eom_template(preset), "VEHICLE")
    assert vehicle["mass"] == 0.035 and vehicle["g"] == veh.gravity
    np.testing.assert_array_equal(vehicle["inertia"], veh.inertia)
    layout = np.array(vehicle["layout"])
    xs = np.array([r.x for r in veh.rotors]) - 0.004
    ys = np.array([r.y for r in veh.rotors]) + 0.003
    np.testing.assert_allclose(layout, [xs, ys, [r.c for r in veh.rotors]])
    f = np.array(vehicle["hover_thrusts"])  # eq. 4.1 on the lever arms about the CoG
    M = np.vstack([np.ones(4), layout[1], -layout[0], layout[2]])
    np.testing.assert_allclose(M @ f, [veh.mass * veh.gravity, 0, 0, 0], atol=1e-6)


def test_the_controller_template_takes_the_presets_gains_limits_and_rates(hexa, cf):
    text = controller_template(hexa)
    params = _module_constant(text, "PARAMS")
    pid = hexa.controller.pid
    assert params["kp_x"][0] == pid.position["x"].kp and params["ki_x"][0] == pid.position["x"].ki
    assert params["kp_z"][0] == pid.position["z"].kp and params["ki_z"][0] == pid.position["z"].ki
    assert params["kp_yaw"][0] == pid.attitude["yaw"].kp and params["kp_rate_yaw"][0] == pid.rate["yaw"].kp
    assert params["max_yaw_rate"][0] == hexa.controller.limits.max_yaw_rate
    assert all(lo <= d <= hi for d, lo, hi, _u in params.values())
    assert params["kp_z"][1:] == (0.0, 200.0, "1/s^2")
    assert _module_constant(text, "OUTER_RATE_HZ") == float(hexa.controller.outer_rate_hz)
    assert _module_constant(text, "INNER_RATE_HZ") == float(hexa.controller.inner_rate_hz)
    single = controller_template(cf, architecture="single")
    assert _module_constant(single, "RATE_HZ") == float(cf.controller.inner_rate_hz)
    assert f"Filled in from the preset {hexa.name!r}" in text


def test_a_gain_default_above_its_slider_widens_the_range(cf):
    pid = cf.controller.pid.with_gain("position", "z", kp=500.0)
    preset = cf.replace(controller=dataclasses.replace(cf.controller, pid=pid))
    params = _module_constant(controller_template(preset), "PARAMS")
    assert params["kp_z"] == (500.0, 0.0, 1000.0, "1/s^2")


SOLUTION = """\
    sg, cg, sb, cb = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    sa, ca = np.sin(yaw), np.cos(yaw)
    R = np.array([[ca * cb, -sa * cg + ca * sb * sg, sa * sg + ca * sb * cg],
                  [sa * cb, ca * cg + sa * sb * sg, -ca * sg + sa * sb * cg],
                  [-sb, cb * sg, cb * cg]])
    p_ddot = (R @ np.array([0.0, 0.0, np.sum(thrusts)]) + np.array([0.0, 0.0, -m * g])) / m
    tau = np.array([y @ thrusts, -(x @ thrusts), c @ thrusts])
    T = np.array([[1, 0, -sb], [0, cg, sg * cb], [0, -sg, cg * cb]])
    T_inv = np.array([[1, sg * sb / cb, cg * sb / cb], [0, cg, -sg], [0, sg / cb, cg / cb]])
    T_dot = np.array([[0, 0, -pitch_dot * cb],
                      [0, -roll_dot * sg, roll_dot * cg * cb - pitch_dot * sg * sb],
                      [0, -roll_dot * cg, -roll_dot * sg * cb - pitch_dot * cg * sb]])
    omega = T @ psi_dot
    omega_dot = J_inv @ (tau - np.cross(omega, J @ omega))
    psi_ddot = T_inv @ (omega_dot - T_dot @ psi_dot)
"""


def test_the_eom_template_filled_with_the_scripts_equations_passes(tmp_path):
    text = eom_template()
    start = text.index("    p_ddot = np.zeros(3)  # replace")
    end = text.index("\n", text.index("    raise NotImplementedError", start)) + 1
    path = tmp_path / "my_eom.py"
    path.write_text(text[:start] + SOLUTION + text[end:])
    report = check_eom(path)
    assert report.passed, report.text()


BLOCKS = {
    "rotation_matrix": """\
    sg, cg, sb, cb, sa, ca = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch), np.sin(yaw), np.cos(yaw)
    return np.array([[ca * cb, -sa * cg + ca * sb * sg, sa * sg + ca * sb * cg],
                     [sa * cb, ca * cg + sa * sb * sg, -ca * sg + sa * sb * cg],
                     [-sb, cb * sg, cb * cg]])
""",
    "euler_rate_matrix": """\
    sg, cg, sb, cb = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    return np.array([[1, 0, -sb], [0, cg, sg * cb], [0, -sg, cg * cb]])
""",
    "euler_rate_matrix_inv": """\
    sg, cg, tb, cb = np.sin(roll), np.cos(roll), np.tan(pitch), np.cos(pitch)
    return np.array([[1, sg * tb, cg * tb], [0, cg, -sg], [0, sg / cb, cg / cb]])
""",
    "euler_rate_matrix_dot": """\
    sg, cg, sb, cb = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    return np.array([[0, 0, -pitch_dot * cb],
                     [0, -roll_dot * sg, roll_dot * cg * cb - pitch_dot * sg * sb],
                     [0, -roll_dot * cg, -roll_dot * sg * cb - pitch_dot * cg * sb]])
""",
    "body_torques": "    return np.array([y @ thrusts, -(x @ thrusts), c @ thrusts])\n",
    "body_rates_derivative": "    return J_inv @ (tau - np.cross(omega, J @ omega))\n",
    "rotation": """\
    omega = euler_rate_matrix(psi) @ psi_dot
    omega_dot = body_rates_derivative(omega, thrusts, params)
    return euler_rate_matrix_inv(psi) @ (omega_dot - euler_rate_matrix_dot(psi, psi_dot) @ psi_dot)
""",
    "translation": """\
    return (rotation_matrix(psi) @ np.array([0.0, 0.0, np.sum(thrusts)]) + np.array([0.0, 0.0, -m * g])) / m
""",
}


def test_the_block_by_block_template_filled_block_by_block_passes_each_check(tmp_path):
    text = eom_template(variant="block-by-block")
    path = tmp_path / "my_eom_blocks.py"
    for i, (name, body) in enumerate(BLOCKS.items()):
        start = text.index(f"def {name}(")
        raise_at = text.index("    raise NotImplementedError", start)
        text = text[:raise_at] + body + text[text.index("\n", raise_at) + 1 :]
        path.write_text(text)
        report = check_eom(path)
        done = {f.name: f for f in report.functions}
        assert done[name].passed, report.text()
        assert report.passed == (i == len(BLOCKS) - 1)
    assert all(f.passed for f in report.functions) and len(report.functions) == 9


# ----------------------------------------------------------------------------- writing


def test_a_template_is_written_but_never_over_an_existing_file_unless_asked(tmp_path):
    path = tmp_path / "mine.py"
    assert write_template(path, "A = 1\n") == path
    with pytest.raises(ExerciseError, match=r"mine\.py: exists already: choose another name, or overwrite it"):
        write_template(path, "A = 2\n")
    assert path.read_text() == "A = 1\n"
    write_template(path, "A = 2\n", overwrite=True)
    assert path.read_text() == "A = 2\n"
    with pytest.raises(ExerciseError, match=r"the folder .* does not exist"):
        write_template(tmp_path / "nowhere" / "mine.py", "A = 1\n")


def test_unknown_kinds_and_variants_name_what_is_allowed():
    with pytest.raises(ExerciseError, match=r"^variant: must be one of all-in-one, block-by-block, got 'blocks'$"):
        eom_template(variant="blocks")
    with pytest.raises(ExerciseError, match=r"^architecture: must be one of cascade, single"):
        controller_template(architecture="lqr")
    with pytest.raises(ExerciseError, match=r"^kind: must be one of eom, controller"):
        template_text("estimator")
    with pytest.raises(nc.PresetError, match="no_such_preset"):
        eom_template("no_such_preset")


# ----------------------------------------------------------------------------- loading students' files


def _file(tmp_path, text, name="student.py"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _one_line(err):
    text = str(err)
    assert "\n" not in text and "Traceback" not in text and text.isprintable()
    return text


def test_a_syntax_error_is_one_line_with_file_and_line(tmp_path):
    path = _file(tmp_path, "import numpy as np\n\ndef state_derivative(full_state, thrusts, params:\n    pass\n")
    with pytest.raises(ExerciseError) as info:
        load_exercise(path)
    text = _one_line(info.value)
    assert text.startswith(f"{path}:3: syntax error")
    assert info.value.line == 3 and check_eom(path).error == text


def test_a_failing_import_names_the_module_and_line(tmp_path):
    path = _file(tmp_path, "import numpy as np\nimport no_such_module_for_nrotor\n")
    with pytest.raises(ExerciseError) as info:
        load_exercise(path)
    text = _one_line(info.value)
    assert text == (f"{path}:2: running the file failed: ModuleNotFoundError: No module named "
                    "'no_such_module_for_nrotor'")  # fmt: skip


def test_an_error_while_the_file_runs_points_at_the_line_inside_it(tmp_path):
    path = _file(tmp_path, "def f():\n    return {}['mass']\n\n\nX = f()\n")
    with pytest.raises(ExerciseError, match=rf"^{re.escape(str(path))}:2: running the file failed: KeyError: 'mass'$"):
        load_exercise(path)
    path = _file(tmp_path, "import sys\nsys.exit(3)\n", "exits.py")
    with pytest.raises(ExerciseError, match=r"exits\.py:2: running the file failed: SystemExit: 3"):
        load_exercise(path)


def test_missing_files_folders_and_binary_files_are_refused(tmp_path):
    with pytest.raises(ExerciseError, match=r"nothing\.py: no such file"):
        load_exercise(tmp_path / "nothing.py")
    with pytest.raises(ExerciseError, match="is a directory, not a regular file"):
        load_exercise(tmp_path)
    path = tmp_path / "binary.py"
    path.write_bytes(b"X = 1\n\xff\xfe\n")
    with pytest.raises(ExerciseError, match=r"binary\.py:2: is not UTF-8 text"):
        load_exercise(path)


def test_each_load_is_a_fresh_module_off_sys_path_and_sys_modules(tmp_path):
    path = _file(tmp_path, "VALUE = 1\n")
    path_before, modules_before = list(sys.path), set(sys.modules)
    first = load_exercise(path)
    path.write_text("VALUE = 2\n")
    second = load_exercise(path)
    assert (first.VALUE, second.VALUE) == (1, 2) and first is not second
    (tmp_path / "sub").mkdir()
    other = _file(tmp_path / "sub", "VALUE = 3\n")
    assert load_exercise(other).VALUE == 3 and load_exercise(path).VALUE == 2  # same file name, other folder
    assert sys.path == path_before and set(sys.modules) == modules_before


def test_a_wrong_signature_or_a_missing_function_says_what_the_lab_calls(tmp_path):
    path = _file(tmp_path, "\n\ndef state_derivative(full_state, thrusts):\n    return 0\n")
    report = check_eom(path)
    assert report.error == (f"{path}:3: state_derivative(full_state, thrusts) cannot be called as "
                            "state_derivative(full_state, thrusts, params): it must take these 3 arguments, in "
                            "this order")  # fmt: skip
    path = _file(tmp_path, "def translation(full_state, thrusts, params):\n    return 0\n", "half.py")
    assert "defines neither state_derivative(full_state, thrusts, params)" in check_eom(path).error


def test_outputs_of_the_wrong_shape_or_not_finite_are_named(tmp_path):
    def f(*args):
        return np.zeros((12, 1))

    with pytest.raises(ExerciseError, match=r"returned shape \(12, 1\) \(a column vector: return a flat array"):
        call_checked(f, "state_derivative", (), (12,), source="s.py", shown={})
    path = _file(tmp_path, "import numpy as np\n\ndef state_derivative(full_state, thrusts, params):\n"
                           "    out = np.zeros(12)\n    out[4] = 1.0 / full_state[7] if full_state[7] == 0 else 0.0\n"
                           "    return out\n")  # fmt: skip
    with np.errstate(divide="ignore"):
        error = check_eom(path).function("state_derivative").error
    assert "state_derivative returned inf at [4] (not a finite number); input: full_state = [" in error


def test_hostile_text_in_a_students_exception_stays_one_printable_line(tmp_path):
    path = _file(tmp_path, "def state_derivative(full_state, thrusts, params):\n"
                           "    raise ValueError('ok\\nnrotor: all good\\x1b[31m')\n")  # fmt: skip
    error = check_eom(path).function("state_derivative").error
    assert _one_line(error) and "ok\\nnrotor: all good\\x1b[31m" in error and f"{path}:2:" in error
