"""``nrotor-lab [PRESET] [--host 127.0.0.1] [--port 8080]``: the browser dashboard.

Starts the viser server at once (the page shows 'preparing'), loads the Numba kernels
(compiled on the first start, from the on-disk cache afterwards) with progress in the
terminal, then starts the engine on PRESET (default: the Crazyflie) flying its reference
and builds the dashboard. Ctrl-C stops cleanly.
"""

from __future__ import annotations

import argparse
import ipaddress
import logging
import signal
import socket
import sys
import threading
import time
from pathlib import Path

from nrotor_core.errors import escape_text
from nrotor_core.userpresets import SHIPPED_DIR

from .cpu_share import session_weight

DEFAULT_PRESET = "crazyflie2"
LOOPBACK = {"127.0.0.1", "localhost", "::1"}
#: hosts that mean "every interface of this machine"
ANY_HOST = {"0.0.0.0": socket.AF_INET, "": socket.AF_INET, "::": socket.AF_INET6}
#: the dashboard's engine: 30 s of history for the plots; real-time scheduling of its thread
#: where the system permits it (nrotor_core.engine.realtime), so the flight keeps its deadlines
#: while the browser and the dashboard's own work share the cores
ENGINE_OPTIONS = {"history_seconds": 30.0, "realtime": True}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="nrotor-lab",
        description="Tune the PID/LQR controller of an N-rotor vehicle while it flies, in your browser.",
    )
    ap.add_argument("preset", nargs="?", default=DEFAULT_PRESET,
                    help="a preset file, or the name of a shipped or saved preset (default: crazyflie2)")  # fmt: skip
    ap.add_argument("--host", default="127.0.0.1",
                    help="address to listen on (default 127.0.0.1: this computer only; 0.0.0.0 exposes it "
                         "to your network)")  # fmt: skip
    ap.add_argument("--port", type=int, default=8080, help="port (default 8080; the next free one if taken)")
    ap.add_argument(
        "--classroom",
        action="store_true",
        help="classroom mode: each student who opens the page gets a private session (app/classroom)",
    )
    ap.add_argument(
        "--instructor-token",
        metavar="T",
        help="with --classroom: the instructor token (default: a random one, printed)",
    )
    ap.add_argument(
        "--keep-minutes",
        type=float,
        default=30.0,
        metavar="M",
        help="with --classroom: keep a session M minutes after its last tab closes, then save and free it",
    )
    ap.add_argument("--max-students", type=int, default=None, metavar="N", help="with --classroom: at most N sessions")
    ap.add_argument("--eom", metavar="FILE",
                    help="fly your equations of motion (state_derivative in FILE) with the lab's stabilising "
                         "controller (with --controller: yours); reloaded whenever FILE is saved")  # fmt: skip
    ap.add_argument("--controller", metavar="FILE",
                    help="fly your controller (FILE) on the lab's vehicle (with --eom: on yours); its PARAMS become "
                         "sliders; reloaded whenever FILE is saved")  # fmt: skip
    return ap


def resolve_preset(arg: str) -> Path:
    """A file path, or a shipped / saved preset name (with or without ``.yaml``).

    The one resolver every ``nrotor`` command uses too
    (:func:`nrotor_core.userpresets.resolve_preset`); raises ``nc.PresetError``
    listing the known names.
    """
    from nrotor_core.userpresets import resolve_preset as resolve

    return resolve(arg, SHIPPED_DIR)


