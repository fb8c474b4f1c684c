"""Analysis that sees the motors (issue 14, sec. 4.3.2): channels, full loop and flights agree.

The Crazyflie flown with a first-order motor lag of 0, 20, 50 and 100 ms. Every channel of
``nc.analyse`` is linearised as flown, motors included, so its verdict, the full sampled
loop's and a long simulated flight must say the same; the rate axes are checked against the
sampled loop of eq. 4.11 with a first-order motor written out here, their phase margin
against the lag the motor and the hold add at crossover, and the separation ratio must count
the motors' pole ``1 / tau``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import nrotor_core as nc
from nrotor_core.config.reference import reference_from_dict

CRAZYFLIE = Path(__file__).resolve().parent.parent / "presets" / "crazyflie2.yaml"
LAGS = (0.0, 0.02, 0.05, 0.1)
OUTER = ("x", "y", "z", "yaw")
RATE_AXES = ("roll_rate", "pitch_rate", "yaw_rate")
HOVER = reference_from_dict({"x": 0.0, "y": 0.0, "z": 1.0, "yaw": 0.0})
#: the flights: hover at the reference, nudged by a small body rate, no ground to land on
FLIGHT_SECONDS = 20.0
NUDGE = (1e-4, -1e-4, 5e-5)  # rad/s


@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(CRAZYFLIE)


def lagged(cf, tau):
    return cf.vehicle.replace(motor_time_constant=tau)


@pytest.fixture(scope="module")
def analyses(cf):
    return {tau: nc.analyse(cf, vehicle=lagged(cf, tau)) for tau in LAGS}


@pytest.fixture(scope="module")
def flights(cf):
    sim = dataclasses.replace(cf.simulation, duration=FLIGHT_SECONDS, body_rates=NUDGE, ground=False)
    return {tau: nc.simulate(cf, vehicle=lagged(cf, tau), reference=HOVER, simulation=sim) for tau in LAGS}


def deviation(result):
    """Per recorded row, the largest distance of position and attitude from the hover reference."""
    return np.max(np.abs(result.states[:, [0, 1, 2, 6, 7, 8]] - [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), axis=1)


@pytest.mark.parametrize("tau", LAGS)
def test_channel_verdicts_the_full_loop_and_a_long_flight_agree(analyses, flights, tau):
    a, flight = analyses[tau], flights[tau]
    channels_stable = all(ch.stable for ch in a.channels.values())
    assert a.stable == channels_stable, {k: ch.stable for k, ch in a.channels.items()}
    dev = deviation(flight)
    early = dev[flight.t <= 1.0].max()
    late = dev[flight.t >= flight.t[-1] - 2.0].max()
    if a.stable:
        assert flight.crash is None
        assert late < 1e-3 * early  # the nudge has died away
    else:
        assert flight.crash is not None or late > 1e3 * early  # it grew by orders of magnitude
    # the Crazyflie is tuned for the script's instantaneous thrust; a 100 ms motor undoes it
    assert a.stable == (tau < 0.1)


def test_a_slow_motor_destabilises_x_and_y_through_the_attitude_loop_not_the_rate_loops(analyses):
    a = analyses[0.1]
    assert not a.stable
    assert not a.channels["x"].stable and not a.channels["y"].stable
    assert a.channels["z"].stable and a.channels["yaw"].stable
    assert all(a.channels[k].stable for k in RATE_AXES)  # each rate loop alone copes with the motor
    # the margins say so too: a negative phase margin where the channel is unstable
    assert a.channels["x"].phase_margin_deg < 0 < a.channels["pitch_rate"].phase_margin_deg


@pytest.mark.parametrize("tau", LAGS)
def test_every_outer_channel_eigenvalue_is_one_of_the_full_loops(analyses, tau):
    """The channels are the full loop's blocks at hover: each of their eigenvalues is one of the
    full sampled loop's (linearised on the Numba kernels the simulation runs)."""
    a = analyses[tau]
    full = a.eigenvalues
    for name in OUTER:
        for lam in a.channels[name].eigenvalues:
            assert np.min(np.abs(full - lam)) <= 1e-6 * max(1.0, abs(lam)), (name, lam)
    found = np.concatenate([a.channels[k].eigenvalues for k in OUTER])
    assert found.size == full.size  # and together they are all of them (four rotors: no motor null space)


