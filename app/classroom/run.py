"""``nrotor-lab --classroom [PRESET]``: the lobby, the instructor's page and the student sessions.

Ports: the lobby on ``--port`` (the one address students are given), the instructor's page
on the next free port after it, each student's session on the next free one after that. The
instructor token is printed once at start (or given with ``--instructor-token``) and never
logged. Ctrl-C saves every student's preset to the class folder and stops.
"""

from __future__ import annotations

import secrets
import signal
import threading
import time

from nrotor_core.userpresets import SHIPPED_DIR

#: the shortest instructor token accepted from the command line
MIN_TOKEN = 8


class Classroom:
    """Everything of one lab session, made and stopped together.

    ``processes``: every student's session in a child process of its own
    (:mod:`app.classroom.remote`; what ``nrotor-lab --classroom`` does, so the sessions use every
    core), or all in this process (the default: the tests reach into each session's engine).
    """

    def __init__(self, preset, *, host: str = "127.0.0.1", port: int = 8080, token: str | None = None,
                 keep_minutes: float = 30.0, max_students: int | None = None, check_realtime: bool = True,
                 shipped_dir=SHIPPED_DIR, folder=None, processes: bool = False):  # fmt: skip
        from .capacity import Capacity
        from .instructor import InstructorConsole
        from .lobby import Lobby
        from .sessions import SessionPool

        self.token = token or secrets.token_urlsafe(12)
        # the capacity model counts the CPU of every session's process (processes=True) with this one's
        self.pool = None
        self.capacity = Capacity(max_sessions=max_students, check_realtime=check_realtime, cpu=self._cpu_seconds)
        self.lobby = None
        self.instructor = None
        self.pool = SessionPool(preset, host=host, first_port=port + 2 if port else 0, shipped_dir=shipped_dir,
                                keep_minutes=keep_minutes, capacity=self.capacity, folder=folder,
                                processes=processes)  # fmt: skip
        self.capacity.calibrate(0.3)
        try:
            self.instructor = InstructorConsole(self.pool, host=host, port=port + 1 if port else 0)
            self.lobby = Lobby(self.pool, self.instructor, self.token, host=host, port=port)
            if port:
                self.pool.first_port = max(self.lobby.port, self.instructor.port) + 1
        except BaseException:
            self.stop()
            raise

    def _cpu_seconds(self) -> float:
        return time.process_time() if self.pool is None else self.pool.cpu_seconds()

    def start(self) -> None:
        self.pool.start()
        self.instructor.start()
        self.lobby.start()

    def stop(self) -> None:
        for part in (self.lobby, self.instructor, self.pool):
            if part is not None:
                part.stop()


def run_classroom(args, preset) -> int:
    """The classroom command (``args`` from ``nrotor-lab``'s parser)."""
    from ..main import announce, prepare_kernels

    token = args.instructor_token
    if token is not None and len(token) < MIN_TOKEN:
        print(f"nrotor-lab: --instructor-token must have at least {MIN_TOKEN} characters")
        return 2
    if args.keep_minutes <= 0:
        print("nrotor-lab: --keep-minutes must be positive")
        return 2
    print("nrotor-lab: classroom mode")
    prepare_kernels(preset)
    try:
        room = Classroom(preset, host=args.host, port=args.port, token=token, keep_minutes=args.keep_minutes,
                         max_students=args.max_students, processes=True)  # fmt: skip
    except OSError as err:
        print(f"nrotor-lab: cannot listen on {args.host}:{args.port} ({err})")
        return 2
    room.start()
    announce(
        args.host, room.lobby.port, f"classroom, {preset.name}: students open this and enter their name"
    )  # (escaped)
    host = "127.0.0.1" if args.host in ("0.0.0.0", "", "localhost") else args.host
    shown = f"[{host}]" if ":" in host else host
    print(f"nrotor-lab: instructor: http://{shown}:{room.lobby.port}/instructor?token={room.token}")
    print(f"nrotor-lab: presets are saved to {room.pool.folder}/<name>/ when a session is freed "
          f"({args.keep_minutes:g} min after its last tab closes) and at stop")  # fmt: skip
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        while not stop.wait(0.5):
            pass
    finally:
        print("\nnrotor-lab: stopping (saving every student's preset)")
        t0 = time.perf_counter()
        room.stop()
        for s, h in previous.items():
            signal.signal(s, h)
        print(f"nrotor-lab: stopped ({time.perf_counter() - t0:.1f} s)")
    return 0
