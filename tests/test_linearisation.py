"""Linearisation about hover (sec. 4.2, 4.3.2, Appendix A)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc

VEHICLES = ["crazyflie", "quad_1500g", "hexa", "octo", "asym_quad", "asym_hexa"]


def eq_A10(g, b, a, f_total, m):
    """d p_ddot / d psi of eq. A.10, columns (roll gamma, pitch beta, yaw alpha).

    Entry (p_ddot_y, alpha) is the derivative of A.9's ``-c_a s_g + s_a s_b c_g``, i.e.
    ``s_a s_g + c_a s_b c_g``; the script prints ``s_a s_g - c_a s_b c_g`` there (a sign
    typo that vanishes at hover, roll = pitch = 0, so A.11 is unaffected).
    """
    sg, cg, sb, cb, sa, ca = np.sin(g), np.cos(g), np.sin(b), np.cos(b), np.sin(a), np.cos(a)
    return (f_total / m) * np.array(
        [
            [sa * cg - ca * sb * sg, ca * cb * cg, ca * sg - sa * sb * cg],
            [-ca * cg - sa * sb * sg, sa * cb * cg, sa * sg + ca * sb * cg],
            [-cb * sg, -sb * cg, 0.0],
        ]
    )


def hover_state(yaw=0.0, p=(0.7, -1.3, 2.0)):
    return np.array([*p, 0, 0, 0, 0, 0, yaw, 0, 0, 0], dtype=float)


def numerical_jacobians(vehicle, x0, f0):
    """Central-difference Jacobians of state_derivative (eq. 2.15) w.r.t. the 12-state and the N thrusts."""
    A = np.zeros((12, 12))
    B = np.zeros((12, vehicle.n_rotors))
    for j in range(12):
        h = 1e-6
        e = np.zeros(12)
        e[j] = h
        A[:, j] = (nc.state_derivative(vehicle, x0 + e, f0) - nc.state_derivative(vehicle, x0 - e, f0)) / (2 * h)
    for j in range(vehicle.n_rotors):
        h = 1e-6 * max(1.0, np.max(f0))
        e = np.zeros(vehicle.n_rotors)
        e[j] = h
        B[:, j] = (nc.state_derivative(vehicle, x0, f0 + e) - nc.state_derivative(vehicle, x0, f0 - e)) / (2 * h)
    return A, B


def rotor_table(vehicle):
    """(x_i, y_i) relative to the CoG and c_i, read from the rotor list and cog_offset (sec. 2.1)."""
    x = np.array([r.x for r in vehicle.rotors]) - vehicle.cog_offset[0]
    y = np.array([r.y for r in vehicle.rotors]) - vehicle.cog_offset[1]
    c = np.array([r.c for r in vehicle.rotors])
    return x, y, c


def test_state_derivative_attitude_jacobian_matches_eq_A10_at_a_general_attitude(hexa):
    """Eq. A.10: d p_ddot / d psi = (sum f / m) d(R e_z)/d psi, checked at roll 0.3, pitch -0.4, yaw 1.1."""
    f = np.array([3.0, 4.0, 2.5, 3.5, 4.5, 1.0])
    psi = np.array([0.3, -0.4, 1.1])
    x0 = np.r_[np.zeros(6), psi, np.zeros(3)]
    A, _ = numerical_jacobians(hexa, x0, f)
    np.testing.assert_allclose(A[3:6, 6:9], eq_A10(*psi, f.sum(), hexa.mass), atol=1e-7)


@pytest.mark.parametrize("fixture", VEHICLES)
def test_hover_A_at_zero_yaw_is_eq_A11_with_identity_blocks_and_zeros(request, fixture):
    """Eq. 4.8 / A.25 with A.11: A has I in d p/dt and d psi/dt, g [[0,1,0],[-1,0,0],[0,0,0]] in d p_ddot/d psi,
    and zeros everywhere else (A.17, A.21)."""
    veh = request.getfixturevalue(fixture)
    A, _ = nc.hover_linearisation(veh)
    expected = np.zeros((12, 12))
    expected[0:3, 3:6] = np.eye(3)
    expected[3:6, 6:9] = veh.gravity * np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    expected[6:9, 9:12] = np.eye(3)
    np.testing.assert_allclose(A, expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("yaw", [0.4, -1.3, np.pi / 2, 3.0])
def test_hover_A_at_general_yaw_uses_eq_A10(asym_quad, yaw):
    """Eq. A.10 at roll = pitch = 0, sum f = m g: d p_ddot / d psi = g [[s_a, c_a, 0], [-c_a, s_a, 0], [0, 0, 0]]."""
    A, _ = nc.hover_linearisation(asym_quad, yaw=yaw)
    np.testing.assert_allclose(A[3:6, 6:9], eq_A10(0.0, 0.0, yaw, asym_quad.weight, asym_quad.mass), atol=1e-14)
    rest = A.copy()
    rest[3:6, 6:9] = 0.0
    expected = np.zeros((12, 12))
    expected[0:3, 3:6] = np.eye(3)
    expected[6:9, 9:12] = np.eye(3)
    np.testing.assert_array_equal(rest, expected)


@pytest.mark.parametrize("fixture", VEHICLES + ["smiley"])
@pytest.mark.parametrize("yaw", [0.0, 0.9])
def test_hover_B_is_eq_A13_and_A24(request, fixture, yaw):
    """Eq. A.13: d p_ddot / d f = [0; 0; 1 ... 1] / m; eq. A.24: d psi_ddot / d f = J^-1 [y; -x; c] with (x, y)
    relative to the CoG (full J included); the position and attitude rows are zero."""
    veh = request.getfixturevalue(fixture)
    _, B = nc.hover_linearisation(veh, yaw=yaw)
    n = veh.n_rotors
    x, y, c = rotor_table(veh)
    expected = np.zeros((12, n))
    expected[5, :] = 1.0 / veh.mass
    expected[9:12, :] = np.linalg.inv(np.asarray(veh.inertia)) @ np.vstack([y, -x, c])
    np.testing.assert_allclose(B, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("fixture", VEHICLES + ["smiley"])
@pytest.mark.parametrize("yaw", [0.0, 0.9])
def test_numerical_jacobian_of_state_derivative_matches_hover_linearisation(request, fixture, yaw):
    """Sec. 4.2.1, eq. 4.4: central differences of eq. 2.15 at hover with trim thrusts (eq. 4.1) reproduce A and B."""
    veh = request.getfixturevalue(fixture)
    f0 = nc.equilibrium_thrusts(veh)
    A_num, B_num = numerical_jacobians(veh, hover_state(yaw), f0)
    A, B = nc.hover_linearisation(veh, yaw=yaw)
    np.testing.assert_allclose(A_num, A, rtol=0, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(B_num, B, rtol=0, atol=1e-6 * np.abs(B).max())


@pytest.mark.parametrize("fixture", VEHICLES)
def test_actuator_model_factorises_B_hover(request, fixture):
    """Eq. A.26 with eq. 2.17: B_hover = B_act M_layout, B_act = [0; e_z / m; 0; J^-1] on [f_total, tau]."""
    veh = request.getfixturevalue(fixture)
    _, B = nc.hover_linearisation(veh, yaw=0.5)
    act = nc.actuator_model(veh, yaw=0.5)
    x, y, c = rotor_table(veh)
    M = np.vstack([np.ones(veh.n_rotors), y, -x, c])
    np.testing.assert_allclose(act.B @ M, B, rtol=1e-12, atol=1e-12 * np.abs(B).max())
    expected = np.zeros((12, 4))
    expected[5, 0] = 1.0 / veh.mass
    expected[9:12, 1:4] = np.linalg.inv(np.asarray(veh.inertia))
    np.testing.assert_allclose(act.B, expected, rtol=1e-12)
    np.testing.assert_array_equal(act.A, nc.hover_linearisation(veh, yaw=0.5)[0])
    assert tuple(act.inputs) == ("f_total", "tau_x", "tau_y", "tau_z")


@pytest.mark.parametrize("fixture", ["crazyflie", "asym_hexa"])
def test_outer_model_is_eq_4_10(request, fixture):
    """Eq. 4.10: A_outer (9x9) has I in d p/dt, g at (p_ddot_x, beta) and -g at (p_ddot_y, gamma), and is the upper
    9x9 of A_hover; B_outer has 1/m for f_total on p_ddot_z and I for omega_ref on psi_dot."""
    veh = request.getfixturevalue(fixture)
    g, m = veh.gravity, veh.mass
    A_expected = np.zeros((9, 9))
    A_expected[0:3, 3:6] = np.eye(3)
    A_expected[3, 7] = g
    A_expected[4, 6] = -g
    B_expected = np.zeros((9, 4))
    B_expected[5, 0] = 1.0 / m
    B_expected[6:9, 1:4] = np.eye(3)
    outer = nc.outer_model(veh)
    np.testing.assert_allclose(outer.A, A_expected, atol=1e-15)
    np.testing.assert_allclose(outer.A, nc.hover_linearisation(veh)[0][:9, :9], atol=0)
    np.testing.assert_allclose(outer.B, B_expected, rtol=1e-15)
    assert tuple(outer.states) == nc.STATE_NAMES[:9]


@pytest.mark.parametrize("fixture", ["crazyflie", "asym_quad"])
def test_inner_model_is_eq_4_11(request, fixture):
    """Eq. 4.11: omega_dot = 0 omega + J^-1 tau (J^-1 of the full inertia, not only its diagonal)."""
    veh = request.getfixturevalue(fixture)
    inner = nc.inner_model(veh)
    np.testing.assert_array_equal(inner.A, np.zeros((3, 3)))
    J = np.asarray(veh.inertia)
    np.testing.assert_allclose(inner.B @ J, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(inner.B, np.linalg.inv(J), rtol=1e-12)


def test_linear_model_predicts_small_deviation_response(asym_quad):
    """Eq. 4.4: for small Delta x, Delta f the non-linear plant follows Delta x_dot = A Delta x + B Delta f; the
    mismatch is second order (halving the deviation divides it by ~4)."""
    from scipy.linalg import expm

    veh = asym_quad
    yaw = 0.6
    f0 = nc.equilibrium_thrusts(veh)
    A, B = nc.hover_linearisation(veh, yaw=yaw)
    x_eq = hover_state(yaw)
    t_end, n = 0.5, 500
    d_x = np.array([0.01, -0.02, 0.01, 0.05, -0.03, 0.02, 0.02, -0.01, 0.03, 0.1, -0.05, 0.08])
    d_f = f0 * np.array([0.01, -0.02, 0.015, -0.005])
    # exact solution of the linear model with a constant input, via the augmented matrix exponential
    aug = np.zeros((12 + 4, 12 + 4))
    aug[:12, :12], aug[:12, 12:] = A, B
    mismatch = []
    for s in (1.0, 0.5):
        lin = (expm(aug * t_end) @ np.r_[s * d_x, s * d_f])[:12]
        nonlin = nc.integrate(veh, x_eq + s * d_x, np.tile(f0 + s * d_f, (n, 1)), t_end / n)[-1] - x_eq
        assert np.max(np.abs(nonlin - lin)) < 0.05 * np.max(np.abs(lin))
        mismatch.append(np.max(np.abs(nonlin - lin)))
    assert 3.0 < mismatch[0] / mismatch[1] < 5.0


def test_the_margins_frequency_response_is_python_controls():
    """loop_margins._frequency_response (one stacked solve) gives python-control's numbers."""
    import control

    from nrotor_core.loop_margins import _frequency_response

    rng = np.random.default_rng(3)
    A = 0.9 * np.eye(5) + 0.05 * rng.standard_normal((5, 5))
    B, C = rng.standard_normal((5, 1)), rng.standard_normal((1, 5))
    omega = np.logspace(-2, np.log10(np.pi / 0.01), 50)
    want = control.frequency_response(control.ss(A, B, C, np.zeros((1, 1)), 0.01), omega).complex.ravel()
    np.testing.assert_allclose(_frequency_response(A, B, C, omega, 0.01), want, rtol=1e-12)


def test_remembered_margins_are_those_computed_afresh_for_each_channel():
    """The margins cache (loop_margins._margins) gives every channel of a changed configuration the
    margins a fresh computation gives it: the changed x channel's new ones, the others' own."""
    from nrotor_core import loop_margins
    from nrotor_core.changes import apply_change

    p = nc.load_preset(Path(__file__).resolve().parent.parent / "presets" / "crazyflie2.yaml")
    q = apply_change(p, {"controller": {"pid": {"position": {"x": {"kp": 14.0}}}}})
    nc.analyse(p)  # remembered: every channel of p
    warm = nc.analyse(q)
    loop_margins._margin_cache.clear()
    fresh = nc.analyse(q)
    for name, ch in fresh.channels.items():
        got = warm.channels[name]
        assert (got.gain_margin, got.phase_margin_deg) == (ch.gain_margin, ch.phase_margin_deg), name
        np.testing.assert_array_equal(got.loop_response, ch.loop_response)
    x0 = nc.analyse(p).channels["x"]
    assert fresh.channels["x"].phase_margin_deg != x0.phase_margin_deg  # (the change moves the x loop's margin)
