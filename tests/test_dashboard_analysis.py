"""Browser test: the Analysis tab shows the poles of the configuration flying now (issue 13).

A gain typed into the Controller tab (Enter) changes the engine's configuration; the Analysis
tab's pole map in the page must then hold the poles of the new configuration's x channel
(the z-plane: the Crazyflie's outer loop runs at 100 Hz) and, faded, those of the one before.
The expected poles come from ``nc.analyse`` run here on the engine's configurations, and the
page's are read from the chart uPlot draws (viser's ``__viserTestpoints``).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import nrotor_core as nc
from browser import PRESETS, PW_TIMEOUT, chromium, open_page, serving, tab, wait_until

#: the pole map's series: 1 the poles now, 2 the previous configuration's
NOW, BEFORE = 1, 2


@pytest.fixture(scope="module")
def dash(tmp_path_factory):
    with serving(nc.load_preset(PRESETS / "crazyflie2.yaml"), tmp_path_factory.mktemp("nrotor-presets")) as d:
        yield d


@pytest.fixture(scope="module")
def page(dash):
    with chromium() as browser:
        pg = open_page(browser, dash)
        yield pg
        pg.context.close()


def chart_points(page, handle, series: int) -> np.ndarray:
    """The (re, im) points of ``series`` in the page's uPlot chart of ``handle`` (empty if not drawn)."""
    data = page.evaluate(
        """([uuid, k]) => {
            const tp = window.__viserTestpoints?.uplots?.[uuid];
            if (!tp) return null;
            const d = tp.chart.data;
            return [Array.from(d[0]), Array.from(d[k], v => (v == null || Number.isNaN(v)) ? null : v)];
        }""",
        [handle._impl.uuid, series],
    )
    if data is None:
        return np.zeros(0, complex)
    xs, ys = data
    return np.array([complex(x, y) for x, y in zip(xs, ys, strict=True) if y is not None])


def same_poles(got: np.ndarray, want: np.ndarray) -> bool:
    if got.size != want.size:
        return False
    got, want = np.sort_complex(got), np.sort_complex(want)
    return bool(np.all(np.abs(got - want) <= 1e-6 * np.maximum(1.0, np.abs(want))))


def x_poles(preset) -> np.ndarray:
    return nc.analyse(preset).channels["x"].z_eigenvalues


def test_the_pole_map_shows_the_new_poles_after_a_gain_change(dash, page):
    panel = dash.analysis
    first = dash.engine.configuration.preset
    before = x_poles(first)
    tab(page, "Analysis")
    assert wait_until(lambda: same_poles(chart_points(page, panel.poles, NOW), before)), chart_points(
        page, panel.poles, NOW)  # fmt: skip
    page.get_by_text(re.compile(r"x \(heading frame\): pole map, z-plane")).first.wait_for(timeout=PW_TIMEOUT)
    # a new position gain, typed in the Controller tab
    kp = first.controller.pid.gains("position", "x").kp
    new_kp = 2.0 * kp
    tab(page, "Controller")
    lab = page.locator("label").filter(has_text=re.compile(r"^pos x kp \(1/s²\)$")).first
    b = lab.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]").locator("input.mantine-NumberInput-input")
    b.first.click()
    b.first.press("Control+a")
    b.first.press_sequentially(f"{new_kp:g}")
    b.first.press("Enter")
    assert wait_until(lambda: dash.engine.configuration.preset.controller.pid.gains("position", "x").kp == new_kp)
    after = x_poles(dash.engine.configuration.preset)
    assert not same_poles(after, before)  # the gain moves the x channel's poles
    tab(page, "Analysis")
    assert wait_until(lambda: same_poles(chart_points(page, panel.poles, NOW), after)), chart_points(
        page, panel.poles, NOW)  # fmt: skip
    assert same_poles(chart_points(page, panel.poles, BEFORE), before)  # the previous configuration's, faded
    # the Controller tab's summary under the gains follows the same analysis
    assert wait_until(lambda: "PM" in dash.controller.summaries[("position", "x")].content)
