"""The reference generator (sec. 3.1.2): desired x, y, z and yaw over time.

The ``reference:`` section (its signals, data and checks) is
:mod:`nrotor_core.config.reference`, whose names are re-exported here;
:func:`reference_values` evaluates it with the kernel the closed loop uses.
"""

from __future__ import annotations

import numpy as np

from .config.reference import (  # noqa: F401 - the section's names, re-exported
    _ANGLE,
    _PERIOD,
    _POSITION,
    _TIME,
    CHANNELS,
    MAX_WAYPOINTS,
    SIGNAL_TYPES,
    Reference,
    Signal,
    reference_from_dict,
    signal_from_dict,
)  # fmt: skip
from .kernels.reference import reference_at


def reference_values(reference: Reference, t) -> np.ndarray:
    """``[x, y, z, yaw]`` of ``reference`` at time(s) ``t`` [s]: shape (4,), or (len(t), 4)."""
    sig, wp = reference.arrays()
    ts = np.atleast_1d(np.asarray(t, dtype=float))
    out = np.empty((ts.size, 4))
    for k, tk in enumerate(ts):
        reference_at(sig, wp, tk, out[k])
    return out[0] if np.ndim(t) == 0 else out
