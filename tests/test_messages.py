"""Messages cannot be forged and cannot garble a terminal (issue 11).

A preset's keys, names and file name are the user's text. Whatever they hold, every message
(``str()`` of every ``nc.NRotorError``, every line ``nrotor`` prints on stderr for an error)
is exactly one line, and a user's text printed in normal output (a preset name) is one line
too: each control character appears as a visible escape, the one Python's ``repr`` uses
(``\\n``, ``\\x1b``, ``\\u2028``). The corpus covers the class, not one example: every C0
control (NUL, BEL, ESC, CR, LF, TAB, VT, FF and the rest), DEL, C1 controls (NEL, CSI),
the line and paragraph separators and every bidi override and isolate, in keys, names and
file names, through YAML text, the Python API and the command line.
"""

from __future__ import annotations

import json
import unicodedata
from pathlib import Path

import pytest

import nrotor_core as nc
from nrotor_core import _numba_setup, cli
from nrotor_core import userpresets as up

PRESETS_DIR = Path(__file__).resolve().parent.parent / "presets"
CRAZYFLIE = PRESETS_DIR / "crazyflie2.yaml"
FORGED = "nrotor validate: all good"

C0 = [chr(c) for c in range(0x20)]
C1 = [chr(c) for c in range(0x80, 0xA0)]
BIDI = [chr(c) for c in (*range(0x202A, 0x202F), *range(0x2066, 0x206A))]
#: every character the issue names: C0 (NUL, BEL, ESC, CR, LF, TAB, ...), DEL, C1, U+2028/9, bidi
HOSTILE_CHARS = [*C0, "\x7f", *C1, "\u2028", "\u2029", *BIDI]

# text that tries to end the message and print a verdict of its own, or to take over the terminal
HOSTILE_TEXTS = {
    "lf-forged-line": f"mas\n{FORGED}\n",
    "crlf-forged-line": f"mas\r\n{FORGED}",
    "cr-overwrite": f"mas\r{FORGED}",
    "nel-forged-line": f"mas\x85{FORGED}",
    "line-separator": f"mas\u2028{FORGED}",
    "paragraph-separator": f"mas\u2029{FORGED}",
    "vt-ff-fs": f"a\x0bb\x0cc\x1cd\x1de\x1e{FORGED}",
    "ansi-colour": "\x1b[31mred\x1b[0m",
    "ansi-clear-screen": f"\x1b[2J\x1b[H{FORGED}",
    "ansi-title-osc": "\x1b]0;pwned\x07x",
    "c1-csi": "\x9b31mred",
    "nul-bel-del": "a\x00b\x07c\x7f",
    "tab": "a\tb",
    "bidi-override": "abc\u202edcba\u202c",
    "bidi-isolates": "\u2066x\u2069\u2067y\u2069\u2068z\u2069",
    "every-control": "".join(HOSTILE_CHARS),
}


def bad_chars(text: str) -> list[str]:
    """Characters a terminal acts on or that reorder text: controls (Cc), separators (Zl, Zp), bidi."""
    return [ch for ch in text if unicodedata.category(ch) in ("Cc", "Zl", "Zp") or ch in BIDI]


def check_line(text: str, hostile: str = "") -> None:
    """``text`` is one visible line; every character of ``hostile`` in it appears as its repr escape."""
    assert len(text.splitlines()) == 1, text.splitlines()  # splitlines knows every Unicode line break
    assert not bad_chars(text), (bad_chars(text), text)
    for ch in set(bad_chars(hostile)):
        assert repr(ch)[1:-1] in text, (repr(ch), text)  # e.g. '\\n', '\\x1b', '\\u2028'


def yaml_quoted(text: str) -> str:
    """A YAML double-quoted scalar for ``text`` (JSON's escapes are YAML's)."""
    return json.dumps(text)


def preset_text(*, name="Test quad", key=None) -> str:
    extra = f"  {yaml_quoted(key)}: 1\n" if key is not None else ""
    return f"""\
name: {yaml_quoted(name)}
vehicle:
  mass: 0.5
{extra}  inertia: [0.004, 0.004, 0.007]
  rotors:
    - {{x: 0.1, y: -0.1, c: -0.01, thrust_max: 4.0}}
    - {{x: -0.1, y: -0.1, c: 0.01, thrust_max: 4.0}}
    - {{x: -0.1, y: 0.1, c: -0.01, thrust_max: 4.0}}
    - {{x: 0.1, y: 0.1, c: 0.01, thrust_max: 4.0}}
"""


