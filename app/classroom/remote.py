"""A student session in a process of its own: the classroom's sessions beside each other on every core.

In one process every session's engine, dashboard and viser loop share one interpreter lock,
so a classroom there holds what one core holds, and one student's burst of work (an analysis
after a change) delays every other student's flight. With ``processes=True`` (what
``nrotor-lab --classroom`` uses) each :class:`~app.classroom.sessions.StudentSession` lives in
a child process of its own and this process keeps only a :class:`ProcessSession`, which
answers what the pool, the instructor's overview and the projector ask of a session (the
methods under "what the class reads and does" of ``StudentSession``) by a request over a pipe.

* :class:`Spares` keeps one child process warm (Python, the simulation kernels and viser
  imported), so a student's session starts in about a second instead of the seconds of a
  fresh interpreter; the next spare starts in the background.
* :func:`serve` is the child's main: it waits for its student, makes the session (its own
  viser server on a port of its own, opened only with the session's key, as in one process)
  and answers requests until it is told to close or this process goes away (the pipe closes:
  the child saves nothing, the parent saved what it last read).
* A child that dies takes only its own student's flight with it: the next request says so
  (:attr:`ProcessSession.alive` false), the pool's monitor frees the session and saves the
  preset the child last reported (the parent reads it after every change of configuration).

A child ignores SIGINT (Ctrl-C in the terminal reaches the whole process group): the parent
stops the class in order, saving every preset, and then closes the children.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Connection
from pathlib import Path

log = logging.getLogger("nrotor-lab")

#: wall seconds a child may take to start (import, load the kernels) and to make a session
START_S = 120.0
#: wall seconds one request may take before the child is held to be hung
REQUEST_S = 30.0
#: warm processes kept ready
SPARES = 1


class SessionGone(RuntimeError):
    """The session's process has ended (or stopped answering)."""


# ------------------------------------------------------------------ the child
def child_main(fd: int) -> None:
    """The child's entry (``python -c``, see :meth:`Spares._spawn`): the pipe to the parent is
    ``fd``, and its first message is the class preset."""
    conn = Connection(fd)
    try:
        preset = conn.recv()
    except EOFError:
        return
    serve(conn, preset)


def serve(conn, preset) -> None:
    """A child process's main (see the module notes); ``preset``: the class preset, whose
    kernels are loaded before the child says it is warm."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from ..main import prepare_kernels
    from .sessions import StudentSession

    prepare_kernels(preset)  # from the cache the parent filled (the child's output goes nowhere: Spares._spawn)
    conn.send(("warm", os.getpid()))
    try:
        spec = conn.recv()
    except EOFError:
        return
    if spec is None:
        return
    try:
        name, preset, kw = spec
        session = StudentSession(name, preset, **kw)
    except Exception as err:  # noqa: BLE001 - said to the parent, which tells the student
        conn.send(("error", f"{type(err).__name__}: {err}"))
        return
    conn.send(("ok", {"port": session.port, "ws_path": session.ws_path, "key": session.key}))
    handler = _Handler(session)
    try:
        while True:
            try:
                method, args = conn.recv()
            except (EOFError, OSError):
                break
            if method == "close":
                break
            try:
                conn.send(("ok", handler.answer(method, args)))
            except Exception as err:  # noqa: BLE001 - the parent raises it in its own thread
                conn.send(("error", f"{type(err).__name__}: {err}"))
    finally:
        session.close()
        with contextlib.suppress(OSError):
            conn.send(("ok", None))


class _Handler:
    """The requests a child answers, on its :class:`~app.classroom.sessions.StudentSession`."""

    def __init__(self, session):
        self.s = session

    def answer(self, method: str, args: tuple):
        s = self.s
        if method == "state":
            s.observe()
            s.keep_frozen()
            c = s.counters
            return {"status": s.status, "open_tabs": s.open_tabs, "closed_for": s.closed_for,
                    "running_for": None if s.running_since is None else time.monotonic() - s.running_since,
                    "last_change": s.last_change, "version": s.engine.config_version, "counters": c,
                    "cpu": time.process_time(), "uploads_refused": s.uploads_refused,
                    "realtime": s.realtime}  # fmt: skip
        if method == "counters":  # fresh, where the state's are as of the monitor's last look
            return s.counters
        if method == "reset_counters":
            return s.engine.reset_counters()
        if method == "preset_text":
            return s.preset_text()
        if method == "row":
            return s.row()
        if method == "frame":
            return s.frame(*args)
        if method == "notify":
            return s.notify(*args)
        if method == "push_preset":
            return s.push_preset(*args)
        if method == "push_event":
            return s.push_event(*args)
        if method == "set_frozen":
            return s.set_frozen(*args)
        if method == "run_if":
            return s.run_if(*args)
        if method == "control_uuid":  # for tests and the load test's scripted tabs
            return s.control_uuid(*args)
        if method == "gain":
            return s.gain(*args)
        raise ValueError(f"no request {method!r}")


# ------------------------------------------------------------------ the parent
def _reported(key: str, doc: str | None = None) -> property:
    """A read-only attribute of :class:`ProcessSession`: ``key`` of the child's last state answer."""
    return property(lambda self: self._state[key], doc=doc or f"``{key}`` as the child last reported it.")


