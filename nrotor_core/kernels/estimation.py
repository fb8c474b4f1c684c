"""Sensors and state estimators in Numba, run inside the closed loop (issue 7, sec. 4.3.2).

The course's cascaded architecture: the inner loop runs on the gyroscope (up to
1 kHz), the outer loop on motion capture (50-200 Hz) and what an estimator makes
of it. :func:`estimate` replaces the ideal :func:`~.closed_loop.measure` when an
estimator is switched on; it samples the sensors at their own rates from the
true state at the start of a step, updates the estimators and writes the
controller's measurement vector ``meas`` (15,) = ``[p, p_dot, psi, psi_dot,
omega]`` (the estimated 12-state, then the held gyro reading).

Array conventions (built by :func:`nrotor_core.estimation.estimation_arrays`):

``est`` (N_EST,)
    Settings, indices ``E_*``: estimator choices, filter gains and noise,
    sensor decimations (plant steps per sample), noise std per sample,
    biases, latency and dropout probability, the seed.
``emem`` (N_EMEM,)
    The estimators' memory, owned by the caller like the controller's
    ``mem``: held sensor readings, the gyro bias random walk, the attitude
    estimate, the last delivered motion-capture sample, the Kalman state and
    covariance, the current estimate and the motion-capture delay line.

Noise is a pure function of ``(seed, k, channel)`` (:func:`gauss`: a
splitmix64 hash turned Gaussian by Box-Muller), so a run is reproducible and
independent of how it is chunked, and a step draws without allocating.

Sensor models (true state at the start of step ``k``, sampled when ``k % n == 0``):

* gyroscope: ``omega + b + b_walk + n``, ``b_walk`` a random walk of
  ``bias_walk * sqrt(h)`` per sample;
* accelerometer: the specific force in the body frame, ``R^T (p_ddot + g
  e3) = (f_thrust + f_drag) / m`` (eq. 2.4, 2.5), from the thrust the motors
  produce at that instant, plus bias and noise. (Resting on the ground it
  reads the thrust only: the ground's reaction is not modelled.)
* motion capture: position and intrinsic Euler angles plus noise; a sample
  is delivered ``latency`` samples after it was taken (a delay line), and a
  delivered sample is dropped with probability ``dropout`` (the estimators
  keep the last one).

Estimators:

* complementary filter (attitude), at the gyro rate: predict ``psi^- = psi
  + h T^-1(psi) omega_gyro`` (eq. 2.13), correct ``psi = psi^- + h k
  (psi_meas - psi^-)`` with ``k = 2 pi f_c``; roll and pitch are corrected
  towards the accelerometer's gravity direction (``atan2(f_y, f_z)``,
  ``atan2(-f_x, |f_yz|)``) or the motion-capture attitude (the latest
  delivered sample, held), yaw towards the motion-capture yaw. First order
  with crossover ``f_c``: a constant gyro bias ``b`` leaves the steady-state
  error ``b / k`` (``(1 - h k) b / k`` in discrete time). Without body drag
  the accelerometer senses only thrust along body z, so its tilt reads
  level during manoeuvres: a real limitation that the ``source`` choice shows.
* Kalman filter (position), one ``[p, v]`` filter per inertial axis:
  prediction at the accelerometer rate with the accelerometer rotated to the
  inertial frame by the attitude estimate, gravity removed (or a
  constant-velocity model), ``Q = sigma_a^2 G G^T`` with ``G = [h^2/2, h]``;
  correction with the delivered motion-capture position, ``R = sigma_m^2``.
  Latency is not compensated.
"""

import math

import numpy as np
from numba import njit

from ..config.estimation import MAX_LATENCY
from .plant import B_DRAG_X, B_DRAG_Y, B_DRAG_Z, B_MASS, COS_PITCH_FLOOR, INLINE, R_EFF, state_from_internal

