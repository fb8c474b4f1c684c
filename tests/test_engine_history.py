"""The engine's history ring (nrotor_core.engine.history): what a reader gets is the last rows written."""

from __future__ import annotations

import numpy as np
import pytest

from nrotor_core.engine.history import HISTORY_KEYS, ROWS_PER_CHUNK, HistoryRing
from nrotor_core.runner import Records

DT = 0.005


def chunk(k0: int, rows: int, n: int = 4) -> Records:
    """``rows`` rows numbered from ``k0``: t = k * DT, every other column k too (saturated: k odd)."""
    rec = Records(rows, n)
    k = np.arange(k0, k0 + rows, dtype=float)
    for a in rec.arrays:
        a[...] = k.reshape((-1,) + (1,) * (a.ndim - 1)) * (DT if a.ndim == 1 else 1.0)
    rec.saturated[...] = (k.astype(int) % 2 == 1)[:, None]
    rec.rows = rows
    return rec


@pytest.mark.parametrize("chunk_rows", [1, 7, 100, ROWS_PER_CHUNK])
@pytest.mark.parametrize("seconds", [None, 0.0, 0.05, 1.0, 1e9])
def test_a_read_is_the_last_rows_in_order_across_the_ring_s_wrap(chunk_rows, seconds):
    keep = 300
    ring = HistoryRing(keep, 4)
    written = 0
    for _ in range(3 * ring.cap // chunk_rows + 5):  # round the ring more than twice
        ring.write(chunk(written, chunk_rows))
        written += chunk_rows
        out = ring.read(seconds)
        k_all = np.arange(max(0, written - keep), written)
        if seconds is not None:
            k_all = k_all[k_all * DT >= (written - 1) * DT - seconds - 1e-9]  # the last `seconds` s
        assert set(out) == set(HISTORY_KEYS)
        np.testing.assert_array_equal(out["t"], k_all * DT)
        np.testing.assert_array_equal(out["state"], np.repeat(k_all[:, None], 12, axis=1).astype(float))
        np.testing.assert_array_equal(out["saturated"][:, 0], k_all % 2 == 1)
        out["t"][:] = -1.0  # a copy: the ring is not changed through it
    assert ring.read(None)["t"][-1] == (written - 1) * DT
