"""Browser tests: every control follows the engine's configuration (issue 12, app/bindings.py).

After a scenario event (a payload, a mass mismatch, a rotor failure), a rewind, or an edit in
another browser tab, each control shows the engine's value; an edit sends only its own field,
so it never undoes an event (the engine's configuration is checked); a full inertia keeps its
off-diagonal terms; user text is shown as text; numbers keep their significant digits.

One real server (viser on a free loopback port, a started Engine, the Dashboard) and one
headless Chromium (playwright from PyPI and Debian's ``chromium``; never
``playwright install``) serve the module; each test loads its preset into the engine. Every
wait is on page or engine state, never a fixed sleep.
"""

from __future__ import annotations

import contextlib
import re

import numpy as np
import pytest

import nrotor_core as nc
from browser import PRESETS, PW_TIMEOUT, chromium, open_page, serving, tab, visible, wait_until

#: simulated seconds of a demo can take longer than wall seconds on a loaded 2-core machine
SCENARIO_TIMEOUT = 90.0


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


@pytest.fixture(scope="module")
def dash(cf, tmp_path_factory):
    with serving(cf, tmp_path_factory.mktemp("nrotor-presets")) as d:
        yield d


@pytest.fixture(scope="module")
def browser():
    with chromium() as b:
        yield b


@pytest.fixture(scope="module")
def page(browser, dash):
    pg = open_page(browser, dash, toast=False)
    close_notifications(pg)
    yield pg
    pg.context.close()


def fly(dash, page, preset, speed=1.0):
    """Load ``preset`` into the engine (as the Presets tab does) and wait until the page shows its name."""
    dash.submitter.flush()
    dash.engine.load_preset(preset)
    dash.engine.set_speed(speed)
    if dash.engine.status != "running":
        dash.engine.resume()
    dash.ctx.sync_all()
    page.get_by_text(preset.name).first.wait_for(timeout=PW_TIMEOUT)
    n = preset.vehicle.n_rotors
    assert wait_until(lambda: len(dash.rotors.eff) == n and len(dash.controller.model_eff) == n)
    return dash.engine


# ------------------------------------------------------------------ page helpers
def close_notifications(page):
    """Close the notifications shown (viser's software-WebGL one covers part of the panel)."""
    notes = page.locator(".mantine-Notification-root")
    for i in range(notes.count()):
        with contextlib.suppress(Exception):  # it went away by itself, or the page was busy: nothing to close
            notes.nth(i).locator("button").first.click(force=True, timeout=5000)


def row(page, label):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$"))
    return lab.first.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]")


def box(page, label):
    """The number box of a slider or number input (a slider row has its box last)."""
    return row(page, label).locator("input:not([type='hidden'])").last


def shows(page, label, value, rel=1e-9):
    """Wait until the box of ``label`` shows ``value`` (within ``rel``); what it shows last."""

    def ok():
        try:
            return float(box(page, label).input_value()) == pytest.approx(value, rel=rel, abs=1e-15)
        except ValueError:
            return False

    assert wait_until(ok), (label, box(page, label).input_value(), value)
    return float(box(page, label).input_value())


def type_number(page, label, value):
    """Type ``value`` into the box of ``label`` as a user does and press Enter (a typed number
    applies on Enter or on leaving the box: app/typed_entry.py)."""
    b = box(page, label)
    b.focus()
    b.press("Control+a")
    b.press_sequentially(str(value))
    b.press("Enter")


def open_folder(page, title, label=None, *, inner=None):
    """Open the folder ``title`` unless what is in it is already visible: the control ``label``,
    or the title ``inner`` of a folder inside it."""
    inside = row(page, label) if label is not None else page.get_by_text(inner, exact=True).first
    if not inside.is_visible():
        page.get_by_text(title, exact=True).first.click()
    inside.wait_for(timeout=PW_TIMEOUT)


def button(page, name):
    page.get_by_role("button", name=name, exact=True).first.click()


def kp_x(eng):
    return eng.preset.controller.pid.position["x"].kp


