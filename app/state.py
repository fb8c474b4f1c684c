"""Between the GUI and the engine: coalescing and ordering of requests.

GUI callbacks never talk to the engine directly. They translate an event into a
request and hand it to :class:`Submitter`, whose one worker thread passes requests
to the engine in order. While the worker is busy (validating and packing a change
takes milliseconds, an LQR redesign tens of them), new requests pile up and are
**merged**: a burst of 50 slider events becomes one or two engine changes carrying
the latest value, never a queue of stale ones.

Two kinds of request:

* ``patch(change)``: a change in the engine's change language (:mod:`nrotor_core.changes`:
  the preset format, element updates ``{"rotors": {2: {...}}}``, ``Replace(value)`` for a
  field replaced whole, ``None`` to delete a key), merged into the pending change
  (:func:`deep_merge`) and sent with ``Engine.submit``, which merges it into the newest
  submitted configuration. The Submitter never builds a change on a configuration itself.
* ``call(key, fn)``: any other engine action (``set_rotor_efficiency``, ``pause``, a
  preset load...); only the latest pending call per key waits to be sent.

Requests reach the engine in the order they were made. Each gets a sequence number
(:meth:`Submitter.patch` and :meth:`~Submitter.call` return it); :meth:`Submitter.outcome`
says whether it was applied (and in which configuration version) or refused, which is how
the controls (:mod:`app.bindings`) know when to show the engine's value again.
"""

from __future__ import annotations

import copy
import logging
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import nrotor_core as nc
from nrotor_core import changes as nchanges
from nrotor_core.changes import KeepBelief, Replace

log = logging.getLogger("nrotor-lab")

#: outcomes kept for :meth:`Submitter.outcome` (older ones count as applied)
OUTCOMES_KEPT = 4096


def deep_merge(base: dict, patch: dict) -> dict:
    """Two pending changes as one, so that sending the result does what sending both in turn does.

    Mappings (element updates included) merge key by key; a later ``Replace`` or plain value
    replaces; a later mapping merges *into* a pending ``Replace`` (the field stays replaced
    whole, with the later elements in it; :func:`nrotor_core.changes.deep_merge`'s rules);
    ``None`` (delete) replaces whatever was pending; two ``KeepBelief`` vehicle changes merge
    into one (a ``KeepBelief`` and a plain change of the vehicle raise :class:`Unmergeable`:
    the caller sends them one after the other).
    """
    out = dict(base)
    for key, value in patch.items():
        old = out.get(key)
        if key not in out:
            out[key] = copy.deepcopy(value)
        elif isinstance(value, KeepBelief) or isinstance(old, KeepBelief):
            if not (isinstance(value, KeepBelief) and isinstance(old, KeepBelief)):
                raise Unmergeable(key)  # pinned and unpinned changes of one field pin differently
            out[key] = KeepBelief(deep_merge(old.value, value.value))
        elif isinstance(value, dict) and isinstance(old, dict):
            out[key] = deep_merge(old, value)
        elif isinstance(value, dict) and isinstance(old, Replace):
            merged = nchanges.deep_merge({"v": copy.deepcopy(old.value)}, {"v": value})["v"]
            out[key] = Replace(merged)
        else:
            out[key] = copy.deepcopy(value)
    return out


class Unmergeable(Exception):
    """Two pending changes that must be sent one after the other (:func:`deep_merge`)."""


@dataclass
class _Patch:
    change: dict
    seqs: list = field(default_factory=list)


@dataclass
class _Call:
    key: Any
    fn: Callable[[], Any]
    what: str | None
    seqs: list = field(default_factory=list)


