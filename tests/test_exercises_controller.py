"""The controller exercise (issue 16, sec. 4.3): a student's controller flown on the non-linear vehicle.

The student's PID cascade here is the controller template with its gaps filled in as a
student would (sec. 4.3.2-4.3.3); the physics of the loop is checked against hand
calculations (a vehicle on the feed-forward of eq. 4.1 hovers; 20 % heavier, it falls at
g (1 - 1/1.2)).
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core.config.requirements import Requirements, StepRequirement
from nrotor_core.exercises import (
    ExerciseError,
    StudentController,
    check_controller,
    controller_params,
    controller_template,
    fly,
    gain_values,
    load_controller,
    numba_controller,
)  # fmt: skip
from nrotor_core.prediction import STEP_AT, standard_step

PRESETS = Path(__file__).resolve().parent.parent / "presets"

OUTER_LAWS = """\
    a_hi = np.sum(params.thrust_max * params.efficiency) / m - g
    a_lo = np.sum(params.thrust_min * params.efficiency) / m - g
    a_free = params.kp_z * ez + params.ki_z * memory.get("int_z", 0.0) - params.kd_z * vz
    a_z = clamp(a_free, a_lo, a_hi)
    if a_z == a_free:  # anti-windup: no integration while the thrust is out of reach
        memory["int_z"] = memory.get("int_z", 0.0) + ez * h
    memory["int_x"] = memory.get("int_x", 0.0) + ex * h
    memory["int_y"] = memory.get("int_y", 0.0) + ey * h
    a_x = params.kp_x * ex + params.ki_x * memory["int_x"] - params.kd_x * vx
    a_y = params.kp_y * ey + params.ki_y * memory["int_y"] - params.kd_y * vy
    pitch_ref = clamp(math.atan(a_x / g), -params.max_tilt, params.max_tilt)
    roll_ref = clamp(-math.atan(a_y / g), -params.max_tilt, params.max_tilt)
    omega_ref = np.array([
        clamp(params.kp_roll * (roll_ref - roll), -params.max_rate, params.max_rate),
        clamp(params.kp_pitch * (pitch_ref - pitch), -params.max_rate, params.max_rate),
        clamp(params.kp_yaw * e_yaw, -params.max_yaw_rate, params.max_yaw_rate),
    ])
"""
INNER_LAW = """\
    gains = np.array([params.kp_rate_roll, params.kp_rate_pitch, params.kp_rate_yaw])
    alpha = {sign}gains * (omega_ref - omega)
