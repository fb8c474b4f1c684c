"""The preset's ``estimation:`` section: sensors and state estimators (issue 7, sec. 4.3.2).

Data and checks only. The models and filters run inside the closed-loop kernel
(:mod:`nrotor_core.kernels.estimation`, which documents them);
:mod:`nrotor_core.estimation` packs this section into the kernel's ``est`` array and
builds the estimators' memory.

Every field is optional; the defaults are ideal estimation (the controllers
see the true state, exactly as without the section)::

    estimation:
      seed: 0                 # int in [0, 2^32 - 1]; noise = f(seed, step, channel)
      sensors:
        gyro:          {rate_hz: 1000, noise: 0.0, bias: [0, 0, 0], bias_walk: 0.0}
        accelerometer: {rate_hz: 1000, noise: 0.0, bias: [0, 0, 0]}
        mocap:         {rate_hz: 100, position_noise: 0.0, attitude_noise: 0.0, latency: 0, dropout: 0.0}
      attitude: {estimator: ideal, source: mocap, crossover_hz: 1.0}
      position: {estimator: ideal, process_noise: 0.5, measurement_noise: 0.001, use_accelerometer: true}

When an estimator is not ``ideal``, the inner loop runs on the gyro reading
(held at the gyro's rate) and the outer loop on the estimate: position and
velocity from the position estimator, attitude from the attitude estimator,
Euler rates from the gyro through ``T^-1(psi)`` (eq. 2.13). A group left
``ideal`` gives the true values of its states (for the attitude group: the
Euler angles and Euler rates; the inner loop still uses the gyro).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import PresetError
from ..validation import Limit, check_number, check_vector, reject_unknown

ESTIMATION_KEYS = ("seed", "sensors", "attitude", "position")
SENSOR_KEYS = ("gyro", "accelerometer", "mocap")
GYRO_KEYS = ("rate_hz", "noise", "bias", "bias_walk")
ACC_KEYS = ("rate_hz", "noise", "bias")
MOCAP_KEYS = ("rate_hz", "position_noise", "attitude_noise", "latency", "dropout")
ATTITUDE_KEYS = ("estimator", "source", "crossover_hz")
POSITION_KEYS = ("estimator", "process_noise", "measurement_noise", "use_accelerometer")
ATTITUDE_ESTIMATORS = ("ideal", "complementary")
ATTITUDE_SOURCES = ("accelerometer", "mocap")
POSITION_ESTIMATORS = ("ideal", "kalman")
MAX_SEED = 2**32 - 1

#: allowed range and unit of every numeric field (the dashboard's slider ranges)
LIMITS = {
    "rate_hz": Limit(1.0, 10000.0, "Hz"),
    "gyro.noise": Limit(0.0, 10.0, "rad/s"),
    "gyro.bias": Limit(-10.0, 10.0, "rad/s"),
    "gyro.bias_walk": Limit(0.0, 1.0, "rad/s/sqrt(s)"),
    "accelerometer.noise": Limit(0.0, 100.0, "m/s^2"),
    "accelerometer.bias": Limit(-100.0, 100.0, "m/s^2"),
    "mocap.position_noise": Limit(0.0, 1.0, "m"),
    "mocap.attitude_noise": Limit(0.0, 1.0, "rad"),
    "mocap.dropout": Limit(0.0, 1.0, ""),  # 1 itself excluded (checked separately)
    "attitude.crossover_hz": Limit(0.0, 100.0, "Hz", low_open=True),
    # the Kalman filter's covariances are these squared (times dt^3 for Q): smaller ones underflow to 0/0
    "position.process_noise": Limit(1.0e-6, 1000.0, "m/s^2"),
    "position.measurement_noise": Limit(1.0e-6, 10.0, "m"),
}
#: longest mocap latency [whole samples]: the length of the kernel's delay line
MAX_LATENCY = 50
#: mocap latency: whole samples
LATENCY_RANGE = (0, MAX_LATENCY)


@dataclass(frozen=True)
class GyroConfig:
    """Gyroscope: body rates at ``rate_hz`` with white noise (std per sample [rad/s]), a
    constant ``bias`` [rad/s] and a bias random walk of density ``bias_walk`` [rad/s/sqrt(s)]."""

    rate_hz: float = 1000.0
    noise: float = 0.0
    bias: tuple = (0.0, 0.0, 0.0)
    bias_walk: float = 0.0

    def to_dict(self) -> dict:
        return {"rate_hz": self.rate_hz, "noise": self.noise, "bias": list(self.bias), "bias_walk": self.bias_walk}


@dataclass(frozen=True)
class AccelerometerConfig:
    """Accelerometer: specific force ``R^T (p_ddot + g e3)`` in the body frame at ``rate_hz``,
    white noise (std per sample [m/s^2]) and a constant ``bias`` [m/s^2]."""

    rate_hz: float = 1000.0
    noise: float = 0.0
    bias: tuple = (0.0, 0.0, 0.0)

    def to_dict(self) -> dict:
        return {"rate_hz": self.rate_hz, "noise": self.noise, "bias": list(self.bias)}


@dataclass(frozen=True)
class MocapConfig:
    """Motion capture: position (std ``position_noise`` [m]) and Euler angles (std
    ``attitude_noise`` [rad] each) at ``rate_hz``, delivered ``latency`` samples late,
    each delivered sample dropped with probability ``dropout`` in [0, 1)."""

    rate_hz: float = 100.0
    position_noise: float = 0.0
    attitude_noise: float = 0.0
    latency: int = 0
    dropout: float = 0.0

    def to_dict(self) -> dict:
        return {"rate_hz": self.rate_hz, "position_noise": self.position_noise,
                "attitude_noise": self.attitude_noise, "latency": self.latency, "dropout": self.dropout}  # fmt: skip


@dataclass(frozen=True)
class AttitudeEstimatorConfig:
    """``estimator``: ``ideal`` or ``complementary``; ``source``: what corrects the integrated gyro
    for roll and pitch (``accelerometer`` or ``mocap``; yaw always from mocap);
    ``crossover_hz``: the filter's crossover frequency ``f_c`` (gain ``k = 2 pi f_c``)."""

    estimator: str = "ideal"
    source: str = "mocap"
    crossover_hz: float = 1.0

    def to_dict(self) -> dict:
        return {"estimator": self.estimator, "source": self.source, "crossover_hz": self.crossover_hz}