class ProcessSession:
    """This process's handle on a session in a child process (see the module notes).

    Reads what the monitor's :meth:`observe` last fetched (tabs, status, counters, CPU) without
    a request; everything else is one request, answered in order.
    """

    def __init__(self, name: str, process, conn, ready: dict):
        self.name = name
        self.key = ready["key"]
        self.port = ready["port"]
        self.ws_path = ready["ws_path"]
        self._process = process
        self._conn = conn
        self._lock = threading.Lock()
        self.alive = True
        self.why_gone = ""
        self.created = time.time()
        self.running_since = None
        self._state = {"status": "paused", "open_tabs": 0, "closed_for": 0.0, "running_for": None,
                       "last_change": time.time(), "version": None, "counters": None, "cpu": 0.0,
                       "uploads_refused": 0, "realtime": False}  # fmt: skip
        self._preset_text = None  # the configuration as last read (saved if the process dies)
        self._text_version = None
        self.observe()

    @property
    def pid(self) -> int:
        """The session process's id."""
        return self._process.pid

    # ------------------------------------------------------------ requests
    def _call(self, method: str, *args):
        with self._lock:
            if not self.alive:
                raise SessionGone(f"the session of {self.name} has ended ({self.why_gone})")
            try:
                self._conn.send((method, args))
                if not self._conn.poll(REQUEST_S):
                    raise TimeoutError(f"no answer in {REQUEST_S:.0f} s")
                status, value = self._conn.recv()
            except (EOFError, OSError, TimeoutError) as err:
                self._gone(f"its process ended: {type(err).__name__} {err}".strip())
                raise SessionGone(f"the session of {self.name} has ended ({self.why_gone})") from None
        if status == "error":
            raise RuntimeError(value)
        return value

    def _gone(self, why: str) -> None:
        self.alive = False
        try:  # a process killed just now may not have been reaped yet when its socket closes
            code = self._process.wait(1.0)
        except subprocess.TimeoutExpired:
            code = None
        self.why_gone = why if code is None else f"{why}; exit code {code}"
        self._state = dict(self._state, status="error", open_tabs=0)

    # ------------------------------------------------------------ what the class reads
    def observe(self) -> None:
        """The monitor's look (one request): tabs, status, counters, CPU; the preset text after a change."""
        try:
            st = self._call("state")
        except SessionGone:
            return
        self._state = st
        self.running_since = None if st["running_for"] is None else time.monotonic() - st["running_for"]
        if st["version"] != self._text_version:
            with contextlib.suppress(SessionGone, RuntimeError):
                self._preset_text = self._call("preset_text")
                self._text_version = st["version"]

    # what the child reported at the monitor's last look (its "state" answer)
    status = _reported("status")
    counters = _reported("counters")
    open_tabs = _reported("open_tabs")
    closed_for = _reported("closed_for")
    last_change = _reported("last_change")
    uploads_refused = _reported("uploads_refused")
    realtime = _reported("realtime")
    cpu_seconds = _reported("cpu", "The child's CPU seconds as last read.")

    def url(self, host: str) -> str:
        from .sessions import session_url

        return session_url(host, self.port, self.ws_path)

    def preset_text(self) -> str:
        """The flying configuration as a preset file (what the child last reported, if it has ended)."""
        try:
            return self._call("preset_text")
        except SessionGone:
            if self._preset_text is None:
                raise
            return self._preset_text

    def row(self):
        from .overview import Row

        if not self.alive:
            return Row(self.name, "-", "error", self.why_gone, {}, self.last_change, 0)
        return self._call("row")

    def frame(self, seconds, version=None):
        return self._call("frame", seconds, version)

    def fresh_counters(self):
        """The engine's counters now (``counters``: as of the monitor's last look)."""
        return self._call("counters")

    def reset_counters(self) -> None:
        self._call("reset_counters")

    def control_uuid(self, group: str, key) -> str:
        return self._call("control_uuid", group, tuple(key))

    def gain(self, loop: str, axis: str, term: str) -> float:
        return self._call("gain", loop, axis, term)

    # ------------------------------------------------------------ what the class does
    def notify(self, title: str, text: str) -> None:
        self._call("notify", title, text)

    def push_preset(self, preset, label: str) -> None:
        self._call("push_preset", preset, label)

    def push_event(self, label: str) -> None:
        self._call("push_event", label)

    def set_frozen(self, frozen: bool) -> None:
        self._call("set_frozen", bool(frozen))

    def keep_frozen(self) -> None:
        """Done by the child at each :meth:`observe`."""

    def run_if(self, wanted: bool) -> None:
        self._call("run_if", bool(wanted))

    def close(self, timeout: float = 10.0) -> None:
        """Close the session and end its process (killed if it does not end in ``timeout``)."""
        with self._lock:
            if self.alive:
                with contextlib.suppress(EOFError, OSError):
                    self._conn.send(("close", ()))
                    if self._conn.poll(timeout):
                        self._conn.recv()
            self.alive = False
            self.why_gone = self.why_gone or "closed"
        _end(self._process, timeout, self.name)
        with contextlib.suppress(OSError):
            self._conn.close()