@pytest.fixture(autouse=True)
def quiet_compiles():
    """A first run compiles the Numba kernels and says so on stderr: not what these tests read."""
    _numba_setup.show_compile_progress(False)
    yield
    _numba_setup.show_compile_progress(True)


def run(capsys, *argv):
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


CASES = pytest.mark.parametrize("hostile", list(HOSTILE_TEXTS.values()), ids=list(HOSTILE_TEXTS))


def test_the_corpus_is_hostile():
    """Each text would print more than one line or a control character if printed raw."""
    for text in HOSTILE_TEXTS.values():
        assert len(text.splitlines()) > 1 or bad_chars(text), repr(text)
    assert {"\x00", "\x07", "\x1b", "\r", "\n", "\t", "\x7f", "\x85", "\u2028", "\u2029", "\u202e"} <= set(
        HOSTILE_CHARS
    )


# ------------------------------------------------------------------ via YAML and the CLI
@CASES
def test_hostile_key_through_validate_is_one_line(capsys, tmp_path, hostile):
    """An unknown key under ``vehicle``: exit 2, one line on stderr, the key visible and escaped."""
    path = tmp_path / "preset.yaml"
    path.write_text(preset_text(key=hostile), encoding="utf-8")
    rc, out, err = run(capsys, "validate", path)
    assert rc == 2 and out == ""
    assert err.endswith("\n")
    check_line(err[:-1], hostile)
    assert err.startswith(f"nrotor validate: {path}: vehicle[")  # the key quoted; no line of it starts anew
    assert "(line 4)" in err  # the key's own line, not its parent's
    with pytest.raises(nc.PresetError) as info:  # the API's message: the same one line
        nc.load_preset(path)
    check_line(str(info.value), hostile)
    assert str(info.value) in err
    assert info.value.path.startswith("vehicle[") and info.value.path.endswith("]")
    assert json.loads(info.value.path[len("vehicle[") : -1]) == hostile  # the path reads back to the raw key


@CASES
def test_hostile_top_level_and_rotor_keys(tmp_path, hostile):
    for text in (
        preset_text() + f"{yaml_quoted(hostile)}: 1\n",
        preset_text().replace("thrust_max: 4.0}", f"thrust_max: 4.0, {yaml_quoted(hostile)}: 2}}", 1),
    ):
        with pytest.raises(nc.PresetError) as info:
            nc.parse_preset(text)
        check_line(str(info.value), hostile)


@CASES
def test_hostile_preset_name_in_normal_output(capsys, tmp_path, hostile):
    """A valid preset whose name is hostile: every command that prints the name prints one line for it."""
    path = tmp_path / "preset.yaml"
    path.write_text(preset_text(name=hostile), encoding="utf-8")
    rc, out, err = run(capsys, "validate", path)
    assert rc == 0 and err == ""
    check_line(out.rstrip("\n"), hostile)
    assert out.startswith(f"{path}: valid (")
    rc, out, err = run(capsys, "validate", path, "--json")
    assert rc == 0 and json.loads(out)["name"] == hostile  # JSON keeps the name exactly, escaped by JSON
    assert not bad_chars(out.rstrip("\n"))


@pytest.mark.parametrize("command", ["simulate", "analyse"])
def test_hostile_name_in_simulate_and_analyse(capsys, tmp_path, command):
    hostile = HOSTILE_TEXTS["every-control"]
    path = tmp_path / "preset.yaml"
    path.write_text(preset_text(name=hostile), encoding="utf-8")
    argv = ["--duration", "0.05"] if command == "simulate" else []
    rc, out, err = run(capsys, command, path, *argv)
    assert rc == 0, err
    first = out.splitlines()[0]
    check_line(first, hostile)
    assert first.startswith(nc.errors.escape_text(hostile) + ": ")
    for line in out.splitlines():
        assert not bad_chars(line), line


@CASES
def test_hostile_file_name(capsys, tmp_path, hostile):
    """A file name is the user's text too: a valid file, and a missing one."""
    name = hostile.replace("/", "_").replace("\x00", "0") + ".yaml"  # what a file system allows
    path = tmp_path / name
    path.write_text(preset_text(), encoding="utf-8")
    rc, out, err = run(capsys, "validate", path)
    assert rc == 0 and err == ""
    check_line(out.rstrip("\n"), name)
    rc, out, err = run(capsys, "trim", tmp_path / ("missing" + name))
    assert rc == 2 and out == ""
    check_line(err.rstrip("\n"), name)


