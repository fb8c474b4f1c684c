"""Benchmark of the browser dashboard (app/); a measurement, not a test.

Prints, while the Crazyflie flies a moving reference (x sine, yaw sawtooth):

* the **server's CPU share** (user + system CPU time of the ``nrotor-lab`` process and its
  analysis child process per wall second, 100 % = one core; simulation thread included)
  with one and with three browser tabs connected; target below 30 % of one core;
* the **bytes per second each tab receives** over its websocket (counted in the browser);
  target at most 300 kB/s per client (issue 13), with the live charts still **redrawn** at
  least 15 times a second (each chart's uPlot ``setData`` calls in the page, counted);
* the **latency from a GUI event to the engine applying it**: the Enter after a gain typed
  into the page (a typed number applies on Enter: app/typed_entry.py) until the engine's configuration
  holds it (end to end: browser, websocket, server), and the server's part alone (the GUI
  callback until ``Change.applied``); target 100 ms. The headless browser renders in
  software, so its share of the end-to-end figure is larger than on a real desktop.

Also, from an in-process run: the CPU of the render loop and of the simulation thread
separately. Phases 1-2 run the real CLI (``python -m app.main``) in a subprocess and end it
with SIGINT as Ctrl-C would (its exit status is printed). The browsers are headless Debian
Chromium through playwright (``pip install playwright``; ``apt-get install -y chromium``).
They render in software on the same CPU, so on a small machine they compete with the
server: the CPU figures are the server process's own, but run twice before believing a
change below 20 %. Exits 0 whatever the figures (``MISS`` marks a missed target).

    python3 benchmarks/bench_dashboard.py               # 15 s per phase
    python3 benchmarks/bench_dashboard.py --seconds 5   # quicker, noisier
    python3 benchmarks/bench_dashboard.py --phases cli --clients 1   # bytes per client only
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import nrotor_core as nc

PRESET = ROOT / "presets" / "crazyflie2.yaml"
#: the engine's options: nrotor-lab's own (app.main.ENGINE_OPTIONS); --no-realtime drops its real-time scheduling
ENGINE: dict = {}
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]  # fmt: skip
CPU_TARGET = 0.30
BYTES_TARGET = 300e3  # issue 13: at most 300 kB/s per client with all charts live (was 2 MB/s)
REDRAW_TARGET = 15.0  # and the live charts still redrawn at least this often [1/s]
LATENCY_TARGET = 0.100
CLK_TCK = os.sysconf("SC_CLK_TCK")


def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def flying_preset_file(folder: Path) -> Path:
    """The Crazyflie with a reference that keeps it moving (every plot and pose changes)."""
    preset = nc.load_preset(PRESET)
    data = preset.to_dict()
    data["reference"] = {
        "x": {"type": "sine", "offset": 0.0, "amplitude": 0.5, "period": 4.0},
        "y": {"type": "sine", "offset": 0.0, "amplitude": 0.3, "period": 6.0},
        "z": {"type": "constant", "value": 1.0},
        "yaw": {"type": "sawtooth", "offset": 0.0, "amplitude": 1.0, "period": 8.0},
    }
    path = folder / "crazyflie_flying.yaml"
    path.write_text(nc.dump_preset(nc.preset_from_dict(data)))
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stat(pid) -> list[str]:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


def cpu_seconds(pid: int) -> float:
    """User + system CPU of ``pid`` and its live children (the analysis process) [s]."""
    total = 0.0
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            f = _stat(entry.name)
        except OSError:
            continue
        if int(entry.name) == pid or int(f[1]) == pid:  # f[1]: parent pid
            total += (int(f[11]) + int(f[12])) / CLK_TCK  # utime, stime
    return total


class Tab:
    """One browser tab on the dashboard, counting the bytes its websocket receives."""

    def __init__(self, browser, url: str):
        self.ctx = browser.new_context(viewport={"width": 1280, "height": 720})
        self.page = self.ctx.new_page()
        self.bytes = 0
        self.page.on("websocket", self._ws)
        self.page.goto(url)
        self.page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=60000)
        self.page.get_by_role("tab", name="Controller").wait_for(timeout=60000)

    #: wraps each uPlot chart's setData (viser registers every inline chart in __viserTestpoints) to count redraws
    COUNT_REDRAWS = """() => {
        const reg = window.__viserTestpoints?.uplots || {};
        window.__redraws = window.__redraws || {};
        for (const [uuid, tp] of Object.entries(reg)) {
            const chart = tp.chart;
            if (chart.__counted) continue;
            chart.__counted = true;
            const title = chart.root.querySelector('.u-title')?.textContent || uuid;
            const orig = chart.setData.bind(chart);
            window.__redraws[title] = 0;
            chart.setData = (...a) => { window.__redraws[title] += 1; return orig(...a); };
        }
        return Object.keys(window.__redraws).length;
    }"""

    def redraws(self) -> dict:
        """Redraws so far of each live chart of this tab (from :meth:`count_redraws`), by title."""
        return self.page.evaluate("() => ({...(window.__redraws || {})})")

    def count_redraws(self) -> int:
        return self.page.evaluate(self.COUNT_REDRAWS)

    def _ws(self, ws):
        ws.on("framereceived", lambda payload: self._count(payload))

    def _count(self, payload):
        self.bytes += len(payload) if isinstance(payload, (bytes, bytearray)) else len(payload.encode())

    def close(self):
        self.ctx.close()


def phase_clients(browser, url: str, pid: int, n: int, seconds: float) -> dict:
    tabs = [Tab(browser, url) for _ in range(n)]
    time.sleep(3.0)  # initial state sent, shaders compiled
    for t in tabs:  # the live charts mounted (viser registers each in __viserTestpoints), then counted
        t.page.wait_for_function("() => Object.keys(window.__viserTestpoints?.uplots || {}).length >= 4",
                                 timeout=60000)  # fmt: skip
        t.count_redraws()
    b0 = [t.bytes for t in tabs]
    r0 = [t.redraws() for t in tabs]
    c0, w0 = cpu_seconds(pid), time.perf_counter()
    deadline = w0 + seconds
    while time.perf_counter() < deadline:  # keep playwright's event loop turning (frame counters)
        tabs[0].page.wait_for_timeout(200)
    c1, w1 = cpu_seconds(pid), time.perf_counter()
    rates = [(t.bytes - b) / (w1 - w0) for t, b in zip(tabs, b0, strict=False)]
    redraws = []
    for t, before in zip(tabs, r0, strict=True):
        after = t.redraws()
        redraws.append({k: (after[k] - before.get(k, 0)) / (w1 - w0) for k in after})
    for t in tabs:
        t.close()
    return {"cpu": (c1 - c0) / (w1 - w0), "bytes": rates, "redraws": redraws}


def run_cli_phases(browser, seconds: float, folder: Path, clients=(1, 3)) -> None:
    port = free_port()
    preset = flying_preset_file(folder)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "app.main", str(preset), "--port", str(port)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)  # fmt: skip
    lines = []
    ready = threading.Event()

    def read():
        for line in proc.stdout:
            lines.append(line.rstrip())
            if "ready in" in line:
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    if not ready.wait(180):
        proc.kill()
        print("ABORT: nrotor-lab did not get ready:\n" + "\n".join(lines))
        sys.exit(1)
    print("server: " + next(line for line in lines if "ready in" in line))
    url = f"http://127.0.0.1:{port}/"
    try:
        for n in clients:
            r = phase_clients(browser, url, proc.pid, n, seconds)
            worst = max(r["bytes"])
            print(f"{n} client(s): server CPU {100 * r['cpu']:5.1f} % of one core "
                  f"[{verdict(r['cpu'] < CPU_TARGET)} < {100 * CPU_TARGET:.0f} %]; per client "
                  + ", ".join(f"{b / 1e6:.2f}" for b in r["bytes"])
                  + f" MB/s [{verdict(worst < BYTES_TARGET)} < {BYTES_TARGET / 1e3:.0f} kB/s]")  # fmt: skip
            live = {k: v for k, v in r["redraws"][0].items() if v > 0}
            if not live:
                print("  tab 1: no chart redrawn")
            else:
                slowest = min(live, key=live.get)
                print(f"  tab 1: {len(live)} charts redrawn, slowest {live[slowest]:.1f} per s ({slowest!r}) "
                      f"[{verdict(live[slowest] >= REDRAW_TARGET)} >= {REDRAW_TARGET:g}]; "
                      + ", ".join(f"{k[:24]!r} {v:.1f}" for k, v in sorted(live.items())))  # fmt: skip
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            rc = proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = "killed (did not stop within 10 s of SIGINT)"
        print(f"server stopped by SIGINT: exit status {rc}; last line: {lines[-1] if lines else ''!r}")


def run_latency_phase(browser, seconds: float, edits: int) -> None:
    """In-process: GUI event -> engine latency, and the CPU of each thread."""
    from app.server import Dashboard, make_server, stop_server
    from nrotor_core.engine import Engine

    preset = nc.load_preset(PRESET)
    engine = Engine(preset, **ENGINE)
    engine.start()
    server = make_server("127.0.0.1", 0)
    dash = Dashboard(server, engine, ROOT / "presets")
    dash.start()
    tab = Tab(browser, f"http://127.0.0.1:{server.get_port()}/")
    page = tab.page
    try:
        time.sleep(2.0)
        # thread CPU while flying with one tab
        r0, e0, w0 = dash.render_cpu_s, engine.counters.cpu_seconds, time.perf_counter()
        page.wait_for_timeout(1000 * seconds)
        r1, e1, w1 = dash.render_cpu_s, engine.counters.cpu_seconds, time.perf_counter()
        print(f"in-process, 1 client: render loop {100 * (r1 - r0) / (w1 - w0):.1f} %, simulation thread "
              f"{100 * (e1 - e0) / (w1 - w0):.1f} % of one core; render iteration p50 "
              f"{1e3 * statistics.median(dash.frame_times):.2f} ms")  # fmt: skip
        label = page.locator("label").filter(has_text=re.compile(r"^pos x kp \(1/s²\)$")).first
        box = label.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]").locator(
            "input:not([type='hidden'])").last  # fmt: skip
        # a typed number applies on Enter (app/typed_entry.py): the GUI event that matters is the
        # Enter key. Its time is taken here as playwright sends it (the page's script keeps the
        # boxes' keys from other listeners) and compared with the moment this process sees the
        # engine holding the value (same clock).
        e2e, server_part, browser_part = [], [], []
        wall_minus_perf = time.time() - time.perf_counter()  # to put perf_counter stamps on the page's clock
        for i in range(edits):
            value = 8.0 + 0.25 * (i % 16) + 0.01
            text = f"{value:.2f}"
            box.click()
            box.press("Control+a")
            box.press_sequentially(text)
            time.sleep(0.3)
            dash.submitter.flush()
            before = dash.submitter.last_latency
            seen = {}

            def watch(value=value, seen=seen):  # polls while playwright's press() blocks this thread
                end = time.perf_counter() + 5
                while time.perf_counter() < end:
                    if abs(engine.preset.controller.pid.position["x"].kp - value) < 1e-9:
                        seen["wall"] = time.time()
                        return
                    time.sleep(0.0005)

            watcher = threading.Thread(target=watch)
            watcher.start()
            key_at = time.time()
            box.press("Enter")
            watcher.join()
            t_wall = seen.get("wall")
            if t_wall is None:
                print(f"  edit {i}: {text} not applied within 5 s")
                continue
            e2e.append(t_wall - key_at)
            deadline = time.perf_counter() + 2
            while dash.submitter.last_latency is before and time.perf_counter() < deadline:
                time.sleep(0.001)
            if dash.submitter.last_latency is not before:
                a, b = dash.submitter.last_latency
                server_part.append(b - a)
                browser_part.append(a + wall_minus_perf - key_at)
        for name, xs, target in (("end to end (Enter sent to the page -> engine)", e2e, None),
                                 ("  of it in the browser and websocket (Enter -> GUI callback)", browser_part, None),
                                 ("  of it in the server (GUI callback -> Change.applied)", server_part, LATENCY_TARGET)):  # fmt: skip
            if not xs:
                print(f"latency {name}: no samples")
                continue
            xs = sorted(xs)
            p90 = xs[min(len(xs) - 1, int(0.9 * len(xs)))]
            tail = f" [{verdict(xs[-1] < target)} max < {1e3 * target:.0f} ms]" if target else ""
            print(f"latency {name}: min {1e3 * xs[0]:.1f} ms, median {1e3 * statistics.median(xs):.1f} ms, p90 {1e3 * p90:.1f} ms, "
                  f"max {1e3 * xs[-1]:.1f} ms over {len(xs)} edits{tail}")  # fmt: skip
    finally:
        tab.close()
        dash.stop()
        engine.stop()
        stop_server(server)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Benchmark of the nrotor-lab dashboard")
    ap.add_argument("--seconds", type=float, default=15.0, help="measuring time per phase [s]")
    ap.add_argument("--edits", type=int, default=20, help="gain edits timed for the latency")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--phases", default="cli,latency",
                    help="comma-separated: cli (CPU and bytes per client), latency (GUI event -> engine)")  # fmt: skip
    ap.add_argument("--clients", default="1,3", help="tab counts of the cli phase, e.g. 1")
    ap.add_argument("--no-realtime", action="store_true",
                    help="the engine thread without real-time scheduling (as before nrotor-lab asked for it)")  # fmt: skip
    args = ap.parse_args(argv)
    from app.main import ENGINE_OPTIONS

    ENGINE.update(ENGINE_OPTIONS, realtime=not args.no_realtime)
    phases = set(args.phases.split(","))
    clients = tuple(int(n) for n in args.clients.split(","))
    from playwright.sync_api import sync_playwright

    print(f"bench_dashboard: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at start")
    with sync_playwright() as p, tempfile.TemporaryDirectory() as folder:
        browser = p.chromium.launch(executable_path=args.chromium, headless=True, args=ARGS)
        try:
            if "cli" in phases:
                run_cli_phases(browser, args.seconds, Path(folder), clients)
            if "latency" in phases:
                run_latency_phase(browser, args.seconds, args.edits)
        finally:
            browser.close()
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
