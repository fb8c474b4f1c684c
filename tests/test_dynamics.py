"""Non-linear equations of motion (sec. 2.4, eq. 2.15) and their RK4 integration with the actuator model."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import nrotor_core as nc
from nrotor_core.dynamics import euler_angle_replay


# ----------------------------------------------------------------- helpers
def quat_to_R(q):
    """Body-to-inertial rotation of a unit quaternion (w, x, y, z) (standard Hamilton convention)."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def Ry(angle):
    """Active rotation by ``angle`` about the y axis."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def state(p=(0, 0, 0), v=(0, 0, 0), psi=(0, 0, 0), psi_dot=(0, 0, 0)):
    return np.array([*p, *v, *psi, *psi_dot], dtype=float)


def state_with_body_rates(psi, omega, p=(0, 0, 0), v=(0, 0, 0)):
    """12-state whose Euler rates give body rates ``omega`` (eq. 2.10: psi_dot = T^-1 omega)."""
    psi_dot = np.linalg.solve(nc.euler_rate_matrix(psi), omega)
    return state(p, v, psi, psi_dot)


def plus_quad_rotors(L=0.2, c=0.01, thrust_max=5.0):
    """Plus quad written out by hand: rotors on +x, -y, -x, +y, spins - + - +."""
    return (
        nc.Rotor(x=L, y=0.0, c=-c, thrust_max=thrust_max),
        nc.Rotor(x=0.0, y=-L, c=+c, thrust_max=thrust_max),
        nc.Rotor(x=-L, y=0.0, c=-c, thrust_max=thrust_max),
        nc.Rotor(x=0.0, y=L, c=+c, thrust_max=thrust_max),
    )


def euler_reference(vehicle, x0, thrusts, t_end, n_eval):
    """Eq. 2.15 integrated by scipy's DOP853 with tight tolerances: an independent reference."""
    t_eval = np.linspace(0.0, t_end, n_eval + 1)
    sol = solve_ivp(
        lambda t, x: nc.state_derivative(vehicle, x, thrusts),
        (0.0, t_end),
        x0,
        method="DOP853",
        rtol=1e-13,
        atol=1e-13,
        t_eval=t_eval,
    )
    assert sol.success
    return sol.y.T


# ------------------------------------------------- state_derivative, eq. 2.15
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, np.pi])
def test_trim_thrusts_give_zero_acceleration_for_every_preset_at_any_yaw(preset_vehicle, yaw):
    """Sec. 4.1 / eq. 4.1: hover flat at any position and yaw with M f = [mg,0,0,0] gives p_ddot = psi_ddot = 0 in eq. 2.15."""
    veh = preset_vehicle
    f = nc.equilibrium_thrusts(veh)
    xdot = nc.state_derivative(veh, state(p=(1.0, -2.0, 3.0), psi=(0, 0, yaw)), f)
    np.testing.assert_array_equal(xdot[0:3], 0.0)
    np.testing.assert_array_equal(xdot[6:9], 0.0)
    assert np.max(np.abs(xdot[3:6])) <= 1e-12 * veh.gravity
    # scale: the angular acceleration the largest single-rotor torque would give
    arms = veh.lever_arms
    one_rotor = np.abs(np.linalg.inv(veh.inertia)) @ np.abs(np.vstack([arms[:, 1], arms[:, 0], veh.torque_ratios]) * f)
    assert np.max(np.abs(xdot[9:12])) <= 1e-12 * np.max(one_rotor)


@pytest.mark.parametrize("fixture", ["asym_quad", "asym_hexa", "smiley"])
def test_trim_thrusts_give_zero_acceleration_for_asymmetric_vehicles(request, fixture):
    """Eq. 4.1 and 2.15 with a CoG offset / non-diagonal J: the trim thrusts are an equilibrium at yaw 1.1 rad."""
    veh = request.getfixturevalue(fixture)
    f = nc.equilibrium_thrusts(veh)
    xdot = nc.state_derivative(veh, state(psi=(0, 0, 1.1)), f)
    assert np.max(np.abs(xdot[3:6])) <= 1e-12 * veh.gravity
    assert np.max(np.abs(xdot[9:12])) <= 1e-10


def test_free_fall_with_zero_thrust_accelerates_at_minus_g(asym_quad):
    """Eq. 2.15a with sum f_i = 0 and no velocity (so no drag): p_ddot = (0, 0, -g) at any attitude."""
    x = state(p=(0.5, 0.2, 10.0), psi=(0.4, -0.3, 2.0), psi_dot=(1.0, -0.5, 0.3))
    xdot = nc.state_derivative(asym_quad, x, np.zeros(4))
    np.testing.assert_allclose(xdot[3:6], [0.0, 0.0, -asym_quad.gravity], atol=1e-14)
    np.testing.assert_array_equal(xdot[0:3], x[3:6])
    np.testing.assert_array_equal(xdot[6:9], x[9:12])


