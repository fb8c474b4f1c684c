"""LQR design per decoupled channel with python-control (sec. 4.3.3).

Channel models are slices of the outer model of eq. 4.10 (which gives the
decoupled blocks of eq. 4.12) and, per body axis, eq. 4.11:

=========  =======================  ===================  ==========================
channel    states                   input                from
=========  =======================  ===================  ==========================
x          p_x, v_x, pitch           omega_y,ref          eq. 4.10 / 4.12
y          p_y, v_y, roll            omega_x,ref          eq. 4.10 / 4.12
z          p_z, v_z                  Delta f_total        eq. 4.10 / 4.12
yaw        yaw                       omega_z,ref          eq. 4.10 / 4.12
rate axis  omega_i                   tau_i                eq. 4.11, (J^-1)_ii
=========  =======================  ===================  ==========================

In the full-wrench mode of tilted rotors (:data:`nrotor_core.kernels.control.MODE_WRENCH`)
x and y ask for the force itself, so each is the double integrator ``p'' = a`` (eq. 2.5 with
the sideways acceleration ``a = F / m`` as input, states ``[p, v]``) designed with the
channel's own weights: ``Q`` without its angle entry (``[p, v]``, plus the integral's), ``R``
on ``a`` in (m/s^2)^2; the row holds the gains times ``m`` (the kernel asks for newtons).
Roll and pitch hold an attitude like yaw does (``psi_dot = omega_ref``, eq. 4.10): the
row's angle gain ``k_att`` is the yaw design's proportional gain.

Continuous loops use ``control.lqr``; a loop running at a discrete rate uses
``control.dlqr`` on the zero-order-hold discretisation at that rate. Integral
action augments a channel with the integral of its first state's error; in
discrete time the integrator is the one the controller runs,
``z[k+1] = z[k] + h e[k]``.

**Shared channel designs.** A channel's gain row depends only on its own ``(A, B)``, weights
and step, so :func:`channel_gain` keeps each row it designs (:data:`CHANNEL_GAINS`, keyed by
those numbers bit for bit): flights that differ in the mass alone share every channel's row
but z's (x, y and yaw do not depend on the mass, the rate axes only on the inertia), and a
weight change in one channel designs that channel alone.
"""

from __future__ import annotations

import control
import numpy as np
from threadpoolctl import ThreadpoolController

from ..config.controller import LQR_CHANNELS, LQR_RATE_AXES, LQRConfig
from ..design_cache import DesignCache, freeze
from ..kernels import control as kc
from ..linearisation import inner_model, outer_model

#: the BLAS libraries NumPy and SciPy loaded: the designs are small (at most 4 x 4), and
#: OpenBLAS's threads cost more to wake (and then spin on a core the Numba kernels need) than
#: they save, measured 160 ms against 7 ms for one design on a 2-core machine
_BLAS = ThreadpoolController()

# (states of the 9-state outer model, input column) per channel
_OUTER_SLICES = {"x": ([0, 3, 7], 2), "y": ([1, 4, 6], 1), "z": ([2, 5], 0), "yaw": ([8], 3)}
_ROWS = {"x": kc.L_X, "y": kc.L_Y, "z": kc.L_Z, "yaw": kc.L_YAW}

#: the channel gain rows designed in this process (:func:`channel_gain`, module notes)
CHANNEL_GAINS = DesignCache(maxsize=4096)


def channel_models(vehicle_c) -> dict:
    """Continuous ``(A, B)`` of each decoupled channel, keyed ``x, y, z, yaw, roll_rate, pitch_rate, yaw_rate``."""
    om = outer_model(vehicle_c)
    out = {}
    for name, (idx, col) in _OUTER_SLICES.items():
        out[name] = (om.A[np.ix_(idx, idx)], om.B[np.ix_(idx, [col])])
    Binner = inner_model(vehicle_c).B
    for i, axis in enumerate(LQR_RATE_AXES):
        out[f"{axis}_rate"] = (np.zeros((1, 1)), np.array([[Binner[i, i]]]))
    return out


