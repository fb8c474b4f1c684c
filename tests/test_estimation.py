"""Sensors and estimators in the closed loop (issue 7, sec. 4.3.2), checked against theory:

* ideal estimation is the old loop, bit for bit, and its estimate is the true state;
* noise off, the complementary and Kalman filters reproduce the true state;
* the Kalman filter is consistent: its NEES over a long run lies in its chi-square bounds;
* a constant gyro bias b leaves the complementary filter the error b / (2 pi f_c);
* a motion-capture latency of L samples delays the estimate by L / rate;
* noise is a function of (seed, step, channel): reproducible, chunking-independent;
* the Crazyflie on realistic sensors still meets the hover and step targets;
* enough latency destabilises the loop, in the simulation and in the analysis;
* live changes in the engine; bad fields name their path.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

import nrotor_core as nc
from nrotor_core.engine import Engine
from nrotor_core.estimation import (
    EstimationConfig,
    estimation_errors,
    estimation_from_dict,
)
from nrotor_core.kernels import closed_loop as kcl
from nrotor_core.kernels import estimation as ke
from nrotor_core.references import Reference, Signal, reference_from_dict
from nrotor_core.simulation import allocate_records, setup_loop

PRESETS_DIR = Path(__file__).resolve().parent.parent / "presets"
HOVER = Reference()  # hover at (0, 0, 1), yaw 0
FAST = {"gyro": {"rate_hz": 1000}, "accelerometer": {"rate_hz": 1000}, "mocap": {"rate_hz": 1000}}


@pytest.fixture(scope="module")
def cf() -> nc.Preset:
    return nc.load_preset(PRESETS_DIR / "crazyflie2.yaml")


@pytest.fixture(scope="module")
def cf_est() -> nc.Preset:
    return nc.load_preset(PRESETS_DIR / "crazyflie2_estimation.yaml")


def est(**sections) -> EstimationConfig:
    return estimation_from_dict(sections)


def max_errors(result) -> dict:
    err = np.abs(estimation_errors(result.states, result.estimates))
    return {g: float(err[:, s].max()) for g, s in
            {"position": slice(0, 3), "velocity": slice(3, 6), "attitude": slice(6, 9)}.items()}  # fmt: skip


# ------------------------------------------------------------------ ideal
@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_ideal_estimation_is_the_true_state_and_the_old_loop(cf, kind):
    """The shipped section (realistic sensors, both estimators ideal) changes nothing: the same
    flight as with no section at all, bit for bit, and the estimate is the true state."""
    ctrl = dataclasses.replace(cf.controller, type=kind)
    assert cf.estimation.ideal and cf.estimation.gyro.noise > 0  # sensors given, but not used
    with_sensors = nc.simulate(cf, 6.0, controller=ctrl)
    without = nc.simulate(cf.replace(estimation=EstimationConfig()), 6.0, controller=ctrl)
    np.testing.assert_array_equal(with_sensors.estimates, with_sensors.states)
    for name in ("states", "commands", "thrusts", "internals"):
        np.testing.assert_array_equal(getattr(with_sensors, name), getattr(without, name))
    assert with_sensors.estimation_metrics() == {"position": 0.0, "velocity": 0.0, "attitude": 0.0, "euler_rates": 0.0}


def test_default_section_is_ideal_and_round_trips():
    cfg = estimation_from_dict(None)
    assert cfg == EstimationConfig() and cfg.ideal
    assert estimation_from_dict(cfg.to_dict()) == cfg
    assert cfg.attitude.estimator == "ideal" and cfg.position.estimator == "ideal"
    assert cfg.gyro.rate_hz == 1000 and cfg.mocap.rate_hz == 100 and cfg.mocap.latency == 0


# -------------------------------------------------------------- noise off
def test_noise_off_estimators_reproduce_the_true_state_at_hover(cf):
    """Converged start, exact sensors: at hover both filters stay on the truth (to rounding)."""
    e = est(sensors=FAST, attitude={"estimator": "complementary", "source": "accelerometer"},
            position={"estimator": "kalman"})  # fmt: skip
    r = nc.simulate(cf, 3.0, reference=HOVER, estimation=e)
    assert r.crash is None
    for group, err in max_errors(r).items():
        assert err < 1e-9, group


@pytest.mark.parametrize("use_accelerometer", [True, False])
def test_noise_off_estimators_follow_steps_in_x_and_yaw(cf, use_accelerometer):
    """A 1 m x step and a 90 deg yaw step with exact 1 kHz sensors: the estimate stays within
    the gyro integration's discretisation error (1 ms steps at up to 3 rad/s: a few mrad) of
    the truth."""
    e = est(sensors=FAST, attitude={"estimator": "complementary", "source": "mocap"},
            position={"estimator": "kalman", "use_accelerometer": use_accelerometer,
                      "process_noise": 0.5 if use_accelerometer else 50.0, "measurement_noise": 1e-4})  # fmt: skip
    steps = reference_from_dict(
        {
            "x": {"type": "step", "initial": 0.0, "final": 1.0, "time": 1.0},
            "z": 1.0,
            "yaw": {"type": "step", "initial": 0.0, "final": 1.5708, "time": 5.0},
        }
    )
    r = nc.simulate(cf, 8.0, estimation=e, reference=steps)
    assert r.crash is None
    err = max_errors(r)
    assert err["position"] < 1e-4
    assert err["velocity"] < (2e-3 if use_accelerometer else 2e-2)
    assert err["attitude"] < 5e-3  # 0.3 % of the yaw step
    assert r.metrics()["x"]["overshoot_percent"] < 10.0


# ------------------------------------------------------------ consistency
def test_kalman_nees_is_within_its_chi_square_bounds(cf):
    """Hover with attitude ideal, so the filter's model (accelerometer noise as the input noise,
    motion-capture noise as R) is the truth's. The NEES e' P^-1 e of the 6-state [p, v], sampled
    every 0.25 s (much longer than the filter's correlation time) over 60 s, must average 6:
    240 samples, 1440 degrees of freedom, two-sided 99 % bounds."""
    sigma_a, sigma_m = 0.05, 0.002
    e = est(seed=7, sensors={"accelerometer": {"noise": sigma_a}, "gyro": {"noise": 0.005},
                             "mocap": {"position_noise": sigma_m, "dropout": 0.2}},
            position={"estimator": "kalman", "process_noise": sigma_a, "measurement_noise": sigma_m})  # fmt: skip
    su = setup_loop(cf.replace(reference=HOVER, estimation=e))
    x, motor, cmd, mem, emem = su.initial()
    chunk, n_samples = 250, 240
    rec = allocate_records(chunk + 2, motor.size)
    status = np.zeros(3)
    nees = []
    for i in range(n_samples):
        rows = kcl.closed_loop(x, motor, cmd, mem, emem, i * chunk, chunk, su.dt, *su.kernel_args(), 1, *rec, status)
        assert status[0] == 0
        err = rec[6][rows - 1, :6] - rec[1][rows - 1, :6]  # estimate - truth at the chunk's last step
        total = 0.0
        for axis in range(3):
            ppp, ppv, pvv = emem[ke.M_P + 3 * axis : ke.M_P + 3 * axis + 3]
            P = np.array([[ppp, ppv], [ppv, pvv]])
            d = np.array([err[axis], err[3 + axis]])
            total += d @ np.linalg.solve(P, d)
        nees.append(total)
    dof = 6 * n_samples
    lo, hi = stats.chi2.ppf([0.005, 0.995], dof) / n_samples
    assert lo < np.mean(nees) < hi, (np.mean(nees), lo, hi)


@pytest.mark.parametrize("source, crossover_hz", [("mocap", 0.5), ("mocap", 2.0), ("accelerometer", 0.5)])
def test_complementary_filter_error_against_a_constant_gyro_bias(cf, source, crossover_hz):
    """psi_hat' = T^-1 (omega + b) + k (psi - psi_hat) settles at psi_hat - psi = b / k, k = 2 pi f_c.

    (With the accelerometer as the source only a low crossover flies: without body drag the
    accelerometer senses thrust along body z only, so it reads "level" whatever the tilt
    (Leishman et al., IEEE Control Systems 2014); at 2 Hz the position loop then loses the
    tilt it acts through and the vehicle crashes. That is the physics, not a defect.)"""
    b = np.array([0.02, -0.03, 0.015])
    k = 2 * math.pi * crossover_hz
    e = est(sensors={"gyro": {"bias": b.tolist()}},
            attitude={"estimator": "complementary", "source": source, "crossover_hz": crossover_hz})  # fmt: skip
    r = nc.simulate(cf, 10.0, reference=HOVER, estimation=e)
    assert r.crash is None
    err = estimation_errors(r.states, r.estimates)[-1000:, 6:9].mean(axis=0)  # last second
    np.testing.assert_allclose(err, b / k, rtol=0.03)
    # the vehicle itself levels out: the position loop absorbs the attitude offset
    assert np.max(np.abs(r.states[-1000:, 6:8])) < 0.2 * np.max(np.abs(b[:2] / k))


def lag_steps(truth, estimate, max_shift=150):
    """The shift s (plant steps) that best explains estimate[k] = truth[k - s], least squares."""
    costs = [np.mean((estimate[s:] - truth[: len(truth) - s]) ** 2) for s in range(max_shift)]
    return int(np.argmin(costs))


def test_mocap_latency_delays_the_estimate(cf):
    """A Kalman filter that trusts the motion capture (R small, constant-velocity model, no
    accelerometer) follows the measurement; a latency of L samples at 100 Hz then delays its
    estimate of a moving vehicle by L / 100 s more than without latency."""
    ref = HOVER.replace_channel("x", Signal("sine", {"offset": 0.0, "amplitude": 0.3, "period": 2.0}))
    lags = {}
    for latency in (0, 3):
        e = est(sensors={"mocap": {"rate_hz": 100, "latency": latency}},
                position={"estimator": "kalman", "use_accelerometer": False, "process_noise": 50.0,
                          "measurement_noise": 1e-4})  # fmt: skip
        r = nc.simulate(cf, 6.0, reference=ref, estimation=e)
        assert r.crash is None
        keep = r.t > 2.0
        lags[latency] = lag_steps(r.states[keep, 0], r.estimates[keep, 0]) * cf.simulation.dt
    assert lags[0] < 0.006  # within a sample of the truth
    assert lags[3] - lags[0] == pytest.approx(3 / 100, abs=0.002)


# ------------------------------------------------------------------- noise
def test_noise_is_reproducible_seeded_and_independent_of_chunking(cf_est):
    a = nc.simulate(cf_est, 2.0)
    b = nc.simulate(cf_est, 2.0)
    np.testing.assert_array_equal(a.estimates, b.estimates)
    np.testing.assert_array_equal(a.states, b.states)
    other = nc.simulate(cf_est.replace(estimation=dataclasses.replace(cf_est.estimation, seed=1)), 2.0)
    assert not np.array_equal(a.estimates, other.estimates)
    # engine, stepped in uneven chunks, one history row per step
    eng = Engine(cf_est, record_hz=1000.0)
    try:
        for n in (137, 1000, 863):
            assert eng.step(n) == n
        h = eng.history()
    finally:
        eng.stop()
    assert h["t"].size == 2000
    np.testing.assert_array_equal(h["estimate"], a.estimates[:2000])
    np.testing.assert_array_equal(h["state"], a.states[:2000])


def test_gaussian_draws_have_unit_variance_and_no_correlation():
    from numba import njit

    @njit
    def draws(seed, n, channel):
        out = np.empty(n)
        for k in range(n):
            out[k] = ke.gauss(seed, k, channel)
        return out

    x, y = draws(3, 200_000, 0), draws(3, 200_000, 1)
    assert abs(x.mean()) < 0.01 and abs(x.std() - 1.0) < 0.01
    assert abs(np.corrcoef(x, y)[0, 1]) < 0.01 and abs(np.corrcoef(x[1:], x[:-1])[0, 1]) < 0.01
    assert stats.kstest(x, "norm").pvalue > 1e-3


# ---------------------------------------------------------------- targets
@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_crazyflie_on_realistic_sensors_meets_hover_and_step_targets(cf_est, kind):
    """Both estimators on, BMI088 and motion-capture noise, biases, 10 ms latency, 1 % dropouts.
    Hover within 2 cm; 1 m x and z steps and a 90 deg yaw step: overshoot < 10 %, 2 %
    settling < 3 s (the bounds of the ideal-state tests, not loosened)."""
    ctrl = dataclasses.replace(cf_est.controller, type=kind)
    r = nc.simulate(cf_est, 10.0, controller=ctrl, reference=HOVER)
    assert r.crash is None
    assert np.max(np.linalg.norm(r.states[:, :3] - r.references[:, :3], axis=1)) < 0.02
    rms = r.estimation_metrics()
    assert 0 < rms["position"] < 0.002 and 0 < rms["attitude"] < 0.01
    steps = {"x": Signal("step", {"initial": 0.0, "final": 1.0, "time": 1.0}),
             "z": Signal("step", {"initial": 1.0, "final": 2.0, "time": 1.0}),
             "yaw": Signal("step", {"initial": 0.0, "final": math.pi / 2, "time": 1.0})}  # fmt: skip
    for channel, signal in steps.items():
        r = nc.simulate(cf_est, 10.0, controller=ctrl, reference=HOVER.replace_channel(channel, signal))
        assert r.crash is None, channel
        m = r.metrics()[channel]
        assert m["overshoot_percent"] < 10.0, (channel, m)
        assert m["settling_time"] is not None and m["settling_time"] < 3.0, (channel, m)


def test_latency_destabilises_the_loop_in_simulation_and_analysis(cf_est):
    """10 ms of motion-capture latency flies; 150 ms (15 samples at 100 Hz) crashes, and the
    linearised loop with the estimators' states (delay line included) says so too."""
    slow = dataclasses.replace(cf_est.estimation, mocap=dataclasses.replace(cf_est.estimation.mocap, latency=15))
    bad = cf_est.replace(estimation=slow, reference=HOVER)
    r = nc.simulate(bad, 10.0)
    assert r.crash is not None
    assert not nc.analyse(bad).stable
    good = nc.analyse(cf_est.replace(reference=HOVER))
    assert good.stable and good.spectral_radius < 1.0


# ----------------------------------------------------------------- engine
def test_engine_live_estimation_change_reset_and_bad_value(cf):
    eng = Engine(cf)
    try:
        eng.step(300)
        snap = eng.snapshot()
        np.testing.assert_array_equal(snap.estimate, snap.state)
        change = {"estimation": {"attitude": {"estimator": "complementary", "source": "mocap"},
                                 "position": {"estimator": "kalman"},
                                 "sensors": {"gyro": {"noise": 0.01}, "mocap": {"position_noise": 0.001}}}}  # fmt: skip
        ch = eng.submit(change)
        eng.step(1)
        assert ch.wait(5.0)
        assert eng.preset.estimation.position.estimator == "kalman"
        first = eng.snapshot()  # switched on converged at the true state
        assert np.max(np.abs(first.estimate[:3] - first.state[:3])) < 1e-3
        eng.step(2000)
        snap = eng.snapshot()
        assert eng.status != "crashed"
        assert not np.array_equal(snap.estimate, snap.state)
        assert np.max(np.abs(snap.estimate[:3] - snap.state[:3])) < 0.01
        h = eng.history(seconds=1.0)
        assert h["estimate"].shape == h["state"].shape
        # the preset's x step at 1 s: up to v * latency = ~1.5 m/s * 10 ms behind while it flies
        assert 0 < np.max(np.abs(h["estimate"][:, 0] - h["state"][:, 0])) < 0.05
        with pytest.raises(nc.PresetError) as info:
            eng.submit({"estimation": {"sensors": {"mocap": {"latency": 99}}}})
        assert info.value.path == "estimation.sensors.mocap.latency"
        assert eng.preset.estimation.mocap.latency == cf.estimation.mocap.latency
        eng.reset()
        snap = eng.snapshot()
        np.testing.assert_array_equal(snap.estimate[:6], snap.state[:6])
    finally:
        eng.stop()


# ------------------------------------------------------------- validation
BAD = [
    ({"seed": -1}, "estimation.seed"),
    ({"seed": 1.5}, "estimation.seed"),
    ({"sensors": {"gyro": {"rate_hz": 0}}}, "estimation.sensors.gyro.rate_hz"),
    ({"sensors": {"gyro": {"noise": -0.1}}}, "estimation.sensors.gyro.noise"),
    ({"sensors": {"gyro": {"bias": [0, 0]}}}, "estimation.sensors.gyro.bias"),
    ({"sensors": {"gyro": {"bias_walk": "lots"}}}, "estimation.sensors.gyro.bias_walk"),
    ({"sensors": {"accelerometer": {"noise": float("nan")}}}, "estimation.sensors.accelerometer.noise"),
    ({"sensors": {"accelerometer": {"bias": [0, 0, 1e3]}}}, "estimation.sensors.accelerometer.bias[2]"),
    ({"sensors": {"mocap": {"latency": 51}}}, "estimation.sensors.mocap.latency"),
    ({"sensors": {"mocap": {"latency": 1.0}}}, "estimation.sensors.mocap.latency"),
    ({"sensors": {"mocap": {"dropout": 1.0}}}, "estimation.sensors.mocap.dropout"),
    ({"sensors": {"mocap": {"position_noise": 2.0}}}, "estimation.sensors.mocap.position_noise"),
    ({"sensors": {"mocap": {"latancy": 1}}}, "estimation.sensors.mocap.latancy"),
    ({"sensors": {"sonar": {}}}, "estimation.sensors.sonar"),
    ({"attitude": {"estimator": "kalman"}}, "estimation.attitude.estimator"),
    ({"attitude": {"source": "gps"}}, "estimation.attitude.source"),
    ({"attitude": {"crossover_hz": 0}}, "estimation.attitude.crossover_hz"),
    ({"attitude": {"crossover_hz": 50.0}, "sensors": {"gyro": {"rate_hz": 100}}}, "estimation.attitude.crossover_hz"),
    ({"position": {"estimator": "ekf2"}}, "estimation.position.estimator"),
    ({"position": {"measurement_noise": 0}}, "estimation.position.measurement_noise"),
    ({"position": {"use_accelerometer": "yes"}}, "estimation.position.use_accelerometer"),
    ({"positon": {}}, "estimation.positon"),
]


@pytest.mark.parametrize("section, path", BAD, ids=[p for _, p in BAD])
def test_bad_estimation_fields_name_their_path(cf, section, path):
    with pytest.raises(nc.PresetError) as info:
        nc.preset_from_dict({**cf.to_dict(), "estimation": section})
    assert info.value.path == path
    assert path in str(info.value)


def test_simulate_json_reports_estimation(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "nrotor_core.cli", "simulate", str(PRESETS_DIR / "crazyflie2_estimation.yaml"),
         "--duration", "1", "--json"], capture_output=True, text=True, check=True)  # fmt: skip
    payload = json.loads(out.stdout)
    assert {"preset", "duration", "crashed", "metrics", "events"} <= set(payload)
    e = payload["estimation"]
    assert e["estimators"] == {"attitude": "complementary", "position": "kalman"}
    assert set(e["rms"]) == {"position", "velocity", "attitude", "euler_rates"}
    assert 0 < e["rms"]["position"] < 0.01


def test_a_scenario_event_raising_the_latency_destabilises_a_flying_loop(cf_est):
    """``estimation`` is a scenario action: the loop flies on 10 ms of latency until an event at
    3 s raises it to 150 ms (unstable, see the test above); the crash comes only after it."""
    data = cf_est.replace(reference=HOVER).to_dict()
    data["scenario"] = [{"t": 3.0, "estimation": {"sensors": {"mocap": {"latency": 15}}}}]
    r = nc.simulate(nc.preset_from_dict(data), 12.0)
    assert [text for _, text in r.events] and r.events[0][0] == pytest.approx(3.0)
    assert r.crash is not None and r.crash.time > 3.0
    assert np.abs(r.states[r.t < 3.0, 0:3] - r.references[r.t < 3.0, 0:3]).max() < 0.02
