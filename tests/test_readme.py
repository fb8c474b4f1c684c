"""The README's code runs as written and does what its comments say (issue 11).

The Python API block is run as a script in a fresh folder (it writes run.csv there), and each
``nrotor`` command of the "Command line" section is run with and without ``--json``.
"""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def _section(title: str) -> str:
    start = README.index(f"## {title}")
    end = README.find("\n## ", start + 1)
    return README[start : end if end >= 0 else None]


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, re.S)


def _strict_json(text: str):
    def refuse(constant):
        raise ValueError(f"non-finite number {constant} in JSON output")

    return json.loads(text, parse_constant=refuse)


def test_the_python_api_block_runs_and_prints_what_its_comments_say(tmp_path):
    (block,) = _python_blocks(_section("Python API"))
    (tmp_path / "presets").symlink_to(ROOT / "presets")
    script = tmp_path / "api.py"
    script.write_text(block)
    out = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    text = out.stdout
    # one line per rotor, numbered from 1 as the course does
    assert re.findall(r"rotor (\d) failed", text) == ["1", "2", "3", "4"]
    # the mismatch run: "no crash; the integral action holds z = 1 m"
    crash, z = text.strip().splitlines()[-2].split()
    assert crash == "None" and abs(float(z) - 1.0) < 0.01
    assert (tmp_path / "run.csv").read_text().startswith("t,")
    # metrics()["x"] of the default preset: its repeating test is no single step, so the RMS error only
    metrics = next(line for line in text.splitlines() if "rms_error" in line)
    assert "'step': False" in metrics and "overshoot" not in metrics


def _commands() -> list[str]:
    return [m.group(1).split("#")[0].strip() for m in re.finditer(r"^    (nrotor .*)$", _section("Command line"), re.M)]


def test_the_command_line_section_lists_the_commands():
    names = {c.split()[1] for c in _commands()}
    assert {"validate", "layout", "trim", "linearize", "eom", "simulate", "analyse"} <= names


@pytest.mark.parametrize("command", _commands())
def test_each_readme_command_runs_and_its_json_is_strict(command, tmp_path):
    args = shlex.split(command)
    args = [str(ROOT / a) if a.startswith("presets/") else a for a in args]
    for extra in ([], ["--json"]):
        out = subprocess.run([sys.executable, "-m", "nrotor_core.cli", *args[1:], *extra], cwd=tmp_path,
                             capture_output=True, text=True, timeout=600)  # fmt: skip
        assert out.returncode == 0, (command, extra, out.stderr)
        assert "Traceback" not in out.stderr
        if extra:
            _strict_json(out.stdout)
        else:
            assert out.stdout.strip()


def test_every_picture_the_readme_shows_is_a_png_in_the_repository():
    pictures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", README)
    assert "static/tune-a-loop.png" in pictures  # the overlay of "Tune a loop"
    for rel in pictures:
        data = (ROOT / rel).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", rel
