"""Classroom mode without a browser: the real lobby, sessions, instructor server and engines in
this process; tabs speak viser's websocket protocol as the browser does (tests/servers.py RawTab).

Every wait is on server or engine state, never on a time (issue 17; the browser side is in
tests/test_dashboard_classroom.py, the load in benchmarks/bench_classroom.py).
"""

from __future__ import annotations

import contextlib
import http.client
import io
import zipfile
from urllib.parse import parse_qs, quote, urlsplit

import pytest

import nrotor_core as nc
from nrotor_core.userpresets import list_presets
from servers import PRESETS, TIMEOUT, RawTab, wait_until

KP = ("position", "x", "kp")


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    from app.classroom.run import Classroom

    preset = nc.load_preset(PRESETS / "crazyflie2.yaml")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("NROTOR_PRESET_DIR", str(tmp_path_factory.mktemp("presets")))
        r = Classroom(preset, port=0, token="the-instructor-token", max_students=4, check_realtime=False,
                      folder=tmp_path_factory.mktemp("class"), shipped_dir=PRESETS)  # fmt: skip
        r.start()
        try:
            yield r
        finally:
            r.stop()


def get(room, path):
    """``(status, Location header, body)`` of ``GET path`` at the lobby (redirects not followed)."""
    conn = http.client.HTTPConnection("127.0.0.1", room.lobby.port, timeout=TIMEOUT)
    try:
        conn.request("GET", path)
        resp = conn.getresponse()
        return resp.status, resp.getheader("Location"), resp.read().decode()
    finally:
        conn.close()


def ws_url(location: str) -> str:
    return parse_qs(urlsplit(location).query)["websocket"][0]