# ------------------------------------------------------------------ scenario events show, edits keep them
def test_a_payload_shows_in_the_controls_and_a_gain_edit_keeps_it(dash, page):
    """The payload demo's pick-up (its release left out, so the payload stays while we look): the
    vehicle's mass box shows it, the controller's model keeps 32 g, and a gain typed afterwards
    leaves the payload on."""
    data = nc.load_preset(PRESETS / "demo_crazyflie_payload.yaml").to_dict()
    data["scenario"] = [e for e in data["scenario"] if e.get("add_mass", 0) > 0]  # {t: 3, add_mass: 0.010}
    eng = fly(dash, page, nc.preset_from_dict(data))
    tab(page, "Vehicle")
    assert wait_until(lambda: eng.preset.vehicle.mass == pytest.approx(0.042), SCENARIO_TIMEOUT)  # picked up at 3 s
    shows(page, "mass (kg)", 0.042)
    tab(page, "Controller")
    open_folder(page, "controller's model", "model mass (kg)")
    shows(page, "model mass (kg)", 0.032)  # the controller was not told
    type_number(page, "pos x kp (1/s²)", 9)
    assert wait_until(lambda: kp_x(eng) == 9.0)
    assert dash.submitter.flush()
    assert eng.preset.vehicle.mass == pytest.approx(0.042)  # the payload is still on
    assert eng.preset.vehicle_for_controller.mass == pytest.approx(0.032)
    tab(page, "Vehicle")
    shows(page, "mass (kg)", 0.042)


def test_a_mass_mismatch_and_an_lqr_event_survive_edits_of_other_fields(dash, page):
    """The mass-mismatch demo, plus an LQR event: the model mass (2 s), z ki (8 s) and the LQR z
    weights (1 s) show in their boxes; editing pos x kp and the LQR z R leaves all three in force."""
    demo = nc.load_preset(PRESETS / "demo_crazyflie_mass_mismatch.yaml")
    data = demo.to_dict()
    data["scenario"].insert(0, {"t": 1.0, "controller": {"lqr": {"z": {"Q": [2.0, 0.05, 4.0]}}}})
    eng = fly(dash, page, nc.preset_from_dict(data))
    tab(page, "Controller")
    open_folder(page, "controller's model", "model mass (kg)")
    assert wait_until(lambda: eng.preset.controller.pid.position["z"].ki == 24.0, SCENARIO_TIMEOUT)
    shows(page, "model mass (kg)", 0.027)
    shows(page, "pos z ki (1/s³)", 24.0)
    open_folder(page, "LQR weights", inner="LQR z")
    open_folder(page, "LQR z", "z Q p_z (1/m²)")
    shows(page, "z Q p_z (1/m²)", 2.0)
    shows(page, "z Q ∫p_z (1/(m² s²))", 4.0)
    type_number(page, "z R (1/N²)", 0.05)
    assert wait_until(lambda: eng.preset.controller.lqr.z.R == 0.05)
    type_number(page, "pos x kp (1/s²)", 8)
    assert wait_until(lambda: kp_x(eng) == 8.0)
    assert dash.submitter.flush()
    c = eng.preset.controller
    assert c.model == {"mass": 0.027} and c.pid.position["z"].ki == 24.0
    assert c.lqr.z.Q == (2.0, 0.05, 4.0) and c.lqr.z.integral  # editing R did not send the old weights back


