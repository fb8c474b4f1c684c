"""What the browser tests share: Chromium and playwright, the real dashboard server, a page on it.

Needs ``playwright`` (pip) and a Chromium (never ``playwright install``): the one named by
``NROTOR_CHROMIUM`` if set, else the first of ``chromium``, ``chromium-browser`` and
``google-chrome`` on the ``PATH``. The README's test command installs playwright and Debian's
``chromium``; without them importing this module fails, so no browser test is ever skipped.
Every wait here is on page state, never a fixed sleep.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil

from servers import PRESETS, TIMEOUT, serving, wait_until  # noqa: F401 - re-exported for the browser tests

#: Looked up on the PATH in this order when NROTOR_CHROMIUM is not set.
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
INSTALL_HINT = (
    "install Debian's chromium (apt-get install -y chromium), put one of "
    f"{', '.join(CHROMIUM_NAMES)} on the PATH, or set NROTOR_CHROMIUM to a Chromium executable"
)


def find_chromium(environ=os.environ) -> tuple[str | None, str]:
    """The Chromium to drive, ``(path, "")``, or ``(None, why not)``."""
    named = environ.get("NROTOR_CHROMIUM")
    if named:
        path = shutil.which(named, path=environ.get("PATH"))  # a path, or a name on the PATH
        return (path, "") if path else (None, f"NROTOR_CHROMIUM={named!r} is not an executable")
    for name in CHROMIUM_NAMES:
        path = shutil.which(name, path=environ.get("PATH"))
        if path:
            return path, ""
    return None, f"no {', '.join(CHROMIUM_NAMES)} on the PATH and NROTOR_CHROMIUM is not set"


CHROMIUM, _no_chromium = find_chromium()
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]  # fmt: skip
PW_TIMEOUT = int(TIMEOUT * 1000)  # playwright takes milliseconds

try:
    from playwright.sync_api import sync_playwright
except ImportError:  # pragma: no cover - depends on the machine
    sync_playwright = None

_missing = "playwright is not installed (pip install playwright)" if sync_playwright is None else (
    f"{_no_chromium}; {INSTALL_HINT}" if CHROMIUM is None else "")  # fmt: skip
if _missing:  # never skip: the test command installs both (README)
    raise ImportError(f"the browser tests need playwright and a Chromium: {_missing}")


@contextlib.contextmanager
def chromium():
    """A headless :data:`CHROMIUM` driven by playwright."""
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        try:
            yield b
        finally:
            b.close()


#: True where viser's client shows its "Software WebGL rendering detected" notification: the
#: same check as viser/client/src/BrowserWarning.tsx (the WebGL renderer is a software one).
_SOFTWARE_WEBGL = """() => {
    const gl = document.createElement('canvas').getContext('webgl2')
        || document.createElement('canvas').getContext('webgl');
    const info = gl && gl.getExtension('WEBGL_debug_renderer_info');
    const r = info ? String(gl.getParameter(info.UNMASKED_RENDERER_WEBGL)).toLowerCase() : '';
    return ['swiftshader', 'llvmpipe', 'softpipe', 'software'].some(s => r.includes(s));
}"""


def dismiss_webgl_toast(page):
    """Close the software-WebGL notification, which covers part of the panel, where it is shown."""
    if not page.evaluate(_SOFTWARE_WEBGL):
        return  # a GPU renders: viser shows no such notification
    toast = page.locator(".mantine-Notification-root", has_text="Software WebGL").first
    toast.wait_for(timeout=PW_TIMEOUT)
    toast.locator("button").dispatch_event("click", timeout=PW_TIMEOUT)  # no pointer: the 3D view may be busy
    toast.wait_for(state="hidden", timeout=PW_TIMEOUT)


def close_notifications(page):
    """Close every notification on the page (their close buttons, as a user clears them), and
    return once none is left: they lie over the 3D view's upper middle. (Polled: one that is
    still closing has no button, and a new one may arrive meanwhile.)"""
    page.wait_for_function(
        """() => {
            document.querySelectorAll('.mantine-Notification-root button').forEach(b => b.click());
            return !document.querySelector('.mantine-Notification-root');
        }""",
        timeout=PW_TIMEOUT,
        polling=100,
    )


def open_page(browser, dash, width=1100, height=700, toast=True, **context):
    """A page on ``dash``, connected and showing its preset's name.

    Small viewports: every frame is rendered in software (SwiftShader) on the CPU.
    """
    ctx = browser.new_context(viewport={"width": width, "height": height}, **context)
    page = ctx.new_page()
    page.goto(f"http://127.0.0.1:{dash.server.get_port()}/")
    page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=PW_TIMEOUT)
    page.get_by_text(dash.engine.preset.name).first.wait_for(timeout=PW_TIMEOUT)
    if toast:
        dismiss_webgl_toast(page)
    return page


#: Resolves after the page has painted twice: what the last change mounted is committed to the
#: page and its effects have run.
TWO_FRAMES = "() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(true))))"


def tab(page, name):
    """Select the tab ``name``; return once it is selected and the page has painted its pane.

    Typing into a pane before it is painted can be lost. The pane's content is not waited on:
    the plot panel's tabs have none in the page's DOM.
    """
    t = page.get_by_role("tab", name=name, exact=True)
    if t.get_attribute("aria-selected") != "true":
        t.click()
    selected = "t => t.getAttribute('aria-selected') === 'true'"
    page.wait_for_function(selected, arg=t.element_handle(), timeout=PW_TIMEOUT)
    page.evaluate(TWO_FRAMES)


def visible(page, pattern):
    page.get_by_text(re.compile(pattern)).first.wait_for(timeout=PW_TIMEOUT)


# ------------------------------------------------------------------ what the 3D view shows
VISIBLE_CANVAS = """() => {
    const area = el => el.clientWidth * el.clientHeight;
    const c = [...document.querySelectorAll('canvas')].sort((a, b) => area(b) - area(a))[0];
    const r = c.getBoundingClientRect(), y = r.y + r.height / 2;
    const is3d = el => !!el && el.tagName === 'CANVAS' && area(el) >= 0.9 * area(c);  // the view's canvases
    let seen = 0;
    for (let x = 0; x < window.innerWidth; x += 2) if (is3d(document.elementFromPoint(x, y))) seen += 2;
    return {x: r.x, y: r.y, width: r.width, height: r.height, visible: seen};
}"""


def camera_reports(view) -> dict:
    """``{"last": message}``: the last camera report of ``view``'s tab, as the browser sent it.

    The report itself, not ``client.camera``: the server writes what it sends into that handle's
    state too, and its last value may be a report from before the tab applied the framing."""
    from viser import _messages

    seen: dict = {}
    view.client._websock_connection.register_handler(_messages.ViewerCameraMessage,
                                                     lambda _client_id, message: seen.update(last=message))  # fmt: skip
    return seen


def ask_for_a_report(page) -> None:
    """Make the tab report the camera it shows now: viser's page reports its camera when it changes
    and when its canvas is resized, so the window grows by a pixel and shrinks back (an aspect change
    far below what re-frames a camera). A paused vehicle moves no camera, so without this the last
    report could be one made while the camera was still easing."""
    size = page.viewport_size
    page.set_viewport_size({"width": size["width"] + 1, "height": size["height"]})
    page.set_viewport_size(size)
