"""Controllers (sec. 4.3): LQR design per decoupled channel, the discrete PID channel,
the outer loop's yaw-frame rotation, and thrust allocation with priorities.

The channel models are written out here from eq. 4.10 / 4.12 and eq. 4.11, not taken
from the code; the PID updates are worked by hand from the documented difference
equations; allocation results are checked with ``M_layout`` of eq. 2.17.
"""

from __future__ import annotations

import math
from pathlib import Path

import control
import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core.control import (
    ControllerConfig,
    LQRConfig,
    LQRWeights,
    allocate,
    allocation_arrays,
    controller_arrays,
    design_gains,
    torque_authority,
)
from nrotor_core.control import discretise as zoh
from nrotor_core.kernels import control as kc

G = 9.81
PRESETS_DIR = Path(__file__).resolve().parent.parent / "presets"


# =================================================================== LQR
def x_channel(g):
    """Eq. 4.12, x: states [p_x, v_x, pitch], input omega_y,ref (p_x'' = g pitch)."""
    return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, g], [0.0, 0.0, 0.0]]), np.array([[0.0], [0.0], [1.0]])


def y_channel(g):
    """Eq. 4.12, y: states [p_y, v_y, roll], input omega_x,ref (p_y'' = -g roll)."""
    return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -g], [0.0, 0.0, 0.0]]), np.array([[0.0], [0.0], [1.0]])


def z_channel(m):
    """Eq. 4.12, z: states [p_z, v_z], input Delta f_total (p_z'' = Delta f / m)."""
    return np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0 / m]])


def yaw_channel():
    """Eq. 4.12, yaw: state yaw, input omega_z,ref."""
    return np.zeros((1, 1)), np.ones((1, 1))


def rate_axis(b):
    """Eq. 4.11 per body axis: omega_i' = b tau_i."""
    return np.zeros((1, 1)), np.array([[b]])


def augment_continuous(A, B):
    """Integral of the first state: z' = e = x_0."""
    n = A.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[n, 0] = 1.0
    return Aa, np.vstack([B, np.zeros((1, 1))])


def augment_discrete(Ad, Bd, h):
    """z[k+1] = z[k] + h e[k] with e = x_0, on the already discretised channel."""
    n = Ad.shape[0]
    Aa = np.eye(n + 1)
    Aa[:n, :n] = Ad
    Aa[n, 0] = h
    return Aa, np.vstack([Bd, np.zeros((1, 1))])


def reference_gain(A, B, w: LQRWeights, h):
    """The python-control gain row of one channel, built independently of the code."""
    Q, R = np.diag(w.Q), np.array([[w.R]])
    if h is None:
        if w.integral:
            A, B = augment_continuous(A, B)
        K, _, _ = control.lqr(A, B, Q, R)
    else:
        n = A.shape[0]
        sysd = control.c2d(control.ss(A, B, np.eye(n), np.zeros((n, 1))), h, "zoh")
        Ad, Bd = np.asarray(sysd.A), np.asarray(sysd.B)
        if w.integral:
            Ad, Bd = augment_discrete(Ad, Bd, h)
        K, _, _ = control.dlqr(Ad, Bd, Q, R)
    return np.asarray(K).ravel()


def expected_table(cfg: LQRConfig, veh: nc.Vehicle, h_outer, h_inner, b_rate):
    """The (7, 4) table in the layout documented by design_gains."""
    table = np.zeros((7, 4))
    g, m = veh.gravity, veh.mass
    for row, name, (A, B), n in (
        (0, "x", x_channel(g), 3),
        (1, "y", y_channel(g), 3),
        (2, "z", z_channel(m), 2),
        (3, "yaw", yaw_channel(), 1),
    ):
        w = cfg.weights(name)
        K = reference_gain(A, B, w, h_outer)
        assert K.size == n + (1 if w.integral else 0)
        if name == "z":
            table[row, 0:2] = K[:2]
        else:
            table[row, :n] = K[:n]
        if w.integral:
            table[row, 3] = K[n]
    for i, axis in enumerate(("roll", "pitch", "yaw")):
        w = cfg.rate[axis]
        K = reference_gain(*rate_axis(b_rate[i]), w, h_inner)
        table[4 + i, : K.size] = K  # [k_omega, k_int, 0, 0]
    return table


INTEGRAL_EVERYWHERE = LQRConfig(
    x=LQRWeights((2.0, 0.5, 0.2, 0.4), 0.7, True),
    y=LQRWeights((1.5, 0.4, 0.3, 0.2), 0.9, True),
    z=LQRWeights((3.0, 0.1, 2.0), 0.05, True),
    yaw=LQRWeights((2.0, 0.5), 0.01, True),
    rate={
        "roll": LQRWeights((1.0, 50.0), 4.0e5, True),
        "pitch": LQRWeights((2.0, 80.0), 6.0e5, True),
        "yaw": LQRWeights((1.0, 20.0), 2.0e5, True),
    },
)
NO_INTEGRAL = LQRConfig(
    x=LQRWeights((1.0, 0.3, 0.1), 1.0),
    y=LQRWeights((2.0, 0.2, 0.5), 0.5),
    z=LQRWeights((1.0, 0.05), 0.02),
    yaw=LQRWeights((1.0,), 0.004),
    rate={
        "roll": LQRWeights((1.0,), 5.0e5),
        "pitch": LQRWeights((1.0,), 5.0e5),
        "yaw": LQRWeights((3.0,), 1.0e5),
    },
)
CONFIGS = {"default": LQRConfig(), "integral_everywhere": INTEGRAL_EVERYWHERE, "no_integral": NO_INTEGRAL}
TIMINGS = {"continuous": (None, None), "100Hz/500Hz": (0.01, 0.002), "50Hz/250Hz": (0.02, 0.004)}