# ---- est indices
E_ON = 0  # 1.0: some estimator is not ideal (else the kernel uses the ideal measure())
E_ATT_MODE = 1  # ATT_IDEAL | ATT_COMPLEMENTARY
E_ATT_SOURCE = 2  # SRC_ACCELEROMETER | SRC_MOCAP
E_ATT_GAIN = 3  # k = 2 pi crossover_hz [1/s]
E_POS_MODE = 4  # POS_IDEAL | POS_KALMAN
E_USE_ACC = 5  # 1.0: accelerometer as the prediction input, 0.0: constant velocity
E_Q = 6  # process noise std [m/s^2]
E_R = 7  # measurement noise std [m]
E_SEED = 8
E_N_GYRO, E_H_GYRO, E_GYRO_NOISE, E_GYRO_BIAS, E_GYRO_WALK = 9, 10, 11, 12, 15  # bias (3); walk per sample
E_N_ACC, E_H_ACC, E_ACC_NOISE, E_ACC_BIAS = 16, 17, 18, 19  # bias (3)
E_N_MOCAP, E_POS_NOISE, E_ATT_NOISE, E_LATENCY, E_DROPOUT = 22, 23, 24, 25, 26
E_G = 27  # gravity the estimator removes (the controller model's) [m/s^2]
N_EST = 28
ATT_IDEAL, ATT_COMPLEMENTARY = 0, 1
SRC_ACCELEROMETER, SRC_MOCAP = 0, 1
POS_IDEAL, POS_KALMAN = 0, 1

# ---- emem layout
M_GYRO = 0  # held gyro reading [rad/s] (3)
M_WALK = 3  # gyro bias random-walk state [rad/s] (3)
M_ACC = 6  # held accelerometer reading [m/s^2] (3)
M_ATT = 9  # attitude estimate (roll, pitch, yaw) [rad] (3)
M_MOCAP = 12  # last delivered motion-capture sample [p (3), psi (3)]
M_KF = 18  # Kalman state per axis [p, v] for x, y, z (6)
M_P = 24  # Kalman covariance per axis [P_pp, P_pv, P_vv] for x, y, z (9)
M_EST = 33  # the estimated 12-state [p, p_dot, psi, psi_dot] (12)
M_RING = 45  # delay line: MAX_LATENCY rows of 6, row 0 the newest sample taken
N_EMEM = M_RING + 6 * MAX_LATENCY

# ---- noise channels (each Gaussian uses hash channels 2c and 2c + 1)
CH_GYRO, CH_WALK, CH_ACC, CH_POS, CH_ATT, CH_DROP = 0, 3, 6, 9, 12, 15

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S11, _S27, _S30, _S31 = np.uint64(11), np.uint64(27), np.uint64(30), np.uint64(31)
_TWO_PI = 2.0 * math.pi


@njit(**INLINE)
def _splitmix(z):
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@njit(**INLINE)
def uniform(seed, k, channel):
    """A number in (0, 1), uniform, a fixed function of ``(seed, k, channel)`` (splitmix64)."""
    z = _splitmix(np.uint64(seed) * _GOLDEN + np.uint64(channel))
    z = _splitmix(z ^ (np.uint64(k) * _MIX1))
    return (float(z >> _S11) + 0.5) * (1.0 / 9007199254740992.0)


@njit(**INLINE)
def gauss(seed, k, channel):
    """A standard normal number, a fixed function of ``(seed, k, channel)`` (Box-Muller)."""
    u1 = uniform(seed, k, 2 * channel)
    u2 = uniform(seed, k, 2 * channel + 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)


@njit(**INLINE)
def gauss_pair(seed, k, channel):
    """Two independent standard normal numbers from one Box-Muller draw (channels ``channel``
    and ``channel + 1`` of :func:`gauss`'s numbering; the first equals ``gauss(seed, k, channel)``)."""
    u1 = uniform(seed, k, 2 * channel)
    u2 = uniform(seed, k, 2 * channel + 1)
    rad = math.sqrt(-2.0 * math.log(u1))
    return rad * math.cos(_TWO_PI * u2), rad * math.sin(_TWO_PI * u2)


@njit(**INLINE)
def _add_noise3(emem, at, std, seed, k, channel):
    """``emem[at:at + 3] += std * n`` with ``n`` three standard normals of channels
    ``channel``, ``channel + 1``, ``channel + 2`` (one Box-Muller pair gives two)."""
    if std > 0.0:
        n0, n1 = gauss_pair(seed, k, channel)
        n2, _ = gauss_pair(seed, k, channel + 2)
        emem[at] += std * n0
        emem[at + 1] += std * n1
        emem[at + 2] += std * n2


@njit(**INLINE)
def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(**INLINE)
def euler_rates(roll, pitch, wx, wy, wz):
    """``psi_dot = T^-1(psi) omega`` (eq. 2.13), ``|cos(pitch)|`` floored as in the plant."""
    sg, cg = math.sin(roll), math.cos(roll)
    cb = math.cos(pitch)
    if abs(cb) < COS_PITCH_FLOOR:
        cb = COS_PITCH_FLOOR if cb >= 0.0 else -COS_PITCH_FLOOR
    tb = math.sin(pitch) / cb
    return wx + sg * tb * wy + cg * tb * wz, cg * wy - sg * wz, (sg * wy + cg * wz) / cb


