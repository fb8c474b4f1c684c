"""Robust input through the dashboard (issue 6): malformed uploads and bad save names.

Every case of the shared corpus (``tests/malformed_corpus.py``, also run through the API and
the CLI) is uploaded to the real Presets panel of a real server and Engine, in-process: the
bytes go through viser's own file-transfer handlers (start + parts, as a browser sends them)
to the panel's ``on_upload`` callback. A stand-in client records what the tab would be shown.
Each upload must give that tab an error notification with the same specific message as
``nc.PresetError`` (field path, line, reason), while the vehicle flies on: status running,
simulated time advancing, ``config_version`` and preset unchanged, nothing written.

A few uploads then go through headless Chromium (playwright + Debian's chromium, never
``playwright install``; missing ones are an error, never a skip), and the save-as checks
(bad names, confirmation before an overwrite, never over a shipped preset) run in-process.
"""

from __future__ import annotations

import contextlib
import re
import shutil
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

import nrotor_core as nc
from malformed_corpus import (
    BASE,
    CORPUS,
    MIB,
    Malformed,
    check_message,
    corpus_params,
    mutate,
)
from nrotor_core.userpresets import check_name
from servers import PRESETS, TIMEOUT, serving, wait_until

NOTE_TIMEOUT = 10.0  # s until a refused upload must have been answered
PART_BYTES = 256 * 1024  # upload parts, as a browser splits a file
UPLOAD_NAME = "upload.yaml"


# ------------------------------------------------------------------ a stand-in browser tab
@dataclass
class Note:
    title: str
    body: str
    color: str | None


class FakeButton:
    def __init__(self, label):
        self.label, self.callbacks = label, []

    def on_click(self, fn):
        self.callbacks.append(fn)
        return fn

    def click(self):
        for fn in self.callbacks:
            fn(None)


class FakeModal:
    def __init__(self, title):
        self.title, self.closed, self.buttons, self.texts = title, False, {}, []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def close(self):
        self.closed = True


class FakeGui:
    """What the Presets panel uses of ``client.gui`` (the overwrite confirmation)."""

    def __init__(self):
        self.modals: list[FakeModal] = []

    def add_modal(self, title):
        self.modals.append(FakeModal(title))
        return self.modals[-1]

    def add_markdown(self, text):
        self.modals[-1].texts.append(text)

    def add_button(self, label, **_kw):
        self.modals[-1].buttons[label] = FakeButton(label)
        return self.modals[-1].buttons[label]


@dataclass
class FakeClient:
    """A browser tab as the panel sees it: records notifications and modals."""

    client_id: int
    notes: list = field(default_factory=list)
    gui: FakeGui = field(default_factory=FakeGui)

    def add_notification(self, title, body, *, color=None, **_kw):
        self.notes.append(Note(title, body, color))


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


@contextlib.contextmanager
def dashboard(preset, preset_dir):
    """The real server (tests/servers.py) whose viser can also answer the fake clients below."""
    with serving(preset, preset_dir, history_seconds=10.0) as dash, pytest.MonkeyPatch.context() as mp:
        dash.fake_clients = {}
        resolve = dash.server.gui._resolve_client
        mp.setattr(dash.server.gui, "_resolve_client", lambda cid: dash.fake_clients.get(cid) or resolve(cid))
        yield dash


@pytest.fixture(scope="module")
def user_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("user-presets") / "mine"


@pytest.fixture(scope="module")
def dash(cf, user_dir):
    with dashboard(cf, user_dir) as d:
        assert wait_until(lambda: d.engine.snapshot().t > 0.05)
        yield d


@pytest.fixture
def flying(dash, cf, user_dir):
    """The Crazyflie flying, no user preset saved; gives a fresh stand-in client."""
    dash.submitter.flush()
    if dash.engine.preset != cf or dash.engine.status != "running":
        dash.engine.load_preset(cf)
        if dash.engine.status != "running":
            dash.engine.resume()
        dash.ctx.sync_all(dash.engine.preset)
    shutil.rmtree(user_dir, ignore_errors=True)
    client = FakeClient(client_id=10_000 + len(dash.fake_clients))
    dash.fake_clients[client.client_id] = client
    return dash, client


def upload(dash, client: FakeClient, data: bytes, name: str = UPLOAD_NAME) -> None:
    """Send ``data`` to the upload button as a browser does: a start message, then its parts."""
    from viser import _messages

    gui = dash.server.gui
    button = dash.presets.upload._impl.uuid
    tid = uuid.uuid4().hex
    parts = [data[i : i + PART_BYTES] for i in range(0, len(data), PART_BYTES)]
    gui._handle_file_transfer_start(client.client_id, _messages.FileTransferStartUpload(
        source_component_uuid=button, transfer_uuid=tid, filename=name, mime_type="application/x-yaml",
        part_count=len(parts), size_bytes=len(data)))  # fmt: skip
    for i, part in enumerate(parts):
        gui._handle_file_transfer_part(client.client_id, _messages.FileTransferPart(
            source_component_uuid=button, transfer_uuid=tid, part_index=i, content=part))  # fmt: skip


