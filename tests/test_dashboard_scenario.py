"""Browser test of the Scenario tab: a preset with a two-event scenario, its timeline, the next
event and its countdown, stop, and 'play from start' (the real server and Engine, headless
Chromium; the patterns and requirements of tests/test_dashboard.py: playwright from PyPI and
Debian's ``chromium``, never ``playwright install``).
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import time
from pathlib import Path

import pytest

import nrotor_core as nc

PRESETS = Path(__file__).resolve().parent.parent / "presets"
CHROMIUM = os.environ.get("NROTOR_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]  # fmt: skip
TIMEOUT = 20.0  # s, generous: CI shares two cores
PW_TIMEOUT = int(TIMEOUT * 1000)

try:
    from playwright.sync_api import sync_playwright
except ImportError:  # pragma: no cover - depends on the machine
    sync_playwright = None

_missing = "playwright is not installed (pip install playwright)" if sync_playwright is None else (
    f"no Chromium at {CHROMIUM} (apt-get install -y chromium)" if not shutil.which(CHROMIUM) else "")  # fmt: skip
if _missing:  # never skip: the test command installs both (README)
    raise ImportError(f"the browser tests need playwright and Debian's chromium: {_missing}")


def wait_until(predicate, timeout=TIMEOUT, every=0.01):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(every)
    return predicate()


@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


@pytest.fixture(scope="module")
def dash(cf):
    from app.server import Dashboard, make_server, stop_server
    from nrotor_core.engine import Engine

    preset_dir = tempfile.mkdtemp(prefix="nrotor-presets-")
    old = os.environ.get("NROTOR_PRESET_DIR")
    os.environ["NROTOR_PRESET_DIR"] = preset_dir
    engine = Engine(cf, history_seconds=30.0)
    engine.start()
    server = make_server("127.0.0.1", 0)
    dashboard = Dashboard(server, engine, PRESETS)
    dashboard.start()
    yield dashboard
    dashboard.stop()
    engine.stop()
    stop_server(server)
    shutil.rmtree(preset_dir, ignore_errors=True)
    if old is None:
        os.environ.pop("NROTOR_PRESET_DIR", None)
    else:
        os.environ["NROTOR_PRESET_DIR"] = old


@pytest.fixture(scope="module")
def page(dash):
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        ctx = browser.new_context(viewport={"width": 1100, "height": 700})
        pg = ctx.new_page()
        pg.goto(f"http://127.0.0.1:{dash.server.get_port()}/")
        pg.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=15000)
        pg.get_by_text("Crazyflie 2.1 (x)").first.wait_for(timeout=15000)
        toast = pg.locator(".mantine-Notification-root", has_text="Software WebGL")
        try:
            toast.first.wait_for(timeout=3000)
            toast.first.locator("button").click(force=True, timeout=2000)
        except Exception:  # noqa: BLE001 - no toast on a machine with a GPU
            print("no software-WebGL toast to dismiss")
        time.sleep(1.5)  # shader compilation settles
        yield pg
        ctx.close()
        browser.close()


def tab(page, name):
    t = page.get_by_role("tab", name=name, exact=True)
    if t.get_attribute("aria-selected") != "true":
        t.click()
        time.sleep(0.3)


def button(page, name):
    page.get_by_role("button", name=name, exact=True).first.click()


def visible(page, pattern):
    page.get_by_text(re.compile(pattern)).first.wait_for(timeout=PW_TIMEOUT)


def test_scenario_tab_shows_the_timeline_and_plays_it(dash, page, cf):
    eng = dash.engine
    tab(page, "Scenario")
    visible(page, "This preset has no scenario")
    assert page.get_by_role("button", name="play from start").is_disabled()

    # a preset with two events, uploaded as a student would: it starts playing on load
    data = cf.to_dict()
    data["name"] = "two events"
    data["scenario"] = [{"t": 2.0, "add_mass": 0.002}, {"t": 4.0, "controller": {"outer_rate_hz": 50}}]
    yaml = nc.dump_preset(nc.preset_from_dict(data)).encode()
    tab(page, "Presets")
    page.locator("input[type=file]").set_input_files(
        files=[{"name": "two.yaml", "mimeType": "application/x-yaml", "buffer": yaml}])  # fmt: skip
    assert wait_until(lambda: eng.preset.name == "two events")
    assert eng.scenario_status().armed

    tab(page, "Scenario")
    visible(page, r"2 s · payload \+2 g")  # the timeline, both events
    visible(page, r"4 s · controller change")
    button(page, "stop scenario")
    visible(page, r"stopped · \d of 2 events fired")
    assert wait_until(lambda: not eng.scenario_status().armed)
    assert page.get_by_role("button", name="stop scenario").is_disabled()

    button(page, "play from start")
    assert wait_until(lambda: eng.scenario_status().playing and eng.snapshot().t < 1.9)
    assert eng.status == "running" and eng.preset.vehicle.mass == cf.vehicle.mass  # rewound
    visible(page, r"next: payload \+2 g at 2 s, in \d")  # the next event with its countdown
    # the next event advances: payload done at its time, the rate change is next
    visible(page, r"payload \+2 g · done at 2\.000 s")
    visible(page, r"next: controller change .* at 4 s, in \d")
    assert eng.preset.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.002)
    visible(page, r"finished: all 2 events fired")
    assert eng.preset.controller.outer_rate_hz == 50
    assert [e.text for e in eng.events if e.kind == "scenario"][-2:] == [
        "t = 2 s: payload +2 g", "t = 4 s: controller change {'outer_rate_hz': 50}"]  # fmt: skip
    assert eng.status == "running"
