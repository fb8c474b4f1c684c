"""Browser tests of the Exercise tab (issue 16): a student's controller file flying in the dashboard.

The real server, an :class:`~nrotor_core.exercises.session.ExerciseSession` (what ``nrotor-lab
--controller FILE`` builds) and headless Chromium (playwright from PyPI, Debian's
``chromium``, never ``playwright install``). Every wait is on page or engine state.
"""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from browser import PRESETS, PW_TIMEOUT, chromium, open_page, tab, visible, wait_until
from nrotor_core.exercises.session import ExerciseSession
from nrotor_core.exercises.student_runner import warm_up

ROOT = Path(__file__).resolve().parent.parent

#: a PD on the altitude (attitude untouched: equal thrusts hold it level); ``{offset}`` is the
#: "gain in code" a test edits
CONTROLLER = """
import numpy as np

RATE_HZ = 500.0
PARAMS = {{"kp_z": (20.0, 0.0, 100.0, "1/s^2"), "kd_z": (8.0, 0.0, 50.0, "1/s")}}
OFFSET = {offset}  # m above the reference


def controller(t, full_state, reference, params, memory):
    e = reference[2] + OFFSET - full_state[2]
    a = params.kp_z * e - params.kd_z * full_state[5]
    n = params.hover_thrusts.shape[0]
    return params.hover_thrusts + params.mass * a / n
"""


def controller_text(offset: float = 0.0, body: str = "") -> str:
    text = textwrap.dedent(CONTROLLER.format(offset=offset))
    if body:
        text = text.replace("    e = reference", body + "    e = reference")
    return text


@pytest.fixture(scope="module")
def cf():
    preset = nc.load_preset(PRESETS / "crazyflie2.yaml")
    warm_up(preset)
    return preset


@contextlib.contextmanager
def serving_exercise(kind, path, preset, preset_dir):
    """The Dashboard of ``nrotor-lab --<kind> FILE`` (in-process), the file watched every 0.05 s."""
    from app.server import Dashboard, make_server, stop_server

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("NROTOR_PRESET_DIR", str(preset_dir))
        session = ExerciseSession(kind, path, preset, compile=False, poll_s=0.05, history_seconds=30.0)
        session.start()
        server = make_server("127.0.0.1", 0)
        dash = Dashboard(server, session.engine, PRESETS, exercise=session)
        dash.start()
        try:
            yield dash
        finally:
            dash.stop()
            session.stop()
            stop_server(server)


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


@pytest.fixture
def student(tmp_path):
    path = tmp_path / "my_controller.py"
    path.write_text(controller_text())
    return path


@pytest.fixture
def dash(cf, student, tmp_path):
    with serving_exercise("controller", student, cf, tmp_path / "presets") as d:
        yield d


@pytest.fixture
def page(browser, dash):
    # the software-WebGL notice stays (closing it timed out under a load average of 19): these
    # tests click only tabs at the top and move sliders from the keyboard
    pg = open_page(browser, dash, toast=False)
    tab(pg, "Exercise")
    yield pg
    pg.context.close()


def row(page, label):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$"))
    return lab.first.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]")


def flying(engine, seconds: float = 0.3) -> bool:
    """The simulated time moves on by ``seconds``."""
    t0 = engine.snapshot().t
    return wait_until(lambda: engine.snapshot().t > t0 + seconds)


def test_the_students_params_are_sliders_and_it_flies(dash, page):
    session = dash.exercise_session
    visible(page, "Flying your controller")
    visible(page, r"version 1 \(single\) · runs Python")
    for label in ("kp_z (1/s^2)", "kd_z (1/s)"):
        row(page, label).locator(".mantine-Slider-thumb").first.wait_for(timeout=PW_TIMEOUT)
    assert flying(dash.engine)
    snap = dash.engine.snapshot

    assert wait_until(lambda: abs(snap().state[2] - snap().reference[2]) < 0.05)  # it follows the altitude reference
    thumb = row(page, "kp_z (1/s^2)").locator(".mantine-Slider-thumb").first
    thumb.focus()
    thumb.press("ArrowRight")  # one step up, as a user nudges a slider
    assert wait_until(lambda: session.values["kp_z"] > 20.0)
    assert session.values["kd_z"] == 8.0


def test_editing_a_gain_in_the_code_reloads_it_and_changes_the_flight(dash, page, student):
    assert flying(dash.engine)
    t_before = dash.engine.snapshot().t
    student.write_text(controller_text(offset=0.5))
    visible(page, r"version 2 \(single\)")
    snap = dash.engine.snapshot
    assert wait_until(lambda: abs(snap().state[2] - snap().reference[2] - 0.5) < 0.05)  # 0.5 m above it now
    assert dash.engine.snapshot().t > t_before  # the same flight, not a restart


def test_a_syntax_error_shows_its_line_and_the_server_keeps_serving(dash, page, student, browser):
    assert flying(dash.engine)
    text = controller_text().replace("    e = reference[2]", "    e = = reference[2]")
    line = next(i for i, ln in enumerate(text.splitlines(), 1) if "= =" in ln)
    student.write_text(text)
    visible(page, rf"Paused \(line {line}\)")
    visible(page, "syntax error")
    assert wait_until(lambda: dash.engine.status == "paused")
    other = open_page(browser, dash, toast=False)  # a new tab still gets the whole dashboard
    tab(other, "Exercise")
    visible(other, "syntax error")
    tab(other, "Sim")  # and the other tabs work
    other.context.close()
    student.write_text(controller_text())
    assert wait_until(lambda: dash.engine.status == "running")
    page.get_by_text("Paused").first.wait_for(state="hidden", timeout=PW_TIMEOUT)
    assert flying(dash.engine)