class Submitter:
    """One worker thread that feeds the engine the latest of each request.

    Parameters
    ----------
    engine
        An object with the :mod:`nrotor_core.engine` interface.
    on_error : callable(error, what)
        Called in the worker thread when the engine refuses a change
        (:class:`nrotor_core.PresetError` and other :class:`nrotor_core.NRotorError`),
        ``what`` a short description. The running configuration is then unchanged.
    """

    APPLY_WAIT_S = 0.25  # how long the worker waits for a change to reach the sim thread

    def __init__(self, engine, on_error: Callable[[Exception, str], None]):
        self._engine = engine
        self._on_error = on_error
        self._cond = threading.Condition()
        self._items: list = []
        self._t_first: float | None = None
        self._busy = False
        self._stopping = False
        self._outcomes: OrderedDict = OrderedDict()  # seq -> (ok, version or None)
        self._done_through = 0  # every request up to this sequence number has an outcome
        self._last_handed = None  # the newest Change/Ticket handed to the engine (flush)
        #: seconds from the first GUI event of a batch to the engine applying it
        self.latencies: deque = deque(maxlen=500)
        self.last_latency: tuple[float, float] | None = None  # (first event, applied), perf_counter
        self.events_in = 0  # requests received (also the last sequence number given)
        self.changes_out = 0  # engine.submit calls made
        self._thread = threading.Thread(target=self._run, name="nrotor-lab-submitter", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ requests
    def patch(self, change: dict) -> int:
        """Merge ``change`` (the change language) into the pending change; its sequence number."""
        with self._cond:
            seq = self._next_seq()
            last = self._items[-1] if self._items and isinstance(self._items[-1], _Patch) else None
            try:
                merged = deep_merge(last.change, change) if last is not None else None
            except Unmergeable:
                merged = None
            if merged is not None:
                last.change = merged
                last.seqs.append(seq)
            else:
                self._items.append(_Patch(deep_merge({}, change), [seq]))
            self._wake()
            return seq

    def call(self, key, fn: Callable[[], Any], what: str | None = None) -> int:
        """Run ``fn()`` in the worker; a pending call with the same ``key`` is dropped (this one
        takes its place and its sequence numbers). ``what``: how a refusal is announced."""
        with self._cond:
            seq = self._next_seq()
            item = _Call(key, fn, what, [seq])
            kept = []
            for it in self._items:
                if isinstance(it, _Call) and it.key == key:
                    item.seqs[:0] = it.seqs
                else:
                    kept.append(it)
            self._items = kept + [item]
            self._wake()
            return seq

    def outcome(self, seq: int) -> tuple[bool, int | None] | None:
        """What became of request ``seq``: None while pending, ``(True, version)`` once the
        engine applied it (``version``: the configuration version that has it, or None if the
        request was no configuration change), ``(False, None)`` if it was refused."""
        with self._cond:
            got = self._outcomes.get(seq)
            if got is not None:
                return got
            return (True, None) if seq <= self._done_through else None

    def flush(self, timeout: float = 5.0) -> bool:
        """Wait until every request so far has been handed to the engine and the sim thread has
        taken the last of them (the engine applies them in order, so all are in force), or
        ``timeout`` s (tests, shutdown); True if so."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._items or self._busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            last = self._last_handed
        if last is None:
            return True
        # the worker waits only APPLY_WAIT_S for each; a slow sim thread may still be behind
        last.wait(max(0.0, deadline - time.monotonic()))
        return bool(last.done)

    def stop(self) -> None:
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        self._thread.join(2.0)

    # ------------------------------------------------------------ internals
    def _next_seq(self) -> int:
        self.events_in += 1
        return self.events_in

    def _wake(self) -> None:
        if self._t_first is None:
            self._t_first = time.perf_counter()
        self._cond.notify_all()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._items and not self._stopping:
                    self._cond.wait()
                if self._stopping:
                    return
                items, self._items = self._items, []
                t_first, self._t_first = self._t_first, None
                self._busy = True
            try:
                t_applied = None
                for item in items:
                    ok, version, t = self._handle(item)
                    with self._cond:
                        for seq in item.seqs:
                            self._outcomes[seq] = (ok, version)
                        while len(self._outcomes) > OUTCOMES_KEPT:
                            self._outcomes.popitem(last=False)
                        self._done_through = max(self._done_through, max(item.seqs))
                    t_applied = t if t is not None else t_applied
                if t_applied is not None and t_first is not None:
                    self.latencies.append(t_applied - t_first)
                    self.last_latency = (t_first, t_applied)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()

    def _handle(self, item) -> tuple[bool, int | None, float | None]:
        """Hand one request to the engine: ``(applied, configuration version, perf_counter time
        it was applied)``; ``(False, None, None)`` if refused."""
        try:
            if isinstance(item, _Call):
                result = item.fn()
            else:
                result = self._engine.submit(item.change)
                self.changes_out += 1
            wait = getattr(result, "wait", None)  # a Change/Ticket: wait until the sim thread has it
            if wait is not None and hasattr(result, "done"):
                with self._cond:
                    self._last_handed = result
            if wait is not None:
                wait(self.APPLY_WAIT_S)
            version = getattr(result, "version", None)
            version = version if isinstance(version, int) else None
            applied = getattr(result, "applied", None)
            return True, version, applied if applied is not None else time.perf_counter()
        except nc.NRotorError as err:
            what = item.what if isinstance(item, _Call) and item.what else "change refused"
            self._on_error(err, what)
        except Exception as err:
            log.exception("engine request failed")
            self._on_error(err, "engine request failed")
        return False, None, None


def on_user_change(handle, fn: Callable[[Any], None]) -> None:
    """Call ``fn(handle.value)`` for edits made in a browser, not for assignments from Python.

    The callback is ``async``: viser runs those one after another on its event loop, in the
    order the browser sent them, so the latest value is always the one that arrives last
    (plain callbacks run in a thread pool and may overtake each other during a drag).
    ``fn`` must not block: it only queues a request.
    """

    async def _cb(event) -> None:
        if event.client is None:  # set from Python (showing the engine's configuration): not an edit
            return
        fn(handle.value)

    handle.on_update(_cb)


def set_quietly(handle, value) -> None:
    """Show ``value`` in ``handle`` without it counting as an edit (see :func:`on_user_change`)."""
    try:
        if handle.value != value:
            handle.value = value
    except Exception:
        log.debug("could not set %r", handle, exc_info=True)
