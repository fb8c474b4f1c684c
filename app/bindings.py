"""Controls bound to configuration fields: every control shows the engine's configuration.

A control of the tuning tabs is a :class:`Binding`: a viser handle, the field of the
configuration it shows (``read``) and the one change an edit of it makes (``write``). The
binding is declared once, with the field's path, label, unit and limits (from the
validation tables: :data:`nrotor_core.validation.LIMITS`, the ranges of
:mod:`nrotor_core.control.config` and :data:`nrotor_core.estimation.LIMITS`)::

    b = ctx.bindings
    b.slider(("controller", "pid", "position", "x", "kp"), "pos x kp", GAIN, unit="1/s^2")
    b.number(("controller", "lqr", "z", "R"), "z R", R_WEIGHT, step=1e-9)
    b.checkbox(("estimation", "position", "use_accelerometer"), "accelerometer as input")
    b.dropdown(("controller", "type"), "controller", ("PID", "LQR"), shown=str.upper, sent=str.lower)
    b.slider(("vehicle", "inertia", 0, 0), ...)        # one element of a list: an element update
    b.bind(handle, read=lambda view: ..., write=lambda value, view: {...})   # anything else

An edit sends only its own field: ``write(value, view)`` returns a change in the engine's
change language (:mod:`nrotor_core.changes`: ``{"vehicle": {"inertia": {0: {0: v}}}}`` for
one element, :class:`~nrotor_core.changes.Replace` for a field replaced whole), a
:class:`Call` of another engine action, or None (nothing to send); ``view`` is the
configuration the controls show, never other controls' values.

:class:`Follower` reads ``engine.configuration`` (version and preset, read together) a
few times a second; whenever the version changes (an edit applied, a scenario event,
another browser tab, a reset, play from start, a preset load) :meth:`Bindings.refresh`
shows the new values in every control without it counting as an edit
(:func:`app.state.set_quietly`). A control whose own edit is still on its way to the
engine, or was refused a moment ago, keeps what the user typed (a number box sends at
every key: 0.05 passes through an invalid 0) until its edit is applied, or until the error
handler releases it (:meth:`Bindings.release`) once the user stops editing.

A refresh puts the values in the controls on viser's event loop, where viser handles the
browser's edits (:func:`app.viser_threads.call_on_loop`): a refresh from the follower thread
landing between viser setting an edited value and the binding reading it would otherwise
send the old value back, and the edit would be lost.
"""

from __future__ import annotations

import functools
import logging
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from .ranges import add_number, add_slider, configure_slider, label, show_digits
from .state import on_user_change, set_quietly
from .typed_entry import install as install_typed_entry
from .viser_threads import call_on_loop

log = logging.getLogger("nrotor-lab")

#: ``read`` returns this to leave a control as it is (e.g. a rate box while the rate is 'continuous')
KEEP = object()


@dataclass(frozen=True)
class View:
    """A configuration as the controls show it: ``version``, the ``preset`` and its plain ``data``
    (``preset.to_dict()``, the preset format)."""

    version: int
    preset: Any
    data: dict

    @classmethod
    def of(cls, configuration) -> View:
        """From ``engine.configuration`` (or a ``(version, preset)`` pair)."""
        version, preset = configuration.version, configuration.preset
        return cls(version, preset, preset.to_dict())

    @functools.cached_property
    def believed(self):
        """The controller's belief about the vehicle (``preset.vehicle_for_controller``, computed
        once per view: several controls show parts of it)."""
        return self.preset.vehicle_for_controller

    def at(self, path: tuple, default=None):
        """The value at ``path`` in :attr:`data` (keys of mappings, positions of lists), else ``default``.

        A list position past the end is :data:`KEEP` whatever the default: the control of a
        rotor the new layout no longer has keeps its value until its row is rebuilt (writing
        to it then would update a control the browser is removing)."""
        node = self.data
        for key in path:
            try:
                node = node[key]
            except IndexError:
                return KEEP
            except (KeyError, TypeError):
                return default
        return node


@dataclass(frozen=True)
class Call:
    """An engine action (not a configuration change) an edit asks for: ``fn()`` runs in the
    submitter's worker; a pending call with the same ``key`` is replaced by a newer one."""

    key: Any
    fn: Callable[[], Any]
    what: str | None = None


