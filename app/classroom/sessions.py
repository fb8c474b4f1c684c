"""Student sessions: one private flight and dashboard per student name, kept, paused and freed.

A :class:`StudentSession` is what ``nrotor-lab`` is for one user, made per student: its own
:class:`~nrotor_core.engine.Engine`, its own viser server (a port of its own, opened only with
the session's key: :mod:`app.classroom.gate`) and its own unchanged :class:`app.server.Dashboard`.
Nothing is shared between two sessions but the process, so a change, a crash or an error in
one reaches no other; with ``SessionPool(processes=True)`` (what ``nrotor-lab --classroom``
does) not even that: each session lives in a child process (:mod:`app.classroom.remote`) and
the pool holds a :class:`~app.classroom.remote.ProcessSession` that answers the same methods.
The pool, the instructor's overview and the projector use only those methods (under "what the
class reads and does"), never a session's engine or dashboard.

A session pauses its flight when its last tab closes and resumes it when a tab opens again,
unless the student paused it or the instructor froze the class. :class:`SessionPool` makes
the sessions (the same name always gets the same session while it is kept) and frees a
session whose last tab has been closed for ``keep_minutes``: its configuration is saved first
as ``<class_dir>/<name>/<name>.yaml``, and a later session of that name starts from that file.
A monitor thread samples the CPU for :class:`~app.classroom.capacity.Capacity`.
"""

from __future__ import annotations

import contextlib
import hmac
import logging
import os
import secrets
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import nrotor_core as nc
from nrotor_core.userpresets import SHIPPED_DIR, check_name, user_preset_dir

from .capacity import Capacity, Verdict
from .gate import install_gate

log = logging.getLogger("nrotor-lab")

#: wall seconds between two looks at every session (tabs, expiry, last change, CPU)
MONITOR_S = 0.5
#: a student engine's chunk [s of wall time]: twice the single-user engine's, which halves the
#: simulation thread's Python work per second (a chunk's bookkeeping, not its steps) while the
#: dashboard, drawing at 30 Hz at most, sees no difference
CHUNK_S = 0.01


def student_name(raw) -> str:
    """A student's name as typed (surrounding spaces dropped), or ``PresetError`` saying why not.

    The rule of preset names (:func:`nrotor_core.userpresets.check_name`: letters, digits,
    space, ``_ . -``, 1-64 characters): the name is also the student's folder on the server.
    """
    name = raw.strip() if isinstance(raw, str) else raw
    try:
        return check_name(name)
    except nc.PresetError as err:
        raise nc.PresetError(str(err).replace("a preset name", "a name")) from None


def session_url(host: str, port: int, ws_path: str) -> str:
    """A session's page for a browser that reached the server as ``host`` (its Host header, port
    dropped): viser's page on the session's port, its websocket on the session's key path."""
    h = f"[{host}]" if ":" in host and not host.startswith("[") else host
    return f"http://{h}:{port}/?websocket=ws://{h}:{port}{ws_path}"


def class_dir() -> Path:
    """Where students' presets are saved: ``<user preset folder>/classroom``."""
    return user_preset_dir() / "classroom"


