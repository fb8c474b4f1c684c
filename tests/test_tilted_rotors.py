"""Tilted thrust directions (issue 14, discussion 2.6.4 d): the physics, trim, linearisation,
allocation and the full-wrench controller against the equations with each thrust ``f_i d_i``
at ``r_i`` and each drag torque ``c_i f_i d_i``, computed here by hand from the rotor list.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

import nrotor_core as nc
from nrotor_core import actuators
from nrotor_core.config.controller import ControllerConfig
from nrotor_core.config.scenario import scenario_from_dict
from nrotor_core.config.vehicle import tilt_direction
from nrotor_core.control import allocation as al
from nrotor_core.control.pack import controller_arrays
from nrotor_core.dynamics import body_force
from nrotor_core.kernels import control as kc
from nrotor_core.kernels import plant as kp
from nrotor_core.linearisation import wrench_model
from nrotor_core.rotation import rotation_matrix

PRESETS = Path(__file__).resolve().parent.parent / "presets"


def load(name):
    return nc.load_preset(PRESETS / f"{name}.yaml")


def with_type(preset, kind):
    return preset.replace(controller=dataclasses.replace(preset.controller, type=kind))


def wrench_by_hand(vehicle, f):
    """Body force sum f_i d_i and torque sum r_i x (f_i d_i) + c_i f_i d_i about the CoG (eq. 2.4, 2.8 generalised)."""
    d = np.array([r.direction for r in vehicle.rotors], dtype=float)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    r = np.array([[rot.x - vehicle.cog_offset[0], rot.y - vehicle.cog_offset[1], 0.0] for rot in vehicle.rotors])
    c = np.array([rot.c for rot in vehicle.rotors])
    force = (f[:, None] * d).sum(axis=0)
    torque = (np.cross(r, f[:, None] * d) + (c * f)[:, None] * d).sum(axis=0)
    return np.concatenate([force, torque])


@pytest.fixture(scope="module")
def tilted():
    return load("hexa_tilted").vehicle


@pytest.fixture(scope="module")
def random_tilted():
    """Seven rotors at odd places with odd tilts, a CoG offset and a full inertia (a seed whose tilts
    leave a flat hover within the limits: most random tilts leave a sideways force)."""
    rng = np.random.default_rng(2)
    rotors = []
    for k in range(7):
        ang = 2 * math.pi * k / 7 + 0.2 * rng.standard_normal()
        d = tilt_direction(0.4 * rng.standard_normal(), 0.4 * rng.standard_normal())
        rotors.append(nc.Rotor(x=0.3 * math.cos(ang), y=0.25 * math.sin(ang), c=(-1) ** k * 0.015, thrust_max=8.0,
                               direction=d))  # fmt: skip
    J = [[0.05, 0.002, -0.001], [0.002, 0.06, 0.0015], [-0.001, 0.0015, 0.09]]
    return nc.Vehicle(mass=2.0, inertia=J, rotors=tuple(rotors), cog_offset=(0.02, -0.015), body_drag=(0.1, 0.2, 0.3))


# --------------------------------------------------------------- the format
def test_direction_is_validated_with_its_field_path():
    base = nc.Rotor(x=0.1, y=0.1, c=0.01, thrust_max=1.0)
    veh = nc.Vehicle(mass=0.5, inertia=[0.01, 0.01, 0.02], rotors=(base,) * 4)
    for bad, says in (([0.0, 0.0, 0.0], "zero vector"), ([0.0, 1.5, 0.5], "[-1, 1]"), ([0.0, 1.0], "3 numbers"),
                      ([0.0, float("nan"), 1.0], "finite")):  # fmt: skip
        with pytest.raises(nc.PresetError) as info:
            veh.with_rotor(2, direction=bad)
        assert info.value.path.startswith("vehicle.rotors[2].direction") and says in str(info.value), str(info.value)


def test_direction_is_normalised_once_and_round_trips_through_a_preset(tmp_path):
    veh = load("hexa_x").vehicle.with_rotor(0, direction=[0.0, 0.17, 0.98])
    d = np.array(veh.rotors[0].direction)
    assert np.linalg.norm(d) == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(d, np.array([0.0, 0.17, 0.98]) / math.hypot(0.17, 0.98), rtol=1e-15)
    again = veh.with_rotor(0, direction=veh.rotors[0].direction)
    assert again.rotors[0].direction == veh.rotors[0].direction  # normalising a unit vector changes nothing
    p = load("hexa_x").replace(vehicle=veh)
    back = nc.parse_preset(nc.dump_preset(p))
    assert back.vehicle == veh and back.vehicle.rotors[0].direction == veh.rotors[0].direction
    # the script's rotors keep the format as it was: no direction written for +z
    assert "direction" not in load("hexa_x").vehicle.to_dict()["rotors"][0]
    assert not load("hexa_x").vehicle.tilted and veh.tilted


def test_tilt_direction_turns_z_about_x_then_y():
    a, b = 0.3, -0.2
    Rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    Ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    np.testing.assert_allclose(tilt_direction(a, b), Ry @ Rx @ [0.0, 0.0, 1.0], atol=1e-15)


# --------------------------------------------------------- eq. 2.4, 2.8, 2.16
def test_wrench_matrix_is_the_force_and_torque_of_each_thrust(random_tilted):
    rng = np.random.default_rng(1)
    W = actuators.wrench_matrix(random_tilted)
    assert W.shape == (6, random_tilted.n_rotors)
    for _ in range(5):
        f = rng.uniform(0.0, 8.0, random_tilted.n_rotors)
        np.testing.assert_allclose(W @ f, wrench_by_hand(random_tilted, f), rtol=1e-13, atol=1e-13)
    # M_layout: the thrust along z^(B) and the torques, rows 3-6
    np.testing.assert_array_equal(nc.layout_matrix(random_tilted), W[2:6])


UNTILTED = [p for p in sorted(PRESETS.glob("*.yaml")) if not nc.load_preset(p).vehicle.tilted]


def test_the_shipped_presets_include_tilted_and_untilted_ones():
    assert len(UNTILTED) >= 10 and {"hexa_tilted", "demo_hexa_tilted_hover"}.isdisjoint(p.stem for p in UNTILTED)


@pytest.mark.parametrize("path", UNTILTED, ids=[p.stem for p in UNTILTED])
def test_untilted_wrench_matrix_is_eq_2_17_under_two_zero_rows(path):
    v = nc.load_preset(path).vehicle
    W = actuators.wrench_matrix(v)
    np.testing.assert_array_equal(W[:2], 0.0)
    np.testing.assert_array_equal(W[2:], nc.layout_matrix(v))
    # and the kernel's rotor table carries eq. 2.16's column [0, 0, 1, y, -x, c] as those very numbers
    rotors = v.plant_arrays()[3]
    np.testing.assert_array_equal(rotors[:, kp.R_DX : kp.R_KZ + 1],
                                  np.column_stack([np.zeros((v.n_rotors, 2)), np.ones(v.n_rotors),
                                                   rotors[:, kp.R_Y], -rotors[:, kp.R_X], rotors[:, kp.R_C]]))  # fmt: skip


def test_plant_wrench_of_untilted_rotors_is_eq_2_16_operation_for_operation(crazyflie):
    """The kernel's generalised wrench gives, for rotors along +z, eq. 2.16 summed in the old order, bit for bit."""
    _b, _J, _Ji, rotors = crazyflie.plant_arrays()
    rng = np.random.default_rng(3)
    for _ in range(20):
        motor, target = rng.uniform(0, 0.15, 4), rng.uniform(0, 0.15, 4)
        decay = float(rng.uniform())
        fx, fy, fz, tx, ty, tz = kp.wrench(motor, decay, target, rotors)
        f_total = tau_x = tau_y = tau_z = 0.0
        for i in range(4):
            f = rotors[i, kp.R_EFF] * (target[i] + (motor[i] - target[i]) * decay)
            f_total += f
            tau_x += f * rotors[i, kp.R_Y]
            tau_y -= f * rotors[i, kp.R_X]
            tau_z += f * rotors[i, kp.R_C]
        assert (fx, fy) == (0.0, 0.0)
        assert (fz, tx, ty, tz) == (f_total, tau_x, tau_y, tau_z)


