"""``nrotor sweep`` (issue 15, :mod:`nrotor_core.sweep_cli`): value syntax, the table written, bad
input refused with one line before any flight, a progress bar on stderr, Ctrl-C keeping what
finished. Every run goes through ``nrotor``'s own entry point (:func:`nrotor_core.cli.main`), the
command the issue names, not the module's stand-alone ``main``."""

from __future__ import annotations

import csv
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from nrotor_core import cli, sweep_cli
from nrotor_core.sweeps import Uniform, chunks

pytestmark = pytest.mark.engine  # flights and a CLI subprocess stopped by Ctrl-C: the slower tier

ROOT = Path(__file__).resolve().parent.parent


def test_values_are_ranges_lists_or_continuous_ranges():
    grid = sweep_cli.parse_values("0.024:0.040:17")
    assert len(grid) == 17 and grid[0] == 0.024 and grid[-1] == 0.04 and grid[8] == pytest.approx(0.032)
    assert sweep_cli.parse_values("0:99:100") == list(range(100))  # whole numbers stay integers (seeds)
    assert sweep_cli.parse_values("1:2:3") == [1.0, 1.5, 2.0]
    assert sweep_cli.parse_values("5,10,20") == [5, 10, 20]
    assert sweep_cli.parse_values("none,1,3") == [None, 1, 3]
    assert sweep_cli.parse_values("pid,lqr") == ["pid", "lqr"]
    assert sweep_cli.parse_values("-1e-3,2.5") == [-0.001, 2.5]
    assert sweep_cli.parse_values("0.02:0.04") == Uniform(0.02, 0.04)


def test_nrotor_lists_the_sweep_command_and_its_help_names_the_value_forms(capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main(["--help"])
    assert stop.value.code == 0
    assert "sweep" in capsys.readouterr().out
    with pytest.raises(SystemExit) as stop:
        cli.main(["sweep", "--help"])
    out = capsys.readouterr().out
    assert stop.value.code == 0
    for words in ("--vary PATH=VALUES", "--test", "--out FILE", "--dask ADDRESS|local:N", "LOW:HIGH:N"):
        assert words in out, words


def run_cli(capsys, *argv):
    code = cli.main(["sweep", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_a_sweep_writes_its_table_and_says_what_it_flew(tmp_path, capsys):
    out = tmp_path / "sweep.parquet"
    code, stdout, stderr = run_cli(capsys, "crazyflie2", "--vary", "vehicle.mass=0.028:0.036:3", "--vary",
                                   "controller.pid.position.x.kp=5,20", "--test", "step-x", "--duration", "1.5",
                                   "--out", str(out))  # fmt: skip
    assert code == 0, stderr
    table = pq.read_table(out)
    assert table.num_rows == 6
    assert table.column_names[:3] == ["flight", "vehicle.mass", "controller.pid.position.x.kp"]
    assert table.column("controller.pid.position.x.kp").to_pylist() == [5, 20] * 3
    assert "6 of 6 flights of step-x" in stdout and "6 stable" in stdout and f"wrote {out}" in stdout
    assert "overshoot_percent" in stdout
    # the progress bar: flights done, flights per second, time left
    assert "6/6 flights" in stderr and "flights/s" in stderr and "left" in stderr


def test_json_output_is_strict_and_a_csv_is_written(tmp_path, capsys):
    out = tmp_path / "sweep.csv"
    code, stdout, _err = run_cli(capsys, "crazyflie2", "--vary", "fail_rotor=none,1", "--test", "hover",
                                 "--duration", "1", "--out", str(out), "--json", "--quiet")  # fmt: skip
    assert code == 0
    payload = json.loads(stdout)  # strict: a NaN would not parse back as a number
    assert payload["flights"] == 2 and payload["complete"] and payload["summary"]["stable"] == 1
    assert payload["parameters"] == ["fail_rotor"] and payload["runner"] in ("threads", "processes")
    rows = list(csv.DictReader(out.open()))
    assert [r["fail_rotor"] for r in rows] == ["", "1"] and rows[1][
        "trim_margin"
    ] == ""  # no value (no trim), not "nan"


@pytest.mark.parametrize(("argv", "words"), [
    (["--vary", "vehicle.mas=0.03"], ["vehicle.mas", "unknown key", "did you mean 'mass'"]),
    (["--vary", "vehicle.mass=0.03,-2"], ["vehicle.mass", "[0.0001, 1000] kg", "got -2"]),
    (["--vary", "vehicle.mass=0.02:0.04:0"], ["--vary vehicle.mass", "empty", "1 or more"]),
    (["--vary", "vehicle.mass="], ["--vary vehicle.mass", "no values"]),
    (["--vary", "vehicle.mass"], ["PATH=VALUES"]),
    (["--vary", "vehicle.mass=0.02:0.04"], ["random sample"]),
    (["--vary", "fail_rotor=5"], ["fail_rotor", "1 to 4"]),
    (["--vary", "estimation.seed=0:9999:10000", "--vary", "vehicle.mass=0.02:0.04:1001"],
     ["10,010,000 flights", "--yes"]),
    (["--vary", "vehicle.mass=0.03", "--out", "/nonexistent/folder/s.csv"], ["--out", "does not exist"]),
])  # fmt: skip
def test_bad_input_is_one_line_before_any_flight(tmp_path, capsys, monkeypatch, argv, words):
    flown = []
    monkeypatch.setattr(chunks, "fly", lambda *a, **k: flown.append(a))
    out = tmp_path / "s.csv"
    if "--out" not in argv:
        argv = [*argv, "--out", str(out)]
    code, stdout, stderr = run_cli(capsys, "crazyflie2", *argv)
    assert code == 2 and stdout == "" and flown == [] and not out.exists()
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("nrotor sweep: "), stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_ctrl_c_writes_the_flights_that_finished_and_says_so(tmp_path):
    out = tmp_path / "partial.csv"
    proc = subprocess.Popen([sys.executable, "-m", "nrotor_core.cli", "sweep", "crazyflie2", "--vary",
                             "vehicle.mass=0.028:0.036:400", "--test", "hover", "--duration", "2", "--chunk", "1",
                             "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    lines = []
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:  # the bar's lines (stderr is not a terminal: one per tenth)
        line = proc.stderr.readline()
        lines.append(line)
        if not line or "40/400" in line:
            break
    proc.send_signal(signal.SIGINT)
    stdout, rest = proc.communicate(timeout=120)
    stderr = "".join(lines) + rest
    assert proc.returncode == 130, stderr
    said = [ln for ln in stderr.splitlines() if "interrupted" in ln]
    assert said and "flights that finished" in said[0] and str(out) in said[0]
    rows = list(csv.DictReader(out.open()))
    assert 40 <= len(rows) < 400
    flights = [int(r["flight"]) for r in rows]
    assert flights == sorted(set(flights))
    assert all(r["stable"] == "True" and math.isfinite(float(r["worst_hover_error"])) for r in rows)
    assert f"{len(rows)} of 400 flights" in stdout
