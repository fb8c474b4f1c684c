"""A cache of designs shared between flights (:class:`DesignCache`) and its exact keys (:func:`freeze`).

A design (an LQR gain row, a controller's arrays, an estimator's initial covariance) is a
pure function of numbers; flights that need the same numbers may share one computation.
Keys hold every number bit for bit (:func:`freeze`), so a shared design is the one the
flight would have computed itself.
"""

from __future__ import annotations

import dataclasses
import threading
from collections import OrderedDict

import numpy as np

__all__ = ["DesignCache", "freeze"]


class _Pending:
    """A design being computed by one thread; the others wait for it (or for its error)."""

    __slots__ = ("done", "error", "value")

    def __init__(self):
        self.done = threading.Event()
        self.value = None
        self.error = None


class DesignCache:
    """Designs shared between flights, least recently used dropped beyond ``maxsize``.

    :meth:`get` returns the value stored under ``key``, computing it with ``compute()`` the
    first time; while one thread computes, others asking for the same key wait for it. An
    error is not stored (the next caller tries again). ``hits`` and ``misses`` count the
    look-ups since :meth:`clear`.
    """

    def __init__(self, maxsize: int = 1024):
        self.maxsize = maxsize
        self._entries: OrderedDict = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._entries)

    def clear(self) -> None:
        """Forget every design and zero the counters (benchmarks; a design is never stale)."""
        with self._lock:
            self._entries.clear()
            self.hits = self.misses = 0

    def get(self, key, compute):
        with self._lock:
            entry = self._entries.get(key)
            if entry is None:
                entry = self._entries[key] = _Pending()
                self.misses += 1
                mine = True
            else:
                self._entries.move_to_end(key)
                self.hits += 1
                mine = False
        if mine:
            try:
                value = compute()
            except BaseException as err:
                with self._lock:
                    self._entries.pop(key, None)
                entry.error = err
                entry.done.set()
                raise
            with self._lock:
                self._entries[key] = value
                while len(self._entries) > self.maxsize:
                    self._entries.popitem(last=False)
            entry.value = value
            entry.done.set()
            return value
        if isinstance(entry, _Pending):
            entry.done.wait()
            if entry.error is not None:
                raise entry.error
            return entry.value
        return entry


def freeze(value):
    """A hashable key holding ``value`` exactly: floats by their bits (``-0.0`` is not ``0.0``)."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, float):
        return ("f", value.hex())
    if isinstance(value, int):
        return ("i", value)
    if isinstance(value, dict):
        return ("d", tuple(sorted((str(k), freeze(v)) for k, v in value.items())))
    if isinstance(value, (list, tuple)):
        return ("l", tuple(freeze(v) for v in value))
    if isinstance(value, np.ndarray):
        return ("a", value.shape, value.dtype.str, value.tobytes())
    if isinstance(value, np.generic):
        return freeze(value.item())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):  # a Vehicle, a Rotor: its public fields
        fields = (f.name for f in dataclasses.fields(value) if not f.name.startswith("_"))
        return ("c", type(value).__name__, tuple(freeze(getattr(value, name)) for name in fields))
    raise TypeError(f"internal error: no design key for a {type(value).__name__}")
