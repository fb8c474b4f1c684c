"""The allocation explorer (discussion points 2.6.5 a-c, sec. 4.3.1) against eq. 2.17 and linear algebra.

Every reported solution must satisfy ``M_layout f = w`` (eq. 2.17) within the limits; the
null-space basis must span every difference of solutions; the thrust ranges and the
margin must be the extremes (checked by feasibility programmes written here); the
pseudo-inverse must be the least-norm solution; a symmetric quad's closed form must be the
matrix inverse; where nothing within the limits works, the nearest actuation must be the
one the layout's physics allows.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.optimize import linprog

import nrotor_core as nc
from nrotor_core.explore import explore_allocation, figure_2_8_letters, hover_wrench

PRESETS_DIR = Path(__file__).resolve().parent.parent / "presets"
SHIPPED = ["crazyflie2", "crazyflie2_plus", "hexa_x", "octo_x", "coaxial_y6", "smiley_octo", "quad_1500g"]


def vehicle(name):
    return nc.load_preset(PRESETS_DIR / f"{name}.yaml", flyable=False).vehicle


def layout(v):
    """Eq. 2.17 from the rotor positions about the CoG, written out here."""
    arms = np.array([[r.x - v.cog_offset[0], r.y - v.cog_offset[1]] for r in v.rotors])
    return np.vstack([np.ones(len(v.rotors)), arms[:, 1], -arms[:, 0], [r.c for r in v.rotors]])


def limits(v):
    return (np.array([r.efficiency * r.thrust_min for r in v.rotors]),
            np.array([r.efficiency * r.thrust_max for r in v.rotors]))  # fmt: skip


def feasible(M, w, lo, hi, fix=None):
    """Whether some lo <= f <= hi gives M f = w (with ``fix = (i, value)``: and f_i = value)."""
    bounds = list(zip(lo, hi, strict=True))
    if fix is not None:
        bounds[fix[0]] = (fix[1], fix[1])
    return linprog(np.zeros(M.shape[1]), A_eq=M, b_eq=w, bounds=bounds, method="highs").status == 0


def check_solution(f, M, w, lo, hi, tol=1e-9):
    np.testing.assert_allclose(M @ f, w, atol=tol * max(1.0, np.max(np.abs(w))))
    assert np.all(f >= lo - tol) and np.all(f <= hi + tol), (f, lo, hi)


@pytest.mark.parametrize("name", SHIPPED)
def test_the_null_basis_spans_the_solution_set_at_hover(name):
    v = vehicle(name)
    M = layout(v)
    r = explore_allocation(v)
    np.testing.assert_allclose(r.matrix, M, atol=1e-15)
    k = v.n_rotors - np.linalg.matrix_rank(M)
    assert r.null_dimension == k and r.null_basis.shape == (v.n_rotors, k)
    np.testing.assert_allclose(M @ r.null_basis, 0.0, atol=1e-12)
    np.testing.assert_allclose(r.null_basis.T @ r.null_basis, np.eye(k), atol=1e-12)  # orthonormal
    # any two solutions differ by a null vector: the basis spans the differences
    w = hover_wrench(v)
    rng = np.random.default_rng(7)
    for _ in range(5):
        y = rng.standard_normal(k)
        np.testing.assert_allclose(M @ (r.max_margin + r.null_basis @ y), w, atol=1e-9)
    d = r.max_margin - r.pseudo_inverse
    np.testing.assert_allclose(r.null_basis @ (r.null_basis.T @ d), d, atol=1e-9)


@pytest.mark.parametrize("name", SHIPPED)
def test_every_reported_solution_gives_the_actuation_within_the_limits(name):
    v = vehicle(name)
    M, (lo, hi) = layout(v), limits(v)
    w = hover_wrench(v)
    r = explore_allocation(v)
    assert r.feasible and r.exact
    check_solution(r.max_margin, M, w, lo, hi)
    # the max-margin choice at hover is the trim of eq. 4.1 (sec. 4.3.1)
    t = nc.trim(v)
    np.testing.assert_allclose(r.max_margin, t.thrusts, atol=1e-12)
    assert r.margin == pytest.approx(t.margin, abs=1e-12)


@pytest.mark.parametrize("name", ["crazyflie2", "hexa_x", "smiley_octo"])
def test_the_thrust_ranges_are_the_extremes_of_the_feasible_set(name):
    v = vehicle(name)
    M, (lo, hi) = layout(v), limits(v)
    w = hover_wrench(v)
    r = explore_allocation(v)
    step = 1e-4 * v.weight  # well above HiGHS's feasibility tolerance (1e-7)
    for i, (a, b) in enumerate(r.thrust_range):
        assert a <= r.max_margin[i] + 1e-12 and r.max_margin[i] <= b + 1e-12
        assert feasible(M, w, lo, hi, (i, a)) and feasible(M, w, lo, hi, (i, b))  # reached
        assert a - step < lo[i] or not feasible(M, w, lo, hi, (i, a - step))  # and not beyond
        assert b + step > hi[i] or not feasible(M, w, lo, hi, (i, b + step))


def test_a_quad_has_one_solution_so_its_range_is_a_point():
    v = vehicle("crazyflie2")
    r = explore_allocation(v)
    assert r.null_dimension == 0
    np.testing.assert_allclose(r.thrust_range[:, 0], r.thrust_range[:, 1], atol=1e-12)
    np.testing.assert_allclose(r.thrust_range[:, 0], v.weight / 4, rtol=1e-12)


@pytest.mark.parametrize("wrench", [(20.0, 0.3, -0.2, 0.05), (15.0, 0.0, 0.0, 0.2), (40.0, -0.5, 0.5, 0.0)])
def test_the_max_margin_solution_of_any_actuation_has_the_largest_margin(wrench):
    v = vehicle("hexa_x")
    M, (lo, hi) = layout(v), limits(v)
    w = np.array(wrench)
    r = explore_allocation(v, w)
    assert r.feasible
    check_solution(r.max_margin, M, w, lo, hi)
    gaps = np.minimum(r.max_margin - lo, hi - r.max_margin)
    assert r.margin == pytest.approx(np.min(gaps), abs=1e-9)
    assert set(r.limiting_rotors) == {i + 1 for i in np.flatnonzero(gaps <= r.margin + 1e-7)}
    # no solution keeps every rotor further from its limits
    m = r.margin + 1e-6
    assert not feasible(M, w, lo + m, hi - m)


@pytest.mark.parametrize("name", SHIPPED)
def test_the_pseudo_inverse_is_the_least_norm_solution_and_its_violations_are_named(name):
    v = vehicle(name)
    M, (lo, hi) = layout(v), limits(v)
    w = hover_wrench(v)
    r = explore_allocation(v)
    least_norm = np.linalg.lstsq(M, w, rcond=None)[0]
    np.testing.assert_allclose(r.pseudo_inverse, least_norm, atol=1e-12)
    np.testing.assert_allclose(r.null_basis.T @ r.pseudo_inverse, 0.0, atol=1e-12)  # orthogonal to the null space
    tol = 1e-9 * v.weight
    want = {
        (i + 1, "max" if f > hi[i] else "min") for i, f in enumerate(least_norm) if f > hi[i] + tol or f < lo[i] - tol
    }
    assert {(x.rotor, x.side) for x in r.pseudo_inverse_violations} == want


def test_on_the_smiley_octo_the_pseudo_inverse_overloads_the_eyes_while_the_max_margin_choice_fits():
    """Sec. 4.3.1: the pseudo-inverse is not the one to take for N >= 5. On Figure 2.8's octo it asks
    rotors 1 and 2 (1 N each) for more than they give, and too little of the 10 N rotor 8."""
    v = vehicle("smiley_octo")
    lo, hi = limits(v)
    r = explore_allocation(v)
    over = {x.rotor for x in r.pseudo_inverse_violations if x.side == "max"}
    assert {1, 2} <= over
    for x in r.pseudo_inverse_violations:
        assert x.thrust > hi[x.rotor - 1] and x.by == pytest.approx(x.thrust - hi[x.rotor - 1])
    assert r.margin > 0 and np.all(r.max_margin > lo) and np.all(r.max_margin < hi)
    assert r.max_margin[7] > 4 * r.pseudo_inverse[7] / 2  # the big rotor carries the weight


def test_no_solution_within_the_limits_gives_the_nearest_attainable_actuation():
    """The Crazyflie asked for 0.01 N m of yaw at 0.3 N: with tau_x = tau_y = 0 the most yaw torque is both
    c > 0 rotors at 0.15 N (the others at 0), c (0.15 + 0.15) = 0.0018 N m, and that is f_total = 0.3 N."""
    v = vehicle("crazyflie2")
    c = max(r.c for r in v.rotors)
    r = explore_allocation(v, [0.3, 0.0, 0.0, 0.01])
    assert r.exact and not r.feasible and r.max_margin is None and r.thrust_range is None
    lo, hi = limits(v)
    assert np.all(r.nearest >= lo - 1e-12) and np.all(r.nearest <= hi + 1e-12)
    np.testing.assert_allclose(r.attainable, layout(v) @ r.nearest, atol=1e-15)
    np.testing.assert_allclose(r.attainable, [0.3, 0.0, 0.0, c * 0.3], atol=1e-9)
    np.testing.assert_allclose(r.shortfall, [0.0, 0.0, 0.0, 0.01 - c * 0.3], atol=1e-9)
    assert "none within the rotors' limits" in r.reason and "tau_z" in r.reason
    # the pseudo-inverse (eq. 2.17 inverted) asks for negative thrusts: named
    assert any(x.side == "min" for x in r.pseudo_inverse_violations)


def test_an_actuation_outside_the_range_of_M_layout_has_no_solution_at_all():
    """Four rotors with c = 0 (rank 3): no thrusts give a yaw torque, within limits or not (2.6.5 b)."""
    rotors = [
        nc.Rotor(x=x, y=y, c=0.0, thrust_max=4.0) for x, y in ((0.1, -0.1), (-0.1, -0.1), (-0.1, 0.1), (0.1, 0.1))
    ]
    v = nc.Vehicle(mass=0.5, inertia=[0.004, 0.004, 0.007], rotors=tuple(rotors))
    r = explore_allocation(v, [v.weight, 0.0, 0.0, 0.05])
    assert r.rank == 3 and r.null_dimension == 1 and not r.exact and not r.feasible
    assert "rank 3" in r.reason and "yaw" in r.reason
    np.testing.assert_allclose(r.attainable[3], 0.0, atol=1e-15)  # nothing of the yaw torque
    np.testing.assert_allclose(r.attainable[:3], [v.weight, 0.0, 0.0], atol=1e-9)  # the rest is met
    hover = explore_allocation(v)  # hover itself needs no yaw torque: fine
    assert hover.exact and hover.feasible


def test_a_symmetric_quads_closed_form_is_the_inverse_of_M_layout_2_6_5_c():
    """x quad, |x_i| = |y_i| = a, |c_i| = c: f_i = (f_total + tau_x / y_i - tau_y / x_i + tau_z / c_i) / 4."""
    v = vehicle("crazyflie2")
    M = layout(v)
    w = np.array([0.3, 1e-3, -2e-3, 5e-4])
    r = explore_allocation(v, w)
    assert r.symmetric_quad
    np.testing.assert_allclose(r.closed_form_inverse, np.linalg.inv(M), rtol=1e-12)
    hand = [(w[0] + w[1] / ro.y - w[2] / ro.x + w[3] / ro.c) / 4 for ro in v.rotors]
    np.testing.assert_allclose(r.closed_form, hand, rtol=1e-12)
    np.testing.assert_allclose(r.closed_form, np.linalg.solve(M, w), rtol=1e-12)


def test_a_plus_quad_is_symmetric_too_and_a_hexa_or_a_cog_offset_is_not():
    plus = vehicle("crazyflie2_plus")
    r = explore_allocation(plus)
    assert r.symmetric_quad
    np.testing.assert_allclose(r.closed_form_inverse, np.linalg.inv(layout(plus)), rtol=1e-12, atol=1e-12)
    assert not explore_allocation(vehicle("hexa_x")).symmetric_quad
    shifted = vehicle("crazyflie2").replace(cog_offset=(0.005, 0.0))  # rows no longer orthogonal
    assert not explore_allocation(shifted).symmetric_quad


def test_a_failed_rotor_gives_nothing_and_the_pseudo_inverse_still_asks_it():
    v = vehicle("hexa_x").with_rotor(0, efficiency=0.0)
    M, (lo, hi) = layout(v), limits(v)
    r = explore_allocation(v)
    assert r.feasible and r.max_margin[0] == pytest.approx(0.0, abs=1e-12)
    check_solution(r.max_margin, M, hover_wrench(v), lo, hi)
    assert any(x.rotor == 1 and x.side == "max" for x in r.pseudo_inverse_violations)  # a limit of 0 N
    assert r.thrust_range[0] == pytest.approx([0.0, 0.0], abs=1e-12)


def test_bad_actuations_are_refused_with_the_field():
    v = vehicle("crazyflie2")
    for bad in ([0.3, 0.0, 0.0], [math.nan, 0.0, 0.0, 0.0], [0.3, math.inf, 0.0, 0.0]):
        with pytest.raises(nc.PresetError, match="--wrench"):
            explore_allocation(v, bad)


def test_the_report_is_plain_json_data():
    for name in ("smiley_octo", "crazyflie2"):
        json.dumps(explore_allocation(vehicle(name)).to_dict(), allow_nan=False)
    json.dumps(explore_allocation(vehicle("crazyflie2"), [0.3, 0, 0, 0.01]).to_dict(), allow_nan=False)


# ------------------------------------------------------------ Figure 2.8's letters
def test_the_smiley_octos_letters_are_the_presets_positions():
    """Figure 2.8 leaves a, b, c, d open: a is rotors 1 and 2's y, b rotor 2's x, (c, d) each other rotor's (x, y)."""
    rotors = yaml.safe_load((PRESETS_DIR / "smiley_octo.yaml").read_text())["vehicle"]["rotors"]
    letters = figure_2_8_letters(vehicle("smiley_octo"))
    assert letters["a"] == rotors[0]["y"] == rotors[1]["y"]
    assert letters["b"] == rotors[1]["x"]
    assert letters["c"] == [r["x"] for r in rotors[2:]] and letters["d"] == [r["y"] for r in rotors[2:]]
    assert [row["rotor"] for row in letters["rotors"]] == list(range(1, 9))
    assert letters["rotors"][0]["x_letter"] == "0.2" and letters["rotors"][1]["x_letter"] == "b"
    mouth = letters["mouth"]  # rotors 3-7 on one circle about the centre
    for r in rotors[2:7]:
        assert math.hypot(r["x"], r["y"]) == pytest.approx(mouth["radius"], rel=1e-3)
    # the generator's values (nrotor_core.layouts.smiley_octo): the preset rounds them to 0.1 mm
    assert figure_2_8_letters(nc.Vehicle(mass=0.9, inertia=[0.02, 0.02, 0.035], rotors=nc.smiley_octo()))["a"] == 0.15


def test_other_layouts_have_no_letters():
    assert figure_2_8_letters(vehicle("octo_x")) is None
    assert figure_2_8_letters(vehicle("crazyflie2")) is None
    smiley = vehicle("smiley_octo")
    assert figure_2_8_letters(smiley.with_rotor(1, y=0.1)) is None  # rotors 1 and 2 no longer share a
    assert figure_2_8_letters(smiley.with_rotor(2, c=-0.015)) is None  # another handedness
