"""The preset's ``requirements:`` section: what a step response of each channel must meet.

Data and checks only. Per channel (x, y, z [m] and yaw [rad], the reference's channels)
the largest overshoot [%] and the longest 2 % settling time [s] of a step response
(the metrics of :mod:`nrotor_core.metrics`)::

    requirements:
      x:   {overshoot: 10, settling: 3.0}
      yaw: {overshoot: 5, settling: 2.0}

Every field is optional; the defaults are 10 % and 3 s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import PresetError
from ..validation import Limit, check_number, reject_unknown

CHANNELS = ("x", "y", "z", "yaw")
KEYS = ("overshoot", "settling")
LIMITS = {"overshoot": Limit(0.0, 1000.0, "%"), "settling": Limit(0.0, 3600.0, "s", low_open=True)}


@dataclass(frozen=True)
class StepRequirement:
    """One channel's requirement: overshoot at most ``overshoot`` [%], settled to 2 % within ``settling`` [s]."""

    overshoot: float = 10.0
    settling: float = 3.0

    def to_dict(self) -> dict:
        return {"overshoot": self.overshoot, "settling": self.settling}


def _default_channels() -> dict:
    return {c: StepRequirement() for c in CHANNELS}


@dataclass(frozen=True)
class Requirements:
    """The ``requirements:`` section: ``channels[c]`` for c in x, y, z, yaw."""

    channels: dict = field(default_factory=_default_channels)

    def __getitem__(self, channel: str) -> StepRequirement:
        return self.channels[channel]

    def to_dict(self) -> dict:
        return {c: self.channels[c].to_dict() for c in CHANNELS}


def requirements_from_dict(data, path: str = "requirements") -> Requirements:
    """A :class:`Requirements` from a preset's ``requirements:`` section (every field optional)."""
    if data is None:
        return Requirements()
    if not isinstance(data, dict):
        raise PresetError(f"must be a mapping of channels {', '.join(CHANNELS)}", path)
    reject_unknown(data, CHANNELS, path)
    channels = _default_channels()
    for c, values in data.items():
        cpath = f"{path}.{c}"
        if not isinstance(values, dict):
            raise PresetError("must be a mapping {overshoot: %, settling: s}", cpath)
        reject_unknown(values, KEYS, cpath)
        channels[c] = StepRequirement(**{k: check_number(v, f"{cpath}.{k}", LIMITS[k]) for k, v in values.items()})
    return Requirements(channels)
