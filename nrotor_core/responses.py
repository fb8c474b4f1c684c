"""Step responses of a repeating test, cut out of a flight and made comparable (issue 13).

A repeating test (:func:`nrotor_core.config.reference.excitation`) steps each channel's
reference again and again. :func:`cut_step_responses` finds every step in a recorded
reference, cuts the response out from the step to the next one, aligns it at the step
(``t = 0``) and normalises it to go from 0 (the reference before the step) to 1 (after it),
so responses to steps of any size and direction, before and after a gain change, overlay on
one chart with the metrics of :func:`nrotor_core.metrics.normalised_metrics`. Channels are
x, y, z [m] and yaw [rad] (yaw the short way round, as the controller turns).

The x and y position loops act in the **heading frame** (the inertial x-y error rotated by
yaw, Figure 4.3): after a yaw turn an inertial x step is a step of the y loop.
:func:`history_step_responses` therefore measures x and y in the heading frame of the
reference yaw at each step, so a channel's responses are always its own loop's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config.reference import CHANNELS
from .config.requirements import StepRequirement
from .metrics import CHANNEL_COLUMNS, normalised_metrics, wrap

#: smallest reference jump counted as a step [m or rad]
MIN_STEP = 1e-6


@dataclass(frozen=True, eq=False)
class StepResponse:
    """One step of a channel and the response to it.

    Attributes
    ----------
    channel : str
        x, y, z or yaw.
    t0 : float
        Time of the step [s] (the first sample at the new reference).
    before, after : float
        Reference before and after the step [m or rad].
    t : (K,) array
        Seconds since the step.
    y : (K,) array
        The response normalised: 0 at the reference before the step, 1 after it.
    complete : bool
        The next step came (or the response lasted ``hold`` s): the response is whole.
    metrics : dict
        :func:`~nrotor_core.metrics.normalised_metrics` of ``(t, y)``.
    """

    channel: str
    t0: float
    before: float
    after: float
    t: np.ndarray
    y: np.ndarray
    complete: bool
    metrics: dict

    @property
    def size(self) -> float:
        return self.after - self.before

    def meets(self, requirement: StepRequirement) -> bool:
        """Overshoot and 2 % settling within ``requirement`` (an unsettled response fails)."""
        m = self.metrics
        return (m["overshoot_percent"] <= requirement.overshoot and m["settling_time"] is not None
                and m["settling_time"] <= requirement.settling)  # fmt: skip


def cut_step_responses(t, y, r, channel: str, *, hold: float | None = None) -> list[StepResponse]:
    """Every step of reference ``r`` and the response ``y`` to it, at times ``t`` [s].

    A response runs from its step to the sample before the next step (or the end of the
    data); it is ``complete`` if a next step came or, with ``hold``, it lasted ``hold`` s.
    Yaw (``channel == "yaw"``) is unwrapped about the new reference, the short way round.
    """
    t, y, r = (np.asarray(a, dtype=float) for a in (t, y, r))
    if t.size < 2:
        return []
    angle = channel == "yaw"
    dr = wrap(np.diff(r)) if angle else np.diff(r)
    jumps = np.flatnonzero(np.abs(dr) > MIN_STEP) + 1
    ends = np.append(jumps[1:], t.size)
    out = []
    # a ramp or a sine changes at every sample: only the jumps held for 2 samples or more are
    # steps, and they are picked out at once (a Python loop over every sample costs the render loop)
    for j in np.flatnonzero(ends - jumps >= 2):
        k0, k1 = jumps[j], ends[j]
        after = r[k0]
        size = float(dr[k0 - 1])
        before = after - size
        ys = y[k0:k1]
        if angle:
            ys = after - wrap(after - ys)
        ts = t[k0:k1] - t[k0]
        frac = (ys - before) / size
        complete = j + 1 < len(jumps) or (hold is not None and ts[-1] >= hold - 1.5 * np.median(np.diff(ts)))
        out.append(StepResponse(channel, float(t[k0]), float(before), float(after), ts, frac, bool(complete),
                                normalised_metrics(ts, frac)))  # fmt: skip
    return out


def heading_frame(position_xy, yaw) -> np.ndarray:
    """(K, 2) inertial x-y rotated into the heading frame of ``yaw`` (K,) [rad]: ``R_z(yaw)^T p``."""
    c, s = np.cos(yaw), np.sin(yaw)
    x, y = position_xy[:, 0], position_xy[:, 1]
    return np.column_stack([c * x + s * y, -s * x + c * y])


def history_step_responses(history: dict, *, hold: float | None = None) -> dict:
    """:func:`cut_step_responses` of each channel of an engine history (or a dict with ``t``,
    ``state`` (K, 12) and ``reference`` (K, 4)): ``{channel: [StepResponse, ...]}``, x and y
    in the heading frame of the reference yaw (held at its value at each step, so that a
    yaw step is not read as a position step)."""
    t, state, ref = history["t"], history["state"], history["reference"]
    out = {c: [] for c in CHANNELS}
    for i, c in ((2, "z"), (3, "yaw")):
        out[c] = cut_step_responses(t, state[:, CHANNEL_COLUMNS[c]], ref[:, i], c, hold=hold)
    if len(t) < 2:
        return out
    # segments of constant reference yaw; within each, x and y in its heading frame
    yaw_edges = np.flatnonzero(np.abs(wrap(np.diff(ref[:, 3]))) > MIN_STEP) + 1
    bounds = np.array([0, *yaw_edges.tolist(), len(t)])
    held = np.flatnonzero(np.diff(bounds) >= 2)  # a yaw ramp: every sample its own segment, none held
    for k0, k1 in zip(bounds[held].tolist(), bounds[held + 1].tolist(), strict=True):
        psi = np.full(k1 - k0, ref[k0, 3])
        p_h = heading_frame(state[k0:k1, 0:2], psi)
        r_h = heading_frame(ref[k0:k1, 0:2], psi)
        for j, c in enumerate(("x", "y")):
            out[c] += cut_step_responses(t[k0:k1], p_h[:, j], r_h[:, j], c, hold=hold)
    return out
