"""Packing the ``estimation:`` section for the closed-loop kernel, and estimation errors.

The section itself (data and checks) is :mod:`nrotor_core.config.estimation`, whose
names are re-exported here. This module packs it into the kernel's ``est`` array, builds
the estimators' initial memory ``emem`` and adapts it to live changes; the models and
filters run inside the kernel (:mod:`nrotor_core.kernels.estimation`, which documents them).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .config.controller import decimation
from .config.estimation import (  # noqa: F401 - the section's names, re-exported
    ATTITUDE_ESTIMATORS,
    ATTITUDE_SOURCES,
    LATENCY_RANGE,
    LIMITS,
    MAX_LATENCY,
    MAX_SEED,
    POSITION_ESTIMATORS,
    EstimationConfig,
    estimation_from_dict,
)  # fmt: skip
from .kernels import estimation as ke
from .kernels import plant as kp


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
    return _converged_covariance(int(est[ke.E_N_ACC]), int(est[ke.E_N_MOCAP]), float(est[ke.E_H_ACC]),
                                 float(est[ke.E_Q]), float(est[ke.E_R]))  # fmt: skip


@functools.lru_cache(maxsize=256)
def _converged_covariance(n_a: int, n_m: int, h: float, q: float, r: float) -> tuple[float, float, float]:
    """:func:`converged_covariance` of its inputs (a few ms of Python each; a sweep or a batch
    sets up many flights with the same filter)."""
    period = n_a * n_m // math.gcd(n_a, n_m)
    steps = max(1, round(3.0 / (h / n_a) / period)) * period
    q2, r2 = q**2, r**2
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
    emem[ke.M_ACC : ke.M_ACC + 3] = (
        np.array(ke.specific_force(x, motor, body, rotors)) + est[ke.E_ACC_BIAS : ke.E_ACC_BIAS + 3]
    )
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
        return dict.fromkeys(GROUPS, 0.0)
    return {g: float(np.sqrt(np.mean(np.sum(err[:, s] ** 2, axis=1)))) for g, s in GROUPS.items()}
