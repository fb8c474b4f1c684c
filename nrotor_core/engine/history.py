"""The history ring: the rows the kernel recorded, kept for the last ``history_seconds``.

One writer (the simulation thread), lock-free readers. The writer copies each chunk's
rows (a :class:`nrotor_core.runner.Records`) into a preallocated ring holding at least
``keep`` rows and publishes its row count after writing; a reader drops the oldest rows
that may have been overwritten while it copied (the ring has spare rows for that, so in
practice nothing is dropped). A reset starts a new ring.

Keys (:meth:`HistoryRing.read`), one row per recorded step, oldest first: ``t`` (K,),
``state`` (K, 12), ``reference`` (K, 4), ``commands`` (K, N), ``thrusts`` (K, N),
``saturated`` (K, N) bool, ``internals`` (K, 7), ``estimate`` (K, 12), ``body_rates``
(K, 3) and ``attitude_reference`` (K, 3), as :class:`nrotor_core.simulation.SimulationResult`
has them (with plural names): the rows are the runner's.
"""

from __future__ import annotations

import numpy as np

from ..runner import RECORD_NAMES, Records, allocate_records

__all__ = ["HISTORY_KEYS", "ROWS_PER_CHUNK", "HistoryRing"]

#: most rows one chunk writes into the history (chunks are shortened to fit)
ROWS_PER_CHUNK = 256
HISTORY_KEYS = RECORD_NAMES + ("saturated",)


class HistoryRing:
    """Preallocated ring of decimated rows (module notes)."""

    def __init__(self, keep: int, n_rotors: int):
        self.keep = keep
        self.cap = keep + ROWS_PER_CHUNK + 16
        arrays = allocate_records(self.cap, n_rotors)
        self.arrays = dict(zip(RECORD_NAMES, arrays, strict=False))
        self.arrays["saturated"] = np.zeros((self.cap, n_rotors), dtype=bool)
        self._targets = tuple(self.arrays[name] for name in HISTORY_KEYS)  # in the order of Records
        self.count = 0  # rows ever written; published after the rows

    def write(self, records: Records) -> None:
        rows = records.rows
        if rows <= 0:
            return
        cap = self.cap
        i0 = self.count % cap
        first = min(rows, cap - i0)
        for a, src in zip(self._targets, (*records.arrays, records.saturated), strict=False):
            a[i0 : i0 + first] = src[:first]
            if first < rows:
                a[: rows - first] = src[first:rows]
        self.count += rows

    def _spans(self, start: int, stop: int) -> list:
        """Rows ``start`` to ``stop`` (counts of rows written) as one or two slices of the ring."""
        i = start % self.cap
        n = stop - start
        return [(i, i + n)] if i + n <= self.cap else [(i, self.cap), (0, i + n - self.cap)]

    def read(self, seconds: float | None) -> dict:
        """The last ``seconds`` of rows (all kept when None), copies, by :data:`HISTORY_KEYS`."""
        cap = self.cap
        c1 = self.count
        start = c1 - min(c1, self.keep)
        if seconds is not None and c1 > start:
            t = self.arrays["t"]
            t_from = t[(c1 - 1) % cap] - seconds - 1e-9
            start += sum(int(np.searchsorted(t[a:b], t_from, side="left")) for a, b in self._spans(start, c1))
        spans = self._spans(start, c1)
        out = {name: np.concatenate([a[i:j] for i, j in spans]) for name, a in self.arrays.items()}
        # rows a concurrent write may have overwritten while we copied (oldest first)
        drop = self.count + ROWS_PER_CHUNK - cap - start
        if drop > 0:
            out = {name: a[drop:] for name, a in out.items()}
        return out
