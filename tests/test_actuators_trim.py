"""Actuators (sec. 2.5, eq. 2.16, 2.17) and the hover trim (sec. 4.1, 4.3.1, discussion 2.6.2 b)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.linalg import null_space

import nrotor_core as nc


def M_by_hand(vehicle):
    """Eq. 2.17 built from the rotor list, with (x_i, y_i) relative to the CoG (sec. 2.1)."""
    x = np.array([r.x for r in vehicle.rotors]) - vehicle.cog_offset[0]
    y = np.array([r.y for r in vehicle.rotors]) - vehicle.cog_offset[1]
    c = np.array([r.c for r in vehicle.rotors])
    return np.vstack([np.ones(vehicle.n_rotors), y, -x, c])


def hover_wrench(vehicle):
    return np.array([vehicle.mass * vehicle.gravity, 0.0, 0.0, 0.0])


def margin_of(f, lo, hi):
    """Smallest distance of any thrust to its lower or upper limit (sec. 4.3.1)."""
    return float(np.min(np.minimum(f - lo, hi - f)))


def limits(vehicle):
    lo = np.array([r.thrust_min * r.efficiency for r in vehicle.rotors])
    hi = np.array([r.thrust_max * r.efficiency for r in vehicle.rotors])
    return lo, hi


# ---------------------------------------------------------------- M_layout
def test_layout_matrix_rows_are_eq_2_17_relative_to_the_cog():
    """Eq. 2.17: rows [1 ... 1], [y_i], [-x_i], [c_i] with (x_i, y_i) = rotor position - CoG position."""
    rotors = (
        nc.Rotor(x=0.3, y=-0.1, c=-0.02, thrust_max=5.0),
        nc.Rotor(x=-0.2, y=-0.25, c=0.01, thrust_max=5.0),
        nc.Rotor(x=-0.1, y=0.3, c=-0.03, thrust_max=5.0),
        nc.Rotor(x=0.25, y=0.2, c=0.02, thrust_max=5.0),
        nc.Rotor(x=0.0, y=0.05, c=0.015, thrust_max=5.0),
    )
    veh = nc.Vehicle(mass=1.0, inertia=[0.01, 0.01, 0.02], rotors=rotors, cog_offset=(0.05, -0.02))
    expected = np.array(
        [
            [1.0, 1.0, 1.0, 1.0, 1.0],
            [-0.08, -0.23, 0.32, 0.22, 0.07],
            [-0.25, 0.25, 0.15, -0.20, 0.05],
            [-0.02, 0.01, -0.03, 0.02, 0.015],
        ]
    )
    np.testing.assert_allclose(nc.layout_matrix(veh), expected, atol=1e-15)


def test_layout_matrix_maps_thrusts_to_total_thrust_and_body_torques(asym_hexa):
    """Eq. 2.16: M f = [sum f, sum (r_i - r_CoG) x f_i e_z (x, y), sum c_i f_i]."""
    rng = np.random.default_rng(3)
    f = rng.uniform(0, 9, 6)
    cog = np.array([*asym_hexa.cog_offset, 0.0])
    torque = sum(
        np.cross(np.array([r.x, r.y, 0.0]) - cog, [0, 0, fi]) + [0, 0, r.c * fi]
        for r, fi in zip(asym_hexa.rotors, f, strict=False)
    )
    np.testing.assert_allclose(nc.layout_matrix(asym_hexa) @ f, np.r_[f.sum(), torque], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(nc.layout_matrix(asym_hexa), M_by_hand(asym_hexa), atol=1e-15)


@pytest.mark.parametrize("fixture", ["crazyflie", "quad_1500g", "hexa", "octo", "asym_quad", "asym_hexa", "smiley"])
def test_standard_layouts_have_rank_4(request, fixture):
    """Sec. 2.5, 2.6.5 b: quads, hexa and octo can set f_total, tau_x, tau_y, tau_z independently (rank M = 4)."""
    veh = request.getfixturevalue(fixture)
    M = M_by_hand(veh)
    assert np.linalg.matrix_rank(M) == 4
    rep = nc.actuation_report(veh)
    assert rep.rank == 4 and rep.full_rank
    assert rep.missing == ()
    s = np.linalg.svd(M, compute_uv=False)
    assert rep.condition_number == pytest.approx(s[0] / s[-1], rel=1e-9)


def test_all_rotors_on_the_x_axis_cannot_roll():
    """Eq. 2.17: with every y_i = 0 the tau_x row is zero, rank 3; the report names the missing roll torque."""
    rotors = (
        nc.Rotor(x=0.3, y=0.0, c=-0.01, thrust_max=5.0),
        nc.Rotor(x=0.1, y=0.0, c=0.01, thrust_max=5.0),
        nc.Rotor(x=-0.1, y=0.0, c=-0.01, thrust_max=5.0),
        nc.Rotor(x=-0.3, y=0.0, c=0.01, thrust_max=5.0),
    )
    rep = nc.actuation_report(nc.Vehicle(mass=1.0, inertia=[0.01, 0.01, 0.02], rotors=rotors))
    assert rep.rank == 3 and not rep.full_rank
    assert rep.condition_number == float("inf")
    assert len(rep.missing) == 1
    text = rep.missing[0]
    assert "tau_x" in text
    assert "tau_y" not in text and "tau_z" not in text and "f_total" not in text


def test_all_rotors_with_the_same_spin_tie_yaw_torque_to_total_thrust():
    """Eq. 2.17: with every c_i = c the tau_z row is c times the f_total row, rank 3; the report names both."""
    rotors = tuple(nc.Rotor(x=r.x, y=r.y, c=0.01, thrust_max=r.thrust_max) for r in nc.quad_x(0.2, 0.01, 5.0))
    rep = nc.actuation_report(nc.Vehicle(mass=1.0, inertia=[0.01, 0.01, 0.02], rotors=rotors))
    assert rep.rank == 3
    assert len(rep.missing) == 1
    text = rep.missing[0]
    assert "tau_z" in text and "f_total" in text
    assert "tau_x" not in text and "tau_y" not in text


def test_a_failed_rotor_drops_its_column_when_healthy_only(crazyflie):
    """Sec. 2.5 with efficiency 0: the failed rotor's column of M_layout is zero, a quad drops to rank 3."""
    damaged = crazyflie.with_rotor(1, efficiency=0.0)
    M = nc.layout_matrix(damaged, healthy_only=True)
    np.testing.assert_array_equal(M[:, 1], 0.0)
    np.testing.assert_allclose(np.delete(M, 1, axis=1), np.delete(M_by_hand(crazyflie), 1, axis=1), atol=1e-15)
    assert nc.actuation_report(damaged, healthy_only=True).rank == 3


