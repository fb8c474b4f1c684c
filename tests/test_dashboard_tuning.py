"""Browser tests of the Tuning tab (issue 13): the repeating test set from the Reference tab, a
gain slider moved in the Controller tab drawn ahead as a dashed trace, the overlay growing by one
trace (and one table row) per configuration flown, a pinned trace kept across five more, and a
suggestion shown and applied only when confirmed.

One real server (viser on a free loopback port, a started Engine, the Dashboard) and one
headless Chromium (playwright from PyPI and Debian's ``chromium``; never
``playwright install``). The repeating test holds each step 1 s and the engine flies at 4x, so
a configuration's response comes within about a wall second. Every wait is on page or engine
state, never a fixed sleep.
"""

from __future__ import annotations

import re

import pytest

import nrotor_core as nc
from browser import PRESETS, PW_TIMEOUT, chromium, open_page, serving, tab, wait_until

SPEED = 4.0
#: every series of the step-response chart: label, dash pattern, finite points (viser's E2E test points)
SERIES = """() => {
    const c = Object.values((window.__viserTestpoints || {}).uplots || {}).map(v => v.chart)
        .find(c => (c.root.querySelector('.u-title') || {}).innerText?.startsWith('step responses'));
    if (!c) return null;
    return c.series.slice(1).map((s, i) => ({label: String(s.label), dash: s.dash || null,
        finite: Array.from(c.data[i + 1] || []).filter(Number.isFinite).length}));
}"""
#: the rows of the metrics table (its first cells): the table whose header names '2 % settling'
TABLE_ROWS = """() => {
    const t = [...document.querySelectorAll('table')].find(t => t.innerText.includes('2 % settling'));
    return t ? [...t.querySelectorAll('tbody tr')].map(r => r.cells[0].innerText.trim()) : [];
}"""


@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


@pytest.fixture(scope="module")
def dash(cf, tmp_path_factory):
    with serving(cf, tmp_path_factory.mktemp("nrotor-presets")) as d:
        yield d


@pytest.fixture(scope="module")
def page(dash):
    with chromium() as b:
        pg = open_page(b, dash, toast=False)  # viser's software-WebGL note covers the 3D view, not the panels
        yield pg
        pg.context.close()


def row(page, label):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$")).first
    return lab.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]")


def measured(page) -> list:
    """The measured traces drawn: the latest and the previous configurations' (not pins or ghosts)."""
    return [s for s in (page.evaluate(SERIES) or [])
            if s["label"].startswith(("latest", "previous")) and s["finite"] > 0]  # fmt: skip


def wait_page(page, predicate, what):
    assert wait_until(lambda: predicate(page)), what


def configurations(dash) -> int:
    return len(dash.tuning.overlays["x"].traces)


@pytest.fixture(scope="module")
def excited(dash, page):
    """The repeating test of x, a step every second, set in the Reference tab; charts in view."""
    tab(page, "Reference")
    box = row(page, "step every (s)").locator("input:not([type='hidden'])").first
    box.fill("1")
    box.press("Enter")
    assert wait_until(lambda: float(dash.reference.excite_hold.value) == 1.0)
    page.get_by_role("button", name="excite x", exact=True).click()
    assert wait_until(lambda: dash.engine.preset.reference.x.type == "square")
    assert dash.engine.preset.reference.x.params["period"] == pytest.approx(2.0)
    dash.engine.set_speed(SPEED)
    tab(page, "Step responses")
    wait_page(page, lambda p: len(measured(p)) >= 1, "no step response drawn")
    return page


def nudge(page, label="pos x kp (1/s²)", presses=1):
    tab(page, "Controller")
    thumb = row(page, label).locator("[role='slider']").first
    thumb.focus()
    for _ in range(presses):
        thumb.press("ArrowRight")