def change_at(path: Iterable, value) -> dict:
    """The change that sets the field at ``path`` to ``value``: ``change_at(("vehicle", "inertia", 0, 0), v)``
    is ``{"vehicle": {"inertia": {0: {0: v}}}}`` (integer keys: element updates)."""
    path = tuple(path)
    change: Any = value
    for key in reversed(path):
        change = {key: change}
    return change


class Binding:
    """One control and its field; ``seq``: the submitter's number of its edit not yet shown back;
    ``shown``: ``(value, control's value)`` after the refresh that last showed it (None: never)."""

    __slots__ = ("handle", "read", "seq", "show", "shown", "write")

    def __init__(self, handle, read, write, show):
        self.handle, self.read, self.write, self.show = handle, read, write, show
        self.seq: int | None = None
        self.shown: tuple | None = None

    def still_shows(self, value) -> bool:
        """Whether the control shows ``value`` as the last refresh left it: the same value to show,
        and the control's own value untouched since (no edit, refused or not, changed it)."""
        return self.shown is not None and _same(value, self.shown[0]) and _same(self.handle.value, self.shown[1])


def _same(a, b) -> bool:
    """``a == b`` of one type (1 is not 1.0 nor True); False where ``==`` gives no answer (arrays)."""
    if a is b:
        return True
    if type(a) is not type(b):
        return False
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return False


def _initial(read, view, default):
    """``read(view)`` for a control being made (``default`` if the view does not have the field yet:
    a control for a sixth rotor made before the configuration with six rotors is shown)."""
    try:
        value = read(view)
    except (IndexError, KeyError, TypeError, AttributeError):
        return default
    return default if value is KEEP else value


def _show_default(handle, value, recentre: bool) -> None:
    if getattr(handle, "_nrotor_span", None) is not None:
        configure_slider(handle, value, recentre=recentre)
        return
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        show_digits(handle, value)
    set_quietly(handle, value)