def write_atomic(path: Path, text: str) -> None:
    """``text`` into ``path`` through a temporary file in the same folder (never half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=path.suffix, dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@dataclass(frozen=True)
class Frame:
    """What the projector draws of a session (:meth:`StudentSession.frame`)."""

    version: object
    vehicle: object  # None: the configuration is the version asked about
    estimating: bool | None
    snapshot: object
    history: object


@dataclass
class Opened:
    """What :meth:`SessionPool.open` gives: the session, or why none was made."""

    session: StudentSession | None
    refused: str = ""
    created: bool = False


class StudentSession:
    """One student's engine, viser server and dashboard (see the module notes)."""

    def __init__(self, name: str, preset, *, host: str, port: int, shipped_dir=SHIPPED_DIR,
                 history_seconds: float = 30.0, on_tabs=None, user_dir=None, frozen: bool = False,
                 chunk_seconds: float = CHUNK_S):  # fmt: skip
        from nrotor_core.engine import Engine

        from ..server import Dashboard, make_server, stop_server

        self.name = name
        self.key = secrets.token_urlsafe(18)
        self.created = time.time()
        self.last_change = time.time()
        self.tabs: set = set()
        self.uploads_refused = 0  # uploads dropped by the gate for their size
        self.closed_since = time.monotonic()  # when its last tab closed (now: none has opened yet)
        self.auto_paused = True  # paused because no tab is open (the first tab starts it)
        self.running_since = None  # monotonic time the flight last started running
        self.frozen = bool(frozen)  # the instructor froze the class: no tab resumes the flight
        self._on_tabs = on_tabs
        self._seen_version = None
        self._lock = threading.Lock()
        # real-time scheduling where the server permits it: each flight keeps its deadlines while
        # many sessions and their dashboards share the cores (nrotor_core.engine.realtime)
        self.engine = Engine(preset, history_seconds=history_seconds, chunk_seconds=chunk_seconds,
                             realtime=True, name=f"student {name}")  # fmt: skip
        self.engine.start(paused=True)
        self.server = None
        try:
            self.server = make_server(host, port)
            install_gate(self.server, self._allowed, on_upload_refused=self._upload_refused)
            # the student's Presets tab saves to and lists the student's own folder only
            self.dashboard = Dashboard(self.server, self.engine, shipped_dir, user_dir=user_dir, own_code=False)
            self.dashboard.start()
        except BaseException:
            self.engine.stop()
            if self.server is not None:
                stop_server(self.server)
            raise
        self.server.on_client_connect(self._opened)
        self.server.on_client_disconnect(self._closed)
        self._seen_version = self.engine.config_version

    # ------------------------------------------------------------ access
    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def ws_path(self) -> str:
        return f"/s/{self.key}"

    def _allowed(self, path: str) -> bool:
        return hmac.compare_digest(path.rstrip("/").encode(), self.ws_path.encode())

    def _upload_refused(self, client_id, filename: str, size: int) -> None:
        from nrotor_core.yamlio import MAX_PRESET_BYTES

        self.uploads_refused += 1
        client = self.server.get_clients().get(client_id)
        if client is None:
            return
        if size > MAX_PRESET_BYTES:
            why = f"{filename} has {size / 2**20:.1f} MiB; a preset file may have at most {MAX_PRESET_BYTES / 2**20:.0f} MiB."
        else:
            why = f"{filename}: this tab's other uploads have not finished yet; try again once they have."
        client.add_notification("Upload refused", why, color="red", with_close_button=True)

    def url(self, host: str) -> str:
        return session_url(host, self.port, self.ws_path)

    # ------------------------------------------------------------ tabs
    def _opened(self, client) -> None:
        with self._lock:
            self.tabs.add(client.client_id)
        self._tabs_changed(True)

    def _closed(self, client) -> None:
        with self._lock:
            self.tabs.discard(client.client_id)
            if not self.tabs:
                self.closed_since = time.monotonic()
        self._tabs_changed(False)

    def _tabs_changed(self, opened: bool) -> None:
        """A tab opened (the flight resumes if it was paused for want of one, unless the class is
        frozen) or closed (the last one: the flight pauses); viser's event loop calls it."""
        if opened and self.auto_paused and not self.frozen:
            self.auto_paused = False
            self.run_if(True)
        elif not opened and self.open_tabs == 0 and self.engine.status == "running":
            self.auto_paused = True
            self.run_if(False)
        if self._on_tabs is not None:
            self._on_tabs(self, opened)

    @property
    def open_tabs(self) -> int:
        with self._lock:
            return len(self.tabs)

    def request(self, key, fn, what: str | None = None) -> None:
        """``fn()`` in this session's request worker, in order with the student's own requests."""
        self.dashboard.submitter.call(("classroom", key), fn, what)

    def run_if(self, wanted: bool) -> None:
        """Pause (``False``) or resume (``True``) the flight through the request worker."""

        def apply():
            eng = self.engine
            if wanted and eng.status == "paused":
                eng.resume()
            elif not wanted and eng.status == "running":
                eng.pause()

        self.request("run", apply)

    def observe(self) -> None:
        """The monitor's look: when the configuration last changed, since when the flight runs."""
        v = self.engine.config_version
        if v != self._seen_version:
            self._seen_version = v
            self.last_change = time.time()
        running = self.engine.status == "running"
        if running and self.running_since is None:
            self.running_since = time.monotonic()
        elif not running:
            self.running_since = None

    def preset_text(self) -> str:
        """The flying configuration as a preset file named after the student."""
        return nc.dump_preset(self.engine.preset.replace(name=self.name, source=None))

    # ------------------------------------------------------------ what the class reads and does
    # (the pool, the instructor's overview and the projector use only these; a
    # :class:`~app.classroom.remote.ProcessSession` answers the same from its own process)
    @property
    def status(self) -> str:
        return self.engine.status

    @property
    def counters(self):
        return self.engine.counters

    @property
    def realtime(self) -> bool:
        """Whether the flight's thread runs under real-time scheduling (``Engine.realtime``)."""
        return self.engine.realtime

    def fresh_counters(self):
        return self.engine.counters

    def reset_counters(self) -> None:
        self.engine.reset_counters()

    def control_uuid(self, group: str, key) -> str:
        """The id of a Controller-tab control (``group``: ``pid`` or ``lqr``), as a tab sends it."""
        return getattr(self.dashboard.controller, group)[tuple(key)]._impl.uuid

    def gain(self, loop: str, axis: str, term: str) -> float:
        """A PID gain as it flies."""
        return getattr(self.engine.preset.controller.pid.gains(loop, axis), term)

    #: CPU seconds used outside this process (none: an in-process session's CPU is the process's)
    cpu_seconds = 0.0
    alive = True

    def row(self):
        """The instructor's overview row (:func:`app.classroom.overview.row_of`)."""
        from .overview import row_of

        return row_of(self)

    def frame(self, seconds: float | None, version=None) -> Frame:
        """What the projector draws: the snapshot, ``seconds`` of history (None: none) and, when
        the configuration is not ``version`` any more, the vehicle and whether it estimates."""
        eng = self.engine
        v = eng.config_version
        preset = eng.preset if v != version else None
        return Frame(v, preset.vehicle if preset else None, None if preset is None else not preset.estimation.ideal,
                     eng.snapshot(), None if seconds is None else eng.history(seconds=seconds))  # fmt: skip

    def notify(self, title: str, text: str) -> None:
        """A notification in every tab of this student."""
        self.dashboard.ctx.notify(title, text)

    def push_preset(self, preset, label: str) -> None:
        """Load ``preset`` as the student's own Presets tab does (fresh plots, every control synced)."""
        self.dashboard.presets._apply(preset, label, None)

    def push_event(self, label: str) -> None:
        """Start the instructor's event ``label`` (:data:`app.classroom.instructor.EVENTS`) in order
        with the student's own requests."""
        from .instructor import EVENTS

        fn, eng = EVENTS[label], self.engine
        self.request("event", lambda: fn(eng), what=f"the instructor's event ({label})")

    def set_frozen(self, frozen: bool) -> None:
        """Freeze (pause, and keep paused) or thaw (resume if a tab is open) this flight, telling its tabs."""
        self.frozen = bool(frozen)
        try:
            self.notify(
                "Class", "The instructor froze every flight." if frozen else "The instructor resumed the flights."
            )
        except Exception:
            log.exception("telling %s of the freeze failed", self.name)
        if frozen:
            self.run_if(False)
        elif self.open_tabs > 0:
            self.auto_paused = False
            self.run_if(True)
        else:
            self.auto_paused = True

    def keep_frozen(self) -> None:
        """The monitor's check: a flight resumed from the Sim tab while the class is frozen pauses again."""
        if self.frozen and self.engine.status == "running":
            self.run_if(False)

    @property
    def closed_for(self) -> float:
        """Seconds since the last tab closed (0 while one is open)."""
        return 0.0 if self.open_tabs else time.monotonic() - self.closed_since

    def close(self) -> None:
        from ..server import stop_server

        for step in (self.dashboard.stop, self.engine.stop, lambda: stop_server(self.server)):
            try:
                step()
            except Exception:
                log.exception("closing the session of %s failed", self.name)


