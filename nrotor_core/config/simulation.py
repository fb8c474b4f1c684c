"""The preset's ``simulation:`` section: plant step, duration, initial state, ground and box.

Data and checks only; :mod:`nrotor_core.simulation` runs it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import PresetError
from ..validation import Limit, check_number, check_vector, reject_unknown

SIM_KEYS = ("dt", "duration", "initial_state", "start", "ground", "bounds", "touchdown_speed",
            "touchdown_tilt", "record_every")  # fmt: skip
INITIAL_KEYS = ("position", "velocity", "attitude", "yaw", "body_rates")
LIMITS = {
    "dt": Limit(1e-5, 0.05, "s"),
    "duration": Limit(0.0, 3600.0, "s", low_open=True),
    "bounds": Limit(0.1, 1e5, "m"),
    "touchdown_speed": Limit(0.0, 100.0, "m/s"),
    "touchdown_tilt": Limit(0.0, math.pi, "rad"),
}


@dataclass(frozen=True)
class SimulationConfig:
    """The ``simulation:`` section.

    Attributes
    ----------
    dt : float
        Plant step [s] (RK4, thrust commands held over a step).
    duration : float
        Length of a run [s].
    position, velocity : (3,) floats
        Initial position [m] and velocity [m/s], inertial frame.
    attitude : (3,) floats
        Initial (roll, pitch, yaw) [rad]; ``initial_state.yaw`` alone sets just yaw.
    body_rates : (3,) floats
        Initial body rates [rad/s].
    start : "hover" or "ground"
        ``ground`` puts the vehicle on z = 0 at rest, motors off.
    ground : bool
        Whether the ground plane z = 0 exists (crash and rest rules).
    bounds : float
        Half-width of the box the vehicle must stay in [m].
    touchdown_speed, touchdown_tilt : float
        Fastest [m/s] and most tilted [rad] ground contact that is not a crash.
    record_every : int
        Keep every n-th step in the result.
    """

    dt: float = 0.001
    duration: float = 10.0
    position: tuple = (0.0, 0.0, 1.0)
    velocity: tuple = (0.0, 0.0, 0.0)
    attitude: tuple = (0.0, 0.0, 0.0)
    body_rates: tuple = (0.0, 0.0, 0.0)
    start: str = "hover"
    ground: bool = True
    bounds: float = 100.0
    touchdown_speed: float = 1.0
    touchdown_tilt: float = 0.6
    record_every: int = 1

    def to_dict(self) -> dict:
        return {
            "dt": self.dt,
            "duration": self.duration,
            "initial_state": {
                "position": list(self.position),
                "velocity": list(self.velocity),
                "attitude": list(self.attitude),
                "body_rates": list(self.body_rates),
            },
            "start": self.start,
            "ground": self.ground,
            "bounds": self.bounds,
            "touchdown_speed": self.touchdown_speed,
            "touchdown_tilt": self.touchdown_tilt,
            "record_every": self.record_every,
        }


def simulation_from_dict(data, path="simulation") -> SimulationConfig:
    """A :class:`SimulationConfig` from a preset's ``simulation:`` section (every field optional)."""
    if data is None:
        return SimulationConfig()
    if not isinstance(data, dict):
        raise PresetError("must be a mapping", path)
    reject_unknown(data, SIM_KEYS, path)
    kw = {k: check_number(data[k], f"{path}.{k}", lim) for k, lim in LIMITS.items() if k in data}
    if "start" in data:
        if data["start"] not in ("hover", "ground"):
            raise PresetError(f"must be 'hover' or 'ground', got {data['start']!r}", f"{path}.start")
        kw["start"] = data["start"]
    if "ground" in data:
        if not isinstance(data["ground"], bool):
            raise PresetError(f"must be true or false, got {data['ground']!r}", f"{path}.ground")
        kw["ground"] = data["ground"]
    if "record_every" in data:
        r = data["record_every"]
        if isinstance(r, bool) or not isinstance(r, int) or not 1 <= r <= 100000:
            raise PresetError(f"must be an integer in [1, 100000], got {r!r}", f"{path}.record_every")
        kw["record_every"] = r
    init = data.get("initial_state")
    if init is not None:
        ipath = f"{path}.initial_state"
        if not isinstance(init, dict):
            raise PresetError("must be a mapping", ipath)
        reject_unknown(init, INITIAL_KEYS, ipath)
        pos = Limit(-1e4, 1e4, "m")
        if "position" in init:
            kw["position"] = check_vector(init["position"], f"{ipath}.position", 3, pos)
        if "velocity" in init:
            kw["velocity"] = check_vector(init["velocity"], f"{ipath}.velocity", 3, Limit(-100, 100, "m/s"))
        if "attitude" in init and "yaw" in init:
            raise PresetError("give attitude or yaw, not both", ipath)
        if "attitude" in init:
            kw["attitude"] = check_vector(init["attitude"], f"{ipath}.attitude", 3, Limit(-math.pi, math.pi, "rad"))
        if "yaw" in init:
            kw["attitude"] = (0.0, 0.0, check_number(init["yaw"], f"{ipath}.yaw", Limit(-math.pi, math.pi, "rad")))
        if "body_rates" in init:
            kw["body_rates"] = check_vector(init["body_rates"], f"{ipath}.body_rates", 3, Limit(-100, 100, "rad/s"))
    cfg = SimulationConfig(**kw)
    if cfg.start == "hover" and cfg.ground and cfg.position[2] < 0.0:
        raise PresetError(f"starts below the ground (z = {cfg.position[2]:g} m)", f"{path}.initial_state.position")
    return cfg
