"""Rotor layout generators (sec. 2.5, Figure 2.8)."""

from __future__ import annotations

import numpy as np
import pytest

import nrotor_core as nc


def positions(rotors):
    return np.array([[r.x, r.y] for r in rotors])


def spins(rotors):
    return np.sign([r.c for r in rotors]).astype(int)


def torque_rows(rotors):
    """Rows 2-4 of M_layout (eq. 2.17) for a CoG at the geometric centre: [y_i], [-x_i], [c_i]."""
    p = positions(rotors)
    return np.vstack([p[:, 1], -p[:, 0], [r.c for r in rotors]])


@pytest.mark.parametrize("n", [1, 3, 4, 5, 6, 8, 12])
@pytest.mark.parametrize("first_angle_deg", [0.0, -45.0, 30.0])
def test_evenly_spaced_rotors_lie_on_the_circle_evenly_spaced_clockwise(n, first_angle_deg):
    """Layout definition: N rotors at radius L, angles first - 360 k / N (clockwise seen from above, z up)."""
    L = 0.37
    rotors = nc.evenly_spaced(n, L, 0.02, 4.0, first_angle_deg=first_angle_deg)
    assert len(rotors) == n
    p = positions(rotors)
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1]), L, rtol=1e-12)
    expected = np.radians(first_angle_deg) - 2 * np.pi * np.arange(n) / n
    np.testing.assert_allclose(p, L * np.column_stack([np.cos(expected), np.sin(expected)]), atol=1e-12)
    assert all(r.thrust_max == 4.0 and r.thrust_min == 0.0 and r.efficiency == 1.0 for r in rotors)


@pytest.mark.parametrize("n", [2, 4, 5, 6, 8])
@pytest.mark.parametrize("first_spin", [-1, 1])
def test_spins_alternate_starting_with_first_spin(n, first_spin):
    """Sec. 2.2: tau_i = c_i f_i, sign of c_i = spin; neighbours spin opposite, |c_i| = c."""
    rotors = nc.evenly_spaced(n, 0.2, 0.015, 3.0, first_spin=first_spin)
    np.testing.assert_array_equal(spins(rotors), first_spin * (-1) ** np.arange(n))
    np.testing.assert_allclose(np.abs([r.c for r in rotors]), 0.015)


def test_quad_x_rotor_1_is_front_right_and_numbering_is_clockwise():
    """Crazyflie M1..M4: rotor 1 at (+x, -y), then (-, -), (-, +), (+, +); rotor 1 has c < 0."""
    L = 0.046
    rotors = nc.quad_x(L, 0.006, 0.15)
    p = positions(rotors)
    np.testing.assert_array_equal(np.sign(p), [[1, -1], [-1, -1], [-1, 1], [1, 1]])
    np.testing.assert_allclose(np.abs(p), L / np.sqrt(2), rtol=1e-12)
    np.testing.assert_array_equal(spins(rotors), [-1, 1, -1, 1])


def test_quad_x_reproduces_the_crazyflie_preset(crazyflie):
    """presets/crazyflie2.yaml: 46 mm arms at 45 deg (32.5 mm along x and y), c = -+0.006, same order as quad_x."""
    rotors = nc.quad_x(0.0325 * np.sqrt(2), 0.006, 0.15)
    np.testing.assert_allclose(positions(rotors), crazyflie.positions, atol=1e-12)
    np.testing.assert_allclose([r.c for r in rotors], crazyflie.torque_ratios, atol=1e-15)


def test_quad_plus_rotor_1_is_on_the_body_x_axis():
    """Plus configuration: rotors on +x, -y, -x, +y (exactly on the axes)."""
    p = positions(nc.quad_plus(0.2, 0.01, 5.0))
    np.testing.assert_array_equal(p, [[0.2, 0.0], [0.0, -0.2], [-0.2, 0.0], [0.0, 0.2]])


@pytest.mark.parametrize(
    "make, preset, arm",
    [
        (lambda: nc.hexa(0.275, 0.016, 9.0), "hexa", 0.275),
        (lambda: nc.octo(0.5, 0.02, 15.0), "octo", 0.5),
    ],
)
def test_hexa_and_octo_x_match_their_presets(request, make, preset, arm):
    """x configuration: rotor 1 at -180/N deg, clockwise; the presets hexa_x.yaml / octo_x.yaml list these positions."""
    veh = request.getfixturevalue(preset)
    rotors = make()
    np.testing.assert_allclose(positions(rotors), veh.positions, atol=1e-6)
    np.testing.assert_allclose([r.c for r in rotors], veh.torque_ratios, atol=1e-15)
    n = len(rotors)
    a0 = np.degrees(np.arctan2(rotors[0].y, rotors[0].x))
    assert a0 == pytest.approx(-180.0 / n)


