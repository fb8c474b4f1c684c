"""The rotations explorer (discussion points 2.6.3 a-c, 2.6.4 a-b) against the script's matrices.

Every matrix here is written out from the script as printed (Figure 2.6, eq. 2.1-2.3, 2.11,
2.13), independently of nrotor_core; the explorer must reproduce them, show that the two
orders of multiplication differ, and find gimbal lock where R loses a degree of freedom.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from nrotor_core.explore import explore_rotation

ANGLES = [(0.0, 0.0, 0.0), (0.3, -0.2, 1.1), (-1.2, 0.7, -2.5), (2.9, -1.4, 0.4), (0.1, 1.5, -3.0)]


def s(a):
    return math.sin(a)


def c(a):
    return math.cos(a)


def A1_R_I(al):
    """Eq. 2.1: yaw alpha about z^(I)."""
    return np.array([[c(al), s(al), 0], [-s(al), c(al), 0], [0, 0, 1]])


def A2_R_A1(be):
    """Figure 2.6: pitch beta about y^(A1)."""
    return np.array([[c(be), 0, -s(be)], [0, 1, 0], [s(be), 0, c(be)]])


def B_R_A2(ga):
    """Figure 2.6: roll gamma about x^(A2)."""
    return np.array([[1, 0, 0], [0, c(ga), s(ga)], [0, -s(ga), c(ga)]])


def B_R_I(ga, be, al):
    """Eq. 2.2, the product written out as printed."""
    return np.array([
        [c(be) * c(al), c(be) * s(al), -s(be)],
        [-c(ga) * s(al) + s(ga) * s(be) * c(al), c(ga) * c(al) + s(ga) * s(be) * s(al), s(ga) * c(be)],
        [s(ga) * s(al) + c(ga) * s(be) * c(al), -s(ga) * c(al) + c(ga) * s(be) * s(al), c(ga) * c(be)],
    ])  # fmt: skip


def I_R_B(ga, be, al):
    """Eq. 2.3 as printed."""
    return np.array([
        [c(al) * c(be), -s(al) * c(ga) + c(al) * s(be) * s(ga), s(al) * s(ga) + c(al) * s(be) * c(ga)],
        [s(al) * c(be), c(al) * c(ga) + s(al) * s(be) * s(ga), -c(al) * s(ga) + s(al) * s(be) * c(ga)],
        [-s(be), c(be) * s(ga), c(be) * c(ga)],
    ])  # fmt: skip


def T(ga, be):
    """Eq. 2.11."""
    return np.array([[1, 0, -s(be)], [0, c(ga), s(ga) * c(be)], [0, -s(ga), c(ga) * c(be)]])


def T_inv(ga, be):
    """Eq. 2.13."""
    t, sec = math.tan(be), 1 / c(be)
    return np.array([[1, s(ga) * t, c(ga) * t], [0, c(ga), -s(ga)], [0, s(ga) * sec, c(ga) * sec]])


@pytest.mark.parametrize("roll, pitch, yaw", ANGLES)
def test_the_single_axis_matrices_and_their_product_are_eq_2_1_to_2_3(roll, pitch, yaw):
    r = explore_rotation(roll, pitch, yaw)
    np.testing.assert_allclose(r.R_yaw, A1_R_I(yaw), atol=1e-15)
    np.testing.assert_allclose(r.R_pitch, A2_R_A1(pitch), atol=1e-15)
    np.testing.assert_allclose(r.R_roll, B_R_A2(roll), atol=1e-15)
    np.testing.assert_allclose(r.B_R_I, B_R_I(roll, pitch, yaw), atol=1e-14)
    np.testing.assert_allclose(r.I_R_B, I_R_B(roll, pitch, yaw), atol=1e-14)
    # proper rotations (sec. 2.3.1): determinant 1, inverse = transpose
    np.testing.assert_allclose(r.I_R_B @ r.B_R_I, np.eye(3), atol=1e-14)
    assert np.linalg.det(r.B_R_I) == pytest.approx(1.0, abs=1e-14)


@pytest.mark.parametrize("roll, pitch, yaw", ANGLES)
def test_the_frames_are_figure_2_6s_axes_in_inertial_coordinates(roll, pitch, yaw):
    r = explore_rotation(roll, pitch, yaw)
    np.testing.assert_allclose(r.frames["I"], np.eye(3))
    np.testing.assert_allclose(r.frames["A1"], A1_R_I(yaw).T, atol=1e-15)
    np.testing.assert_allclose(r.frames["A2"], (A2_R_A1(pitch) @ A1_R_I(yaw)).T, atol=1e-15)
    np.testing.assert_allclose(r.frames["B"], I_R_B(roll, pitch, yaw), atol=1e-14)
    # each step turns about the axis it names: A1 keeps z^(I), A2 keeps y^(A1), B keeps x^(A2)
    np.testing.assert_allclose(r.frames["A1"][:, 2], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(r.frames["A2"][:, 1], r.frames["A1"][:, 1], atol=1e-15)
    np.testing.assert_allclose(r.frames["B"][:, 0], r.frames["A2"][:, 0], atol=1e-14)


def test_the_yaw_matrix_turns_coordinates_the_other_way_2_6_3_a():
    """A vector fixed in space along x^(I), seen from A1 turned by +alpha, points at -alpha."""
    al = 0.4
    r = explore_rotation(0.0, 0.0, al)
    v_A1 = r.R_yaw @ np.array([1.0, 0.0, 0.0])
    assert math.atan2(v_A1[1], v_A1[0]) == pytest.approx(-al)
    active = np.array([[c(al), -s(al), 0], [s(al), c(al), 0], [0, 0, 1]])  # turns a vector by +alpha
    np.testing.assert_allclose(r.R_yaw, active.T, atol=1e-15)


@pytest.mark.parametrize("roll, pitch, yaw", [(0.3, -0.2, 1.1), (0.5, 0.0, 0.7), (0.0, 0.8, -0.6)])
def test_the_other_order_differs_rotations_do_not_commute_2_6_3_b(roll, pitch, yaw):
    r = explore_rotation(roll, pitch, yaw)
    other = A1_R_I(yaw) @ A2_R_A1(pitch) @ B_R_A2(roll)
    np.testing.assert_allclose(r.B_R_I_other, other, atol=1e-15)
    np.testing.assert_allclose(r.difference, B_R_I(roll, pitch, yaw) - other, atol=1e-14)
    assert r.commute is False and np.max(np.abs(r.difference)) > 0.01


@pytest.mark.parametrize("angles", [(0.7, 0.0, 0.0), (0.0, -0.4, 0.0), (0.0, 0.0, 2.0)])
def test_one_rotation_alone_commutes_with_the_identities(angles):
    r = explore_rotation(*angles)
    assert r.commute is True and np.max(np.abs(r.difference)) <= 1e-12


@pytest.mark.parametrize("roll, pitch", [(0.3, -0.2), (-1.2, 0.7), (2.9, -1.4), (0.0, 1.2)])
def test_T_is_eq_2_11_its_determinant_cos_pitch_and_its_inverse_eq_2_13_2_6_4_a(roll, pitch):
    r = explore_rotation(roll, pitch, 0.9)
    np.testing.assert_allclose(r.T, T(roll, pitch), atol=1e-15)
    assert r.det_T == pytest.approx(math.cos(pitch), abs=1e-14)
    np.testing.assert_allclose(r.T_inv, T_inv(roll, pitch), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(r.T_inv @ r.T, np.eye(3), atol=1e-12)
    assert r.T_inv_reason == "" and r.gimbal_lock.locked is False


@pytest.mark.parametrize("pitch, combination, sign", [(math.pi / 2, "roll - yaw", -1), (-math.pi / 2, "roll + yaw", 1)])
def test_at_pitch_90_deg_the_roll_axis_lies_on_the_yaw_axis_and_R_loses_a_freedom_2_6_3_c(pitch, combination, sign):
    roll, yaw, t = 0.4, -1.1, 0.37
    r = explore_rotation(roll, pitch, yaw)
    lock = r.gimbal_lock
    assert lock.locked and lock.combination == combination and lock.alignment == sign
    assert lock.axis_angle_deg == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(r.frames["B"][:, 0], [0, 0, sign], atol=1e-12)  # x^(B) along +-z^(I)
    # R depends on the combination only: turning roll and yaw together (or oppositely) changes nothing
    moved = I_R_B(roll + t, pitch, yaw + t) if sign < 0 else I_R_B(roll + t, pitch, yaw - t)
    np.testing.assert_allclose(r.I_R_B, moved, atol=1e-12)
    assert not np.allclose(r.I_R_B, I_R_B(roll + t, pitch, yaw), atol=1e-3)  # roll alone does change it
    # eq. 2.13 does not exist: det T = cos(pitch) = 0 (2.6.4 b)
    assert r.T_inv is None and "not invertible" in r.T_inv_reason
    assert r.det_T == pytest.approx(0.0, abs=1e-12)
    assert np.linalg.matrix_rank(r.T, tol=1e-9) == 2


def test_near_the_lock_it_warns_and_the_axes_are_as_far_apart_as_the_pitch_says():
    r = explore_rotation(0.2, math.radians(88.0), 0.1)
    assert r.gimbal_lock.near and not r.gimbal_lock.locked
    assert r.gimbal_lock.axis_angle_deg == pytest.approx(2.0, abs=1e-9)
    assert np.max(np.abs(r.T_inv)) == pytest.approx(np.max(np.abs(T_inv(0.2, math.radians(88.0)))))
    far = explore_rotation(0.2, math.radians(30.0), 0.1)
    assert not far.gimbal_lock.near and far.gimbal_lock.axis_angle_deg == pytest.approx(60.0, abs=1e-9)


def test_the_dict_is_plain_json_data():
    d = explore_rotation(0.1, math.pi / 2, 0.2).to_dict()
    json.dumps(d, allow_nan=False)  # nothing NumPy, nothing non-finite
    assert d["T_inv"] is None and d["gimbal_lock"]["locked"] is True
    assert set(d["frames"]) == {"I", "A1", "A2", "B"}
