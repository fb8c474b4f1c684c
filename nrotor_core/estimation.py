"""Sensors and state estimators: the preset's ``estimation:`` section (issue 7, sec. 4.3.2).

The models and filters run inside the closed-loop kernel
(:mod:`nrotor_core.kernels.estimation`, which documents them); this module
validates the section, packs it into the kernel's ``est`` array, builds the
estimators' initial memory ``emem`` and adapts it to live changes.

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

import numpy as np

from .control.config import decimation
from .errors import PresetError
from .kernels import estimation as ke
from .kernels import plant as kp
from .validation import Limit, check_number, check_vector, reject_unknown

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
    "position.process_noise": Limit(0.0, 1000.0, "m/s^2", low_open=True),
    "position.measurement_noise": Limit(0.0, 10.0, "m", low_open=True),
}
#: mocap latency: whole samples
LATENCY_RANGE = (0, ke.MAX_LATENCY)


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


# ------------------------------------------------------------------ packing
def estimation_arrays(cfg: EstimationConfig, dt: float, gravity: float) -> np.ndarray:
    """The kernel's ``est`` array; ``gravity`` is what the estimator removes (the controller model's)."""
    est = np.zeros(ke.N_EST)
    est[ke.E_ON] = 0.0 if cfg.ideal else 1.0
    est[ke.E_ATT_MODE] = ke.ATT_COMPLEMENTARY if cfg.attitude.estimator == "complementary" else ke.ATT_IDEAL
    est[ke.E_ATT_SOURCE] = ke.SRC_MOCAP if cfg.attitude.source == "mocap" else ke.SRC_ACCELEROMETER
    est[ke.E_ATT_GAIN] = 2.0 * math.pi * cfg.attitude.crossover_hz
    est[ke.E_POS_MODE] = ke.POS_KALMAN if cfg.position.estimator == "kalman" else ke.POS_IDEAL
    est[ke.E_USE_ACC] = 1.0 if cfg.position.use_accelerometer else 0.0
    est[ke.E_Q] = cfg.position.process_noise
    est[ke.E_R] = cfg.position.measurement_noise
    est[ke.E_SEED] = float(cfg.seed)
    n_g = decimation(cfg.gyro.rate_hz, dt)
    est[ke.E_N_GYRO] = n_g
    est[ke.E_H_GYRO] = n_g * dt
    est[ke.E_GYRO_NOISE] = cfg.gyro.noise
    est[ke.E_GYRO_BIAS : ke.E_GYRO_BIAS + 3] = cfg.gyro.bias
    est[ke.E_GYRO_WALK] = cfg.gyro.bias_walk * math.sqrt(n_g * dt)
    n_a = decimation(cfg.accelerometer.rate_hz, dt)
    est[ke.E_N_ACC] = n_a
    est[ke.E_H_ACC] = n_a * dt
    est[ke.E_ACC_NOISE] = cfg.accelerometer.noise
    est[ke.E_ACC_BIAS : ke.E_ACC_BIAS + 3] = cfg.accelerometer.bias
    est[ke.E_N_MOCAP] = decimation(cfg.mocap.rate_hz, dt)
    est[ke.E_POS_NOISE] = cfg.mocap.position_noise
    est[ke.E_ATT_NOISE] = cfg.mocap.attitude_noise
    est[ke.E_LATENCY] = cfg.mocap.latency
    est[ke.E_DROPOUT] = cfg.mocap.dropout
    est[ke.E_G] = gravity
    return est


def noise_free(est: np.ndarray) -> np.ndarray:
    """``est`` without noise, biases and dropouts (rates, latency and filters kept): for linearising."""
    out = est.copy()
    for i in (ke.E_GYRO_NOISE, ke.E_GYRO_WALK, ke.E_ACC_NOISE, ke.E_POS_NOISE, ke.E_ATT_NOISE, ke.E_DROPOUT):
        out[i] = 0.0
    out[ke.E_GYRO_BIAS : ke.E_GYRO_BIAS + 3] = 0.0
    out[ke.E_ACC_BIAS : ke.E_ACC_BIAS + 3] = 0.0
    return out


def converged_covariance(est: np.ndarray) -> tuple[float, float, float]:
    """``(P_pp, P_pv, P_vv)`` of one Kalman axis just before a step ``k = 0 mod lcm(n_acc, n_mocap)``,
    iterated over about 3 s of the filter's periodic predict/correct sequence (its steady state)."""
    n_a, n_m = int(est[ke.E_N_ACC]), int(est[ke.E_N_MOCAP])
    period = n_a * n_m // math.gcd(n_a, n_m)
    h = est[ke.E_H_ACC]
    steps = max(1, round(3.0 / (h / n_a) / period)) * period
    q2, r2 = est[ke.E_Q] ** 2, est[ke.E_R] ** 2
    ppp, ppv, pvv = r2, 0.0, q2 * h
    for k in range(0, steps, math.gcd(n_a, n_m)):
        if k % n_a == 0:
            ppp, ppv, pvv = (ppp + 2 * h * ppv + h * h * pvv + 0.25 * q2 * h**4, ppv + h * pvv + 0.5 * q2 * h**3,
                             pvv + q2 * h * h)  # fmt: skip
        if k % n_m == 0:
            s = ppp + r2
            k0, k1 = ppp / s, ppv / s
            ppp, ppv, pvv = (1 - k0) * ppp, (1 - k0) * ppv, pvv - k1 * ppv
    return ppp, ppv, pvv