@pytest.mark.parametrize("make, n", [(nc.hexa, 6), (nc.octo, 8)])
def test_plus_configuration_starts_on_the_x_axis(make, n):
    """plus configuration: rotor 1 at 0 deg (on the body x axis)."""
    rotors = make(0.3, 0.02, 5.0, configuration="plus")
    assert len(rotors) == n
    assert (rotors[0].x, rotors[0].y) == (0.3, 0.0)


@pytest.mark.parametrize(
    "rotors",
    [
        nc.quad_x(0.2, 0.01, 5.0),
        nc.quad_plus(0.2, 0.01, 5.0),
        nc.hexa(0.275, 0.016, 9.0),
        nc.hexa(0.275, 0.016, 9.0, configuration="plus"),
        nc.octo(0.5, 0.02, 15.0),
        nc.octo(0.5, 0.02, 15.0, configuration="plus"),
        nc.evenly_spaced(2, 0.3, 0.02, 5.0),
        nc.evenly_spaced(10, 0.3, 0.02, 5.0, first_angle_deg=13.0),
    ],
    ids=["quad_x", "quad_plus", "hexa_x", "hexa_plus", "octo_x", "octo_plus", "n2", "n10"],
)
def test_even_layouts_have_torque_rows_summing_to_zero(rotors):
    """Eq. 2.17 for even N with alternating spins: every torque row of M_layout sums to 0, so equal thrusts give
    zero torque (the symmetric trim of eq. 4.1)."""
    rows = torque_rows(rotors)
    scale = np.max(np.abs(rows), axis=1)
    np.testing.assert_allclose(rows.sum(axis=1), 0.0, atol=1e-14 * scale.max())


@pytest.mark.parametrize("n", [3, 5, 7])
def test_odd_layouts_cannot_balance_yaw_with_equal_thrusts(n):
    """Eq. 2.16d with odd N and alternating spins: sum c_i = +-c, so equal thrusts leave a yaw torque."""
    rotors = nc.evenly_spaced(n, 0.3, 0.02, 5.0)
    rows = torque_rows(rotors)
    np.testing.assert_allclose(rows[:2].sum(axis=1), 0.0, atol=1e-14)
    assert abs(rows[2].sum()) == pytest.approx(0.02)


def test_smiley_octo_matches_figure_2_8():
    """Figure 2.8: 8 rotors; rotor 1 at x = 0.2 and rotors 1, 2 at the same y = a; handedness + - + + - - - +;
    thrust 0..1 N for rotors 1-7 and 0..10 N for rotor 8."""
    rotors = nc.smiley_octo()
    assert len(rotors) == 8
    assert rotors[0].x == 0.2
    assert rotors[0].y == rotors[1].y
    np.testing.assert_array_equal(spins(rotors), [1, -1, 1, 1, -1, -1, -1, 1])
    assert [r.thrust_max for r in rotors] == [1.0] * 7 + [10.0]
    assert [r.thrust_min for r in rotors] == [0.0] * 8
    assert all(r.efficiency == 1.0 for r in rotors)


@pytest.mark.parametrize(
    "call",
    [
        lambda: nc.evenly_spaced(0, 0.2, 0.01, 5.0),
        lambda: nc.evenly_spaced(2.5, 0.2, 0.01, 5.0),
        lambda: nc.evenly_spaced(True, 0.2, 0.01, 5.0),
        lambda: nc.evenly_spaced(4, 0.2, 0.01, 5.0, first_spin=0),
        lambda: nc.hexa(0.2, 0.01, 5.0, configuration="y"),
    ],
    ids=["n0", "n_float", "n_bool", "spin0", "bad_configuration"],
)
def test_layout_generators_reject_bad_arguments(call):
    """Layout arguments are validated: a positive integer N, spin +-1, configuration 'x' or 'plus' (nc.PresetError)."""
    with pytest.raises(nc.PresetError):
        call()