def test_hexa_failure_editing_the_models_rotor_2_keeps_rotor_1_failed(dash, page):
    """presets/demo_hexa_rotor_failure.yaml: rotor 1 fails at 3 s, the controller learns of it at
    3.15 s. The controls show both; the model's rotor 2 edited afterwards leaves rotor 1 at 0."""
    demo = nc.load_preset(PRESETS / "demo_hexa_rotor_failure.yaml")
    eng = fly(dash, page, demo)
    assert wait_until(lambda: "efficiency" in eng.preset.controller.model, SCENARIO_TIMEOUT)
    tab(page, "Rotors")
    assert wait_until(lambda: page.get_by_role("checkbox", name="rotor 1 failed (-)").is_checked())
    tab(page, "Controller")
    open_folder(page, "controller's model", "model rotor 2 efficiency (-)")
    shows(page, "model rotor 1 efficiency (-)", 0.0)
    type_number(page, "model rotor 2 efficiency (-)", 0.9)
    assert wait_until(lambda: eng.preset.controller.model["efficiency"][1] == 0.9)
    assert dash.submitter.flush()
    assert eng.preset.controller.model["efficiency"] == [0.0, 0.9, 1.0, 1.0, 1.0, 1.0]
    assert eng.preset.vehicle.rotors[0].efficiency == 0.0
    shows(page, "model rotor 1 efficiency (-)", 0.0)


def test_play_from_start_shows_the_presets_gain_again(dash, page):
    demo = nc.load_preset(PRESETS / "demo_crazyflie_payload.yaml")
    eng = fly(dash, page, demo)
    tab(page, "Controller")
    type_number(page, "pos x kp (1/s²)", 7)
    assert wait_until(lambda: kp_x(eng) == 7.0)
    shows(page, "pos x kp (1/s²)", 7.0)
    tab(page, "Scenario")
    button(page, "play from start")
    assert wait_until(lambda: kp_x(eng) == demo.controller.pid.position["x"].kp)  # rewound
    tab(page, "Controller")
    shows(page, "pos x kp (1/s²)", demo.controller.pid.position["x"].kp)


def test_an_edit_in_one_tab_shows_in_the_other_within_a_second(dash, page, browser, cf):
    eng = fly(dash, page, cf)
    other = open_page(browser, dash, width=900, height=560, toast=False)
    try:
        tab(page, "Controller")
        tab(other, "Controller")
        type_number(page, "pos x ki (1/s³)", 2)
        assert wait_until(lambda: eng.preset.controller.pid.position["x"].ki == 2.0)
        assert wait_until(lambda: box(other, "pos x ki (1/s³)").input_value() == "2", timeout=1.0)
        # a change that came from neither tab (a script, a scenario) reaches both
        eng.submit({"controller": {"pid": {"position": {"x": {"kd": 3.5}}}}}).wait(5.0)
        assert wait_until(lambda: box(other, "pos x kd (1/s)").input_value() == "3.5", timeout=1.0)
        assert wait_until(lambda: box(page, "pos x kd (1/s)").input_value() == "3.5", timeout=1.0)
    finally:
        other.context.close()


# ------------------------------------------------------------------ inertia: full matrix, digits
def test_a_full_inertia_keeps_its_off_diagonal_terms_and_shows_four_digits(dash, page, cf):
    """Jx of 16.57e-6 kg m² (the Crazyflie's measured value) and off-diagonal terms: the box shows
    0.00001657, and moving the Jx slider changes Jx only, in the vehicle and in the model it pins."""
    J = [[1.657e-5, 1.0e-6, 0.0], [1.0e-6, 1.666e-5, 0.0], [0.0, 0.0, 2.926e-5]]
    data = cf.to_dict()
    data["name"] = "Crazyflie with a full inertia"
    data["vehicle"]["inertia"] = J
    eng = fly(dash, page, nc.preset_from_dict(data))
    tab(page, "Vehicle")
    assert shows(page, "Jx (kg m²)", 1.657e-5, rel=1e-4) == 1.657e-5  # not 0.0000166, not 0.00001
    # ... and all of it is seen: the box beside the slider is wide enough for its ten characters
    assert box(page, "Jx (kg m²)").evaluate("e => e.scrollWidth <= e.clientWidth + 1"), "the value is cut off"
    visible(page, "The inertia is a full matrix")
    thumb = row(page, "Jx (kg m²)").locator(".mantine-Slider-thumb").first
    thumb.focus()
    thumb.press("ArrowRight")  # one step up, as a user nudges a slider
    assert wait_until(lambda: eng.preset.vehicle.inertia[0, 0] != J[0][0])
    assert dash.submitter.flush()
    got = eng.preset.vehicle.inertia
    assert got[0, 0] > J[0][0]
    np.testing.assert_array_equal(got[[0, 1, 2, 2], [1, 0, 0, 1]], [1.0e-6, 1.0e-6, 0.0, 0.0])
    assert got[1, 1] == J[1][1] and got[2, 2] == J[2][2]
    np.testing.assert_array_equal(eng.preset.vehicle_for_controller.inertia, np.array(J))  # the model keeps the old J
    shows(page, "Jx (kg m²)", got[0, 0], rel=1e-4)


