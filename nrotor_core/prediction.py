"""Predict a step response before a change is applied (issue 13's ghost response).

The standard step of a channel is the step of the repeating test
(:func:`nrotor_core.config.reference.excitation`) flown on its own: the vehicle hovers at
rest at the channel's resting reference, and at :data:`STEP_AT` s the channel's reference
steps by its amplitude, for ``hold`` s. :func:`predict_step` flies it with a candidate
change merged in: the same non-linear closed loop kernel, true vehicle, controller model,
loop rates and limits as the live flight, without touching any engine.
"""

from __future__ import annotations

import math
from dataclasses import replace

from .changes import apply_change
from .config.reference import CHANNELS, EXCITATION_AMPLITUDE, EXCITATION_HOLD, Reference, Signal, resting_value
from .errors import PresetError
from .preset import Preset
from .responses import StepResponse, history_step_responses
from .simulation import simulate

#: when the standard step comes after the start [s] (the response is cut from it)
STEP_AT = 0.1


def standard_step(preset: Preset, channel: str, amplitude: float | None = None,
                  hold: float = EXCITATION_HOLD) -> Preset:  # fmt: skip
    """``preset`` flying the standard step of ``channel`` (x, y, z or yaw): hovering at rest at
    the resting reference (no scenario, no initial velocity or rates), stepping by
    ``amplitude`` (default :data:`~nrotor_core.config.reference.EXCITATION_AMPLITUDE`) at
    :data:`STEP_AT` s, flown for ``hold`` s after it. An x or y step is along that axis of the
    heading frame of the resting yaw, so it is a step of that channel's own loop."""
    if channel not in CHANNELS:
        raise PresetError(f"must be one of {', '.join(CHANNELS)}, got {channel!r}", "channel")
    rest = {c: resting_value(preset.reference, c) for c in CHANNELS}
    a = EXCITATION_AMPLITUDE[channel] if amplitude is None else float(amplitude)
    step = dict.fromkeys(CHANNELS, 0.0)
    if channel in ("x", "y"):  # a step of the x or y loop: along that axis of the heading frame (Figure 4.3)
        ux, uy = (1.0, 0.0) if channel == "x" else (0.0, 1.0)
        c, s = math.cos(rest["yaw"]), math.sin(rest["yaw"])
        step["x"], step["y"] = a * (c * ux - s * uy), a * (s * ux + c * uy)
    else:
        step[channel] = a
    signals = {
        c: Signal("constant", {"value": rest[c]})
        if step[c] == 0.0
        else Signal("step", {"initial": rest[c], "final": rest[c] + step[c], "time": STEP_AT})
        for c in CHANNELS
    }
    sim = replace(preset.simulation, duration=STEP_AT + hold, start="hover", position=(rest["x"], rest["y"], rest["z"]),
                  velocity=(0.0, 0.0, 0.0), attitude=(0.0, 0.0, rest["yaw"]), body_rates=(0.0, 0.0, 0.0),
                  record_every=1)  # fmt: skip
    return preset.replace(reference=Reference(**signals), simulation=sim, scenario=())


def predict_step(preset: Preset, channel: str, change: dict | None = None, *, amplitude: float | None = None,
                 hold: float = EXCITATION_HOLD) -> StepResponse | None:  # fmt: skip
    """The standard step response of ``channel`` with ``change`` (preset format, the change
    language of :mod:`nrotor_core.changes`) merged into ``preset``; None if the vehicle
    crashed before the response could be cut out.

    Raises
    ------
    PresetError
        The change is invalid (naming its field), as :meth:`Engine.submit` would say.
    """
    candidate = apply_change(preset, change) if change else preset
    run = simulate(standard_step(candidate, channel, amplitude, hold))
    history = {"t": run.t, "state": run.states, "reference": run.references}
    cuts = history_step_responses(history, hold=hold)[channel]
    return cuts[0] if cuts else None
