"""The CLI through processes of its own: the installed ``nrotor`` console script, and ``nrotor
exercise check``, which runs the student's file in a child process (a watchdog stops it). Split
from tests/test_cli.py (in-process, the fast tier) because each test starts a Python process:
about 24 s in all on the 2-core box, listed in ``SLOW_FILES`` (tests/conftest.py).
"""

from __future__ import annotations

import json
import multiprocessing
import shutil
import subprocess

import pytest

import nrotor_core as nc
from malformed_corpus import CORPUS, check_message
from test_cli import (
    BAD_MASS_LINE,
    BAD_MASS_PRESET,
    CRAZYFLIE,
    HOVER_STATE,
    TRANSPOSED,
    filled_eom,
    floats,
    new_eom,
    quiet_compiles,  # noqa: F401 - autouse here too: a first run's compile messages are not what these read
    run,
    run_json,
    strict_json,
    write,
)
from test_exercises_controller import filled_template  # the student's PID cascade (sec. 4.3)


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


def test_exercise_check_eom_passes_the_scripts_equations_and_names_a_planted_mistake(capsys, tmp_path):
    path = tmp_path / "my_eom.py"
    text = new_eom(capsys, path)
    path.write_text(filled_eom(text))
    rc, out, err = run(capsys, "exercise", "check", "eom", path)
    assert rc == 0, out + err
    assert "PASSED" in out.splitlines()[0]
    data = run_json(capsys, "exercise", "check", "eom", path, "crazyflie2", "--numba")
    assert data["passed"] is True and data["timed_out"] is False
    assert any(v["name"].startswith("preset") for v in data["report"]["vehicles"])  # the preset's vehicle too
    assert isinstance(data["report"]["numba"]["compiled"], bool)
    path.write_text(filled_eom(text, TRANSPOSED))
    rc, out, err = run(capsys, "exercise", "check", "eom", path, "--json")
    assert rc == 1 and err == ""
    data = strict_json(out)
    assert data["passed"] is False
    blocks = [b for f in data["report"]["functions"] for b in f["blocks"]]
    keys = {m["key"] for b in blocks for combo in b["mistakes"] for m in combo}
    assert "rotation.transposed" in keys
    rc, out, err = run(capsys, "exercise", "check", "eom", path)
    assert rc == 1 and "FAILED" in out and "transposed" in out


def test_exercise_check_stops_a_function_that_never_returns(capsys, tmp_path):
    path = tmp_path / "loops.py"
    path.write_text("def state_derivative(full_state, thrusts, params):\n    while True:\n        pass\n")
    rc, out, err = run(capsys, "exercise", "check", "eom", path, "--timeout", "2", "--json")
    assert rc == 1
    data = strict_json(out)
    assert data["passed"] is False and data["timed_out"] is True and "never return" in data["error"]
    assert multiprocessing.active_children() == []  # the child was stopped
    rc, out, err = run(capsys, "exercise", "check", "eom", path, "--timeout", "1")
    assert rc == 1 and err == "" and "did not finish within 1 s" in out


def test_exercise_check_controller_passes_the_reference_cascade_and_fails_a_sign_error(capsys, tmp_path):
    good, bad = tmp_path / "my_controller.py", tmp_path / "wrong_sign.py"
    good.write_text(filled_template())
    bad.write_text(filled_template(sign="-"))  # positive feedback in the rate loops
    data = run_json(capsys, "exercise", "check", "controller", good, "crazyflie2")
    assert data["passed"] is True and set(data["report"]["steps"]) == {"x", "y", "z", "yaw"}
    rc, out, err = run(capsys, "exercise", "check", "controller", bad)  # the Crazyflie by default
    assert rc == 1 and err == "" and "FAILED" in out.splitlines()[0] and "crash" in out