def refused(dash, client, data, name=UPLOAD_NAME) -> Note:
    """Upload ``data`` expecting a refusal; check the flight goes on and nothing changed."""
    eng = dash.engine
    version, preset_name = eng.config_version, eng.preset.name
    t0 = eng.snapshot().t
    upload(dash, client, data, name)
    assert wait_until(lambda: client.notes, NOTE_TIMEOUT), "the upload was never answered"
    assert dash.submitter.flush()
    assert len(client.notes) == 1, client.notes
    note = client.notes[0]
    assert note.color == "red" and note.title == "Presets", note
    assert note.body.startswith(f"{name} was not loaded: "), note.body
    assert dash.presets.message.content.startswith("**Error:** "), dash.presets.message.content
    # the flight goes on, unchanged
    assert wait_until(lambda: eng.snapshot().t > t0 + 0.05), "simulated time stopped"
    assert eng.status == "running", eng.status
    assert eng.config_version == version and eng.preset.name == preset_name
    return note


def api_error(data, name=UPLOAD_NAME) -> nc.PresetError:
    with pytest.raises(nc.PresetError) as info:
        nc.parse_preset(data, source=name)
    return info.value


# ------------------------------------------------------------------ the corpus, in-process
def test_the_corpus_is_large_enough():
    assert len([c for c in CORPUS if not c.bug]) >= 40


@pytest.mark.parametrize("case", corpus_params())
def test_corpus_upload_is_refused_with_its_message_and_the_flight_goes_on(flying, user_dir, tmp_path,
                                                                          case: Malformed):  # fmt: skip
    dash, client = flying
    marker = tmp_path / "executed"
    data = case.data(marker)
    note = refused(dash, client, data)
    assert str(api_error(data)) in note.body  # the same specific message as nc.PresetError
    check_message(note.body, case, strip=(UPLOAD_NAME,))
    assert not marker.exists(), "a YAML tag was executed"
    assert not user_dir.exists(), "an upload wrote to the user preset folder"


def test_valid_upload_loads_and_tells_the_tab(flying, cf):
    """The harness reaches the engine: a valid file is loaded (the refusals above are real)."""
    dash, client = flying
    version = dash.engine.config_version
    upload(dash, client, mutate("name: Test quad", "name: Uploaded quad").encode(), "quad.yaml")
    assert wait_until(lambda: client.notes, NOTE_TIMEOUT)
    assert client.notes[0].color == "blue" and "Uploaded quad" in client.notes[0].body
    assert dash.engine.preset.name == "Uploaded quad" and dash.engine.config_version > version
    assert wait_until(lambda: dash.engine.status == "running")


def test_upload_far_over_the_size_limit(flying, user_dir):
    """8 MiB arrives in parts and is refused by its size, quickly, naming the limit."""
    dash, client = flying
    data = (BASE + "#" + "x" * (8 * MIB) + "\n").encode()
    t0 = time.perf_counter()
    note = refused(dash, client, data)
    assert re.search(rf"\b{len(data)}\b", note.body) and re.search(r"1048576|1 ?MiB", note.body), note.body
    assert time.perf_counter() - t0 < 5.0
    assert not user_dir.exists()


def test_zero_byte_upload_is_refused(flying):
    dash, client = flying
    assert re.search("empty", refused(dash, client, b"").body, re.IGNORECASE)


def test_file_name_does_not_change_the_message(flying):
    """The name a browser sends is only a label: odd names still get the specific message."""
    dash, client = flying
    data = mutate("  mass: 0.5", "  mass: -0.5").encode()
    for name in ("../../etc/passwd", "x" * 300 + ".yaml", "a b\tc.yml"):
        client.notes.clear()
        note = refused(dash, client, data, name)
        assert "vehicle.mass (line 5)" in note.body


def test_unexpected_validator_exception_is_still_answered(flying, monkeypatch):
    """A bug in the validator (any exception, not a PresetError) still tells the tab, and flight goes on."""
    dash, client = flying

    def broken(*_a, **_kw):
        raise RuntimeError("validator bug")

    monkeypatch.setattr(nc, "parse_preset", broken)
    note = refused(dash, client, BASE.encode())
    assert "validator bug" in note.body


