"""Load test of classroom mode (issue 17); a measurement, not a test. Loopback only, bounded.

One classroom as ``nrotor-lab --classroom`` runs it (``app.classroom.run.Classroom``, the
Crazyflie as the class preset, every student's session in a process of its own; ``--threads``:
all in this process, as before). First one real headless Chromium tab joins through the lobby
(``?name=``) and stays; then scripted students join one at a time, each through the lobby's
redirect and viser's websocket as the browser speaks it (``tests/servers.py`` ``RawTab``: it
reports a camera, so it gets its own live plots and trail) and each moving a gain slider as a
student drags it: ``--edits-per-s`` GUI updates per second on average, at random moments of its
own (a Poisson process per student; ``--in-step``: every student at the same moment), a random
walk of ``pos x kp``. After each join the flights settle, every engine's counters are zeroed
and, over ``--seconds``, the bench reads:

* the worst real-time factor and the worst p99 lateness over all engines (``Engine.counters``);
* the server's CPU (the classroom's process and every session's process: engines, dashboards,
  viser loops; not the browser's, nor the scripted students' own threads in this process) per
  wall second, and per student above the empty classroom's; beside it the Chromium tab's CPU and
  the scripted students' (their websocket readers and edits: on these cores, though a real
  class's browsers run elsewhere);
* the bytes per second each scripted tab receives.

It stops at the first step that breaks real time (RTF < 0.99 or p99 >= 5 ms), at
``--max-students`` or after ``--budget`` seconds, and prints the students held in real time,
the CPU and bytes per student, and what a 32-core server would hold by that model
(``(32 * 0.85 - empty) / per student``; 0.85: :data:`app.classroom.capacity.HEADROOM`). Other
processes on the machine count against it: the load average at the start is printed. The
session's CPU weight is raised as nrotor-lab raises it (:mod:`app.cpu_share`);
``--default-weight`` leaves it.

    python3 benchmarks/bench_classroom.py                  # up to 16 students, about 4 min
    python3 benchmarks/bench_classroom.py --max-students 4 --seconds 3
"""

from __future__ import annotations

import argparse
import contextlib
import http.client
import os
import random
import sys
import tempfile
import threading
import time
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import nrotor_core as nc

PRESET = ROOT / "presets" / "crazyflie2.yaml"
KP = ("position", "x", "kp")


def redirect(port: int, name: str) -> str:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    conn.request("GET", f"/?name={name}")
    resp = conn.getresponse()
    resp.read()
    conn.close()
    if resp.status != 303:
        raise RuntimeError(f"the lobby refused {name}: HTTP {resp.status}")
    return resp.getheader("Location")


def raw_student(room, name: str):
    import viser
    import websockets.sync.client

    from servers import RawTab

    location = redirect(room.lobby.port, name)
    url = parse_qs(urlsplit(location).query)["websocket"][0]
    conn = websockets.sync.client.connect(url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None)
    tab = RawTab(conn)
    tab.report_camera()
    return tab


class Students(threading.Thread):
    """Every scripted student drags its gain: ``rate`` GUI updates per second each, at random
    moments of its own (``in_step``: all at once, every ``1 / rate`` s)."""

    def __init__(self, rate: float, in_step: bool = False):
        super().__init__(daemon=True)
        self.rate = rate
        self.in_step = in_step
        self.tabs: list = []  # [tab, control uuid, value, next edit due (monotonic)]
        self.stop = threading.Event()
        self.edits = 0

    def add(self, tab, uuid: str, value: float) -> None:
        first = random.expovariate(self.rate) if self.rate > 0 else float("inf")
        self.tabs.append([tab, uuid, value, time.monotonic() + first])

    def run(self):
        if self.rate <= 0:
            return
        rng = random.Random(1)
        while not self.stop.is_set():
            if self.in_step:
                due = list(self.tabs)
                self.stop.wait(1.0 / self.rate)
            else:
                now = time.monotonic()
                nxt = min((t[3] for t in self.tabs), default=now + 0.05)
                if nxt > now:
                    self.stop.wait(min(0.05, nxt - now))
                    continue
                due = [t for t in self.tabs if t[3] <= now]
            for t in due:
                t[2] = min(14.0, max(6.0, t[2] + rng.uniform(-0.2, 0.2)))
                t[3] += rng.expovariate(self.rate)
                with contextlib.suppress(Exception):
                    t[0].send("GuiUpdateMessage", uuid=t[1], updates={"value": round(t[2], 3)})
                    self.edits += 1


