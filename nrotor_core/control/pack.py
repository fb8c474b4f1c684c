"""Turn a controller configuration and the controller's model into the kernel's arrays.

The controller's **mode** (``cs[C_MODE]``, :mod:`nrotor_core.kernels.control`) follows from
the controller's model: the cascade of sec. 4.3 for every layout, except one whose tilted
rotors can set all six of body force and torque (``M_wrench`` of rank 6) with a useful
sideways force (at least a tenth of the weight, :func:`~nrotor_core.control.allocation.wrench_mode`),
which flies in the full-wrench mode:
the position loops ask for a force, the attitude loop holds the attitude the vehicle starts
in (``cs[C_HOLD_*]`` NaN: the one measured at the first outer update).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config.controller import CONTINUOUS, PID_GROUPS, ControllerConfig, decimation
from ..config.vehicle import Vehicle
from ..kernels import control as kc
from .allocation import allocation_arrays, side_force_authority, torque_authority, wrench_mode
from .lqr import design_gains


@dataclass(frozen=True)
class ControllerArrays:
    """Everything the closed-loop kernel needs to know about the controller."""

    cs: np.ndarray
    pid: np.ndarray
    lqr: np.ndarray
    Jc: np.ndarray
    alloc: np.ndarray
    n_inner: int
    n_outer: int
    h_inner: float
    h_outer: float


def pid_table(config: ControllerConfig) -> np.ndarray:
    """(9, 5) PID gains in the kernel's row order (position x y z, attitude, rate)."""
    table = np.zeros((9, 5))
    row = 0
    for group, channels in PID_GROUPS.items():
        for c in channels:
            g = config.pid.gains(group, c)
            table[row] = [g.kp, g.ki, g.kd, g.filter, g.integral_limit]
            row += 1
    return table


def controller_arrays(config: ControllerConfig, vehicle_c: Vehicle, dt: float) -> ControllerArrays:
    """Pack ``config`` for the kernel; designs the LQR gains (python-control) and the allocation.

    Raises
    ------
    TrimError
        If the controller's model cannot hover: it has no feed-forward (eq. 4.9).
    """
    n_inner = decimation(config.inner_rate_hz, dt)
    n_outer = decimation(config.outer_rate_hz, dt)
    h_inner, h_outer = n_inner * dt, n_outer * dt
    alloc = allocation_arrays(vehicle_c)
    cs = np.zeros(kc.N_CS)
    cs[kc.C_TYPE] = kc.TYPE_PID if config.type == "pid" else kc.TYPE_LQR
    cs[kc.C_MASS] = vehicle_c.mass
    cs[kc.C_G] = vehicle_c.gravity
    cs[kc.C_MAX_TILT] = config.limits.max_tilt
    cs[kc.C_MAX_RATE] = config.limits.max_rate
    cs[kc.C_MAX_YAW_RATE] = config.limits.max_yaw_rate
    if vehicle_c.tilted:  # the range of the thrust along z^(B) (each rotor's d_z of its own)
        up = vehicle_c.directions[:, 2]
        cs[kc.C_FMIN] = float(np.minimum(alloc[:, kc.A_LO] * up, alloc[:, kc.A_HI] * up).sum())
        cs[kc.C_FMAX] = float(np.maximum(alloc[:, kc.A_LO] * up, alloc[:, kc.A_HI] * up).sum())
    else:
        cs[kc.C_FMIN] = alloc[:, kc.A_LO].sum()
        cs[kc.C_FMAX] = alloc[:, kc.A_HI].sum()
    authority = torque_authority(vehicle_c, alloc)  # the rate loops' torque limits (anti-windup)
    cs[kc.C_TAU_LO : kc.C_TAU_LO + 3] = authority[:, 0]
    cs[kc.C_TAU_HI : kc.C_TAU_HI + 3] = authority[:, 1]
    wrench = wrench_mode(vehicle_c, alloc)
    cs[kc.C_MODE] = kc.MODE_WRENCH if wrench else kc.MODE_CASCADE
    cs[kc.C_HOLD_ROLL] = cs[kc.C_HOLD_PITCH] = np.nan if wrench else 0.0
    cs[kc.C_F_LAT] = side_force_authority(vehicle_c, alloc) if wrench else 0.0
    if config.type == "lqr":
        lqr = design_gains(
            config.lqr,
            vehicle_c,
            None if config.outer_rate_hz == CONTINUOUS else h_outer,
            None if config.inner_rate_hz == CONTINUOUS else h_inner,
            wrench=wrench,
        )
    else:
        lqr = np.zeros((7, 4))
    return ControllerArrays(
        cs=cs,
        pid=pid_table(config),
        lqr=lqr,
        Jc=np.array(vehicle_c.inertia, dtype=float),
        alloc=alloc,
        n_inner=n_inner,
        n_outer=n_outer,
        h_inner=h_inner,
        h_outer=h_outer,
    )


def initial_memory(arrays: ControllerArrays, omega0) -> np.ndarray:
    """Controller memory at start: integrators and filters zero, thrust at the model's weight."""
    mem = np.zeros(kc.N_MEM)  # also: no sideways force, no attitude held yet (M_HOLD_SET 0)
    mem[kc.M_PREV_W : kc.M_PREV_W + 3] = omega0
    mem[kc.M_F_TOTAL] = arrays.cs[kc.C_MASS] * arrays.cs[kc.C_G]
    return mem