@pytest.mark.parametrize("vehicle_name", ["crazyflie", "octo"])
@pytest.mark.parametrize("cfg_name", list(CONFIGS))
@pytest.mark.parametrize("timing", list(TIMINGS))
def test_lqr_gains_equal_python_control_on_the_hand_built_channels(request, vehicle_name, cfg_name, timing):
    veh = request.getfixturevalue(vehicle_name)
    cfg = CONFIGS[cfg_name]
    h_outer, h_inner = TIMINGS[timing]
    b_rate = 1.0 / np.diag(veh.inertia)  # diagonal J: B_inner = diag(1 / J_ii)
    expected = expected_table(cfg, veh, h_outer, h_inner, b_rate)
    got = design_gains(cfg, veh, h_outer, h_inner)
    assert got.shape == (7, 4)
    np.testing.assert_allclose(got, expected, rtol=1e-7, atol=1e-12 * np.abs(expected).max())


def test_lqr_rate_axes_use_the_diagonal_of_J_inverse_for_a_full_inertia(asym_quad):
    """Eq. 4.11: B_inner = J^-1; each decoupled rate axis takes its diagonal entry."""
    b_rate = np.diag(np.linalg.inv(np.asarray(asym_quad.inertia)))
    for h_outer, h_inner in TIMINGS.values():
        expected = expected_table(LQRConfig(), asym_quad, h_outer, h_inner, b_rate)
        np.testing.assert_allclose(design_gains(LQRConfig(), asym_quad, h_outer, h_inner), expected, rtol=1e-7)


def test_lqr_uses_the_controller_models_mass_and_gravity(crazyflie):
    """The z channel's B = 1/m and the x/y channels' g are the controller model's."""
    heavy = crazyflie.replace(mass=0.05, gravity=9.0)
    expected = expected_table(LQRConfig(), heavy, 0.01, 0.002, 1.0 / np.diag(heavy.inertia))
    np.testing.assert_allclose(design_gains(LQRConfig(), heavy, 0.01, 0.002), expected, rtol=1e-7)
    light = design_gains(LQRConfig(), crazyflie, 0.01, 0.002)
    assert not np.allclose(light[2, :2], expected[2, :2])


def test_flights_that_differ_in_mass_share_every_channel_design_but_z(crazyflie):
    """Eq. 4.12: the mass enters the z channel alone (B = 1/m); x, y, yaw (g and 1) and the rate axes (J) do not.
    So a second mass designs one channel row, and the table is the one designed from scratch, bit for bit."""
    from nrotor_core.control.lqr import CHANNEL_GAINS

    cfg, heavy = LQRConfig(), crazyflie.replace(mass=crazyflie.mass * 1.2)
    CHANNEL_GAINS.clear()
    first = design_gains(cfg, crazyflie, 0.01, 0.002)
    assert crazyflie.inertia[0, 0] == crazyflie.inertia[1, 1]  # so the roll and pitch rate axes are one design
    assert CHANNEL_GAINS.misses == 6 and CHANNEL_GAINS.hits == 1
    shared = design_gains(cfg, heavy, 0.01, 0.002)
    assert CHANNEL_GAINS.misses == 7 and CHANNEL_GAINS.hits == 7
    shared[0, 0] = -1.0  # a caller's change stays its own
    CHANNEL_GAINS.clear()
    cold = design_gains(cfg, heavy, 0.01, 0.002)
    np.testing.assert_array_equal(design_gains(cfg, heavy, 0.01, 0.002), cold)
    assert cold[0, 0] != -1.0
    np.testing.assert_array_equal(np.delete(cold, 2, axis=0), np.delete(first, 2, axis=0))
    assert not np.array_equal(cold[2], first[2])
    expected = expected_table(cfg, heavy, 0.01, 0.002, 1.0 / np.diag(heavy.inertia))
    np.testing.assert_allclose(cold, expected, rtol=1e-7)
    # a weight changed in one channel designs that channel again, and only that one
    misses = CHANNEL_GAINS.misses
    design_gains(LQRConfig(x=LQRWeights((2.0, 0.3, 0.1), 1.0)), heavy, 0.01, 0.002)
    assert CHANNEL_GAINS.misses == misses + 1


def test_zoh_of_the_x_channel_matches_its_closed_form():
    """The triple-integrator chain p' = v, v' = g pitch, pitch' = u held over h."""
    h, g = 0.01, G
    A, B = x_channel(g)
    Ad, Bd = zoh(A, B, h)
    np.testing.assert_allclose(Ad, [[1, h, g * h * h / 2], [0, 1, g * h], [0, 0, 1]], atol=1e-14)
    np.testing.assert_allclose(Bd.ravel(), [g * h**3 / 6, g * h * h / 2, h], rtol=1e-12)


