"""The dashboard's session weight (app.cpu_share): raised where permitted, put back after."""

from __future__ import annotations

import pytest

from app import cpu_share


@pytest.fixture
def autogroup(tmp_path, monkeypatch):
    """A stand-in for /proc/self/autogroup: the kernel's format, and what a write sets."""
    path = tmp_path / "autogroup"
    path.write_text("/autogroup-25 nice 0\n")

    class File:
        refuse = False

        def read_text(self):
            return path.read_text()

        def write_text(self, text):
            if self.refuse:
                raise PermissionError(1, "Operation not permitted")
            path.write_text(f"/autogroup-25 nice {int(text)}\n")

    f = File()
    monkeypatch.setattr(cpu_share, "AUTOGROUP", f)
    return f


def nice(f) -> int:
    return int(f.read_text().split()[-1])


def test_raised_while_inside_and_put_back_after(autogroup):
    with cpu_share.session_weight() as raised:
        assert raised and nice(autogroup) == cpu_share.SESSION_NICE < 0
    assert nice(autogroup) == 0


def test_put_back_after_an_error_too(autogroup):
    with pytest.raises(RuntimeError), cpu_share.session_weight():
        raise RuntimeError("the server failed")
    assert nice(autogroup) == 0


def test_never_lowered(autogroup):
    """A session already weighted higher (a lower nice) keeps its weight."""
    autogroup.write_text("-10")
    with cpu_share.session_weight() as raised:
        assert not raised and nice(autogroup) == -10
    assert nice(autogroup) == -10


def test_a_refusal_changes_nothing_and_is_no_error(autogroup):
    autogroup.refuse = True
    with cpu_share.session_weight() as raised:
        assert not raised
    assert nice(autogroup) == 0


def test_a_value_someone_else_set_meanwhile_is_kept(autogroup):
    with cpu_share.session_weight():
        autogroup.write_text("3")  # e.g. the user, with renice or echo
    assert nice(autogroup) == 3


def test_no_autogroups_is_no_error(monkeypatch, tmp_path):
    monkeypatch.setattr(cpu_share, "AUTOGROUP", tmp_path / "missing")
    with cpu_share.session_weight() as raised:
        assert not raised


def test_nrotor_lab_serves_inside_the_raised_weight(autogroup, monkeypatch):
    """The `nrotor-lab` command (both modes go through app.main._main) runs with the weight raised."""
    from app import main

    seen = []
    monkeypatch.setattr(main, "_main", lambda argv=None: seen.append(nice(autogroup)) or 0)
    assert main.main([]) == 0
    assert seen == [cpu_share.SESSION_NICE] and nice(autogroup) == 0
