"""Step-response and tracking metrics per channel (x, y, z, yaw).

For a channel whose reference is a step (or changes once, as a waypoint
does), measured from the step time ``t0`` with step size ``d = final -
initial``:

* rise time: from 10 % to 90 % of ``d``;
* overshoot: largest excursion beyond the final value, in % of ``|d|``;
* settling time (2 %): last time the response is outside ``final +- 0.02 |d|``;
* steady-state error: mean error over the last 10 % of the run (at least 0.2 s).

Every channel gets the RMS tracking error over the whole run. Yaw errors are
wrapped to [-pi, pi), and a yaw step is the turn the controller makes: the short
way round (its yaw error is wrapped). A step whose wrapped size differs from the
reference's jump says ``"wrapped": True`` (with the jump as ``reference_step_size``);
one of whole turns (2 pi, 4 pi, ...) asks for no turn at all, so it has no rise,
overshoot or settling time (None) and its steady-state error is the wrapped error.
"""

from __future__ import annotations

import numpy as np

CHANNEL_COLUMNS = {"x": 0, "y": 1, "z": 2, "yaw": 8}
#: a wrapped yaw step smaller than this [rad] is no turn (a reference jump of whole turns)
NO_TURN = 1e-9


def wrap(a):
    """Angles wrapped to [-pi, pi)."""
    return (a + np.pi) % (2 * np.pi) - np.pi


def channel_metrics(t, y, r, *, angle=False) -> dict:
    """Metrics of one channel: response ``y`` to reference ``r`` sampled at ``t``."""
    err = wrap(r - y) if angle else r - y
    out = {"rms_error": float(np.sqrt(np.mean(err**2))) if len(t) else None}
    jumps = np.flatnonzero(np.abs(np.diff(r)) > 1e-9)
    if len(jumps) != 1:
        return out | {"step": False}
    k0 = jumps[0] + 1
    t0, r0, r1 = t[k0], r[k0 - 1], r[k0]
    d = jump = float(r1 - r0)
    ts, ys = t[k0:] - t0, y[k0:]
    if angle:  # the short way round, as the controller turns (its yaw error is wrapped)
        d = float(wrap(d))
        r0 = r1 - d
        ys = r1 - wrap(r1 - ys)
    sse = float(np.mean(r1 - ys[ts >= ts[-1] - max(0.1 * ts[-1], 0.2)]))
    step = {"step": True, "step_time": float(t0), "step_size": d, "reference_step_size": jump,
            "wrapped": bool(abs(d - jump) > NO_TURN)}  # fmt: skip
    if abs(d) <= NO_TURN:  # whole turns: already there, nothing rises or overshoots
        return out | step | {"rise_time": None, "overshoot_percent": None, "settling_time": None,
                             "steady_state_error": sse}  # fmt: skip
    shape = normalised_metrics(ts, (ys - r0) / d)
    keys = ("rise_time", "overshoot_percent", "settling_time")
    return out | step | {k: shape[k] for k in keys} | {"steady_state_error": sse}


def normalised_metrics(ts, frac) -> dict:
    """The shape of a step response normalised to go from 0 to 1 (``frac``, at ``ts`` seconds
    after the step): ``rise_time`` (10 % to 90 %), ``overshoot_percent``, ``settling_time``
    (2 %; None if not settled within ``ts``), ``steady_state_error`` (1 - mean over the last
    10 %, at least 0.2 s) and ``iae`` (integral of ``|1 - frac|`` dt [s], trapezoidal)."""
    ts, frac = np.asarray(ts, dtype=float), np.asarray(frac, dtype=float)
    rise = None
    i10 = np.flatnonzero(frac >= 0.1)
    i90 = np.flatnonzero(frac >= 0.9)
    if len(i10) and len(i90):
        rise = float(ts[i90[0]] - ts[i10[0]])
    outside = np.flatnonzero(np.abs(frac - 1.0) > 0.02)
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(ts) - 1:
        settling = None  # not settled by the end
    else:
        settling = float(ts[outside[-1] + 1])
    err = np.abs(1.0 - frac)
    tail = frac[ts >= ts[-1] - max(0.1 * ts[-1], 0.2)]
    return {
        "rise_time": rise,
        "overshoot_percent": float(max(0.0, np.max(frac) - 1.0) * 100.0),
        "settling_time": settling,
        "steady_state_error": float(1.0 - np.mean(tail)),
        "iae": float(np.sum(0.5 * (err[1:] + err[:-1]) * np.diff(ts))),
    }


def step_metrics(result) -> dict:
    """:func:`channel_metrics` for x, y, z and yaw of a :class:`~nrotor_core.simulation.SimulationResult`."""
    out = {}
    for i, (name, col) in enumerate(CHANNEL_COLUMNS.items()):
        out[name] = channel_metrics(result.t, result.states[:, col], result.references[:, i], angle=name == "yaw")
    return out