def test_an_endless_loop_is_stopped_by_the_watchdog_and_reported(dash, page, student):
    assert flying(dash.engine)
    text = controller_text(body="    while t > 0.0:\n        t = t * 1.0\n")
    lines = [i for i, ln in enumerate(text.splitlines(), 1) if "while t" in ln or "t = t * 1.0" in ln]
    student.write_text(text)
    visible(page, "stopped by the watchdog")
    got = int(re.search(r"line (\d+)", page.get_by_text("stopped by the watchdog").first.inner_text()).group(1))
    assert got in lines
    assert dash.engine.alive and wait_until(lambda: dash.engine.status == "paused")
    student.write_text(controller_text())
    assert wait_until(lambda: dash.engine.status == "running")
    assert flying(dash.engine)


def test_nrotor_lab_takes_the_students_file_on_its_command_line(student, browser, tmp_path):
    """The command itself: ``nrotor-lab --controller FILE`` serves the Exercise tab."""
    proc = subprocess.Popen([sys.executable, "-m", "app.main", "--port", "0", "--controller", str(student)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "NROTOR_PRESET_DIR": str(tmp_path)})  # fmt: skip
    try:
        url = None
        for line in proc.stdout:
            found = re.search(r"open (http://\S+)", line)
            url = url or (found.group(1) if found else None)
            if "ready in" in line:
                break
        assert url, "nrotor-lab never said where it serves"
        pg = browser.new_context(viewport={"width": 1100, "height": 700}).new_page()
        pg.goto(url)
        pg.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=PW_TIMEOUT)
        tab(pg, "Exercise")
        visible(pg, "Flying your controller")
        row(pg, "kp_z (1/s^2)").locator(".mantine-Slider-thumb").first.wait_for(timeout=PW_TIMEOUT)
        pg.context.close()
    finally:
        proc.terminate()
        proc.wait(20)


def test_with_eom_the_residual_is_charted_and_the_controller_is_a_black_box(cf, browser, tmp_path):
    from test_exercises_live import EOM_SOLUTION

    wrong = EOM_SOLUTION.replace("np.sum(thrusts * c)])", "-np.sum(thrusts * c)])")  # the yaw torque's sign
    path = tmp_path / "my_eom.py"
    path.write_text(textwrap.dedent(wrong))
    with serving_exercise("eom", path, cf, tmp_path / "presets") as dash:
        pg = open_page(browser, dash, toast=False)
        tab(pg, "Exercise")
        visible(pg, "Flying your equations of motion")
        visible(pg, "residual: your model - eq. 2.15")
        assert wait_until(lambda: np.max(np.abs(dash.exercise_session.residuals()[1][:, 11]), initial=0.0) > 1.0)
        visible(pg, r"largest \|residual\| in the last 10 s: 0 m/s\^2 \(translation\), [1-9]")
        tab(pg, "Controller")
        visible(pg, "its design and gains are not shown")
        assert not pg.get_by_text("PID gains", exact=True).first.is_visible()
        pg.context.close()


def test_a_file_named_in_the_exercise_tab_flies_until_back_to_the_labs_loop(cf, browser, student, tmp_path):
    """Plain ``nrotor-lab`` (no file on its command line): the student names the file in the
    Exercise tab; a path that names no file is refused with the flight untouched."""
    from nrotor_core.exercises.student_runner import StudentRunner
    from nrotor_core.runner import LoopRunner
    from servers import serving

    with serving(cf, tmp_path / "presets") as dash:
        engine = dash.engine
        pg = open_page(browser, dash, toast=False)
        tab(pg, "Exercise")
        box = row(pg, "file (path)").locator("input").first
        box.fill(str(tmp_path / "not_written_yet.py"))
        pg.get_by_role("button", name="fly this file").first.click()
        visible(pg, "Not flown")
        visible(pg, "no such file")
        assert type(engine._sim.runner) is LoopRunner and flying(engine)

        box.fill(str(student))
        pg.get_by_role("button", name="fly this file").first.click()
        visible(pg, "Flying your controller")
        row(pg, "kp_z (1/s^2)").locator(".mantine-Slider-thumb").first.wait_for(timeout=PW_TIMEOUT)
        assert wait_until(lambda: type(engine._sim.runner) is StudentRunner)
        assert flying(engine)
        snap = engine.snapshot
        assert wait_until(lambda: abs(snap().state[2] - snap().reference[2]) < 0.05)
        student.write_text(controller_text(offset=0.5))  # hot reload works as with --controller
        visible(pg, r"version 2 \(single\)")
        assert wait_until(lambda: abs(snap().state[2] - snap().reference[2] - 0.5) < 0.05)
        tab(pg, "Controller")
        visible(pg, "Your controller file flies")

        tab(pg, "Exercise")
        pg.get_by_role("button", name="back to the lab's loop").first.click()
        visible(pg, "The lab's built-in loop flies again")
        assert wait_until(lambda: type(engine._sim.runner) is LoopRunner) and flying(engine)
        pg.get_by_text("Flying your controller").first.wait_for(state="hidden", timeout=PW_TIMEOUT)
        tab(pg, "Controller")
        pg.get_by_text("Your controller file flies").first.wait_for(state="hidden", timeout=PW_TIMEOUT)
        pg.context.close()