@pytest.mark.parametrize("timing", list(TIMINGS))
def test_designed_channels_are_stable_closed_loops(crazyflie, timing):
    """u = -K x must stabilise each (augmented) channel model: Re < 0, or |z| < 1 in discrete time."""
    h_outer, h_inner = TIMINGS[timing]
    table = design_gains(INTEGRAL_EVERYWHERE, crazyflie, h_outer, h_inner)
    chans = [
        (x_channel(G), table[0, [0, 1, 2, 3]], h_outer),
        (y_channel(G), table[1, [0, 1, 2, 3]], h_outer),
        (z_channel(crazyflie.mass), table[2, [0, 1, 3]], h_outer),
        (yaw_channel(), table[3, [0, 3]], h_outer),
    ] + [(rate_axis(1.0 / crazyflie.inertia[i, i]), table[4 + i, :2], h_inner) for i in range(3)]
    for (A, B), K, h in chans:
        if h is None:
            Aa, Ba = augment_continuous(A, B)
            eig = np.linalg.eigvals(Aa - Ba @ K[None, :])
            assert np.all(eig.real < 0)
        else:
            Ad, Bd = zoh(A, B, h)
            Aa, Ba = augment_discrete(Ad, Bd, h)
            eig = np.linalg.eigvals(Aa - Ba @ K[None, :])
            assert np.all(np.abs(eig) < 1)


def test_controller_arrays_design_at_the_realised_rates(crazyflie):
    """Rates are realised as a whole number of plant steps (the nearest); the LQR is designed at those."""
    dt = 0.001
    cfg = ControllerConfig(type="lqr", inner_rate_hz=300.0, outer_rate_hz=70.0)
    arrays = controller_arrays(cfg, crazyflie, dt)
    # 1 / (300 * 0.001) = 3.33 -> 3 steps; 1 / (70 * 0.001) = 14.3 -> 14 steps
    assert (arrays.n_inner, arrays.n_outer) == (3, 14)
    assert arrays.h_inner == pytest.approx(0.003) and arrays.h_outer == pytest.approx(0.014)
    expected = expected_table(cfg.lqr, crazyflie, 0.014, 0.003, 1.0 / np.diag(crazyflie.inertia))
    np.testing.assert_allclose(arrays.lqr, expected, rtol=1e-7)
    cont = controller_arrays(ControllerConfig(type="lqr", inner_rate_hz="continuous", outer_rate_hz="continuous"),
                             crazyflie, dt)  # fmt: skip
    assert (cont.n_inner, cont.n_outer) == (1, 1)
    expected = expected_table(cfg.lqr, crazyflie, None, None, 1.0 / np.diag(crazyflie.inertia))
    np.testing.assert_allclose(cont.lqr, expected, rtol=1e-7)


# =================================================================== PID
def pid_table(row, kp=0.0, ki=0.0, kd=0.0, filt=0.0, ilim=1.0e6):
    table = np.zeros((9, 5))
    table[row] = [kp, ki, kd, filt, ilim]
    return table


def test_pid_proportional_integral_and_filtered_derivative_by_hand():
    """u = kp e + I + D; D <- a D + (1 - a)(-kd d), a = filter / (filter + h); I <- I + ki e h after the output."""
    row = kc.P_Z
    pid = pid_table(row, kp=2.0, ki=3.0, kd=0.5, filt=0.02)
    mem = np.zeros(kc.N_MEM)
    h = 0.01  # a = 0.02 / 0.03 = 2/3
    # step 1: e = 1, d = 4: D = 1/3 (-0.5 * 4) = -2/3; I = 0 -> u = 2 - 2/3 = 4/3; then I = 3 * 1 * 0.01 = 0.03
    u1 = kc.pid_channel(pid, row, mem, 1.0, 4.0, h, -100.0, 100.0)
    assert u1 == pytest.approx(4.0 / 3.0, rel=1e-12)
    assert mem[kc.M_DER + row] == pytest.approx(-2.0 / 3.0, rel=1e-12)
    assert mem[kc.M_INT + row] == pytest.approx(0.03, rel=1e-12)
    # step 2: e = 0.5, d = -2: D = 2/3 (-2/3) + 1/3 (1) = -1/9; u = 1 + 0.03 - 1/9; then I = 0.03 + 0.015
    u2 = kc.pid_channel(pid, row, mem, 0.5, -2.0, h, -100.0, 100.0)
    assert u2 == pytest.approx(1.0 + 0.03 - 1.0 / 9.0, rel=1e-12)
    assert mem[kc.M_INT + row] == pytest.approx(0.045, rel=1e-12)
    # step 3: e = -1, d = 0: D = 2/3 (-1/9) = -2/27; u = -2 + 0.045 - 2/27; then I = 0.045 - 0.03
    u3 = kc.pid_channel(pid, row, mem, -1.0, 0.0, h, -100.0, 100.0)
    assert u3 == pytest.approx(-2.0 + 0.045 - 2.0 / 27.0, rel=1e-12)
    assert mem[kc.M_INT + row] == pytest.approx(0.015, rel=1e-12)
    # only this channel's memory was touched
    others = np.delete(np.arange(kc.N_MEM), [kc.M_INT + row, kc.M_DER + row])
    assert np.all(mem[others] == 0.0)


def test_pid_without_filter_is_the_raw_derivative_on_the_measurement():
    row = kc.R_PITCH
    pid = pid_table(row, kp=0.0, kd=0.8, filt=0.0)
    mem = np.zeros(kc.N_MEM)
    for d in (1.0, -3.0, 0.25):
        assert kc.pid_channel(pid, row, mem, 5.0, d, 0.002, -1e9, 1e9) == pytest.approx(-0.8 * d, rel=1e-14)


def test_pid_filter_converges_to_minus_kd_times_a_constant_rate():
    """Held d: D_k = -kd d (1 - a^k), the backward-Euler first-order lag."""
    row = kc.P_X
    kd, filt, h, d = 1.5, 0.05, 0.01, 2.0
    a = filt / (filt + h)
    pid = pid_table(row, kd=kd, filt=filt)
    mem = np.zeros(kc.N_MEM)
    for k in range(1, 31):
        u = kc.pid_channel(pid, row, mem, 0.0, d, h, -1e9, 1e9)
        assert u == pytest.approx(-kd * d * (1.0 - a**k), rel=1e-12)