# ------------------------------------------------------------------ user text as text
MARKUP_NAME = "**bold** <img src=nrotor-name> [link](http://example.invalid/name)"
MARKUP_TEXT = (
    "<strong>strong</strong> ![pic](http://example.invalid/p.png) <a href='http://example.invalid/a'>anchor</a> _it_"
)


def test_markup_in_a_presets_name_and_description_is_shown_as_text(dash, page, cf):
    """A student uploads a preset whose name and description hold Markdown and HTML: the header
    (shared by every tab) shows them literally; no image, link or emphasis is made of them."""
    data = cf.to_dict()
    data["name"], data["description"] = MARKUP_NAME, MARKUP_TEXT
    yaml = nc.dump_preset(nc.preset_from_dict(data)).encode()
    tab(page, "Presets")
    page.locator("input[type=file]").set_input_files(
        files=[{"name": "markup.yaml", "mimeType": "application/x-yaml", "buffer": yaml}])  # fmt: skip
    assert wait_until(lambda: dash.engine.preset.name == MARKUP_NAME)
    header = page.locator("h4", has_text=MARKUP_NAME).first  # literally, asterisks and brackets
    header.wait_for(timeout=PW_TIMEOUT)
    block = header.locator("xpath=..")
    block.get_by_text(MARKUP_TEXT).wait_for(timeout=PW_TIMEOUT)
    assert block.locator("img, a, strong, b, em, i").count() == 0, block.inner_html()
    assert page.locator("img[src*='nrotor-name'], img[src*='example.invalid']").count() == 0  # nowhere
    fly(dash, page, cf)


# ------------------------------------------------------------------ trim follows, crash is said
def test_a_rotor_failure_updates_the_trim_at_once_and_the_crash_is_said(dash, page, cf):
    eng = fly(dash, page, cf)
    tab(page, "Rotors")
    visible(page, r"Trim \(eq\. 4\.1\): can hover")
    page.get_by_role("checkbox", name="rotor 2 failed (-)").check()
    assert wait_until(lambda: eng.preset.vehicle.rotors[1].efficiency == 0.0)
    visible(page, r"Trim \(eq\. 4\.1\): cannot hover")  # a quad cannot hover on three rotors
    assert wait_until(lambda: eng.status == "crashed", SCENARIO_TIMEOUT)
    visible(page, r"The vehicle has crashed at t = [\d.]+ s")
    page.locator(".mantine-Notification-root", has_text="The vehicle has crashed").first.wait_for(timeout=PW_TIMEOUT)
    tab(page, "Sim")
    button(page, "reset")
    assert wait_until(lambda: eng.status != "crashed")
    assert wait_until(lambda: not dash.rotors.crash_md.visible)
    fly(dash, page, cf)


# ------------------------------------------------------------------ units: one notation
def test_every_label_writes_units_in_one_notation(dash, page, cf):
    fly(dash, page, cf)
    labels = [h.label for h in dash.server.gui._gui_input_handle_from_uuid.values() if getattr(h, "label", None)]
    assert len(labels) > 80
    assert [lab for lab in labels if re.search(r"\^|sqrt\(", lab)] == []
    tab(page, "Estimation")
    visible(page, re.escape("process noise Q (m/s²)"))
    tab(page, "Vehicle")
    visible(page, re.escape("body drag x (N s²/m²)"))