class Spares:
    """Warm child processes (:data:`SPARES`), each waiting for its student (see the module notes)."""

    def __init__(self, preset, count: int = SPARES):
        self._preset = preset
        self._count = count
        self._ready: list = []  # (process, conn) started; warm once their first message came
        self._lock = threading.Lock()
        self._closed = False

    def _spawn(self):
        """A fresh interpreter (never a fork of this process and its threads; not multiprocessing's
        spawn either, which runs the parent's main script again) on one end of a socket pair.
        Its standard output goes nowhere (the parent has printed the kernels' progress once);
        its log and any traceback go to this process's standard error."""
        ours, theirs = socket.socketpair()
        root = str(Path(__file__).resolve().parents[2])  # the folder holding app/ and nrotor_core/
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, (root, os.environ.get("PYTHONPATH")))))
        code = "import sys; from app.classroom.remote import child_main; child_main(int(sys.argv[1]))"
        try:
            p = subprocess.Popen([sys.executable, "-c", code, str(theirs.fileno())], pass_fds=(theirs.fileno(),),
                                 env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)  # fmt: skip
        finally:
            theirs.close()
        conn = Connection(ours.detach())
        conn.send(self._preset)
        return p, conn

    def fill(self) -> None:
        """Start spares up to the count (they warm in the background)."""
        with self._lock:
            while not self._closed and len(self._ready) < self._count:
                self._ready.append(self._spawn())

    def _take(self):
        with self._lock:
            got = self._ready.pop(0) if self._ready else None
        if got is None:
            got = self._spawn()
        threading.Thread(target=self.fill, name="nrotor-lab-spare", daemon=True).start()
        return got

    def session(self, name: str, preset, **kw) -> ProcessSession:
        """``name``'s session, made in a warm process (``kw``: :class:`StudentSession`'s options)."""
        process, conn = self._take()
        try:
            deadline = time.monotonic() + START_S
            for want in ("warm", None):
                if not conn.poll(max(0.0, deadline - time.monotonic())):
                    raise TimeoutError(f"the session process did not start in {START_S:.0f} s")
                status, value = conn.recv()
                if want == "warm":
                    if status != "warm":
                        raise RuntimeError(f"the session process said {status!r}")
                    conn.send((name, preset, kw))
                elif status != "ok":
                    raise RuntimeError(value)
        except BaseException:
            with contextlib.suppress(OSError):
                conn.close()
            _end(process, 0.0, name)
            raise
        return ProcessSession(name, process, conn, value)

    def close(self) -> None:
        with self._lock:
            self._closed = True
            spares, self._ready = self._ready, []
        for process, conn in spares:
            with contextlib.suppress(OSError):
                conn.send(None)
                conn.close()
            _end(process, 5.0, "a spare")


def _end(process, timeout: float, who: str) -> None:
    """Wait ``timeout`` s for ``process`` to end, then kill it."""
    try:
        process.wait(timeout)
        return
    except subprocess.TimeoutExpired:
        if timeout > 0:
            log.error("the session process of %s did not end; killing it", who)
    process.kill()
    with contextlib.suppress(subprocess.TimeoutExpired):
        process.wait(2.0)
