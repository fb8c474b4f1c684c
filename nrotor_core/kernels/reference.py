"""Reference generator kernel: the signals of :mod:`nrotor_core.references` at a time t."""

import math

from numba import njit

from .plant import INLINE, JIT


@njit(**INLINE)
def _signal(row, t):
    kind = int(row[0])
    if kind == 0:
        return row[1]
    if kind == 1:
        return row[1] if t < row[3] else row[2]
    if kind == 2:
        return row[1] + row[2] * math.sin(2.0 * math.pi * t / row[3])
    phase = t / row[3] - math.floor(t / row[3])
    return row[1] + row[2] * (2.0 * phase - 1.0)


@njit(**JIT)
def reference_at(signals, waypoints, t, out):
    """Write ``[x, y, z, yaw]`` at time ``t`` into ``out`` (Numba).

    ``waypoints`` (W, 5) rows ``[t, x, y, z, yaw]``; rows with a NaN time are
    padding (a batch of presets shares one array shape), and with no valid
    row the four channel ``signals`` apply.
    """
    if waypoints.shape[0] > 0 and not math.isnan(waypoints[0, 0]):
        k = 0
        for j in range(1, waypoints.shape[0]):
            if waypoints[j, 0] <= t:
                k = j
        for c in range(4):
            out[c] = waypoints[k, 1 + c]
        return
    for c in range(4):
        out[c] = _signal(signals[c], t)
