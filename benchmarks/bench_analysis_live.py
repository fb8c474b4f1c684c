"""Benchmark of the live analysis and of the dashboard's bandwidth (issue 13); a measurement, not a test.

Two phases, each on an in-process dashboard (viser on a free loopback port, a started
Engine, the Dashboard):

* ``analysis``: ``--changes`` PID gain changes (pos x kp, spaced by the analysis showing),
  each timed from the engine applying it (``Change.applied``) to the headless Chromium
  page's Analysis tab showing the analysis of that configuration version (a
  MutationObserver in the page stamps the first time the text "for configuration N." is
  there; same machine clock), p50 and p95; and the server's part (to the panel showing it).
  Target: p95 under 300 ms. The engine's real-time factor and p99 chunk lateness meanwhile,
  against the same engine before any tab connected.
* ``bandwidth``: a raw websocket tab (viser's protocol, no browser: it reads as fast as the
  server sends, so nothing is coalesced away for a slow page) while the Crazyflie flies a
  moving reference (every chart live); the bytes per second it receives, split by what they
  update (each chart's data, the trail, the rest), and each live chart's updates per second.
  Targets: at most 300 kB/s per client, every live chart updated at least 15 times a second.
  ``NROTOR_APP_DIR=<folder with another app/>`` measures that app instead (the same run
  conditions for a before/after: ``git archive <commit> app | tar -x -C <folder>``).

    python3 benchmarks/bench_analysis_live.py                      # both phases
    python3 benchmarks/bench_analysis_live.py --phases bandwidth --seconds 10

Exits 0 whatever the figures (``MISS`` marks a missed target).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_dashboard import ARGS, flying_preset_file, verdict

if os.environ.get("NROTOR_APP_DIR"):  # (after bench_dashboard, which puts ROOT first)
    sys.path.insert(0, os.environ["NROTOR_APP_DIR"])

import nrotor_core as nc

PRESET = ROOT / "presets" / "crazyflie2.yaml"
LATENCY_TARGET = 0.300
BYTES_TARGET = 300e3
UPDATES_TARGET = 15.0

#: stamps, in the page, the first time each "for configuration N." text is there (epoch ms)
OBSERVE = r"""() => {
    window.__seen = {};
    const look = (node) => {
        const text = node && node.textContent;
        if (!text || !(text.includes('for configuration') || text.includes('probe'))) return;
        for (const m of text.matchAll(/(for configuration|probe) (\d+)\./g)) {
            const key = (m[1] === 'probe' ? 'p' : '') + m[2];
            if (!(key in window.__seen)) window.__seen[key] = performance.timeOrigin + performance.now();
        }
    };
    new MutationObserver((muts) => { for (const m of muts) look(m.target); })
        .observe(document.body, {subtree: true, childList: true, characterData: true});
    look(document.body);
}"""


@contextlib.contextmanager
def dashboard(preset):
    from app.server import Dashboard, make_server, stop_server
    from nrotor_core.engine import Engine

    engine = Engine(preset)
    engine.start()
    server = make_server("127.0.0.1", 0)
    dash = Dashboard(server, engine, ROOT / "presets")
    dash.start()
    try:
        yield dash
    finally:
        dash.stop()
        engine.stop()
        stop_server(server)


def percentile(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, round(q * (len(xs) - 1)))]


def engine_figures(engine, seconds: float) -> tuple[float, float]:
    """(real-time factor, p99 lateness [s]) of ``engine`` over the next ``seconds``."""
    s0, w0 = engine.counters.sim_time, time.perf_counter()
    time.sleep(seconds)
    c = engine.counters
    return (c.sim_time - s0) / (time.perf_counter() - w0), c.lateness_p99


# ------------------------------------------------------------------ applied change -> analysis in the page
def run_analysis(changes: int, chromium: str) -> None:
    from playwright.sync_api import sync_playwright

    preset = nc.load_preset(PRESET)
    kp0 = preset.controller.pid.gains("position", "x").kp
    with dashboard(preset) as dash:
        engine = dash.engine
        time.sleep(2.0)
        quiet_rtf, quiet_late = engine_figures(engine, 4.0)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, headless=True, args=ARGS)
            page = browser.new_context(viewport={"width": 1280, "height": 900}).new_page()
            page.goto(f"http://127.0.0.1:{dash.server.get_port()}/")
            page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=60000)
            page.get_by_role("tab", name="Analysis", exact=True).click(timeout=120000)
            page.get_by_text("Closed loop:").first.wait_for(timeout=60000)
            page.evaluate(OBSERVE)
            time.sleep(1.0)
            shown_at = {}
            panel = dash.analysis
            original = panel.show_result

            def stamped(result, preset, version=None, elapsed_s=None):  # the server's part ends here
                original(result, preset, version, elapsed_s)
                shown_at[version] = time.perf_counter()

            panel.show_result = stamped
            wall_minus_perf = time.time() - time.perf_counter()
            # the page's own floor: a markdown set on the server until the page shows it
            probe_md, probes = dash.server.gui.add_markdown(""), []  # (below the tabs: always shown)
            for i in range(20):
                sent = time.time()
                probe_md.content = f"probe {i}."
                page.wait_for_function(f"() => 'p{i}' in (window.__seen || {{}})", timeout=20000)
                probes.append(page.evaluate(f"() => window.__seen['p{i}']") / 1e3 - sent)
                page.wait_for_timeout(100)
            browser_lat, server_lat, computing = [], [], []
            s0, w0 = engine.counters.sim_time, time.perf_counter()
            late = []
            for i in range(changes):
                kp = kp0 * (0.8 + 0.05 * (i % 9))
                change = engine.submit({"controller": {"pid": {"position": {"x": {"kp": kp}}}}})
                if not change.wait(10.0):
                    print(f"  change {i}: not applied within 10 s")
                    continue
                applied_wall = change.applied + wall_minus_perf
                try:
                    page.wait_for_function(f"() => '{change.version}' in (window.__seen || {{}})", timeout=20000)
                except Exception:  # noqa: BLE001 - reported
                    print(f"  change {i}: configuration {change.version} not shown within 20 s")
                    continue
                seen = page.evaluate(f"() => window.__seen['{change.version}']") / 1e3
                browser_lat.append(seen - applied_wall)
                if change.version in shown_at:
                    server_lat.append(shown_at[change.version] - change.applied)
                late.append(engine.counters.lateness_p99)
                page.wait_for_timeout(150)
            rtf = (engine.counters.sim_time - s0) / (time.perf_counter() - w0)
            computing = dash.background.analysis_seconds[-len(browser_lat) :] if browser_lat else []
            browser.close()
    print(f"analysis: {len(browser_lat)} of {changes} changes timed (pos x kp, Crazyflie 2.1 PID), the page on "
          "the Analysis tab with the live charts streaming")  # fmt: skip
    for name, xs, target in (("applied change -> analysis in the page", browser_lat, LATENCY_TARGET),
                             ("  of it on the server (applied -> panel updated)", server_lat, None),
                             ("  nc.analyse alone", computing, None),
                             ("a markdown set on the server -> in the page (the page's floor)", probes, None)):  # fmt: skip
        if not xs:
            print(f"  {name}: no samples")
            continue
        p95 = percentile(xs, 0.95)
        tail = f" [{verdict(p95 < target)} p95 < {1e3 * target:.0f} ms]" if target else ""
        print(f"  {name}: p50 {1e3 * statistics.median(xs):.0f} ms, p95 {1e3 * p95:.0f} ms, "
              f"max {1e3 * max(xs):.0f} ms{tail}")  # fmt: skip
    print(f"  engine: real-time factor {rtf:.3f} and p99 lateness up to {1e3 * max(late, default=0):.1f} ms during "
          f"the changes; {quiet_rtf:.3f} and {1e3 * quiet_late:.1f} ms before any tab connected")  # fmt: skip


# ------------------------------------------------------------------ bytes per client
def flying(path: Path, folder: Path):
    """The preset at ``path`` with bench_dashboard's moving reference (every chart live)."""
    reference = nc.load_preset(flying_preset_file(folder)).to_dict()["reference"]
    data = nc.load_preset(path).to_dict()
    data["reference"] = reference
    return nc.preset_from_dict(data)


