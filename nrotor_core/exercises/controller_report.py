"""The verdicts of a controller check and its report (sec. 4.3).

:func:`judge_step` cuts the standard step of a channel out of a flight as the built-in
controllers' responses are cut (:func:`nrotor_core.responses.history_step_responses`, metrics
of :func:`nrotor_core.metrics.normalised_metrics`) and judges it against the preset's
requirement (overshoot and 2 % settling time): a :class:`StepCheck`. :func:`judge_mismatch`
judges the hover with the true vehicle :data:`MISMATCH_FACTOR` times as heavy as the
controller believes: it passes when no crash happens and every channel's steady-state error
ends within :data:`MISMATCH_BAND` of its standard step (an integral action is needed): a
:class:`MismatchCheck`. :class:`ControllerReport` holds them all, as printable lines and as a dict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..config.reference import CHANNELS, EXCITATION_AMPLITUDE
from ..errors import escape_text
from ..responses import StepResponse, history_step_responses
from .compiled import NumbaVariant
from .controller_flight import Flight

#: the true vehicle's mass over the controller's belief in the mismatch test
MISMATCH_FACTOR = 1.2
#: the steady-state error allowed at the end of the mismatch hover, as a fraction of each channel's standard step
MISMATCH_BAND = 0.02
_UNIT = {"x": "m", "y": "m", "z": "m", "yaw": "rad"}


@dataclass(frozen=True, eq=False)
class StepCheck:
    """The standard step of one channel.

    Attributes
    ----------
    channel : str
    passed : bool
    reason : str
        One line: the metrics against the requirement, or why it failed.
    requirement : StepRequirement
        ``preset.requirements[channel]``.
    response : StepResponse or None
        The response cut out as the built-in controllers' are (None if the flight crashed
        before the step).
    flight : Flight
    """

    channel: str
    passed: bool
    reason: str
    requirement: object
    response: StepResponse | None
    flight: Flight

    @property
    def metrics(self) -> dict | None:
        """Rise time, overshoot, 2 % settling, steady-state error, IAE (:func:`~nrotor_core.metrics.normalised_metrics`)."""
        return None if self.response is None else self.response.metrics

    def to_dict(self) -> dict:
        return {"channel": self.channel, "passed": self.passed, "reason": self.reason,
                "requirement": self.requirement.to_dict(), "metrics": self.metrics, "crash": self.flight.crash,
                "crash_time": self.flight.crash_time, "saturated_fraction": self.flight.saturated}  # fmt: skip


@dataclass(frozen=True, eq=False)
class MismatchCheck:
    """The hover with the true vehicle heavier than the controller believes.

    Attributes
    ----------
    passed : bool
    reason : str
    mass_true, mass_believed : float
        [kg].
    final_errors : dict
        ``{channel: steady-state error}`` at the end (reference minus response, mean over the
        last 10 %, at least 0.2 s, as :mod:`nrotor_core.metrics` defines it) [m or rad].
    max_sag : float
        Largest drop below the altitude reference [m].
    flight : Flight
    """

    passed: bool
    reason: str
    mass_true: float
    mass_believed: float
    final_errors: dict
    max_sag: float
    flight: Flight

    def to_dict(self) -> dict:
        return {"passed": self.passed, "reason": self.reason, "mass_true": self.mass_true,
                "mass_believed": self.mass_believed, "final_errors": self.final_errors, "max_sag": self.max_sag,
                "crash": self.flight.crash, "crash_time": self.flight.crash_time}  # fmt: skip


@dataclass(frozen=True, eq=False)
class ControllerReport:
    """The result of :func:`~.controller_check.check_controller`.

    Attributes
    ----------
    source : str
    preset : str
        The preset's name.
    passed : bool
        Every standard step met its requirement and the mismatch hover passed.
    architecture : str or None
    rates : dict
        ``{function: Hz}`` as realised on the plant step.
    gains : dict
        ``{name: value}`` flown.
    steps : dict
        ``{channel: StepCheck}``.
    mismatch : MismatchCheck or None
    error : str or None
        Why the check stopped: the file does not load, or a call failed or returned
        something wrong (the message says which function, when, with which input).
    numba : NumbaVariant or None
        With ``numba=True``: whether the controller compiled (it was flown compiled if so).
    """

    source: str
    preset: str
    passed: bool
    architecture: str | None = None
    rates: dict = field(default_factory=dict)
    gains: dict = field(default_factory=dict)
    steps: dict = field(default_factory=dict)
    mismatch: MismatchCheck | None = None
    error: str | None = None
    numba: NumbaVariant | None = None

    def lines(self) -> list[str]:
        """The report as printable lines."""
        out = [f"Controller check of {self.source} on preset {self.preset!r}: {'PASSED' if self.passed else 'FAILED'}"]
        if self.architecture:
            rates = ", ".join(f"{n} at {hz:g} Hz" for n, hz in self.rates.items())
            out.append(f"{self.architecture} controller: {rates}")
        if self.numba is not None:
            out.append(f"Numba: {self.numba.message}")
        for c, s in self.steps.items():
            out.append(f"{c} step: {'ok' if s.passed else 'FAILED'}: {s.reason}")
        if self.mismatch is not None:
            m = self.mismatch
            out.append(f"hover with the vehicle {MISMATCH_FACTOR:g} x as heavy as believed ({m.mass_true:.4g} kg, "
                       f"believed {m.mass_believed:.4g} kg): {'ok' if m.passed else 'FAILED'}: {m.reason}")  # fmt: skip
        if self.error:
            out.append(f"error: {self.error}")
        return [escape_text(line) for line in out]

    def text(self) -> str:
        return "\n".join(self.lines())

    def to_dict(self) -> dict:
        return {"source": self.source, "preset": self.preset, "passed": self.passed,
                "architecture": self.architecture, "rates": self.rates, "gains": self.gains,
                "steps": {c: s.to_dict() for c, s in self.steps.items()},
                "mismatch": None if self.mismatch is None else self.mismatch.to_dict(), "error": self.error,
                "numba": None if self.numba is None else self.numba.to_dict()}  # fmt: skip


def _fmt_time(v) -> str:
    return "-" if v is None else f"{v:.3g} s"


def judge_step(channel: str, flight: Flight, requirement, hold: float) -> StepCheck:
    """Cut the standard step of ``channel`` out of ``flight`` and judge it against ``requirement``."""
    cuts = history_step_responses(flight.history, hold=hold)[channel]
    response = cuts[0] if cuts else None
    crashed = f"crashed at t = {flight.crash_time:.3g} s: {flight.crash}" if flight.crash else ""
    if response is None:
        return StepCheck(channel, False, crashed or "no step response could be cut out", requirement, None, flight)
    m = response.metrics
    size = f"{response.size:+.3g} {_UNIT[channel]}" if channel != "yaw" else f"{math.degrees(response.size):+.3g} deg"
    shape = (f"step {size}: rise {_fmt_time(m['rise_time'])}, overshoot {m['overshoot_percent']:.3g} % (at most "
             f"{requirement.overshoot:g} %), settling {_fmt_time(m['settling_time'])} (at most "
             f"{requirement.settling:g} s), steady-state error {100 * m['steady_state_error']:.3g} % of the step, "
             f"IAE {m['iae']:.3g} s")  # fmt: skip
    if crashed:
        return StepCheck(channel, False, f"{crashed}; before that: {shape}", requirement, response, flight)
    problems = []
    if m["overshoot_percent"] > requirement.overshoot:
        problems.append(f"overshoot {m['overshoot_percent']:.3g} % > {requirement.overshoot:g} %")
    if m["settling_time"] is None:
        problems.append(f"not settled to 2 % within {hold:g} s")
    elif m["settling_time"] > requirement.settling:
        problems.append(f"settling {m['settling_time']:.3g} s > {requirement.settling:g} s")
    if not response.complete:
        problems.append("the response is not complete")
    reason = ("; ".join(problems) + f" ({shape})") if problems else shape
    return StepCheck(channel, not problems, reason, requirement, response, flight)


def _steady_error(flight: Flight, channel: str) -> float:
    col = {"x": 0, "y": 1, "z": 2, "yaw": 8}[channel]
    ref_col = {"x": 0, "y": 1, "z": 2, "yaw": 3}[channel]
    t = flight.t
    tail = t >= t[-1] - max(0.1 * (t[-1] - t[0]), 0.2)
    err = flight.references[tail, ref_col] - flight.states[tail, col]
    if channel == "yaw":
        err = (err + math.pi) % (2 * math.pi) - math.pi
    return float(np.mean(err))


def judge_mismatch(flight: Flight, mass_true: float, mass_believed: float) -> MismatchCheck:
    """Judge the mismatch hover (see the module docstring)."""
    errors = {c: _steady_error(flight, c) for c in CHANNELS}
    sag = float(np.max(flight.references[:, 2] - flight.states[:, 2]))
    if flight.crash:
        reason = f"crashed at t = {flight.crash_time:.3g} s: {flight.crash}"
        return MismatchCheck(False, reason, mass_true, mass_believed, errors, sag, flight)
    band = {c: MISMATCH_BAND * EXCITATION_AMPLITUDE[c] for c in CHANNELS}
    bad = [c for c in CHANNELS if abs(errors[c]) > band[c]]
    z = flight.references[:, 2] - flight.states[:, 2]
    outside = np.flatnonzero(np.abs(z) > band["z"])
    back = None if len(outside) and outside[-1] == len(z) - 1 else (float(flight.t[outside[-1] + 1]) if len(outside)
                                                                     else 0.0)  # fmt: skip
    finals = ", ".join(f"{c} {1000 * errors[c]:.3g} mm" if c != "yaw" else f"yaw {math.degrees(errors[c]):.3g} deg"
                       for c in CHANNELS)  # fmt: skip
    summary = (f"sagged {100 * sag:.3g} cm, back within {100 * band['z']:.3g} cm " +
               (f"after {back:.3g} s" if back is not None else "never") + f"; final errors {finals}")  # fmt: skip
    if bad:
        reason = (f"steady-state error beyond {100 * MISMATCH_BAND:g} % of the standard step in {', '.join(bad)} "
                  f"after {flight.t[-1]:.3g} s (an integral action removes it, sec. 3.1.3): {summary}")  # fmt: skip
        return MismatchCheck(False, reason, mass_true, mass_believed, errors, sag, flight)
    return MismatchCheck(True, summary, mass_true, mass_believed, errors, sag, flight)
