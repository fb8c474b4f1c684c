"""What the browser tests share: Chromium and playwright, the real dashboard server, a page on it.

Needs ``playwright`` (pip) and Debian's ``chromium`` (``apt-get install -y chromium``; never
``playwright install``): the README's test command installs both, and without them importing
this module fails, so no browser test is ever skipped.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import time

from servers import PRESETS, TIMEOUT, serving, wait_until  # noqa: F401 - re-exported for the browser tests

CHROMIUM = os.environ.get("NROTOR_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]  # fmt: skip
PW_TIMEOUT = int(TIMEOUT * 1000)  # playwright takes milliseconds

try:
    from playwright.sync_api import sync_playwright
except ImportError:  # pragma: no cover - depends on the machine
    sync_playwright = None

_missing = "playwright is not installed (pip install playwright)" if sync_playwright is None else (
    f"no Chromium at {CHROMIUM} (apt-get install -y chromium)" if not shutil.which(CHROMIUM) else "")  # fmt: skip
if _missing:  # never skip: the test command installs both (README)
    raise ImportError(f"the browser tests need playwright and Debian's chromium: {_missing}")


@contextlib.contextmanager
def chromium():
    """A headless Chromium (Debian's) driven by playwright."""
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        try:
            yield b
        finally:
            b.close()


def dismiss_webgl_toast(page):
    toast = page.locator(".mantine-Notification-root", has_text="Software WebGL")
    try:
        toast.first.wait_for(timeout=3000)
        toast.first.locator("button").click(force=True, timeout=2000)
    except Exception:  # noqa: BLE001 - no toast on a machine with a GPU
        print("no software-WebGL toast to dismiss")


def open_page(browser, dash, width=1100, height=700, toast=True, **context):
    """A page on ``dash``, connected and showing its preset's name.

    Small viewports: every frame is rendered in software (SwiftShader) on the CPU.
    """
    ctx = browser.new_context(viewport={"width": width, "height": height}, **context)
    page = ctx.new_page()
    page.goto(f"http://127.0.0.1:{dash.server.get_port()}/")
    page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=15000)
    page.get_by_text(dash.engine.preset.name).first.wait_for(timeout=15000)
    if toast:
        dismiss_webgl_toast(page)
    return page


def tab(page, name):
    t = page.get_by_role("tab", name=name, exact=True)
    if t.get_attribute("aria-selected") != "true":
        t.click()
        time.sleep(0.3)  # the panel mounts; typing into it before that can be lost


def visible(page, pattern):
    page.get_by_text(re.compile(pattern)).first.wait_for(timeout=PW_TIMEOUT)
