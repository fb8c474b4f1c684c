"""Frame transformations of sec. 2.3 and the Euler-rate matrix of sec. 2.4.2."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import nrotor_core as nc

angle = st.floats(-np.pi, np.pi, allow_nan=False, allow_infinity=False)
# pitch kept away from +-90 deg where T(psi) is singular
pitch = st.floats(-1.45, 1.45, allow_nan=False, allow_infinity=False)
rate = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
SETTINGS = settings(max_examples=60, deadline=None)


# elementary rotations exactly as printed in Figure 2.6 / eq. 2.1 (coordinate
# transforms, "from" frame on the right)
def A1_R_I(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def A2_R_A1(b):
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def B_R_A2(g):
    c, s = np.cos(g), np.sin(g)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def skew_to_vec(S):
    return np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]]) / 2.0


@SETTINGS
@given(angle, angle, angle)
def test_rotation_matrix_is_proper_orthonormal(g, b, a):
    """Eq. 2.3: (I)R(B) is in SO(3): R^T R = I and det R = +1 (sec. 2.3.1 properties)."""
    R = nc.rotation_matrix([g, b, a])
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-13)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-13)


@SETTINGS
@given(angle, angle, angle)
def test_rotation_matrix_is_product_of_the_three_elementary_rotations(g, b, a):
    """Eq. 2.2, 2.3: (I)R(B) = ((B)R(A2) (A2)R(A1) (A1)R(I))^T with the matrices of Figure 2.6."""
    B_R_I = B_R_A2(g) @ A2_R_A1(b) @ A1_R_I(a)
    np.testing.assert_allclose(nc.rotation_matrix([g, b, a]), B_R_I.T, atol=1e-14)


@SETTINGS
@given(angle, angle, angle)
def test_rotation_matrix_third_column_is_thrust_direction_of_eq_2_6(g, b, a):
    """Eq. 2.6: R [0,0,1] = (s_a s_g + c_a s_b c_g, -c_a s_g + s_a s_b c_g, c_b c_g)."""
    expected = np.array(
        [
            np.sin(a) * np.sin(g) + np.cos(a) * np.sin(b) * np.cos(g),
            -np.cos(a) * np.sin(g) + np.sin(a) * np.sin(b) * np.cos(g),
            np.cos(b) * np.cos(g),
        ]
    )
    np.testing.assert_allclose(nc.rotation_matrix([g, b, a]) @ [0.0, 0.0, 1.0], expected, atol=1e-14)


def test_positive_yaw_pitch_roll_turn_the_body_axes_the_right_way():
    """Sec. 2.3.1: +yaw turns body x towards inertial +y; +pitch (about y) tips body x down; +roll lifts body y."""
    q = np.pi / 2
    np.testing.assert_allclose(nc.rotation_matrix([0, 0, q]) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(nc.rotation_matrix([0, q, 0]) @ [1, 0, 0], [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(nc.rotation_matrix([q, 0, 0]) @ [0, 1, 0], [0, 0, 1], atol=1e-15)


@SETTINGS
@given(angle, pitch, angle)
def test_T_times_T_inverse_is_identity(g, b, a):
    """Eq. 2.11 and 2.13: T(psi) T^-1(psi) = T^-1(psi) T(psi) = I away from pitch +-90 deg."""
    T = nc.euler_rate_matrix([g, b, a])
    Ti = nc.euler_rate_matrix_inv([g, b, a])
    np.testing.assert_allclose(T @ Ti, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(Ti @ T, np.eye(3), atol=1e-12)


@SETTINGS
@given(angle, angle, angle)
def test_T_equals_construction_of_eq_2_12(g, b, a):
    """Eq. 2.12: omega = gamma_dot e_x + (B)R(A2) beta_dot e_y + (B)R(A1) alpha_dot e_z, which is T of eq. 2.11."""
    B_R_A1 = B_R_A2(g) @ A2_R_A1(b)
    T = np.column_stack([[1.0, 0.0, 0.0], B_R_A2(g) @ [0.0, 1.0, 0.0], B_R_A1 @ [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(nc.euler_rate_matrix([g, b, a]), T, atol=1e-14)


@SETTINGS
@given(angle, pitch, angle, rate, rate, rate)
def test_T_maps_euler_rates_to_body_rates_of_the_rotation(g, b, a, dg, db, da):
    """Eq. 2.10: omega = T(psi) psi_dot equals the body rate of R(t), skew(omega) = R^T dR/dt (central differences)."""
    psi = np.array([g, b, a])
    psi_dot = np.array([dg, db, da])
    h = 1e-6
    R_dot = (nc.rotation_matrix(psi + h * psi_dot) - nc.rotation_matrix(psi - h * psi_dot)) / (2 * h)
    omega_fd = skew_to_vec(nc.rotation_matrix(psi).T @ R_dot)
    omega = nc.euler_rate_matrix(psi) @ psi_dot
    np.testing.assert_allclose(omega, omega_fd, atol=1e-7 * (1.0 + np.abs(psi_dot).max()))


@SETTINGS
@given(angle, angle, angle, rate, rate, rate, rate, rate)
def test_T_dot_matches_finite_difference_along_a_path(g, b, a, dg, db, da, ddg, ddb):
    """Eq. A.6: T_dot(psi, psi_dot) = d/dt T(psi(t)) on psi(t) = psi + psi_dot t + acc t^2 / 2 (central differences)."""
    psi = np.array([g, b, a])
    psi_dot = np.array([dg, db, da])
    acc = np.array([ddg, ddb, 0.3])

    def T_at(t):
        return nc.euler_rate_matrix(psi + psi_dot * t + 0.5 * acc * t * t)

    h = 1e-5
    T_dot_fd = (T_at(h) - T_at(-h)) / (2 * h)
    np.testing.assert_allclose(
        nc.euler_rate_matrix_dot(psi, psi_dot), T_dot_fd, atol=1e-7 * (1.0 + np.abs(psi_dot).max() ** 2)
    )


@pytest.mark.parametrize("pitch_value", [np.pi / 2, -np.pi / 2])
@pytest.mark.parametrize("roll, yaw", [(0.0, 0.0), (0.4, -1.2), (-2.0, 3.0)])
def test_T_inverse_raises_singularity_error_at_pitch_90(pitch_value, roll, yaw):
    """Eq. 2.13 / sec. 2.3.2: sec(beta) is unbounded at beta = +-pi/2 (gimbal lock), det T = cos(beta) = 0."""
    psi = [roll, pitch_value, yaw]
    assert abs(np.linalg.det(nc.euler_rate_matrix(psi))) < 1e-12
    with pytest.raises(nc.SingularityError):
        nc.euler_rate_matrix_inv(psi)


def test_T_inverse_just_short_of_singularity_is_still_the_inverse():
    """Eq. 2.13: at pitch 90 deg - 1e-4 rad T^-1 exists and T T^-1 = I (no premature SingularityError)."""
    psi = [0.3, np.pi / 2 - 1e-4, -0.7]
    Ti = nc.euler_rate_matrix_inv(psi)
    np.testing.assert_allclose(nc.euler_rate_matrix(psi) @ Ti, np.eye(3), atol=1e-9)
