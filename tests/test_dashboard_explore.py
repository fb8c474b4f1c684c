"""Browser tests: the Explore tab's rotations and allocation explorers (issue 14, app/panels/explore.py).

A student types angles and sees what sec. 2.3 says: rotations about different axes do not
commute, one about a single axis does; at pitch 90 deg roll and yaw turn about one line and
T^-1 (eq. 2.13) does not exist; the frames I, A1, A2, B appear in the 3D scene turned as eq. 2.2
says. For the smiley octo (Figure 2.8) the hover thrusts of the pseudo-inverse break rotor limits
(sec. 4.3.1) while a solution within them exists, and a thrust beyond the rotors' sum has none.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import nrotor_core as nc
from browser import PRESETS, PW_TIMEOUT, chromium, open_page, serving, tab, wait_until
from nrotor_core.describe import number_text
from nrotor_core.rotation import quaternion_to_rotation, rotation_matrix


@pytest.fixture(scope="module")
def dash(tmp_path_factory):
    with serving(nc.load_preset(PRESETS / "crazyflie2.yaml"), tmp_path_factory.mktemp("nrotor-presets")) as d:
        yield d


@pytest.fixture(scope="module")
def page(dash):
    with chromium() as b:
        pg = open_page(b, dash, toast=False)
        tab(pg, "Explore")
        yield pg
        pg.context.close()


def type_into(page, label, value):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$"))
    box = (
        lab.first.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]")
        .locator("input:not([type='hidden'])")
        .last
    )
    box.focus()
    box.press("Control+a")
    box.press_sequentially(str(value))
    box.press("Enter")


def test_rotations_do_not_commute_and_lock_at_pitch_90(dash, page):
    ex = dash.explore
    for label, value in (("roll (deg)", 30), ("pitch (deg)", 20), ("yaw (deg)", 40)):
        type_into(page, label, value)
    page.get_by_text("not zero: rotations do not commute").first.wait_for(timeout=PW_TIMEOUT)
    # only a yaw: the two orders agree
    for label, value in (("roll (deg)", 0), ("pitch (deg)", 0)):
        type_into(page, label, value)
    page.get_by_text("zero: these angles commute").first.wait_for(timeout=PW_TIMEOUT)
    # pitch 90 deg: gimbal lock, no T^-1
    type_into(page, "roll (deg)", 10)
    type_into(page, "pitch (deg)", 90)
    page.get_by_text(re.compile("roll and yaw turn about the same line")).first.wait_for(timeout=PW_TIMEOUT)
    assert "det T = cos(pitch) = 0 " in ex.rotation_md.content.replace("\n", " ")
    assert "none:" in ex.rotation_md.content


def test_the_frames_of_figure_2_6_are_drawn_turned_as_eq_2_2(dash, page):
    ex = dash.explore
    for label, value in (("roll (deg)", 30), ("pitch (deg)", 20), ("yaw (deg)", 40)):
        type_into(page, label, value)
    page.get_by_role("checkbox", name=re.compile("show frames")).first.check()
    assert wait_until(lambda: ex._frames is not None and all(f.visible for f in ex._frames))
    r, p, y = np.radians([30.0, 20.0, 40.0])
    want = {
        "I": np.eye(3),
        "A1": rotation_matrix((0.0, 0.0, y)),
        "A2": rotation_matrix((0.0, p, y)),
        "B": rotation_matrix((r, p, y)),
    }  # (I)R(F): each frame's axes in inertial coordinates
    assert wait_until(lambda: all(np.allclose(quaternion_to_rotation(np.array(f.wxyz)), want[n], atol=1e-9)
                                  for f, n in zip(ex._frames, ("I", "A1", "A2", "B"), strict=False)))  # fmt: skip


def test_allocation_on_the_smiley_octo_shows_the_pseudo_inverse_breaking_limits(dash, page):
    smiley = nc.load_preset(PRESETS / "smiley_octo.yaml")
    dash.engine.load_preset(smiley)
    assert wait_until(lambda: dash.engine.preset.vehicle.n_rotors == 8)
    page.get_by_text("allocation (2.6.5)", exact=True).first.click()
    page.get_by_text("The pseudo-inverse breaks the limits").first.wait_for(timeout=PW_TIMEOUT)
    v = smiley.vehicle
    # the hover wrench of eq. 4.1 and the least-norm thrusts M^+ w: some exceed their rotor's maximum
    w = np.array([v.weight, 0.0, 0.0, 0.0])
    f = np.linalg.pinv(nc.layout_matrix(v)) @ w
    over = [i + 1 for i, rot in enumerate(v.rotors) if f[i] > rot.thrust_max + 1e-9]
    assert over and all(f"rotor {i}" in dash.explore.allocation_md.content for i in over)
    assert "within the thrust limits: yes" in dash.explore.allocation_md.content
    # Figure 2.8's letters: a is rotors 1 and 2's y, b is rotor 2's x
    assert f"a = {number_text(v.rotors[0].y)} m" in dash.explore.allocation_md.content
    # more thrust than all rotors together can give: no solution, and the nearest attainable
    type_into(page, "f_total (N)", round(1.5 * sum(rot.thrust_max for rot in v.rotors), 3))
    page.get_by_text("no solution").first.wait_for(timeout=PW_TIMEOUT)


def test_the_euler_angle_replay_parts_from_the_flight_at_the_lock(dash, page):
    """2.6.3 f: the flip with a little yaw; eq. 2.15 cannot follow it through pitch 90 deg."""
    flip = nc.load_preset(PRESETS / "discussion" / "crazyflie_flip_with_yaw.yaml")
    dash.engine.load_preset(flip)
    assert wait_until(lambda: dash.engine.preset.name == flip.name)
    page.get_by_text("Euler-angle equations (2.6.3 f)", exact=True).first.click()
    type_into(page, "replay duration (s)", 3)
    page.get_by_role("button", name="fly and replay").first.click()
    page.get_by_text(re.compile("parts from the flight at t = ")).first.wait_for(timeout=3 * PW_TIMEOUT)
    _t, pitch, replayed, apart = (np.asarray(a, dtype=float) for a in dash.explore.replay_chart.data)
    k = int(np.flatnonzero(apart > 1.0)[0])  # where the two attitudes part
    assert abs(pitch[k]) > 80.0  # at the lock ...
    assert np.isfinite(pitch).all() and not np.isfinite(replayed[-1])  # ... the flight flies on, the replay stops