@dataclass(frozen=True)
class PositionEstimatorConfig:
    """``estimator``: ``ideal`` or ``kalman``; ``process_noise`` [m/s^2]: the std per prediction
    of the acceleration input (the accelerometer's noise, or the white acceleration of the
    constant-velocity model without ``use_accelerometer``); ``measurement_noise`` [m]: the
    motion-capture position std the filter assumes."""

    estimator: str = "ideal"
    process_noise: float = 0.5
    measurement_noise: float = 0.001
    use_accelerometer: bool = True

    def to_dict(self) -> dict:
        return {"estimator": self.estimator, "process_noise": self.process_noise,
                "measurement_noise": self.measurement_noise, "use_accelerometer": self.use_accelerometer}  # fmt: skip


@dataclass(frozen=True)
class EstimationConfig:
    """The ``estimation:`` section (module docstring); the defaults are ideal estimation."""

    seed: int = 0
    gyro: GyroConfig = field(default_factory=GyroConfig)
    accelerometer: AccelerometerConfig = field(default_factory=AccelerometerConfig)
    mocap: MocapConfig = field(default_factory=MocapConfig)
    attitude: AttitudeEstimatorConfig = field(default_factory=AttitudeEstimatorConfig)
    position: PositionEstimatorConfig = field(default_factory=PositionEstimatorConfig)

    @property
    def ideal(self) -> bool:
        """Both estimators ideal: the controllers see the true state."""
        return self.attitude.estimator == "ideal" and self.position.estimator == "ideal"

    def to_dict(self) -> dict:
        return {
            "seed": self.seed,
            "sensors": {"gyro": self.gyro.to_dict(), "accelerometer": self.accelerometer.to_dict(),
                        "mocap": self.mocap.to_dict()},
            "attitude": self.attitude.to_dict(),
            "position": self.position.to_dict(),
        }  # fmt: skip


# ------------------------------------------------------------------ parsing
def _mapping(data, path, allowed):
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise PresetError("must be a mapping", path)
    reject_unknown(data, allowed, path)
    return data


def _integer(value, path, lo, hi):
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise PresetError(f"must be an integer in [{lo}, {hi}], got {value!r}", path)
    return value


def _choice(value, path, allowed):
    if value not in allowed:
        raise PresetError(f"must be one of {', '.join(repr(a) for a in allowed)}, got {value!r}", path)
    return value


def _numbers(data, path, group, names):
    return {k: check_number(data[k], f"{path}.{k}", LIMITS[f"{group}.{k}"]) for k in names if k in data}


