"""The dashboard at run time (issues 11 and 12): viser called from every thread at once, each
browser tab's own view, camera framing, the layout on a laptop screen, chart tick labels and
preset loads while flying. The real server and Engine; headless Chromium where a user looks.

Every wait is on state (the engine's, the server's or the page's), never a fixed sleep.
"""

from __future__ import annotations

import asyncio
import logging
import re
import sys
import threading

import numpy as np
import pytest

import nrotor_core as nc
from app.camera import SAME_LOOK, framing_distance, project
from app.plots import WINDOWS
from app.scene import vehicle_extent
from app.viser_threads import is_thread_safe
from browser import (
    PRESETS,
    PW_TIMEOUT,
    TIMEOUT,
    VISIBLE_CANVAS,
    ask_for_a_report,
    camera_reports,
    chromium,
    open_page,
    serving,
    tab,
    wait_until,
)
from servers import raw_tab


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


@pytest.fixture(scope="module")
def dash(cf, tmp_path_factory):
    with serving(cf, tmp_path_factory.mktemp("nrotor-presets")) as d:
        assert wait_until(lambda: d.engine.snapshot().t > 0.2, timeout=180)  # the first start compiles
        yield d


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


@pytest.fixture
def fresh(dash, cf):
    """Each test starts flying the Crazyflie preset at speed 1, every control showing it."""
    dash.submitter.flush()
    dash.engine.set_speed(1.0)
    dash.engine.load_preset(cf)
    if dash.engine.status != "running":
        dash.engine.resume()
    dash.ctx.sync_all(dash.engine.preset)
    dash.submitter.flush()
    return dash


@pytest.fixture
def page(browser, dash, fresh):
    pg = open_page(browser, dash)
    yield pg
    pg.context.close()


def choose(page, label, option):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$")).first
    lab.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]").locator("input").first.click()
    page.get_by_role("option", name=option, exact=True).click()


def button(page, name):
    page.get_by_role("button", name=name, exact=True).first.click()


def load_in_page(page, label):
    """Load the shipped preset ``label`` as a user does: Presets tab, choose it, 'load'."""
    tab(page, "Presets")
    choose(page, "preset (-)", label)
    button(page, "load")


def new_view(dash, before):
    """The view of the one tab that connected since the client ids ``before``."""
    assert wait_until(lambda: len(set(dash.views) - before) == 1)
    (cid,) = set(dash.views) - before
    return dash.views[cid]


#: the uPlot chart of this page whose title starts with ``arg`` (viser's E2E test points)
_CHART = """title => Object.values((window.__viserTestpoints || {}).uplots || {}).map(v => v.chart)
    .find(c => (c.root.querySelector('.u-title') || {}).innerText?.startsWith(title))"""