@njit(**INLINE)
def specific_force(x, motor, body, rotors):
    """Specific force in the body frame ``(f_thrust + f_drag) / m`` = ``R^T (p_ddot + g e3)`` (eq. 2.4, 2.5)."""
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    vx, vy, vz = x[3], x[4], x[5]
    ub = (1.0 - 2.0 * (qy * qy + qz * qz)) * vx + 2.0 * (qx * qy + qw * qz) * vy + 2.0 * (qx * qz - qw * qy) * vz
    vb = 2.0 * (qx * qy - qw * qz) * vx + (1.0 - 2.0 * (qx * qx + qz * qz)) * vy + 2.0 * (qy * qz + qw * qx) * vz
    wb = 2.0 * (qx * qz + qw * qy) * vx + 2.0 * (qy * qz - qw * qx) * vy + (1.0 - 2.0 * (qx * qx + qy * qy)) * vz
    f_total = 0.0
    for i in range(rotors.shape[0]):
        f_total += rotors[i, R_EFF] * motor[i]
    m = body[B_MASS]
    return (-body[B_DRAG_X] * ub * abs(ub) / m, -body[B_DRAG_Y] * vb * abs(vb) / m,
            (f_total - body[B_DRAG_Z] * wb * abs(wb)) / m)  # fmt: skip


@njit(**INLINE)
def _kalman_predict(emem, axis, a, h, q):
    i = M_KF + 2 * axis
    j = M_P + 3 * axis
    emem[i] += emem[i + 1] * h + 0.5 * a * h * h
    emem[i + 1] += a * h
    ppp, ppv, pvv = emem[j], emem[j + 1], emem[j + 2]
    q2 = q * q
    emem[j] = ppp + 2.0 * h * ppv + h * h * pvv + q2 * 0.25 * h * h * h * h
    emem[j + 1] = ppv + h * pvv + q2 * 0.5 * h * h * h
    emem[j + 2] = pvv + q2 * h * h


@njit(**INLINE)
def _kalman_correct(emem, axis, z, r):
    i = M_KF + 2 * axis
    j = M_P + 3 * axis
    ppp, ppv, pvv = emem[j], emem[j + 1], emem[j + 2]
    s = ppp + r * r
    k0 = ppp / s
    k1 = ppv / s
    e = z - emem[i]
    emem[i] += k0 * e
    emem[i + 1] += k1 * e
    emem[j] = (1.0 - k0) * ppp
    emem[j + 1] = (1.0 - k0) * ppv
    emem[j + 2] = pvv - k1 * ppv