def decode(frame: bytes):
    """``(message, bytes)`` pairs of one viser frame (bytes: its binary buffers plus its share of
    the compressed msgpack, by the size of its encoding)."""
    import msgspec
    import zstandard

    n_inner = int.from_bytes(frame[0:8], "little")
    n_comp = int.from_bytes(frame[8:16], "little")
    inner = msgspec.msgpack.decode(zstandard.ZstdDecompressor().decompress(frame[16:16 + n_comp],
                                                                           max_output_size=n_inner))  # fmt: skip
    lengths = inner.get("binaryBufferLengths", ())
    msgs = inner["messages"]
    sizes = [len(msgspec.msgpack.encode(m)) for m in msgs]
    share = (16 + n_comp) / max(1, sum(sizes))
    out = []
    binary_total = len(frame) - 16 - n_comp

    def binary(obj):
        if isinstance(obj, dict):
            if "__binary_index" in obj and "dtype" in obj:
                return lengths[obj["__binary_index"]]
            return sum(binary(v) for v in obj.values())
        if isinstance(obj, (list, tuple)):
            return sum(binary(v) for v in obj)
        return 0

    bins = [binary(m) for m in msgs]
    pad = (binary_total - sum(bins)) / max(1, len(msgs))  # alignment padding, spread
    for m, size, b in zip(msgs, sizes, bins, strict=True):
        out.append((m, size * share + b + pad))
    return out