# -------------------------------------------------------------------- trim
@pytest.mark.parametrize("fixture", ["crazyflie", "quad_1500g", "hexa", "octo", "asym_quad", "asym_hexa", "smiley"])
def test_trim_thrusts_solve_eq_4_1_within_limits(request, fixture):
    """Eq. 4.1: M_layout f = [m g, 0, 0, 0] to ~1e-12 relative, with every thrust inside its limits."""
    veh = request.getfixturevalue(fixture)
    f = nc.equilibrium_thrusts(veh)
    res = M_by_hand(veh) @ f - hover_wrench(veh)
    assert np.max(np.abs(res)) <= 1e-12 * veh.weight
    lo, hi = limits(veh)
    assert np.all(f >= lo) and np.all(f <= hi)
    t = nc.trim(veh)
    np.testing.assert_array_equal(t.thrusts, f)
    assert t.margin == pytest.approx(margin_of(f, lo, hi), abs=1e-12 * veh.weight)
    assert t.margin > 0


@pytest.mark.parametrize("fixture", ["crazyflie", "quad_1500g"])
def test_symmetric_quad_trim_is_mg_over_4_each(request, fixture):
    """Eq. 4.1 for a symmetric quad (unique solution, sec. 2.6.5 c): f_i = m g / 4."""
    veh = request.getfixturevalue(fixture)
    np.testing.assert_allclose(nc.equilibrium_thrusts(veh), np.full(4, veh.weight / 4), rtol=1e-12)


