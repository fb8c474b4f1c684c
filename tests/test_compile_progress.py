"""A first run compiles the Numba kernels for 20-40 s: the API says so on stderr (issue 11)."""

from __future__ import annotations

import io

import numba

from nrotor_core import _numba_setup


def _kernel(module: str):
    def add_one(x):
        return x + 1

    add_one.__module__ = module
    return numba.njit(cache=False)(add_one)


def test_a_kernel_compiled_on_a_cache_miss_is_announced_with_its_duration(monkeypatch):
    out = io.StringIO()
    monkeypatch.setattr(_numba_setup.PROGRESS, "stream", out)
    monkeypatch.setattr(_numba_setup.CompileProgress, "enabled", True)
    assert _kernel("nrotor_core.kernels.fake")(1) == 2
    lines = out.getvalue().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("nrotor_core: compiling the Numba kernel fake.add_one")
    assert str(_numba_setup.cache_dir()) in lines[0]
    assert lines[1].startswith("nrotor_core: compiled fake.add_one in ") and lines[1].endswith(" s")


def test_other_code_and_a_switched_off_progress_say_nothing(monkeypatch):
    out = io.StringIO()
    monkeypatch.setattr(_numba_setup.PROGRESS, "stream", out)
    monkeypatch.setattr(_numba_setup.CompileProgress, "enabled", True)
    assert _kernel("someone_else.module")(1) == 2
    _numba_setup.show_compile_progress(False)
    try:
        assert _kernel("nrotor_core.kernels.fake")(2) == 3
    finally:
        _numba_setup.show_compile_progress(True)
    assert out.getvalue() == ""


def test_the_dashboards_stage_lines_go_to_the_standard_output_in_force_when_they_run():
    """``nrotor-lab``'s "[1/2] ... s" lines follow a redirected ``sys.stdout`` (a benchmark, a
    session process), not the stream that was standard output when app.main was imported."""
    import contextlib

    from app.main import _Ticker

    out = io.StringIO()
    with contextlib.redirect_stdout(out), _Ticker("[1/2] a stage"):
        pass
    assert out.getvalue().startswith("  [1/2] a stage ... ") and out.getvalue().endswith(" s\n")