class Bindings:
    """Every bound control of the dashboard (one per ``server.gui``: shared by all browser tabs).

    Parameters
    ----------
    engine
        Its ``configuration`` is what the controls show.
    submitter : app.state.Submitter
        Where edits go.
    gui
        Where :meth:`slider`, :meth:`number`... add their controls (``server.gui``).
    rebuild_lock
        Held by whoever removes and rebuilds controls (:attr:`app.context.Context.rebuild_lock`);
        a refresh holds it too, so it never writes to a control being removed (the browser
        would log an update of a component it no longer has).
    """

    #: how long a refresh from another thread waits for viser's loop to show the values [s]
    SHOW_TIMEOUT_S = 5.0

    def __init__(self, engine, submitter, gui, rebuild_lock=None):
        self.engine = engine
        self.submitter = submitter
        self._gui = gui
        self._loop = getattr(gui, "_event_loop", None)  # viser's loop (None: a GUI without a server)
        self._rebuild_lock = rebuild_lock if rebuild_lock is not None else threading.RLock()
        self._lock = threading.RLock()
        self._items: list[Binding] = []
        self._after: list[Callable[[View], None]] = []
        self._held_last: list[Binding] = []  # kept an edit at the last refresh
        self.view: View = View.of(engine.configuration)
        self.refreshes = 0  # refreshes done (tests, benchmark)
        self._previews: list[Callable[[Any, Any], None]] = []  # see add_preview
        # typed numbers apply on Enter or leaving the box; what is typed before goes to the previews
        install_typed_entry(gui, self._typed)  # (app/typed_entry.py)

    # ------------------------------------------------------------ declaring
    def bind(self, handle, read: Callable[[View], Any], write: Callable[[Any, View], Any] | None = None, *,
             show: Callable[[Any, Any, bool], None] | None = None):  # fmt: skip
        """Bind ``handle``: it shows ``read(view)`` and an edit sends ``write(value, view)``.

        ``show(handle, value, recentre)`` puts a value in the control (default: sliders keep
        their range unless the value leaves it, numbers get enough digits). Returns ``handle``.
        """
        b = Binding(handle, read, write, show or _show_default)
        if write is not None:
            on_user_change(handle, lambda value, b=b: self._edited(b, value))
            on_user_change(handle, lambda value, b=b: self._preview(b, value))
        with self._lock:
            self._items.append(b)
        return handle

    def field(self, handle, path: tuple, *, shown: Callable | None = None, sent: Callable | None = None, write=None):
        """Bind ``handle`` to the field at ``path``: shows ``shown(value)``, sends ``{path: sent(value)}``."""
        path = tuple(path)

        def read(view):
            value = view.at(path, KEEP)
            return value if value is KEEP or shown is None else shown(value)

        def default_write(value, _view):
            return change_at(path, sent(value) if sent is not None else value)

        return self.bind(handle, read, write or default_write)

    def slider(self, path: tuple, name: str, limit, *, unit: str | None = None, hint: str | None = None,
               fallback: float = 1.0, factor: float = 4.0, full: bool = False, read=None, write=None):  # fmt: skip
        """A slider for the number at ``path`` (range from ``limit``, see :func:`app.ranges.span`)."""
        read = read or (lambda view: view.at(path, 0.0))
        value = _initial(read, self.view, limit.low if limit.low > 0 else 0.0)
        h = add_slider(self._gui, name, limit, float(value), unit=unit, hint=hint,
                       fallback=fallback, factor=factor, full=full)  # fmt: skip
        return self.bind(h, read, write or (lambda v, _view: change_at(path, float(v))))

    def number(self, path: tuple, name: str, limit, *, unit: str | None = None, hint: str | None = None,
               step: float | None = None, read=None, write=None):  # fmt: skip
        """A number box for the number at ``path``, bounded by ``limit``."""
        read = read or (lambda view: view.at(path, 0.0))
        value = _initial(read, self.view, 0.0)
        h = add_number(self._gui, name, limit, float(value), unit=unit, hint=hint,
                       step=step)  # fmt: skip
        return self.bind(h, read, write or (lambda v, _view: change_at(path, float(v))))

    def checkbox(self, path: tuple, name: str, *, hint: str | None = None, read=None, write=None):
        """A checkbox for the boolean at ``path`` (label says ``(-)``: no unit)."""
        read = read or (lambda view: bool(view.at(path, False)))
        h = self._gui.add_checkbox(label(name, ""), initial_value=bool(_initial(read, self.view, False)), hint=hint)
        return self.bind(h, read, write or (lambda v, _view: change_at(path, bool(v))))

    def dropdown(self, path: tuple, name: str, options: tuple, *, hint: str | None = None, unit: str = "",
                 shown: Callable = str, sent: Callable = str, read=None, write=None):  # fmt: skip
        """A dropdown for the choice at ``path``; ``shown``/``sent`` translate field <-> option;
        the label says ``(-)``, or ``(unit)``."""
        read = read or (lambda view: shown(view.at(path, options[0])))
        value = _initial(read, self.view, options[0])
        h = self._gui.add_dropdown(label(name, unit), options=tuple(options),
                                   initial_value=value if value in options else options[0], hint=hint)  # fmt: skip
        return self.bind(h, read, write or (lambda v, _view: change_at(path, sent(v))))

    def after(self, fn: Callable[[View], None]) -> None:
        """Run ``fn(view)`` after every refresh (what depends on several fields: visibility, text)."""
        with self._lock:
            self._after.append(fn)

    def unbind(self, handles) -> None:
        """Forget the bindings of ``handles`` (controls about to be removed)."""
        ids = {id(h) for h in handles}
        with self._lock:
            self._items = [b for b in self._items if id(b.handle) not in ids]

    # ------------------------------------------------------------ edits
    def _edited(self, b: Binding, value) -> None:
        try:
            request = b.write(value, self.view)
        except Exception:  # a bug in a write function must not kill viser's event loop
            log.exception("building the change of %r failed", getattr(b.handle, "label", b.handle))
            return
        if request is None:
            return
        if isinstance(request, Call):
            b.seq = self.submitter.call(request.key, request.fn, request.what)
        else:
            b.seq = self.submitter.patch(request)

    def _held(self, b: Binding, view: View) -> bool:
        """Whether ``b`` keeps what the user typed instead of showing ``view``."""
        if b.seq is None:
            return False
        out = self.submitter.outcome(b.seq)
        if out is None:  # on its way to the engine
            return True
        ok, version = out
        if not ok:  # refused: kept until release() (the user may still be typing)
            return True
        if version is not None and view.version < version:  # the view predates it
            return True
        b.seq = None
        return False

    # ------------------------------------------------------------ previews (issue 13: the ghost response)
    def add_preview(self, fn: Callable[[Any, Any], None]) -> None:
        """Also call ``fn(change, handle)`` at every browser edit of a bound control, as the edit
        arrives and whether or not it is applied (a number box: at every key), with the change the
        edit makes (``write(value, view)``: a dict, or a :class:`Call`). ``fn`` must not block."""
        with self._lock:
            self._previews.append(fn)

    def _typed(self, uuid: str, value: float) -> None:
        """A number typed in the page and not applied yet (app/typed_entry.py): a preview only."""
        with self._lock:
            b = next((b for b in self._items if getattr(getattr(b.handle, "_impl", None), "uuid", None) == uuid), None)
        if b is not None and b.write is not None:
            self._preview(b, value)

    def _preview(self, b: Binding, value) -> None:
        with self._lock:
            previews = list(self._previews)
        if not previews:
            return
        try:
            request = b.write(value, self.view)
        except Exception:  # noqa: BLE001 - _edited logs the same failure
            return
        if request is None:
            return
        for fn in previews:
            try:
                fn(request, b.handle)
            except Exception:
                log.exception("previewing an edit failed")

    # ------------------------------------------------------------ showing
    def refresh(self, view: View | None = None, *, recentre: bool = False, held_only: bool = False) -> bool:
        """Show ``view`` (default: the engine's configuration now) in every control that is not
        being edited; True if every control shows it (False: some keep an edit in flight).
        ``held_only``: only the controls that kept an edit at the last refresh (a retry).

        Runs on viser's loop (module docstring), waiting up to :attr:`SHOW_TIMEOUT_S` for it;
        if the loop is that busy, the controls are left for the next refresh (False).
        """
        view = view or View.of(self.engine.configuration)

        def show() -> bool:
            with self._rebuild_lock:
                return self._refresh(view, recentre, held_only)

        if getattr(self._rebuild_lock, "_is_owned", lambda: False)():
            return show()  # a rebuild in this thread: the loop would wait for the lock held here
        try:
            return call_on_loop(self._loop, show, self.SHOW_TIMEOUT_S)
        except TimeoutError as err:
            log.warning("controls not refreshed: %s", err)
            with self._lock:
                self.view = view
                self._held_last = list(self._items)  # all of them again at the next retry
            return False

    def _refresh(self, view, recentre: bool, held_only: bool) -> bool:
        view = view or View.of(self.engine.configuration)
        with self._lock:
            self.view = view
            items = list(self._held_last) if held_only else list(self._items)
            after = list(self._after)
        held = []
        for b in items:
            if self._held(b, view):
                held.append(b)
                continue
            try:
                value = b.read(view)
                if value is not KEEP and (recentre or not b.still_shows(value)):  # (most controls: unchanged)
                    b.show(b.handle, value, recentre)
                    b.shown = (value, b.handle.value)
            except Exception:
                log.debug("showing %r failed", getattr(b.handle, "label", b.handle), exc_info=True)
        for fn in after:
            try:
                fn(view)
            except Exception:
                log.exception("updating a panel after a refresh failed")
        with self._lock:
            self._held_last = [b for b in held if b in self._items]
        self.refreshes += 1
        return not held

    def release(self) -> None:
        """Forget every edit in flight or refused: the next refresh shows the engine's values."""
        with self._lock:
            for b in self._items:
                b.seq = None