# ------------------------------------------------------------------ issue 11: every thread
def test_render_thread_and_gui_callbacks_push_at_once_and_asyncio_runs_only_on_its_loop(fresh, monkeypatch,
                                                                                          caplog):  # fmt: skip
    """Three tabs storm GUI callbacks (viser's pool and its loop) and a background thread sends
    notifications while the render loop pushes poses, charts, trails and cameras. Nothing may
    touch viser's asyncio objects from a thread that does not run its loop: asyncio.Event.set
    there is what made the render loop fail with 'deque mutated during iteration'."""
    dash = fresh
    off_loop = []
    real_set = asyncio.Event.set

    def watched_set(self):
        try:
            asyncio.get_running_loop()
        except RuntimeError:  # no loop runs in this thread
            off_loop.append(threading.current_thread().name)
        real_set(self)

    monkeypatch.setattr(asyncio.Event, "set", watched_set)
    failures = dash.render_failures
    interval = sys.getswitchinterval()
    caplog.set_level(logging.ERROR)
    events = 120
    try:
        sys.setswitchinterval(1e-5)  # switch threads as often as possible: races show up
        with raw_tab(dash) as a, raw_tab(dash) as b, raw_tab(dash) as c:
            tabs = [a, b, c]
            assert all(is_thread_safe(dash.views[t.client_id].client._websock_connection.get_message_buffer())
                       for t in tabs)  # fmt: skip
            sim = dash.simulation

            def storm(t):
                view = dash.views[t.client_id]
                for i in range(events):
                    t.edit(sim.frame_camera, True)  # a click: its callback runs in viser's pool, pushes a camera
                    t.edit(view.controls.trail, float(i % 30))  # this tab's own slider
                    t.edit(view.charts.window, WINDOWS[i % len(WINDOWS)])  # this tab's chart window
                    t.edit(sim.speed, 1.0 + 0.1 * (i % 3))  # an async callback: Submitter -> engine
                    t.report_camera(position=(1.0 + 0.01 * i, 1.0, 1.0))  # the user orbits

            def notify():
                for i in range(events):
                    dash.ctx.notify("stress", f"notification {i}")  # a plain thread pushes to every tab

            threads = [threading.Thread(target=storm, args=(t,)) for t in tabs] + [threading.Thread(target=notify)]
            for th in threads:
                th.start()
            for th in threads:
                th.join()
            assert dash.submitter.flush()
            seen = [t.frames for t in tabs]
            receiving = lambda: all(t.frames > n for t, n in zip(tabs, seen, strict=True))  # noqa: E731
            assert wait_until(receiving), "a tab stopped receiving"
            assert not any(t.closed.is_set() for t in tabs)
    finally:
        sys.setswitchinterval(interval)
    assert off_loop == [], f"asyncio.Event.set ran outside viser's loop in {sorted(set(off_loop))}"
    assert dash.render_failures == failures
    assert [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR] == []
    assert dash.engine.status == "running"


# ------------------------------------------------------------------ issue 12: preset loads while flying
THRUST_SHOWS = f"""n => {{ const c = ({_CHART})('rotor thrust');
    return !!c && c.series.length === n + 3 && c.data.length === n + 3 && c.data[0].length > 10; }}"""


def test_loading_presets_of_other_rotor_counts_while_flying_updates_only_live_charts(fresh, page):
    dash = fresh
    messages = []
    page.on("console", lambda m: messages.append(m.text))
    for label, n in (("hexa_x", 6), ("crazyflie2", 4), ("octo_x", 8), ("coaxial_y6", 6), ("crazyflie2", 4)):
        load_in_page(page, label)
        assert wait_until(lambda n=n: dash.engine.preset.vehicle.n_rotors == n and dash.engine.status == "running")
        # this page's thrust chart has one series per rotor (and the two limits) and this flight's data
        page.wait_for_function(THRUST_SHOWS, arg=n, timeout=PW_TIMEOUT)
    missing = [m for m in messages if "Tried to update non-existent component" in m or "GL_INVALID" in m]
    assert missing == []


# ------------------------------------------------------------------ issue 12: each tab's own view
def test_camera_follow_toggled_in_one_tab_leaves_the_other_tab_alone(fresh, page, browser):
    dash = fresh
    assert wait_until(lambda: len(dash.views) == 1)
    (mine,) = dash.views.values()
    other_page = open_page(browser, dash, width=900, height=560, toast=False)
    try:
        other = new_view(dash, {mine.client.client_id})
        tab(page, "Sim")
        tab(other_page, "Sim")
        box = page.get_by_role("checkbox", name="camera follows vehicle (-)")
        box.uncheck()
        assert wait_until(lambda: not mine.follows)
        assert other.follows and other_page.get_by_role("checkbox", name="camera follows vehicle (-)").is_checked()
        assert not box.is_checked()
        # the first tab's window: the other keeps its own
        choose(page, "window (s)", "5 s")
        assert wait_until(lambda: mine.charts.window_seconds == 5.0)
        assert other.charts.window_seconds == 10.0
        # the vehicle is pushed along +x: only the other tab's camera goes with it
        mine_look = np.array(mine.client.camera.look_at)
        x0 = dash.engine.snapshot().state[0]
        button(page, "kick: push (+x)")
        assert wait_until(lambda: dash.engine.snapshot().state[0] > x0 + 0.02)
        assert wait_until(lambda: abs(other.client.camera.look_at[0] - dash.engine.snapshot().state[0]) < 0.01
                          and other.client.camera.look_at[0] > x0 + 0.015)  # fmt: skip
        np.testing.assert_allclose(mine.client.camera.look_at, mine_look, atol=1e-6)
    finally:
        other_page.context.close()