"""


def _fill(text: str, start: str, body: str) -> str:
    i = text.index(start)
    j = text.index("    raise NotImplementedError", i)
    j = text.index("\n", j) + 1
    return text[:i] + body + text[j:]


def filled_template(sign: str = "") -> str:
    """The cascade template, its gaps filled with a PID cascade (``sign="-"``: the rate loop's sign wrong)."""
    text = controller_template("crazyflie2")
    text = _fill(text, "    # YOUR CONTROL LAWS", OUTER_LAWS)
    return _fill(text, "    # YOUR CONTROL LAW (", INNER_LAW.format(sign=sign))


@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


@pytest.fixture(scope="module")
def pid_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("student") / "my_controller.py"
    path.write_text(filled_template())
    return path


@pytest.fixture(scope="module")
def pid_report(pid_file, cf):
    return check_controller(pid_file, cf)


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


FEED_FORWARD = """
    import numpy as np
    RATE_HZ = {rate}
    CALLS = []

    def controller(t, full_state, reference, params, memory):
        CALLS.append((t, memory.get("n", 0.0)))
        memory["n"] = memory.get("n", 0.0) + 1.0
        return np.array(params.hover_thrusts)
"""


# ----------------------------------------------------------------------------- a good controller passes


def test_a_student_pid_cascade_in_the_template_meets_the_crazyflies_requirements(pid_report, cf):
    assert pid_report.passed, pid_report.text()
    assert pid_report.error is None
    assert pid_report.architecture == "cascade"
    assert pid_report.rates == {"outer_controller": 100.0, "inner_controller": 500.0}
    assert set(pid_report.steps) == {"x", "y", "z", "yaw"}
    for c, step in pid_report.steps.items():
        req = cf.requirements[c]
        assert step.metrics["overshoot_percent"] <= req.overshoot
        assert step.metrics["settling_time"] <= req.settling
        assert step.flight.crash is None
    assert pid_report.mismatch.passed
    assert pid_report.mismatch.mass_true == pytest.approx(1.2 * cf.vehicle.mass)


def test_the_step_metrics_are_those_of_the_flown_response(pid_report):
    # the z step of the standard test: hover at 1 m, +0.5 m at 0.1 s (prediction.standard_step)
    step = pid_report.steps["z"]
    f = step.flight
    before, after = f.references[f.t < STEP_AT - 1e-9, 2], f.references[f.t >= STEP_AT - 1e-9, 2]
    assert np.all(before == 1.0) and np.all(after == 1.5)
    z = f.states[f.t >= STEP_AT - 1e-9, 2]
    t = f.t[f.t >= STEP_AT - 1e-9] - STEP_AT
    assert step.metrics["overshoot_percent"] == pytest.approx(max(0.0, (z.max() - 1.5) / 0.5 * 100), abs=1e-9)
    outside = np.flatnonzero(np.abs(z - 1.5) > 0.02 * 0.5)
    assert step.metrics["settling_time"] == pytest.approx(t[outside[-1] + 1], abs=1e-9)
    assert t[-1] == pytest.approx(4.0, abs=2e-3)  # held 4 s
    # x step: along x of the heading frame, the other channels held
    fx = pid_report.steps["x"].flight
    assert fx.references[-1].tolist() == pytest.approx([0.5, 0.0, 1.0, 0.0])
    assert pid_report.steps["yaw"].flight.references[-1, 3] == pytest.approx(math.pi / 4)


def test_pass_or_fail_follows_the_presets_requirements(pid_file, cf, pid_report):
    x_overshoot = pid_report.steps["x"].metrics["overshoot_percent"]
    assert x_overshoot > 0.1
    strict = dict(cf.requirements.channels, x=StepRequirement(overshoot=x_overshoot / 2, settling=3.0))
    report = check_controller(pid_file, cf.replace(requirements=Requirements(strict)), channels=("x",),
                              mismatch=False)  # fmt: skip
    assert not report.passed
    assert "overshoot" in report.steps["x"].reason and f"> {x_overshoot / 2:g} %" in report.steps["x"].reason


def test_the_report_reads_as_lines_and_as_data(pid_report):
    lines = pid_report.lines()
    assert lines[0].endswith("PASSED") and all(line.isprintable() for line in lines)
    assert any(line.startswith("z step: ok") for line in lines)
    d = pid_report.to_dict()
    assert d["steps"]["x"]["metrics"]["rise_time"] > 0 and d["mismatch"]["passed"]


# ----------------------------------------------------------------------------- the loop's physics and timing


def test_on_the_feed_forward_of_eq_4_1_the_vehicle_hovers_and_a_heavier_one_falls_at_the_missing_weight(tmp_path, cf):
    program = load_controller(_write(tmp_path, "ff.py", FEED_FORWARD.format(rate=500.0)))
    believed = cf.vehicle_for_controller
    params = controller_params(believed, gain_values(program.gains))
    runner = StudentController(program, params, cf.simulation.dt, cf.vehicle.n_rotors)
    sp = standard_step(cf, "z", amplitude=0.0, hold=3.0)
    hover = fly(runner, sp.vehicle, sp.reference, sp.simulation, 2.0)
    assert hover.crash is None
    np.testing.assert_allclose(hover.states[:, 2], 1.0, atol=1e-9)
    np.testing.assert_allclose(hover.states[:, 6:12], 0.0, atol=1e-9)
    heavy = sp.vehicle.replace(mass=1.2 * believed.mass)
    fall = fly(runner, heavy, sp.reference, sp.simulation, 3.0)
    a = cf.vehicle.gravity * (1.0 - 1.0 / 1.2)  # m_true z'' = m_c g - m_true g
    k = np.flatnonzero(fall.t <= 0.5)[-1]
    assert fall.states[k, 2] == pytest.approx(1.0 - 0.5 * a * fall.t[k] ** 2, abs=1e-9)
    assert fall.crash.startswith("hit the ground")
    assert fall.crash_time == pytest.approx(math.sqrt(2.0 / a), abs=2e-3)
    assert f"{a * math.sqrt(2.0 / a):.3g} m/s" in fall.crash


def test_the_controller_is_called_at_its_declared_rate_with_its_memory_held(tmp_path, cf):
    program = load_controller(_write(tmp_path, "ff50.py", FEED_FORWARD.format(rate=50.0)))
    params = controller_params(cf.vehicle, gain_values(program.gains))
    runner = StudentController(program, params, cf.simulation.dt, cf.vehicle.n_rotors)
    sp = standard_step(cf, "z", amplitude=0.0)
    for _flight in range(2):
        program.module.CALLS.clear()
        f = fly(runner, sp.vehicle, sp.reference, sp.simulation, 0.2)
        times = [t for t, _n in program.module.CALLS]
        assert times == pytest.approx(np.arange(10) * 0.02)  # every 20 plant steps of 1 ms
        assert [n for _t, n in program.module.CALLS] == list(range(10))  # memory kept, empty at the start
    assert np.all(f.commands == f.commands[0])


def test_a_cascade_calls_the_outer_and_inner_loops_at_their_rates(tmp_path, cf):
    path = _write(tmp_path, "cascade.py", """
        import numpy as np
        OUTER_RATE_HZ = 100.0
        INNER_RATE_HZ = 500.0
        SEEN = []

        def outer_controller(t, full_state, reference, params, memory):
            return np.array([params.mass * params.g, t, 0.0, 0.0])

        def inner_controller(t, full_state, outer_output, params, memory):
            SEEN.append((t, outer_output[1]))
            return np.array(params.hover_thrusts)
    """)  # fmt: skip
    program = load_controller(path)
    runner = StudentController(program, controller_params(cf.vehicle, {}), 0.001, cf.vehicle.n_rotors)
    sp = standard_step(cf, "z", amplitude=0.0)
    fly(runner, sp.vehicle, sp.reference, sp.simulation, 0.1)
    seen = program.module.SEEN
    assert [t for t, _o in seen] == pytest.approx(np.arange(50) * 0.002)
    # the inner loop sees the latest outer output: made at the last multiple of 10 ms
    assert [o for _t, o in seen] == pytest.approx([math.floor(t / 0.01 + 1e-9) * 0.01 for t, _o in seen])


# ----------------------------------------------------------------------------- bad controllers fail clearly


def test_an_unstable_controller_fails_every_test_with_the_reason(tmp_path, cf):
    path = tmp_path / "unstable.py"
    path.write_text(filled_template(sign="-"))  # positive feedback in the rate loops
    report = check_controller(path, cf)
    assert not report.passed and report.error is None
    for c in ("x", "y", "z", "yaw"):
        assert not report.steps[c].passed
        assert report.steps[c].reason.startswith("crashed at t = ")
        assert report.steps[c].flight.crash is not None
    assert not report.mismatch.passed and "crashed" in report.mismatch.reason


def test_without_integral_action_the_mismatch_hover_keeps_the_weight_error(pid_file, cf):
    report = check_controller(pid_file, cf, gains={"ki_z": 0.0, "ki_x": 0.0, "ki_y": 0.0}, channels=())
    m = report.mismatch
    assert not m.passed and "integral" in m.reason and "z" in m.reason
    # PD at rest: m_c (g + kp_z e) = m_true g  ->  e = g (1.2 - 1) / kp_z
    assert m.final_errors["z"] == pytest.approx(cf.vehicle.gravity * 0.2 / 64.0, rel=1e-3)
    assert report.gains["ki_z"] == 0.0 and report.gains["kp_z"] == 64.0


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ("return np.zeros(3)", ["controller returned shape (3,)", "4 thrust commands", "standard x step"]),
        ("return None", ["controller returned None"]),
        ("return np.array(params.hover_thrusts) * (np.nan if t > 0.051 else 1.0)",
         ["returned nan at [0]", "t = 0.052 s", "full_state = ["]),
        ("return np.array(params.hover_thrusts) / (t - t)", ["returned inf"]),
        ("return [1.0, 2.0, 'x', 4.0]", ["not numbers"]),
    ],
)  # fmt: skip
def test_a_wrong_output_is_reported_with_the_function_time_and_input(tmp_path, cf, body, words):
    path = _write(tmp_path, "bad.py", f"""
        import numpy as np
        RATE_HZ = 500.0

        def controller(t, full_state, reference, params, memory):
            {body}
    """)  # fmt: skip
    with np.errstate(all="ignore"):
        report = check_controller(path, cf)
    assert not report.passed
    assert report.error.startswith(str(path))
    for w in words:
        assert w in report.error
    assert "\n" not in report.error and "Traceback" not in report.error


