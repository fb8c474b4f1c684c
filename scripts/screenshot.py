"""Regenerate the README's screenshots: the dashboard flying the Crazyflie preset, and the
Step responses overlay of "Tune a loop".

    python3 scripts/screenshot.py            # writes static/dashboard.png
    python3 scripts/screenshot.py --at 6.5 --out /tmp/shot.png
    python3 scripts/screenshot.py --overlay  # writes static/tune-a-loop.png

``--overlay``: the repeating test of x (a step every 2 s), flown at 4x; the x loop's kp lowered
three times (each configuration's step joins the overlay, the newest bold), then, with the
engine paused, a stiffer kp typed into its box (not applied): its predicted step is drawn dashed.

Starts the real server in this process (loopback, a free port) with a real Engine on
presets/crazyflie2.yaml, opens it in headless Debian Chromium through playwright
(``pip install playwright``, ``apt-get install -y chromium``; never ``playwright
install``), waits until the simulated time reaches ``--at`` seconds (by default
just after the preset's 1 m x step and during its 90 deg yaw step) and saves a
1600 x 900 screenshot.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "static" / "dashboard.png"))
    ap.add_argument("--at", type=float, default=5.6, help="simulated time of the picture [s]")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--overlay", action="store_true", help="the Step responses overlay (static/tune-a-loop.png)")
    args = ap.parse_args(argv)
    if args.overlay and args.out == ap.get_default("out"):
        args.out = str(ROOT / "static" / "tune-a-loop.png")

    from playwright.sync_api import sync_playwright

    import nrotor_core as nc
    from app.server import Dashboard, make_server, stop_server
    from nrotor_core.engine import Engine

    preset = nc.load_preset(ROOT / "presets" / "crazyflie2.yaml")
    server = make_server("127.0.0.1", 0)
    engine = Engine(preset, history_seconds=30.0)
    dashboard = Dashboard(server, engine, ROOT / "presets")
    try:
        with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
            ctx = p.chromium.launch_persistent_context(
                profile, executable_path=args.chromium, headless=True, args=ARGS,
                viewport={"width": 1600, "height": 900}, device_scale_factor=1,
            )  # fmt: skip
            page = ctx.pages[0]
            page.goto(f"http://127.0.0.1:{server.get_port()}/")
            page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=30000)
            page.get_by_role("tab", name="Controller").wait_for(timeout=30000)
            toast = page.locator(".mantine-Notification-root", has_text="Software WebGL")
            try:  # software WebGL warning (no GPU here): not part of the picture
                toast.first.wait_for(timeout=5000)
                toast.first.locator("button").click(force=True, timeout=2000)
            except Exception:  # noqa: BLE001 - a machine with a GPU shows none
                print("no software-WebGL warning to dismiss")
            time.sleep(1.0)
            engine.start()  # fly from t = 0 now that the page is up
            dashboard.start()
            if args.overlay:
                overlay(page, engine, dashboard)
            else:
                while engine.snapshot().t < args.at:
                    time.sleep(0.02)
                engine.pause()
            # the software-WebGL warning may come late: no notification belongs in the picture
            page.add_style_tag(content=".mantine-Notification-root { display: none !important; }")
            time.sleep(1.5)  # plots and scene catch up with the paused state
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=args.out)
            if args.overlay:
                panels_only(page, args.out)
            ctx.close()
    finally:
        dashboard.stop()
        engine.stop()
        stop_server(server)
    print(f"wrote {args.out} (Crazyflie at t = {engine.snapshot().t:.2f} s)")
    return 0


def panels_only(page, path) -> None:
    """Keep the plot panel (left) and the control panel (right) side by side, without the 3D view."""
    from PIL import Image

    boxes = page.evaluate("""() => [...document.querySelectorAll('.mantine-Paper-root')]
        .map(e => e.getBoundingClientRect()).filter(r => r.height > 400)
        .map(r => [Math.round(r.left), Math.round(r.right)])""")  # fmt: skip
    img = Image.open(path)
    w, h = img.size
    left = min((b for b in boxes if b[0] <= 5), default=[0, 345], key=lambda b: b[1])
    right = max((b for b in boxes if b[1] >= w - 5), default=[w - 325, w], key=lambda b: b[0])
    parts = [img.crop((0, 0, left[1], h)), img.crop((right[0], 0, w, h))]
    out = Image.new("RGB", (sum(p.size[0] for p in parts) + 8, h), "white")
    out.paste(parts[0], (0, 0))
    out.paste(parts[1], (parts[0].size[0] + 8, 0))
    out.save(path, optimize=True)


def _wait(predicate, timeout=60.0):
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise TimeoutError("the dashboard did not get there in time")
        time.sleep(0.05)


def overlay(page, engine, dashboard) -> None:
    """The overlay of the x steps of four configurations and a dashed ghost (see the module notes)."""
    import re

    def tab(name):
        page.get_by_role("tab", name=name, exact=True).first.click()

    def row(label):
        lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$")).first
        return lab.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]")

    tab("Reference")
    box = row("step every (s)").locator("input:not([type='hidden'])").first
    box.fill("2")
    box.press("Enter")
    _wait(lambda: float(dashboard.reference.excite_hold.value) == 2.0)
    page.get_by_role("button", name="excite x", exact=True).click()
    _wait(lambda: engine.preset.reference.x.type == "square")
    engine.set_speed(4.0)
    tab("Step responses")
    traces = dashboard.tuning.overlays["x"].traces
    _wait(lambda: len(traces) >= 1)
    kp = engine.preset.controller.pid.position["x"].kp
    for factor in (0.75, 0.55, 0.4):  # softer and softer: a slower step each time
        n = len(traces)
        dashboard.submitter.patch({"controller": {"pid": {"position": {"x": {"kp": kp * factor}}}}})
        _wait(lambda n=n: len(traces) > n)
    engine.pause()
    tab("Controller")
    box = row("pos x kp (1/s²)").locator("input:not([type='hidden'])").last
    box.focus()
    box.press("Control+a")
    box.press_sequentially(f"{kp * 1.5:g}")  # typed, not applied (no Enter): flown ahead as a ghost
    time.sleep(2.5)  # the ghost flown ahead and drawn


if __name__ == "__main__":
    sys.exit(main())
