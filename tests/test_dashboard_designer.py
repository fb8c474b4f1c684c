"""Browser tests: the vehicle designer of the Vehicle tab (issue 14, app/panels/designer.py).

A user moves a rotor by typing its x, or by dragging its disc in the 3D view: the report (M_layout of eq. 2.17, its rank, the trim of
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
from app.camera import project
from browser import (
    PRESETS,
    PW_TIMEOUT,
    TWO_FRAMES,
    VISIBLE_CANVAS,
    ask_for_a_report,
    camera_reports,
    chromium,
    close_notifications,
    open_page,
    serving,
    tab,
    wait_until,
)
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


def hovering_still(cf):
    """``cf`` with a constant reference at its start: the vehicle hovers in one place."""
    data = cf.to_dict()
    p = cf.simulation.position
    data["reference"] = {c: {"type": "constant", "value": float(v)} for c, v in zip("xyz", p, strict=True)}
    data["reference"]["yaw"] = {"type": "constant", "value": 0.0}
    return nc.preset_from_dict(data)


def test_dragging_a_rotor_in_the_3d_view_moves_it_and_the_report_follows(dash, page, cf):
    """What a user does: 'drag rotors in the 3D view' on, then a left drag of rotor 1's disc. The
    rotor ends under the pointer (in the plane of the rotors), the report shows the new layout's
    M_layout row and trim (eqs. 2.17, 4.1), the vehicle flies it and the 3D vehicle is rebuilt."""
    from nrotor_core.rotation import quaternion_to_rotation

    eng = dash.engine
    eng.load_preset(hovering_still(cf))
    assert wait_until(lambda: np.linalg.norm(eng.snapshot().state[3:6]) < 1e-3 and eng.snapshot().t > 1.0)
    open_designer(page)
    page.get_by_role("button", name="start again from the flying vehicle").first.click()
    page.get_by_role("checkbox", name="drag rotors in the 3D view (-)").check()
    assert wait_until(lambda: dash.designer.drag.value and dash.scene.rotors._impl.drag_cb)  # the discs answer
    page.evaluate(TWO_FRAMES)  # (the binding reached the page before the pointer does)
    (view,) = dash._tab_views()
    reports = camera_reports(view)
    signature, before = dash.scene.signature, eng.preset.vehicle

    seen_at = {}  # the camera, canvas and pose the user dragged in (the view re-frames after a new layout)

    def on_screen(body_point):  # pixel of a body-frame point (from the CoG) in the page, in that view
        snap, m, rect = seen_at["snap"], seen_at["camera"], seen_at["canvas"]
        world = snap.state[:3] + quaternion_to_rotation(snap.quaternion) @ body_point
        u, v, _ = project(world, m.position, m.look_at, m.fov, m.image_width, m.image_height)
        return np.array([rect["x"] + u, rect["y"] + v])

    seen = {}

    def camera_at_rest():  # two reports in a row from the same place (framing after the load has eased)
        ask_for_a_report(page)
        m = reports.get("last")
        here = None if m is None else tuple(np.round(m.position, 6))
        at_rest, seen["last"] = here is not None and here == seen.get("last"), here
        return at_rest

    assert wait_until(camera_at_rest, every=0.3)
    seen_at.update(snap=eng.snapshot(), camera=reports["last"], canvas=page.evaluate(VISIBLE_CANVAS))
    disc = np.asarray(dash.scene._rotor_pos[0], dtype=float)  # rotor 1's disc centre (body frame)
    start, centre = on_screen(disc), on_screen(disc * [0.0, 0.0, 1.0])
    outward = (start - centre) / np.linalg.norm(start - centre)
    end = start + 40.0 * outward  # 40 px further out along its arm, as a user drags it

    def moved():
        return eng.preset.vehicle.rotors[0].x != before.rotors[0].x

    for _attempt in range(3):  # as a user tries again when a drag did not take (the page was still busy)
        assert wait_until(lambda: dash.scene.rotors._impl.drag_cb)  # the discs answer a drag
        close_notifications(page)  # (earlier messages lie over the 3D view, where the vehicle is)
        hit = page.evaluate("([x, y]) => document.elementFromPoint(x, y)?.tagName", list(start))
        assert hit == "CANVAS", f"{hit} covers rotor 1 at {start}"
        page.mouse.move(*start)
        page.mouse.down()
        for k in range(1, 11):
            page.mouse.move(*(start + (end - start) * k / 10))
        page.mouse.up()
        if wait_until(moved, timeout=10.0):
            break
    # released: the edit flies, the rotor where the pointer let go of it
    assert moved(), dash.designer.status.content
    moved = eng.preset.vehicle
    r0 = moved.rotors[0]
    assert np.hypot(r0.x, r0.y) > np.hypot(before.rotors[0].x, before.rotors[0].y)  # further out
    landed = on_screen(np.array([r0.x - moved.cog_offset[0], r0.y - moved.cog_offset[1], disc[2]]))
    assert np.linalg.norm(landed - end) < 6.0, (landed, end)  # under the pointer (a few px)
    assert [(r.x, r.y) for r in moved.rotors[1:]] == [(r.x, r.y) for r in before.rotors[1:]]
    # the report: M_layout's tau_y row is -x_i (eq. 2.17) and the trim of eq. 4.1 is the new layout's
    assert wait_until(lambda: f"| tau_y | {number_text(-r0.x)} |" in report_text(dash)), report_text(dash)
    t = nc.trim(moved)
    assert "rank 4 of 4" in report_text(dash) and f"margin {number_text(t.margin)} N" in report_text(dash)
    page.get_by_text(re.compile(r"margin " + re.escape(number_text(t.margin)))).first.wait_for(timeout=PW_TIMEOUT)
    assert wait_until(lambda: dash.scene.signature != signature)  # the 3D vehicle rebuilt with it
    page.get_by_role("checkbox", name="drag rotors in the 3D view (-)").uncheck()
