"""Browser tests of the dashboard: the real server and a real Engine, driven by headless Chromium.

One server (on a free port, loopback) and one browser serve the whole module; each test
starts from the Crazyflie preset reloaded into the engine. Needs ``playwright`` (pip) and
Debian's ``chromium`` (``apt-get install -y chromium``; never ``playwright install``):
the README's test command installs both; without them collecting this module fails.

No assertion is about time: every wait is on page or engine state (a loaded two-core machine
makes any deadline a coin toss). The latency from a GUI event to the engine is printed here and
measured by benchmarks/bench_dashboard.py.
"""

from __future__ import annotations

import html
import os
import re
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from browser import PRESETS, PW_TIMEOUT, chromium, open_page, serving, tab, wait_until


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


@pytest.fixture(scope="module")
def dash(cf, tmp_path_factory):
    """The real server: viser on a free loopback port, a started Engine, the Dashboard."""
    with serving(cf, tmp_path_factory.mktemp("nrotor-presets")) as d:
        yield d


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


@pytest.fixture(scope="module")
def page(browser, dash):
    pg = open_page(browser, dash, accept_downloads=True)
    pg.locator("canvas[data-engine]").first.wait_for(timeout=PW_TIMEOUT)  # the 3D view (three.js marks its canvas)
    yield pg
    pg.context.close()


@pytest.fixture
def fresh(dash, cf, page):
    """Each test starts flying the Crazyflie preset, every control showing it."""
    dash.submitter.flush()
    dash.engine.load_preset(cf)
    if dash.engine.status != "running":
        dash.engine.resume()
    dash.ctx.sync_all(dash.engine.preset)
    dash.submitter.flush()
    return dash


def folder(page, title):
    """Open a collapsed folder by its title (no-op if it is open)."""
    head = page.get_by_text(title, exact=True).first
    head.click()


def row(page, label):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$"))
    return lab.first.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]")


def row_input(page, label):
    return row(page, label).locator("input:not([type='hidden'])")


def set_number(page, label, value, commit=False):
    """Type ``value`` as a user does; a number box gets Enter too (a typed number applies on Enter
    or on leaving the box: app/typed_entry.py), a text box only with ``commit``;
    ``fill`` right after a server-side update of the same input is sometimes dropped."""
    box = row_input(page, label).last
    box.focus()
    box.press("Control+a")
    box.press_sequentially(str(value))
    if commit or "mantine-NumberInput-input" in (box.get_attribute("class") or ""):
        box.press("Enter")
    return box


def choose(page, label, option):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$")).first
    lab.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]").locator("input").first.click()
    page.get_by_role("option", name=option, exact=True).click()


def button(page, name):
    page.get_by_role("button", name=name, exact=True).first.click()


# ------------------------------------------------------------------ tests
def test_page_connects_and_canvas_renders(fresh, page):
    canvas = page.locator("canvas[data-engine]").first  # the 3D view (three.js marks its canvas)
    canvas.wait_for(timeout=PW_TIMEOUT)
    box = canvas.bounding_box()
    assert box["width"] > 200 and box["height"] > 200
    png = canvas.screenshot()
    assert len(png) > 10_000  # a rendered scene, not a blank canvas
    assert page.get_by_text("position vs reference (m)").count() >= 1


def test_each_value_typed_in_a_gain_box_reaches_the_engine_on_enter(fresh, page):
    """A typed number applies on Enter (app/typed_entry.py): each Enter is an edit the engine
    applies, and the box keeps what is typed meanwhile (the latency, event -> applied, is printed)."""
    tab(page, "Controller")
    dash = fresh
    box = set_number(page, "pos x kp (1/s²)", 7.2)
    latencies = []
    for digit in "123":
        value = float(f"7.2{digit}")
        before = dash.submitter.last_latency
        box.press(digit)  # 7.2 -> 7.21, then Enter: one event
        box.press("Enter")
        assert wait_until(lambda value=value: dash.engine.preset.controller.pid.position["x"].kp == value)
        assert wait_until(lambda before=before: dash.submitter.last_latency is not before)
        t_event, t_applied = dash.submitter.last_latency
        latencies.append(t_applied - t_event)
        assert box.input_value() == f"7.2{digit}"
        box.press("Backspace")
        box.press("Enter")
        assert wait_until(lambda: dash.engine.preset.controller.pid.position["x"].kp == 7.2)
        assert dash.submitter.flush()
    print("event -> engine applied:", ", ".join(f"{1e3 * x:.1f} ms" for x in latencies))
    assert dash.engine.status == "running"