def test_the_unstable_eigenvalue_is_the_flights_growth_and_frequency(analyses, flights):
    """At tau = 0.1 s the flight's pitch rate oscillates at the unstable eigenvalue's frequency
    and its envelope grows at its real part, while the motion is small enough to be linear."""
    lam = max(analyses[0.1].channels["x"].eigenvalues, key=lambda e: e.real)
    assert lam.real > 0
    flight = flights[0.1]
    t, q = flight.t, flight.states[:, 10]
    linear = (t > 2.0) & (np.maximum.accumulate(np.abs(q)) < 0.05)  # the nudge's transient gone, still small
    t, q = t[linear], q[linear]
    assert t[-1] - t[0] > 3.0
    window = 500  # rows, 0.5 s: several periods of the oscillation
    k = t.size // window * window
    env_t = t[:k].reshape(-1, window).mean(axis=1)
    env = np.abs(q[:k]).reshape(-1, window).max(axis=1)
    growth = np.polyfit(env_t, np.log(env), 1)[0]
    assert growth == pytest.approx(lam.real, rel=0.03)
    crossings = np.flatnonzero(np.signbit(q[1:]) != np.signbit(q[:-1]))
    frequency = math.pi * (crossings.size - 1) / (t[crossings[-1]] - t[crossings[0]])
    assert frequency == pytest.approx(abs(lam.imag), rel=0.005)


def rate_loop_eigenvalues(J, kp, tau, dt, n_inner):
    """The sampled rate loop of one axis written out: ``omega_dot = a / J`` (eq. 4.11), the motor
    ``a_dot = (u - a) / tau`` (``a = u`` without lag), the P law ``u = J kp (0 - omega)`` at every
    ``n_inner``-th plant step of ``dt``, held between; continuous equivalents [1/s]."""
    h = n_inner * dt
    if tau == 0.0:
        return np.array([math.log(1.0 - kp * h) / h + 0j])
    Ac = np.array([[0.0, 1.0 / J, 0.0], [0.0, -1.0 / tau, 1.0 / tau], [0.0, 0.0, 0.0]])  # [omega, a, u]
    step = np.linalg.matrix_power(expm(Ac * dt), n_inner)
    update = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-J * kp, 0.0, 0.0]])  # u from omega, then held
    mu = np.linalg.eigvals(step @ update)
    mu = mu[np.abs(mu) > 1e-12]
    return np.sort_complex(np.log(mu.astype(complex)) / h)


@pytest.mark.parametrize("tau", LAGS)
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_a_rate_axis_is_the_sampled_loop_of_eq_4_11_with_a_first_order_motor(cf, analyses, tau, axis):
    gains = cf.controller.pid.gains("rate", ("roll", "pitch", "yaw")[axis])
    assert gains.ki == 0.0 and gains.kd == 0.0  # a P rate loop, as the helper writes it
    dt = cf.simulation.dt
    n_inner = round(1.0 / (cf.controller.inner_rate_hz * dt))
    want = rate_loop_eigenvalues(cf.vehicle.inertia[axis][axis], gains.kp, tau, dt, n_inner)
    got = analyses[tau].channels[RATE_AXES[axis]].eigenvalues
    np.testing.assert_allclose(np.sort_complex(got), want, rtol=1e-6)


@pytest.mark.parametrize("tau", LAGS)
def test_the_rate_loops_phase_margin_loses_the_motors_lag_and_the_holds(cf, analyses, tau):
    """``L(s) = kp / (s (tau s + 1))`` with the hold's half-period delay: crossover where
    ``kp = w sqrt(1 + (w tau)^2)``, phase margin ``90 deg - atan(w tau) - w h / 2``."""
    kp = cf.controller.pid.gains("rate", "roll").kp
    h = 1.0 / cf.controller.inner_rate_hz
    w2 = kp**2 if tau == 0.0 else (-1.0 + math.sqrt(1.0 + 4.0 * tau**2 * kp**2)) / (2.0 * tau**2)
    w = math.sqrt(w2)
    want = 90.0 - math.degrees(math.atan(w * tau)) - math.degrees(w * h / 2.0)
    assert analyses[tau].channels["roll_rate"].phase_margin_deg == pytest.approx(want, abs=0.5)