def chromium_pids() -> list[int]:
    """Every Chromium process on this machine (``/proc``)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            with contextlib.suppress(OSError):
                if b"chrom" in (d / "cmdline").read_bytes().split(b"\0")[0]:
                    out.append(int(d.name))
    return out


def renice_browser(nice: int) -> int:
    """Every thread of every Chromium process to ``nice``, and their autogroups (with Linux's
    autogroups the CPU is shared between sessions before nice values count, and the browser
    runs in a session of its own); the threads reniced."""
    n = 0
    for pid in chromium_pids():
        with contextlib.suppress(OSError):
            Path(f"/proc/{pid}/autogroup").write_text(str(nice))
        for task in Path(f"/proc/{pid}/task").glob("*"):
            with contextlib.suppress(OSError, ValueError):
                os.setpriority(os.PRIO_PROCESS, int(task.name), nice)
                n += 1
    return n


def browser_cpu_seconds() -> float:
    """CPU seconds of every Chromium process on this machine (``/proc``; 0 where there is none)."""
    total, tick = 0.0, os.sysconf("SC_CLK_TCK")
    for pid in chromium_pids():
        try:
            f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(f[11]) + int(f[12])) / tick
        except (OSError, IndexError, ValueError):
            continue
    return total


def thread_cpu_seconds(threads) -> float:
    """CPU seconds of these threads of this process (``/proc/self/task``)."""
    total, tick = 0.0, os.sysconf("SC_CLK_TCK")
    for t in threads:
        try:
            f = Path(f"/proc/self/task/{t.native_id}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(f[11]) + int(f[12])) / tick
        except (OSError, IndexError, ValueError, TypeError):
            continue
    return total


def clients_cpu_seconds(students) -> float:
    """CPU seconds of the scripted students themselves (their websocket readers, the edits): in
    this process, but the browsers' work, not the server's."""
    return thread_cpu_seconds([students, *(t[0]._reader for t in students.tabs)])


def cpu_now(room) -> float:
    """CPU seconds of the classroom's process and its sessions' processes, read now."""
    for s in room.pool.all():
        s.observe()
    return room.pool.cpu_seconds()


def measure(room, students: Students, seconds: float) -> dict:
    sessions = room.pool.all()
    for s in sessions:
        s.reset_counters()
    b0 = [t[0].bytes for t in students.tabs]
    c0, k0, br0, w0 = cpu_now(room), clients_cpu_seconds(students), browser_cpu_seconds(), time.perf_counter()
    time.sleep(seconds)
    wall = time.perf_counter() - w0
    clients = (clients_cpu_seconds(students) - k0) / wall
    cpu = cpu_now(room) - c0 - clients * wall
    cpu /= wall
    browser = (browser_cpu_seconds() - br0) / wall
    named = [(s.name, c) for s, c in ((s, s.fresh_counters()) for s in sessions) if c.rtf > 0]  # (0: not running)
    counters = [c for _n, c in named]
    worst = max(named, key=lambda nc: nc[1].lateness_p99)[0] if named else "-"
    rates = [(t[0].bytes - b) / wall for t, b in zip(students.tabs, b0, strict=False)]
    return {
        "n": len(sessions),
        "flying": len(counters),
        "rtf": min((c.rtf for c in counters), default=float("nan")),
        "p99": max((c.lateness_p99 for c in counters), default=float("nan")),
        "cpu": cpu,
        "browser": browser,
        "clients": clients,
        "worst": worst,
        "bytes": sum(rates) / len(rates) if rates else float("nan"),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Load test of nrotor-lab's classroom mode")
    ap.add_argument("--max-students", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=5.0, help="measurement per step [s]")
    ap.add_argument("--settle", type=float, default=2.0, help="wait after each join [s]")
    ap.add_argument("--edits-per-s", type=float, default=2.0, help="gain updates per scripted student per second")
    ap.add_argument(
        "--no-stop",
        action="store_true",
        help="go on after real time breaks (the CPU and bytes per student up to --max-students)",
    )
    ap.add_argument("--budget", type=float, default=270.0, help="stop adding students after this long [s]")
    ap.add_argument("--no-browser", action="store_true", help="scripted students only")
    ap.add_argument("--threads", action="store_true", help="every session in this process (no process each)")
    ap.add_argument("--in-step", action="store_true", help="every scripted student edits at the same moment")
    ap.add_argument("--browser-nice", type=int, default=0,
                    help="nice value of the Chromium tab's processes (19: the browser as if on another machine, "
                         "using only what the server leaves)")  # fmt: skip

    ap.add_argument("--default-weight", action="store_true",
                    help="leave this session's CPU weight as it is (as before nrotor-lab raised it, app.cpu_share)")  # fmt: skip
    args = ap.parse_args(argv)
    from app.cpu_share import session_weight

    with session_weight() if not args.default_weight else contextlib.nullcontext(False) as raised:
        print(f"session CPU weight: {'raised, as nrotor-lab raises it' if raised else 'the default'}")
        return run(args)


def run(args) -> int:
    from app.classroom.capacity import HEADROOM, MAX_P99_S, MIN_RTF
    from app.classroom.run import Classroom
    from app.main import prepare_kernels

    t_start = time.perf_counter()
    print(f"bench_classroom: {os.cpu_count()} CPUs, load average at start {os.getloadavg()[0]:.1f}")
    preset = nc.load_preset(PRESET)
    with contextlib.redirect_stdout(sys.stderr):
        prepare_kernels(preset)
    tmp = tempfile.mkdtemp(prefix="nrotor-classroom-bench-")
    os.environ["NROTOR_PRESET_DIR"] = tmp
    room = Classroom(preset, port=0, check_realtime=False, folder=Path(tmp) / "class", processes=not args.threads)
    room.start()
    time.sleep(5.0 if not args.threads else 0.5)  # the first warm session process starts
    c0, w0 = cpu_now(room), time.perf_counter()
    time.sleep(2.0)
    empty = (cpu_now(room) - c0) / (time.perf_counter() - w0)
    print(f"sessions: {'all in this process' if args.threads else 'a process each'}; edits: "
          f"{args.edits_per_s:g}/s per student, {'all at once' if args.in_step else 'each at its own moments'}")  # fmt: skip
    print(f"empty classroom (lobby, instructor server): {100 * empty:.1f} % of a core")
    students = Students(args.edits_per_s, in_step=args.in_step)
    students.start()
    browser_cm = page = None
    rows = []
    try:
        if not args.no_browser:
            from browser import PW_TIMEOUT, chromium

            browser_cm = chromium()
            b = browser_cm.__enter__()
            page = b.new_page(viewport={"width": 1000, "height": 650})
            page.goto(f"http://127.0.0.1:{room.lobby.port}/?name=chromium")
            page.get_by_text(preset.name).first.wait_for(timeout=3 * PW_TIMEOUT)
            if args.browser_nice:
                print(f"the Chromium tab's {renice_browser(args.browser_nice)} threads run at nice {args.browser_nice}")
            print("student 1 is a headless Chromium tab (its CPU is the browser's processes: 'browser CPU', not in "
                  "the server's)")  # fmt: skip
        print(f"{'students':>8} {'flying':>6} {'min RTF':>8} {'p99 ms':>7} {'server CPU':>10} {'CPU/student':>11} "
              f"{'kB/s/tab':>8} {'browser CPU':>11} {'scripted CPU':>12}")  # fmt: skip
        held, broken = None, False
        while len(room.pool.all()) < args.max_students and time.perf_counter() - t_start < args.budget:
            name = f"student{len(room.pool.all()) + 1:02d}"
            tab = raw_student(room, name)
            session = room.pool.get(name)
            deadline = time.monotonic() + 60
            while session.open_tabs == 0 and time.monotonic() < deadline:
                time.sleep(0.05)
            students.add(tab, session.control_uuid("pid", KP), session.gain(*KP))
            time.sleep(args.settle)
            r = measure(room, students, args.seconds)
            r["per"] = (r["cpu"] - empty) / max(1, r["n"])
            ok = r["rtf"] >= MIN_RTF and r["p99"] < MAX_P99_S
            rows.append(r)
            print(f"{r['n']:>8} {r['flying']:>6} {r['rtf']:>8.3f} {1e3 * r['p99']:>7.2f} {100 * r['cpu']:>9.0f}% "
                  f"{100 * r['per']:>10.1f}% {r['bytes'] / 1e3:>8.1f} {100 * r['browser']:>10.0f}%"
                  f"{100 * r['clients']:>12.0f}%{'' if ok else '   real time broken, worst: ' + r['worst']}")  # fmt: skip
            if ok and not broken:
                held = r  # the last step of a run unbroken from the first
            broken = broken or not ok
            if broken and not args.no_stop:
                break
    finally:
        students.stop.set()
        if page is not None:
            page.context.close()
        if browser_cm is not None:
            browser_cm.__exit__(None, None, None)
        for t in students.tabs:
            with contextlib.suppress(Exception):
                t[0].conn.close()
        room.stop()
    print()
    line = f"students held in real time (RTF >= {MIN_RTF}, p99 lateness < {1e3 * MAX_P99_S:.0f} ms): "
    if held is None:
        print(line + "0 (the first step broke it)")
    else:
        print(line + f"{held['n']}" + (" (the limit of this run, not the machine's)" if held is rows[-1] else ""))
    # the cost model from the most students held in real time, else from the most whose engines
    # still got all their time (RTF kept) within the machine's cores: past that the sessions are
    # starved, do less work, and their CPU per student reads too low
    full = [r for r in rows if r["rtf"] >= MIN_RTF and r["cpu"] <= 0.95 * os.cpu_count()] or rows
    model = held or (full[-1] if full else None)
    if model is None:
        return 0
    per = model["per"]
    print(f"server CPU per student: {100 * per:.1f} % of a core ({100 * model['cpu']:.0f} % for {model['n']} "
          f"students, {100 * empty:.1f} % empty); bytes per scripted tab: {model['bytes'] / 1e3:.1f} kB/s")  # fmt: skip
    if per > 0:
        print(f"by that model a 32-core server holds about {int((32 * HEADROOM - empty) / per)} students "
              f"(85 % of 32 cores / {100 * per:.1f} % each); this box ({os.cpu_count()} cores) about "
              f"{int((os.cpu_count() * HEADROOM - empty) / per)}")  # fmt: skip
    print(f"bench_classroom: {time.perf_counter() - t_start:.0f} s, {students.edits} gain edits sent")
    return 0


if __name__ == "__main__":
    sys.exit(main())