def test_tilted_thrust_acceleration_matches_eq_2_6(hexa):
    """Eq. 2.6: p_ddot = (F/m)(s_a s_g + c_a s_b c_g, -c_a s_g + s_a s_b c_g, c_b c_g) - (0, 0, g)."""
    g_, b_, a_ = 0.3, -0.5, 1.2
    f = np.array([3.0, 4.0, 2.5, 3.5, 4.5, 1.0])
    F, m = f.sum(), hexa.mass
    xdot = nc.state_derivative(hexa, state(psi=(g_, b_, a_)), f)
    expected = (F / m) * np.array(
        [
            np.sin(a_) * np.sin(g_) + np.cos(a_) * np.sin(b_) * np.cos(g_),
            -np.cos(a_) * np.sin(g_) + np.sin(a_) * np.sin(b_) * np.cos(g_),
            np.cos(b_) * np.cos(g_),
        ]
    ) - [0.0, 0.0, hexa.gravity]
    np.testing.assert_allclose(xdot[3:6], expected, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize(
    "rotor, expected",
    [
        # rotor at (0.2, 0) c=-0.01, f = 2 N: tau = (f y, -f x, c f) = (0, -0.4, -0.02)
        (0, (0.0, -0.4, -0.02)),
        (1, (-0.4, 0.0, 0.02)),
        (2, (0.0, 0.4, -0.02)),
        (3, (0.4, 0.0, 0.02)),
    ],
)
def test_body_torques_of_a_single_rotor_match_eq_2_8_by_hand(rotor, expected):
    """Eq. 2.8: tau = (sum f_i y_i, -sum f_i x_i, sum c_i f_i), here 2 N on one rotor of a 0.2 m plus quad."""
    veh = nc.Vehicle(mass=1.0, inertia=[0.01, 0.012, 0.02], rotors=plus_quad_rotors())
    f = np.zeros(4)
    f[rotor] = 2.0
    np.testing.assert_allclose(nc.body_torques(veh, f), expected, atol=1e-15)
    # at rest and level (omega = 0, T = I, T_dot = 0) eq. 2.15b reduces to psi_ddot = J^-1 tau
    xdot = nc.state_derivative(veh, state(), f)
    np.testing.assert_allclose(xdot[9:12], np.array(expected) / [0.01, 0.012, 0.02], rtol=1e-13, atol=1e-13)


def test_body_torques_equal_sum_of_lever_arm_cross_thrust(asym_hexa):
    """Eq. 2.8 / Figure 2.3: tau = sum (r_i - r_CoG) x (0, 0, f_i) + sum c_i f_i e_z, with a CoG offset."""
    rng = np.random.default_rng(1)
    f = rng.uniform(0.0, 9.0, 6)
    cog = np.array([0.04, -0.03, 0.0])
    expected = np.zeros(3)
    for r, fi in zip(nc.hexa(0.275, 0.016, 9.0), f, strict=False):
        expected += np.cross(np.array([r.x, r.y, 0.0]) - cog, [0.0, 0.0, fi]) + [0.0, 0.0, r.c * fi]
    np.testing.assert_allclose(nc.body_torques(asym_hexa, f), expected, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("offset", [(0.02, 0.0), (0.0, 0.015), (-0.01, 0.03)])
def test_cog_offset_uniform_thrust_gives_torque_of_shifted_lever_arms(offset):
    """Sec. 2.1, eq. 2.8: lever arms are relative to the CoG, so uniform thrust f on a symmetric quad with
    CoG at (dx, dy) gives tau = sum (r_i - r_CoG) x f e_z = (-f_total dy, +f_total dx, 0)."""
    dx, dy = offset
    J = np.array([0.01, 0.012, 0.02])
    veh = nc.Vehicle(mass=1.0, inertia=J, rotors=plus_quad_rotors(), cog_offset=offset)
    f = np.full(4, 2.5)
    f_total = f.sum()
    expected = np.array([-f_total * dy, f_total * dx, 0.0])
    np.testing.assert_allclose(nc.body_torques(veh, f), expected, atol=1e-14)
    np.testing.assert_allclose(nc.state_derivative(veh, state(), f)[9:12], expected / J, atol=1e-12)
    # the Numba plant uses the same lever arms: from rest omega(dt) = J^-1 tau dt + O(dt^3)
    dt = 1e-4
    traj = nc.integrate_trajectory(veh, state(), f[None, :], dt)
    np.testing.assert_allclose(traj.body_rates[1], expected / J * dt, rtol=1e-6, atol=1e-10)


def test_body_drag_opposes_body_velocity_and_is_quadratic():
    """Eq. 2.4, 2.5: the body drag is -c_d,j v_j |v_j| on the body-frame velocity v = R^T p_dot: it opposes the
    motion, doubles the speed -> 4x the force, and reverses with the velocity."""
    cd = np.array([0.2, 0.5, 1.1])
    m = 1.3
    veh = nc.Vehicle(mass=m, inertia=[0.01, 0.01, 0.02], rotors=nc.quad_x(0.2, 0.01, 5.0), gravity=0.0, body_drag=cd)
    psi = (0.3, -0.4, 1.0)
    R = nc.rotation_matrix(psi)
    v = np.array([1.5, -2.0, 0.7])

    def drag_force(vel):
        return m * nc.state_derivative(veh, state(v=vel, psi=psi), np.zeros(4))[3:6]

    F1 = drag_force(v)
    assert F1 @ v < 0.0
    np.testing.assert_allclose(drag_force(2 * v), 4 * F1, rtol=1e-13)
    np.testing.assert_allclose(drag_force(-v), -F1, rtol=1e-13)
    vb = R.T @ v
    np.testing.assert_allclose(R.T @ F1, -cd * vb * np.abs(vb), rtol=1e-12)
    # level, moving along body x only: force is -c_x v^2 along x, for either direction
    Fx = m * nc.state_derivative(veh, state(v=(3.0, 0, 0)), np.zeros(4))[3:6]
    np.testing.assert_allclose(Fx, [-0.2 * 9.0, 0.0, 0.0], atol=1e-13)


@pytest.mark.parametrize(
    "bad_state, bad_thrusts",
    [
        (np.zeros(11), np.zeros(4)),
        (np.zeros((12, 1)), np.zeros(4)),
        (np.r_[np.nan, np.zeros(11)], np.zeros(4)),
        (np.zeros(12), np.zeros(3)),
        (np.zeros(12), np.array([0.1, np.inf, 0.1, 0.1])),
    ],
)
def test_state_derivative_rejects_bad_shapes_and_non_finite_values(crazyflie, bad_state, bad_thrusts):
    """Input validation: a 12-state and one finite thrust per rotor, else nc.PresetError."""
    with pytest.raises(nc.PresetError):
        nc.state_derivative(crazyflie, bad_state, bad_thrusts)


def test_state_derivative_raises_singularity_error_at_pitch_90(crazyflie):
    """Eq. 2.15b needs T^-1(psi), which does not exist at pitch = +-90 deg (sec. 2.6.4 b)."""
    with pytest.raises(nc.SingularityError):
        nc.state_derivative(crazyflie, state(psi=(0.1, np.pi / 2, 0.0)), np.zeros(4))


# ------------------------------------- Euler form (eq. 2.15) vs quaternion plant
@pytest.mark.parametrize("fixture", ["asym_quad", "asym_hexa"])
def test_integrate_agrees_with_solve_ivp_of_state_derivative(request, fixture):
    """Eq. 2.15 (Euler angles, T^-1 and T_dot of eq. 2.13, A.6) and the quaternion plant describe the same motion:
    nc.integrate over 0.5 s matches a DOP853 solution of state_derivative to ~1e-9."""
    veh = request.getfixturevalue(fixture)
    f_trim = nc.equilibrium_thrusts(veh)
    rng = np.random.default_rng(7)
    f = f_trim * rng.uniform(0.9, 1.1, veh.n_rotors)
    x0 = state_with_body_rates((0.2, -0.15, 0.4), (1.0, -0.8, 0.6), p=(0.1, -0.2, 1.0), v=(0.5, -0.3, 0.2))
    dt, n = 1e-3, 500
    traj = nc.integrate(veh, x0, np.tile(f, (n, 1)), dt)
    ref = euler_reference(veh, x0, f, n * dt, n)
    assert np.max(np.abs(ref[:, 7])) < 1.2  # stayed away from the singularity
    scale = 1.0 + np.max(np.abs(ref), axis=0)
    assert np.max(np.abs(traj - ref) / scale) < 1e-9


# ---------------------------------------------------------- integrate (RK4)
@pytest.mark.parametrize("case", ["full_inertia", "intermediate_axis"])
def test_torque_free_tumbling_conserves_angular_momentum_and_energy(case, asym_quad):
    """Eq. 2.8 with tau = 0: inertial angular momentum R J omega and energy omega^T J omega / 2 are constant."""
    if case == "full_inertia":
        inertia, omega0 = asym_quad.inertia, (3.0, -2.0, 4.0)
    else:  # near the intermediate principal axis: the Dzhanibekov tumble, omega_y reverses
        inertia, omega0 = np.diag([0.01, 0.02, 0.028]), (0.05, 6.0, 0.05)
    veh = nc.Vehicle(mass=1.0, inertia=inertia, rotors=nc.quad_x(0.2, 0.01, 5.0), gravity=0.0)
    psi0 = (0.3, -0.2, 0.5)
    x0 = state_with_body_rates(psi0, omega0)
    traj = nc.integrate_trajectory(veh, x0, np.zeros((5000, 4)), 1e-3)
    q, w = traj.quaternions, traj.body_rates
    np.testing.assert_allclose(quat_to_R(q[0]), nc.rotation_matrix(psi0), atol=1e-14)
    np.testing.assert_allclose(w[0], omega0, atol=1e-13)
    L = np.array([quat_to_R(qk) @ inertia @ wk for qk, wk in zip(q, w, strict=False)])
    E = 0.5 * np.einsum("ki,ij,kj->k", w, inertia, w)
    assert np.max(np.linalg.norm(L - L[0], axis=1)) < 1e-9 * np.linalg.norm(L[0])
    assert np.max(np.abs(E - E[0])) < 1e-10 * E[0]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-14)
    # the motion is a genuine tumble, not a steady spin
    assert np.ptp(w, axis=0).max() > 1.0
    if case == "intermediate_axis":
        assert w[:, 1].min() < -5.0


def test_free_fall_follows_the_parabola(asym_quad):
    """Eq. 2.15a with zero thrust and no drag: p(t) = p0 + v0 t - g t^2 / 2 e_z, even while tumbling."""
    veh = asym_quad.replace(body_drag=(0.0, 0.0, 0.0))
    p0, v0 = np.array([1.0, -2.0, 30.0]), np.array([2.0, -1.0, 5.0])
    x0 = state_with_body_rates((0.4, 0.2, -1.0), (2.0, -3.0, 1.0), p=p0, v=v0)
    dt, n = 2e-3, 1000
    traj = nc.integrate(veh, x0, np.zeros((n, 4)), dt)
    t = dt * np.arange(n + 1)[:, None]
    gz = np.array([0.0, 0.0, veh.gravity])
    np.testing.assert_allclose(traj[:, 0:3], p0 + v0 * t - 0.5 * gz * t**2, rtol=0, atol=1e-11)
    np.testing.assert_allclose(traj[:, 3:6], v0 - gz * t, rtol=0, atol=1e-11)


def test_torque_free_flip_through_pitch_90_is_a_steady_rotation():
    """Sec. 2.3.2, 2.6.3 e: a spin about the principal y axis passes pitch 90 deg without NaN; the attitude is exactly
    R(t) = Ry(omega t), |q| = 1, energy constant, and the reported Euler angles describe the same rotation."""
    veh = nc.Vehicle(mass=0.5, inertia=[0.004, 0.005, 0.008], rotors=nc.quad_x(0.2, 0.01, 5.0), gravity=0.0)
    w = 2 * np.pi  # 1 rev/s: pitch 90 deg after 0.25 s
    dt, n = 1e-3, 600
    traj = nc.integrate_trajectory(veh, state(psi_dot=(0.0, w, 0.0)), np.zeros((n, 4)), dt)
    assert np.all(np.isfinite(traj.states))
    np.testing.assert_allclose(np.linalg.norm(traj.quaternions, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(traj.body_rates, np.tile([0.0, w, 0.0], (n + 1, 1)), atol=1e-12)
    for k in range(0, n + 1, 10):
        Rq = quat_to_R(traj.quaternions[k])
        np.testing.assert_allclose(Rq, Ry(w * k * dt), atol=1e-9)
        np.testing.assert_allclose(nc.rotation_matrix(traj.states[k, 6:9]), Rq, atol=1e-6)
    assert quat_to_R(traj.quaternions[-1])[0, 0] < -0.5  # turned well past 90 deg


def test_flip_driven_by_pitch_torque_through_90_deg(crazyflie):
    """Eq. 2.8 with a constant pitch torque from the rear rotors: omega_y = tau_y t / J_y, pitch = tau_y t^2 / (2 J_y),
    through 90 deg and beyond without NaN and with |q| = 1."""
    veh = crazyflie.replace(gravity=0.0)
    f = np.array([0.0, 0.15, 0.15, 0.0])  # rotors 2, 3 are behind (x < 0)
    tau_y = -np.sum(f * veh.positions[:, 0])
    assert tau_y > 0
    Jy = veh.inertia[1, 1]
    dt, n = 1e-4, 1000
    traj = nc.integrate_trajectory(veh, state(), np.tile(f, (n, 1)), dt)
    t = dt * np.arange(n + 1)
    assert np.all(np.isfinite(traj.states))
    np.testing.assert_allclose(np.linalg.norm(traj.quaternions, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(traj.body_rates[:, 1], tau_y / Jy * t, rtol=1e-12, atol=1e-12)
    for k in range(0, n + 1, 20):
        np.testing.assert_allclose(quat_to_R(traj.quaternions[k]), Ry(0.5 * tau_y / Jy * t[k] ** 2), atol=1e-8)
    assert 0.5 * tau_y / Jy * t[-1] ** 2 > 2.0  # well past pi/2


def test_rk4_converges_with_fourth_order(asym_quad):
    """RK4 on a tumbling, accelerating asymmetric vehicle (full J, CoG offset): the error against a tight eq. 2.15
    reference drops 16x each time dt halves."""
    veh = asym_quad.replace(body_drag=(0.0, 0.0, 0.0))  # v|v| drag is not smooth at v = 0
    f = nc.equilibrium_thrusts(veh) * np.array([1.1, 0.95, 1.05, 0.97])
    x0 = state_with_body_rates((0.2, -0.15, 0.4), (1.0, -0.8, 0.6), p=(0.1, -0.2, 1.0), v=(0.5, -0.3, 0.2))
    t_end = 1.0
    ref = euler_reference(veh, x0, f, t_end, 1)[-1]
    errors = []
    for dt in (0.04, 0.02, 0.01):
        n = round(t_end / dt)
        errors.append(np.max(np.abs(nc.integrate(veh, x0, np.tile(f, (n, 1)), dt)[-1] - ref)))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 14.0) & (ratios < 18.0)), (errors, ratios)


def test_motor_lag_keeps_fourth_order_and_matches_first_order_lag_ode(asym_quad):
    """Sec. 2.6.2 c with a first-order motor f_dot = (u - f) / tau: the plant matches eq. 2.15 augmented with that ODE
    and still converges with 4th order (the lag is solved exactly at each RK4 stage)."""
    tau = 0.05
    veh = asym_quad.replace(body_drag=(0.0, 0.0, 0.0), motor_time_constant=tau)
    f_trim = nc.equilibrium_thrusts(veh)
    u = f_trim * np.array([1.1, 0.95, 1.05, 0.97])
    m0 = 0.5 * f_trim
    x0 = state_with_body_rates((0.2, -0.15, 0.4), (1.0, -0.8, 0.6), v=(0.5, -0.3, 0.2))
    t_end = 1.0

    def rhs(t, z):
        return np.concatenate([nc.state_derivative(veh, z[:12], z[12:]), (u - z[12:]) / tau])

    sol = solve_ivp(rhs, (0, t_end), np.concatenate([x0, m0]), method="DOP853", rtol=1e-13, atol=1e-13)
    ref = sol.y[:, -1]
    errors = []
    for dt in (0.04, 0.02, 0.01):
        n = round(t_end / dt)
        tr = nc.integrate_trajectory(veh, x0, np.tile(u, (n, 1)), dt, motor_thrust0=m0)
        np.testing.assert_allclose(tr.motor_thrusts[-1], ref[12:], rtol=1e-12)
        errors.append(np.max(np.abs(tr.states[-1] - ref[:12])))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 14.0) & (ratios < 18.0)), (errors, ratios)


def test_saturation_clips_commands_to_thrust_limits():
    """Actuator model: each command is clipped to [thrust_min, thrust_max] before it acts."""
    veh = nc.Vehicle(mass=0.5, inertia=[0.004, 0.005, 0.008], rotors=nc.quad_x(0.2, 0.01, 3.0, thrust_min=0.2))
    cmd = np.array([[10.0, -5.0, 1.0, 3.5]] * 50)
    clipped = np.array([[3.0, 0.2, 1.0, 3.0]] * 50)
    tr = nc.integrate_trajectory(veh, state(p=(0, 0, 5)), cmd, 1e-3)
    np.testing.assert_array_equal(tr.motor_thrusts, clipped[[0] + list(range(50))])
    np.testing.assert_array_equal(tr.produced_thrusts, tr.motor_thrusts)
    same = nc.integrate(veh, state(p=(0, 0, 5)), clipped, 1e-3)
    np.testing.assert_array_equal(tr.states, same)


def test_efficiency_scales_produced_thrust_and_a_failed_rotor_produces_nothing(crazyflie):
    """Rotor efficiency: produced thrust (and drag torque) = efficiency x motor thrust; efficiency 0 gives nothing."""
    eff = np.array([1.0, 0.5, 0.8, 0.0])
    damaged = crazyflie
    for i, e in enumerate(eff):
        damaged = damaged.with_rotor(i, efficiency=e)
    cmd = np.array([0.06, 0.12, 0.1, 0.09])
    x0 = state(p=(0, 0, 1), v=(0.1, 0, 0))
    tr = nc.integrate_trajectory(damaged, x0, np.tile(cmd, (200, 1)), 1e-3)
    np.testing.assert_allclose(tr.produced_thrusts, tr.motor_thrusts * eff, rtol=1e-15)
    np.testing.assert_array_equal(tr.produced_thrusts[:, 3], 0.0)
    # the body feels exactly what a healthy vehicle feels when commanded eff * cmd
    healthy = nc.integrate(crazyflie, x0, np.tile(eff * cmd, (200, 1)), 1e-3)
    np.testing.assert_allclose(tr.states, healthy, rtol=1e-12, atol=1e-14)


def test_motor_lag_step_response_is_one_minus_exp():
    """First-order motor (sec. 2.6.2 c): from rest, a step command s gives motor thrust s (1 - exp(-t / tau)) exactly,
    produced thrust eff times that, and v_z = (F/m)(t - tau (1 - exp(-t/tau))) - g t on a level quad."""
    tau, s, eff, m = 0.03, 0.1, 0.9, 0.032
    rotors = tuple(
        nc.Rotor(x=r.x, y=r.y, c=r.c, thrust_max=0.15, efficiency=eff) for r in nc.quad_x(0.046, 0.006, 0.15)
    )
    veh = nc.Vehicle(mass=m, inertia=[1.66e-5, 1.66e-5, 2.93e-5], rotors=rotors, motor_time_constant=tau)
    dt, n = 1e-3, 200
    tr = nc.integrate_trajectory(veh, state(p=(0, 0, 1)), np.full((n, 4), s), dt, motor_thrust0=np.zeros(4))
    t = dt * np.arange(n + 1)
    expected = s * (1.0 - np.exp(-t / tau))
    np.testing.assert_allclose(tr.motor_thrusts, np.tile(expected[:, None], (1, 4)), rtol=1e-12, atol=1e-16)
    np.testing.assert_allclose(tr.produced_thrusts, eff * tr.motor_thrusts, rtol=1e-15)
    F = 4 * eff * s
    vz = F / m * (t - tau * (1.0 - np.exp(-t / tau))) - veh.gravity * t
    # RK4 on a pure quadrature is Simpson's rule: error <= n dt^5 F / (2880 m tau^4) ~ 1e-9
    np.testing.assert_allclose(tr.states[:, 5], vz, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tr.states[:, 3:5], 0.0, atol=1e-15)


def test_motor_lag_saturates_the_target():
    """Actuator model order: saturation first, then the lag; a step to 2x thrust_max tends to thrust_max."""
    veh = nc.Vehicle(
        mass=0.5, inertia=[0.004, 0.005, 0.008], rotors=nc.quad_x(0.2, 0.01, 3.0), motor_time_constant=0.02
    )
    dt, n = 1e-3, 100
    tr = nc.integrate_trajectory(veh, state(), np.full((n, 4), 6.0), dt, motor_thrust0=np.zeros(4))
    t = dt * np.arange(n + 1)
    np.testing.assert_allclose(tr.motor_thrusts[:, 0], 3.0 * (1.0 - np.exp(-t / 0.02)), rtol=1e-12, atol=1e-16)


def test_zero_motor_time_constant_follows_the_command_at_once(crazyflie):
    """tau = 0 (the script's model, sec. 2.2): the thrust equals the (saturated) command over the whole step, so from
    motor thrust 0 a step s gives v_z(t) = (4 s / m - g) t exactly."""
    assert crazyflie.motor_time_constant == 0.0
    s, dt, n = 0.1, 1e-3, 100
    tr = nc.integrate_trajectory(crazyflie, state(p=(0, 0, 1)), np.full((n, 4), s), dt, motor_thrust0=np.zeros(4))
    np.testing.assert_array_equal(tr.motor_thrusts[1:], s)
    t = dt * np.arange(n + 1)
    np.testing.assert_allclose(
        tr.states[:, 5], (4 * s / crazyflie.mass - crazyflie.gravity) * t, rtol=1e-12, atol=1e-14
    )


def test_holding_trim_thrusts_keeps_hover(preset_vehicle):
    """Sec. 4.1: the trim thrusts are an equilibrium of the integrated plant too (1 s at any yaw)."""
    veh = preset_vehicle
    x0 = state(p=(1.0, 2.0, 3.0), psi=(0, 0, 0.8))
    traj = nc.integrate(veh, x0, np.tile(nc.equilibrium_thrusts(veh), (1000, 1)), 1e-3)
    np.testing.assert_allclose(traj, np.tile(x0, (1001, 1)), atol=1e-10)


@pytest.mark.parametrize(
    "state0, commands, dt",
    [
        (np.zeros(11), np.zeros((10, 4)), 1e-3),
        (np.zeros(12), np.zeros((10, 3)), 1e-3),
        (np.zeros(12), np.zeros(4), 1e-3),
        (np.zeros(12), np.zeros((10, 4, 1)), 1e-3),
        (np.r_[0.0, np.nan, np.zeros(10)], np.zeros((10, 4)), 1e-3),
        (np.zeros(12), np.full((10, 4), np.nan), 1e-3),
        (np.zeros(12), np.zeros((10, 4)), 0.0),
        (np.zeros(12), np.zeros((10, 4)), -1e-3),
        (np.zeros(12), np.zeros((10, 4)), np.nan),
        (np.zeros(12), np.zeros((10, 4)), np.inf),
    ],
    ids=[
        "state_11",
        "commands_wrong_width",
        "commands_1d",
        "commands_3d",
        "state_nan",
        "commands_nan",
        "dt_zero",
        "dt_negative",
        "dt_nan",
        "dt_inf",
    ],
)
def test_integrate_rejects_bad_inputs_with_preset_error(crazyflie, state0, commands, dt):
    """Input validation of nc.integrate: wrong shapes, non-finite values or dt <= 0 raise nc.PresetError."""
    with pytest.raises(nc.PresetError):
        nc.integrate(crazyflie, state0, commands, dt)


def test_integrate_rejects_bad_motor_thrust0(crazyflie):
    """motor_thrust0 must hold one finite value per rotor, else nc.PresetError."""
    with pytest.raises(nc.PresetError):
        nc.integrate(crazyflie, np.zeros(12), np.zeros((5, 4)), 1e-3, motor_thrust0=np.zeros(3))
    with pytest.raises(nc.PresetError):
        nc.integrate(crazyflie, np.zeros(12), np.zeros((5, 4)), 1e-3, motor_thrust0=[0.1, np.nan, 0.1, 0.1])


def test_thrust_acts_along_the_attitude_whatever_the_quaternions_norm(crazyflie):
    """At the RK4 stages the quaternion is not unit: the force must still be R(q/|q|) f e3
    (eq. 2.5), not scaled by |q|^2 (a huge angular rate once threw the vehicle 1e18 m in one step)."""
    from nrotor_core.kernels import plant as kp

    body, J, J_inv, _rotors = crazyflie.plant_arrays()
    q = np.array([0.9, 0.1, -0.3, 0.2])
    q /= np.linalg.norm(q)
    R = nc.rotation_matrix(np.array(kp.quaternion_to_euler(*q)))
    want = R @ np.array([0.0, 0.0, 0.5]) / crazyflie.mass - np.array([0.0, 0.0, crazyflie.gravity])
    for scale in (1.0, 3.0, 1e-3):
        x = np.zeros(13)
        x[6:10] = scale * q
        dx = np.empty(13)
        kp.rigid_body_derivative(x, 0.5, 0.0, 0.0, 0.0, body, J, J_inv, dx)
        np.testing.assert_allclose(dx[3:6], want, rtol=1e-12, atol=1e-12)


# --------------------------------------------- Euler-angle replay (2.6.3 f)
def _flight(name, duration=None, **changes):
    from pathlib import Path

    p = nc.load_preset(Path(__file__).resolve().parent.parent / "presets" / name)
    if changes:
        p = p.replace(**changes)
    return p, nc.simulate(p, duration)


def _kicks(p):
    return [(e.t, e.value["force"], e.value["torque"], e.value["duration"]) for e in p.scenario if e.kind == "kick"]


@pytest.mark.parametrize("name", ["crazyflie2.yaml", "hexa_tilted.yaml", "demo_hexa_tilted_hover.yaml"])
def test_euler_replay_follows_a_flight_away_from_the_lock(name):
    """Away from pitch 90 deg eq. 2.15 on Euler angles and the quaternion plant are one physics (tilted
    rotors included): fed the same produced thrusts, they stay together."""
    p, r = _flight(name, 4.0)
    assert np.abs(r.states[:, 7]).max() < np.radians(45)
    rep = euler_angle_replay(p.vehicle, r)
    assert rep.parted_at is None and rep.stopped_at is None
    assert np.nanmax(rep.attitude_error) < 1e-6 and np.nanmax(rep.position_error) < 1e-6


def test_euler_replay_with_motor_lag_follows_the_lagged_thrusts():
    """With a motor lag the thrust varies within a step; the replay rebuilds the exact first-order response."""
    p = nc.load_preset(__import__("pathlib").Path(__file__).resolve().parent.parent / "presets" / "crazyflie2.yaml")
    v = p.vehicle.replace(motor_time_constant=0.03)
    r = nc.simulate(p, 3.0, vehicle=v)
    rep = euler_angle_replay(v, r)
    assert rep.parted_at is None and np.nanmax(rep.attitude_error) < 1e-6
    # feeding the replay the end-of-step thrusts instead (as if there were no lag) is visibly worse
    worse = euler_angle_replay(v.replace(motor_time_constant=0.0), r)
    assert np.nanmax(worse.position_error) > 100 * np.nanmax(rep.position_error)


def test_euler_replay_needs_the_flight_s_kicks():
    p, r = _flight("demo_crazyflie_flip_gimbal_lock.yaml", 2.5)
    without = euler_angle_replay(p.vehicle, r)
    assert 2.0 <= without.parted_at <= 2.011  # during the kick it was not told of (2 s, 10 ms)
    rep = euler_angle_replay(p.vehicle, r, kicks=_kicks(p))
    assert rep.parted_at is None


def test_pure_pitch_flip_is_followed_through_the_lock_where_no_roll_or_yaw_rate_needs_T_inverse():
    """At pitch 90 deg T^-1's singular terms multiply the body rates about x and z (eq. 2.13); in the pure
    flip they are zero, so eq. 2.15 carries the attitude through, its pitch going past 90 deg."""
    p, r = _flight("demo_crazyflie_flip_gimbal_lock.yaml", 4.0)
    i = int(np.argmax(np.abs(r.states[:, 7])))
    assert abs(r.states[i, 7]) > np.radians(88.0) and np.abs(r.body_rates[i, [0, 2]]).max() < 1e-9
    rep = euler_angle_replay(p.vehicle, r, kicks=_kicks(p))
    assert rep.parted_at is None
    assert np.nanmax(rep.states[:, 7]) > np.pi / 2  # the same attitude as pitch 180 - beta, roll, yaw + 180


def test_flip_with_yaw_breaks_the_euler_angle_equations_not_the_flight():
    p, r = _flight("discussion/crazyflie_flip_with_yaw.yaml")
    assert r.crash is None
    rep = euler_angle_replay(p.vehicle, r, kicks=_kicks(p))
    k = rep.parted_index
    assert k is not None and abs(r.states[k, 7]) > np.radians(80.0)  # where they part: at the lock
    # the flight's body rates stay those of a vehicle pitching at ~40 rad/s with a little yaw ...
    assert np.abs(r.body_rates).max() < 60.0 and abs(r.body_rates[k, 2]) > 0.1
    # ... while eq. 2.15 predicts Euler rates no body rate bounded like that gives, then cannot go on
    assert rep.max_euler_rate > 1e3
    assert rep.stopped_at is not None and rep.stopped_at <= r.t[k] + 0.01
    assert "T^-1" in rep.reason and "pitch" in rep.summary(r.states)


def test_euler_replay_says_singularity_error_where_the_state_is_at_the_lock():
    from types import SimpleNamespace

    v = nc.load_preset(__import__("pathlib").Path(__file__).resolve().parent.parent / "presets" /
                       "crazyflie2.yaml").vehicle  # fmt: skip
    s = np.zeros((3, 12))
    s[:, 7] = np.pi / 2
    flight = SimpleNamespace(t=np.array([0.0, 1e-3, 2e-3]), states=s, thrusts=np.full((3, 4), v.weight / 4))
    rep = euler_angle_replay(v, flight)
    assert rep.stopped_at == 0.0 and "not invertible" in rep.reason and np.isnan(rep.states[1:]).all()


def test_euler_replay_refuses_a_flight_not_recorded_at_every_step():
    from types import SimpleNamespace

    v = nc.load_preset(__import__("pathlib").Path(__file__).resolve().parent.parent / "presets" /
                       "crazyflie2.yaml").vehicle  # fmt: skip
    flight = SimpleNamespace(t=np.array([0.0, 1e-3, 3e-3]), states=np.zeros((3, 12)), thrusts=np.zeros((3, 4)))
    with pytest.raises(nc.PresetError) as info:
        euler_angle_replay(v, flight)
    assert info.value.path == "simulation.record_every"
