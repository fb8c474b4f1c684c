"""The instructor's page: the class overview and the controls that act on every session.

A viser server of its own, opened only through the lobby: ``/instructor?token=...`` with the
right token gets a fresh :class:`Tickets` ticket and the page
``http://HOST:PORT/?websocket=ws://HOST:PORT/i/<ticket>``. The gate
(:mod:`app.classroom.gate`) closes any websocket without a valid ticket before it gets a
message, and the controls are built per tab on ``client.gui`` only once that tab's ticket is
checked again, so a page without one holds no instructor control at all. A ticket stays valid
for :data:`TICKET_TTL_S` (viser's page reconnects with the same address).

Controls: the overview (:mod:`app.classroom.overview`) with a sort key, the projector
(:mod:`app.classroom.projector`), push a preset or an event to every session, freeze and
resume every session, collect every student's preset as one zip, and what the machine holds
(:class:`~app.classroom.capacity.Capacity`).
"""

from __future__ import annotations

import hmac
import io
import logging
import secrets
import threading
import time
import zipfile

import nrotor_core as nc
from nrotor_core.userpresets import list_presets

from ..context import plain
from .gate import install_gate, websocket_path
from .overview import SORT_KEYS, sort_rows, table_markdown

log = logging.getLogger("nrotor-lab")

TICKET_TTL_S = 12 * 3600.0
REFRESH_S = 1.0
NOBODY = "(nobody)"

#: what "push event" can start in every session: label -> fn(engine)
EVENTS = {
    "fail rotor 1": lambda eng: eng.fail_rotor(0),
    "repair every rotor": lambda eng: [eng.repair_rotor(i) for i in range(eng.preset.vehicle.n_rotors)],
    "kick sideways (0.2 N for 0.1 s)": lambda eng: eng.kick(force=(0.2, 0.0, 0.0), duration=0.1),
    "play each preset's scenario": lambda eng: eng.play_scenario() if eng.preset.scenario else None,
    "reset each flight": lambda eng: eng.reset(),
}


class Tickets:
    """One-use-per-login secrets that open the instructor's page, each valid for ``ttl`` seconds."""

    def __init__(self, ttl: float = TICKET_TTL_S, clock=time.monotonic):
        self.ttl, self._clock = ttl, clock
        self._issued: dict[str, float] = {}
        self._lock = threading.Lock()

    def issue(self) -> str:
        t = secrets.token_urlsafe(24)
        with self._lock:
            now = self._clock()
            self._issued = {k: v for k, v in self._issued.items() if v > now}
            self._issued[t] = now + self.ttl
        return t

    def valid(self, ticket: str) -> bool:
        now = self._clock()
        with self._lock:
            found = [v for k, v in self._issued.items() if hmac.compare_digest(k.encode(), ticket.encode())]
        return bool(found) and found[0] > now

    def path_valid(self, path: str | None) -> bool:
        """Whether a websocket path is ``/i/<a valid ticket>``."""
        if not path or not path.startswith("/i/"):
            return False
        return self.valid(path[3:].rstrip("/"))


class _Tab:
    """One instructor tab's controls (on its ``client.gui``)."""

    def __init__(self, console, client):
        self.client = client
        gui = client.gui
        pool = console.pool
        self.capacity = gui.add_markdown(pool.capacity.describe(0, 0))
        self.sort = gui.add_dropdown("sort by", options=SORT_KEYS, initial_value="name")
        self.table = gui.add_markdown("")
        self.shown_names: tuple = ()
        with gui.add_folder("Projector"):
            self.student = gui.add_dropdown("student", options=(NOBODY,), initial_value=NOBODY)
            self.project = gui.add_button("show on projector", hint="mirror this student's vehicle and plots here")
        with gui.add_folder("Push to every session"):
            presets = [e.label for e in list_presets(pool.shipped_dir)] or ["-"]
            self.preset = gui.add_dropdown("preset", options=tuple(presets), initial_value=presets[0])
            self.push_preset = gui.add_button("load this preset everywhere")
            self.event = gui.add_dropdown("event", options=tuple(EVENTS), initial_value=next(iter(EVENTS)))
            self.push_event = gui.add_button("start this event everywhere")
        self.freeze = gui.add_button("freeze all", color="red", hint="pause every student's flight")
        self.thaw = gui.add_button("resume all", hint="resume every flight that has a tab open")
        self.collect = gui.add_button("collect presets (zip)", hint="every student's current preset, one file each")
        self.message = gui.add_markdown("")
        self.sort.on_update(lambda _e: console.refresh_tab(self))
        self.project.on_click(lambda _e: console.show(self.student.value, self))
        self.push_preset.on_click(lambda _e: console.push_preset(self.preset.value, self))
        self.push_event.on_click(lambda _e: console.push_event(self.event.value, self))
        self.freeze.on_click(lambda _e: console.freeze(True, self))
        self.thaw.on_click(lambda _e: console.freeze(False, self))
        self.collect.on_click(lambda _e: console.collect(self))

    def say(self, text: str) -> None:
        """``text`` is Markdown: whatever came from a preset or a student goes through ``plain`` first."""
        self.message.content = text


