"""Browser test of the Scenario tab: a preset with a two-event scenario, its timeline, the next
event and its countdown, stop, and 'play from start' (the real server and Engine, headless
Chromium; the patterns and requirements of tests/test_dashboard.py: playwright from PyPI and
Debian's ``chromium``, never ``playwright install``).
"""

from __future__ import annotations

import pytest

import nrotor_core as nc
from browser import PRESETS, chromium, open_page, serving, tab, visible, wait_until


@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


@pytest.fixture(scope="module")
def dash(cf, tmp_path_factory):
    with serving(cf, tmp_path_factory.mktemp("nrotor-presets")) as d:
        yield d


@pytest.fixture(scope="module")
def page(dash):
    with chromium() as browser:
        pg = open_page(browser, dash)
        yield pg
        pg.context.close()


def button(page, name):
    page.get_by_role("button", name=name, exact=True).first.click()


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
    visible(page, r"2 s · payload \+2 g")  # the timeline, both events, in words
    visible(page, r"4 s · controller: outer loop rate 50 Hz")
    assert page.get_by_text("{'outer_rate_hz'").count() == 0  # no Python dict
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
    visible(page, r"next: controller: outer loop rate 50 Hz at 4 s, in \d")
    assert eng.preset.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.002)
    visible(page, r"finished: all 2 events fired")
    assert eng.preset.controller.outer_rate_hz == 50
    fired = [e.text for e in eng.events if e.kind == "scenario"][-2:]
    assert fired[0] == "t = 2 s: payload +2 g"
    assert fired[1].startswith("t = 4 s: ")  # the engine's log says it its way (Event.describe)
    assert eng.status == "running"
