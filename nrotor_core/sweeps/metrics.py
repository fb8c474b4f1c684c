"""The metrics of one flight of a sweep, computed from its :class:`~nrotor_core.simulation.SimulationResult`.

Step metrics are those of the step responses cut out of the flight
(:func:`nrotor_core.responses.history_step_responses`, x and y in the heading frame, as
the ghost response of :func:`nrotor_core.prediction.predict_step` reads them) for the
test's channel: the stepped channel of a ``step-*`` test; for ``preset`` and
``scenario`` the first of x, y, z, yaw whose reference steps (all its steps: the worst
of them); ``hover`` has no step. NaN means "not defined here" (no step, or the flight
ended before one); a response that never came within 2 % has settling time ``inf``.
"""

from __future__ import annotations

import math

import numpy as np

from ..config.reference import CHANNELS
from ..errors import TrimError
from ..responses import history_step_responses
from ..trim import trim

#: metric column -> meaning (unit)
METRICS = {
    "stable": "the flight ran to its end without a crash or a divergence (bool)",
    "overshoot_percent": "largest excursion beyond the new reference, in % of the step (worst step)",
    "settling_time": "2 % settling time after the step [s] (worst step; inf: never settled)",
    "steady_state_error": "reference minus response over the last 10 % of the step's hold [m or rad] (largest)",
    "worst_hover_error": "largest distance of the position from its reference over the flight [m]",
    "peak_thrust_share": "largest rotor command over that rotor's thrust_max (above 1: saturated)",
    "trim_margin": "hover trim margin of the flight's true vehicle [N] (eq. 4.1; NaN: it cannot hover)",
}
#: text columns every table has: why a flight crashed, why a combination was refused ("" if not)
TEXT_COLUMNS = ("crash", "error")


def step_channel(test: str, responses: dict) -> str | None:
    """The channel whose step metrics a flight of ``test`` reports (module notes)."""
    if test.startswith("step-"):
        return test[5:]
    if test == "hover":
        return None
    return next((c for c in CHANNELS if responses[c]), None)


def flight_metrics(result, flown, test: str) -> dict:
    """Every metric of :data:`METRICS` (and the ``crash`` text) of ``result``, the flight of
    the preset ``flown`` (after the test was applied) in a sweep of ``test``."""
    history = {"t": result.t, "state": result.states, "reference": result.references}
    responses = history_step_responses(history)
    channel = step_channel(test, responses)
    cuts = responses[channel] if channel else []
    nan = math.nan
    overshoot = settling = sse = nan
    if cuts:
        overshoot = max(r.metrics["overshoot_percent"] for r in cuts)
        times = [r.metrics["settling_time"] for r in cuts]
        settling = math.inf if any(s is None for s in times) else max(times)
        errors = [r.metrics["steady_state_error"] * r.size for r in cuts]
        sse = max(errors, key=abs)
    position_error = np.linalg.norm(result.states[:, 0:3] - result.references[:, 0:3], axis=1)
    try:
        margin = float(trim(flown.vehicle).margin)
    except TrimError:
        margin = nan
    return {
        "stable": result.crash is None,
        "overshoot_percent": float(overshoot),
        "settling_time": float(settling),
        "steady_state_error": float(sse),
        "worst_hover_error": float(position_error.max()) if position_error.size else nan,
        "peak_thrust_share": float((result.commands / flown.vehicle.thrust_max).max()) if result.t.size else nan,
        "trim_margin": margin,
        "crash": "" if result.crash is None else result.crash.reason,
    }