def test_alias_bomb_is_refused_quickly():
    """'Billion laughs': 9 levels of 10 aliases. Run in a child process so a hang is only a timeout."""
    levels = ["a: &a [x, x, x, x, x, x, x, x, x, x]"]
    levels += [f"{chr(97 + i)}: &{chr(97 + i)} [" + ", ".join([f"*{chr(96 + i)}"] * 10) + "]" for i in range(1, 9)]
    text = "name: bomb\n" + "\n".join(levels) + "\n"
    code = ("import sys, nrotor_core as nc\ntry:\n    nc.parse_preset(sys.stdin.read())\n"
            "except nc.PresetError:\n    sys.exit(0)\nsys.exit(1)\n")  # fmt: skip
    try:
        p = subprocess.run(
            [sys.executable, "-c", code], check=False, input=text, text=True, timeout=10, capture_output=True
        )
    except subprocess.TimeoutExpired:
        pytest.fail("parse_preset of a 450-byte alias bomb ran over 10 s")
    assert p.returncode == 0, p.stderr


# ------------------------------------------------------------------ save as: names, overwrite, shipped
BAD_NAMES = [
    pytest.param("..", "'..'", id="dot-dot"),
    pytest.param("../escape", "path separator", id="parent-path"),
    pytest.param("a/b", "path separator", id="slash"),
    pytest.param("/etc/passwd", "path separator", id="absolute"),
    pytest.param("a\\b", "path separator", id="backslash"),
    pytest.param("x" * 65, "65 characters", id="too-long"),
    pytest.param("x" * 1000, "1000 characters", id="far-too-long"),
    pytest.param("", "1-64", id="empty"),
    pytest.param("   ", "1-64", id="only-spaces"),
    pytest.param(".hidden", "dot", id="hidden"),
    pytest.param("a..b", "'..'", id="inner-dot-dot"),
    pytest.param("bad*name", "'\\*'", id="star"),
    pytest.param("nul\x00byte", "x00", id="nul"),
]


def tree(folder: Path) -> set:
    return {p.relative_to(folder) for p in folder.rglob("*")} if folder.exists() else set()


@pytest.mark.parametrize("name, why", BAD_NAMES)
def test_bad_save_name_is_refused_with_its_reason(flying, user_dir, name, why):
    dash, client = flying
    root = user_dir.parent
    before = tree(root)
    dash.presets._save(name, client)
    assert len(client.notes) == 1 and client.notes[0].color == "red", client.notes
    body = client.notes[0].body
    with pytest.raises(nc.PresetError) as api:
        check_name(name.strip())
    assert str(api.value) == body  # the same message as the API's
    assert re.search(why, body), body
    assert tree(root) == before, "a refused name wrote a file"
    assert not client.gui.modals
    assert dash.engine.status == "running"


def test_save_over_an_existing_name_asks_first(flying, user_dir):
    dash, client = flying
    eng = dash.engine
    dash.presets._save("mine", client)
    path = user_dir / "mine.yaml"
    assert path.exists() and "Saved 'mine'" in client.notes[-1].body
    first = path.read_bytes()
    dash.submitter.patch({"controller": {"pid": {"position": {"x": {"kp": 7.75}}}}})
    assert dash.submitter.flush() and wait_until(lambda: eng.preset.controller.pid.position["x"].kp == 7.75)
    for spelling in ("mine", "MINE", " mine "):
        client.notes.clear()
        dash.presets._save(spelling, client)
        modal = client.gui.modals[-1]
        assert modal.title == f"Overwrite '{spelling.strip()}'?"
        assert set(modal.buttons) == {"overwrite", "cancel"}
        assert path.read_bytes() == first and not client.notes  # nothing written before the answer
        modal.buttons["cancel"].click()
        assert modal.closed and path.read_bytes() == first
    dash.presets._save("mine", client)
    modal = client.gui.modals[-1]
    modal.buttons["overwrite"].click()
    assert modal.closed and "Saved 'mine'" in client.notes[-1].body
    assert nc.load_preset(path).controller.pid.position["x"].kp == 7.75
    assert sorted(p.name for p in user_dir.iterdir()) == ["mine.yaml"]  # no temporary file left


@pytest.mark.parametrize("name", [p.stem for p in sorted(PRESETS.glob("*.yaml"))][:3] + ["CRAZYFLIE2"])
def test_shipped_preset_name_is_refused_without_asking(flying, user_dir, name):
    """Issue 6: never over a shipped preset. The panel refuses (no overwrite offered, nothing saved)."""
    dash, client = flying
    shipped = {p: p.read_bytes() for p in PRESETS.glob("*.yaml")}
    dash.presets._save(name, client)
    assert not client.gui.modals, "an overwrite of a shipped preset was offered"
    assert client.notes[-1].color == "red" and "shipped preset" in client.notes[-1].body
    assert not user_dir.exists() or not list(user_dir.iterdir())
    assert {p: p.read_bytes() for p in PRESETS.glob("*.yaml")} == shipped