@pytest.mark.parametrize("fixture", ["crazyflie", "quad_1500g"])
def test_a_quad_trim_is_the_one_solution_of_eq_4_1_wherever_the_cog_is(request, fixture):
    """A quad-rotor's M_layout is square and invertible: eq. 4.1 has one solution, f = M^-1 [m g, 0, 0, 0],
    for every CoG offset that leaves it inside the limits (no choice left for a margin to make); an offset that
    pushes one rotor past its limit has no trim, and the message says why."""
    veh = request.getfixturevalue(fixture)
    arm = max(abs(r.x) for r in veh.rotors)
    lo, hi = limits(veh)
    for cog in [(0.0, 0.0), (0.2 * arm, 0.0), (0.0, -0.3 * arm), (0.1 * arm, 0.15 * arm)]:
        v = veh.replace(cog_offset=cog)
        expected = np.linalg.solve(M_by_hand(v), hover_wrench(v))
        t = nc.trim(v)
        np.testing.assert_allclose(t.thrusts, expected, rtol=1e-12, atol=1e-15 * v.weight)
        assert t.margin == pytest.approx(margin_of(expected, lo, hi), abs=1e-12 * v.weight)
    # far enough off centre that the rotors beside the CoG would need more than thrust_max
    beyond = [cog for cog in ((0.9 * arm, 0.9 * arm), (-0.95 * arm, 0.9 * arm))
              if np.any(np.linalg.solve(M_by_hand(veh.replace(cog_offset=cog)), hover_wrench(veh)) > hi)]  # fmt: skip
    assert beyond
    for cog in beyond:
        with pytest.raises(nc.TrimError, match="hover"):
            nc.trim(veh.replace(cog_offset=cog))


@pytest.mark.parametrize("fixture", ["hexa", "octo", "asym_hexa", "smiley"])
def test_trim_margin_is_at_least_that_of_any_other_feasible_trim(request, fixture):
    """Sec. 4.3.1: among all f with M f = [mg,0,0,0] inside the limits the trim keeps the largest distance to the
    limits. Compared with the pseudo-inverse solution, with random feasible trims spread over the whole feasible set
    (a hit-and-run walk in the null space of M), and with small null-space moves from the trim itself (the margin is
    concave in f, so no small move may improve an optimum)."""
    veh = request.getfixturevalue(fixture)
    M, w = M_by_hand(veh), hover_wrench(veh)
    lo, hi = limits(veh)
    t = nc.trim(veh)
    best = t.margin
    tol = 1e-9 * veh.weight
    f_pinv = np.linalg.pinv(M) @ w
    assert margin_of(f_pinv, lo, hi) <= best + tol
    N = null_space(M)
    assert N.shape[1] == veh.n_rotors - 4
    rng = np.random.default_rng(11)
    f = t.thrusts.copy()
    margins = []
    for _ in range(2000):
        d = N @ rng.normal(size=N.shape[1])
        # the segment f + s d, s in [s_lo, s_hi], that stays inside the limits
        with np.errstate(divide="ignore"):
            a, b = (lo - f) / d, (hi - f) / d
        s_lo, s_hi = np.max(np.minimum(a, b)), np.min(np.maximum(a, b))
        f = f + rng.uniform(s_lo, s_hi) * d
        assert np.max(np.abs(M @ f - w)) <= 1e-9 * veh.weight
        margins.append(margin_of(f, lo, hi))
    assert max(margins) <= best + tol
    assert min(margins) < 0.5 * best  # the walk really explored the feasible set
    span = hi - lo
    for scale in (1e-4, 1e-3, 1e-2):
        for _ in range(300):
            cand = t.thrusts + N @ rng.normal(size=N.shape[1]) * scale * np.min(span)
            assert margin_of(cand, lo, hi) <= best + tol


@pytest.mark.parametrize("fixture", ["smiley", "asym_hexa"])
def test_trim_margin_beats_a_poor_pseudo_inverse(request, fixture):
    """Sec. 4.3.1: the pseudo-inverse ignores the thrust limits; where it ends up close to (or beyond) a limit the
    max-margin trim is strictly better."""
    veh = request.getfixturevalue(fixture)
    M, w = M_by_hand(veh), hover_wrench(veh)
    lo, hi = limits(veh)
    f_pinv = np.linalg.pinv(M) @ w
    np.testing.assert_allclose(M @ f_pinv, w, atol=1e-12 * veh.weight)  # it is a trim, just a poor one
    pinv_margin = margin_of(f_pinv, lo, hi)
    assert nc.trim(veh).margin > pinv_margin + 0.1 * abs(pinv_margin) + 1e-3 * veh.weight