# ------------------------------------------------------------------ issue 12: framing, layout
#: (x, width) of the 3D canvas and how many of its pixels along its middle row are not covered
def the_tab(dash):
    """The view of the one tab connected now."""
    assert wait_until(lambda: len(dash._tab_views()) == 1)
    return dash._tab_views()[0]


def framed_on_screen(dash, page, reports):
    """``(fraction, rect)``: the vehicle's drawn diameter as a fraction of the tab's narrower
    canvas side, seen from the camera the tab last reported, once that camera is framed on it.

    The flight is paused first: the tab eases its camera to where the server puts it and
    reports with a lag, so while the vehicle moves its reports trail it."""
    assert dash.engine.pause()
    extent = vehicle_extent(dash.engine.preset.vehicle)

    def framed():  # the tab shows a camera near the framing distance (framed when the tab's canvas
        # may still have had another aspect), looking at the vehicle
        ask_for_a_report(page)
        m = reports.get("last")
        if m is None:
            return False
        want = framing_distance(extent, m.fov, m.image_width / m.image_height)
        p = dash.engine.snapshot().state[:3]
        distance = np.linalg.norm(np.subtract(m.position, m.look_at))
        # looking at the vehicle: within a fifth of its size, or within what app/camera.py takes for
        # the look-at it sent (SAME_LOOK of the distance: a tab at rest there is not sent it again)
        near = max(0.2 * extent, 1.25 * SAME_LOOK * distance)
        return 0.75 * want < distance < 1.33 * want and np.linalg.norm(np.subtract(m.look_at, p)) < near

    def why():
        m = reports.get("last")
        if m is None:
            return "no camera report"
        return (f"look {np.round(m.look_at, 3)} position {np.round(m.position, 3)} distance "
                f"{np.linalg.norm(np.subtract(m.position, m.look_at)):.3f} framing "
                f"{framing_distance(extent, m.fov, m.image_width / m.image_height):.3f} vehicle "
                f"{np.round(dash.engine.snapshot().state[:3], 3)} {dash.engine.preset.name}")  # fmt: skip

    # (generous: a browser rendering a rebuilt scene in software on a loaded machine lags by seconds)
    assert wait_until(framed, timeout=3 * TIMEOUT, every=0.5), why()
    m = reports["last"]
    rect = page.evaluate(VISIBLE_CANVAS)
    p = dash.engine.snapshot().state[:3]
    u, v, depth = project(p, m.position, m.look_at, m.fov, m.image_width, m.image_height)
    radius = 0.5 * m.image_height / np.tan(0.5 * m.fov) * extent / depth
    # the vehicle lies on the canvas, where nothing covers it
    assert radius < u < rect["width"] - radius and radius < v < rect["height"] - radius, (u, v, radius, rect, m)
    hit = page.evaluate("([x, y]) => { const el = document.elementFromPoint(x, y); return el && el.tagName; }",
                        [rect["x"] + u, rect["y"] + v])  # fmt: skip
    assert hit == "CANVAS"  # no panel covers it
    return 2 * radius / min(rect["width"], rect["height"]), rect


def test_a_laptop_window_shows_each_vehicle_framed_by_its_size(fresh, browser):
    dash = fresh
    before = set(dash.views)
    page = open_page(browser, dash, width=1280, height=720)
    try:
        reports = camera_reports(new_view(dash, before))
        rect = page.evaluate(VISIBLE_CANVAS)
        assert rect["visible"] >= 0.4 * 1280, rect
        sizes = {}
        for k, label in enumerate(("crazyflie2", "hexa_x", "quad_1500g", "crazyflie2")):
            version = dash.engine.config_version
            load_in_page(page, label)
            assert wait_until(lambda label=label, version=version: dash.engine.config_version != version
                              and str(dash.engine.preset.source).endswith(f"{label}.yaml"))  # fmt: skip
            sizes[f"{k}: {label}"], _ = framed_on_screen(dash, page, reports)
            dash.engine.resume()
        for fraction in sizes.values():
            assert 0.15 < fraction < 0.6, sizes  # neither a dot nor filling the view
    finally:
        page.context.close()