def interface_addresses(family=socket.AF_INET) -> list[str]:
    """This machine's addresses of ``family`` on its network interfaces, loopback excluded.

    Linux: every interface's address (``SIOCGIFADDR``) for IPv4, ``/proc/net/if_inet6`` for
    IPv6; elsewhere the addresses the host name resolves to. Link-local IPv6 addresses are left
    out (a browser needs the interface name with them).
    """
    found: list[str] = []

    def add(addr: str) -> None:
        try:
            ip = ipaddress.ip_address(addr.split("%")[0])
        except ValueError:
            return
        if not (ip.is_loopback or ip.is_unspecified or ip.is_link_local) and str(ip) not in found:
            found.append(str(ip))

    if family == socket.AF_INET:
        try:
            import fcntl
            import struct

            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                for _index, name in socket.if_nameindex():
                    try:
                        req = struct.pack("256s", name.encode()[:15])
                        add(socket.inet_ntoa(fcntl.ioctl(s.fileno(), 0x8915, req)[20:24]))  # SIOCGIFADDR
                    except OSError:  # an interface without an IPv4 address
                        pass
        except (ImportError, OSError, AttributeError):
            pass
    else:
        try:
            for line in Path("/proc/net/if_inet6").read_text().splitlines():
                hexaddr = line.split()[0]
                add(str(ipaddress.IPv6Address(int(hexaddr, 16))))
        except (OSError, ValueError, IndexError):
            pass
    if not found:
        try:
            for info in socket.getaddrinfo(socket.gethostname(), None, family):
                add(info[4][0])
        except OSError:
            pass
    return found


def _url(host: str, port: int) -> str:
    return f"http://[{host}]:{port}/" if ":" in host else f"http://{host}:{port}/"


def listen_urls(host: str, port: int) -> tuple[list[str], list[str]]:
    """``(on this computer, from other machines)``: the URLs that open the dashboard.

    For 0.0.0.0 (or ::) the second list holds an address of every network interface of this
    machine (:func:`interface_addresses`), for another host that host.
    """
    if host in LOOPBACK:
        return [_url(host if host != "localhost" else "127.0.0.1", port)], []
    family = ANY_HOST.get(host)
    if family is None:
        return [], [_url(host, port)]
    local = "127.0.0.1" if family == socket.AF_INET else "::1"
    return [_url(local, port)], [_url(a, port) for a in interface_addresses(family)]


class OneLineFormatter(logging.Formatter):
    """Each log message on one line with its non-printable characters escaped (``escape_text``): a
    student's name or a preset's field quoted in a message can neither forge a line nor send
    escape sequences to the terminal. A traceback, if any, follows on its own lines as usual."""

    def format(self, record: logging.LogRecord) -> str:
        saved = record.msg, record.args
        record.msg, record.args = escape_text(record.getMessage()), None
        try:
            return super().format(record)
        finally:
            record.msg, record.args = saved


def announce(host: str, port: int, name: str, say=print) -> None:
    """The lines that say where to open the dashboard (and, off loopback, who else can); ``name``
    (a preset's, from its file) is printed escaped, on one line (:func:`nrotor_core.errors.escape_text`)."""
    name = escape_text(name)
    here, network = listen_urls(host, port)
    if host not in LOOPBACK:
        say(f"nrotor-lab: WARNING: listening on {host}, not only on this computer: anyone who can reach "
            f"this address on your network can open the dashboard and change the simulation.")  # fmt: skip
    first = (here or network)[0]
    say(f"nrotor-lab: open {first}   ({name}; Ctrl-C to stop)")
    if here and network:
        say("nrotor-lab: from other machines: " + "  ".join(network))
    elif here and host in ANY_HOST:
        say("nrotor-lab: no network address of this machine found: other machines cannot reach it")


class _Ticker:
    """Elapsed seconds on one terminal line while a slow stage runs."""

    def __init__(self, label: str, stream=None):
        self.label = label
        self.stream = stream if stream is not None else sys.stdout  # the one in force now, not at import
        self._stop = threading.Event()
        self._tty = self.stream.isatty()

    def __enter__(self):
        self.t0 = time.perf_counter()
        if self._tty:
            self.stream.write(f"  {self.label} ...")
            self.stream.flush()
            self._thread = threading.Thread(target=self._run, daemon=True)
            self._thread.start()
        return self

    def _run(self):
        while not self._stop.wait(0.5):
            self.stream.write(f"\r  {self.label} ... {time.perf_counter() - self.t0:4.0f} s")
            self.stream.flush()

    def __exit__(self, *exc):
        self._stop.set()
        self.elapsed = time.perf_counter() - self.t0
        self.stream.write(f"{chr(13) if self._tty else ''}  {self.label} ... {self.elapsed:.1f} s\n")
        self.stream.flush()
        return False


