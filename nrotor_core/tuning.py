"""Suggest gains for one channel that meet its step requirements with the least effort (issue 13).

The search flies the channel's standard step (:func:`nrotor_core.prediction.standard_step`:
the non-linear closed loop of the live flight, true vehicle, controller model, rates and
limits) for whole populations of candidate gains at once with
:func:`nrotor_core.batch.simulate_batch`, driven by SciPy's differential evolution
(``vectorized=True``: one batch per generation). A candidate is scored by

* its requirement violation (``requirements:`` of the preset, :mod:`nrotor_core.config.requirements`):
  the overshoot beyond the allowed one in units of it, the 2 % settling time beyond the
  allowed one in units of it (a response that never settles, or a crash, counts as far
  beyond), and, among candidates that meet the requirement,
* its control effort: the RMS over the flight of the rotor commands' deviation from the
  hover thrusts, in units of the hover thrust (eq. 4.1).

Feasible candidates always rank before infeasible ones. The searched gains are, for PID, the
channel's outer-loop gains (position x, y, z: ``kp, ki, kd``; yaw attitude: ``kp, ki``) and,
for LQR, the channel's ``Q`` diagonal (``R`` kept: only the ratio matters), all on a log
scale. The suggestion is a change in the preset format: nothing is applied here.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import differential_evolution

from .batch import simulate_batch
from .changes import apply_change
from .config.controller import LQR_CHANNELS
from .config.reference import CHANNELS, EXCITATION_HOLD
from .errors import PresetError
from .prediction import standard_step
from .preset import Preset
from .responses import StepResponse, history_step_responses
from .trim import equilibrium_thrusts

#: PID gains searched per channel: (loop, channel, gains) and their log-uniform ranges
PID_SEARCH = {"x": ("position", "x", ("kp", "ki", "kd")), "y": ("position", "y", ("kp", "ki", "kd")),
              "z": ("position", "z", ("kp", "ki", "kd")), "yaw": ("attitude", "yaw", ("kp", "ki"))}  # fmt: skip
PID_RANGES = {"kp": (0.3, 300.0), "ki": (0.01, 100.0), "kd": (0.03, 100.0)}
#: LQR Q entries are searched from 1e-4 to 1e4 times the preset's
LQR_DECADES = 4.0
#: the score of a candidate that crashed or never settled (violation units)
FAR = 100.0


@dataclass(frozen=True)
class Suggestion:
    """The outcome of :func:`suggest_gains`.

    Attributes
    ----------
    channel : str
    change : dict
        The suggested gains as a change in the preset format (apply it with
        ``Engine.submit(change)`` or :func:`nrotor_core.changes.apply_change`).
    response : StepResponse or None
        Its standard step response.
    meets : bool
        Whether it meets the requirement.
    message : str
        One line for the user: what was found, or why the requirement cannot be met.
    effort : float
        RMS command deviation from hover, in hover thrusts.
    flights : int
        Non-linear flights simulated.
    seconds : float
        Time the search took.
    """

    channel: str
    change: dict
    response: StepResponse | None
    meets: bool
    message: str
    effort: float
    flights: int
    seconds: float


def _pid_candidate(preset: Preset, channel: str, values: dict) -> Preset:
    loop, ch, _gains = PID_SEARCH[channel]
    pid = preset.controller.pid.with_gain(loop, ch, **values)
    return preset.replace(controller=dataclasses.replace(preset.controller, pid=pid))


def _lqr_candidate(preset: Preset, channel: str, q: tuple) -> Preset:
    lqr = preset.controller.lqr
    weights = dataclasses.replace(lqr.weights(channel), Q=tuple(q))
    return preset.replace(controller=dataclasses.replace(preset.controller, lqr=dataclasses.replace(lqr, **{
        channel: weights})))  # fmt: skip


def _search_space(preset: Preset, channel: str):
    """``(bounds, x0, decode)``: log10 bounds, the preset's own point, vector -> (candidate, change)."""
    c = preset.controller
    if c.type == "pid":
        loop, ch, gains = PID_SEARCH[channel]
        now = c.pid.gains(loop, ch)
        bounds = [tuple(math.log10(v) for v in PID_RANGES[g]) for g in gains]
        x0 = [
            min(max(math.log10(max(getattr(now, g), 1e-12)), lo), hi)
            for g, (lo, hi) in zip(gains, bounds, strict=False)
        ]

        def decode(v):
            values = {g: float(10.0**x) for g, x in zip(gains, v, strict=False)}
            return _pid_candidate(preset, channel, values), {"controller": {"pid": {loop: {ch: values}}}}

        return bounds, x0, decode
    w = c.lqr.weights(channel)
    base = np.maximum(np.asarray(w.Q, dtype=float), 1e-6)
    bounds = [(math.log10(b) - LQR_DECADES, math.log10(b) + LQR_DECADES) for b in base]
    x0 = [math.log10(b) for b in base]

    def decode(v):
        q = tuple(float(10.0**x) for x in v)
        return _lqr_candidate(preset, channel, q), {"controller": {"lqr": {channel: {"Q": list(q)}}}}

    return bounds, x0, decode