def estimation_from_dict(data, path="estimation") -> EstimationConfig:
    """An :class:`EstimationConfig` from a preset's ``estimation:`` section (every field optional)."""
    data = _mapping(data, path, ESTIMATION_KEYS)
    kw = {}
    if "seed" in data:
        kw["seed"] = _integer(data["seed"], f"{path}.seed", 0, MAX_SEED)
    sensors = _mapping(data.get("sensors"), f"{path}.sensors", SENSOR_KEYS)
    spath = f"{path}.sensors"
    gyro_d = _mapping(sensors.get("gyro"), f"{spath}.gyro", GYRO_KEYS)
    g = _numbers(gyro_d, f"{spath}.gyro", "gyro", ("noise", "bias_walk"))
    if "rate_hz" in gyro_d:
        g["rate_hz"] = check_number(gyro_d["rate_hz"], f"{spath}.gyro.rate_hz", LIMITS["rate_hz"])
    if "bias" in gyro_d:
        g["bias"] = check_vector(gyro_d["bias"], f"{spath}.gyro.bias", 3, LIMITS["gyro.bias"])
    kw["gyro"] = GyroConfig(**g)
    acc_d = _mapping(sensors.get("accelerometer"), f"{spath}.accelerometer", ACC_KEYS)
    a = _numbers(acc_d, f"{spath}.accelerometer", "accelerometer", ("noise",))
    if "rate_hz" in acc_d:
        a["rate_hz"] = check_number(acc_d["rate_hz"], f"{spath}.accelerometer.rate_hz", LIMITS["rate_hz"])
    if "bias" in acc_d:
        a["bias"] = check_vector(acc_d["bias"], f"{spath}.accelerometer.bias", 3, LIMITS["accelerometer.bias"])
    kw["accelerometer"] = AccelerometerConfig(**a)
    mo_d = _mapping(sensors.get("mocap"), f"{spath}.mocap", MOCAP_KEYS)
    m = _numbers(mo_d, f"{spath}.mocap", "mocap", ("position_noise", "attitude_noise", "dropout"))
    if m.get("dropout", 0.0) >= 1.0:
        raise PresetError(f"must be in [0, 1) (a probability below 1), got {m['dropout']:g}", f"{spath}.mocap.dropout")
    if "rate_hz" in mo_d:
        m["rate_hz"] = check_number(mo_d["rate_hz"], f"{spath}.mocap.rate_hz", LIMITS["rate_hz"])
    if "latency" in mo_d:
        m["latency"] = _integer(mo_d["latency"], f"{spath}.mocap.latency", *LATENCY_RANGE)
    kw["mocap"] = MocapConfig(**m)
    att_d = _mapping(data.get("attitude"), f"{path}.attitude", ATTITUDE_KEYS)
    at = _numbers(att_d, f"{path}.attitude", "attitude", ("crossover_hz",))
    if "estimator" in att_d:
        at["estimator"] = _choice(att_d["estimator"], f"{path}.attitude.estimator", ATTITUDE_ESTIMATORS)
    if "source" in att_d:
        at["source"] = _choice(att_d["source"], f"{path}.attitude.source", ATTITUDE_SOURCES)
    kw["attitude"] = AttitudeEstimatorConfig(**at)
    gain_limit = kw["gyro"].rate_hz / (2.0 * math.pi)
    if kw["attitude"].crossover_hz >= gain_limit:
        raise PresetError(
            f"must be below gyro.rate_hz / (2 pi) = {gain_limit:.4g} Hz (the filter's gain times the gyro "
            f"period must stay below 1), got {kw['attitude'].crossover_hz:g} Hz",
            f"{path}.attitude.crossover_hz",
        )
    pos_d = _mapping(data.get("position"), f"{path}.position", POSITION_KEYS)
    po = _numbers(pos_d, f"{path}.position", "position", ("process_noise", "measurement_noise"))
    if "estimator" in pos_d:
        po["estimator"] = _choice(pos_d["estimator"], f"{path}.position.estimator", POSITION_ESTIMATORS)
    if "use_accelerometer" in pos_d:
        u = pos_d["use_accelerometer"]
        if not isinstance(u, bool):
            raise PresetError(f"must be true or false, got {u!r}", f"{path}.position.use_accelerometer")
        po["use_accelerometer"] = u
    kw["position"] = PositionEstimatorConfig(**po)
    return EstimationConfig(**kw)