def connect(url: str):
    import viser
    import websockets.exceptions
    import websockets.sync.client

    conn = websockets.sync.client.connect(url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
    tab = RawTab(conn)
    with contextlib.suppress(websockets.exceptions.ConnectionClosed):  # a refused tab is closed at once
        tab.report_camera()
    return tab


@contextlib.contextmanager
def student_tab(room, name):
    """A registered tab on ``name``'s session, reached through the lobby's redirect."""
    status, location, _ = get(room, "/?name=" + quote(name))
    assert status == 303, status
    session = room.pool.get(name)
    before = set(session.server.get_clients())
    tab = connect(ws_url(location))
    try:
        assert wait_until(lambda: set(session.server.get_clients()) - before), "the session never registered the tab"
        (tab.client_id,) = set(session.server.get_clients()) - before
        assert wait_until(lambda: tab.client_id in session.dashboard.views)
        yield session, tab
    finally:
        with contextlib.suppress(Exception):  # (a test may have cut the connection)
            tab.conn.close()
        tab.closed.wait(5.0)


def kp(session) -> float:
    return session.engine.preset.controller.pid.gains("position", "x").kp


def test_two_names_two_sessions_and_a_gain_reaches_only_its_own(room):
    with student_tab(room, "alice") as (alice, ta), student_tab(room, "bob") as (bob, _tb):
        assert alice is not bob and alice.port != bob.port and alice.engine is not bob.engine
        assert wait_until(lambda: alice.engine.status == "running" and bob.engine.status == "running")
        before = kp(bob)
        ta.edit(alice.dashboard.controller.pid[KP], before + 1.5)  # alice moves her slider
        assert wait_until(lambda: abs(kp(alice) - (before + 1.5)) < 1e-9)
        alice.dashboard.submitter.flush()
        assert kp(bob) == before  # bob's flight and bob's slider are untouched
        assert bob.dashboard.controller.pid[KP].value == before
        # the same name (any case, spaces around it) returns to the same session
        status, location, _ = get(room, "/?name=%20Alice%20")
        assert status == 303 and str(alice.port) in location and alice.key in location
        assert room.pool.get("ALICE") is alice


def saved_names(session) -> list[str]:
    """The saved presets a student's Presets tab lists."""
    ctx = session.dashboard.ctx
    return [e.name for e in list_presets(ctx.shipped_dir, ctx.user_dir) if e.user]


def test_a_preset_a_student_saves_is_listed_in_that_student_s_presets_only(room):
    with student_tab(room, "alice") as (alice, _ta), student_tab(room, "bob") as (bob, _tb):
        alice.dashboard.presets._save("alices tuning", None)
        assert "alices tuning" in saved_names(alice)
        assert "alices tuning" not in saved_names(bob)  # bob neither sees nor can overwrite it
        assert (room.pool.folder / "alice" / "alices tuning.yaml").is_file()


def test_a_tab_closing_pauses_and_a_reconnect_returns_to_the_session(room):
    with student_tab(room, "carol") as (carol, _tab):
        assert wait_until(lambda: carol.engine.status == "running")
        carol.engine.submit({"controller": {"pid": {"position": {"x": {"kp": 7.25}}}}}).wait(5.0)
    assert wait_until(lambda: carol.engine.status == "paused"), "no tab open: the flight pauses"
    with student_tab(room, "carol") as (again, _tab):
        assert again is carol and kp(again) == 7.25
        assert wait_until(lambda: carol.engine.status == "running"), "a tab again: it flies on"


def test_a_wrong_or_missing_key_or_token_is_refused(room):
    import websockets

    with student_tab(room, "alice") as (alice, _tab):
        clients = set(alice.server.get_clients())
        for path in ("/", "/s/not-the-key", f"/i/{alice.key}"):  # no key, a forged one, the wrong kind
            bad = connect(f"ws://127.0.0.1:{alice.port}{path}")
            assert bad.closed.wait(TIMEOUT)
            assert bad.frames == 0, "a refused tab got the page's state"
            assert bad.conn.close_code == 1008
        # (viser drops a closed connection from its clients after the close handshake)
        assert wait_until(lambda: set(alice.server.get_clients()) == clients, TIMEOUT), "a refused tab was kept"
    for path in ("/instructor", "/instructor?token=", "/instructor?token=the-instructor-tokeN"):
        status, location, body = get(room, path)
        assert status == 403 and location is None and "instructor token" in body
    # the instructor server without a ticket, or with a student's key
    for path in ("/", "/i/forged", f"/s/{alice.key}"):
        bad = connect(f"ws://127.0.0.1:{room.instructor.port}{path}")
        assert bad.closed.wait(TIMEOUT) and bad.frames == 0
        with pytest.raises(websockets.exceptions.ConnectionClosed):
            bad.conn.recv(timeout=1.0)
    assert not room.instructor.tabs


def test_a_bad_name_and_a_full_class_get_a_clear_page(room):
    status, _, body = get(room, "/?name=" + quote("../etc"))
    assert status == 400 and "a name may not contain a path separator" in body
    status, _, body = get(room, "/?name=" + quote("<script>"))
    assert status == 400 and "&lt;" in body and "<script>" not in body.split("</style>")[1].split("value=")[0]
    status, _, body = get(room, "/")
    assert status == 200 and "Your name" in body
    for name in ("alice", "bob", "carol", "dan"):  # max_students=4
        assert get(room, "/?name=" + name)[0] == 303
    status, _, body = get(room, "/?name=eve")
    assert status == 503 and "the class is full" in body and room.pool.get("eve") is None
    assert get(room, "/?name=bob")[0] == 303, "a student who has a session still gets it"
    room.pool.free(room.pool.get("dan"), save=False)


def instructor_tab(room):
    status, location, _ = get(room, "/instructor?token=the-instructor-token")
    assert status == 303
    before = set(room.instructor.tabs)
    tab = connect(ws_url(location))
    assert wait_until(lambda: set(room.instructor.tabs) - before)
    (tab.client_id,) = set(room.instructor.tabs) - before
    return tab, room.instructor.tabs[tab.client_id]


def test_the_instructor_is_told_when_the_flights_have_no_real_time_scheduling(room, monkeypatch):
    from app.classroom.sessions import StudentSession

    with student_tab(room, "alice") as (alice, _a):
        itab, console = instructor_tab(room)
        try:
            assert wait_until(lambda: alice.status == "running" and "holds" in console.capacity.content)
            granted = alice.engine.realtime
            assert ("not permitted" in console.capacity.content) is not granted
            monkeypatch.setattr(StudentSession, "realtime", property(lambda _s: False))  # a server that refuses it
            assert wait_until(lambda: "Real-time scheduling is not permitted" in console.capacity.content)
            assert "ulimit -r" in console.capacity.content
        finally:
            itab.conn.close()


def test_the_instructor_sees_every_student_and_pushes_to_all(room):
    with student_tab(room, "alice") as (alice, _a), student_tab(room, "bob") as (bob, _b):
        itab, console = instructor_tab(room)
        try:
            assert wait_until(lambda: "alice" in console.table.content and "bob" in console.table.content)
            assert "| pid |" in console.table.content and "holds" in console.capacity.content
            # push a preset: both sessions load it (their own Presets-tab load)
            itab.edit(console.preset, "hexa_x")
            assert wait_until(lambda: console.preset.value == "hexa_x")
            itab.edit(console.push_preset, True)
            assert wait_until(
                lambda: alice.engine.preset.vehicle.n_rotors == 6 and bob.engine.preset.vehicle.n_rotors == 6
            )
            # an event for everyone: rotor 1 fails in both
            itab.edit(console.event, "fail rotor 1")
            assert wait_until(lambda: console.event.value == "fail rotor 1")
            itab.edit(console.push_event, True)
            failed = lambda s: s.engine.preset.vehicle.rotors[0].efficiency == 0.0  # noqa: E731
            assert wait_until(lambda: failed(alice) and failed(bob))
            # freeze all: both pause; resume all: both fly again (each has a tab open)
            itab.edit(console.freeze, True)
            assert wait_until(lambda: alice.engine.status == "paused" and bob.engine.status == "paused")
            alice.engine.resume()  # alice presses play in her Sim tab: the class stays frozen
            assert wait_until(lambda: alice.engine.status == "paused")
            itab.edit(console.thaw, True)
            assert wait_until(lambda: alice.engine.status == "running" and bob.engine.status == "running")
            # the projector mirrors bob
            itab.edit(console.student, "bob")
            assert wait_until(lambda: console.student.value == "bob")
            itab.edit(console.project, True)
            assert wait_until(lambda: room.instructor.projector.session is bob and room.instructor.projector.frames > 5)
            # collect: the button sends the archive to that tab; one zip, one preset per student, each a
            # valid preset of the flying configuration
            frames = itab.bytes
            itab.edit(console.collect, True)
            assert wait_until(lambda: "Collected" in console.message.content and itab.bytes > frames + 1000)
            data = room.instructor.archive()
            with zipfile.ZipFile(io.BytesIO(data)) as z:
                names = set(z.namelist())
                assert {"alice.yaml", "bob.yaml"} <= names
                got = nc.parse_preset(z.read("bob.yaml"), source="bob.yaml")
                assert got.vehicle.n_rotors == 6 and got.name == "bob"
        finally:
            itab.conn.close()
            itab.closed.wait(5.0)


def test_a_crash_in_one_session_leaves_the_others_flying(room):
    with student_tab(room, "alice") as (alice, _a), student_tab(room, "bob") as (bob, _b):
        for s in (alice, bob):
            s.dashboard.submitter.flush()
            s.engine.load_preset(nc.load_preset(PRESETS / "crazyflie2.yaml"))
            s.engine.resume()
        t_bob = bob.engine.snapshot().t
        alice.engine.kick(force=(1.0e4, 0.0, 0.0), duration=0.05)  # far out of the box
        assert wait_until(lambda: alice.engine.status == "crashed")
        assert wait_until(lambda: bob.engine.snapshot().t > t_bob + 0.5)
        assert bob.engine.status == "running" and bob.engine.crash is None
        # an exception in alice's simulation thread: her session is in error, bob's flies on
        alice.engine.reset()
        alice.engine._inject_exception(RuntimeError("boom")).wait(5.0)
        assert wait_until(lambda: alice.engine.status == "error")
        t_bob = bob.engine.snapshot().t
        assert wait_until(lambda: bob.engine.snapshot().t > t_bob + 0.5) and bob.engine.status == "running"


def test_killing_a_websocket_mid_change_leaves_the_server_and_the_others(room):
    with student_tab(room, "bob") as (bob, tb):
        with student_tab(room, "alice") as (alice, ta):
            handle = alice.dashboard.controller.pid[KP]
            for i in range(40):  # a drag ...
                ta.edit(handle, 5.0 + 0.01 * i)
            ta.conn.socket.close()  # ... cut off mid-stream (no close handshake)
            assert wait_until(lambda: ta.client_id not in alice.server.get_clients())
        # bob's tab still works end to end, and alice can come back
        start = kp(bob)
        tb.edit(bob.dashboard.controller.pid[KP], start + 0.5)
        assert wait_until(lambda: abs(kp(bob) - (start + 0.5)) < 1e-9)
        with student_tab(room, "alice") as (again, _t):
            assert again is alice and alice.engine.alive


def test_a_freed_session_is_saved_and_the_name_starts_from_it(room, monkeypatch):
    with student_tab(room, "erin-tmp") as (erin, _t):
        erin.engine.submit({"controller": {"pid": {"position": {"x": {"kp": 9.5}}}}}).wait(5.0)
    monkeypatch.setattr(room.pool, "keep_s", 0.0)  # as if --keep-minutes had passed
    assert wait_until(lambda: room.pool.get("erin-tmp") is None)
    saved = room.pool.saved_path("erin-tmp")
    assert saved.is_file() and nc.load_preset(saved).controller.pid.gains("position", "x").kp == 9.5
    monkeypatch.setattr(room.pool, "keep_s", 1800.0)
    with student_tab(room, "erin-tmp") as (again, _t):
        assert again is not erin and kp(again) == 9.5


def test_a_message_over_the_size_limit_closes_only_that_tab(room):
    with student_tab(room, "bob") as (bob, tab):
        with student_tab(room, "alice") as (alice, flood):
            flood.conn.send(b"\x00" * (3 * 1024 * 1024))  # over the 2 MiB a tab may send at once
            assert flood.closed.wait(TIMEOUT) and flood.conn.close_code == 1009
            assert wait_until(lambda: flood.client_id not in alice.server.get_clients())
        start = kp(bob)
        tab.edit(bob.dashboard.controller.pid[KP], start + 0.25)
        assert wait_until(lambda: abs(kp(bob) - (start + 0.25)) < 1e-9)


# ------------------------------------------------------------------ the rules, without servers
class FakeCounters:
    def __init__(self, rtf=1.0, p99=0.001):
        self.rtf, self.lateness_p99 = rtf, p99


def test_capacity_refuses_when_real_time_breaks_or_the_model_is_full():
    from app.classroom.capacity import Capacity

    cap = Capacity(n_cores=2)
    assert cap.admit(0, []).ok
    assert cap.admit(3, [(FakeCounters(), 10.0)] * 3).ok  # nothing measured yet, real time kept
    slow = cap.admit(3, [(FakeCounters(), 10.0), (FakeCounters(rtf=0.95), 10.0)])
    assert not slow.ok and "falling behind real time" in slow.reason and "0.95" in slow.reason
    late = cap.admit(1, [(FakeCounters(p99=0.009), 10.0)])
    assert not late.ok and "9.0 ms" in late.reason
    assert cap.admit(1, [(FakeCounters(rtf=0.5), 1.0)]).ok, "a flight that only just started is not judged"
    cap.per_session, cap.base_cores = 0.2, 0.1  # measured: 20 % of a core each
    assert cap.holds() == 8  # (2 * 0.85 - 0.1) / 0.2
    assert cap.admit(7, []).ok
    full = cap.admit(8, [])
    assert not full.ok and "holds 8 sessions" in full.reason
    assert not Capacity(max_sessions=2).admit(2, []).ok


def test_capacity_measures_the_process_cpu_per_running_session():
    from app.classroom.capacity import Capacity

    t, cpu = [0.0], [0.0]
    cap = Capacity(n_cores=4, clock=lambda: t[0], cpu=lambda: cpu[0])
    cap.base_cores = 0.1
    t[0], cpu[0] = 1.0, 0.7  # 0.7 cores with 3 sessions flying
    cap.sample(3)
    assert cap.per_session == pytest.approx(0.2) and cap.process_cores == pytest.approx(0.7)
    assert cap.holds() == 16  # (4 * 0.85 - 0.1) / 0.2 = 16.5
    text = cap.describe(3, 3)
    assert "holds about **16 sessions**" in text and "20 % of a core per running session" in text


def test_throttle_paces_a_tab_and_tickets_expire():
    from app.classroom.gate import Throttle
    from app.classroom.instructor import Tickets

    now = [0.0]
    th = Throttle(rate=10.0, burst=5.0, clock=lambda: now[0])
    assert [th.delay(1.0) for _ in range(5)] == [0.0] * 5  # the burst
    assert th.delay(1.0) == pytest.approx(0.1)  # then 10 per second
    now[0] = 10.0
    assert th.delay(1.0) == 0.0  # saved up again (at most the burst)
    tickets = Tickets(ttl=60.0, clock=lambda: now[0])
    t = tickets.issue()
    assert tickets.valid(t) and tickets.path_valid(f"/i/{t}") and not tickets.path_valid(f"/s/{t}")
    assert not tickets.valid("forged") and not tickets.path_valid(None)
    now[0] = 100.0
    assert not tickets.valid(t), "a ticket expires"


def test_overview_rows_sort_and_judge_against_the_requirements():
    from app.classroom.overview import Row, channel_verdicts, sort_rows, table_markdown

    req = nc.load_preset(PRESETS / "crazyflie2.yaml").requirements  # overshoot 10 %, settling 3 s
    v = channel_verdicts({"x": {"step": True, "overshoot_percent": 4.0, "settling_time": 1.2},
                          "y": {"step": True, "overshoot_percent": 25.0, "settling_time": 1.0},
                          "z": {"step": False}}, req)  # fmt: skip
    assert v["x"] == (4.0, 1.2, True) and v["y"][2] is False and v["z"] is None and v["yaw"] is None
    rows = [Row("bob", "lqr", "flying", "", v, 5.0), Row("alice", "pid", "crashed", "hit the ground", {}, 9.0)]
    assert [r.name for r in sort_rows(rows, "name")] == ["alice", "bob"]
    assert [r.name for r in sort_rows(rows, "status")] == ["alice", "bob"]  # crashed first
    assert [r.name for r in sort_rows(rows, "last change")] == ["alice", "bob"]  # newest first
    assert [r.name for r in sort_rows(rows, "requirements met")] == ["bob", "alice"]
    with pytest.raises(ValueError, match="sort key must be one of"):
        sort_rows(rows, "age")
    md = table_markdown(rows, now=10.0)
    assert "✓ 4 % / 1.20 s" in md and "✗ 25 %" in md and "crashed: hit the ground" in md


def test_the_classroom_command_checks_its_options(capsys):
    from app.main import _parser, main

    assert not _parser().parse_args([]).classroom  # single-user mode stays the default
    args = _parser().parse_args(["--classroom", "hexa_x", "--instructor-token", "abcdefgh", "--keep-minutes", "5"])
    assert args.classroom and args.preset == "hexa_x" and args.instructor_token == "abcdefgh" and args.keep_minutes == 5
    assert main(["--classroom", "--keep-minutes", "0"]) == 2
    assert "--keep-minutes must be positive" in capsys.readouterr().out
    assert main(["--classroom", "--instructor-token", "short"]) == 2
    assert "--instructor-token must have at least 8 characters" in capsys.readouterr().out


def test_the_upload_guard_counts_the_bytes_really_sent_not_the_declared_size():
    import msgspec

    from app.classroom.gate import UploadGuard

    def start(uid, size, parts, name="p.yaml"):
        return msgspec.msgpack.encode({"type": "FileTransferStartUpload", "source_component_uuid": "b",
                                       "transfer_uuid": uid, "filename": name, "mime_type": "x",
                                       "part_count": parts, "size_bytes": size})  # fmt: skip

    def part(uid, i, n):
        return msgspec.msgpack.encode({"type": "FileTransferPart", "source_component_uuid": "b",
                                       "transfer_uuid": uid, "part_index": i, "content": b"x" * n})  # fmt: skip

    g = UploadGuard(limit=1000, max_open=2)
    assert g.check(b"some other message") is None
    assert g.check(start("a", 300, 3)) is None  # an honest upload: three parts of 100 bytes
    assert [g.check(part("a", i, 100)) for i in range(3)] == [None, None, None] and not g.open
    assert g.check(start("big", 2000, 2, "huge.yaml")) == ("refuse", "huge.yaml", 2000)  # declared too large
    assert g.check(part("big", 0, 10)) == ("drop", "", 0)  # a part of an upload refused at its start
    assert g.check(part("never", 0, 10)) == ("drop", "", 0)  # ... or never started
    # declared small, sent large: the parts are counted, and the tab is closed when they pass the declared size
    assert g.check(start("liar", 100, 50, "liar.yaml")) is None
    assert g.check(part("liar", 0, 60)) is None
    assert g.check(part("liar", 0, 60)) == ("drop", "", 0)  # a part sent twice is not buffered twice
    assert g.check(part("liar", 1, 60)) == ("close", "liar.yaml", 120)
    # at most two unfinished at once, whatever each declares
    assert g.check(start("u1", 500, 5)) is None and g.check(start("u2", 500, 5)) is None
    assert g.check(start("u3", 10, 1, "third.yaml")) == ("refuse", "third.yaml", 10)
    assert g.check(part("u1", 7, 1)) == ("drop", "", 0)  # an index past the part count


def test_an_upload_that_sends_more_than_it_declared_closes_its_tab(room):
    import uuid

    with student_tab(room, "carol") as (carol, tab):
        button = carol.dashboard.presets.upload
        uid = str(uuid.uuid4())
        tab.send("FileTransferStartUpload", source_component_uuid=button._impl.uuid, transfer_uuid=uid,
                 filename="small.yaml", mime_type="application/x-yaml", part_count=4, size_bytes=100)  # fmt: skip
        assert wait_until(lambda: carol.server.gui._current_file_upload_states)  # viser buffers it
        import websockets

        with contextlib.suppress(websockets.exceptions.ConnectionClosed):  # closed after the first part: the point
            for i in range(2):
                tab.send("FileTransferPart", source_component_uuid=button._impl.uuid, transfer_uuid=uid, part_index=i,
                         content=b"x" * 200_000)  # fmt: skip
        assert tab.closed.wait(10.0), "the tab stays open"
        assert wait_until(lambda: not carol.server.gui._current_file_upload_states), "viser still holds its parts"
        assert wait_until(lambda: tab.client_id not in carol.server.get_clients())


def test_an_upload_over_the_preset_limit_is_dropped_at_its_start(room):
    import uuid

    with student_tab(room, "bob") as (bob, tab):
        button = bob.dashboard.presets.upload
        tab.send("FileTransferStartUpload", source_component_uuid=button._impl.uuid, transfer_uuid=str(uuid.uuid4()),
                 filename="huge.yaml", mime_type="application/x-yaml", part_count=20, size_bytes=10 * 2**20)  # fmt: skip
        assert wait_until(lambda: bob.uploads_refused == 1)
        assert not bob.server.gui._current_file_upload_states, "viser never started buffering it"
        start = kp(bob)  # the tab goes on working
        tab.edit(bob.dashboard.controller.pid[KP], start + 0.125)
        assert wait_until(lambda: abs(kp(bob) - (start + 0.125)) < 1e-9)


def test_students_arriving_together_start_at_once_and_a_name_once(tmp_path, monkeypatch):
    """A session takes a second or two to start; students arriving at the same moment do not wait for
    one another (issue 17), a second open of a name being started gets the same session, and the ones
    being started count against the class size."""
    import threading
    from types import SimpleNamespace

    from app.classroom.capacity import Capacity
    from app.classroom.sessions import SessionPool

    pool = SessionPool(nc.load_preset(PRESETS / "crazyflie2.yaml"), folder=tmp_path,
                       capacity=Capacity(max_sessions=2, check_realtime=False))  # fmt: skip
    slow = threading.Event()

    def make(name):  # a stand-in session; Ada's start is slow until released
        if name == "Ada":
            assert slow.wait(30.0)
        return SimpleNamespace(name=name, running_since=None, counters=None, cpu_seconds=0.0, close=lambda: None)

    monkeypatch.setattr(pool, "_make", make)
    got = {}
    ada = threading.Thread(target=lambda: got.update(ada=pool.open("Ada")))
    again = threading.Thread(target=lambda: got.update(again=pool.open("ada")))
    ada.start()
    assert wait_until(lambda: pool._starting)  # Ada's session is being made ...
    bob = pool.open("Bob")  # ... and Bob's starts meanwhile, not after it
    assert bob.created and bob.session.name == "Bob" and ada.is_alive()
    refused = pool.open("Cy")  # two sessions, one of them still starting: the class of 2 is full
    assert refused.session is None and refused.refused
    again.start()
    again.join(0.3)
    assert again.is_alive()  # waits for the start under way instead of making a second one
    slow.set()
    ada.join(10.0)
    again.join(10.0)
    assert got["ada"].created and got["again"].session is got["ada"].session and not got["again"].created
    assert sorted(s.name for s in pool.all()) == ["Ada", "Bob"]
