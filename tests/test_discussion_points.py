"""Every discussion point of the course explorable in the lab (issue 14).

presets/README.md has a table: each of the 19 discussion points of sec. 2.6 and the separation
rule of sec. 4.3.2, with the commands, presets and dashboard tabs that explore it and what a
student sees there. This runs every command the table names and checks what the table says
against the script's equations and physics (ranks, force and moment balances, gimbal lock,
the Euler-angle replay, stability).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import re
import shlex
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core import cli

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "presets" / "README.md").read_text()
TITLE = "## The discussion points of chapter 2, and the separation rule: where to explore them"
#: the script's discussion points (sec. 2.6.1-2.6.5) and the separation rule of sec. 4.3.2
POINTS = ["2.6.1 a", "2.6.1 b", "2.6.2 a", "2.6.2 b", "2.6.2 c", "2.6.2 d", "2.6.3 a", "2.6.3 b", "2.6.3 c",
          "2.6.3 d", "2.6.3 e", "2.6.3 f", "2.6.4 a", "2.6.4 b", "2.6.4 c", "2.6.4 d", "2.6.5 a", "2.6.5 b",
          "2.6.5 c", "4.3.2"]  # fmt: skip
#: commands of the table that are meant to be refused (exit status 2), with what the refusal says
REFUSED = {
    "nrotor simulate presets/discussion/bi.yaml": "rank 2 of 4",
    "nrotor eom presets/crazyflie2.yaml --state 0 0 1 0 0 0 0 1.5707963267948966 0 0 0 0 --thrusts 0.07848 "
    "0.07848 0.07848 0.07848": "not invertible",
}


def _table() -> dict[str, list[str]]:
    start = README.index(TITLE)
    end = README.find("\n## ", start + 1)
    rows = {}
    for line in README[start : end if end >= 0 else None].splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 5 and re.fullmatch(r"\d\.\d\.\d( [a-f])?", cells[0]):
            assert cells[4] == "✓", f"row {cells[0]} of the table is not answered"
            rows[cells[0]] = cells[:4]
    return rows


ROWS = _table()
COMMANDS = sorted({c for row in ROWS.values() for c in re.findall(r"`(nrotor [^`]+)`", row[2])})


def run(command: str, cwd: Path, *extra) -> tuple[int, str, str]:
    """``nrotor ...`` in process, run in ``cwd`` with the presets/ paths of the table made absolute."""
    args = [str(ROOT / a) if a.startswith("presets/") else a for a in shlex.split(command)[1:]] + list(extra)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.chdir(cwd), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli.main(args)
    return rc, out.getvalue(), err.getvalue()


def run_json(command: str, cwd: Path) -> dict:
    rc, out, err = run(command, cwd, "--json")
    assert rc == 0, err
    return json.loads(out)


# ------------------------------------------------------------------ the table
def test_the_table_answers_every_discussion_point_and_the_separation_rule():
    assert list(ROWS) == POINTS
    for point, (_p, question, explore, sees) in ROWS.items():
        assert question and sees and len(sees) > 40, point
        assert "`nrotor " in explore, f"{point}: nothing to run"


def test_the_presets_and_dashboard_tabs_it_names_exist():
    text = " ".join(" ".join(row) for row in ROWS.values())
    for path in set(re.findall(r"presets/[\w/]+\.yaml", text)):
        assert (ROOT / path).is_file(), path
        nc.load_preset(ROOT / path, flyable=False)
    for tab in re.findall(r"Dashboard: (\w+)", text):
        assert (ROOT / "app" / "panels" / f"{tab.lower()}.py").is_file(), tab
    # the discussion presets are each in the table or in the section that lists them
    listed = README[README.index("## Discussion presets") :]
    for path in sorted((ROOT / "presets" / "discussion").glob("*.yaml")):
        assert f"discussion/{path.name}" in listed, path.name


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_of_the_table_runs(command, tmp_path):
    rc, out, err = run(command, tmp_path)
    if command in REFUSED:
        assert rc == 2 and REFUSED[command] in err and len(err.splitlines()) == 1, err
    else:
        assert rc == 0, err
        assert out.strip() and "Traceback" not in err


# ------------------------------------------------------ what the table says
def test_2_6_1_b_rank_grows_with_the_rotors_to_four(tmp_path):
    ranks = {name: run_json(f"nrotor layout presets/{name}.yaml", tmp_path)["rank"]
             for name in ("discussion/mono", "discussion/bi", "discussion/tri", "crazyflie2")}  # fmt: skip
    assert ranks == {"discussion/mono": 1, "discussion/bi": 2, "discussion/tri": 3, "crazyflie2": 4}
    for name in ("discussion/mono", "discussion/tri"):  # and these two cannot even hover
        assert "error" in run_json(f"nrotor layout presets/{name}.yaml", tmp_path)["trim"]


def test_2_6_2_a_a_cog_offset_moves_the_lever_arms(tmp_path):
    v = nc.load_preset(ROOT / "presets/discussion/crazyflie_cog_offset.yaml").vehicle
    M = np.array(run_json("nrotor layout presets/discussion/crazyflie_cog_offset.yaml", tmp_path)["M_layout"])
    np.testing.assert_allclose(M[2], [-(r.x - v.cog_offset[0]) for r in v.rotors], atol=1e-15)
    f = np.array(run_json("nrotor trim presets/discussion/crazyflie_cog_offset.yaml", tmp_path)["thrusts"])
    x = np.array([r.x for r in v.rotors]) - v.cog_offset[0]
    assert f.sum() == pytest.approx(v.weight, rel=1e-12) and abs(x @ f) < 1e-12  # eq. 4.1: no pitch torque
    front, rear = f[x > 0], f[x < 0]
    assert front == pytest.approx(rear[::-1] * (-x[x < 0][::-1]) / x[x > 0], rel=1e-9) and front.min() > rear.max()


def test_2_6_2_c_and_4_3_2_slow_motors_break_the_separation(tmp_path):
    slow = run_json("nrotor analyse presets/discussion/crazyflie_slow_motors.yaml", tmp_path)
    assert not slow["stable"] and slow["separation_warning"] and slow["separation"]["inner_from"] == "motors"
    tau = nc.load_preset(ROOT / "presets/discussion/crazyflie_slow_motors.yaml").vehicle.motor_time_constant
    assert slow["separation"]["inner"] == pytest.approx(1.0 / tau, rel=1e-12)  # the motors' pole 1/tau
    assert run_json("nrotor simulate presets/discussion/crazyflie_slow_motors.yaml", tmp_path)["crashed"]
    good = run_json("nrotor analyse presets/crazyflie2.yaml", tmp_path)
    assert good["stable"] and good["separation_ratio"] >= 5.0 and not good["separation_warning"]


def test_2_6_3_b_c_order_matters_and_pitch_90_locks(tmp_path):
    b = run_json("nrotor rotation --roll 30 --pitch 20 --yaw 40 --deg", tmp_path)
    assert np.abs(np.array(b["difference"])).max() > 0.1
    c = run_json("nrotor rotation --roll 10 --pitch 90 --yaw 30 --deg", tmp_path)
    assert c["gimbal_lock"]["locked"] and c["T_inv"] is None


def test_2_6_3_d_the_flip_s_euler_angles_jump_while_the_attitude_does_not(tmp_path):
    rc, _out, err = run("nrotor simulate presets/demo_crazyflie_flip_gimbal_lock.yaml --out flip.csv", tmp_path)
    assert rc == 0, err
    with open(tmp_path / "flip.csv") as fh:
        rows = list(csv.DictReader(fh))
    psi = np.array([[float(r["roll"]), float(r["pitch"]), float(r["yaw"])] for r in rows])
    jump = np.abs((np.diff(psi, axis=0) + math.pi) % (2 * math.pi) - math.pi)
    j = int(np.argmax(jump[:, 0]))
    assert jump[j, 0] == pytest.approx(math.pi, abs=0.1) and jump[j, 2] == pytest.approx(math.pi, abs=0.1)
    R = np.array([nc.rotation_matrix(a) for a in psi[j : j + 2]])
    assert np.abs(R[1] - R[0]).max() < 0.1  # the same attitude, one millisecond on
    # ... and the body rates of eq. 2.8 (the CSV's omega columns) change smoothly through it
    omega = np.array([[float(r["omega_x"]), float(r["omega_y"]), float(r["omega_z"])] for r in rows])
    steps = np.abs(np.diff(omega, axis=0)).max(axis=1)
    assert steps[j] < 0.05 * np.abs(omega[j]).max() + 1e-3 and steps[j] <= 2.0 * np.median(steps[j - 5 : j + 5]) + 1e-3


def test_2_6_3_e_a_pirouette_wraps_the_yaw_and_locks_nothing(tmp_path):
    rc, _out, err = run("nrotor simulate presets/discussion/crazyflie_pirouette.yaml --out p.csv", tmp_path)
    assert rc == 0, err
    with open(tmp_path / "p.csv") as fh:
        rows = list(csv.DictReader(fh))
    yaw = np.array([float(r["yaw"]) for r in rows])
    pitch = np.array([float(r["pitch"]) for r in rows])
    assert np.sum(np.diff(yaw) < -math.pi) >= 2  # a wrap from +180 to -180 deg per turn
    assert np.abs(pitch).max() < 1e-6 and np.cos(pitch).min() > 0.999  # det T = cos(pitch): far from 0


def test_2_6_3_f_the_euler_angle_equations_fail_at_the_lock_only_with_roll_or_yaw_rate(tmp_path):
    yaw = run_json("nrotor simulate presets/discussion/crazyflie_flip_with_yaw.yaml --euler-replay", tmp_path)
    rep = yaw["euler_replay"]
    assert not yaw["crashed"] and rep["parted_at"] is not None and abs(rep["flight_pitch_at_parting_deg"]) > 80.0
    assert rep["max_euler_rate"] > 1e3
    pure = run_json("nrotor simulate presets/demo_crazyflie_flip_gimbal_lock.yaml --euler-replay --duration 9",
                    tmp_path)  # fmt: skip
    assert pure["euler_replay"]["parted_at"] is None  # the first flip: pure pitch, no roll or yaw rate at the lock
    both = run_json("nrotor simulate presets/demo_crazyflie_flip_gimbal_lock.yaml --euler-replay", tmp_path)
    assert not both["crashed"] and 10.0 < both["euler_replay"]["parted_at"] < 10.1  # the second, with a little yaw
    assert "overflow" in both["euler_replay"]["reason"] and both["euler_replay"]["stopped_at"] < 10.1


def test_2_6_4_c_the_euler_rates_accelerate_without_torque(tmp_path):
    command = next(c for c in COMMANDS if c.startswith("nrotor eom") and "0.5 0 0 1 1" in c)
    d = np.array(run_json(command, tmp_path)["state_dot"])
    args = shlex.split(command)
    np.array([float(a) for a in args[args.index("--state") + 1 : args.index("--state") + 13]])
    f = np.array([float(a) for a in args[args.index("--thrusts") + 1 :]])
    v = nc.load_preset(ROOT / "presets/crazyflie2.yaml").vehicle
    assert np.abs(nc.body_torques(v, f)).max() < 1e-15  # no torque
    assert np.abs(d[9:12]).max() > 0.1  # yet psi_ddot: -T^-1 dT/dt psi_dot (eq. 2.14) and omega x J omega


def test_2_6_4_d_tilted_rotors_give_six_actuators_and_a_tilted_hover(tmp_path):
    lay = run_json("nrotor layout presets/hexa_tilted.yaml", tmp_path)
    assert lay["tilted"] and lay["wrench_rank"] == 6 and lay["fully_actuated"]
    B = np.array(run_json("nrotor linearize presets/hexa_tilted.yaml", tmp_path)["B"])
    assert np.abs(B[3:5]).max() > 0.1  # the thrusts push sideways
    demo = run_json("nrotor simulate presets/demo_hexa_tilted_hover.yaml --duration 4.9", tmp_path)["final"]
    assert demo["attitude_deg"][0] == pytest.approx(10.0, abs=1e-3) and demo["speed"] < 1e-6


def test_2_6_5_b_c_not_always_reachable_not_unique_closed_form_for_the_quad(tmp_path):
    none = run_json("nrotor allocate presets/crazyflie2.yaml --wrench 0.3 0 0 0.01", tmp_path)
    assert none["exact"] and not none["feasible"]  # M_layout reaches it, the limits do not
    many = run_json("nrotor allocate presets/smiley_octo.yaml", tmp_path)
    assert many["feasible"] and many["null_dimension"] == 4
    bi = run_json("nrotor allocate presets/discussion/bi.yaml --wrench 4.905 0 0.1 0", tmp_path)
    assert not bi["exact"] and bi["rank"] == 2
    quad = run_json("nrotor allocate presets/crazyflie2.yaml", tmp_path)
    assert quad["symmetric_quad"]
    np.testing.assert_allclose(quad["closed_form"], quad["max_margin"], rtol=1e-12)  # rank 4, N = 4: unique


def test_2_6_4_b_t_is_singular_at_pitch_90(tmp_path):
    r = run_json("nrotor rotation --pitch 90 --deg", tmp_path)
    assert abs(r["det_T"]) < 1e-12 and r["T_inv"] is None


def test_2_6_2_b_the_smiley_table_read_literally_stacks_rotors_3_to_8(tmp_path):
    """Rotors 3-8 at one point: their M_layout columns share tau_x = y and tau_y = -x (eq. 2.17),
    the trim exists (eq. 4.1), and moved to the mouth (d = -0.25 m) no thrusts balance roll:
    the eyes give at most 2 x 1 N x 0.15 m = 0.3 N m against the stack's >= 6.8 N x 0.25 m."""
    p = nc.load_preset(ROOT / "presets" / "discussion" / "smiley_octo_literal.yaml")
    v = p.vehicle
    M = nc.layout_matrix(v)
    assert np.allclose(M[1:3, 2:], M[1:3, 2:3]) and np.linalg.matrix_rank(M) == 4
    t = nc.trim(v)
    np.testing.assert_allclose(M @ t.thrusts, [v.weight, 0.0, 0.0, 0.0], atol=1e-9)
    assert np.all(t.thrusts <= [r.thrust_max for r in v.rotors]) and t.margin > 0
    eyes = 2 * 1.0 * 0.15
    stack = (v.weight - 2 * 1.0) * 0.25
    assert stack > eyes  # so at the mouth the torques cannot balance
    tree = p.to_dict()
    for r in tree["vehicle"]["rotors"][2:]:
        r["y"] = -0.25
    with pytest.raises(nc.TrimError):
        nc.trim(nc.vehicle_from_dict(tree["vehicle"]))
    rc, out, err = run("nrotor layout presets/discussion/smiley_octo_literal.yaml", tmp_path)
    assert rc == 0, err
    assert "arc" not in out  # one point, no mouth
