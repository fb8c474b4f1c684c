"""Classroom mode as ``nrotor-lab --classroom`` runs it: every student's session in a process of
its own (app.classroom.remote). The tabs speak viser's websocket protocol as the browser does;
the sessions are reached only as the classroom reaches them (requests over the pipe), and every
wait is on their state, never on a time (issue 17; tests/test_classroom.py has the same class in
one process, where each test can also reach into a session's engine).
"""

from __future__ import annotations

import contextlib
import http.client
import os
import signal
from urllib.parse import parse_qs, quote, urlsplit

import pytest

import nrotor_core as nc
from servers import PRESETS, TIMEOUT, RawTab, wait_until

KP = ("position", "x", "kp")
START = 4 * TIMEOUT  # a session process imports Python's libraries and loads the kernels


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    from app.classroom.run import Classroom
    from app.main import prepare_kernels

    preset = nc.load_preset(PRESETS / "crazyflie2.yaml")
    prepare_kernels(preset, say=lambda *_a: None)  # as the command does: the session processes load them from the cache
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("NROTOR_PRESET_DIR", str(tmp_path_factory.mktemp("presets")))
        r = Classroom(preset, port=0, token="the-instructor-token", max_students=6, check_realtime=False,
                      folder=tmp_path_factory.mktemp("class"), shipped_dir=PRESETS, processes=True)  # fmt: skip
        r.start()
        try:
            yield r
        finally:
            r.stop()


def lobby(room, name):
    conn = http.client.HTTPConnection("127.0.0.1", room.lobby.port, timeout=START)
    try:
        conn.request("GET", "/?name=" + quote(name))
        resp = conn.getresponse()
        resp.read()
        assert resp.status == 303, resp.status
        return resp.getheader("Location")
    finally:
        conn.close()


@contextlib.contextmanager
def student_tab(room, name):
    """A tab on ``name``'s session through the lobby, open (the session counts it) until the end."""
    import viser
    import websockets.sync.client

    location = lobby(room, name)
    session = room.pool.get(name)
    tabs = session.open_tabs
    url = parse_qs(urlsplit(location).query)["websocket"][0]
    conn = websockets.sync.client.connect(url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
    tab = RawTab(conn)
    try:
        tab.report_camera()
        assert wait_until(lambda: session.open_tabs > tabs, START), "the session never counted the tab"
        yield session, tab
    finally:
        conn.close()
        tab.closed.wait(5.0)


def edit_kp(session, tab, value):
    tab.send("GuiUpdateMessage", uuid=session.control_uuid("pid", KP), updates={"value": value})


def test_each_student_flies_in_a_process_of_its_own_and_a_gain_reaches_only_its_own(room):
    with student_tab(room, "pa") as (a, ta), student_tab(room, "pb") as (b, tb):
        assert len({a.pid, b.pid, os.getpid()}) == 3
        assert wait_until(lambda: a.status == "running" and b.status == "running", TIMEOUT)
        before = b.gain(*KP)
        edit_kp(a, ta, 7.25)
        assert wait_until(lambda: a.gain(*KP) == 7.25, TIMEOUT)
        assert b.gain(*KP) == before
        edit_kp(b, tb, 12.5)
        assert wait_until(lambda: b.gain(*KP) == 12.5, TIMEOUT)
        assert a.gain(*KP) == 7.25
        # the tab gets its own live plots from its own process
        seen = tb.bytes
        assert wait_until(lambda: tb.bytes > seen + 10_000, TIMEOUT)
    # the tabs closed: each flight pauses; the same name returns to the same session
    assert wait_until(lambda: a.status == "paused" and b.status == "paused", TIMEOUT)
    with student_tab(room, "pa") as (again, _t):
        assert again is a and again.pid == a.pid
        assert wait_until(lambda: a.status == "running", TIMEOUT)


def test_the_instructor_sees_and_reaches_every_process(room):
    from nrotor_core.changes import apply_change

    lqr = apply_change(
        nc.load_preset(PRESETS / "crazyflie2.yaml"), {"name": "LQR class", "controller": {"type": "lqr"}}
    )
    with student_tab(room, "pc") as (c, _tc), student_tab(room, "pd") as (d, _td):
        console = room.instructor
        rows = {r.name: r for r in console._rows()}
        assert rows["pc"].status == "flying" and rows["pd"].status == "flying" and rows["pc"].tabs == 1
        assert console.push_loaded(lqr) >= 2
        # each process loads it in its own time: both rows show it once both have
        assert wait_until(lambda: {r.name: r.controller for r in console._rows()}.get("pc") == "lqr", TIMEOUT)
        assert wait_until(lambda: {r.name: r.controller for r in console._rows()}.get("pd") == "lqr", TIMEOUT)
        console.freeze(True)
        assert wait_until(lambda: c.status == "paused" and d.status == "paused", TIMEOUT)
        console.freeze(False)
        assert wait_until(lambda: c.status == "running" and d.status == "running", TIMEOUT)
        # the projector mirrors a session in another process
        console.show("pc")
        assert wait_until(lambda: console.projector.frames > 5, TIMEOUT)
        console.show("(nobody)")
        assert "pc.yaml" in room.instructor.pool.collected()


def test_a_session_process_that_dies_takes_no_other_with_it_and_its_preset_is_kept(room):
    with student_tab(room, "pe") as (e, te), student_tab(room, "pf") as (f, _tf):
        edit_kp(e, te, 8.75)
        assert wait_until(lambda: e.gain(*KP) == 8.75, TIMEOUT)
        room.instructor.show("pe")
        assert wait_until(lambda: room.instructor.projector.frames > 2, TIMEOUT)
        # the preset as the monitor last read it (it reads the text after every change)
        assert wait_until(lambda: "kp: 8.75" in (e._preset_text or ""), TIMEOUT)
        os.kill(e.pid, signal.SIGKILL)
        assert wait_until(lambda: room.pool.get("pe") is None, TIMEOUT), "the dead session was not freed"
        assert not e.alive and "exit code" in e.why_gone
        assert wait_until(lambda: room.instructor.projector.session is None, TIMEOUT)
        saved = room.pool.saved_path("pe")
        assert saved.is_file() and nc.load_preset(saved).controller.pid.gains("position", "x").kp == 8.75
        # the other student flies on, and the instructor's page still answers
        c0 = f.fresh_counters().steps
        assert wait_until(lambda: f.fresh_counters().steps > c0 + 100, TIMEOUT) and f.status == "running"
        assert "pf" in {r.name for r in room.instructor._rows()}
    # the name comes back from its saved preset, in a new process
    with student_tab(room, "pe") as (e2, _t):
        assert e2 is not e and e2.gain(*KP) == 8.75