def test_pid_integral_is_clamped_by_integral_limit():
    row = kc.A_YAW
    pid = pid_table(row, ki=10.0, ilim=0.05)
    mem = np.zeros(kc.N_MEM)
    h = 0.01
    outputs = [kc.pid_channel(pid, row, mem, 0.2, 0.0, h, -1e9, 1e9) for _ in range(6)]
    # I: 0, 0.02, 0.04, then clamped at 0.05
    np.testing.assert_allclose(outputs, [0.0, 0.02, 0.04, 0.05, 0.05, 0.05], atol=1e-15)
    outputs = [kc.pid_channel(pid, row, mem, -1.0, 0.0, h, -1e9, 1e9) for _ in range(3)]
    # I: 0.05 -> -0.05 -> -0.05 (each step would add -0.1)
    np.testing.assert_allclose(outputs, [0.05, -0.05, -0.05], atol=1e-15)


def test_pid_output_is_saturated():
    row = kc.P_Y
    pid = pid_table(row, kp=10.0)
    mem = np.zeros(kc.N_MEM)
    assert kc.pid_channel(pid, row, mem, 1.0, 0.0, 0.01, -2.0, 3.0) == 3.0
    assert kc.pid_channel(pid, row, mem, -1.0, 0.0, 0.01, -2.0, 3.0) == -2.0
    assert kc.pid_channel(pid, row, mem, 0.25, 0.0, 0.01, -2.0, 3.0) == pytest.approx(2.5)


def test_pid_conditional_integration_freezes_only_when_the_error_pushes_into_the_limit():
    row = kc.A_ROLL
    h = 0.01
    pid = pid_table(row, kp=10.0, ki=2.0)
    mem = np.zeros(kc.N_MEM)
    # u_free = 10 > hi and e > 0: frozen
    assert kc.pid_channel(pid, row, mem, 1.0, 0.0, h, -1.0, 1.0) == 1.0
    assert mem[kc.M_INT + row] == 0.0
    # u_free = -10 < lo and e < 0: frozen
    assert kc.pid_channel(pid, row, mem, -1.0, 0.0, h, -1.0, 1.0) == -1.0
    assert mem[kc.M_INT + row] == 0.0
    # not saturated: integrates ki e h = 2 * 0.05 * 0.01
    kc.pid_channel(pid, row, mem, 0.05, 0.0, h, -1.0, 1.0)
    assert mem[kc.M_INT + row] == pytest.approx(0.001, rel=1e-12)
    # saturated high by the derivative term while the error is negative: the integrator
    # moves away from the limit, so it keeps integrating (ki e h = 2 * -0.05 * 0.01)
    pid2 = pid_table(row, kp=10.0, ki=2.0, kd=1.0)
    mem2 = np.zeros(kc.N_MEM)
    u = kc.pid_channel(pid2, row, mem2, -0.05, -5.0, h, -1.0, 1.0)  # u_free = -0.5 + 5 = 4.5
    assert u == 1.0
    assert mem2[kc.M_INT + row] == pytest.approx(-0.001, rel=1e-12)


def test_pid_anti_windup_recovers_faster_than_an_unclamped_integrator():
    """With conditional integration the integrator does not grow during a long saturation."""
    row = kc.P_X
    pid = pid_table(row, kp=1.0, ki=5.0)
    mem = np.zeros(kc.N_MEM)
    for _ in range(500):  # a large error held for 5 s against the limit
        kc.pid_channel(pid, row, mem, 3.0, 0.0, 0.01, -1.0, 1.0)
    # u_free = 3 + I > 1 from the first step on, so I never moved
    assert mem[kc.M_INT + row] == 0.0
    # error reverses: output leaves the limit at once
    assert kc.pid_channel(pid, row, mem, -0.5, 0.0, 0.01, -1.0, 1.0) == pytest.approx(-0.5)


# =================================================================== outer loop rotation
def _outer(meas, ref, ctrl_type, veh):
    cfg = ControllerConfig(type=ctrl_type)
    arrays = controller_arrays(cfg, veh, 0.001)
    mem = np.zeros(kc.N_MEM)
    kc.outer_update(meas, np.asarray(ref, float), arrays.cs, arrays.pid, arrays.lqr, mem, arrays.h_outer)
    return mem[kc.M_OMEGA_REF : kc.M_OMEGA_REF + 3], mem[kc.M_F_TOTAL]


@pytest.mark.parametrize("ctrl_type", ["pid", "lqr"])
def test_outer_loop_rotates_the_inertial_error_into_the_yaw_frame(crazyflie, ctrl_type):
    """Fig. 4.3, eq. 4.12: +x needs +pitch (p_x'' = g pitch), +y needs -roll (p_y'' = -g roll), in the yaw frame."""
    meas = np.zeros(kc.N_MEAS)
    meas[2] = 1.0
    # yaw 0, target 0.3 m ahead in +x: pitch rate > 0, no roll rate
    w, f = _outer(meas, [0.3, 0.0, 1.0, 0.0], ctrl_type, crazyflie)
    assert w[1] > 0 and w[0] == pytest.approx(0.0, abs=1e-12) and w[2] == pytest.approx(0.0, abs=1e-12)
    assert f == pytest.approx(crazyflie.weight, rel=1e-12)  # no z error: the feed-forward m g
    # yaw 0, target in +y: roll rate < 0
    w, _ = _outer(meas, [0.0, 0.3, 1.0, 0.0], ctrl_type, crazyflie)
    assert w[0] < 0 and w[1] == pytest.approx(0.0, abs=1e-12)
    # yaw +90 deg: body x is inertial +y, body y is inertial -x. An inertial +x target is
    # along body -y, so it needs a positive roll rate, and the same magnitude as before
    meas_yaw = meas.copy()
    meas_yaw[8] = math.pi / 2
    w_ref, _ = _outer(meas, [0.0, 0.3, 1.0, 0.0], ctrl_type, crazyflie)
    w, _ = _outer(meas_yaw, [0.3, 0.0, 1.0, math.pi / 2], ctrl_type, crazyflie)
    assert w[0] == pytest.approx(-w_ref[0], rel=1e-9) and w[1] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("ctrl_type", ["pid", "lqr"])