class SessionPool:
    """Every student's session by name; admission, pausing, expiry (see the module notes)."""

    def __init__(self, preset, *, host: str = "127.0.0.1", first_port: int = 8081, shipped_dir=SHIPPED_DIR,
                 keep_minutes: float = 30.0, capacity: Capacity | None = None, folder: Path | None = None,
                 history_seconds: float = 30.0, processes: bool = False):  # fmt: skip
        self.preset = preset
        self.host = host
        self.first_port = first_port
        self.shipped_dir = shipped_dir
        self.keep_s = 60.0 * float(keep_minutes)
        self.capacity = capacity or Capacity()
        self.folder = Path(folder) if folder is not None else class_dir()
        self.history_seconds = history_seconds
        self.processes = bool(processes)
        self.frozen = False
        self._spares = None  # the warm processes sessions start in (processes=True; app.classroom.remote)
        self._gone_cpu = 0.0  # CPU seconds of freed session processes (for the capacity model)
        self.sessions: dict[str, StudentSession] = {}
        self.failed: dict[str, str] = {}  # name -> why its session could not start (the latest)
        self._lock = threading.RLock()  # the registry (a session is made outside it: students start at once)
        self._starting: set[str] = set()  # names (casefolded) whose session is being made
        self._started = threading.Condition(self._lock)  # one of them is made (or failed)
        self._stop = threading.Event()
        self._monitor = threading.Thread(target=self._watch, name="nrotor-lab-classroom", daemon=True)

    def start(self) -> None:
        if self.processes:
            from .remote import Spares

            self._spares = Spares(self.preset)
            self._spares.fill()
        self._monitor.start()

    def cpu_seconds(self) -> float:
        """CPU seconds of this process and of every session process, freed ones included
        (the capacity model's clock of work)."""
        return time.process_time() + self._gone_cpu + sum(s.cpu_seconds for s in self.all())

    # ------------------------------------------------------------ sessions
    def saved_path(self, name: str) -> Path:
        return self.folder / name / f"{name}.yaml"

    def _start_preset(self, name: str):
        """The student's saved preset if a freed session left one, else the class preset."""
        path = self.saved_path(name)
        if path.is_file():
            try:
                return nc.load_preset(path)
            except nc.PresetError as err:
                log.warning("the saved preset of %s is not used (%s)", name, err)
        return self.preset

    def open(self, raw_name) -> Opened:
        """The session of ``raw_name`` (made if there is none and capacity allows).

        Sessions of different students are made at the same time (a session takes a second or
        two to start; a class arriving at once does not queue behind one another); a second
        open of a name being made waits for it and gets the same session.

        Raises ``PresetError`` for a name that is not valid.
        """
        name = student_name(raw_name)
        key = name.casefold()
        with self._lock:
            while key in self._starting:
                self._started.wait()
            session = self.sessions.get(key)
            if session is not None:
                return Opened(session)
            verdict = self.admit()
            if not verdict.ok:
                return Opened(None, verdict.reason)
            self._starting.add(key)  # counted by admit() from now on
        session = error = None
        try:
            session = self._make(name)
        except Exception as err:
            log.exception("the session of %s could not start", name)
            error = err
        with self._lock:
            self._starting.discard(key)
            self._started.notify_all()
            if error is not None:
                self.failed[name] = f"{type(error).__name__}: {error}"
                return Opened(None, f"your session could not start ({type(error).__name__}: {error}); the other "
                                    "sessions are not affected, tell your instructor")  # fmt: skip
            if not self._stop.is_set():
                self.sessions[key] = session
                return Opened(session, created=True)
        session.close()  # the class stopped while it started
        return Opened(None, "the class has ended")

    def _make(self, name: str):
        kw = {
            "host": self.host,
            "port": self.first_port,
            "shipped_dir": self.shipped_dir,
            "history_seconds": self.history_seconds,
            "user_dir": self.folder / name,
            "frozen": self.frozen,
        }
        if self._spares is not None:
            return self._spares.session(name, self._start_preset(name), **kw)
        return StudentSession(name, self._start_preset(name), **kw)

    def admit(self) -> Verdict:
        """Whether one more session fits (the sessions being made count as live ones)."""
        with self._lock:
            live = list(self.sessions.values())
            starting = len(self._starting)
        flying = [(s.counters, time.monotonic() - s.running_since) for s in live if s.running_since is not None]
        return self.capacity.admit(len(live) + starting, flying)

    def get(self, name: str) -> StudentSession | None:
        with self._lock:
            return self.sessions.get(name.casefold())

    def all(self) -> list[StudentSession]:
        with self._lock:
            return list(self.sessions.values())

    # ------------------------------------------------------------ the class
    def freeze(self, frozen: bool) -> None:
        """Pause every flight (``True``; one a student resumes meanwhile is paused again by the
        monitor), or resume those with a tab open (``False``). Each student's tabs are told."""
        self.frozen = bool(frozen)
        for s in self.all():
            try:
                s.set_frozen(self.frozen)
            except Exception:
                log.exception("freezing the session of %s failed", s.name)

    def save(self, session: StudentSession) -> Path:
        path = self.saved_path(session.name)
        write_atomic(path, session.preset_text())
        return path

    def free(self, session: StudentSession, save: bool = True) -> None:
        """Save (unless told not to) and close one session; the others go on.

        Saved before it leaves the registry (under the pool's lock), so a student who comes
        back meanwhile waits and then starts from the saved file.
        """
        with self._lock:
            if save:
                try:
                    self.save(session)
                except Exception:
                    log.exception("saving the preset of %s failed", session.name)
            if self.sessions.get(session.name.casefold()) is session:
                del self.sessions[session.name.casefold()]
                self._gone_cpu += session.cpu_seconds
        session.close()

    def collected(self) -> dict[str, str]:
        """Every student's preset as ``{file name: text}``: live sessions' flying ones, then saved ones."""
        out = {}
        for s in self.all():
            try:
                out[f"{s.name}.yaml"] = s.preset_text()
            except Exception:
                log.exception("the preset of %s could not be written", s.name)
        if self.folder.is_dir():
            for path in sorted(self.folder.glob("*/*.yaml")):
                if path.parent.name == path.stem and f"{path.stem}.yaml" not in out:
                    with contextlib.suppress(OSError):
                        out[path.name] = path.read_text(encoding="utf-8")
        return out

    def _watch(self) -> None:
        while not self._stop.wait(MONITOR_S):
            try:
                live = self.all()
                for s in live:
                    s.observe()
                    if not s.alive:  # its process ended: what it last reported is saved
                        log.error("the session process of %s ended (%s)", s.name, s.status)
                        self.free(s)
                        continue
                    s.keep_frozen()
                    if s.open_tabs == 0 and s.closed_for > self.keep_s:
                        log.info("freeing the session of %s (no tab for %.0f min)", s.name, self.keep_s / 60)
                        self.free(s)
                self.capacity.sample(sum(1 for s in live if s.status == "running"))
            except Exception:
                log.exception("the classroom monitor failed")

    def stop(self) -> None:
        """Save every session's preset and close them all."""
        self._stop.set()
        if self._monitor.is_alive():
            self._monitor.join(2.0)
        for s in self.all():
            self.free(s)
        if self._spares is not None:
            self._spares.close()