def _augment(A, B, h):
    """Append ``int(first state)``; continuous when ``h`` is None, else discrete with step ``h``."""
    n = A.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[n, 0] = 1.0 if h is None else h
    if h is not None:
        Aa[n, n] = 1.0
    return Aa, np.vstack([B, np.zeros((1, B.shape[1]))])


def discretise(A, B, h):
    """Zero-order-hold discretisation ``(Ad, Bd)`` at step ``h`` (python-control ``c2d``)."""
    sysd = control.c2d(control.ss(A, B, np.eye(A.shape[0]), np.zeros((A.shape[0], B.shape[1]))), h, "zoh")
    return sysd.A, sysd.B


def channel_gain(A, B, Q, R, h=None, integral=False) -> np.ndarray:
    """LQR gain row ``K`` for one channel (``u = -K x``), continuous or at step ``h``.

    A row designed before from the same numbers is shared (:data:`CHANNEL_GAINS`); the
    returned array is a fresh copy.
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    Q, R = tuple(float(q) for q in Q), float(R)
    key = (freeze(A), freeze(B), freeze(Q), freeze(R), freeze(None if h is None else float(h)), bool(integral))
    return CHANNEL_GAINS.get(key, lambda: _channel_gain(A, B, Q, R, h, integral)).copy()


def _channel_gain(A, B, Q, R, h, integral) -> np.ndarray:
    if h is not None:
        A, B = discretise(A, B, h)
    if integral:
        A, B = _augment(A, B, h)
    Qm, Rm = np.diag(np.asarray(Q, dtype=float)), np.array([[float(R)]])
    K, _, _ = control.dlqr(A, B, Qm, Rm) if h is not None else control.lqr(A, B, Qm, Rm)
    return np.asarray(K).ravel()


def design_gains(config: LQRConfig, vehicle_c, h_outer=None, h_inner=None, *, wrench: bool = False) -> np.ndarray:
    """(7, 4) gain table of the kernel, ``h_*`` None for continuous loops.

    Rows x, y: ``[k_p, k_v, k_angle, k_int]``; z: ``[k_p, k_v, 0, k_int]``;
    yaw: ``[k_yaw, 0, 0, k_int]``; rate axes: ``[k_omega, k_int, 0, 0]``. The design runs
    with one BLAS thread (:data:`_BLAS`), whatever the process's setting. ``wrench``: the
    full-wrench mode's x and y rows (module notes).
    """
    with _BLAS.limit(limits=1, user_api="blas"):
        table = _design_gains(config, vehicle_c, h_outer, h_inner)
        if wrench:
            _wrench_rows(config, vehicle_c, h_outer, table)
    return table


def _wrench_rows(config: LQRConfig, vehicle_c, h_outer, table) -> None:
    """The x and y rows of the full-wrench mode (module notes), in place."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    m = vehicle_c.mass
    for name, row in (("x", kc.L_X), ("y", kc.L_Y)):
        w = config.weights(name)
        Q = [w.Q[0], w.Q[1]] + ([w.Q[3]] if w.integral else [])
        K = channel_gain(A, B, Q, w.R, h_outer, w.integral)
        table[row] = [m * K[0], m * K[1], table[kc.L_YAW, 0], m * K[2] if w.integral else 0.0]


def _design_gains(config: LQRConfig, vehicle_c, h_outer, h_inner) -> np.ndarray:
    models = channel_models(vehicle_c)
    table = np.zeros((7, 4))
    for name, n in LQR_CHANNELS.items():
        w = config.weights(name)
        K = channel_gain(*models[name], w.Q, w.R, h_outer, w.integral)
        row = table[_ROWS[name]]
        row[:n] = K[:n]
        if w.integral:
            row[3] = K[n]
    for i, axis in enumerate(LQR_RATE_AXES):
        w = config.rate[axis]
        K = channel_gain(*models[f"{axis}_rate"], w.Q, w.R, h_inner, w.integral)
        table[kc.L_RROLL + i, : K.size] = K
    return table
