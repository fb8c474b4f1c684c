"""Browser test of the Estimation tab: the dashboard flying ``crazyflie2_estimation.yaml``
(complementary filter and Kalman filter on), its controls and RMS line, the error charts, and
edits made in the browser reaching the engine's ``estimation`` section (the real server and
Engine, headless Chromium; the patterns and requirements of tests/test_dashboard.py:
playwright from PyPI and Debian's ``chromium``, never ``playwright install``).
"""

from __future__ import annotations

import re

import pytest

import nrotor_core as nc
from browser import (
    PRESETS,
    PW_TIMEOUT,
    chromium,
    open_page,
    serving,
    tab,
    visible,
    wait_until,
)


@pytest.fixture(scope="module")
def preset():
    return nc.load_preset(PRESETS / "crazyflie2_estimation.yaml")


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
    """Type ``value`` as a user does and press Enter (a typed number applies on Enter or on leaving
    the box: app/typed_entry.py)."""
    box = row(page, label).locator("input:not([type='hidden'])").last
    box.focus()
    box.press("Control+a")
    box.press_sequentially(str(value))
    box.press("Enter")
    return box


def choose(page, label, option):
    row(page, label).locator("input").first.click()
    page.get_by_role("option", name=option, exact=True).click()


def test_estimation_tab_shows_its_controls_and_the_rms_and_drives_the_engine(dash, page, preset):
    eng = dash.engine
    assert not preset.estimation.ideal and dash.scene.ghost_visible
    tab(page, "Estimation")
    for label in ("attitude estimator (-)", "roll/pitch source (-)", "crossover f_c (Hz)", "position estimator (-)",
                  "process noise Q (m/s²)", "measurement noise R (m)"):  # fmt: skip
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
