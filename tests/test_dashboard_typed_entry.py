"""Browser test: a typed number applies explicitly, on Enter or on leaving the box (issue 13).

viser's client sends a number box at every key; app/typed_entry.py holds the text in the
page until Enter or focus leaves. Typing "25" into the "pos x kp" box of the Controller
tab must apply 25 only, and only on Enter: the engine's configuration is read before and
after, and every value the server received from the page for that control is recorded.

"Not yet sent" is checked without waiting for time to pass: after the keys, the page clicks
a button of the test's own (a dispatched click, the focus stays in the box) and the server
sees the click; the page's messages arrive in order, so any value sent for the box would
have arrived before it. What is typed before Enter reaches the previews (the Tuning tab's
ghost response) as candidates, never applied.
"""

from __future__ import annotations

import re
import threading

import pytest

import nrotor_core as nc
from browser import PRESETS, PW_TIMEOUT, chromium, open_page, serving, tab, wait_until

LABEL = "pos x kp (1/s²)"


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


def box(page, label):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$")).first
    return lab.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]").locator(
        "input.mantine-NumberInput-input").first  # fmt: skip


def change(value):
    return {"controller": {"pid": {"position": {"x": {"kp": value}}}}}


def kp(dash) -> float:
    return dash.engine.configuration.preset.controller.pid.gains("position", "x").kp


class Barrier:
    """A button of the test's own: :meth:`pass_through` clicks it in the page without moving the
    focus and returns once the server has seen that click."""

    def __init__(self, dash, page):
        self.page = page
        self.seen = threading.Event()
        self.button = dash.server.gui.add_button("test barrier")
        self.button.on_click(lambda _e: self.seen.set())
        page.get_by_role("button", name="test barrier").wait_for(timeout=PW_TIMEOUT)

    def pass_through(self):
        self.seen.clear()
        self.page.get_by_role("button", name="test barrier").dispatch_event("click")
        assert self.seen.wait(PW_TIMEOUT), "the server never saw the barrier's click"


def test_typing_25_applies_25_only_and_only_on_enter(dash, page):
    handle = dash.controller.pid[("position", "x", "kp")]
    received, candidates = [], []
    handle.on_update(lambda e: received.append(float(handle.value)) if e.client is not None else None)
    dash.ctx.bindings.add_preview(lambda change, h: candidates.append(change) if h is handle else None)
    tab(page, "Controller")
    barrier = Barrier(dash, page)
    before = kp(dash)
    assert before not in (2.0, 25.0, 30.0)
    b = box(page, LABEL)
    b.click()
    b.press("Control+a")
    b.press_sequentially("25")
    assert b.input_value() == "25"  # the page shows what was typed
    barrier.pass_through()
    assert received == [] and kp(dash) == before  # nothing sent, nothing applied
    # ... but each candidate reached the previews (the Tuning tab's ghost), the last one 25
    assert candidates == [change(2.0), change(25.0)]
    assert page.locator("label", has_text="typed candidate").first.is_hidden()  # the channel is not shown
    b.press("Enter")
    assert wait_until(lambda: kp(dash) == 25.0), kp(dash)
    # (the test's own callback is a plain one: viser runs it in its thread pool, maybe after the apply)
    assert wait_until(lambda: received == [25.0]), received
    # leaving the box applies too
    b.press("Control+a")
    b.press_sequentially("30")
    barrier.pass_through()
    assert received == [25.0] and kp(dash) == 25.0
    b.blur()
    assert wait_until(lambda: kp(dash) == 30.0), kp(dash)
    assert wait_until(lambda: received == [25.0, 30.0]), received
    # a number with decimals over an integer (react-number-format once misread it as one key's edit)
    b.click()
    b.press("Control+a")
    b.press_sequentially("7.25")
    b.press("Enter")
    assert wait_until(lambda: kp(dash) == 7.25), kp(dash)
    assert wait_until(lambda: received == [25.0, 30.0, 7.25]), received


def test_a_slider_drag_still_applies_continuously(dash, page):
    """Keys on the slider itself (not its box) apply at once: the held-back typing is the box's only."""
    tab(page, "Controller")
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(LABEL) + "$")).first
    thumb = lab.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]").locator("[role=slider]").first
    start = kp(dash)
    thumb.focus()
    thumb.press("ArrowRight")
    assert wait_until(lambda: kp(dash) > start), (start, kp(dash))
