"""Between the GUI and the engine: coalescing, ordering and binding.

GUI callbacks never talk to the engine directly. They translate an event into a
request and hand it to :class:`Submitter`, whose one worker thread passes requests
to the engine in order. While the worker is busy (validating and packing a change
takes milliseconds, an LQR redesign tens of them), new requests pile up and are
**merged**: a burst of 50 slider events becomes one or two engine changes carrying
the latest value, never a queue of stale ones.

Three kinds of request:

* ``patch(dict)``: a nested dict in the preset format, merged into the pending patch
  (:func:`deep_merge`: mappings merge, anything else replaces) and sent with
  ``Engine.submit``. No ``type`` keys and no ``None`` values: the engine's merge gives
  those special meanings (use ``replace``).
* ``replace(path, value)``: a whole subtree replaced, e.g. a reference signal whose type
  changes (a merge would keep the old type's fields) or ``controller.model`` emptied. Built
  on ``engine.preset.to_dict()`` and sent with ``Engine.submit_preset``.
* ``call(key, fn)``: any other engine action (``set_rotor_efficiency``, ``pause``, a
  preset load...).

Only the latest request per key (a replaced path, a call's key) waits to be sent; requests
reach the engine in the order they were made.
"""

from __future__ import annotations

import copy
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import nrotor_core as nc

log = logging.getLogger("nrotor-lab")


def deep_merge(base: dict, patch: dict) -> dict:
    """Two pending patches as one: mappings merge key by key, anything else replaces.

    Deliberately plainer than :func:`nrotor_core.changes.deep_merge` (which the engine applies
    to what it receives): combining requests must not lose any of them, so no ``type`` or
    ``None`` rules here. Requests that replace a subtree use :meth:`Submitter.replace`.
    """
    out = dict(base)
    for key, value in patch.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def set_path(tree: dict, path: tuple, value) -> dict:
    """``tree`` with ``tree[path[0]][path[1]]... = value`` (dicts made on the way)."""
    node = tree
    for key in path[:-1]:
        if not isinstance(node.get(key), dict):
            node[key] = {}
        node = node[key]
    node[path[-1]] = copy.deepcopy(value)
    return tree


@dataclass
class _Replace:
    path: tuple
    value: Any

    @property
    def key(self):
        return ("replace", self.path)


@dataclass
class _Call:
    key: Any
    fn: Callable[[], Any]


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
        #: seconds from the first GUI event of a batch to the engine applying it
        self.latencies: deque = deque(maxlen=500)
        self.last_latency: tuple[float, float] | None = None  # (first event, applied), perf_counter
        self.events_in = 0  # requests received
        self.changes_out = 0  # engine.submit / submit_preset calls made
        self._thread = threading.Thread(target=self._run, name="nrotor-lab-submitter", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ requests
    def patch(self, patch: dict) -> None:
        """Deep-merge ``patch`` (preset format) into the pending change."""
        with self._cond:
            if self._items and isinstance(self._items[-1], dict):
                self._items[-1] = deep_merge(self._items[-1], patch)
            else:
                self._items.append(copy.deepcopy(patch))
            self._wake()

    def replace(self, path: tuple, value) -> None:
        """Replace the subtree at ``path`` (e.g. ``("reference", "x")``) with ``value``."""
        self._add(_Replace(tuple(path), copy.deepcopy(value)))

    def call(self, key, fn: Callable[[], Any]) -> None:
        """Run ``fn()`` in the worker; a pending call with the same ``key`` is dropped."""
        self._add(_Call(key, fn))

    def _add(self, item) -> None:
        with self._cond:
            self._items = [it for it in self._items if isinstance(it, dict) or it.key != item.key]
            self._items.append(item)
            self._wake()

    def flush(self, timeout: float = 5.0) -> bool:
        """Wait until every request so far has been handed to the engine (tests, shutdown)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._items or self._busy:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
        return True

    def stop(self) -> None:
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        self._thread.join(2.0)

    # ------------------------------------------------------------ internals
    def _wake(self) -> None:
        self.events_in += 1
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
                    t = self._handle(item)
                    t_applied = t if t is not None else t_applied
                if t_applied is not None and t_first is not None:
                    self.latencies.append(t_applied - t_first)
                    self.last_latency = (t_first, t_applied)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()

    def _handle(self, item) -> float | None:
        """Hand one request to the engine; ``perf_counter`` time it was applied, None if refused."""
        try:
            if isinstance(item, _Call):
                change = item.fn()
            elif isinstance(item, _Replace):
                tree = set_path(self._engine.preset.to_dict(), item.path, item.value)
                change = self._engine.submit_preset(nc.preset_from_dict(tree))
                self.changes_out += 1
            else:
                change = self._engine.submit(item)
                self.changes_out += 1
            wait = getattr(change, "wait", None)  # a Change/Ticket: wait until the sim thread has it
            if wait is not None:
                wait(self.APPLY_WAIT_S)
            applied = getattr(change, "applied", None)
            return applied if applied is not None else time.perf_counter()
        except nc.NRotorError as err:
            self._on_error(err, "change refused")
        except Exception as err:
            log.exception("engine request failed")
            self._on_error(err, "engine request failed")
        return None


def on_user_change(handle, fn: Callable[[Any], None]) -> None:
    """Call ``fn(handle.value)`` for edits made in a browser, not for assignments from Python.

    The callback is ``async``: viser runs those one after another on its event loop, in the
    order the browser sent them, so the latest value is always the one that arrives last
    (plain callbacks run in a thread pool and may overtake each other during a drag).
    ``fn`` must not block: it only queues a request.
    """

    async def _cb(event) -> None:
        if event.client is None:  # set from Python (syncing the GUI to a preset): not an edit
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