def test_loading_a_demo_after_a_crash_starts_clean(fresh, page):
    dash = fresh
    eng = dash.engine
    view = the_tab(dash)
    reports = camera_reports(view)
    # the user zooms out, the flight goes on for a while, then the vehicle hits the ground; the zoom
    # is made at rest, on a camera the tab shows framed (a zoom while the camera eases after a moving
    # vehicle waits until it rests)
    framed_on_screen(dash, page, reports)  # (pauses the flight)
    framed = np.linalg.norm(view.camera.offset)
    canvas = page.evaluate(VISIBLE_CANVAS)
    page.mouse.move(canvas["x"] + canvas["width"] / 2, canvas["y"] + canvas["height"] / 2)
    for _ in range(5):
        page.mouse.wheel(0, 400)
    assert wait_until(lambda: np.linalg.norm(view.camera.offset) > 1.5 * framed)  # taken as the user's
    assert eng.resume()
    assert wait_until(lambda: eng.snapshot().t > 11.0, timeout=2 * TIMEOUT)  # the charts' 10 s start after t = 1
    eng.kick(force=(0.0, 0.0, -20.0 * eng.preset.vehicle.weight), torque=(0.0, 0.0, 0.0), duration=0.3)
    assert wait_until(lambda: eng.status == "crashed")
    load_in_page(page, "demo_crazyflie_payload")
    # flying from the start, its scenario playing
    assert wait_until(lambda: eng.preset.name == "Demo: Crazyflie payload pick-up")
    assert wait_until(lambda: eng.status == "running" and eng.snapshot().t > 0.5)
    tab(page, "Scenario")
    page.get_by_text("playing").first.wait_for(timeout=PW_TIMEOUT)
    tab(page, "Sim")
    page.get_by_text(re.compile(r"running.*simulated t")).first.wait_for(timeout=PW_TIMEOUT)
    # fresh plots: the position chart shows the new flight only, from t = 0 (the old one's began after 1 s)
    page.wait_for_function(
        f"""() => {{ const c = ({_CHART})('position');
        return !!c && c.data[0].length > 10 && c.data[0][0] < 0.5; }}""",
        timeout=PW_TIMEOUT,
    )
    # the camera is framed on the vehicle again
    fraction, _ = framed_on_screen(dash, page, reports)
    assert 0.15 < fraction < 0.6


# ------------------------------------------------------------------ issue 12: chart tick labels
#: every chart's value-axis labels: the label, its tick value, its width in the axis font, and
#: the room uPlot leaves for labels (axis width minus tick and gap)
VALUE_LABELS = """() => Object.values((window.__viserTestpoints || {}).uplots || {}).map(v => v.chart).map(c => {
    const a = c.axes[1], ctx = document.createElement('canvas').getContext('2d');
    ctx.font = a.font[0];
    return {title: (c.root.querySelector('.u-title') || {}).innerText, room: a._size - a.ticks.size - a.gap,
            labels: (a._values || []).map((s, i) => [s, a._splits[i], ctx.measureText(s).width])};
})"""


def test_negative_ticks_of_the_live_charts_keep_their_minus_sign(fresh, page, cf):
    """Yaw follows a sine of 0.004 deg: the attitude chart's ticks are -0.004 ... 0.004, wider
    than uPlot's default axis leaves room for (it cut the minus sign off)."""
    dash = fresh
    data = cf.to_dict()
    data["reference"]["x"] = {"type": "constant", "value": 0.0}
    data["reference"]["yaw"] = {"type": "sine", "offset": 0.0, "amplitude": float(np.radians(0.004)), "period": 2.0}
    dash.engine.load_preset(nc.preset_from_dict(data))
    wide_negative = """() => (""" + VALUE_LABELS + """)().some(c => c.labels.some(([s, v, w]) => v < 0 && w > 35))"""
    page.wait_for_function(wide_negative, timeout=PW_TIMEOUT)
    charts = page.evaluate(VALUE_LABELS)
    for chart in charts:
        for text, value, width in chart["labels"]:
            if value is not None and value < 0:
                assert text.startswith("-"), (chart["title"], text, value)
            assert width <= chart["room"] + 0.5, (chart["title"], text, width, chart["room"])  # drawn whole
