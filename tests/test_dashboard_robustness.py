"""Browser test of the Robustness tab (issue 15): a 10 x 10 sweep of the x loop's (kp, kd)
typed in the browser draws its heat map with the current gains marked, the live engine keeps
real time while it flies, and a chosen cell changes nothing until it is applied (the real
server and Engine, headless Chromium: playwright from PyPI and Debian's ``chromium``, never
``playwright install``).

The real-time factor is the engine's own: simulated time over wall time between two of its
snapshots, one before the sweep is asked for and one after its map is drawn (as
benchmarks/bench_engine.py measures it). The issue's "within 1 %" is asserted by
benchmarks/bench_robustness.py beside the same engine with no sweep; here, on a development
box shared with other work, a looser bound catches a sweep that stalls the engine.
"""

from __future__ import annotations

import io
import os
import re

import numpy as np
import pytest
from PIL import Image

import nrotor_core as nc
from app.robustness_job import NICE
from browser import PRESETS, PW_TIMEOUT, chromium, open_page, serving, tab, visible, wait_until

KP, KD = "controller.pid.position.x.kp", "controller.pid.position.x.kd"
#: kp 2, 4, ... 20 and kd 1, 2, ... 10: the preset's kp 10 and kd 5 are the 5th value of each
ACROSS, UP = (2.0, 20.0), (1.0, 10.0)
N = 10
#: seconds of simulated time the real-time factor is measured over (at least)
WINDOW_S = 8.0
#: the factor the test accepts (a stalled engine, or one running ahead of the clock, fails)
RTF_SANITY = (0.85, 1.01)
#: seconds the first sweep may take (its process starts at nice 19; a loaded box starves it)
SWEEP_TIMEOUT = 240.0


@pytest.fixture(scope="module")
def preset():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


@pytest.fixture(scope="module")
def dash(preset, tmp_path_factory):
    with serving(preset, tmp_path_factory.mktemp("nrotor-presets")) as d:
        yield d


@pytest.fixture(scope="module")
def page(dash):
    with chromium() as browser:
        pg = open_page(browser, dash)
        yield pg
        pg.context.close()


def row(page, label):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$"))
    return lab.first.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]")


def set_number(page, label, value):
    """Type ``value`` as a user does (viser sends the value at every key)."""
    box = row(page, label).locator("input:not([type='hidden'])").last
    box.focus()
    box.press("Control+a")
    box.press_sequentially(str(value))
    box.press("Enter")


def choose(page, label, option):
    row(page, label).locator("input").first.click()
    page.get_by_role("option", name=option, exact=True).click()


def gains(engine):
    x = engine.preset.controller.pid.position["x"]
    return x.kp, x.kd


def map_pixels(page) -> np.ndarray:
    """The heat map as the page shows it (RGB)."""
    img = page.locator("img").last
    img.wait_for(timeout=PW_TIMEOUT)
    return np.asarray(Image.open(io.BytesIO(img.screenshot())).convert("RGB")).astype(int)


def cell_centre(pixels, i1, i2):
    """The pixel at the centre of cell (i1 across, i2 up) of an N x N map."""
    h, w = pixels.shape[:2]
    return pixels[int(h - (i2 + 0.5) * h / N), int((i1 + 0.5) * w / N)]


def is_white(p) -> bool:
    return bool((p >= 235).all())