@njit(**INLINE)
def estimate(k, x, motor, body, rotors, est, emem, state, meas):
    """Sensors and estimators at global step ``k``; fills ``state`` (true 12-state) and ``meas``."""
    state_from_internal(x, state)
    seed = est[E_SEED]
    # ---------------------------------------------------------------- gyroscope
    n_g = int(est[E_N_GYRO])
    gyro_new = k % n_g == 0
    if gyro_new:
        _add_noise3(emem, M_WALK, est[E_GYRO_WALK], seed, k, CH_WALK)
        for i in range(3):
            emem[M_GYRO + i] = x[10 + i] + est[E_GYRO_BIAS + i] + emem[M_WALK + i]
        _add_noise3(emem, M_GYRO, est[E_GYRO_NOISE], seed, k, CH_GYRO)
    # ------------------------------------------------------------ accelerometer
    n_a = int(est[E_N_ACC])
    acc_new = k % n_a == 0
    if acc_new:
        fx, fy, fz = specific_force(x, motor, body, rotors)
        emem[M_ACC + 0] = fx + est[E_ACC_BIAS + 0]
        emem[M_ACC + 1] = fy + est[E_ACC_BIAS + 1]
        emem[M_ACC + 2] = fz + est[E_ACC_BIAS + 2]
        _add_noise3(emem, M_ACC, est[E_ACC_NOISE], seed, k, CH_ACC)
    # ----------------------------------------------------------- motion capture
    n_m = int(est[E_N_MOCAP])
    mocap_new = False
    if k % n_m == 0:
        lat = int(est[E_LATENCY])
        pn = est[E_POS_NOISE]
        an = est[E_ATT_NOISE]
        # the sample taken now: row 0 of the delay line after shifting the older ones down
        # (with no latency it goes through row 0 and is delivered at once)
        drop = est[E_DROPOUT] > 0.0 and uniform(seed, k, 2 * CH_DROP) < est[E_DROPOUT]
        if lat > 0 and not drop:
            for c in range(6):
                emem[M_MOCAP + c] = emem[M_RING + 6 * (lat - 1) + c]
        for r in range(lat - 1, 0, -1):
            for c in range(6):
                emem[M_RING + 6 * r + c] = emem[M_RING + 6 * (r - 1) + c]
        for c in range(3):
            emem[M_RING + c] = state[c] + (pn * gauss(seed, k, CH_POS + c) if pn > 0.0 else 0.0)
            emem[M_RING + 3 + c] = _wrap(state[6 + c] + (an * gauss(seed, k, CH_ATT + c) if an > 0.0 else 0.0))
        if lat == 0 and not drop:
            for c in range(6):
                emem[M_MOCAP + c] = emem[M_RING + c]
        mocap_new = not drop
    # ----------------------------------------------------------------- attitude
    if est[E_ATT_MODE] == ATT_COMPLEMENTARY:
        if gyro_new:
            h = est[E_H_GYRO]
            gain = est[E_ATT_GAIN]
            roll, pitch, yaw = emem[M_ATT], emem[M_ATT + 1], emem[M_ATT + 2]
            dr, dp, dy = euler_rates(roll, pitch, emem[M_GYRO], emem[M_GYRO + 1], emem[M_GYRO + 2])
            if est[E_ATT_SOURCE] == SRC_ACCELEROMETER:
                fx, fy, fz = emem[M_ACC], emem[M_ACC + 1], emem[M_ACC + 2]
                roll_m = math.atan2(fy, fz)
                pitch_m = math.atan2(-fx, math.sqrt(fy * fy + fz * fz))
            else:
                roll_m, pitch_m = emem[M_MOCAP + 3], emem[M_MOCAP + 4]
            yaw_m = emem[M_MOCAP + 5]
            # predict with the gyro, then correct the prediction towards the measurement
            roll += h * dr
            pitch += h * dp
            yaw += h * dy
            emem[M_ATT] = _wrap(roll + h * gain * _wrap(roll_m - roll))
            emem[M_ATT + 1] = _wrap(pitch + h * gain * _wrap(pitch_m - pitch))
            emem[M_ATT + 2] = _wrap(yaw + h * gain * _wrap(yaw_m - yaw))
        roll, pitch = emem[M_ATT], emem[M_ATT + 1]
        meas[6], meas[7], meas[8] = roll, pitch, emem[M_ATT + 2]
        meas[9], meas[10], meas[11] = euler_rates(roll, pitch, emem[M_GYRO], emem[M_GYRO + 1], emem[M_GYRO + 2])
    else:
        for j in range(6, 12):
            meas[j] = state[j]
    # ----------------------------------------------------------------- position
    if est[E_POS_MODE] == POS_KALMAN:
        q, r = est[E_Q], est[E_R]
        if acc_new:
            h = est[E_H_ACC]
            ax = ay = az = 0.0
            if est[E_USE_ACC] != 0.0:
                # rotate the specific force to the inertial frame with the attitude estimate, eq. 2.3
                sg, cg = math.sin(meas[6]), math.cos(meas[6])
                sb, cb = math.sin(meas[7]), math.cos(meas[7])
                sa, ca = math.sin(meas[8]), math.cos(meas[8])
                fx, fy, fz = emem[M_ACC], emem[M_ACC + 1], emem[M_ACC + 2]
                ax = ca * cb * fx + (-sa * cg + ca * sb * sg) * fy + (sa * sg + ca * sb * cg) * fz
                ay = sa * cb * fx + (ca * cg + sa * sb * sg) * fy + (-ca * sg + sa * sb * cg) * fz
                az = -sb * fx + cb * sg * fy + cb * cg * fz - est[E_G]
            _kalman_predict(emem, 0, ax, h, q)
            _kalman_predict(emem, 1, ay, h, q)
            _kalman_predict(emem, 2, az, h, q)
        if mocap_new:
            for axis in range(3):
                _kalman_correct(emem, axis, emem[M_MOCAP + axis], r)
        for axis in range(3):
            meas[axis] = emem[M_KF + 2 * axis]
            meas[3 + axis] = emem[M_KF + 2 * axis + 1]
    else:
        for j in range(6):
            meas[j] = state[j]
    for i in range(3):
        meas[12 + i] = emem[M_GYRO + i]
    for j in range(12):
        emem[M_EST + j] = meas[j]
