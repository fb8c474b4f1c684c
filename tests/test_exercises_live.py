"""Flying a student's code live (issue 16): the step loop, reload, faults and the watchdog.

The engines here are stepped without a thread (``engine.step``), so every flight is
deterministic; the watcher thread is tested by waiting on its result, never on a time.
The reference solutions are written here from the script (eq. 2.15; the PID cascade of the
controller tests), not copied from the lab's code.
"""

from __future__ import annotations

import math
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core.changes import add_mass_change, apply_change
from nrotor_core.dynamics import state_derivative as reference_model
from nrotor_core.engine import Engine
from nrotor_core.exercises import ExerciseError
from nrotor_core.exercises.controller_flight import fly
from nrotor_core.exercises.controller_program import StudentController, load_controller
from nrotor_core.exercises.live_code import load_live, uninterruptible_reason
from nrotor_core.exercises.params import controller_params, gain_values
from nrotor_core.exercises.session import ExerciseSession
from nrotor_core.exercises.student_runner import warm_up
from nrotor_core.exercises.watchdog import StudentTimeout, Watchdog
from nrotor_core.kernels.stepwise import reference_derivative
from servers import wait_until
from test_exercises_controller import filled_template

PRESETS = Path(__file__).resolve().parent.parent / "presets"

#: eq. 2.15 written from the script: R of eq. 2.3 (z-y'-x''), T of eq. 2.11, T_dot of eq. A.6
EOM_SOLUTION = """
import math
import numpy as np


def state_derivative(full_state, thrusts, params):
    roll, pitch, yaw = full_state[6], full_state[7], full_state[8]
    psi_dot = full_state[9:12]
    cg, sg = math.cos(roll), math.sin(roll)
    cb, sb = math.cos(pitch), math.sin(pitch)
    ca, sa = math.cos(yaw), math.sin(yaw)
    R = np.array([[ca * cb, ca * sb * sg - sa * cg, ca * sb * cg + sa * sg],
                  [sa * cb, sa * sb * sg + ca * cg, sa * sb * cg - ca * sg],
                  [-sb, cb * sg, cb * cg]])
    p_ddot = R @ np.array([0.0, 0.0, np.sum(thrusts)]) / params.mass - np.array([0.0, 0.0, params.g])
    x, y, c = params.layout[0], params.layout[1], params.layout[2]
    tau = np.array([np.sum(thrusts * y), -np.sum(thrusts * x), np.sum(thrusts * c)])
    T = np.array([[1.0, 0.0, -sb], [0.0, cg, sg * cb], [0.0, -sg, cg * cb]])
    dr, dp, dy = psi_dot
    T_dot = np.array([[0.0, 0.0, -cb * dp], [0.0, -sg * dr, cg * cb * dr - sg * sb * dp],
                      [0.0, -cg * dr, -sg * cb * dr - cg * sb * dp]])
    omega = T @ psi_dot
    omega_dot = params.inertia_inv @ (tau - np.cross(omega, params.inertia @ omega))
    psi_ddot = np.linalg.solve(T, omega_dot - T_dot @ psi_dot)
    return np.concatenate((full_state[3:6], p_ddot, psi_dot, psi_ddot))
"""

#: holds hover with a PD on z only (enough for the few steps a fault test flies)
HOVER = """
import numpy as np
RATE_HZ = 500.0
PARAMS = {"kp_z": (20.0, 0.0, 100.0, "1/s^2"), "kd_z": (8.0, 0.0, 50.0, "1/s")}


def controller(t, full_state, reference, params, memory):
    memory["n"] = memory.get("n", 0.0) + 1.0
    a = params.kp_z * (reference[2] - full_state[2]) - params.kd_z * full_state[5]
    n = params.hover_thrusts.shape[0]
    return params.hover_thrusts + params.mass * a / n
"""


@pytest.fixture(scope="module")
def cf():
    preset = nc.load_preset(PRESETS / "crazyflie2.yaml")
    warm_up(preset)
    return preset


def _write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path


def _line(text: str, fragment: str) -> int:
    """The 1-based line of ``text`` (as written to a file) that contains ``fragment``."""
    return next(i for i, ln in enumerate(textwrap.dedent(text).splitlines(), 1) if fragment in ln)