def test_a_10_by_10_map_marks_the_current_gains_and_the_engine_keeps_real_time(dash, page, preset):
    eng = dash.engine
    panel = dash.robustness
    kp0, kd0 = gains(eng)
    assert (kp0, kd0) == (preset.controller.pid.position["x"].kp, preset.controller.pid.position["x"].kd)
    tab(page, "Robustness")
    for label, handle, value in (("across from (field unit)", panel.lo1, ACROSS[0]), ("across to (field unit)", panel.hi1, ACROSS[1]),
                                 ("up from (field unit)", panel.lo2, UP[0]), ("up to (field unit)", panel.hi2, UP[1]),
                                 ("across values (-)", panel.n1, N), ("up values (-)", panel.n2, N)):  # fmt: skip
        set_number(page, label, f"{value:g}")
        assert wait_until(lambda h=handle, v=value: h.value == v), (label, handle.value)  # reached the server
    assert (panel.p1.value, panel.p2.value, panel.test.value) == (KP, KD, "step-x")

    assert wait_until(lambda: eng.snapshot().t > 1.0)  # running, past its start
    snap0 = eng.snapshot()
    page.get_by_role("button", name="Run sweep").click()
    # the first sweep also starts the tab's process at the lowest priority: on a loaded box that
    # takes a while (the engine keeps the CPU it needs), hence the long wait on the tab's state
    assert wait_until(lambda: panel.drawn > 0, timeout=SWEEP_TIMEOUT), panel.status.content
    visible(page, rf"{N * N} of {N * N} flights of step-x")
    # the window: the whole sweep, and at least WINDOW_S of simulated time (one realignment of a
    # loaded box is up to max_lag = 0.25 s: over a short window alone it would read as 5-10 %)
    assert wait_until(lambda: eng.snapshot().t >= snap0.t + WINDOW_S, timeout=4 * WINDOW_S)
    snap1 = eng.snapshot()
    rtf = (snap1.t - snap0.t) / (snap1.wall - snap0.wall)
    # The 1 % holds on a quiet box (benchmarks/bench_robustness.py asserts it, beside the
    # engine's factor with no sweep): on the shared development box the engine realigns now and
    # then with no sweep at all, so here only a stalled engine fails.
    assert RTF_SANITY[0] <= rtf <= RTF_SANITY[1], rtf
    # why the sweep cannot take the engine's core: its process runs at the lowest priority
    assert os.getpriority(os.PRIO_PROCESS, panel.process.pid) == NICE
    assert eng.status == "running" and eng.crash is None

    values, crashed = panel.grid()
    assert values.shape == (N, N) and not crashed.any()
    # the preset's gains meet their step targets: their cell settles
    assert values[4, 4] == 1.0
    visible(
        page, re.escape("current configuration: controller.pid.position.x.kp = 10, controller.pid.position.x.kd = 5")
    )
    pixels = map_pixels(page)
    assert abs(pixels.shape[0] - pixels.shape[1]) <= 2  # N x N square cells
    # the current gains (kp 10, kd 5: the 5th value across and up) wear the white mark, no other cell does
    assert is_white(cell_centre(pixels, 4, 4))
    others = [(i1, i2) for i1 in range(N) for i2 in range(N) if (i1, i2) != (4, 4)]
    assert not any(is_white(cell_centre(pixels, *c)) for c in others)
    # every other cell shows its metric: green where the flight settled, red where it did not
    for i1, i2 in others:
        r, g, b = cell_centre(pixels, i1, i2)
        assert (g > r) == (values[i2, i1] == 1.0), (i1, i2, (r, g, b), values[i2, i1])

    # a cell chosen: a preview, and the engine's gains unchanged until Apply
    choose(page, "cell across (field unit)", "20")
    choose(page, "cell up (field unit)", "10")
    visible(page, re.escape("Standard x step (normalised)"))
    visible(page, r"Nothing changes until")
    assert gains(eng) == (kp0, kd0)
    page.get_by_role("button", name="Apply this cell").click()
    assert wait_until(lambda: gains(eng) == (20.0, 10.0)), gains(eng)
    # the mark follows the configuration to the top right cell
    assert wait_until(lambda: panel.current == pytest.approx((9.0, 9.0)))
    visible(page, re.escape("controller.pid.position.x.kp = 20, controller.pid.position.x.kd = 10"))
    assert eng.status == "running"
    dash.submitter.flush()


def test_loading_another_preset_drops_the_map_of_the_one_before(dash, page):
    """The map flown on one configuration is not shown over another: a preset load clears it
    (and its cells), and says to run the sweep again."""
    panel = dash.robustness
    if panel.result is None:  # (the module's first test drew one; alone, a 2 x 2 map does)
        panel.n1.value = panel.n2.value = 2
        panel.request_run()
        assert wait_until(lambda: panel.drawn > 0, timeout=SWEEP_TIMEOUT), panel.status.content
    tab(page, "Robustness")
    page.locator("img").last.wait_for(timeout=PW_TIMEOUT)
    tab(page, "Presets")
    choose(page, "preset (-)", "crazyflie2_plus")
    page.get_by_role("button", name="load", exact=True).first.click()
    assert wait_until(lambda: "plus" in dash.engine.preset.name and panel.result is None)
    tab(page, "Robustness")
    visible(page, "The map was of the configuration before")
    visible(page, "Run sweep to map this one")
    assert not panel.image.visible and panel.cell1.disabled and panel.apply_button.disabled
    assert panel.grid() is None
