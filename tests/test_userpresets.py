"""The user's presets (nrotor_core.userpresets): names, listing, atomic saving."""

from __future__ import annotations

from pathlib import Path

import pytest

import nrotor_core as nc
from nrotor_core import userpresets as up

PRESETS = Path(__file__).resolve().parent.parent / "presets"


@pytest.fixture
def user_dir(tmp_path, monkeypatch):
    folder = tmp_path / "mine"
    monkeypatch.setenv("NROTOR_PRESET_DIR", str(folder))
    return folder


@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


def test_user_preset_dir_default_and_override(monkeypatch, tmp_path):
    monkeypatch.delenv("NROTOR_PRESET_DIR", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.delenv("XDG_CONFIG_HOME", raising=False)
    assert up.user_preset_dir() == tmp_path / ".config" / "nrotor-lab" / "presets"
    monkeypatch.setenv("NROTOR_PRESET_DIR", str(tmp_path / "x"))
    assert up.user_preset_dir() == tmp_path / "x"


@pytest.mark.parametrize("name", ["a", "my tune", "cf_2.1-fast", "A" * 64])
def test_valid_names(name):
    assert up.check_name(name) == name


@pytest.mark.parametrize(
    ("name", "why"),
    [("", "1-64"), ("a/b", "path separator"), ("a\\b", "path separator"), ("..", "'..'"), ("a..b", "'..'"),
     ("x" * 65, "65 characters"), ("bad*name", "'*'"), ("é", "'é'"), (".hidden", "dot"), ("trailing ", "space"),
     (" lead", "space"), ("end.", "dot"), (3, "text")],
)  # fmt: skip
def test_invalid_names_say_why(name, why):
    with pytest.raises(nc.PresetError, match=why):
        up.check_name(name)


def test_save_list_and_load_round_trip(user_dir, cf):
    path = up.save_user_preset(cf.replace(name="fast"), "fast", shipped_dir=PRESETS)
    assert path == user_dir / "fast.yaml"
    assert nc.load_preset(path) == cf.replace(name="fast")
    entries = up.list_presets(PRESETS)
    shipped = [e for e in entries if not e.user]
    assert [e.name for e in shipped] == sorted(p.stem for p in PRESETS.glob("*.yaml"))
    assert entries[-1] == up.PresetEntry("fast", path, True)
    assert entries[-1].label == "fast (saved)"
    assert not [p for p in user_dir.iterdir() if p.name.startswith(".tmp-")]  # no temp file left


def test_existing_name_needs_overwrite(user_dir, cf):
    up.save_user_preset(cf, "mine", shipped_dir=PRESETS)
    with pytest.raises(nc.PresetError, match="already exists"):
        up.save_user_preset(cf, "mine", shipped_dir=PRESETS)
    with pytest.raises(nc.PresetError, match="already exists"):
        up.save_user_preset(cf, "MINE", shipped_dir=PRESETS)  # one name, whatever the case
    heavier = cf.replace(vehicle=cf.vehicle.replace(mass=0.04))
    up.save_user_preset(heavier, "mine", overwrite=True, shipped_dir=PRESETS)
    assert nc.load_preset(user_dir / "mine.yaml").vehicle.mass == 0.04


def test_never_over_a_shipped_preset(user_dir, cf):
    for name in ("crazyflie2", "Crazyflie2"):
        with pytest.raises(nc.PresetError, match="shipped preset"):
            up.save_user_preset(cf, name, overwrite=True, shipped_dir=PRESETS)
    assert not user_dir.exists() or not list(user_dir.iterdir())


def test_user_file_named_like_a_shipped_one_is_not_listed(user_dir, cf):
    user_dir.mkdir()
    (user_dir / "hexa_x.yaml").write_text(nc.dump_preset(cf))
    names = [(e.name, e.user) for e in up.list_presets(PRESETS)]
    assert ("hexa_x", True) not in names and ("hexa_x", False) in names


def test_unwritable_folder_is_a_preset_error(user_dir, cf, monkeypatch):
    """A folder the user may not write to (simulated: root may write anywhere) is a PresetError,
    and nothing is left behind."""
    user_dir.mkdir()

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(up.tempfile, "mkstemp", refuse)
    with pytest.raises(nc.PresetError, match="cannot save"):
        up.save_user_preset(cf, "x", shipped_dir=PRESETS)
    assert not list(user_dir.iterdir())


def test_folder_that_is_a_file_is_a_preset_error(tmp_path, monkeypatch, cf):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("NROTOR_PRESET_DIR", str(blocker / "presets"))
    with pytest.raises(nc.PresetError, match="cannot save"):
        up.save_user_preset(cf, "x", shipped_dir=PRESETS)


# ------------------------------------------------------------------ resolving what a user types
def test_resolve_a_file_path(user_dir, tmp_path, cf):
    """A file wins, wherever it is and whatever it is called (even like a shipped preset)."""
    path = tmp_path / "hexa_x"
    path.write_text(nc.dump_preset(cf))
    assert up.resolve_preset(path, PRESETS) == path
    assert up.resolve_preset(str(PRESETS / "octo_x.yaml"), PRESETS) == PRESETS / "octo_x.yaml"


@pytest.mark.parametrize("typed", ["hexa_x", "hexa_x.yaml", "HEXA_X", "Hexa_X.YAML"])
def test_resolve_a_shipped_name(user_dir, typed):
    assert up.resolve_preset(typed, PRESETS) == PRESETS / "hexa_x.yaml"


@pytest.mark.parametrize("typed", ["my tune", "my tune.yaml", "my tune (saved)", "MY TUNE"])
def test_resolve_a_saved_name(user_dir, cf, typed):
    path = up.save_user_preset(cf, "my tune", shipped_dir=PRESETS)
    assert up.resolve_preset(typed, PRESETS) == path
    assert nc.load_preset(up.resolve_preset(typed, PRESETS)) == cf


def test_a_shipped_name_is_found_before_a_user_file_of_that_name(user_dir, cf):
    """The list shows the shipped one (a user file named alike is hidden), so the name means that one."""
    user_dir.mkdir()
    (user_dir / "octo_x.yaml").write_text(nc.dump_preset(cf))
    assert up.resolve_preset("octo_x", PRESETS) == PRESETS / "octo_x.yaml"


def test_resolve_relative_to_the_working_folder(user_dir, tmp_path, monkeypatch, cf):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "local.yaml").write_text(nc.dump_preset(cf))
    assert up.resolve_preset("local.yaml", PRESETS) == Path("local.yaml")
    with pytest.raises(nc.PresetError, match="no such preset file"):
        up.resolve_preset("local", PRESETS)  # a name is a preset's name, not a file without its suffix


