"""The README's "Sweeps" section is true as written (issue 15): its Python block runs and prints
what its comments say, and each of its ``nrotor sweep`` lines is a valid command whose fields
and values the sweep accepts (checked before any flight, so nothing is flown here; the fast
line of the "Command line" section is flown by tests/test_readme.py)."""

from __future__ import annotations

import csv
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

import nrotor_core as nc
from nrotor_core import cli, sweep_cli
from nrotor_core.sweeps import plan_sweep
from nrotor_core.userpresets import resolve_preset

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def _section(title: str) -> str:
    start = README.index(f"## {title}\n")
    end = README.find("\n## ", start + 1)
    return README[start : end if end >= 0 else None]


SWEEPS = _section("Sweeps")
COMMANDS = [m.group(1).strip() for m in re.finditer(r"^    (nrotor sweep .*)$", SWEEPS, re.M)]


def test_the_section_shows_the_command_local_and_dask_runs_and_the_python_api():
    assert COMMANDS and all(c.startswith("nrotor sweep ") for c in COMMANDS)
    assert any("--dask local:" in c for c in COMMANDS) and any(re.search(r"--dask tcp://", c) for c in COMMANDS)
    assert "nc.sweep(" in SWEEPS and "Robustness" in SWEEPS


@pytest.mark.parametrize("command", COMMANDS)
def test_each_sweep_line_is_a_valid_command_with_fields_and_values_the_sweep_accepts(command):
    args = cli.build_parser().parse_args(shlex.split(command)[1:])
    assert args.func is sweep_cli.cmd_sweep
    vary = {}
    for spec in args.vary:
        key, _, values = spec.partition("=")
        vary[key] = sweep_cli.parse_values(values, key)
    preset = nc.load_preset(resolve_preset(args.preset))
    plan = plan_sweep(preset, vary, test=args.test, sample=args.sample, seed=args.seed, duration=args.duration)
    assert plan.n_flights >= 1


def test_the_python_block_runs_and_prints_what_its_comments_say(tmp_path):
    (block,) = re.findall(r"```python\n(.*?)```", SWEEPS, re.S)
    (tmp_path / "presets").symlink_to(ROOT / "presets")
    script = tmp_path / "sweep_api.py"
    script.write_text(block)
    env = dict(os.environ, PYTHONPATH=str(ROOT))  # this checkout's nrotor_core, installed or not
    out = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600,
                         env=env)  # fmt: skip
    assert out.returncode == 0, out.stderr
    first = out.stdout.splitlines()[0]
    # "6 flights: each kp with each kd": six rows, the two parameters named
    assert (
        first.startswith("6 ") and "controller.pid.position.x.kp" in first and "controller.pid.position.x.kd" in first
    )
    rows = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert len(rows) == 6
    # the last key varies fastest
    assert [float(r["controller.pid.position.x.kd"]) for r in rows] == [2.0, 5.0] * 3
    assert [float(r["controller.pid.position.x.kp"]) for r in rows] == [5.0, 5.0, 10.0, 10.0, 20.0, 20.0]