def test_the_phase_margins_shrink_as_the_motor_slows(analyses):
    """Where the motor's lag adds to the loop's at crossover: z (f_total straight through the
    motors), yaw (through its rate loop) and the rate axes."""
    for name in ("z", "yaw", "roll_rate", "pitch_rate", "yaw_rate"):
        pm = [analyses[tau].channels[name].phase_margin_deg for tau in LAGS]
        assert all(b < a for a, b in itertools.pairwise(pm)), (name, pm)


def test_the_separation_ratio_counts_the_motors_pole(analyses):
    ratios = []
    for tau in LAGS:
        a = analyses[tau]
        inner = [abs(e) for k in RATE_AXES for e in a.channels[k].eigenvalues]
        outer = [abs(e) for k in OUTER for e in a.channels[k].design_eigenvalues]
        fast = min(inner + ([1.0 / tau] if tau > 0 else []))
        assert a.separation_inner == pytest.approx(fast, rel=1e-12)
        assert a.separation_outer == pytest.approx(max(outer), rel=1e-12)
        assert a.separation_ratio == pytest.approx(fast / max(outer), rel=1e-12)
        assert a.separation_warning == (a.separation_ratio < 5.0)
        ratios.append(a.separation_ratio)
    # the outer loop's design model (eq. 4.10, inner loop ideal) has no motor in it
    outers = [analyses[tau].separation_outer for tau in LAGS]
    assert max(outers) == pytest.approx(min(outers), rel=1e-9)
    assert all(b < a for a, b in itertools.pairwise(ratios))
    assert not analyses[0.0].separation_warning  # the preset meets the 5-10 rule with instant thrust
    slow = analyses[0.1]  # 100 ms: the motors (10 1/s) are slower than every rate loop
    assert slow.separation_inner_from == "motors" and slow.separation_inner == pytest.approx(10.0)
    assert slow.separation_warning
    assert slow.to_dict()["separation"]["inner_from"] == "motors"


def test_without_motor_lag_the_design_and_flown_rate_axes_are_the_same(analyses):
    a = analyses[0.0]
    for name in RATE_AXES:
        np.testing.assert_allclose(a.channels[name].eigenvalues, a.channels[name].design_eigenvalues, rtol=1e-9)
    assert a.motor_time_constant == 0.0 and analyses[0.05].motor_time_constant == 0.05


def test_channels_agree_with_the_full_loop_when_the_inner_period_does_not_divide_the_outer(cf):
    """Inner 300 Hz, outer 100 Hz on a 1 ms step: updates every 3 and 10 steps (hyper-period 30)."""
    ctrl = dataclasses.replace(cf.controller, inner_rate_hz=300.0)
    a = nc.analyse(cf, vehicle=lagged(cf, 0.03), controller=ctrl)
    assert a.stable == all(ch.stable for ch in a.channels.values())
    for name in OUTER:
        for lam in a.channels[name].eigenvalues:
            assert np.min(np.abs(a.eigenvalues - lam)) <= 1e-6 * max(1.0, abs(lam)), (name, lam)


def test_the_dict_adds_keys_and_keeps_the_old_ones(analyses):
    d = analyses[0.05].to_dict()
    assert {"stable", "spectral_radius", "separation_ratio", "separation_warning", "outer_rate_hz",
            "inner_rate_hz", "channels"} <= set(d)  # fmt: skip
    assert d["motor_time_constant"] == 0.05 and set(d["separation"]) == {"inner", "inner_from", "outer", "outer_from"}
    for ch in d["channels"].values():
        assert {"eigenvalues", "stable", "gain_margin", "phase_margin_deg", "gain_margin_db",
                "conditionally_stable", "design_eigenvalues"} <= set(ch)  # fmt: skip