def test_too_heavy_vehicle_raises_trim_error_with_needed_and_available_thrust(crazyflie):
    """Eq. 4.1 needs sum f = m g <= sum thrust_max: a 100 g Crazyflie needs 0.981 N but has 4 x 0.15 = 0.6 N."""
    heavy = crazyflie.replace(mass=0.1)
    with pytest.raises(nc.TrimError) as err:
        nc.trim(heavy)
    assert isinstance(err.value, nc.NRotorError)
    numbers = [float(v) for v in re.findall(r"\d+(?:\.\d+)?(?:[eE][-+]?\d+)?", str(err.value))]
    assert any(abs(v - 0.1 * 9.81) <= 1e-3 * 0.981 for v in numbers), str(err.value)
    assert any(abs(v - 0.6) <= 1e-3 * 0.6 for v in numbers), str(err.value)
    with pytest.raises(nc.TrimError):
        nc.equilibrium_thrusts(heavy)


@pytest.mark.parametrize("fixture", ["crazyflie", "quad_1500g"])
def test_quad_cannot_hover_with_any_rotor_failed(request, fixture):
    """Discussion 2.6.2 b iii: with a rotor failed a quad has 3 thrusts for the 4 equations of eq. 4.1, which are
    inconsistent (least-squares residual > 0): no hover."""
    veh = request.getfixturevalue(fixture)
    cases = nc.single_failure_report(veh)
    assert [c.rotor for c in cases] == list(range(4))
    M, w = M_by_hand(veh), hover_wrench(veh)
    for c in cases:
        assert not c.can_hover
        assert not c.full_actuation
        assert c.reason
        A = np.delete(M, c.rotor, axis=1)
        f = np.linalg.lstsq(A, w, rcond=None)[0]
        assert np.linalg.norm(A @ f - w) > 1e-3 * veh.weight


def test_octo_hovers_with_any_single_rotor_failed(octo):
    """Discussion 2.6.2 b iii: the octo keeps a trim strictly inside the limits with any one rotor failed."""
    cases = nc.single_failure_report(octo)
    assert len(cases) == 8
    for c in cases:
        assert c.can_hover and c.full_actuation
        assert c.margin > 0
        damaged = octo.with_rotor(c.rotor, efficiency=0.0)
        t = nc.trim(damaged)
        assert t.thrusts[c.rotor] == 0.0
        M = M_by_hand(octo)
        assert np.max(np.abs(M @ t.thrusts - hover_wrench(octo))) <= 1e-12 * octo.weight
        healthy = np.arange(8) != c.rotor
        lo, hi = limits(octo)
        assert margin_of(t.thrusts[healthy], lo[healthy], hi[healthy]) == pytest.approx(c.margin, rel=1e-6)
        assert np.linalg.matrix_rank(M[:, healthy]) == 4


def test_smiley_octo_has_a_trim_and_failures_it_cannot_survive(smiley):
    """Figure 2.8 at 0.9 kg (discussion 2.6.2 b): a trim exists (eq. 4.1 within limits), but losing the 10 N rotor 8
    leaves 7 x 1 N = 7 N < m g = 8.83 N, so that failure is fatal; every survivable case has a valid trim."""
    t = nc.trim(smiley)
    M, w = M_by_hand(smiley), hover_wrench(smiley)
    assert np.max(np.abs(M @ t.thrusts - w)) <= 1e-12 * smiley.weight
    assert t.margin > 0
    cases = nc.single_failure_report(smiley)
    assert not cases[7].can_hover
    assert cases[7].margin is None
    assert sum(r.thrust_max for r in smiley.rotors[:7]) < smiley.weight
    assert any(not c.can_hover for c in cases)
    for c in cases:
        if c.can_hover:
            damaged = smiley.with_rotor(c.rotor, efficiency=0.0)
            f = nc.trim(damaged).thrusts
            assert f[c.rotor] == 0.0
            assert np.max(np.abs(M @ f - w)) <= 1e-12 * smiley.weight


def test_trim_with_damaged_rotor_commands_account_for_efficiency(octo):
    """Rotor efficiency: the produced trim thrusts solve eq. 4.1 within efficiency-scaled limits, commands = f / eff."""
    damaged = octo.with_rotor(2, efficiency=0.6).with_rotor(5, efficiency=0.8)
    t = nc.trim(damaged)
    eff = np.array([r.efficiency for r in damaged.rotors])
    np.testing.assert_allclose(t.commands * eff, t.thrusts, rtol=1e-12)
    assert np.max(np.abs(M_by_hand(damaged) @ t.thrusts - hover_wrench(damaged))) <= 1e-12 * damaged.weight
    lo, hi = limits(damaged)
    assert np.all(t.thrusts >= lo - 1e-12) and np.all(t.thrusts <= hi + 1e-12)
