"""Reference generator kernel: the signals of :mod:`nrotor_core.config.reference` at a time t."""

import math

from numba import njit

from .plant import INLINE, JIT

#: added to the period count of a periodic signal, so that t = k * period computed as a
#: product of plant steps (k dt) counts as period k however the division rounds
_EDGE = 1e-9


@njit(**INLINE)
def _signal(row, t):
    """One channel's value at ``t``; ``row`` as packed by :meth:`nrotor_core.config.reference.Signal.row`."""
    kind = int(row[0])
    if kind == 0:  # constant
        return row[1]
    if kind == 1:  # step
        return row[1] if t < row[3] else row[2]
    if kind == 2:  # sine
        return row[1] + row[2] * math.sin(2.0 * math.pi * t / row[3])
    if kind == 3:  # sawtooth
        phase = t / row[3] - math.floor(t / row[3])
        return row[1] + row[2] * (2.0 * phase - 1.0)
    if kind == 4:  # square: offset, amplitude, period, duty
        cycles = t / row[3] + _EDGE
        phase = cycles - math.floor(cycles)
        return row[1] + row[2] if phase < row[4] else row[1] - row[2]
    # steps: start, hold, n, initial, values
    if t < row[1] - _EDGE * row[2]:
        return row[4]
    k = math.floor((t - row[1]) / row[2] + _EDGE) % int(row[3])
    return row[5 + k]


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