# ------------------------------------------------------------------ through a real browser
BROWSER_CASES = ["mass-text", "tag-apply-os-system", "size-over-1-MiB", "version-2", "duplicate-vehicle-mass"]


@pytest.fixture(scope="module")
def browser_dash(cf, tmp_path_factory):
    with dashboard(cf, tmp_path_factory.mktemp("browser-presets") / "mine") as d:
        yield d


@pytest.fixture(scope="module")
def page(browser_dash):
    from browser import (  # the in-process tests above need no browser
        chromium,
        open_page,
        tab,
    )

    with chromium() as browser:
        pg = open_page(browser, browser_dash, width=1000, height=650, toast=False)
        tab(pg, "Presets")
        yield pg


@pytest.mark.parametrize("case", [c for c in CORPUS if c.id in BROWSER_CASES], ids=lambda c: c.id)
def test_browser_upload_shows_the_message_and_the_vehicle_flies_on(browser_dash, page, tmp_path, case):
    eng = browser_dash.engine
    version, name = eng.config_version, eng.preset.name
    marker = tmp_path / "executed"
    data = case.data(marker)
    expected = f"{case.id}.yaml was not loaded: {api_error(data, f'{case.id}.yaml')}"
    t0 = eng.snapshot().t
    page.locator("input[type=file]").set_input_files(
        files=[{"name": f"{case.id}.yaml", "mimeType": "application/x-yaml", "buffer": data}])  # fmt: skip
    note = page.locator(".mantine-Notification-root", has_text=f"{case.id}.yaml was not loaded")
    note.first.wait_for(timeout=int(TIMEOUT * 1000))
    shown = " ".join(note.first.inner_text().split())
    assert " ".join(expected.split()) in shown, shown
    check_message(shown, case, strip=(f"{case.id}.yaml",))
    assert not marker.exists()
    assert wait_until(lambda: eng.snapshot().t > t0 + 0.2) and eng.status == "running"
    assert eng.config_version == version and eng.preset.name == name


def test_browser_shows_markup_in_an_upload_as_text(browser_dash, page):
    """A file name or YAML value with Markdown / HTML is shown literally in the (shared) message, not rendered."""
    data = mutate("  mass: 0.5", "  mass: '<img src=nrotor-x> [link](http://example.invalid/)'").encode()
    page.locator("input[type=file]").set_input_files(
        files=[{"name": "**bold**.yaml", "mimeType": "application/x-yaml", "buffer": data}])  # fmt: skip
    page.get_by_text("**bold**.yaml was not loaded", exact=False).first.wait_for(timeout=int(TIMEOUT * 1000))
    assert wait_until(lambda: "bold" in browser_dash.presets.message.content)
    # the shared message, rendered: its literal text is on the page
    page.get_by_text("<img src=nrotor-x>", exact=False).first.wait_for(timeout=int(TIMEOUT * 1000))
    assert page.locator("img[src='nrotor-x']").count() == 0
    assert page.locator("a[href='http://example.invalid/']").count() == 0
    assert page.locator("strong", has_text=re.compile("^bold$")).count() == 0
    assert browser_dash.engine.status == "running"


def test_browser_upload_that_crashes_at_once_is_answered_with_a_red_notification(browser_dash, page, cf):
    """A file that validates but leaves its vehicle no way to fly (here it starts outside its own
    bounds): the tab says so in red, whether the engine refuses it (the validation message) or
    flies it into a crash at once (why it crashed), never only 'Loaded'."""
    eng = browser_dash.engine
    data = cf.to_dict()
    data["name"] = "starts outside its bounds"
    data["simulation"]["bounds"] = 0.5  # m; it starts at z = 1 m
    text = yaml.safe_dump(data, sort_keys=False).encode()
    page.locator("input[type=file]").set_input_files(
        files=[{"name": "outside.yaml", "mimeType": "application/x-yaml", "buffer": text}])  # fmt: skip
    red = page.locator(".mantine-Notification-root").filter(
        has_text=re.compile(r"outside\.yaml was not loaded|crashed")
    )
    red.first.wait_for(timeout=int(TIMEOUT * 1000))
    text = " ".join(red.first.inner_text().split())
    assert re.search(r"bound|box", text), text  # it names the reason
    eng.load_preset(cf)
    eng.resume()
    assert wait_until(lambda: eng.status == "running")