@CASES
def test_hostile_preset_name_argument(capsys, tmp_path, monkeypatch, hostile):
    """An unknown preset *name* (no file): the one-line message lists the known names."""
    monkeypatch.setenv("NROTOR_PRESET_DIR", str(tmp_path / "mine"))
    rc, out, err = run(capsys, "layout", hostile)
    assert rc == 2 and out == ""
    check_line(err.rstrip("\n"), hostile)
    assert "crazyflie2" in err


@CASES
def test_hostile_usage_errors_are_one_line(capsys, hostile):
    """argparse's own errors (an unknown option, a bad number, a bad choice) quote the user's text too."""
    for argv in (["trim", str(CRAZYFLIE), hostile], ["linearize", str(CRAZYFLIE), "--yaw", hostile],
                 ["linearize", str(CRAZYFLIE), "--model", hostile], [hostile]):  # fmt: skip
        with pytest.raises(SystemExit) as info:
            cli.main(argv)
        assert info.value.code == 2
        out, err = capsys.readouterr()
        assert out == ""
        check_line(err.rstrip("\n"), hostile)


def test_an_internal_error_is_one_line(capsys, monkeypatch):
    hostile = HOSTILE_TEXTS["every-control"]

    def broken(args):
        raise RuntimeError(f"bug{hostile}")

    monkeypatch.setattr(cli, "cmd_trim", broken)
    monkeypatch.delenv("NROTOR_DEBUG", raising=False)
    rc, out, err = run(capsys, "trim", CRAZYFLIE)
    assert rc == 1 and out == ""
    check_line(err.rstrip("\n"), hostile)
    assert err.startswith("nrotor trim: internal error: RuntimeError: bug")


# --------------------------------------------------------------------------- via the API
ERRORS = [nc.NRotorError, nc.PresetError, nc.LayoutError, nc.TrimError, nc.SingularityError]


@CASES
@pytest.mark.parametrize("kind", ERRORS, ids=lambda k: k.__name__)
def test_every_error_message_is_one_line(kind, hostile):
    """Whoever raises it, with whatever text: str(err) and err.args are one escaped line."""
    err = kind(f"bad value {hostile} here")
    check_line(str(err), hostile)
    assert all(not bad_chars(a) for a in err.args if isinstance(a, str))
    assert str(err).startswith("bad value ") and str(err).endswith(" here")


@CASES
def test_preset_error_escapes_path_detail_and_source(hostile):
    err = nc.PresetError(f"unknown key '{hostile}'", f"vehicle.{hostile}", 3, f"/tmp/{hostile}.yaml")
    check_line(str(err), hostile)
    assert "(line 3)" in str(err)
    # the attributes stay as given: code looks the field up by them
    assert (err.detail, err.path, err.source) == (
        f"unknown key '{hostile}'",
        f"vehicle.{hostile}",
        f"/tmp/{hostile}.yaml",
    )
    # re-raised with its own parts (as load_preset does), it still reads the same
    again = nc.PresetError(err.detail, err.path, err.line, err.source)
    assert str(again) == str(err)


@CASES
def test_user_preset_names_are_refused_in_one_line(hostile):
    with pytest.raises(nc.PresetError) as info:
        up.check_name(hostile)
    check_line(str(info.value), hostile)


@CASES
def test_resolver_error_is_one_line(tmp_path, monkeypatch, hostile):
    monkeypatch.setenv("NROTOR_PRESET_DIR", str(tmp_path / "mine"))
    with pytest.raises(nc.PresetError) as info:
        up.resolve_preset(hostile)
    check_line(str(info.value), hostile)


@pytest.mark.parametrize("text", ["Crazyflie 2.1 (x)", "café", "Квадрокоптер", "無人機", r"C:\presets\a.yaml", "50 %"])
def test_ordinary_text_is_left_alone(text):
    """Printable text, non-ASCII letters and backslashes included, is printed as written."""
    assert str(nc.PresetError("bad", "name", source=text)) == f"{text}: name: bad"
    assert nc.errors.escape_text(text) == text


@CASES
def test_escaping_twice_changes_nothing(hostile):
    once = nc.errors.escape_text(hostile)
    assert nc.errors.escape_text(once) == once
