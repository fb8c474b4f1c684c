"""Browser tests: the vehicle designer of the Vehicle tab (issue 14, app/panels/designer.py).

A user moves a rotor by typing its x: the report (M_layout of eq. 2.17, its rank, the trim of
eq. 4.1 and its margin) and the flying vehicle follow, the 3D vehicle included; a layout of rank
< 4 names what it is missing and is not flown. The expected numbers come from the equations:
M_layout's torque rows are y_i, -x_i and c_i (eq. 2.17), and the trim of a symmetric quad is
m g / 4 on each rotor.
"""

from __future__ import annotations

import contextlib
import re

import numpy as np
import pytest

import nrotor_core as nc
from browser import PRESETS, PW_TIMEOUT, chromium, open_page, serving, tab, wait_until
from nrotor_core.describe import number_text
from nrotor_core.userpresets import user_preset_dir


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
        pg = open_page(b, dash, toast=False)
        yield pg
        pg.context.close()


def row(page, label):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$"))
    return lab.first.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]")


def type_number(page, label, value):
    box = row(page, label).locator("input:not([type='hidden'])").last
    box.focus()
    box.press("Control+a")
    box.press_sequentially(str(value))
    box.press("Enter")


def open_designer(page):
    tab(page, "Vehicle")
    if not page.get_by_role("button", name="add rotor").first.is_visible():
        page.get_by_text("vehicle designer", exact=True).first.click()
    page.get_by_role("button", name="add rotor").first.wait_for(timeout=PW_TIMEOUT)


def report_text(dash) -> str:
    return dash.designer.report.content


def test_moving_a_rotor_updates_the_report_and_flies(dash, page, cf):
    open_designer(page)
    eng = dash.engine
    v = cf.vehicle
    assert "rank 4 of 4" in report_text(dash)
    page.get_by_text("rank 4 of 4").first.wait_for(timeout=PW_TIMEOUT)
    signature = dash.scene.signature
    # rotor 1 moves out along x, as a user types it
    x_new = 2.0 * v.rotors[0].x
    type_number(page, "x (m)", x_new)
    assert wait_until(lambda: eng.preset.vehicle.rotors[0].x == pytest.approx(x_new))
    moved = eng.preset.vehicle
    # the report shows M_layout's tau_y row -x_i (eq. 2.17) for the moved rotor ...
    assert wait_until(lambda: f"| tau_y | {number_text(-x_new)} |" in report_text(dash)), report_text(dash)
    # ... and the trim of eq. 4.1 for the new layout (it is no longer m g / 4 each)
    t = nc.trim(moved)
    assert not np.allclose(t.thrusts, v.weight / 4)
    assert f"margin {number_text(t.margin)} N" in report_text(dash)
    page.get_by_text(re.compile(r"margin " + re.escape(number_text(t.margin)))).first.wait_for(timeout=PW_TIMEOUT)
    # the controller was told (its model has no per-rotor override left) and the 3D vehicle follows
    assert "rotors" not in eng.preset.to_dict()["controller"]["model"]
    assert wait_until(lambda: dash.scene.signature != signature)
    with contextlib.suppress(Exception):
        page.get_by_role("button", name="start again from the flying vehicle").first.click()


def test_a_layout_of_rank_below_4_says_what_is_missing_and_does_not_fly(dash, page, cf):
    open_designer(page)
    eng = dash.engine
    eng.load_preset(cf)
    assert wait_until(lambda: eng.preset.vehicle.n_rotors == 4 and eng.status == "running")
    page.get_by_role("button", name="start again from the flying vehicle").first.click()
    # three rotors cannot give f_total and three independent torques
    page.get_by_role("button", name="remove this rotor").first.click()
    assert wait_until(lambda: "rank 3 of 4" in report_text(dash)), report_text(dash)
    page.get_by_text("missing:").first.wait_for(timeout=PW_TIMEOUT)
    page.get_by_role("button", name="fly this design").first.click()
    page.get_by_text("Not flown").first.wait_for(timeout=PW_TIMEOUT)
    assert eng.preset.vehicle.n_rotors == 4 and eng.status == "running"


def test_a_design_is_drawn_from_the_top_and_saved_as_a_preset(dash, page):
    open_designer(page)
    page.get_by_role("button", name="start again from the flying vehicle").first.click()
    page.get_by_role("button", name="add rotor").first.click()
    d = dash.designer
    assert wait_until(lambda: len(d.draft) == 5)
    x, plus, minus, sel = (np.asarray(a, dtype=float) for a in d.top.data)
    assert len(x) == 5 and np.all(np.diff(x) >= 0)  # uPlot needs x sorted
    # every rotor drawn once, at its (x, y), coloured by the sign of c
    ys = np.where(np.isfinite(plus), plus, minus)
    want = sorted((r["x"], r["y"]) for r in d.draft)
    np.testing.assert_allclose(np.column_stack([x, ys]), want)
    assert np.isfinite(sel).sum() == 1  # the new rotor is the selected one
    # 'fly each edit': the flight restarts with five rotors, and the 3D vehicle has five
    assert wait_until(lambda: dash.engine.preset.vehicle.n_rotors == 5)
    assert wait_until(lambda: dash.scene.colours is not None and len(dash.scene.colours) == 5)
    name = "my five rotor design"
    type_text = row(page, "save design as (name)").locator("input").first
    type_text.fill(name)
    page.get_by_role("button", name="save design").first.click()
    page.get_by_text(re.compile("Saved the design")).first.wait_for(timeout=PW_TIMEOUT)
    found = [p for p in user_preset_dir().glob("*.yaml") if nc.load_preset(p).name == name]
    assert len(found) == 1 and nc.load_preset(found[0]).vehicle.n_rotors == 5