def test_an_outer_loop_of_the_wrong_size_names_its_output(tmp_path, cf):
    path = _write(tmp_path, "outer.py", """
        import numpy as np
        OUTER_RATE_HZ = 100.0
        INNER_RATE_HZ = 500.0

        def outer_controller(t, full_state, reference, params, memory):
            return np.zeros(3)

        def inner_controller(t, full_state, outer_output, params, memory):
            return np.array(params.hover_thrusts)
    """)  # fmt: skip
    report = check_controller(path, cf)
    assert "outer_controller returned shape (3,)" in report.error
    assert "[f_total, omega_ref_x, omega_ref_y, omega_ref_z]" in report.error


def test_an_exception_in_the_students_code_names_its_line(tmp_path, cf):
    path = _write(tmp_path, "raises.py", """
        import numpy as np
        RATE_HZ = 500.0

        def helper(x):
            return 1.0 / x

        def controller(t, full_state, reference, params, memory):
            return np.array(params.hover_thrusts) * helper(float(full_state[0]))
    """)  # fmt: skip
    report = check_controller(path, cf)
    assert f"{path}:6:" in report.error
    assert "ZeroDivisionError: float division by zero" in report.error and "in helper" in report.error


@pytest.mark.parametrize(
    ("header", "words"),
    [
        ("RATE_HZ = 0.0", ["RATE_HZ: must be a number in [1, 10000] Hz, got 0.0", ":3:"]),
        ("", ["declares no RATE_HZ"]),
        ("RATE_HZ = 500.0\nPARAMS = {'kp': (5.0, 10.0, 20.0, '1/s')}",
         ["PARAMS['kp']: the default 5 must lie in [min, max] = [10, 20]", ":4:"]),
        ("RATE_HZ = 500.0\nPARAMS = {'mass': (5.0, 0.0, 20.0, 'kg')}", ["the name mass is taken"]),
        ("RATE_HZ = 500.0\nPARAMS = {'kp': 5.0}", ["PARAMS['kp'] must be (default, min, max, unit)"]),
    ],
)  # fmt: skip
def test_bad_declarations_are_one_line_with_file_and_line(tmp_path, cf, header, words):
    path = tmp_path / "decl.py"
    path.write_text("import numpy as np\n\n" + header + "\n\n\ndef controller(t, full_state, reference, params, "
                    "memory):\n    return np.array(params.hover_thrusts)\n")  # fmt: skip
    report = check_controller(path, cf)
    assert not report.passed
    for w in words:
        assert w in report.error
    assert "\n" not in report.error


