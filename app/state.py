"""Between the GUI and the engine: coalescing, ordering and binding.

GUI callbacks never talk to the engine directly. They translate an event into a
request and hand it to :class:`Submitter`, whose one worker thread passes requests
to the engine in order. While the worker is busy (validating and packing a change
takes milliseconds, an LQR redesign tens of them), new requests pile up and are
**merged**: a burst of 50 slider events becomes one or two engine changes carrying
the latest value, never a queue of stale ones.

Three kinds of request:

* ``patch(dict)``: a nested dict in the preset format, deep-merged into the pending
  patch (later values win, lists replace) and sent with ``Engine.submit``.
* ``replace(path, value)``: set a whole subtree, e.g. a reference channel whose type
  changes (a merge would keep the old type's fields). A batch that holds one is
  built on ``engine.preset.to_dict()`` and sent with ``Engine.submit_preset``.
* ``call(key, fn)``: any other engine action (``set_rotor_efficiency``, ``pause``, a
  preset load...). Only the latest ``fn`` per ``key`` runs.
"""

from __future__ import annotations

import copy
import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

import nrotor_core as nc

log = logging.getLogger("nrotor-lab")


def deep_merge(base: dict, patch: dict) -> dict:
    """``base`` with ``patch`` merged in: dicts merge recursively, everything else replaces."""
    out = dict(base)
    for key, value in patch.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def nested(path: tuple, value) -> dict:
    """``("a", "b"), v`` -> ``{"a": {"b": v}}``."""
    out = value
    for key in reversed(path):
        out = {key: out}
    return out


def set_path(tree: dict, path: tuple, value) -> None:
    """Set ``tree[path[0]][path[1]]... = value`` in place, creating dicts on the way."""
    node = tree
    for key in path[:-1]:
        if not isinstance(node.get(key), dict):
            node[key] = {}
        node = node[key]
    node[path[-1]] = copy.deepcopy(value)


@dataclass
class _Config:
    """A pending configuration change: merges and whole-subtree replacements, in order."""

    ops: list = field(default_factory=list)  # ("merge", dict) | ("set", path, value)

    def merge(self, patch: dict) -> None:
        if self.ops and self.ops[-1][0] == "merge":
            self.ops[-1] = ("merge", deep_merge(self.ops[-1][1], patch))
        else:
            self.ops.append(("merge", copy.deepcopy(patch)))

    def set(self, path: tuple, value) -> None:
        # a replacement makes earlier edits inside that subtree moot
        self.ops.append(("set", tuple(path), copy.deepcopy(value)))

    @property
    def needs_full_preset(self) -> bool:
        return any(op[0] == "set" for op in self.ops)

    def merged_patch(self) -> dict:
        out: dict = {}
        for op in self.ops:
            out = deep_merge(out, op[1])
        return out

    def apply_to(self, tree: dict) -> dict:
        for op in self.ops:
            if op[0] == "merge":
                tree = deep_merge(tree, op[1])
            else:
                set_path(tree, op[1], op[2])
        return tree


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
        self.events_in = 0  # requests received
        self.changes_out = 0  # engine.submit / submit_preset calls made
        self._thread = threading.Thread(target=self._run, name="nrotor-lab-submitter", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ requests
    def patch(self, patch: dict) -> None:
        """Deep-merge ``patch`` (preset format) into the pending change."""
        with self._cond:
            self._config().merge(patch)
            self._wake()

    def replace(self, path: tuple, value) -> None:
        """Replace the subtree at ``path`` (e.g. ``("reference", "x")``) with ``value``."""
        with self._cond:
            self._config().set(path, value)
            self._wake()

    def call(self, key, fn: Callable[[], Any]) -> None:
        """Run ``fn()`` in the worker; a pending call with the same ``key`` is dropped."""
        with self._cond:
            self._items = [it for it in self._items if not (isinstance(it, _Call) and it.key == key)]
            self._items.append(_Call(key, fn))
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
    def _config(self) -> _Config:
        if self._items and isinstance(self._items[-1], _Config):
            return self._items[-1]
        cfg = _Config()
        self._items.append(cfg)
        return cfg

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
                applied = False
                for item in items:
                    applied |= self._handle(item)
                if applied and t_first is not None:
                    self.latencies.append(time.perf_counter() - t_first)
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()

    def _handle(self, item) -> bool:
        try:
            if isinstance(item, _Call):
                item.fn()
                return True
            if item.needs_full_preset:
                tree = item.apply_to(self._engine.preset.to_dict())
                preset = nc.preset_from_dict(tree)
                change = self._engine.submit_preset(preset)
            else:
                change = self._engine.submit(item.merged_patch())
            self.changes_out += 1
            wait = getattr(change, "wait", None)
            if wait is not None:
                wait(self.APPLY_WAIT_S)
            return True
        except nc.NRotorError as err:
            self._on_error(err, "change refused")
        except Exception as err:  # noqa: BLE001 - keep the worker alive, tell the user
            log.exception("engine request failed")
            self._on_error(err, "engine request failed")
        return False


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
    except Exception:  # noqa: BLE001 - a handle removed while a preset loads
        log.debug("could not set %r", handle, exc_info=True)
