"""The real dashboard server for tests (no browser needed): viser on a free loopback port, a
started Engine and the Dashboard; and :func:`wait_until`. Used in-process by tests/test_app.py
and tests/test_dashboard_upload.py, and under a browser through tests/browser.py."""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

import pytest

PRESETS = Path(__file__).resolve().parent.parent / "presets"
TIMEOUT = 20.0  # s, generous: CI shares two cores


def wait_until(predicate, timeout=TIMEOUT, every=0.01):
    """Poll ``predicate`` until it holds or ``timeout`` [s] passes; its last value."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(every)
    return predicate()


@contextlib.contextmanager
def serving(preset, preset_dir, history_seconds=30.0):
    """The Dashboard flying ``preset``; user presets go to ``preset_dir`` (``NROTOR_PRESET_DIR``)."""
    from app.server import Dashboard, make_server, stop_server
    from nrotor_core.engine import Engine

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("NROTOR_PRESET_DIR", str(preset_dir))
        engine = Engine(preset, history_seconds=history_seconds)
        engine.start()
        server = make_server("127.0.0.1", 0)
        dash = Dashboard(server, engine, PRESETS)
        dash.start()
        try:
            yield dash
        finally:
            dash.stop()
            engine.stop()
            stop_server(server)
