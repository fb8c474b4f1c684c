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


def user_edit(handle, value, timeout=TIMEOUT):
    """``value`` as a browser edit, made as viser makes one: on its event loop, the value set and
    then the handle's callbacks run with an event that carries a client (a Python assignment
    alone is not an edit). On the loop, nothing the dashboard does from other threads can land
    between the two (``app.viser_threads.call_on_loop``)."""
    import asyncio

    from viser import GuiEvent

    async def edit():
        handle.value = value
        event = GuiEvent(client=object(), client_id=1, target=handle)
        for cb in list(handle._impl.update_cb):
            result = cb(event)
            if asyncio.iscoroutine(result):
                await result

    loop = getattr(handle._impl.gui_api, "_event_loop", None)
    if loop is None or not loop.is_running():
        asyncio.run(edit())
    else:
        asyncio.run_coroutine_threadsafe(edit(), loop).result(timeout)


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


class RawTab:
    """A browser tab without a browser (:func:`raw_tab`): viser's websocket protocol, frames counted."""

    def __init__(self, conn):
        import threading

        self.conn = conn
        self.frames = 0
        self.bytes = 0
        self.closed = threading.Event()
        self.client_id = None
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        try:
            for frame in self.conn:
                self.frames += 1
                self.bytes += len(frame)
        except Exception:  # noqa: BLE001 - closed by either side
            pass
        self.closed.set()

    def send(self, type_name: str, **fields):
        """Send the message ``type_name`` (a viser message class name) with ``fields``, as the client does."""
        import msgspec

        self.conn.send(msgspec.msgpack.encode({"type": type_name, **fields}))

    def report_camera(self, position=(1.0, 1.0, 1.0), look_at=(0.0, 0.0, 0.0), width=800, height=600):
        self.send("ViewerCameraMessage", wxyz=(1.0, 0.0, 0.0, 0.0), position=tuple(position), fov=1.3, near=0.01,
                  far=1000.0, image_height=height, image_width=width, look_at=tuple(look_at),
                  up_direction=(0.0, 0.0, 1.0))  # fmt: skip

    def edit(self, handle, value):
        """A GUI edit (or, for a button, a click) of ``handle`` in this tab."""
        self.send("GuiUpdateMessage", uuid=handle._impl.uuid, updates={"value": value})


@contextlib.contextmanager
def raw_tab(dash, timeout=TIMEOUT):
    """A tab connected to ``dash`` through viser's websocket, registered as a client (it reports a
    camera, as the browser does) and with its own view built (``dash.views``); closed afterwards."""
    import viser
    import websockets.sync.client

    before = set(dash.server.get_clients())
    conn = websockets.sync.client.connect(f"ws://127.0.0.1:{dash.server.get_port()}",
                                          subprotocols=[f"viser-v{viser.__version__}"], max_size=None)  # fmt: skip
    tab = RawTab(conn)
    try:
        tab.report_camera()
        assert wait_until(lambda: set(dash.server.get_clients()) - before, timeout), "viser never registered the tab"
        (tab.client_id,) = set(dash.server.get_clients()) - before
        assert wait_until(lambda: tab.client_id in getattr(dash, "views", {tab.client_id: None}), timeout)
        yield tab
    finally:
        conn.close()
        tab.closed.wait(5.0)