def test_a_moved_slider_is_drawn_dashed_and_each_configuration_flown_adds_a_trace_and_a_row(dash, excited):
    page = excited
    first = configurations(dash)
    kp0 = dash.engine.preset.controller.pid.position["x"].kp
    # paused: the ghost stays until its configuration's response is measured, which a fast flight does soon
    dash.engine.pause()
    nudge(page)
    # the ghost: a dashed series with data, as soon as the edit is flown ahead
    wait_page(page, lambda p: any(s["dash"] and s["finite"] > 10 and s["label"].startswith("predicted")
                                  for s in (p.evaluate(SERIES) or [])), "no dashed predicted trace")  # fmt: skip
    dash.engine.resume()
    assert wait_until(lambda: dash.engine.preset.controller.pid.position["x"].kp > kp0)  # a slider applies
    assert wait_until(lambda: configurations(dash) == first + 1)
    nudge(page)
    assert wait_until(lambda: configurations(dash) == first + 2)
    tab(page, "Tuning")  # (the plot panel keeps showing the step responses)
    wait_page(page, lambda p: len(measured(p)) == min(first + 2, 5), "the overlay does not hold every configuration")
    rows = page.evaluate(TABLE_ROWS)
    assert len([r for r in rows if r.startswith(("latest", "previous"))]) == first + 2
    assert "kp" in dash.tuning.overlays["x"].latest.label  # the legend says what changed
    assert any("kp" in s["label"] for s in measured(page) if s["label"].startswith("latest"))


def test_a_pinned_trace_stays_across_five_more_configurations(dash, excited):
    page = excited
    tab(page, "Tuning")
    page.get_by_role("button", name="pin as A", exact=True).click()
    assert wait_until(lambda: dash.tuning.overlays["x"].pins["A"] is not None)
    pinned = dash.tuning.overlays["x"].pins["A"]
    wait_page(page, lambda p: any(s["label"].startswith("pin A") and s["finite"] > 10 for s in p.evaluate(SERIES)),
              "pin A not drawn")  # fmt: skip
    for _ in range(5):  # each nudge flies a new configuration, measured as a new latest trace
        key = dash.tuning.overlays["x"].latest.key
        nudge(page)
        assert wait_until(lambda key=key: dash.tuning.overlays["x"].latest.key != key)
    assert dash.tuning.overlays["x"].pins["A"] is pinned
    tab(page, "Tuning")
    wait_page(page, lambda p: len(measured(p)) == 5, "not the last five configurations")
    assert any(s["label"].startswith("pin A") and s["finite"] > 10 for s in page.evaluate(SERIES))
    assert "pin A" in page.evaluate(TABLE_ROWS)


def test_a_suggestion_is_shown_and_applied_only_when_confirmed(dash, excited, monkeypatch):
    from app.panels import tuning as panel

    monkeypatch.setattr(panel, "SUGGEST_BUDGET_S", 1.5)  # a quicker search: what is tested is what it shows
    page = excited
    tab(page, "Tuning")
    before = dash.engine.preset.controller.pid.position["x"]
    page.get_by_role("button", name="Suggest gains", exact=True).click()
    page.get_by_text(re.compile("^(Suggested|The requirements cannot be met)")).first.wait_for(timeout=4 * PW_TIMEOUT)
    suggestion = dash.tuning.suggestion
    assert suggestion is not None and suggestion.channel == "x"
    wait_page(page, lambda p: any(s["label"].startswith("suggested") and s["finite"] > 10 and s["dash"]
                                  for s in p.evaluate(SERIES)), "the suggestion is not drawn")  # fmt: skip
    assert "suggested" in page.evaluate(TABLE_ROWS)
    assert dash.engine.preset.controller.pid.position["x"] == before  # shown, not applied
    page.get_by_role("button", name="Apply suggestion", exact=True).click()
    gains = suggestion.change["controller"]["pid"]["position"]["x"]
    assert wait_until(lambda: dash.engine.preset.controller.pid.position["x"].kp == pytest.approx(gains["kp"]))
    assert dash.engine.preset.controller.pid.position["x"].kd == pytest.approx(gains["kd"])