@pytest.mark.parametrize("typed", ["hexa", "presets/nothing.yaml", "~/nothing", "crazyflie2 (saved)"])
def test_unknown_name_lists_every_known_name(user_dir, cf, typed):
    up.save_user_preset(cf, "fast", shipped_dir=PRESETS)
    with pytest.raises(nc.PresetError) as info:
        up.resolve_preset(typed, PRESETS)
    msg = str(info.value)
    assert msg.startswith(f"{typed}: no such preset file, and no shipped or saved preset of that name (known: ")
    known = msg[msg.index("(known: ") + len("(known: ") : -1].split(", ")
    shipped = [p.stem for p in sorted(PRESETS.glob("*.yaml"), key=lambda p: p.stem.lower())]
    deeper = [
        f"discussion/{p.stem}" for p in sorted((PRESETS / "discussion").glob("*.yaml"), key=lambda p: p.stem.lower())
    ]
    assert known == shipped + ["fast (saved)"] + deeper


@pytest.mark.parametrize(
    "typed", ["discussion/bi", "discussion/bi.yaml", "presets/discussion/bi.yaml", "Discussion/BI", "bi", "BI.yaml"]
)
def test_a_discussion_preset_is_found_from_any_folder(user_dir, tmp_path, monkeypatch, typed):
    """The README's ``presets/discussion/bi.yaml`` works outside the repository too, and so do the
    folder-relative and the bare name: every command takes the same names."""
    monkeypatch.chdir(tmp_path)
    assert up.resolve_preset(typed, PRESETS) == PRESETS / "discussion" / "bi.yaml"


@pytest.mark.parametrize("typed", ["discussion/../hexa_x", "discussion/nothing", "other/bi", "../presets/hexa_x"])
def test_a_path_under_the_shipped_folder_is_matched_exactly(user_dir, tmp_path, monkeypatch, typed):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(nc.PresetError, match="no such preset file"):
        up.resolve_preset(typed, PRESETS)


def test_empty_name_is_refused(user_dir):
    with pytest.raises(nc.PresetError, match="a preset file or name is needed"):
        up.resolve_preset("", PRESETS)


def test_dashboard_resolves_with_the_same_resolver(user_dir, cf):
    """`nrotor-lab NAME` and `nrotor COMMAND NAME` find the same preset, and fail with the same message."""
    from app.main import resolve_preset

    saved = up.save_user_preset(cf, "mine", shipped_dir=up.SHIPPED_DIR)
    for typed in ("hexa_x", "hexa_x.yaml", "mine", str(saved)):
        assert resolve_preset(typed) == up.resolve_preset(typed)
    with pytest.raises(nc.PresetError) as dash:
        resolve_preset("nope")
    with pytest.raises(nc.PresetError) as core:
        up.resolve_preset("nope")
    assert str(dash.value) == str(core.value)
    assert "mine (saved)" in str(dash.value)
