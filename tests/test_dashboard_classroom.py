"""Classroom mode in Chromium: two students through the lobby, each with a private session, and the
instructor's page (issue 17); and a student whose session runs in a process of its own, as
``nrotor-lab --classroom`` runs them. Waits are on page or engine state, never on a time.

Needs ``playwright`` and Debian's ``chromium`` (tests/browser.py); one browser serves the
module, one classroom each kind. The same behaviour without a browser is tested in tests/test_classroom.py.
"""

from __future__ import annotations

import os

import pytest

import nrotor_core as nc
from browser import PRESETS, PW_TIMEOUT, chromium, dismiss_webgl_toast, tab, wait_until
from test_dashboard import choose, row_input, set_number

TOKEN = "a-token-for-the-test"
KP_LABEL = "pos x kp (1/s²)"
#: a page's first connection [ms]: three software-rendered pages share two loaded cores here
CONNECT_MS = 3 * PW_TIMEOUT


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    from app.classroom.run import Classroom

    preset = nc.load_preset(PRESETS / "crazyflie2.yaml")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("NROTOR_PRESET_DIR", str(tmp_path_factory.mktemp("presets")))
        r = Classroom(preset, port=0, token=TOKEN, check_realtime=False, folder=tmp_path_factory.mktemp("class"),
                      shipped_dir=PRESETS)  # fmt: skip
        r.start()
        try:
            yield r
        finally:
            r.stop()


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


def connected(page, text):
    page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=CONNECT_MS)
    page.get_by_text(text).first.wait_for(timeout=CONNECT_MS)


def kp(session) -> float:
    return session.engine.preset.controller.pid.gains("position", "x").kp


def test_two_students_and_the_instructor_in_chromium(room, browser):
    lobby = f"http://127.0.0.1:{room.lobby.port}"
    cf_name = room.pool.preset.name
    ctx = browser.new_context(viewport={"width": 1100, "height": 700})
    try:
        # alice types her name into the lobby's form; bob comes with ?name= in the link
        a = ctx.new_page()
        a.goto(lobby + "/")
        a.get_by_label("Your name").fill("alice")
        a.get_by_role("button", name="Start").click()
        a.wait_for_url("**websocket=**", timeout=PW_TIMEOUT)
        connected(a, cf_name)
        b = browser.new_page(viewport={"width": 1100, "height": 700})
        b.goto(lobby + "/?name=bob")
        connected(b, cf_name)
        alice, bob = room.pool.get("alice"), room.pool.get("bob")
        assert alice is not None and bob is not None and alice.port != bob.port
        assert wait_until(lambda: alice.open_tabs == 1 and bob.open_tabs == 1)
        for p in (a, b):
            dismiss_webgl_toast(p)
            tab(p, "Controller")
        # alice tunes her gain: her flight has it, bob's flight and bob's page do not
        start = kp(bob)
        box = set_number(a, KP_LABEL, 7.2, commit=True)  # typed numbers apply on Enter (app/typed_entry.py)
        assert wait_until(lambda: abs(kp(alice) - 7.2) < 1e-9), (
            kp(alice),
            box.input_value(),
            alice.dashboard.submitter.events_in,
        )
        bob.dashboard.submitter.flush()
        assert kp(bob) == start and float(row_input(b, KP_LABEL).last.input_value()) == pytest.approx(start)
        # a student's page has no instructor control, and a forged instructor call is refused
        assert a.get_by_role("button", name="freeze all").count() == 0
        assert a.get_by_text("collect presets").count() == 0
        session_url = a.url
        refused = a.goto(lobby + "/instructor?token=guessed")
        assert refused.status == 403 and "instructor token" in a.content()
        # coming back (a reload of the session's address) returns to the same session, gain kept
        a.goto(session_url)
        connected(a, cf_name)
        dismiss_webgl_toast(a)
        tab(a, "Controller")
        a.wait_for_function("box => parseFloat(box.value) === 7.2",
                            arg=row_input(a, KP_LABEL).last.element_handle(), timeout=PW_TIMEOUT)  # fmt: skip
        assert room.pool.get("alice") is alice
        # the instructor: the overview lists both, a pushed preset reaches both pages
        i = browser.new_page(viewport={"width": 1280, "height": 800})
        i.goto(lobby + f"/instructor?token={TOKEN}")
        i.get_by_role("button", name="freeze all").wait_for(timeout=CONNECT_MS)
        for name in ("alice", "bob"):  # (the uPlot legends are tables too: find the overview's cells)
            i.get_by_role("cell", name=name, exact=True).wait_for(timeout=PW_TIMEOUT)
        hexa = nc.load_preset(PRESETS / "hexa_x.yaml")
        choose(i, "preset", "hexa_x")
        i.get_by_role("button", name="load this preset everywhere").click()
        assert wait_until(lambda: alice.engine.preset.vehicle.n_rotors == 6 and bob.engine.preset.vehicle.n_rotors == 6)
        for p in (a, b):
            p.get_by_text(hexa.name).first.wait_for(timeout=PW_TIMEOUT)
        # freeze all from the instructor's page pauses both
        i.get_by_role("button", name="freeze all").click()
        assert wait_until(lambda: alice.engine.status == "paused" and bob.engine.status == "paused")
        i.get_by_role("button", name="resume all").click()
        assert wait_until(lambda: alice.engine.status == "running" and bob.engine.status == "running")
    finally:
        ctx.close()


