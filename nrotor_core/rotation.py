"""Frame transformations of sec. 2.3 and 2.4.2, in plain NumPy for teaching and tests.

``psi = (gamma, beta, alpha) = (roll, pitch, yaw)``, intrinsic z-y'-x''
Euler angles (sec. 2.3.1). The Numba kernels use the same formulas written
out on scalars (:mod:`nrotor_core.kernels.plant`).
"""

from __future__ import annotations

import numpy as np

from .errors import SingularityError

#: Below this |cos(pitch)| the Euler-angle form is treated as singular (gimbal lock).
SINGULAR_COS_PITCH = 1e-9


def rotation_matrix(psi) -> np.ndarray:
    """``(I)R(B)(psi)``, eq. 2.3: body-frame coordinates to inertial ones."""
    g, b, a = psi
    sg, cg = np.sin(g), np.cos(g)
    sb, cb = np.sin(b), np.cos(b)
    sa, ca = np.sin(a), np.cos(a)
    return np.array(
        [
            [ca * cb, -sa * cg + ca * sb * sg, sa * sg + ca * sb * cg],
            [sa * cb, ca * cg + sa * sb * sg, -ca * sg + sa * sb * cg],
            [-sb, cb * sg, cb * cg],
        ]
    )


def euler_rate_matrix(psi) -> np.ndarray:
    """``T(psi)`` of eq. 2.11: ``omega = T(psi) psi_dot`` (eq. 2.10)."""
    g, b, _ = psi
    return np.array(
        [
            [1.0, 0.0, -np.sin(b)],
            [0.0, np.cos(g), np.sin(g) * np.cos(b)],
            [0.0, -np.sin(g), np.cos(g) * np.cos(b)],
        ]
    )


def _check_pitch(psi) -> None:
    if abs(np.cos(psi[1])) < SINGULAR_COS_PITCH:
        raise SingularityError(
            f"T(psi) is not invertible at pitch = {np.degrees(psi[1]):.6g} deg (cos(pitch) = "
            f"{np.cos(psi[1]):.3g}): the Euler-angle form is singular at +-90 deg (gimbal lock, "
            "sec. 2.3.2 and 2.6.4 b). Integrate with nrotor_core.integrate, which uses quaternions."
        )


def euler_rate_matrix_inv(psi) -> np.ndarray:
    """``T^-1(psi)`` of eq. 2.13; raises :class:`SingularityError` at pitch = +-90 deg."""
    _check_pitch(psi)
    g, b, _ = psi
    sg, cg, tb, secb = np.sin(g), np.cos(g), np.tan(b), 1.0 / np.cos(b)
    return np.array(
        [
            [1.0, sg * tb, cg * tb],
            [0.0, cg, -sg],
            [0.0, sg * secb, cg * secb],
        ]
    )


def euler_rate_matrix_dot(psi, psi_dot) -> np.ndarray:
    """``T_dot(psi, psi_dot)``, eq. A.6: the time derivative of ``T(psi)``."""
    g, b, _ = psi
    dg, db, _ = psi_dot
    sg, cg, sb, cb = np.sin(g), np.cos(g), np.sin(b), np.cos(b)
    return np.array(
        [
            [0.0, 0.0, -db * cb],
            [0.0, -dg * sg, dg * cg * cb - db * sg * sb],
            [0.0, -dg * cg, -dg * sg * cb - db * cg * sb],
        ]
    )


def body_rates_from_euler_rates(psi, psi_dot) -> np.ndarray:
    """``omega = T(psi) psi_dot`` (eq. 2.10 with ``T`` of eq. 2.11), row by row for (K, 3) arrays."""
    psi, psi_dot = np.atleast_2d(psi), np.atleast_2d(psi_dot)
    g, b = psi[:, 0], psi[:, 1]
    dg, db, da = psi_dot[:, 0], psi_dot[:, 1], psi_dot[:, 2]
    return np.column_stack([
        dg - np.sin(b) * da,
        np.cos(g) * db + np.sin(g) * np.cos(b) * da,
        -np.sin(g) * db + np.cos(g) * np.cos(b) * da,
    ])  # fmt: skip


def quaternion_to_rotation(q) -> np.ndarray:
    """Rotation matrix (body to inertial) of a unit quaternion ``(w, x, y, z)``."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