def initial_estimator_memory(est: np.ndarray, x: np.ndarray, motor: np.ndarray, body, rotors) -> np.ndarray:
    """``emem`` converged at the true internal state ``x``: noise-free readings, estimates equal
    to the truth, the delay line full of the current pose, the Kalman covariance at its steady state."""
    emem = np.zeros(ke.N_EMEM)
    state = np.empty(12)
    kp.state_from_internal(x, state)
    emem[ke.M_GYRO : ke.M_GYRO + 3] = x[10:13] + est[ke.E_GYRO_BIAS : ke.E_GYRO_BIAS + 3]
    emem[ke.M_ACC : ke.M_ACC + 3] = np.array(ke.specific_force(x, motor, body, rotors)) + est[ke.E_ACC_BIAS : ke.E_ACC_BIAS + 3]
    emem[ke.M_ATT : ke.M_ATT + 3] = state[6:9]
    pose = np.concatenate([state[0:3], state[6:9]])
    emem[ke.M_MOCAP : ke.M_MOCAP + 6] = pose
    emem[ke.M_RING :] = np.tile(pose, ke.MAX_LATENCY)
    emem[ke.M_KF : ke.M_KF + 6] = np.column_stack([state[0:3], state[3:6]]).ravel()
    emem[ke.M_P : ke.M_P + 9] = np.tile(converged_covariance(est), 3)
    emem[ke.M_EST : ke.M_EST + 12] = state
    return emem


def carry_estimator_memory(emem, old: EstimationConfig, new: EstimationConfig, fresh: np.ndarray) -> None:
    """Adapt ``emem`` in place to a live change of the ``estimation`` section.

    ``fresh`` is :func:`initial_estimator_memory` at the current true state. Switching on from
    all-ideal restarts everything from ``fresh`` (the estimators start converged on the truth);
    an estimator whose type changed restarts from the truth; a new latency refills the delay
    line with the last delivered sample. Anything else (noise, gains, rates) keeps the running
    estimates, readings and covariance: the change shows as the estimator reacts to it.
    """
    if new.ideal:
        return
    if old.ideal:
        emem[:] = fresh
        return
    if new.attitude.estimator != old.attitude.estimator:
        emem[ke.M_ATT : ke.M_ATT + 3] = fresh[ke.M_ATT : ke.M_ATT + 3]
    if new.position.estimator != old.position.estimator:
        emem[ke.M_KF : ke.M_P + 9] = fresh[ke.M_KF : ke.M_P + 9]
    if new.mocap.latency != old.mocap.latency:
        emem[ke.M_RING :] = np.tile(emem[ke.M_MOCAP : ke.M_MOCAP + 6], ke.MAX_LATENCY)


# ------------------------------------------------------------------ metrics
GROUPS = {"position": slice(0, 3), "velocity": slice(3, 6), "attitude": slice(6, 9), "euler_rates": slice(9, 12)}


def estimation_errors(states: np.ndarray, estimates: np.ndarray) -> np.ndarray:
    """``estimates - states`` (K, 12), the Euler-angle errors wrapped into [-pi, pi)."""
    err = np.asarray(estimates, float) - np.asarray(states, float)
    err[:, 6:9] = (err[:, 6:9] + np.pi) % (2.0 * np.pi) - np.pi
    return err


def rms_errors(states: np.ndarray, estimates: np.ndarray) -> dict:
    """RMS of the Euclidean norm of the estimation error per state group: ``position`` [m],
    ``velocity`` [m/s], ``attitude`` [rad, wrapped], ``euler_rates`` [rad/s]."""
    err = estimation_errors(states, estimates)
    if err.shape[0] == 0:
        return {g: 0.0 for g in GROUPS}
    return {g: float(np.sqrt(np.mean(np.sum(err[:, s] ** 2, axis=1)))) for g, s in GROUPS.items()}
