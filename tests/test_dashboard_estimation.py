"""Browser test of the Estimation tab: the dashboard flying ``crazyflie2_estimation.yaml``
(complementary filter and Kalman filter on), its controls and RMS line, the error charts, and
edits made in the browser reaching the engine's ``estimation`` section (the real server and
Engine, headless Chromium; the patterns and requirements of tests/test_dashboard.py:
playwright from PyPI and Debian's ``chromium``, never ``playwright install``).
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
def preset():
    return nc.load_preset(PRESETS / "crazyflie2_estimation.yaml")


@pytest.fixture(scope="module")
def dash(preset):
    from app.server import Dashboard, make_server, stop_server
    from nrotor_core.engine import Engine

    preset_dir = tempfile.mkdtemp(prefix="nrotor-presets-")
    old = os.environ.get("NROTOR_PRESET_DIR")
    os.environ["NROTOR_PRESET_DIR"] = preset_dir
    engine = Engine(preset, history_seconds=30.0)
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
def page(dash, preset):
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        ctx = browser.new_context(viewport={"width": 1100, "height": 700})
        pg = ctx.new_page()
        pg.goto(f"http://127.0.0.1:{dash.server.get_port()}/")
        pg.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=15000)
        pg.get_by_text(preset.name).first.wait_for(timeout=15000)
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
        time.sleep(0.3)  # the panel mounts; typing into it before that can be lost


def visible(page, pattern):
    page.get_by_text(re.compile(pattern)).first.wait_for(timeout=PW_TIMEOUT)


def row(page, label):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$"))
    return lab.first.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]")


def set_number(page, label, value):
    """Type ``value`` as a user does (viser sends the value at every key)."""
    box = row(page, label).locator("input:not([type='hidden'])").last
    box.focus()
    box.press("Control+a")
    box.press_sequentially(str(value))
    return box


def choose(page, label, option):
    row(page, label).locator("input").first.click()
    page.get_by_role("option", name=option, exact=True).click()


def test_estimation_tab_shows_its_controls_and_the_rms_and_drives_the_engine(dash, page, preset):
    eng = dash.engine
    assert not preset.estimation.ideal and dash.scene.ghost_visible
    tab(page, "Estimation")
    for label in ("attitude estimator (-)", "roll/pitch source (-)", "crossover f_c (Hz)", "position estimator (-)",
                  "process noise Q (m/s^2)", "measurement noise R (m)"):  # fmt: skip
        row(page, label).wait_for(timeout=PW_TIMEOUT)
    visible(page, r"Attitude: complementary \(mocap, f_c = 1 Hz\)")
    visible(page, r"RMS estimation error over the last \d+ s: position [\d.e+-]+ mm")

    # mocap latency typed in the browser: the engine's configuration follows (1 -> 4 samples)
    page.get_by_text("motion capture", exact=True).first.click()  # open the folder
    row(page, "latency (samples)").wait_for(timeout=PW_TIMEOUT)
    set_number(page, "latency (samples)", 4)
    assert wait_until(lambda: eng.preset.estimation.mocap.latency == 4), eng.preset.estimation.mocap
    visible(page, r"latency 4 samples = 40 ms")
    assert eng.preset.estimation.mocap.rate_hz == preset.estimation.mocap.rate_hz  # only that field

    # the error charts in the plot panel
    tab(page, "Estimation error")
    visible(page, re.escape("position estimation error (mm); estimate - truth"))
    visible(page, re.escape("attitude estimation error (deg); estimate - truth"))

    # both estimators back to ideal from the browser: the ghost hides, the charts say 'ideal'
    choose(page, "position estimator (-)", "ideal")
    choose(page, "attitude estimator (-)", "ideal")
    assert wait_until(lambda: eng.preset.estimation.ideal)
    assert wait_until(lambda: not dash.scene.ghost_visible)
    visible(page, re.escape("position estimation error (mm): ideal, none"))
    visible(page, r"RMS estimation error: none \(ideal estimation\)")
    assert eng.status == "running"
    dash.submitter.flush()