def test_plant_kernel_matches_eq_2_15_with_tilted_rotors(random_tilted):
    """The quaternion plant (Numba) and eq. 2.15 on Euler angles (dynamics.state_derivative): the same
    tilted physics, so RK4 of either gives the same trajectory away from pitch 90 deg."""
    v = random_tilted
    f0 = nc.trim(v).thrusts
    rng = np.random.default_rng(5)
    K, dt = 400, 1e-3
    cmds = np.clip(f0 * (1 + 0.3 * rng.standard_normal((K, v.n_rotors))), 0.0, 8.0)
    s0 = np.array([0, 0, 1, 0.5, -0.3, 0.2, 0.1, -0.2, 0.3, 0.5, -0.4, 0.3])
    traj = nc.integrate(v, s0, cmds, dt)
    x = s0.copy()
    for k in range(K):
        f = cmds[k]
        k1 = nc.state_derivative(v, x, f)
        k2 = nc.state_derivative(v, x + 0.5 * dt * k1, f)
        k3 = nc.state_derivative(v, x + 0.5 * dt * k2, f)
        k4 = nc.state_derivative(v, x + dt * k3, f)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(x, traj[-1], rtol=0, atol=1e-8)


def test_state_derivative_is_newton_and_euler_with_the_tilted_wrench(random_tilted):
    v = random_tilted
    rng = np.random.default_rng(11)
    f = rng.uniform(0, 8, v.n_rotors)
    s = np.array([0.1, 0.2, 1.0, 0.4, -0.5, 0.3, 0.2, -0.1, 0.5, 0.0, 0.0, 0.0])  # at rest in rotation
    d = nc.state_derivative(v, s, f)
    w = wrench_by_hand(v, f)
    R = rotation_matrix(s[6:9])
    vb = R.T @ s[3:6]
    drag = -np.asarray(v.body_drag) * vb * np.abs(vb)
    np.testing.assert_allclose(d[3:6], (R @ (w[:3] + drag)) / v.mass - [0, 0, v.gravity], rtol=1e-12, atol=1e-12)
    # no body rates: omega_dot = J^-1 tau and psi_ddot = T^-1 omega_dot (eq. 2.14 with psi_dot = 0)
    omega_dot = np.linalg.solve(v.inertia, w[3:])
    np.testing.assert_allclose(d[9:12], nc.euler_rate_matrix_inv(s[6:9]) @ omega_dot, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(body_force(v, f), w[:3], rtol=1e-13)
    np.testing.assert_allclose(nc.body_torques(v, f), w[3:], rtol=1e-13, atol=1e-15)


# ------------------------------------------------------------------ rank 6
def test_hexa_tilted_is_fully_actuated_and_hexa_x_misses_the_sideways_force(tilted):
    rep = nc.actuation_report(tilted)
    assert rep.tilted and rep.wrench_rank == 6 and rep.fully_actuated and rep.wrench_missing == ()
    assert rep.full_rank  # its four cascade actuators too
    assert np.isfinite(rep.wrench_condition_number) and np.isfinite(rep.wrench_scaled_condition_number)
    flat = nc.actuation_report(load("hexa_x").vehicle)
    assert flat.wrench_rank == 4 and not flat.fully_actuated
    assert flat.wrench_missing == ("no body x force f_x: every thrust combination gives zero",
                                   "no body y force f_y: every thrust combination gives zero")  # fmt: skip


def test_scaled_condition_number_of_m_wrench_does_not_depend_on_the_size(tilted):
    big = tilted.replace(rotors=tuple(dataclasses.replace(r, x=10 * r.x, y=10 * r.y, c=10 * r.c)
                                      for r in tilted.rotors))  # fmt: skip
    a, b = nc.actuation_report(tilted), nc.actuation_report(big)
    assert b.wrench_scaled_condition_number == pytest.approx(a.wrench_scaled_condition_number, rel=1e-9)
    assert b.wrench_condition_number != pytest.approx(a.wrench_condition_number, rel=1e-3)


def test_parallel_tilts_tie_the_sideways_force_to_the_thrust():
    """Every rotor tilted the same way: the force is always along d, so f_x = tan(a) f_z for every thrust."""
    a = 0.2
    d = tilt_direction(0.0, a)
    rotors = tuple(nc.Rotor(x=sx * 0.1, y=sy * 0.1, c=c, thrust_max=4.0, direction=d)
                   for sx, sy, c in ((1, -1, -0.01), (-1, -1, 0.01), (-1, 1, -0.01), (1, 1, 0.01)))  # fmt: skip
    v = nc.Vehicle(mass=0.5, inertia=[0.004, 0.004, 0.007], rotors=rotors)
    rep = nc.actuation_report(v)
    assert rep.wrench_rank == 4
    text = " ".join(rep.wrench_missing)
    assert "no body y force f_y" in text and "f_x" in text and "f_z" in text
    # no flat hover: the trim says the vehicle would hover tilted by the rotors' own tilt
    with pytest.raises(nc.TrimError) as info:
        nc.trim(v)
    msg = str(info.value)
    assert "no flat hover" in msg
    tilt = float(msg.split("about ")[1].split(" deg")[0])
    assert tilt == pytest.approx(math.degrees(a), abs=0.05)


# -------------------------------------------------------------------- trim
def test_tilted_trim_holds_the_flat_hover_with_the_largest_margin(random_tilted):
    v = random_tilted
    t = nc.trim(v)
    lo, hi = v.thrust_min, v.thrust_max
    w = wrench_by_hand(v, t.thrusts)
    np.testing.assert_allclose(w, [0, 0, v.weight, 0, 0, 0], atol=1e-9 * v.weight)
    assert np.all(t.thrusts >= lo - 1e-12) and np.all(t.thrusts <= hi + 1e-12)
    # no thrusts hold it with a larger margin: the linear programme of sec. 4.3.1, set up here
    W = actuators.wrench_matrix(v)
    n = v.n_rotors
    A_ub = np.vstack([np.hstack([-np.eye(n), np.ones((n, 1))]), np.hstack([np.eye(n), np.ones((n, 1))])])
    b_ub = np.concatenate([-lo, hi])
    U, s, _ = np.linalg.svd(W, full_matrices=False)
    r = int(np.sum(s > 1e-10 * s[0]))
    res = linprog(np.r_[np.zeros(n), -1.0], A_ub=A_ub, b_ub=b_ub,
                  A_eq=np.hstack([U[:, :r].T @ W, np.zeros((r, 1))]), b_eq=U[:, :r].T @ [0, 0, v.weight, 0, 0, 0],
                  bounds=[(None, None)] * n + [(0, None)], method="highs")  # fmt: skip
    assert res.status == 0 and t.margin == pytest.approx(res.x[-1], rel=1e-7)


def test_tilted_hexa_needs_more_thrust_by_the_cosine_of_its_tilt(tilted):
    t = nc.trim(tilted)
    d_z = np.array([r.direction[2] for r in tilted.rotors])
    assert t.thrusts @ d_z == pytest.approx(tilted.weight, rel=1e-12)
    assert t.thrusts.sum() == pytest.approx(tilted.weight / math.cos(math.radians(30)), rel=1e-5)


def test_tilted_torque_ranges_keep_the_sideways_force_zero(tilted):
    W = actuators.wrench_matrix(tilted)
    ranges = nc.torque_ranges(tilted)
    for k, name in enumerate(("tau_x", "tau_y", "tau_z")):
        lo, hi = ranges[name]
        assert lo < 0 < hi
        # reach it again here: maximise that torque with f_x = f_y = 0, f_z = m g, other torques 0
        rows = [r for r in range(6) if r != 3 + k]
        b = np.array([tilted.weight if r == 2 else 0.0 for r in rows])
        res = linprog(-W[3 + k], A_eq=W[rows], b_eq=b, bounds=list(zip(tilted.thrust_min, tilted.thrust_max, strict=False)),
                      method="highs")  # fmt: skip
        assert hi == pytest.approx(-res.fun, rel=1e-7)


# ---------------------------------------------------------- linearisation
@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_tilted_linearisation_is_the_finite_difference_of_eq_2_15(tilted, yaw):
    f0 = nc.trim(tilted).thrusts
    x0 = np.zeros(12)
    x0[2], x0[8] = 1.0, yaw
    A, B = nc.hover_linearisation(tilted, yaw)
    h = 1e-6
    A_fd = np.column_stack([(nc.state_derivative(tilted, x0 + h * e, f0) - nc.state_derivative(tilted, x0 - h * e, f0))
                            / (2 * h) for e in np.eye(12)])  # fmt: skip
    B_fd = np.column_stack([(nc.state_derivative(tilted, x0, f0 + h * e) - nc.state_derivative(tilted, x0, f0 - h * e))
                            / (2 * h) for e in np.eye(tilted.n_rotors)])  # fmt: skip
    np.testing.assert_allclose(A, A_fd, atol=1e-7)
    np.testing.assert_allclose(B, B_fd, atol=1e-7)
    assert np.abs(B[3:5]).max() > 0.1  # the thrusts push sideways (eq. A.13 generalised)


@pytest.mark.parametrize("name", ["hexa_tilted", "hexa_x"])
def test_wrench_model_times_m_wrench_is_b_hover(name):
    v = load(name).vehicle
    lm = wrench_model(v, 0.4)
    _, B = nc.hover_linearisation(v, 0.4)
    np.testing.assert_allclose(lm.B @ actuators.wrench_matrix(v), B, atol=1e-12)


# -------------------------------------------------------------- allocation
def test_tilted_allocation_gives_the_asked_wrench_exactly(tilted):
    W = actuators.wrench_matrix(tilted)
    for side, f_total, tau in (((1.5, -2.0), 25.0, (0.3, -0.2, 0.4)), ((0.0, 0.0), 22.0, (0.0, 0.5, -0.3))):
        cmd = al.allocate(tilted, f_total, tau, side)
        np.testing.assert_allclose(W @ cmd, [*side, f_total, *tau], atol=1e-10)
    # without a sideways request (the cascade) a rank-6 layout makes none
    cmd = al.allocate(tilted, 24.0, (0.2, 0.1, -0.1))
    np.testing.assert_allclose((W @ cmd)[:2], 0.0, atol=1e-10)


def test_tilted_torque_columns_have_the_least_sideways_force(random_tilted):
    """Rank 4 in [f_z, tau], sideways force not cancellable: among all columns that give a unit torque alone
    (in M_layout's rows), the allocation's has the least |(f_x, f_y)|."""
    v = random_tilted.replace(rotors=random_tilted.rotors[:5])
    P, S = al.tilted_directions(v)
    W = actuators.wrench_matrix(v)
    M4, L = W[2:6], W[:2]
    np.testing.assert_allclose(M4 @ P, np.eye(4)[:, 1:], atol=1e-12)
    Z = np.linalg.svd(M4)[2][4:].T
    rng = np.random.default_rng(2)
    for k in range(3):
        best = np.linalg.norm(L @ P[:, k])
        for _ in range(50):
            other = P[:, k] + Z @ rng.standard_normal(Z.shape[1])
            assert np.linalg.norm(L @ other) >= best - 1e-12
    np.testing.assert_allclose(M4 @ S, 0.0, atol=1e-12)


def test_side_force_authority_is_what_the_allocation_delivers(tilted):
    auth = al.side_force_authority(tilted)
    W = actuators.wrench_matrix(tilted)
    table = al.allocation_arrays(tilted)
    cmd, scratch = np.empty(6), np.empty(6)
    for axis in (0, 1):
        for sign in (-1.0, 1.0):
            req = [0.0, 0.0]
            req[axis] = sign * auth
            kc.allocate_wrench(req[0], req[1], tilted.weight, 0.0, 0.0, tilted.weight, 0, 0, 0, table, scratch, cmd)
            np.testing.assert_allclose(W @ cmd, [*req, tilted.weight, 0, 0, 0], atol=1e-9)
    # ... and no more than any thrusts within the limits can give (a linear programme)
    res = linprog(-W[0], A_eq=W[1:], b_eq=[0, tilted.weight, 0, 0, 0], bounds=[(0, 12)] * 6, method="highs")
    assert 0 < auth <= -res.fun + 1e-9


def test_controller_mode_follows_the_rank_of_m_wrench(tilted):
    assert controller_arrays(ControllerConfig(), tilted, 1e-3).cs[kc.C_MODE] == kc.MODE_WRENCH
    hexa_x = load("hexa_x").vehicle
    assert controller_arrays(ControllerConfig(), hexa_x, 1e-3).cs[kc.C_MODE] == kc.MODE_CASCADE
    # tilted slightly inward: rank 6, but a sideways force needs unequal thrusts whose roll and pitch
    # torques must be cancelled again, so it is a fraction of a percent of the weight: the cascade flies it
    inward = hexa_x.replace(rotors=tuple(dataclasses.replace(
        r, direction=(-0.1 * r.x / math.hypot(r.x, r.y), -0.1 * r.y / math.hypot(r.x, r.y), 1.0))
        for r in hexa_x.rotors))  # fmt: skip
    assert inward.tilted and nc.actuation_report(inward).wrench_rank == 6
    assert al.side_force_authority(inward) < al.MIN_SIDE_FORCE * inward.weight
    assert controller_arrays(ControllerConfig(), inward, 1e-3).cs[kc.C_MODE] == kc.MODE_CASCADE
    r = nc.simulate(load("hexa_x").replace(vehicle=inward), 4.0)  # and it flies its x step
    assert r.crash is None and abs(r.states[-1, 0] - 1.0) < 0.05


# ------------------------------------------------------- the closed loop
@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_demo_holds_ten_degrees_of_roll_at_rest(kind):
    p = with_type(load("demo_hexa_tilted_hover"), kind)
    v = p.vehicle
    r = nc.simulate(p, p.scenario[0].t - 0.1)  # until its timeline starts (tests/test_shipped_scenarios.py)
    assert r.crash is None
    roll0 = p.simulation.attitude[0]
    assert roll0 == pytest.approx(math.radians(10.0), abs=1e-6)
    np.testing.assert_allclose(r.states[:, 6], roll0, atol=1e-9)
    np.testing.assert_allclose(r.states[:, 7:9], 0.0, atol=1e-9)
    np.testing.assert_allclose(r.states[:, 3:6], 0.0, atol=1e-9)  # zero velocity throughout
    np.testing.assert_allclose(r.states[:, 0:3], np.tile(p.simulation.position, (len(r.t), 1)), atol=1e-9)
    # Newton and Euler at the end: the produced thrusts' force, turned into the inertial frame, is the
    # weight, and their torque is zero
    w = wrench_by_hand(v, r.thrusts[-1])
    np.testing.assert_allclose(rotation_matrix(r.states[-1, 6:9]) @ w[:3], [0, 0, v.weight], atol=1e-9 * v.weight)
    np.testing.assert_allclose(w[3:], 0.0, atol=1e-9)
    assert w[1] == pytest.approx(v.weight * math.sin(roll0), rel=1e-9)  # the sideways force carries m g sin(roll)
    # the attitude reference recorded is the one held
    np.testing.assert_allclose(r.attitude_references[:, :2], [[roll0, 0.0]] * len(r.t), atol=1e-12)


def test_parallel_rotors_cannot_hold_that_roll():
    """The same start on the untilted hexa_x: with f_y = 0 for every thrust combination it must level."""
    demo = load("demo_hexa_tilted_hover")
    p = load("hexa_x").replace(simulation=demo.simulation, reference=demo.reference)
    r = nc.simulate(p, 5.0)
    assert r.crash is None and abs(r.states[-1, 6]) < math.radians(0.5)


def test_a_kick_returns_to_the_held_roll_and_the_same_place():
    p = load("demo_hexa_tilted_hover")
    kick = scenario_from_dict([{"t": 2.0, "kick": {"force": [2.0, -3.0, 1.0], "torque": [0.3, -0.2, 0.1],
                                                   "duration": 0.05}}], n_rotors=6)  # fmt: skip
    r = nc.simulate(p.replace(scenario=kick))
    moved = (r.t > 2.0) & (r.t < 3.0)
    assert (
        np.abs(r.states[moved, 0:3] - [0, 0, 1]).max() > 0.005
        and np.abs(r.states[moved, 6] - math.radians(10)).max() > 1e-3
    )
    end = r.t > 9.0
    np.testing.assert_allclose(r.states[end, 6], math.radians(10.0), atol=math.radians(0.05))
    np.testing.assert_allclose(r.states[end, 0:3], [[0, 0, 1]] * int(end.sum()), atol=0.01)


@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_full_wrench_mode_moves_without_tilting(kind):
    """Attitude independent of position: an x step of the tilted hexa leaves roll and pitch at 0, where the
    cascade of hexa_x must pitch to accelerate (eq. 4.12)."""
    p = with_type(load("hexa_tilted"), kind)
    r = nc.simulate(p, 4.0)
    assert r.crash is None and r.states[-1, 0] > 0.9
    np.testing.assert_allclose(r.states[:, 6:8], 0.0, atol=1e-9)
    q = with_type(load("hexa_x"), kind)
    assert np.abs(nc.simulate(q, 4.0).states[:, 7]).max() > math.radians(5)