def _session(kind, path, preset, **kw):
    return ExerciseSession(kind, path, preset, compile=kw.pop("compile", False), record_hz=1000.0, **kw)


# ----------------------------------------------------------------------------- the reference of the residual
def test_the_residuals_reference_is_eq_2_15_of_the_lab_and_of_the_script(tmp_path):
    """reference_derivative equals nrotor_core.dynamics (no drag) and a hand-written eq. 2.15, on an
    asymmetric 5-rotor vehicle with a CoG offset and a full inertia, at tilted spinning states."""
    from conftest import COG_OFFSET, FULL_INERTIA
    from nrotor_core.config.vehicle import Rotor, Vehicle
    from nrotor_core.exercises.params import eom_params

    rotors = tuple(Rotor(x=0.2 * math.cos(a), y=0.15 * math.sin(a), c=0.01 * (-1) ** i, thrust_max=8.0)
                   for i, a in enumerate(np.linspace(0.3, 2 * math.pi + 0.3, 5, endpoint=False)))  # fmt: skip
    vehicle = Vehicle(mass=1.3, inertia=FULL_INERTIA, gravity=9.81, cog_offset=COG_OFFSET, rotors=rotors)
    module = load_live("eom", _write(tmp_path / "eom.py", EOM_SOLUTION)).module
    params = eom_params(vehicle)
    rng = np.random.default_rng(7)
    out = np.empty(12)
    for _ in range(200):
        s = np.concatenate([rng.normal(size=6), rng.uniform(-1.2, 1.2, 3), rng.uniform(-5, 5, 3)])
        f = rng.uniform(0.0, 8.0, 5)
        reference_derivative(s, f, params.mass, params.g, params.inertia, params.inertia_inv,
                             np.ascontiguousarray(params.layout), out)  # fmt: skip
        expected = reference_model(vehicle, s, f)
        np.testing.assert_allclose(out, expected, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(module.state_derivative(s, f, params), expected, rtol=1e-10, atol=1e-10)


# ----------------------------------------------------------------------------- loading
@pytest.mark.parametrize("kind", ["eom", "controller"])
def test_a_pipe_or_a_device_named_as_the_students_file_is_refused_at_once(tmp_path, kind):
    """Issue 11's special files, on the exercise paths (nrotor-lab --eom/--controller, the Exercise
    tab's file box): the watched file is read as a regular file of at most MAX_SOURCE_BYTES, or not
    at all. Before, a named pipe hung the start and /dev/zero read until the memory ran out."""
    import os
    import subprocess
    import sys

    fifo = tmp_path / "student.py"
    os.mkfifo(fifo)  # no writer: opening it for reading blocks forever unless refused
    code = ("import sys, resource, nrotor_core as nc\n"
            "from nrotor_core.exercises.watched_file import WatchedFile\n"
            "resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))\n"  # reading /dev/zero to the end dies here
            "w = WatchedFile(sys.argv[1], sys.argv[2], compile=False, preset=nc.load_preset(sys.argv[3]))\n"
            "print(w.load(), w.changed(), w.error)\n")  # fmt: skip
    for path, what in ((str(fifo), "named pipe"), ("/dev/zero", "device"), (str(tmp_path), "directory")):
        out = subprocess.run([sys.executable, "-c", code, kind, path, str(PRESETS / "crazyflie2.yaml")],
                             capture_output=True, text=True, timeout=60)  # fmt: skip
        assert out.returncode == 0, out.stderr
        loaded, changed, error = out.stdout.strip().split(" ", 2)
        assert (loaded, changed) == ("False", "False") and what in error and "regular file" in error, out.stdout


def test_a_syntax_error_names_its_line(tmp_path):
    text = HOVER.replace('memory["n"] = ', 'memory["n"] = = ')
    path = _write(tmp_path / "c.py", text)
    with pytest.raises(ExerciseError, match="syntax error") as err:
        load_live("controller", path)
    line = _line(text, "= =")
    assert err.value.line == line and str(err.value).startswith(f"{path}:{line}:")


def test_an_endless_loop_at_the_top_of_the_file_is_stopped_with_its_line(tmp_path):
    path = _write(tmp_path / "c.py", "x = 0\nwhile True:\n    x += 1\n")
    with pytest.raises(ExerciseError, match="endless loop") as err:
        load_live("eom", path)
    assert err.value.line in (2, 3)


def test_code_the_watchdog_could_not_stop_compiled_stays_python(tmp_path):
    loop = load_live("controller", _write(tmp_path / "a.py", HOVER + "\n\ndef helper(x):\n    while x > 0:\n"
                                                              "        x -= 1\n    return x\n"))  # fmt: skip
    assert "while loop (line" in uninterruptible_reason(loop.module)
    recursive = load_live("controller", _write(tmp_path / "b.py", HOVER + "\n\ndef f(n):\n    return f(n - 1)\n"))
    assert "calls itself" in uninterruptible_reason(recursive.module)
    assert uninterruptible_reason(load_live("controller", _write(tmp_path / "c.py", HOVER)).module) is None


# ----------------------------------------------------------------------------- the watchdog
def test_the_watchdog_stops_an_endless_loop_inside_the_call_and_the_thread_carries_on():
    dog = Watchdog(poll_s=0.01)
    caught = []

    def spin():
        i = 0
        while True:
            i += 1

    def work():
        try:
            with dog.guard("spin", 0.05):
                spin()
        except StudentTimeout as exc:
            caught.append(exc.__traceback__.tb_next.tb_frame.f_code.co_name)
        with dog.guard("quick", 5.0):  # the same thread goes on calling
            caught.append(sum(range(10)))

    t = threading.Thread(target=work)
    t.start()
    t.join(20.0)
    assert not t.is_alive()
    assert caught[0] in ("spin", "__exit__") and caught[1] == 45
    assert dog.fired == 1


def test_a_call_that_ends_before_its_deadline_never_gets_the_exception_later():
    dog = Watchdog(poll_s=0.001)
    for _ in range(2000):
        with dog.guard("short", 10.0):
            pass
    x = 0
    for i in range(200_000):  # the lab's own code after the calls: nothing arrives here
        x += i
    assert dog.fired == 0 and x == sum(range(200_000))


# ----------------------------------------------------------------------------- flying a controller
def test_the_engine_flies_a_student_controller_as_the_check_flies_it(tmp_path, cf):
    path = _write(tmp_path / "pid.py", filled_template())
    session = _session("controller", path, cf)
    n = 1500
    assert session.engine.step(n) == n
    hist = session.engine.history()
    program = load_controller(path)
    params = controller_params(cf.vehicle_for_controller, gain_values(program.gains))
    flight = fly(StudentController(program, params, cf.simulation.dt, cf.vehicle.n_rotors), cf.vehicle, cf.reference,
                 cf.simulation, n * cf.simulation.dt)  # fmt: skip
    rows = np.searchsorted(flight.t, hist["t"] - 1e-12)
    np.testing.assert_allclose(hist["state"], flight.states[rows], rtol=0, atol=1e-9)
    assert np.ptp(hist["state"][:, 0]) > 0.05  # it flew the reference's first x step
    assert session.status().how == "Python"


def test_gains_move_live_within_their_declared_ranges(tmp_path, cf):
    session = _session("controller", _write(tmp_path / "c.py", HOVER), cf)
    session.engine.step(10)
    assert session.runner.memory["controller"]["n"] == 10.0 / 2  # 500 Hz on a 1 kHz plant: every other step
    session.set_gain("kp_z", 50.0)
    assert session.values == {"kp_z": 50.0, "kd_z": 8.0}
    with pytest.raises(ExerciseError, match=r"gains.kp_z: must be in \[0, 100\]"):
        session.set_gain("kp_z", 500.0)
    with pytest.raises(ExerciseError, match="declares no such parameter"):
        session.set_gain("ki_z", 1.0)


def test_a_stronger_gain_holds_the_altitude_closer_under_a_heavier_vehicle(tmp_path, cf):
    """20 % more mass than the controller believes: the PD's commands m (g + a) hold 1.2 m g when
    a = 0.2 g, i.e. a steady sag of 0.2 g / kp_z; a higher kp_z set from the slider sags less."""
    heavy = apply_change(cf, add_mass_change(cf, 0.2 * cf.vehicle.mass))
    assert heavy.vehicle_for_controller.mass == cf.vehicle.mass
    sags = []
    for kp in (20.0, 80.0):
        session = _session("controller", _write(tmp_path / f"c{kp:g}.py", HOVER), heavy)
        session.set_gain("kp_z", kp)
        session.engine.step(4000)
        z = session.engine.history()["state"][-1, 2]
        sags.append(1.0 - z)
    g = cf.vehicle.gravity
    for kp, sag in zip((20.0, 80.0), sags, strict=True):
        assert sag == pytest.approx(0.2 * g / kp, rel=0.05)
    assert sags[1] < sags[0] / 3


# ----------------------------------------------------------------------------- reload and faults
def test_a_reload_keeps_the_flight_and_the_memory(tmp_path, cf):
    path = _write(tmp_path / "c.py", HOVER)
    session = _session("controller", path, cf)
    session.engine.step(100)
    t0 = session.engine.snapshot().t
    _write(path, HOVER.replace("(20.0, 0.0, 100.0", "(30.0, 0.0, 100.0"))
    assert session.reload()
    assert session.version == 2 and session.values["kp_z"] == 20.0  # the slider's value stays
    session.engine.step(100)
    assert session.engine.snapshot().t == pytest.approx(t0 + 0.1)
    assert session.runner.memory["controller"]["n"] == 100.0  # counted on across the reload


@pytest.mark.parametrize(("body", "words"), [
    ("    return np.zeros(3)\n", "returned shape (3,)"),
    ("    return params.hover_thrusts * float('nan')\n", "non-finite number"),
    ("    return None\n", "returned None"),
    ("    raise ValueError('bad gain')\n", "raised ValueError: bad gain"),
])  # fmt: skip
def test_a_failing_call_pauses_the_engine_with_the_file_and_the_fix_resumes_it(tmp_path, cf, body, words):
    good = HOVER
    bad = good.replace(
        '    memory["n"] = memory.get("n", 0.0) + 1.0\n',
        '    memory["n"] = memory.get("n", 0.0) + 1.0\n    if t > 0.05:\n    ' + body,
    )
    path = _write(tmp_path / "c.py", bad)
    session = _session("controller", path, cf)
    with session:
        session.engine.start()
        assert wait_until(lambda: session.error is not None)
        assert wait_until(lambda: session.engine.status == "paused")
        assert words in str(session.error) and str(session.error).startswith(str(path))
        t_paused = session.engine.snapshot().t
        assert 0.04 < t_paused <= 0.05 + 1e-9
        assert session.engine.alive
        _write(path, good)
        assert session.reload()
        assert wait_until(lambda: session.engine.snapshot().t > t_paused + 0.2)
        assert session.engine.status == "running" and session.error is None


def test_a_failed_call_rewinds_the_students_memory_with_the_flight(tmp_path, cf):
    """The flight pauses at the boundary its last chunk started from; the memory (here a count of
    the calls, one at every even plant step at 500 Hz on the 1 kHz plant) goes back there too,
    so the flight resumes as if the failed chunk had never flown."""
    bad = HOVER.replace(
        '    memory["n"] = memory.get("n", 0.0) + 1.0\n',
        '    memory["n"] = memory.get("n", 0.0) + 1.0\n    if t > 0.05:\n        raise ValueError("x")\n',
    )
    path = _write(tmp_path / "c.py", bad)
    session = _session("controller", path, cf)
    dt = cf.simulation.dt
    every = round(1.0 / (500.0 * dt))
    calls = lambda k: -(-k // every)  # noqa: E731 - calls at k = 0, every, 2 every, ... below k
    for _ in range(10):  # chunks of 7 steps: the one that fails starts after the first calls
        if session.engine.step(7) < 7:
            break
    assert session.error is not None
    k_paused = round(session.engine.snapshot().t / dt)
    assert round(0.05 / dt) - 7 < k_paused <= round(0.05 / dt)
    assert session.runner.memory["controller"]["n"] == calls(k_paused)
    _write(path, HOVER)
    assert session.reload()
    session.engine.step(100)
    k_end = round(session.engine.snapshot().t / dt)
    assert k_end == k_paused + 100 and session.runner.memory["controller"]["n"] == calls(k_end)


def test_an_exception_names_the_line_it_was_raised_at(tmp_path, cf):
    text = HOVER.replace('    memory["n"]', '    x = 1 / 0\n    memory["n"]')
    session = _session("controller", _write(tmp_path / "c.py", text), cf)
    assert session.engine.step(5) == 0
    assert session.error.line == _line(text, "1 / 0") and "ZeroDivisionError" in str(session.error)
    assert [e.kind for e in session.engine.events][-1] == "paused" and session.engine.error is None


def test_an_endless_loop_in_flight_is_stopped_by_the_watchdog_and_reported(tmp_path, cf):
    text = HOVER.replace('    memory["n"]', '    while t > 0.02:\n        t = t + 0.0\n    memory["n"]')
    path = _write(tmp_path / "c.py", text)
    lines = (_line(text, "while t"), _line(text, "t = t + 0.0"))
    session = _session("controller", path, cf)
    other = Engine(cf)  # another engine in the same process carries on meanwhile
    with session:
        session.engine.start()
        other.start()
        assert wait_until(lambda: session.error is not None)
        assert "stopped by the watchdog at line" in str(session.error) and session.error.line in lines
        assert wait_until(lambda: session.engine.status == "paused")
        assert session.engine.alive
        t_other = other.snapshot().t
        assert wait_until(lambda: other.snapshot().t > t_other + 0.2)
        other.stop()


def test_a_call_slower_than_its_loop_period_pauses_with_the_times(tmp_path, cf):
    slow = HOVER.replace('    memory["n"]', '    s = 0.0\n    for i in range(200000):\n        s += i\n    memory["n"]')
    session = _session("controller", _write(tmp_path / "c.py", slow), cf)
    session.engine.step(200)
    assert "longer than its loop period of 2 ms (500 Hz)" in str(session.error)
    assert [e.kind for e in session.engine.events][-1] == "paused" and session.engine.error is None


def test_the_watcher_reloads_a_saved_file_and_reports_a_broken_one(tmp_path, cf):
    path = _write(tmp_path / "c.py", HOVER)
    session = _session("controller", path, cf, poll_s=0.02)
    with session:
        session.start()
        _write(path, HOVER + "\nBROKEN = (\n")
        assert wait_until(lambda: session.error is not None)
        assert "syntax error" in str(session.error) and session.error.line is not None
        assert wait_until(lambda: session.engine.status == "paused")
        _write(path, HOVER.replace("(20.0, 0.0, 100.0", "(25.0, 0.0, 100.0"))
        assert wait_until(lambda: session.error is None and session.version == 2)
        assert wait_until(lambda: session.engine.status == "running")


# ----------------------------------------------------------------------------- flying equations of motion
def test_a_correct_eom_flies_as_the_reference_plant_with_a_zero_residual(tmp_path, cf):
    session = _session("eom", _write(tmp_path / "eom.py", EOM_SOLUTION), cf)
    builtin = Engine(cf, record_hz=1000.0)
    n = 3000
    assert session.engine.step(n) == n and builtin.step(n) == n
    mine, ref = session.engine.history(), builtin.history()
    np.testing.assert_allclose(mine["state"][:, :6], ref["state"][:, :6], rtol=0, atol=1e-7)
    np.testing.assert_allclose(mine["commands"], ref["commands"], rtol=0, atol=1e-6)
    t, r = session.residuals()
    assert len(t) == n and np.max(np.abs(r)) < 1e-9


def test_a_wrong_term_shows_in_the_residual_where_the_manoeuvre_excites_it(tmp_path, cf):
    """The yaw torque's sign flipped (c_i -> -c_i): the residual of omega_z_dot is -2 J_zz^-1 sum c_i f_i
    (psi_ddot = T^-1 omega_dot: near level the same in yaw_ddot), zero at hover with equal thrusts,
    non-zero once the x step's manoeuvre asks for torques; translation is untouched."""
    wrong = EOM_SOLUTION.replace("np.sum(thrusts * c)])", "-np.sum(thrusts * c)])")
    session = _session("eom", _write(tmp_path / "eom.py", wrong), cf)
    session.engine.step(1000)
    _t, r = session.residuals()
    hist = session.engine.history()
    assert cf.vehicle.motor_time_constant == 0.0  # the thrust produced over a step is the clipped command
    v = cf.vehicle
    produced = np.clip(hist["commands"], v.thrust_min, v.thrust_max) * v.efficiency
    d_omega_z = -2.0 * (produced @ v.torque_ratios) / v.inertia[2, 2]
    roll, pitch = hist["state"][:, 6], hist["state"][:, 7]
    expected = np.cos(roll) / np.cos(pitch) * d_omega_z  # the yaw row of T^-1 (eq. 2.13) on [0, 0, d]
    assert np.max(np.abs(expected)) > 1.0  # the manoeuvre excites it
    np.testing.assert_allclose(r[:, 11], expected, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(r[:, :9], 0.0, atol=1e-9)


# ----------------------------------------------------------------------------- Numba
def test_a_numba_compatible_controller_flies_compiled_and_the_same_as_in_python(tmp_path, cf):
    path = _write(tmp_path / "c.py", HOVER)
    python = _session("controller", path, cf)
    compiled = _session("controller", path, cf, compile=True)
    assert wait_until(lambda: compiled.status().how == "compiled", timeout=120.0), compiled.status().how_text
    assert "compiled with Numba" in compiled.status().how_text
    for s in (python, compiled):
        s.set_gain("kp_z", 35.0)
        assert s.engine.step(600) == 600
    np.testing.assert_allclose(compiled.engine.history()["state"], python.engine.history()["state"], rtol=0,
                               atol=1e-12)  # fmt: skip
    assert compiled.runner.flown_how == "compiled" and python.runner.flown_how == "Python"
    assert compiled.runner.memory["controller"]["n"] == python.runner.memory["controller"]["n"] == 300.0


def test_an_eom_with_a_while_loop_flies_as_python_and_says_why(tmp_path, cf):
    text = EOM_SOLUTION + "\n\ndef unused(n):\n    while n > 0:\n        n -= 1\n    return n\n"
    session = _session("eom", _write(tmp_path / "eom.py", text), cf, compile=True)
    assert wait_until(lambda: "while loop" in session.status().how_text, timeout=60.0)
    assert session.status().how == "Python"
    assert session.engine.step(50) == 50


def test_a_students_controller_flies_the_students_own_equations_of_motion(tmp_path, cf):
    """Both files: the student's cascade on the student's eq. 2.15 flies as on the reference plant."""
    ctl = _write(tmp_path / "pid.py", filled_template())
    both = _session("controller", ctl, cf, eom=_write(tmp_path / "eom.py", EOM_SOLUTION))
    alone = _session("controller", ctl, cf)
    assert both.roles == ("controller", "eom")
    n = 1500
    assert both.engine.step(n) == n and alone.engine.step(n) == n
    np.testing.assert_allclose(both.engine.history()["state"][:, :6], alone.engine.history()["state"][:, :6],
                               rtol=0, atol=1e-7)  # fmt: skip
    _t, r = both.residuals()
    assert len(r) == n and np.max(np.abs(r)) < 1e-9
    with pytest.raises(ExerciseError, match="goes with a controller file"):
        ExerciseSession("eom", ctl, cf, eom=ctl)


def test_a_session_borrows_a_running_engine_and_gives_it_back(tmp_path, cf):
    """The dashboard's engine flies the student's file from the initial state (engine=), and its
    own loop again after stop(); the engine runs on throughout."""
    from nrotor_core.runner import LoopRunner

    path = _write(tmp_path / "c.py", HOVER)
    engine = Engine(cf)
    with engine:
        engine.start()
        assert wait_until(lambda: engine.snapshot().t > 0.3)
        session = ExerciseSession("controller", path, engine=engine, compile=False)
        session.start()
        assert session.runner is not None and engine._sim.runner is session.runner
        assert engine.snapshot().t < 0.3  # restarted
        assert wait_until(lambda: session.runner.memory.get("controller", {}).get("n", 0.0) > 50.0)
        kinds = [e.kind for e in engine.events]
        assert "code" in kinds and engine.status == "running"
        session.stop()
        assert type(engine._sim.runner) is LoopRunner and engine.alive
        t0 = engine.snapshot().t
        assert wait_until(lambda: engine.snapshot().t > t0 + 0.2) and engine.status == "running"
    with pytest.raises(ExerciseError, match="engine options"):
        ExerciseSession("controller", path, engine=engine, record_hz=100.0)