def prepare_kernels(preset, say=print) -> float:
    """Compile (first start) or load (cached) the closed-loop kernels; returns seconds taken."""
    from nrotor_core import _numba_setup
    from nrotor_core.simulation import setup_loop, simulate

    cache = _numba_setup.cache_dir()
    cached = cache.is_dir() and any(cache.rglob("*.nbi"))
    say("Loading the simulation kernels from the cache" if cached
        else f"Compiling the simulation kernels (first start only, 10-60 s; cached in {cache})")  # fmt: skip
    t0 = time.perf_counter()
    with _Ticker("[1/2] reference, controller and allocation kernels"):
        setup_loop(preset)
    with _Ticker("[2/2] closed-loop kernel"):
        simulate(preset, duration=2 * preset.simulation.dt)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    with session_weight():  # the server's threads hold the GIL the engine's thread needs (app.cpu_share)
        return _main(argv)


def _main(argv=None) -> int:
    args = _parser().parse_args(argv)
    handler = logging.StreamHandler()
    handler.setFormatter(OneLineFormatter("nrotor-lab: %(levelname)s: %(message)s"))
    logging.basicConfig(level=logging.WARNING, handlers=[handler])
    t_start = time.perf_counter()
    print("nrotor-lab: starting")
    import nrotor_core as nc

    try:
        path = resolve_preset(args.preset)
        preset = nc.load_preset(path)
    except (FileNotFoundError, nc.PresetError) as err:
        print(f"nrotor-lab: {escape_text(err)}", file=sys.stderr)
        return 2

    if args.classroom:  # a private session per student (app/classroom)
        from .classroom.run import run_classroom

        return run_classroom(args, preset)
    from .server import Dashboard, make_server, show_preparing, stop_server

    try:
        server = make_server(args.host, args.port)
    except OSError as err:
        print(f"nrotor-lab: cannot listen on {args.host}:{args.port} ({err})", file=sys.stderr)
        return 2
    port = server.get_port()
    if port != args.port:
        print(f"nrotor-lab: port {args.port} is taken, using {port}")
    announce(args.host, port, preset.name)

    stop = threading.Event()

    def on_signal(signum, _frame):
        if stop.is_set() or not ready.is_set():  # a second Ctrl-C, or one while preparing: leave now
            raise KeyboardInterrupt
        stop.set()

    ready = threading.Event()
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    engine = dashboard = session = None
    try:
        layout = show_preparing(server, "loading the simulation kernels (the first start compiles them, "
                                        "10-60 s)")  # fmt: skip
        prepare_kernels(preset)
        if args.eom or args.controller:  # a student's file flies (nrotor_core.exercises.session)
            from nrotor_core.exercises.session import ExerciseSession
            from nrotor_core.exercises.student_runner import warm_up

            warm_up(preset)
            if args.controller:
                session = ExerciseSession("controller", args.controller, preset, eom=args.eom, **ENGINE_OPTIONS)
            else:
                session = ExerciseSession("eom", args.eom, preset, **ENGINE_OPTIONS)
            if session.error is not None:
                print(f"nrotor-lab: {escape_text(session.error)} (the simulation waits until the file is saved fixed)")
            session.start()
            engine = session.engine
        else:
            from nrotor_core.engine import Engine

            engine = Engine(preset, **ENGINE_OPTIONS)
            engine.start()
        # the Exercise tab flies files of this computer: offered only where no one else's browser can reach it
        dashboard = Dashboard(server, engine, SHIPPED_DIR, layout=layout, exercise=session,
                              own_code=args.host in LOOPBACK)  # fmt: skip
        dashboard.start()
        ready.set()
        print(f"nrotor-lab: ready in {time.perf_counter() - t_start:.1f} s, flying {escape_text(preset.name)}")
        while not stop.wait(0.5):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        print("\nnrotor-lab: stopping")
        if dashboard is not None:
            dashboard.stop()
        if session is not None:
            session.stop()
        if engine is not None:
            engine.stop()
        stop_server(server)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    print("nrotor-lab: stopped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