def test_slider_drag_ends_on_the_latest_value(fresh, page):
    """A drag sends a burst of events; the engine ends on the last one (never a stale one).

    Whether events are merged depends on how fast this browser sends them; that part is
    checked deterministically in tests/test_app_state.py.
    """
    tab(page, "Controller")
    dash = fresh
    n_in, n_out = dash.submitter.events_in, dash.submitter.changes_out
    track = row(page, "pos x kd (1/s)").locator(".mantine-Slider-root").first
    box = track.bounding_box()
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + 0.2 * box["width"], y)
    page.mouse.down()
    page.mouse.move(box["x"] + 0.8 * box["width"], y, steps=25)
    page.mouse.up()

    def settled():  # the box shows where the drag ended, and the engine has that value
        assert dash.submitter.flush()
        shown = float(row_input(page, "pos x kd (1/s)").last.input_value())
        return abs(dash.engine.preset.controller.pid.position["x"].kd - shown) < 1e-9 and shown > 5.0

    assert wait_until(settled), (row_input(page, "pos x kd (1/s)").last.input_value(),
                                 dash.engine.preset.controller.pid.position["x"].kd)  # fmt: skip
    events, changes = dash.submitter.events_in - n_in, dash.submitter.changes_out - n_out
    assert events >= 3 and changes <= events, (events, changes)
    print(f"drag: {events} GUI events -> {changes} engine changes")


def test_rotor_efficiency_changes_colour_and_engine(fresh, page):
    tab(page, "Rotors")
    dash = fresh
    before = np.array(dash.scene.colours, copy=True)
    set_number(page, "rotor 2 efficiency (-)", ".5")  # not via 0: a rotor at 0 has failed
    assert wait_until(lambda: dash.engine.preset.vehicle.rotors[1].efficiency == 0.5)
    assert wait_until(lambda: not np.array_equal(dash.scene.colours[1], before[1]))
    others = [0, 2, 3]
    np.testing.assert_array_equal(np.asarray(dash.scene.colours)[others], before[others])  # they keep their spin colour
    # the controller does not know (true vehicle only)
    assert dash.engine.preset.vehicle_for_controller.rotors[1].efficiency == 1.0
    page.get_by_role("checkbox", name="rotor 2 failed (-)").check()
    assert wait_until(lambda: dash.engine.preset.vehicle.rotors[1].efficiency == 0.0)
    assert wait_until(lambda: tuple(dash.scene.colours[1]) == (130, 130, 130))
    assert wait_until(lambda: "can hover" in dash.rotors.trim_md.content or "cannot" in dash.rotors.trim_md.content)


def test_pause_step_reset(fresh, page):
    tab(page, "Sim")
    eng = fresh.engine
    button(page, "pause")
    assert wait_until(lambda: eng.status == "paused")
    page.get_by_text(re.compile(r"\bpaused\b")).first.wait_for(timeout=PW_TIMEOUT)  # the Sim tab says so
    t = eng.snapshot().t
    button(page, "step")  # one plant step (the default 'steps per step')
    dt = eng.preset.simulation.dt
    assert wait_until(lambda: eng.snapshot().t != t)
    assert eng.snapshot().t == pytest.approx(t + dt, abs=1e-9)  # exactly one step: it was not running
    button(page, "reset")
    assert wait_until(lambda: eng.snapshot().t == 0.0)
    assert eng.status == "paused"
    button(page, "play")
    assert wait_until(lambda: eng.status == "running" and eng.snapshot().t > 0.1)


def test_switch_pid_lqr_while_flying(fresh, page):
    tab(page, "Controller")
    eng = fresh.engine
    assert wait_until(lambda: eng.snapshot().t > 0.5)
    set_gain_on_server(fresh, 9.5)  # a tuned gain must survive the switch
    choose(page, "controller (type)", "LQR")
    assert wait_until(lambda: eng.preset.controller.type == "lqr")
    assert eng.preset.controller.pid.position["x"].kp == 9.5
    t_switch = eng.snapshot().t
    assert wait_until(lambda: eng.snapshot().t > t_switch + 1.0)  # a second of flight on LQR
    snap = eng.snapshot()
    assert snap.status == "running" and snap.crash is None
    assert abs(snap.state[2] - snap.reference[2]) < 0.2
    assert wait_until(lambda: row_input(page, "pos x kp (1/s²)").last.input_value() == "9.5")  # the tuned gain shows
    choose(page, "controller (type)", "PID")
    assert wait_until(lambda: eng.preset.controller.type == "pid")
    assert eng.preset.controller.pid.position["x"].kp == 9.5
    t_switch = eng.snapshot().t
    assert wait_until(lambda: eng.snapshot().t > t_switch + 0.5)
    assert eng.status == "running"