def test_gains_from_outside_must_be_declared_and_in_range(pid_file, cf):
    with pytest.raises(ExerciseError, match=r"^gains\.kp_z: must be in \[0, 200\] 1/s\^2, got 300$"):
        check_controller(pid_file, cf, gains={"kp_z": 300})
    with pytest.raises(ExerciseError, match=r"^gains\.kp_q: the controller declares no such parameter"):
        check_controller(pid_file, cf, gains={"kp_q": 1.0})


def test_bad_arguments_name_the_field_and_its_range(pid_file, cf):
    with pytest.raises(ExerciseError, match=r"^hold: must be in \(0, 60\] s, got -1$"):
        check_controller(pid_file, cf, hold=-1)
    with pytest.raises(ExerciseError, match=r"^channels: must be among x, y, z, yaw, got 'roll'$"):
        check_controller(pid_file, cf, channels=("roll",))


def test_a_file_with_no_controller_says_what_to_define(tmp_path, cf):
    report = check_controller(_write(tmp_path, "empty.py", "X = 1\n"), cf)
    assert "defines neither controller(" in report.error and "nrotor exercise new controller" in report.error
    report = check_controller(_write(tmp_path, "sig.py", """
        RATE_HZ = 100.0
        def controller(t, full_state, reference):
            return None
    """), cf)  # fmt: skip
    assert "cannot be called as controller(t, full_state, reference, params, memory)" in report.error