class InstructorConsole:
    """The instructor's viser server and its per-tab controls for ``pool``."""

    def __init__(self, pool, *, host: str = "127.0.0.1", port: int = 8081):
        from ..server import Layout, make_server
        from .projector import Projector

        self.pool = pool
        self.tickets = Tickets()
        self.refused = 0  # websockets refused (tests)
        self.server = make_server(host, port)
        self.server.gui.set_panel_label("nrotor-lab classroom: instructor")
        install_gate(self.server, self.tickets.path_valid, on_refused=lambda _p: self._count_refusal())
        self.layout = Layout(self.server)
        self.projector = Projector(self.server, self.layout, pool.preset)
        self.tabs: dict = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="nrotor-lab-instructor", daemon=True)
        self.server.on_client_connect(self._connected)
        self.server.on_client_disconnect(self._disconnected)
        self.pushes = 0  # pushes done (tests)

    def _count_refusal(self) -> None:
        self.refused += 1

    @property
    def port(self) -> int:
        return self.server.get_port()

    def url(self, host: str, ticket: str) -> str:
        h = f"[{host}]" if ":" in host and not host.startswith("[") else host
        return f"http://{h}:{self.port}/?websocket=ws://{h}:{self.port}/i/{ticket}"

    def start(self) -> None:
        self.projector.start()
        self._thread.start()

    def stop(self) -> None:
        from ..server import stop_server

        self._stop.set()
        self._thread.join(2.0)
        self.projector.stop()
        stop_server(self.server)

    # ------------------------------------------------------------ tabs
    def _connected(self, client) -> None:
        if not self.tickets.path_valid(websocket_path(self.server, client.client_id)):
            return  # (the gate closed it already; no control is built for it either way)
        tab = _Tab(self, client)
        with self._lock:
            self.tabs[client.client_id] = tab
        self.projector.attach(client)
        self.refresh_tab(tab, self._rows())

    def _disconnected(self, client) -> None:
        with self._lock:
            self.tabs.pop(client.client_id, None)
        self.projector.detach(client.client_id)

    def _all_tabs(self) -> list[_Tab]:
        with self._lock:
            return list(self.tabs.values())

    # ------------------------------------------------------------ overview
    def _rows(self):
        rows = []
        for s in self.pool.all():
            try:
                rows.append(s.row())
            except Exception:
                log.exception("the overview row of %s failed", s.name)
        return rows

    def refresh_tab(self, tab: _Tab, rows=None) -> None:
        rows = self._rows() if rows is None else rows
        sessions = self.pool.all()
        running = [s for s in sessions if s.status == "running"]
        text = self.pool.capacity.describe(len(sessions), len(running)) + (" **Frozen.**" if self.pool.frozen else "")
        if any(not s.realtime for s in running):
            text += (" Real-time scheduling is not permitted for the flights on this server, so under load they may "
                     "fall behind: allow it with `CAP_SYS_NICE` or `ulimit -r 10` for the user running nrotor-lab.")  # fmt: skip
        if tab.capacity.content != text:
            tab.capacity.content = text
        table = table_markdown(sort_rows(rows, tab.sort.value))
        if tab.table.content != table:
            tab.table.content = table
        names = tuple(sorted(r.name for r in rows))
        if names != tab.shown_names:
            tab.shown_names = names
            current = tab.student.value
            tab.student.options = (NOBODY, *names)
            if current not in tab.student.options:
                tab.student.value = NOBODY

    def _run(self) -> None:
        while not self._stop.wait(REFRESH_S):
            tabs = self._all_tabs()
            if not tabs:
                continue
            try:
                rows = self._rows()
                for tab in tabs:
                    self.refresh_tab(tab, rows)
            except Exception:
                log.exception("refreshing the instructor's overview failed")

    # ------------------------------------------------------------ actions
    def show(self, name: str, tab: _Tab | None = None) -> None:
        session = None if name == NOBODY else self.pool.get(name)
        self.projector.show(session)
        if tab is not None:
            tab.say(f"On the projector: {plain(name)}." if session else "The projector shows nobody.")

    def push_preset(self, label: str, tab: _Tab | None = None) -> int:
        """Load the shipped or saved preset ``label`` in every session; the sessions reached."""
        entry = next((e for e in list_presets(self.pool.shipped_dir) if e.label == label), None)
        if entry is None:
            return 0
        try:
            preset = nc.load_preset(entry.path)
        except nc.PresetError as err:
            if tab is not None:
                tab.say(f"**Not pushed:** {plain(err)}")
            return 0
        return self.push_loaded(preset, tab)

    def push_loaded(self, preset, tab: _Tab | None = None) -> int:
        n = 0
        for s in self.pool.all():
            try:
                # the student's own Presets-tab load: fresh plots, every control synced, a notification
                s.push_preset(preset, "the instructor's preset")
                n += 1
            except Exception:
                log.exception("pushing a preset to %s failed", s.name)
        self.pushes += 1
        if tab is not None:
            tab.say(f"Loading {plain(preset.name)} in {n} sessions.")
        return n

    def push_event(self, label: str, tab: _Tab | None = None) -> int:
        fn = EVENTS.get(label)
        if fn is None:
            return 0
        n = 0
        for s in self.pool.all():
            try:
                s.push_event(label)
                n += 1
            except Exception:
                log.exception("pushing an event to %s failed", s.name)
        self.pushes += 1
        if tab is not None:
            tab.say(f"Started '{plain(label)}' in {n} sessions.")
        return n

    def freeze(self, frozen: bool, tab: _Tab | None = None) -> None:
        self.pool.freeze(frozen)
        if tab is not None:
            tab.say("Every flight is frozen." if frozen else "Every flight with a tab open resumes.")

    def archive(self) -> bytes:
        """Every student's preset (:meth:`SessionPool.collected`) as one zip archive."""
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for name, text in self.pool.collected().items():
                z.writestr(name, text)
        return buf.getvalue()

    def collect(self, tab: _Tab) -> None:
        data = self.archive()
        stamp = time.strftime("%Y%m%d-%H%M")
        tab.client.send_file_download(f"classroom-presets-{stamp}.zip", data, save_immediately=True)
        tab.say(f"Collected {len(self.pool.collected())} presets.")