def run_bandwidth(seconds: float, preset_path: Path = PRESET) -> None:
    import msgspec
    import viser
    import websockets.sync.client

    with tempfile.TemporaryDirectory() as folder, dashboard(flying(preset_path, Path(folder))) as dash:
        conn = websockets.sync.client.connect(f"ws://127.0.0.1:{dash.server.get_port()}",
                                              subprotocols=[f"viser-v{viser.__version__}"], max_size=None)  # fmt: skip
        frames: list = []
        counting = threading.Event()
        stop = threading.Event()

        def read():
            with contextlib.suppress(Exception):
                for frame in conn:
                    if counting.is_set():
                        frames.append((time.perf_counter(), frame))
                    if stop.is_set():
                        return

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        conn.send(msgspec.msgpack.encode({"type": "ViewerCameraMessage", "wxyz": (1.0, 0.0, 0.0, 0.0),
                                          "position": (1.0, 1.0, 1.0), "fov": 1.3, "near": 0.01, "far": 1000.0,
                                          "image_height": 720, "image_width": 1280, "look_at": (0.0, 0.0, 0.0),
                                          "up_direction": (0.0, 0.0, 1.0)}))  # fmt: skip
        time.sleep(4.0)  # connected, its view built, the initial state sent
        titles = {}
        for tab in dash.plots.tabs.values():
            for name, chart in tab.charts.items():
                titles[chart._impl.uuid] = f"live: {name}"
        for name in ("poles", "magnitude", "phase"):
            if hasattr(dash.analysis, name):  # (an app from before issue 13 has no analysis charts)
                titles[getattr(dash.analysis, name)._impl.uuid] = f"analysis: {name}"
        counting.set()
        t0, n0, cpu0 = time.perf_counter(), len(dash.frame_times), dash.render_cpu_s
        time.sleep(seconds)
        counting.clear()
        t1 = time.perf_counter()
        frames_done = len(dash.frame_times) - n0 if len(dash.frame_times) >= n0 else None
        iteration = sorted(dash.frame_times[-200:])
        render_cpu = (dash.render_cpu_s - cpu0) / (t1 - t0)
        stop.set()
        conn.close()
        reader.join(5.0)
        load = os.getloadavg()[0]
    total = sum(len(f) for _t, f in frames)
    by_kind: dict = defaultdict(float)
    updates: dict = defaultdict(int)
    for _t, frame in frames:
        for m, size in decode(frame):
            kind = m.get("type", "?")
            if kind == "GuiUpdateMessage" and "data" in (m.get("updates") or {}):
                kind = titles.get(m.get("uuid"), "another chart")
                updates[kind] += 1
            elif kind.startswith("SceneNodeUpdate") or kind == "SetPositionMessage":
                kind = "scene updates"
            by_kind[kind] += size
    wall = t1 - t0
    rate = total / wall
    print(f"bandwidth: one raw websocket tab, {wall:.1f} s, load average {load:.2f}: {rate / 1e3:.0f} kB/s "
          f"[{verdict(rate <= BYTES_TARGET)} <= {BYTES_TARGET / 1e3:.0f} kB/s]")  # fmt: skip
    if iteration:
        fps = f"{frames_done / wall:.1f} iterations/s, " if frames_done is not None else ""
        print(f"  render loop: {fps}iteration p50 {1e3 * iteration[len(iteration) // 2]:.2f} ms, max of the last 200 "
              f"{1e3 * iteration[-1]:.1f} ms, {100 * render_cpu:.1f} % of one core")  # fmt: skip
    for kind, b in sorted(by_kind.items(), key=lambda kv: -kv[1]):
        extra = (f", {updates[kind] / wall:.1f} updates/s of {b / updates[kind] / 1e3:.1f} kB" if kind in updates
                 else "")  # fmt: skip
        print(f"  {kind}: {b / wall / 1e3:.1f} kB/s{extra}")
    live = {k: v / wall for k, v in updates.items() if k.startswith("live:")}
    per_update = sum(by_kind[k] / updates[k] for k in live)
    other = rate - sum(by_kind[k] for k in live) / wall
    print(f"  at {UPDATES_TARGET:g} updates/s of every live chart (the render loop's rate on a quiet box) this "
          f"would be {(per_update * UPDATES_TARGET + other) / 1e3:.0f} kB/s")  # fmt: skip
    if live:
        slowest = min(live, key=live.get)
        print(f"  slowest live chart: {slowest} at {live[slowest]:.1f} updates/s "
              f"[{verdict(live[slowest] >= UPDATES_TARGET)} >= {UPDATES_TARGET:g}]")  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Benchmark of the live analysis and the dashboard's bandwidth")
    ap.add_argument("--phases", default="analysis,bandwidth")
    ap.add_argument("--changes", type=int, default=50, help="gain changes timed in the analysis phase")
    ap.add_argument("--seconds", type=float, default=10.0, help="measuring time of the bandwidth phase [s]")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--preset", type=Path, default=PRESET, help="flown in the bandwidth phase")
    args = ap.parse_args(argv)
    phases = args.phases.split(",")
    import app

    print(f"bench_analysis_live: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at start; "
          f"app from {Path(app.__file__).parent}")  # fmt: skip
    if "analysis" in phases:
        run_analysis(args.changes, args.chromium)
    if "bandwidth" in phases:
        run_bandwidth(args.seconds, args.preset)
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