# ----------------------------------------------------------------------------- Numba

NUMBA_CONTROLLER = """
    import numpy as np
    RATE_HZ = 250.0
    PARAMS = {"kp_z": (20.0, 0.0, 100.0, "1/s^2"), "kd_z": (8.0, 0.0, 50.0, "1/s")}

    def controller(t, full_state, reference, params, memory):
        e = reference[2] - full_state[2]
        memory["n"] = memory.get("n", 0.0) + 1.0
        a = params.kp_z * e - params.kd_z * full_state[5]
        n = params.hover_thrusts.shape[0]
        return params.hover_thrusts + np.full(n, params.mass * a / n)
"""


def test_a_numba_compatible_controller_compiles_and_flies_the_same(tmp_path, cf):
    path = _write(tmp_path, "fast.py", NUMBA_CONTROLLER)
    plain = check_controller(path, cf, channels=("z",), mismatch=False)
    fast = check_controller(path, cf, channels=("z",), mismatch=False, numba=True)
    assert fast.numba.compiled and fast.numba.agrees, fast.numba.message
    np.testing.assert_allclose(fast.steps["z"].flight.states, plain.steps["z"].flight.states, rtol=1e-9, atol=1e-12)
    assert plain.numba is None


def test_a_controller_numba_cannot_compile_is_flown_in_plain_python(tmp_path, cf):
    path = _write(tmp_path, "slow.py", NUMBA_CONTROLLER.replace('memory["n"] = memory.get("n", 0.0) + 1.0',
                                                                 'memory["log"] = [t]'))  # fmt: skip
    program = load_controller(path)
    variant = numba_controller(program, controller_params(cf.vehicle, gain_values(program.gains)))
    assert not variant.compiled and "plain Python" in variant.message and variant.message.isprintable()
    report = check_controller(path, cf, channels=("z",), mismatch=False, numba=True)
    assert not report.numba.compiled and report.steps["z"].flight.crash is None


def test_the_params_are_read_only_named_tuples(cf):
    params = controller_params(cf.vehicle_for_controller, {"kp_z": 1.0})
    assert params.kp_z == 1.0 and params.mass == cf.vehicle.mass
    with pytest.raises(ValueError, match="read-only"):
        params.hover_thrusts[0] = 0.0
    M = np.vstack([np.ones(4), params.layout[1], -params.layout[0], params.layout[2]])
    np.testing.assert_allclose(M @ (params.hover_thrusts * params.efficiency), [cf.vehicle.weight, 0, 0, 0],
                               atol=1e-12)  # eq. 4.1  # fmt: skip