def _score(response: StepResponse | None, crashed: bool, requirement, effort: float) -> tuple[float, float]:
    """``(violation, effort)``: violation 0 means the requirement is met."""
    if crashed or response is None:
        return FAR, effort
    m = response.metrics
    over = max(0.0, m["overshoot_percent"] - requirement.overshoot) / max(requirement.overshoot, 1.0)
    settling = m["settling_time"]
    late = FAR / 2 if settling is None else max(0.0, settling - requirement.settling) / requirement.settling
    return over + late, effort


def suggest_gains(preset: Preset, channel: str, *, time_budget: float = 8.0, seed: int = 0,
                  popsize: int = 10, progress: Callable[[int, float], None] | None = None,
                  processes: bool | None = None) -> Suggestion:  # fmt: skip
    """Search gains of ``channel`` (x, y, z or yaw) meeting ``preset.requirements[channel]``.

    ``time_budget`` [s] bounds the search (it stops at the end of the generation that passes
    it); ``progress(flights, best_violation)`` is called after each generation; ``processes`` is
    :func:`~nrotor_core.batch.simulate_batch`'s (False: set-ups in this process). PID or LQR as
    the preset's controller is. The standard step is the repeating test's (+-0.5 m, 45 deg,
    held :data:`~nrotor_core.config.reference.EXCITATION_HOLD` s).

    Raises
    ------
    PresetError
        ``channel`` is not one of x, y, z, yaw (LQR: with weights for it).
    """
    if channel not in CHANNELS or (preset.controller.type == "lqr" and channel not in LQR_CHANNELS):
        raise PresetError(f"must be one of {', '.join(CHANNELS)}, got {channel!r}", "channel")
    t_start = time.perf_counter()
    requirement = preset.requirements[channel]
    bounds, x0, decode = _search_space(preset, channel)
    hover = equilibrium_thrusts(preset.vehicle)
    scale = float(np.mean(hover))
    seen: dict = {}  # rounded vector -> (violation, effort, response)
    stats = {"flights": 0, "best": math.inf}

    def evaluate(population: np.ndarray) -> np.ndarray:
        vectors = population.T if population.ndim == 2 else population[None, :]
        keys = [tuple(np.round(v, 9)) for v in vectors]
        todo = [(k, v) for k, v in zip(keys, vectors, strict=False) if k not in seen]
        if todo:
            flights = [standard_step(decode(v)[0], channel) for _k, v in todo]
            for (k, _v), run in zip(todo, simulate_batch(flights, processes=processes), strict=False):
                history = {"t": run.t, "state": run.states, "reference": run.references}
                cuts = history_step_responses(history, hold=EXCITATION_HOLD)[channel]
                effort = float(np.sqrt(np.mean(((run.commands - hover) / scale) ** 2))) if run.t.size else FAR
                response = cuts[0] if cuts else None
                seen[k] = (*_score(response, run.crash is not None, requirement, effort), response)
            stats["flights"] += len(todo)
        scores = []
        for k in keys:
            violation, effort, _r = seen[k]
            scores.append(effort if violation == 0.0 else 10.0 + violation)
            stats["best"] = min(stats["best"], violation)
        return np.array(scores)

    def callback(*_args, **_kw):
        if progress is not None:
            progress(stats["flights"], stats["best"])
        return time.perf_counter() - t_start > time_budget

    differential_evolution(evaluate, bounds, x0=x0, popsize=popsize, maxiter=200, tol=1e-3, seed=seed,
                           vectorized=True, updating="deferred", polish=False, callback=callback)  # fmt: skip
    best_key = min(seen, key=lambda k: (seen[k][0] > 0.0, seen[k][0] if seen[k][0] > 0.0 else seen[k][1]))
    violation, effort, response = seen[best_key]
    _candidate, change = decode(np.array(best_key))
    apply_change(preset, change)  # the suggestion is a valid change (raises otherwise)
    seconds = time.perf_counter() - t_start
    meets = violation == 0.0
    return Suggestion(channel, change, response, meets, _message(channel, requirement, response, meets, change),
                      effort, stats["flights"], seconds)  # fmt: skip


def _message(channel, requirement, response, meets, change) -> str:
    asked = f"overshoot <= {requirement.overshoot:g} %, 2 % settling <= {requirement.settling:g} s"
    if response is None:
        return f"{channel}: the requirements cannot be met ({asked}): every candidate crashed"
    m = response.metrics
    settling = "never within the test" if m["settling_time"] is None else f"{m['settling_time']:.2f} s"
    got = f"overshoot {m['overshoot_percent']:.1f} %, settling {settling}"
    if meets:
        return f"{channel}: {got} (asked {asked})"
    return (
        f"{channel}: the requirements cannot be met with this vehicle and its limits ({asked}); "
        f"the closest found: {got}"
    )