def test_invalid_upload_shows_error_and_keeps_flying(fresh, page, cf):
    tab(page, "Presets")
    eng = fresh.engine
    version, name = eng.config_version, eng.preset.name
    bad = nc.dump_preset(cf).replace("mass: 0.032", "mass: -0.032").encode()
    page.locator("input[type=file]").set_input_files(
        files=[{"name": "bad.yaml", "mimeType": "application/x-yaml", "buffer": bad}])  # fmt: skip
    page.get_by_text(re.compile(r"vehicle\.mass.*must be")).first.wait_for(timeout=PW_TIMEOUT)
    t = eng.snapshot().t
    assert wait_until(lambda: eng.snapshot().t > t + 0.2)  # the flight goes on
    assert eng.config_version == version and eng.preset.name == name
    assert eng.status == "running"


def test_download_is_the_current_configuration(fresh, page):
    tab(page, "Presets")
    with page.expect_download(timeout=PW_TIMEOUT) as dl:
        button(page, "download YAML")
    text = Path(dl.value.path()).read_text()
    assert nc.parse_preset(text) == fresh.engine.preset


def set_gain_on_server(dash, kp):
    """Set pos x kp without the browser (test set-up); the controls follow by themselves."""
    dash.submitter.patch({"controller": {"pid": {"position": {"x": {"kp": kp}}}}})
    assert dash.submitter.flush()
    assert wait_until(lambda: dash.engine.preset.controller.pid.position["x"].kp == kp)


def test_save_then_reload_round_trips(fresh, page):
    dash = fresh
    set_gain_on_server(dash, 6.25)
    tab(page, "Presets")
    set_number(page, "save as (name)", "round trip")
    button(page, "save")
    path = Path(os.environ["NROTOR_PRESET_DIR"]) / "round trip.yaml"
    assert wait_until(path.exists)
    assert nc.load_preset(path) == dash.engine.preset.replace(name="round trip")
    # saving again asks first (a modal in this tab), then overwrites
    button(page, "save")
    page.get_by_role("button", name="overwrite").click(timeout=PW_TIMEOUT)
    # (the message is escaped Markdown: what the page shows is its unescaped text)
    assert wait_until(lambda: "Saved 'round trip'" in html.unescape(dash.presets.message.content))
    # change the gain, then load the saved preset back
    set_gain_on_server(dash, 12.0)
    choose(page, "preset (-)", "round trip (saved)")
    button(page, "load")
    assert wait_until(lambda: dash.engine.preset.controller.pid.position["x"].kp == 6.25)
    assert dash.engine.preset == nc.load_preset(path)
    tab(page, "Controller")
    assert wait_until(lambda: row_input(page, "pos x kp (1/s²)").last.input_value() == "6.25")


def test_loading_a_preset_sets_the_controls(fresh, page):
    dash = fresh
    tab(page, "Presets")
    choose(page, "preset (-)", "hexa_x")
    button(page, "load")
    assert wait_until(lambda: dash.engine.preset.vehicle.n_rotors == 6)
    assert wait_until(lambda: dash.scene.colours is not None and len(dash.scene.colours) == 6)
    tab(page, "Vehicle")
    assert wait_until(lambda: row_input(page, "mass (kg)").last.input_value() == "2")
    tab(page, "Rotors")
    assert row_input(page, "rotor 6 efficiency (-)").count() >= 1
    assert wait_until(lambda: dash.engine.status == "running" and dash.engine.snapshot().t > 0.2)


def test_two_browser_tabs_stay_in_sync(fresh, page, browser, dash):
    other = open_page(browser, dash, width=900, height=560, toast=False)
    try:
        tab(page, "Controller")
        set_number(page, "pos x ki (1/s³)", 2)  # one key: every action is slow with two pages rendering
        assert wait_until(lambda: dash.engine.preset.controller.pid.position["x"].ki == 2.0)
        assert wait_until(lambda: row_input(other, "pos x ki (1/s³)").last.input_value() == "2")
        choose(other, "controller (type)", "LQR")  # and a change made in the other tab
        assert wait_until(lambda: dash.engine.preset.controller.type == "lqr")
        assert wait_until(lambda: row_input(page, "controller (type)").first.input_value() == "LQR")
    finally:
        other.context.close()