def test_outer_loop_wraps_the_yaw_error(crazyflie, ctrl_type):
    """Yaw 179 deg to a reference of -179 deg is +2 deg: a small positive yaw rate, not a turn the long way."""
    meas = np.zeros(kc.N_MEAS)
    meas[2] = 1.0
    meas[8] = math.radians(179.0)
    w, _ = _outer(meas, [0.0, 0.0, 1.0, math.radians(-179.0)], ctrl_type, crazyflie)
    meas[8] = 0.0
    w_small, _ = _outer(meas, [0.0, 0.0, 1.0, math.radians(2.0)], ctrl_type, crazyflie)
    assert w[2] > 0
    assert w[2] == pytest.approx(w_small[2], rel=1e-6)


@pytest.mark.parametrize("ctrl_type", ["pid", "lqr"])
def test_outer_loop_thrust_rises_for_a_height_error_and_is_tilt_compensated(crazyflie, ctrl_type):
    meas = np.zeros(kc.N_MEAS)
    meas[2] = 1.0
    _, f_up = _outer(meas, [0.0, 0.0, 1.2, 0.0], ctrl_type, crazyflie)
    _, f_down = _outer(meas, [0.0, 0.0, 0.8, 0.0], ctrl_type, crazyflie)
    assert f_up > crazyflie.weight > f_down
    # at a 0.2 rad roll with no errors the collective is m g / cos(roll)
    meas[6] = 0.2
    _, f = _outer(meas, [0.0, 0.0, 1.0, 0.0], "pid", crazyflie)
    assert f == pytest.approx(crazyflie.weight / math.cos(0.2), rel=1e-12)


# =================================================================== allocation
def produced(vehicle_c, cmd):
    return cmd * vehicle_c.efficiency


def wrench(vehicle, cmd):
    """[f_total, tau_x, tau_y, tau_z] = M_layout (command x efficiency), eq. 2.16."""
    return nc.layout_matrix(vehicle) @ produced(vehicle, cmd)


def feasible_request(vehicle, scale, seed):
    """A request built from thrusts known to be inside the bounds: trim thrusts moved by a fraction of the margin."""
    rng = np.random.default_rng(seed)
    t = nc.trim(vehicle)
    f = t.thrusts * scale + 0.3 * t.margin * rng.uniform(-1.0, 1.0, vehicle.n_rotors)
    f[vehicle.efficiency == 0.0] = 0.0
    lo, hi = vehicle.efficiency * vehicle.thrust_min, vehicle.efficiency * vehicle.thrust_max
    assert np.all(f >= lo) and np.all(f <= hi)
    return nc.layout_matrix(vehicle) @ f


def assert_within_rotor_limits(vehicle, cmd):
    healthy = vehicle.efficiency > 0
    tol = 1e-9 * vehicle.thrust_max.max()
    assert np.all(cmd[healthy] >= vehicle.thrust_min[healthy] - tol)
    assert np.all(cmd[healthy] <= vehicle.thrust_max[healthy] + tol)


def _vehicles(request):
    quad, hexa, octo = (request.getfixturevalue(n) for n in ("quad_1500g", "hexa", "octo"))
    return {
        "crazyflie": request.getfixturevalue("crazyflie"),
        "quad": quad,
        "hexa": hexa,
        "octo": octo,
        "quad_rotor2_at_0.8": quad.with_rotor(1, efficiency=0.8),
        "hexa_rotor1_at_0.5": hexa.with_rotor(0, efficiency=0.5),
        "octo_rotor4_at_0.5": octo.with_rotor(3, efficiency=0.5),
        "octo_rotor3_failed": octo.with_rotor(2, efficiency=0.0),
        "asym_hexa": request.getfixturevalue("asym_hexa"),
    }


VEHICLE_CASES = ["crazyflie", "quad", "hexa", "octo", "quad_rotor2_at_0.8", "hexa_rotor1_at_0.5",
                 "octo_rotor4_at_0.5", "octo_rotor3_failed", "asym_hexa"]  # fmt: skip


@pytest.mark.parametrize("case", VEHICLE_CASES)
@pytest.mark.parametrize("scale", [0.9, 1.0, 1.1])
def test_allocation_reproduces_a_feasible_request(request, case, scale):
    veh = _vehicles(request)[case]
    for seed in range(3):
        req = feasible_request(veh, scale, seed)
        cmd = allocate(veh, req[0], req[1:])
        np.testing.assert_allclose(wrench(veh, cmd), req, rtol=0, atol=1e-9 * veh.weight)
        assert_within_rotor_limits(veh, cmd)