class Follower:
    """A thread that shows the engine's configuration in every control whenever its version changes.

    Polls ``engine.configuration`` every :attr:`POLL_S` (reading it costs a few microseconds; a
    refresh reads the 150-odd controls and writes those whose value changed, about a millisecond);
    after a refresh in which some control kept an edit in flight, it refreshes those again at
    the next poll.
    ``listeners`` (callables of the preset) run once per new version: texts that depend on
    the configuration (the header, tables).
    """

    POLL_S = 0.05

    def __init__(self, engine, bindings: Bindings, listeners: list, stop: threading.Event):
        self.engine = engine
        self.bindings = bindings
        self.listeners = listeners
        self._stop = stop
        self._thread = threading.Thread(target=self._run, name="nrotor-lab-follower", daemon=True)
        self.version = bindings.view.version

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        complete = True
        while not self._stop.wait(self.POLL_S):
            try:
                cfg = self.engine.configuration
                if cfg.version != self.version:
                    view = View.of(cfg)
                    complete = self.bindings.refresh(view)
                    self.version = view.version
                    for fn in list(self.listeners):
                        try:
                            fn(view.preset)
                        except Exception:
                            log.exception("showing the configuration failed")
                elif not complete:  # a control kept an edit in flight: show it the engine's value once applied
                    complete = self.bindings.refresh(self.bindings.view, held_only=True)
            except Exception:
                log.exception("following the engine's configuration failed")
