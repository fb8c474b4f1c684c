"""Regenerate the README's screenshot: the dashboard flying the Crazyflie preset.

    python3 scripts/screenshot.py            # writes static/dashboard.png
    python3 scripts/screenshot.py --at 6.5 --out /tmp/shot.png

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
    args = ap.parse_args(argv)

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
            while engine.snapshot().t < args.at:
                time.sleep(0.02)
            engine.pause()
            # the software-WebGL warning may come late: no notification belongs in the picture
            page.add_style_tag(content=".mantine-Notification-root { display: none !important; }")
            time.sleep(1.5)  # plots and scene catch up with the paused state
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=args.out)
            ctx.close()
    finally:
        dashboard.stop()
        engine.stop()
        stop_server(server)
    print(f"wrote {args.out} (Crazyflie at t = {engine.snapshot().t:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