@pytest.fixture(scope="module")
def process_room(tmp_path_factory):
    """The class as ``nrotor-lab --classroom`` runs it: every session in a process of its own."""
    from app.classroom.run import Classroom
    from app.main import prepare_kernels

    preset = nc.load_preset(PRESETS / "crazyflie2.yaml")
    prepare_kernels(preset, say=lambda *_a: None)  # (as the command does, before the session processes)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("NROTOR_PRESET_DIR", str(tmp_path_factory.mktemp("presets")))
        r = Classroom(preset, port=0, token=TOKEN, check_realtime=False, folder=tmp_path_factory.mktemp("class"),
                      shipped_dir=PRESETS, processes=True)  # fmt: skip
        r.start()
        try:
            yield r
        finally:
            r.stop()


def test_a_student_in_a_process_of_their_own_tunes_and_the_instructor_reaches_them_in_chromium(process_room,
                                                                                                  browser):  # fmt: skip
    room = process_room
    lobby = f"http://127.0.0.1:{room.lobby.port}"
    ctx = browser.new_context(viewport={"width": 1100, "height": 700})
    try:
        s = ctx.new_page()
        s.goto(lobby + "/?name=carol")
        connected(s, room.pool.preset.name)
        carol = room.pool.get("carol")
        assert carol.pid != os.getpid()
        assert wait_until(lambda: carol.open_tabs == 1 and carol.status == "running")
        dismiss_webgl_toast(s)
        tab(s, "Controller")
        set_number(s, KP_LABEL, 6.8, commit=True)
        assert wait_until(lambda: carol.gain("position", "x", "kp") == 6.8)
        # the instructor's page lists carol (from her process) and a pushed preset reaches her page
        i = ctx.new_page()
        i.goto(lobby + f"/instructor?token={TOKEN}")
        i.get_by_role("button", name="freeze all").wait_for(timeout=CONNECT_MS)
        i.get_by_role("cell", name="carol", exact=True).wait_for(timeout=PW_TIMEOUT)
        hexa = nc.load_preset(PRESETS / "hexa_x.yaml")
        choose(i, "preset", "hexa_x")
        i.get_by_role("button", name="load this preset everywhere").click()
        s.get_by_text(hexa.name).first.wait_for(timeout=CONNECT_MS)
        assert wait_until(lambda: carol.frame(None).vehicle.n_rotors == hexa.vehicle.n_rotors == 6)
        assert carol.gain("position", "x", "kp") == hexa.controller.pid.gains("position", "x").kp
    finally:
        ctx.close()
