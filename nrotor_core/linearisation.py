"""Linearisation about hover (sec. 4.2, 4.3.2, Appendix A), analytic.

The hover equilibrium is flat (roll = pitch = 0), at rest, at any position
and yaw, with thrusts satisfying eq. 4.1. Body drag is quadratic in the
velocity, so it drops out at rest. All matrices are in the script's state
order ``[p, p_dot, psi, psi_dot]``.

Tilted rotors (discussion 2.6.4 d): at the trim of :mod:`nrotor_core.trim` the body force is
still ``[0, 0, m g]`` (no sideways force), so ``A`` is eq. A.10 / A.11 unchanged; only ``B``
changes: ``d p_ddot / d f = Rz(yaw) D / m`` with ``D`` the (3, N) thrust directions (eq. A.13
generalised: the thrusts push sideways too) and ``d psi_ddot / d f = J^-1 K`` with ``K`` the
torque rows of ``M_wrench`` (eq. A.24 with ``r_i x d_i + c_i d_i``). :func:`wrench_model`
takes the six body-frame force and torque components as inputs (eq. A.26 generalised).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .actuators import ACTUATORS, WRENCH, layout_matrix, wrench_matrix
from .config.vehicle import Vehicle
from .dynamics import STATE_NAMES


@dataclass(frozen=True)
class LinearModel:
    """``x_dot = A x + B u`` with named states and inputs."""

    A: np.ndarray
    B: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]


def _attitude_block(g: float, yaw: float) -> np.ndarray:
    """``d p_ddot / d psi`` at hover, eq. A.10 at roll = pitch = 0 (eq. A.11 at yaw 0)."""
    sa, ca = np.sin(yaw), np.cos(yaw)
    return g * np.array([[sa, ca, 0.0], [-ca, sa, 0.0], [0.0, 0.0, 0.0]])


def hover_linearisation(vehicle: Vehicle, yaw: float = 0.0):
    """``(A_hover, B_hover)`` of eq. 4.8 / A.25, inputs the N rotor thrusts.

    Parameters
    ----------
    vehicle : Vehicle
    yaw : float, default 0
        Yaw ``alpha`` of the hover point [rad]; the script fixes 0 (eq. 4.6).

    Returns
    -------
    A : (12, 12) ndarray
        Identity blocks ``d p / dt = p_dot``, ``d psi / dt = psi_dot`` and
        ``d p_ddot / d psi`` of eq. A.10 (A.11 at yaw 0); the blocks of
        A.17 and A.21 are zero.
    B : (12, N) ndarray
        ``d p_ddot / d f = [0; 0; 1 ... 1] / m`` (eq. A.13) and
        ``d psi_ddot / d f = J^-1 [y; -x; c]`` (eq. A.24), in terms of the
        thrusts *produced*.
    """
    A = np.zeros((12, 12))
    A[0:3, 3:6] = np.eye(3)
    A[3:6, 6:9] = _attitude_block(vehicle.gravity, yaw)
    A[6:9, 9:12] = np.eye(3)
    B = np.zeros((12, vehicle.n_rotors))
    if vehicle.tilted:
        W = wrench_matrix(vehicle)
        B[3:6, :] = _yaw_rotation(yaw) @ W[0:3] / vehicle.mass
        B[9:12, :] = np.linalg.solve(vehicle.inertia, W[3:6])
        return A, B
    M = layout_matrix(vehicle)
    B[5, :] = 1.0 / vehicle.mass
    B[9:12, :] = np.linalg.solve(vehicle.inertia, M[1:4])
    return A, B


def _yaw_rotation(yaw: float) -> np.ndarray:
    """``(I)R(B)`` of eq. 2.3 at roll = pitch = 0: the yaw rotation about ``z^(I)``."""
    sa, ca = np.sin(yaw), np.cos(yaw)
    return np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])


def wrench_model(vehicle: Vehicle, yaw: float = 0.0) -> LinearModel:
    """Eq. A.26 for six inputs: the body-frame force and torque ``[f_x, f_y, f_z, tau_x, tau_y, tau_z]``.

    ``B_wrench`` (12, 6) satisfies ``B_hover = B_wrench M_wrench`` for any layout, tilted or
    not (:func:`~nrotor_core.actuators.wrench_matrix`); its force columns are ``Rz(yaw) / m``,
    the torque columns ``J^-1``. For untilted rotors the ``f_x, f_y`` inputs are ones no thrust
    can give (``M_wrench``'s first two rows are zero).
    """
    A, _ = hover_linearisation(vehicle, yaw)
    B = np.zeros((12, 6))
    B[3:6, 0:3] = _yaw_rotation(yaw) / vehicle.mass
    B[9:12, 3:6] = np.linalg.inv(vehicle.inertia)
    return LinearModel(A, B, STATE_NAMES, WRENCH)


def hover_model(vehicle: Vehicle, yaw: float = 0.0) -> LinearModel:
    """:func:`hover_linearisation` with state and input names (inputs ``f1..fN``)."""
    A, B = hover_linearisation(vehicle, yaw)
    return LinearModel(A, B, STATE_NAMES, tuple(f"f{i + 1}" for i in range(vehicle.n_rotors)))


def actuator_model(vehicle: Vehicle, yaw: float = 0.0) -> LinearModel:
    """Eq. A.26: inputs ``[Delta f_total, tau_x, tau_y, tau_z]`` instead of rotor thrusts.

    ``B_act`` satisfies ``B_hover = B_act M_layout`` for untilted rotors. With tilted ones it is
    the model of the cascade's four actuators when the allocation asks for no sideways force
    (``f_total`` is then the thrust along ``z^(B)``); :func:`wrench_model` has all six.
    """
    A, _ = hover_linearisation(vehicle, yaw)
    B = np.zeros((12, 4))
    B[5, 0] = 1.0 / vehicle.mass
    B[9:12, 1:4] = np.linalg.inv(vehicle.inertia)
    return LinearModel(A, B, STATE_NAMES, ACTUATORS)


def outer_model(vehicle: Vehicle, yaw: float = 0.0) -> LinearModel:
    """Outer loop of eq. 4.10: 9 states ``[p, p_dot, psi]``, inputs ``[Delta f_total, omega_ref]``.

    The inner loop is taken as infinitely fast, so ``psi_dot = omega_ref``
    (``T = I`` at hover). ``A_outer`` is the upper 9x9 of ``A_hover``.
    """
    A, _ = hover_linearisation(vehicle, yaw)
    B = np.zeros((9, 4))
    B[5, 0] = 1.0 / vehicle.mass
    B[6:9, 1:4] = np.eye(3)
    return LinearModel(A[:9, :9].copy(), B, STATE_NAMES[:9], ("f_total", "omega_x_ref", "omega_y_ref", "omega_z_ref"))


def inner_model(vehicle: Vehicle) -> LinearModel:
    """Inner loop of eq. 4.11: ``omega_dot = J^-1 tau``, states ``omega``, inputs the body torques."""
    return LinearModel(
        np.zeros((3, 3)), np.linalg.inv(vehicle.inertia), ("omega_x", "omega_y", "omega_z"), ACTUATORS[1:]
    )
