"""Benchmark of the Tuning tab (issue 13); a measurement, not a test.

Prints, on the Crazyflie flying the repeating test of x (+-0.5 m every 4 s) in the real
dashboard (in-process: viser on a loopback port, the Engine, the Dashboard) with one headless
Chromium tab showing the plot panel's **Step responses** chart:

* **GUI event -> dashed trace in the browser** (p50, p95, max) over ``--events`` edits each:
  PID: the 'pos x kp' slider moved by one step with the keyboard (ArrowRight / ArrowLeft in
  turn, so the value alternates and every prediction differs); LQR: a value typed into 'x Q
  p_x': the last key (app/typed_entry.py sends what is typed as a candidate, flown ahead and
  not applied; where it does not, the event is Enter, which applies it). Both
  times are taken in the page on its own clock: the key's ``keydown`` (for the typed value,
  whose keys the page's typed-entry script keeps from the document, the input event by which
  that script hands the key's text to the server) and the first animation
  frame at which the chart's predicted series holds new numbers (viser's E2E test points give
  the uPlot instance). Target 150 ms at p95.
* **suggestion time per channel** (x, y, z, yaw; PID and LQR): 'Suggest gains' until the
  suggestion is shown (the search's budget is 7 s; target 10 s), and whether it meets the
  requirements.
* the engine's **real-time factor and p99 lateness** of its chunk deadlines, first with no
  browser connected, then while the edits run, then while the suggestions run, all in the same
  process and run (targets: RTF within 1 % of 1.00, p99 lateness < 5 ms on a quiet box).

The browser renders in software on the same CPU: on a 2-core box it competes with the server.
The session's CPU weight is raised as nrotor-lab raises it (:mod:`app.cpu_share`; where not
permitted, it says so); ``--default-weight`` leaves it, to measure what that changes.
Exits 0 whatever the figures (``MISS`` marks a missed target).

    python3 benchmarks/bench_tuning.py
    python3 benchmarks/bench_tuning.py --events 20 --seconds 5 --channels x   # quicker
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import statistics
import sys
import tempfile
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
GHOST_TARGET = 0.150
SUGGEST_TARGET = 10.0

#: in the page: the time of the last key and of every animation frame at which the step-response
#: chart's predicted series held new numbers (performance.now(), ms)
WATCH = """() => {
    if (window.__ghost) return;
    window.__ghost = {key: null, seen: []};
    const chart = () => Object.values((window.__viserTestpoints || {}).uplots || {}).map(v => v.chart)
        .find(c => (c.root.querySelector('.u-title') || {}).innerText?.startsWith('step responses'));
    const signature = c => {
        const i = c.series.findIndex(s => String(s.label).startsWith('predicted'));
        const d = i < 0 ? null : c.data[i];
        if (!d) return null;
        let sum = 0, n = 0;
        for (const v of d) if (Number.isFinite(v)) { sum += v * (1 + (n % 7)); n += 1; }
        return n ? sum.toFixed(9) + ':' + n : null;
    };
    document.addEventListener('keydown', () => { window.__ghost.key = performance.now(); }, true);
    // a typed number: app/typed_entry.py keeps the box's keys from the document, and at the key's
    // input event writes the candidate into its hidden text input: that input event is the key's time
    document.addEventListener('input', (e) => {
        if (e.target instanceof HTMLInputElement && e.target.type === 'text') window.__ghost.key = performance.now();
    }, true);
    let last = null;
    const loop = () => {
        const c = chart();
        const s = c ? signature(c) : null;
        if (s !== null && s !== last) { last = s; window.__ghost.seen.push(performance.now()); }
        requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
}"""
#: ms from the last key to the first new predicted trace drawn after it, or null
LATENCY = """() => {
    const g = window.__ghost, k = g.key;
    const t = g.seen.find(s => s >= k);
    return t === undefined ? null : t - k;
}"""


def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def percentile(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, round(q / 100 * (len(xs) - 1)))]


def engine_figures(engine, seconds=None, since=None) -> dict:
    """RTF and lateness over ``seconds`` from now, or since ``since`` (a (snapshot, t) pair)."""
    if since is None:
        engine.reset_counters()
        s0 = engine.snapshot()
        time.sleep(seconds)
    else:
        s0 = since
    s1 = engine.snapshot()
    c = engine.counters
    return {"rtf": (s1.t - s0.t) / (s1.wall - s0.wall), "p50": c.lateness_p50, "p99": c.lateness_p99,
            "realigned": c.realigned, "seconds": s1.wall - s0.wall}  # fmt: skip


def start_window(engine):
    engine.reset_counters()
    return engine.snapshot()


def print_engine(name, f):
    ok = abs(f["rtf"] - 1.0) <= 0.01 and f["p99"] < 5e-3
    print(f"engine {name}: RTF {f['rtf']:.4f}, lateness p50 {1e3 * f['p50']:.2f} ms, p99 {1e3 * f['p99']:.2f} ms, "
          f"realigned {f['realigned']} over {f['seconds']:.1f} s [{verdict(ok)} RTF within 1 %, p99 < 5 ms]")  # fmt: skip


def row(page, label):
    lab = page.locator("label").filter(has_text=re.compile("^" + re.escape(label) + "$")).first
    return lab.locator("xpath=ancestor::div[contains(@class,'Flex-root')][1]")


def tab(page, name):
    t = page.get_by_role("tab", name=name, exact=True)
    if t.get_attribute("aria-selected") != "true":
        t.click(timeout=120000)  # the page may be slow to settle on a loaded box
    page.wait_for_function("t => t.getAttribute('aria-selected') === 'true'", arg=t.element_handle(), timeout=120000)


def wait_latency(page, timeout=3.0):
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        ms = page.evaluate(LATENCY)
        if ms is not None:
            return ms / 1e3
        time.sleep(0.01)
    return None


def ghost_events(page, events: int, press) -> list:
    out = []
    for i in range(events):
        press(i)
        lat = wait_latency(page)
        if lat is None:
            print(f"  event {i}: no new dashed trace within 3 s")
        else:
            out.append(lat)
        time.sleep(0.15)  # a pause, as between two moves of the hand
    return out


def print_latency(name, xs):
    if not xs:
        print(f"GUI event -> dashed trace, {name}: no samples")
        return
    p95 = percentile(xs, 95)
    print(f"GUI event -> dashed trace in the browser, {name}: p50 {1e3 * statistics.median(xs):.0f} ms, "
          f"p95 {1e3 * p95:.0f} ms, max {1e3 * max(xs):.0f} ms over {len(xs)} events "
          f"[{verdict(p95 < GHOST_TARGET)} p95 < {1e3 * GHOST_TARGET:.0f} ms]")  # fmt: skip


def suggestions(dash, channels) -> list:
    panel = dash.tuning
    out = []
    for c in channels:
        panel.channel.value = panel_label(c)
        t0 = time.perf_counter()
        panel._start_suggestion()
        while panel.suggestion is None or panel.suggestion.channel != c or panel.suggester.busy:
            time.sleep(0.02)
            if time.perf_counter() - t0 > 60:
                break
        s = panel.suggestion
        wall = time.perf_counter() - t0
        out.append((c, wall, s))
        with panel._lock:
            panel.suggestion = None  # (not applied: the next channel starts from the same gains)
    return out


def panel_label(c):
    from app.tuning import CHANNEL_LABELS

    return CHANNEL_LABELS[c]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Benchmark of the nrotor-lab Tuning tab")
    ap.add_argument("--events", type=int, default=50, help="GUI events timed per controller type")
    ap.add_argument("--seconds", type=float, default=15.0, help="engine figures with no client [s]")
    ap.add_argument("--channels", default="x,y,z,yaw", help="channels whose suggestion is timed")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--no-realtime", action="store_true",
                    help="the engine thread without real-time scheduling (as before nrotor-lab asked for it)")  # fmt: skip
    ap.add_argument("--default-weight", action="store_true",
                    help="leave this session's CPU weight as it is (as before nrotor-lab raised it, app.cpu_share)")  # fmt: skip
    args = ap.parse_args(argv)
    from app.cpu_share import session_weight

    with session_weight() if not args.default_weight else contextlib.nullcontext(False) as raised:
        print(f"session CPU weight: {'raised, as nrotor-lab raises it' if raised else 'the default'}")
        return run(args)


def run(args) -> int:
    from app.main import ENGINE_OPTIONS

    ENGINE.update(ENGINE_OPTIONS, realtime=not args.no_realtime)
    from playwright.sync_api import sync_playwright

    from app.server import Dashboard, make_server, stop_server
    from nrotor_core.config.reference import excitation
    from nrotor_core.engine import Engine

    channels = [c for c in args.channels.split(",") if c]
    print(f"bench_tuning: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at start")
    preset = nc.load_preset(PRESET)
    preset = preset.replace(reference=excitation(preset.reference, "x"))
    engine = Engine(preset, **ENGINE)
    engine.start()
    server = make_server("127.0.0.1", 0)
    with tempfile.TemporaryDirectory() as folder:
        os.environ["NROTOR_PRESET_DIR"] = folder
        dash = Dashboard(server, engine, ROOT / "presets")
        dash.start()
        try:
            time.sleep(2.0)
            print(f"engine thread: {'real-time' if engine.realtime else 'normal'} scheduling"
                  f"{'' if engine.realtime == ENGINE['realtime'] else ' (real-time not permitted here)'}")  # fmt: skip
            print_engine("with the dashboard and no browser", engine_figures(engine, args.seconds))
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=args.chromium, headless=True, args=ARGS)
                try:
                    page = browser.new_context(viewport={"width": 1280, "height": 800}).new_page()
                    page.goto(f"http://127.0.0.1:{server.get_port()}/")
                    page.wait_for_function("() => !document.body.innerText.includes('Connecting...')", timeout=60000)
                    page.get_by_text(preset.name).first.wait_for(timeout=60000)
                    time.sleep(2.0)
                    tab(page, "Step responses")
                    page.evaluate(WATCH)
                    tab(page, "Controller")
                    since = start_window(engine)
                    thumb = row(page, "pos x kp (1/s²)").locator("[role='slider']").first
                    thumb.focus()
                    pid = ghost_events(
                        page, args.events, lambda i: thumb.press("ArrowRight" if i % 2 == 0 else "ArrowLeft")
                    )
                    dash.submitter.patch({"controller": {"type": "lqr"}})
                    dash.submitter.flush()
                    while engine.preset.controller.type != "lqr":
                        time.sleep(0.05)
                    page.get_by_text("LQR weights", exact=True).first.click()
                    page.get_by_text("LQR x", exact=True).first.click()
                    box = row(page, "x Q p_x (1/m²)").locator("input:not([type='hidden'])").first
                    box.wait_for(timeout=20000)

                    lqr, before_enter = [], 0
                    for i in range(args.events):  # a new value each time, never the one the box holds
                        # a last digit 1-9: the text before it is another number, flown as its own candidate
                        text = f"{1.2 + 0.5 * (i % 2) + 0.01 * (i // 2 % 10):.2f}{1 + i % 9}"
                        box.fill(text[:-1])
                        time.sleep(0.3)  # (the candidate of the text so far is flown meanwhile)
                        box.press(text[-1])  # the last key: its candidate is flown ahead, not applied
                        lat = wait_latency(page, 1.5)
                        box.press("Enter")  # applied now
                        if lat is None:  # no candidate before Enter: the ghost comes with applying
                            lat = wait_latency(page)
                        else:
                            before_enter += 1
                        if lat is None:
                            print(f"  typed value {i}: no new dashed trace within 3 s")
                        else:
                            lqr.append(lat)
                        time.sleep(0.15)
                    during = engine_figures(engine, since=since)
                    print_latency("PID (slider key)", pid)
                    print_latency(
                        f"LQR (typed value; {before_enter} of {len(lqr)} before Enter, the others at Enter)", lqr
                    )
                    in_server = [b - a for a, b in list(dash.tuning.ghost_latencies)]
                    if in_server:
                        print(f"  of it in the server (GUI callback -> chart data handed to viser): p50 "
                              f"{1e3 * statistics.median(in_server):.0f} ms, p95 {1e3 * percentile(in_server, 95):.0f} ms "
                              f"over {len(in_server)} predictions")  # fmt: skip
                    print_engine("while the browser's edits were flown ahead", during)
                    since = start_window(engine)
                    rows = []
                    for kind in ("pid", "lqr"):
                        dash.submitter.patch({"controller": {"type": kind}})
                        dash.submitter.flush()
                        while engine.preset.controller.type != kind:
                            time.sleep(0.05)
                        rows += [(kind, *r) for r in suggestions(dash, channels)]
                    during = engine_figures(engine, since=since)
                    for kind, c, wall, s in rows:
                        if s is None:
                            print(f"suggestion {kind.upper()} {c}: none within 60 s")
                            continue
                        print(f"suggestion {kind.upper()} {c}: shown {wall:.1f} s after the click (search "
                              f"{s.seconds:.1f} s, {s.flights} flights), {'meets' if s.meets else 'does not meet'} "
                              f"the requirement [{verdict(wall < SUGGEST_TARGET)} < {SUGGEST_TARGET:.0f} s]")  # fmt: skip
                    print_engine("while the suggestions ran", during)
                finally:
                    browser.close()
        finally:
            dash.stop()
            engine.stop()
            stop_server(server)
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