def test_allocation_hover_request_gives_the_trim_thrusts(octo):
    """[m g, 0, 0, 0] is the collective direction itself: the trim of eq. 4.1 (sec. 4.3.1)."""
    cmd = allocate(octo, octo.weight, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(cmd, nc.trim(octo).commands, rtol=1e-9)


def test_allocation_failed_rotor_gets_zero_and_the_rest_reproduce_the_request(octo):
    veh = octo.with_rotor(2, efficiency=0.0)
    req = feasible_request(veh, 1.0, 7)
    cmd = allocate(veh, req[0], req[1:])
    assert cmd[2] == 0.0
    # the produced thrusts of the seven healthy rotors alone give the request
    M = nc.layout_matrix(octo)
    np.testing.assert_allclose(M[:, np.r_[0:2, 3:8]] @ cmd[np.r_[0:2, 3:8]], req, atol=1e-9 * octo.weight)


def test_allocation_damaged_rotor_is_commanded_more_to_produce_its_share(hexa):
    """Efficiency 0.5 known to the controller: produced = command x 0.5 still reproduces the request."""
    veh = hexa.with_rotor(0, efficiency=0.5)
    cmd = allocate(veh, veh.weight, [0.0, 0.0, 0.0])
    prod = produced(veh, cmd)
    np.testing.assert_allclose(nc.layout_matrix(veh) @ prod, [veh.weight, 0, 0, 0], atol=1e-9 * veh.weight)
    assert cmd[0] == pytest.approx(2.0 * prod[0], rel=1e-12)


def _some_rotor_at_a_bound(veh, cmd, side):
    healthy = veh.efficiency > 0
    tol = 1e-6 * veh.thrust_max.max()
    if side == "lo":
        return np.any(np.abs(cmd[healthy] - veh.thrust_min[healthy]) < tol)
    return np.any(np.abs(cmd[healthy] - veh.thrust_max[healthy]) < tol)


@pytest.mark.parametrize("case", ["crazyflie", "quad", "hexa", "octo", "octo_rotor3_failed"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_allocation_huge_yaw_request_keeps_roll_pitch_and_thrust_exact(request, case, sign):
    veh = _vehicles(request)[case]
    req = feasible_request(veh, 1.0, 3)
    tau_z = sign * 100.0 * veh.weight * np.abs(veh.torque_ratios).max()
    cmd = allocate(veh, req[0], [req[1], req[2], tau_z])
    w = wrench(veh, cmd)
    assert_within_rotor_limits(veh, cmd)
    np.testing.assert_allclose(w[:3], req[:3], atol=1e-9 * veh.weight)
    # yaw reduced, same direction, and as large as the limits allow (some rotor at a bound)
    assert 0.0 < sign * w[3] < abs(tau_z)
    assert _some_rotor_at_a_bound(veh, cmd, "lo") or _some_rotor_at_a_bound(veh, cmd, "hi")


@pytest.mark.parametrize("case", ["crazyflie", "quad", "hexa", "octo", "octo_rotor3_failed"])
@pytest.mark.parametrize("direction_deg", [0.0, 30.0, 135.0, -100.0])
def test_allocation_infeasible_roll_pitch_request_keeps_its_direction(request, case, direction_deg):
    veh = _vehicles(request)[case]
    arm = np.abs(veh.lever_arms).max()
    big = 50.0 * veh.weight * arm
    phi = math.radians(direction_deg)
    tx, ty = big * math.cos(phi), big * math.sin(phi)
    cmd = allocate(veh, veh.weight, [tx, ty, 0.0])
    w = wrench(veh, cmd)
    assert_within_rotor_limits(veh, cmd)
    got = np.array([w[1], w[2]])
    want = np.array([tx, ty])
    assert 0.0 < np.linalg.norm(got) < np.linalg.norm(want)
    cos_angle = got @ want / (np.linalg.norm(got) * np.linalg.norm(want))
    assert cos_angle == pytest.approx(1.0, abs=1e-9)
    assert w[3] == pytest.approx(0.0, abs=1e-9 * veh.weight * arm)
    # scaled as far as any collective allows: some rotor at its lower and one at its upper bound
    assert _some_rotor_at_a_bound(veh, cmd, "lo") and _some_rotor_at_a_bound(veh, cmd, "hi")


def test_allocation_thrust_request_beyond_the_rotors_is_clamped(quad_1500g):
    veh = quad_1500g
    cmd = allocate(veh, 100.0, [0.0, 0.0, 0.0])
    assert_within_rotor_limits(veh, cmd)
    np.testing.assert_allclose(cmd, veh.thrust_max, rtol=1e-9)
    cmd = allocate(veh, -5.0, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(cmd, veh.thrust_min, atol=1e-12)


# =================================================================== rate loops: anti-windup
def rate_arrays(ctrl_type, tau_lo, tau_hi, lqr_row=None, pid_row=None, J=(0.01, 0.02, 0.04)):
    """Hand-built inner-loop arrays: torque authority ``[tau_lo, tau_hi]`` per axis, one gain row."""
    cs = np.zeros(kc.N_CS)
    cs[kc.C_TYPE] = kc.TYPE_PID if ctrl_type == "pid" else kc.TYPE_LQR
    cs[kc.C_TAU_LO : kc.C_TAU_LO + 3] = tau_lo
    cs[kc.C_TAU_HI : kc.C_TAU_HI + 3] = tau_hi
    lqr = np.zeros((7, 4))
    pid = np.zeros((9, 5))
    pid[:, kc.K_ILIMIT] = 1.0e6
    if lqr_row is not None:
        lqr[lqr_row[0], :2] = lqr_row[1:]
    if pid_row is not None:
        pid[pid_row[0], [kc.K_P, kc.K_I]] = pid_row[1:]
    return cs, pid, lqr, np.diag(J).astype(float)


def inner(cs, pid, lqr, Jc, mem, omega_ref, omega, h):
    meas = np.zeros(kc.N_MEAS)
    meas[12:15] = omega
    mem[kc.M_OMEGA_REF : kc.M_OMEGA_REF + 3] = omega_ref
    mem[kc.M_PREV_W : kc.M_PREV_W + 3] = omega  # no derivative kick
    kc.inner_update(meas, cs, pid, lqr, Jc, mem, h)
    return mem[kc.M_TAU : kc.M_TAU + 3].copy()


def test_lqr_rate_loop_clamps_the_torque_and_integrates_conditionally_by_hand():
    """tau = clamp(-(k_w (w - w_ref) + k_i I), lo, hi); I <- I + (w - w_ref) h unless the unclamped
    request lies beyond a limit and the error pushes further (same rule as the outer LQR channels)."""
    h, k_w, k_i = 0.01, 2.0, 10.0
    row = kc.M_INT + kc.R_YAW
    cs, pid, lqr, Jc = rate_arrays("lqr", [-1.0, -1.0, -0.2], [1.0, 1.0, 0.3], lqr_row=(kc.L_RYAW, k_w, k_i))
    mem = np.zeros(kc.N_MEM)
    # inside the authority: the unchanged law, u = -(2 (0 - 0.05)) = 0.1, then I = -0.05 h
    assert inner(cs, pid, lqr, Jc, mem, [0, 0, 0.05], [0, 0, 0], h)[2] == pytest.approx(0.1, rel=1e-12)
    assert mem[row] == pytest.approx(-0.0005, rel=1e-12)
    # u_free = 2 - 10 I = 2.005 > 0.3 and the error pushes up: clamped, I frozen
    assert inner(cs, pid, lqr, Jc, mem, [0, 0, 1.0], [0, 0, 0], h)[2] == 0.3
    assert mem[row] == pytest.approx(-0.0005, rel=1e-12)
    # below the lower limit with the error pushing down: clamped, frozen
    assert inner(cs, pid, lqr, Jc, mem, [0, 0, -1.0], [0, 0, 0], h)[2] == -0.2
    assert mem[row] == pytest.approx(-0.0005, rel=1e-12)
    # beyond the upper limit through the integral while the error pushes down: it integrates
    mem[row] = -0.1  # k_i I = -1
    assert inner(cs, pid, lqr, Jc, mem, [0, 0, 0], [0, 0, 0.1], h)[2] == 0.3  # u_free = -(0.2 - 1) = 0.8
    assert mem[row] == pytest.approx(-0.1 + 0.1 * h, rel=1e-12)
    # the other axes (zero gains) produce nothing and keep zero integrators
    assert mem[kc.M_INT + kc.R_ROLL] == 0.0 and mem[kc.M_INT + kc.R_PITCH] == 0.0


def test_pid_rate_loop_limits_are_the_torque_authority_over_J_ii():
    """PID rate output (rad/s^2) is clamped to tau_lim / J_ii; its integrator freezes in saturation."""
    h, kp, ki = 0.01, 50.0, 20.0
    J = (0.01, 0.02, 0.04)
    row = kc.M_INT + kc.R_PITCH
    cs, pid, lqr, Jc = rate_arrays("pid", [-1.0, -0.1, -1.0], [1.0, 0.06, 1.0], pid_row=(kc.R_PITCH, kp, ki), J=J)
    mem = np.zeros(kc.N_MEM)
    # inside: tau_y = J_yy kp e = 0.02 * 50 * 0.05; I = ki e h
    assert inner(cs, pid, lqr, Jc, mem, [0, 0.05, 0], [0, 0, 0], h)[1] == pytest.approx(0.05, rel=1e-12)
    assert mem[row] == pytest.approx(ki * 0.05 * h, rel=1e-12)
    i0 = mem[row]
    # 50 rad/s^2 > 0.06 / 0.02 = 3: tau_y = 0.06, frozen; and the negative side at -0.1
    assert inner(cs, pid, lqr, Jc, mem, [0, 1.0, 0], [0, 0, 0], h)[1] == pytest.approx(0.06, rel=1e-12)
    assert inner(cs, pid, lqr, Jc, mem, [0, -1.0, 0], [0, 0, 0], h)[1] == pytest.approx(-0.1, rel=1e-12)
    assert mem[row] == i0


@pytest.mark.parametrize("ctrl_type", ["pid", "lqr"])
def test_rate_integrator_does_not_wind_up_in_a_long_saturation(ctrl_type):
    """Held against the limit for 5 s the integrator stays put, so the torque leaves the limit
    at once when the error reverses; with no limit (the old behaviour) it winds up."""
    h = 0.002
    gains = (kc.L_RYAW, 0.5, 20.0) if ctrl_type == "lqr" else None
    pgains = (kc.R_YAW, 20.0, 40.0) if ctrl_type == "pid" else None
    limited = rate_arrays(ctrl_type, [-1, -1, -0.2], [1, 1, 0.2], lqr_row=gains, pid_row=pgains)
    unlimited = rate_arrays(ctrl_type, [-kc.BIG] * 3, [kc.BIG] * 3, lqr_row=gains, pid_row=pgains)
    mems = []
    for arrays in (limited, unlimited):
        mem = np.zeros(kc.N_MEM)
        for _ in range(2500):  # the rate cannot follow: w stays 0 against w_ref = 1
            tau = inner(*arrays, mem, [0, 0, 1.0], [0, 0, 0], h)
        mems.append(mem)
        if arrays is limited:
            assert tau[2] == pytest.approx(0.2)
            assert mem[kc.M_INT + kc.R_YAW] == 0.0
            # the error reverses: the torque follows it at once
            assert inner(*arrays, mem, [0, 0, -0.1], [0, 0, 0], h)[2] < 0.0
    assert abs(mems[1][kc.M_INT + kc.R_YAW]) > 1.0  # unlimited: wound up


def _probe(veh, axis, torque):
    tau = np.zeros(3)
    tau[axis] = torque
    return wrench(veh, allocate(veh, veh.weight, tau))


@pytest.mark.parametrize("case", VEHICLE_CASES + ["hexa_ppnnpn", "hexa_ppnnpn_rotor1_failed"])
def test_torque_authority_is_what_the_allocation_delivers_about_each_axis_at_hover(request, case):
    vehicles = _vehicles(request)
    ppnnpn = nc.load_preset(PRESETS_DIR / "demo_hexa_rotor_failure.yaml").vehicle
    vehicles["hexa_ppnnpn"] = ppnnpn
    vehicles["hexa_ppnnpn_rotor1_failed"] = ppnnpn.with_rotor(0, efficiency=0.0)
    veh = vehicles[case]
    auth = torque_authority(veh)
    assert np.all(auth[:, 0] < 0.0) and np.all(auth[:, 1] > 0.0)
    np.testing.assert_array_equal(auth, torque_authority(veh, allocation_arrays(veh)))
    for axis in range(3):
        for limit in auth[axis]:
            tol = 1e-9 * abs(limit)
            # within: reproduced exactly, the other torques stay zero; yaw keeps the hover
            # thrust (roll and pitch come before the collective, so they may move it)
            w = _probe(veh, axis, 0.99 * limit)
            assert w[1 + axis] == pytest.approx(0.99 * limit, rel=1e-9)
            np.testing.assert_allclose(np.delete(w[1:], axis), 0.0, atol=1e-9 * np.abs(auth).max())
            if axis == 2:
                assert w[0] == pytest.approx(veh.weight, rel=1e-9)
            # beyond: the allocation delivers the limit and no more
            for factor in (1.5, 100.0):
                assert _probe(veh, axis, factor * limit)[1 + axis] == pytest.approx(limit, rel=1e-9, abs=tol)


def test_torque_authority_of_the_allocation_not_the_lp_range_on_the_ppnnpn_hexa():
    """torque_ranges (any thrusts) reaches +-0.288 N m in yaw; the allocation's fixed directions 0.183."""
    veh = nc.load_preset(PRESETS_DIR / "demo_hexa_rotor_failure.yaml").vehicle
    auth = torque_authority(veh)
    lp = nc.torque_ranges(veh)["tau_z"]
    np.testing.assert_allclose(auth[2], [-0.18312, 0.18312], rtol=1e-4)
    assert lp[1] > 1.5 * auth[2, 1]


def test_torque_authority_side_without_margin_is_unlimited(hexa):
    """Standard hexa, rotor 1 out: the trim needs the opposite rotor at 0 (margin 0), so one side
    of every axis has no authority; it gets no limit, which keeps the limit off at hover."""
    auth = torque_authority(hexa.with_rotor(0, efficiency=0.0))
    np.testing.assert_array_equal(auth[:, 0], -kc.BIG)
    assert np.all((auth[:, 1] > 0.0) & (auth[:, 1] < 10.0))


def test_every_shipped_preset_has_torque_authority_around_hover(preset_vehicle):
    cs = controller_arrays(ControllerConfig(), preset_vehicle, 0.001).cs
    assert np.all(cs[kc.C_TAU_LO : kc.C_TAU_LO + 3] < 0.0) and np.all(cs[kc.C_TAU_HI : kc.C_TAU_HI + 3] > 0.0)
    np.testing.assert_array_equal(cs[kc.C_TAU_LO : kc.C_TAU_LO + 3], torque_authority(preset_vehicle)[:, 0])
    np.testing.assert_array_equal(cs[kc.C_TAU_HI : kc.C_TAU_HI + 3], torque_authority(preset_vehicle)[:, 1])


@pytest.mark.parametrize("ctrl_type", ["pid", "lqr"])
def test_rate_loop_limit_leaves_the_hover_linearisation_unchanged(crazyflie, ctrl_type):
    """nc.analyse differentiates inner_update at hover: with and without the limit it is the same map."""
    cfg = ControllerConfig(type=ctrl_type)
    arrays = controller_arrays(cfg, crazyflie, 0.001)
    cs_free = arrays.cs.copy()
    cs_free[kc.C_TAU_LO : kc.C_TAU_LO + 3] = -kc.BIG
    cs_free[kc.C_TAU_HI : kc.C_TAU_HI + 3] = kc.BIG
    pid = arrays.pid.copy()
    pid[kc.R_ROLL : kc.R_YAW + 1, kc.K_I] = 30.0  # PID rate integrators on too

    def step(cs, z):
        mem = np.zeros(kc.N_MEM)
        mem[kc.M_INT + kc.R_ROLL : kc.M_INT + kc.R_YAW + 1] = z[3:]
        tau = inner(cs, pid, arrays.lqr, arrays.Jc, mem, [0, 0, 0], z[:3], arrays.h_inner)
        return np.concatenate([tau, mem[kc.M_INT + kc.R_ROLL : kc.M_INT + kc.R_YAW + 1]])

    for j in range(6):
        dz = np.zeros(6)
        dz[j] = 1e-6
        np.testing.assert_array_equal(step(arrays.cs, dz), step(cs_free, dz))
        np.testing.assert_array_equal(step(arrays.cs, -dz), step(cs_free, -dz))
