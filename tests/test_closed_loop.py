"""Closed-loop simulation (sec. 3.1, 4.3) on the Crazyflie preset: step responses of both
controllers, robustness to a wrong model, sample rates, ground contact and crashes,
the CSV export and the parallel batch.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import ThreadpoolController

import nrotor_core as nc
from nrotor_core.batch import one_blas_thread, setup_processes, simulate_batch
from nrotor_core.config.scenario import Event
from nrotor_core.kernels import closed_loop as kcl
from nrotor_core.packing import DESIGNS
from nrotor_core.references import Reference, Signal, reference_from_dict
from nrotor_core.simulation import fly, simulate

PRESETS_DIR = Path(__file__).resolve().parent.parent / "presets"

TYPES = ["pid", "lqr"]
STEPS = {
    "x": Signal("step", {"initial": 0.0, "final": 1.0, "time": 1.0}),
    "y": Signal("step", {"initial": 0.0, "final": 1.0, "time": 1.0}),
    "z": Signal("step", {"initial": 1.0, "final": 2.0, "time": 1.0}),
    "yaw": Signal("step", {"initial": 0.0, "final": math.pi / 2, "time": 1.0}),
}
#: hover at (0, 0, 1), yaw 0: the base of every reference here (the preset file has its own steps)
HOVER = Reference()
RATES = {"continuous": ("continuous", "continuous"), "outer100_inner500": (100.0, 500.0)}


@pytest.fixture(scope="module")
def preset() -> nc.Preset:
    return nc.load_preset(PRESETS_DIR / "crazyflie2.yaml")


def controller(preset, kind, **changes):
    return dataclasses.replace(preset.controller, type=kind, **changes)


def assert_clean(result):
    for name in ("t", "states", "references", "commands", "thrusts", "internals", "estimates", "body_rates"):
        assert np.all(np.isfinite(getattr(result, name))), name


def hover_error(result):
    return float(np.linalg.norm(result.states[-1, :3] - result.references[-1, :3]))


# ------------------------------------------------------------------ steps
@pytest.mark.parametrize("rates", list(RATES))
@pytest.mark.parametrize("kind", TYPES)
@pytest.mark.parametrize("channel", list(STEPS))
def test_step_response_overshoot_and_settling(preset, kind, channel, rates):
    outer, inner = RATES[rates]
    ctrl = controller(preset, kind, outer_rate_hz=outer, inner_rate_hz=inner)
    ref = HOVER.replace_channel(channel, STEPS[channel])
    r = simulate(preset, 10.0, controller=ctrl, reference=ref)
    assert r.crash is None
    assert_clean(r)
    assert r.t[-1] == pytest.approx(10.0)
    m = r.metrics()[channel]
    assert m["step"] and m["step_time"] == pytest.approx(1.0)
    assert m["step_size"] == pytest.approx(1.0 if channel != "yaw" else math.pi / 2)
    assert m["overshoot_percent"] < 10.0
    assert m["settling_time"] is not None and m["settling_time"] < 3.0
    # the response really reaches the target (2 % band), not just stays still
    col = {"x": 0, "y": 1, "z": 2, "yaw": 8}[channel]
    assert abs(r.states[-1, col] - r.references[-1, list(STEPS).index(channel)]) < 0.02 * m["step_size"]
    # the other position channels stay near their references
    others = [c for c in range(3) if c != col]
    assert np.max(np.abs(r.states[:, others] - r.references[:, others])) < 0.1


@pytest.mark.parametrize("kind", TYPES)
def test_x_step_at_yaw_90_deg_goes_along_inertial_x(preset, kind):
    """The outer loop rotates the inertial error by the measured yaw (Fig. 4.3)."""
    ref = HOVER.replace_channel("x", STEPS["x"]).replace_channel(
        "yaw", Signal("constant", {"value": math.pi / 2}))  # fmt: skip
    sim = dataclasses.replace(preset.simulation, attitude=(0.0, 0.0, math.pi / 2))
    r = simulate(preset, 10.0, controller=controller(preset, kind), reference=ref, simulation=sim)
    assert r.crash is None
    m = r.metrics()["x"]
    assert m["overshoot_percent"] < 10.0 and m["settling_time"] < 3.0
    assert np.max(np.abs(r.states[:, 1])) < 0.05  # no excursion in y
    assert np.max(np.abs(r.states[:, 8] - math.pi / 2)) < 0.05


@pytest.mark.parametrize("kind", TYPES)
def test_yaw_step_across_180_deg_turns_the_short_way(preset, kind):
    """170 deg to -170 deg is a +20 deg turn through 180 deg, not -340 deg (wrapped yaw error)."""
    a, b = math.radians(170.0), math.radians(-170.0)
    ref = HOVER.replace_channel("yaw", Signal("step", {"initial": a, "final": b, "time": 1.0}))
    sim = dataclasses.replace(preset.simulation, attitude=(0.0, 0.0, a))
    r = simulate(preset, 6.0, controller=controller(preset, kind), reference=ref, simulation=sim)
    assert r.crash is None
    off_180 = np.abs(((r.states[:, 8] - math.pi) + math.pi) % (2 * math.pi) - math.pi)  # distance to 180 deg
    assert np.max(off_180) <= math.radians(10.0) + 1e-9 + math.radians(2.0)  # at most a 10 % overshoot
    assert abs(((r.states[-1, 8] - b) + math.pi) % (2 * math.pi) - math.pi) < math.radians(0.4)


# ------------------------------------------------------------------ wrong model
@pytest.mark.parametrize("kind", TYPES)
def test_true_mass_30_percent_above_the_model_is_compensated(preset, kind):
    veh = preset.vehicle
    heavy = veh.replace(mass=1.3 * veh.mass)
    ctrl = controller(preset, kind, model={"mass": veh.mass})
    r = simulate(preset, 15.0, vehicle=heavy, controller=ctrl, reference=HOVER)
    assert r.crash is None
    assert_clean(r)
    # the feed-forward m_c g is 23 % short of the true weight, so the vehicle first sinks
    assert r.states[:, 2].min() < 1.0 - 1e-3
    assert hover_error(r) < 0.02
    # and at the end the rotors carry the true weight
    assert r.thrusts[-1].sum() == pytest.approx(heavy.weight, rel=1e-3)


@pytest.mark.parametrize("kind", TYPES)
def test_unknown_70_percent_rotor_is_compensated(preset, kind):
    veh = preset.vehicle
    damaged = veh.with_rotor(0, efficiency=0.7)
    ctrl = controller(preset, kind, model={"efficiency": [1.0, 1.0, 1.0, 1.0]})
    r = simulate(preset, 15.0, vehicle=damaged, controller=ctrl, reference=HOVER)
    assert r.crash is None
    assert_clean(r)
    # the controller does not know: at first the vehicle tilts and drifts
    assert np.max(np.abs(r.states[:, 6:8])) > 1e-3
    assert hover_error(r) < 0.02
    # at the end it hovers level with zero net torque from the produced thrusts (eq. 4.1)
    w = nc.layout_matrix(damaged) @ r.thrusts[-1]
    assert w[0] == pytest.approx(damaged.weight, rel=1e-3)
    np.testing.assert_allclose(w[1:], 0.0, atol=1e-3 * damaged.weight * 0.0325)


# ------------------------------------------------------------------ rate-loop anti-windup
def _hexa_yaw_step(kind):
    """The PPNNPN hexa (yaw authority 0.183 N m at hover) with a strong rate integral on yaw."""
    p = nc.load_preset(PRESETS_DIR / "demo_hexa_rotor_failure.yaml").replace(scenario=())
    c = p.controller
    rate = dict(c.lqr.rate)
    rate["yaw"] = dataclasses.replace(rate["yaw"], Q=(1.0, 1.0e4))
    ctrl = dataclasses.replace(c, type=kind, lqr=dataclasses.replace(c.lqr, rate=rate),
                               pid=c.pid.with_gain("rate", "yaw", ki=1000.0))  # fmt: skip
    ref = HOVER.replace_channel("z", Signal("constant", {"value": 1.5})).replace_channel("yaw", STEPS["yaw"])
    return p, ctrl, ref


@pytest.mark.parametrize("kind", TYPES)
def test_saturated_yaw_step_on_the_ppnnpn_hexa_settles_without_a_limit_cycle(kind):
    """A 90 deg yaw step asks for more yaw torque than the allocation gives; without anti-windup the
    rate integrator (LQR Q [1, 1e4], PID ki 1000) wound the request past 2000 N m into a limit cycle."""
    p, ctrl, ref = _hexa_yaw_step(kind)
    r = simulate(p, 10.0, controller=ctrl, reference=ref)
    assert r.crash is None
    assert_clean(r)
    m = r.metrics()["yaw"]
    assert m["overshoot_percent"] < 10.0
    assert m["settling_time"] is not None and m["settling_time"] < 3.0
    late = r.t > 6.0
    assert np.max(np.abs(r.states[late, 8] - math.pi / 2)) < math.radians(0.5)
    # the held torque request never exceeds what the allocation delivers about z (0.183 N m) ...
    tau_lo, tau_hi = nc.control.torque_authority(p.vehicle)[2]
    tau_z = r.internals[:, 6]
    assert np.all((tau_z >= tau_lo - 1e-12) & (tau_z <= tau_hi + 1e-12))
    assert np.max(np.abs(tau_z)) == pytest.approx(tau_hi, rel=1e-6)  # it did saturate
    # ... and once settled it is back near zero, not cycling between the limits
    assert np.max(np.abs(tau_z[late])) < 0.01 * tau_hi
    assert np.max(np.abs(r.states[:, :3] - r.references[:, :3])) < 0.05


# ------------------------------------------------------------------ sample rates
@pytest.mark.parametrize("low_rate", [3.0, 2.0])
def test_pid_with_a_low_outer_rate_crashes_cleanly(preset, low_rate):
    """The PID gains are continuous designs; held for 1/3 s they destabilise the 1 m x step.

    (At 10 and 8 Hz the step is still flown; around 4-5 Hz it overshoots wildly;
    at 3.5 Hz and below it crashes.)
    """
    ref = HOVER.replace_channel("x", STEPS["x"])
    ok = simulate(preset, 10.0, controller=controller(preset, "pid", outer_rate_hz=10.0), reference=ref)
    assert ok.crash is None and ok.metrics()["x"]["overshoot_percent"] < 10.0
    r = simulate(preset, 10.0, controller=controller(preset, "pid", outer_rate_hz=low_rate), reference=ref)
    assert r.crash is not None
    assert 1.0 < r.crash.time < 10.0
    assert r.t[-1] == pytest.approx(r.crash.time)
    assert r.t[-1] < 10.0 - 1.0
    assert_clean(r)
    assert r.crash.reason


def test_lqr_designed_at_a_3_hz_outer_loop_still_flies(preset):
    """dlqr on the ZOH model at the loop's own rate accounts for the hold, where the PID does not."""
    ref = HOVER.replace_channel("x", STEPS["x"])
    r = simulate(preset, 10.0, controller=controller(preset, "lqr", outer_rate_hz=3.0), reference=ref)
    assert r.crash is None
    assert abs(r.states[-1, 0] - 1.0) < 0.02


def test_outer_loop_output_is_held_between_updates(preset):
    """At 10 Hz outer / 1 kHz plant the omega_ref and f_total columns change only every 100 steps."""
    ref = HOVER.replace_channel("x", STEPS["x"])
    r = simulate(preset, 3.0, controller=controller(preset, "pid", outer_rate_hz=10.0), reference=ref)
    k = np.arange(len(r.t))
    changes = np.flatnonzero(np.any(np.diff(r.internals[:, :4], axis=0) != 0.0, axis=1)) + 1
    assert len(changes) > 5
    assert np.all(k[changes] % 100 == 0)


# ------------------------------------------------------------------ ground
@pytest.mark.parametrize("kind", TYPES)
def test_ground_start_takes_off_to_the_reference(preset, kind):
    sim = dataclasses.replace(preset.simulation, start="ground")
    r = simulate(preset, 10.0, controller=controller(preset, kind), simulation=sim, reference=HOVER)
    assert r.crash is None
    assert_clean(r)
    assert r.states[0, 2] == 0.0 and np.all(r.thrusts[0] == 0.0)  # at rest, motors off
    assert r.states[:, 2].min() >= 0.0  # the ground carries it: never below z = 0
    assert abs(r.states[-1, 2] - 1.0) < 0.02
    assert hover_error(r) < 0.02


def test_free_fall_from_3_m_crashes_at_the_free_fall_speed(preset):
    """A reference far below commands zero thrust: free fall, v = sqrt(2 g h) at t = sqrt(2 h / g)."""
    h, g = 3.0, preset.vehicle.gravity
    sim = dataclasses.replace(preset.simulation, position=(0.0, 0.0, h))
    ref = HOVER.replace_channel("z", Signal("constant", {"value": -50.0}))
    r = simulate(preset, 5.0, reference=ref, simulation=sim)
    assert np.all(r.thrusts == 0.0)
    assert r.crash is not None and r.crash.code == kcl.CRASH_SPEED
    v, t_hit = math.sqrt(2 * g * h), math.sqrt(2 * h / g)
    dt = sim.dt
    assert v <= r.crash.value <= v + 2 * g * dt
    assert t_hit <= r.crash.time <= t_hit + 2 * dt
    assert "hit the ground" in r.crash.reason and f"{r.crash.value:.3g}" in r.crash.reason
    assert r.states[-1, 5] == pytest.approx(-r.crash.value)
    assert r.states[-1, 2] < 0.0


@pytest.mark.parametrize("kind", TYPES)
def test_diving_at_15_m_s_from_3_m_crashes_even_at_full_thrust(preset, kind):
    """Full thrust decelerates at most a = (sum thrust_max - m g) / m, so v^2 >= v0^2 - 2 a h at the ground."""
    veh = preset.vehicle
    h, v0 = 3.0, 15.0
    a_max = (veh.thrust_max.sum() - veh.weight) / veh.mass
    sim = dataclasses.replace(preset.simulation, position=(0.0, 0.0, h), velocity=(0.0, 0.0, -v0))
    r = simulate(preset, 5.0, controller=controller(preset, kind), simulation=sim, reference=HOVER)
    assert r.crash is not None and r.crash.code == kcl.CRASH_SPEED
    # energy bound over the distance actually fallen (the crash is detected just below z = 0)
    fallen = h - r.states[-1, 2]
    v_min, v_free = math.sqrt(v0**2 - 2 * a_max * fallen), math.sqrt(v0**2 + 2 * veh.gravity * fallen)
    assert v_min * (1 - 1e-9) <= r.crash.value <= v_free
    # and it did brake: slower than free fall
    assert r.crash.value < math.sqrt(v0**2 + 2 * veh.gravity * h) - 1.0
    assert "hit the ground" in r.crash.reason
    assert_clean(r)


@pytest.mark.parametrize("kind", TYPES)
def test_slow_landing_rests_on_the_ground(preset, kind):
    """Below touchdown_speed the vehicle lands: no crash, z = 0, flat, at rest."""
    sim = dataclasses.replace(preset.simulation, position=(0.0, 0.0, 0.2))
    ref = HOVER.replace_channel("z", Signal("constant", {"value": -0.05}))
    r = simulate(preset, 5.0, controller=controller(preset, kind), reference=ref, simulation=sim)
    assert r.crash is None
    first = np.flatnonzero(r.states[:, 2] == 0.0)[0]
    assert 0.0 < -r.states[first - 1, 5] < sim.touchdown_speed  # the touchdown was slow enough
    # it stays down: the braking thrust held until the next outer update may lift it by
    # micrometres, but it does not take off again towards a reference below the ground
    assert np.max(r.states[first:, 2]) < 1e-3
    assert r.states[-1, 2] == 0.0
    np.testing.assert_array_equal(r.states[-1, 3:6], 0.0)
    assert abs(r.states[-1, 6]) < 1e-9 and abs(r.states[-1, 7]) < 1e-9


def test_leaving_the_box_is_a_bounds_crash(preset):
    sim = dataclasses.replace(preset.simulation, bounds=2.0)
    ref = HOVER.replace_channel("x", Signal("step", {"initial": 0.0, "final": 5.0, "time": 0.5}))
    r = simulate(preset, 10.0, reference=ref, simulation=sim)
    assert r.crash is not None and r.crash.code == kcl.CRASH_BOUNDS
    assert abs(r.states[-1, 0]) > 2.0
    assert_clean(r)


# ------------------------------------------------------------------ CSV
def test_csv_has_the_documented_columns_and_ends_in_the_crash_state(preset, tmp_path):
    sim = dataclasses.replace(preset.simulation, position=(0.0, 0.0, 3.0), velocity=(0.0, 0.0, -5.0))
    ref = HOVER.replace_channel("z", Signal("constant", {"value": -50.0}))
    r = simulate(preset, 5.0, reference=ref, simulation=sim)
    assert r.crash is not None and r.crash.code == kcl.CRASH_SPEED
    path = tmp_path / "run.csv"
    r.to_csv(path)
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert header == [
        "t", "px", "py", "pz", "vx", "vy", "vz", "roll", "pitch", "yaw",
        "roll_dot", "pitch_dot", "yaw_dot", "ref_x", "ref_y", "ref_z", "ref_yaw", "f1", "f2", "f3", "f4",
        "omega_x", "omega_y", "omega_z",
    ]  # fmt: skip
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (len(r.t), 24) and np.isfinite(data).all()
    last = data[-1]
    assert last[0] == pytest.approx(r.crash.time, abs=1e-9)
    assert last[3] < 0.0  # pz below the ground
    assert -last[6] == pytest.approx(r.crash.value, rel=1e-8)  # vz: the touchdown speed
    # hand check of the touchdown speed: v^2 = v0^2 + 2 g h with zero thrust
    v = math.sqrt(5.0**2 + 2 * preset.vehicle.gravity * 3.0)
    assert v <= -last[6] <= v + 2 * preset.vehicle.gravity * sim.dt
    np.testing.assert_allclose(data[:, 0], r.t, atol=1e-9)
    np.testing.assert_allclose(data[:, 1:13], r.states, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(data[:, 13:17], r.references, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(data[:, 17:21], r.thrusts, rtol=1e-8, atol=1e-12)
    # the body rates of eq. 2.8: omega = T(psi) psi_dot (eq. 2.11) wherever the state is away from the lock
    omega = np.array([nc.euler_rate_matrix(s[6:9]) @ s[9:12] for s in r.states])
    np.testing.assert_allclose(data[:, 21:], omega, rtol=1e-6, atol=1e-7)


def test_references_in_the_result_follow_the_reference_signals(preset):
    ref = HOVER.replace_channel("x", Signal("sine", {"offset": 0.2, "amplitude": 0.3, "period": 4.0}))
    ref = ref.replace_channel("z", Signal("sawtooth", {"offset": 1.0, "amplitude": 0.2, "period": 2.5}))
    r = simulate(preset, 6.0, reference=ref)
    t = r.t
    np.testing.assert_allclose(r.references[:, 0], 0.2 + 0.3 * np.sin(2 * np.pi * t / 4.0), atol=1e-12)
    phase = t / 2.5 - np.floor(t / 2.5)
    np.testing.assert_allclose(r.references[:, 2], 1.0 + 0.2 * (2 * phase - 1), atol=1e-12)


def test_record_every_keeps_every_nth_step(preset):
    sim = dataclasses.replace(preset.simulation, record_every=10)
    r = simulate(preset, 2.0, simulation=sim, reference=HOVER)
    np.testing.assert_allclose(np.diff(r.t), 10 * sim.dt, rtol=1e-9)
    assert r.t[0] == 0.0 and r.t[-1] == pytest.approx(2.0)


# ------------------------------------------------------------------ batch
def _variants(preset):
    veh = preset.vehicle
    return [
        preset.replace(name="pid x step", reference=HOVER.replace_channel("x", STEPS["x"])),
        preset.replace(
            name="lqr heavy yaw step",
            vehicle=veh.replace(mass=1.2 * veh.mass),
            controller=controller(preset, "lqr", model={"mass": veh.mass}),
            reference=HOVER.replace_channel("yaw", STEPS["yaw"]),
            simulation=dataclasses.replace(preset.simulation, duration=6.0),
        ),
        preset.replace(
            name="pid damaged rotor, 50 Hz",
            vehicle=veh.with_rotor(2, efficiency=0.8),
            controller=controller(preset, "pid", outer_rate_hz=50.0, model={"efficiency": [1, 1, 1, 1]}),
            reference=HOVER.replace_channel("z", STEPS["z"]),
        ),
    ]


def assert_same_result(a, b):
    assert len(a.t) == len(b.t)
    for name in ("t", "states", "references", "commands", "thrusts", "internals", "body_rates"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-12, err_msg=name)
    np.testing.assert_array_equal(a.attitude_references, b.attitude_references)  # NaN under LQR in both
    np.testing.assert_array_equal(a.saturated, b.saturated)
    assert (a.crash is None) == (b.crash is None)
    if a.crash is not None:
        assert a.crash.code == b.crash.code and a.crash.time == pytest.approx(b.crash.time, abs=1e-12)


def test_batch_equals_simulate_on_each(preset):
    variants = _variants(preset)
    batch = simulate_batch(variants, duration=8.0)
    assert len(batch) == 3
    for p, b in zip(variants, batch, strict=False):
        single = simulate(p, 8.0)
        assert b.preset_name == p.name
        assert_same_result(b, single)


def test_batch_runs_each_preset_for_its_own_duration_and_crash(preset):
    sim = dataclasses.replace(preset.simulation, position=(0.0, 0.0, 3.0), duration=4.0)
    falling = preset.replace(name="fall", simulation=sim,
                             reference=HOVER.replace_channel("z", Signal("constant", {"value": -50.0})))  # fmt: skip
    variants = _variants(preset) + [falling]
    batch = simulate_batch(variants)
    for p, b in zip(variants, batch, strict=False):
        assert_same_result(b, simulate(p))
    assert batch[1].t[-1] == pytest.approx(6.0) and batch[0].t[-1] == pytest.approx(10.0)
    assert batch[3].crash is not None and batch[3].crash.code == kcl.CRASH_SPEED


def test_batch_mixing_waypoints_and_signals_equals_simulate(preset):
    waypoints = reference_from_dict(
        {"waypoints": [{"t": 0, "x": 0, "y": 0, "z": 1}, {"t": 2, "x": 0.5, "y": 0, "z": 1.5}]})  # fmt: skip
    variants = [preset.replace(name="waypoints", reference=waypoints), *_variants(preset)[:2]]
    batch = simulate_batch(variants, duration=5.0)
    for p, b in zip(variants, batch, strict=False):
        assert_same_result(b, simulate(p, 5.0))


def test_batch_plays_scenarios_as_simulate_does(preset):
    """A preset with scenario events in a batch: its result is simulate()'s (events, kicks and all)."""
    data = preset.replace(reference=HOVER).to_dict()
    data["scenario"] = [{"t": 0.5, "kick": {"force": [0.02, 0.0, 0.0], "duration": 0.05}},
                        {"t": 1.0, "add_mass": 0.003}, {"t": 2.0, "controller": {"outer_rate_hz": 50}}]  # fmt: skip
    with_events = nc.preset_from_dict(data)
    variants = [with_events, _variants(preset)[0]]
    batch = simulate_batch(variants, duration=4.0)
    for p, b in zip(variants, batch, strict=False):
        assert_same_result(b, simulate(p, 4.0))
    assert [t for t, _ in batch[0].events] == pytest.approx([0.5, 1.0, 2.0])
    assert np.abs(batch[0].states[:, 0]).max() > 1e-3  # the kick moved it


def test_batch_of_different_rotor_counts_and_steps_is_simulate_on_each(preset):
    hexa = nc.load_preset(PRESETS_DIR / "hexa_x.yaml")
    fine = preset.replace(name="dt 0.5 ms", simulation=dataclasses.replace(preset.simulation, dt=0.0005))
    variants = [preset, hexa, fine, _variants(preset)[1]]
    batch = simulate_batch(variants, duration=2.0, processes=False)
    for p, b in zip(variants, batch, strict=True):
        assert_same_result(b, simulate(p, 2.0))
    assert batch[1].thrusts.shape[1] == 6 and batch[2].t[1] == pytest.approx(0.0005)


def test_a_batch_sets_up_in_its_threads_unless_set_ups_cost_more_than_the_flights(preset, monkeypatch):
    """The set-up processes pay for themselves only where set-ups, which hold the GIL, bound a
    batch: the default measures both costs (CPU seconds, here and in the set-up processes) and
    uses them then; a sweep's whole chunks use them anyway."""
    from nrotor_core import batch

    costs = batch.Costs()
    monkeypatch.setattr(batch, "COSTS", costs)
    assert not batch.setup_bound()  # nothing measured yet
    simulate_batch(_variants(preset), duration=2.0, processes=False)
    assert costs.setup > 0 and costs.fly > 0  # measured as the threads flew
    costs.clear()
    costs.note(0.001, 0.004)  # the Crazyflie: a 1 ms set-up, a 4 ms flight
    assert not batch.setup_bound() and batch.batch_setup(32, 2) is None
    for _ in range(100):  # an octo-rotor's failure scenario: a 30 ms set-up
        costs.note(0.030, 0.005)
    assert batch.setup_bound()
    assert batch.batch_setup(32, 2, False) is None and batch.batch_setup(1, 2) is None


@pytest.mark.engine  # starts the set-up processes (child interpreters): the slower tier
def test_batch_set_up_in_child_processes_is_simulate_bit_for_bit(preset):
    """The set-ups run in child interpreters (issue 15): the flights are still simulate()'s."""
    pool = setup_processes(wait=True)
    assert pool is not None and pool.ready >= 1
    flight = pool.prepare(_variants(preset)[1], 3.0)
    assert flight.process not in (0, os.getpid())  # set up in a child
    np.testing.assert_array_equal(fly(flight).states, simulate(_variants(preset)[1], 3.0).states)
    variants = [v.replace(vehicle=v.vehicle.replace(mass=v.vehicle.mass * k)) for v in _variants(preset)
                for k in (0.95, 1.0, 1.05)]  # fmt: skip
    batch = simulate_batch(variants, duration=3.0, processes=True)
    for p, b in zip(variants, batch, strict=True):
        single = simulate(p, 3.0)
        for name in ("t", "states", "commands", "thrusts", "internals", "estimates", "saturated"):
            np.testing.assert_array_equal(getattr(b, name), getattr(single, name), err_msg=name)


@pytest.mark.engine  # starts the set-up processes (child interpreters): the slower tier
def test_a_batch_raises_the_genuine_error_of_a_refused_preset(preset):
    # built past Preset.replace, which refuses rotor 7 of a quad itself: the batch's own check is tested
    bad = dataclasses.replace(preset, name="bad event", scenario=(Event(0.5, "fail_rotor", 7),))
    for processes in (True, False):
        with pytest.raises(nc.PresetError, match="event 1 of 1") as info:
            simulate_batch([preset] * 4 + [bad] + [preset] * 4, duration=1.0, processes=processes)
        assert info.value.path == "scenario"


def test_flights_that_need_the_same_design_share_it_and_fly_the_same(preset):
    """A gain sweep designs once (issue 15); a shared design is bit for bit the flight's own."""
    lqr = preset.replace(controller=dataclasses.replace(preset.controller, type="lqr"))
    DESIGNS.clear()
    fresh = simulate(lqr, 2.0)
    misses = DESIGNS.misses
    assert misses >= 2 and DESIGNS.hits == 0
    again = simulate(lqr, 2.0)
    assert DESIGNS.misses == misses and DESIGNS.hits >= 2  # nothing designed twice
    np.testing.assert_array_equal(again.states, fresh.states)
    # another PID gain reuses the design (only the PID table is the flight's); another LQR weight does not
    pid_gain = lqr.replace(controller=dataclasses.replace(
        lqr.controller, pid=lqr.controller.pid.with_gain("position", "x", kp=3.0)))  # fmt: skip
    simulate(pid_gain, 2.0)
    assert DESIGNS.misses == misses
    heavier_q = lqr.replace(controller=dataclasses.replace(lqr.controller, lqr=dataclasses.replace(
        lqr.controller.lqr, x=dataclasses.replace(lqr.controller.lqr.x, R=3.0))))  # fmt: skip
    other = simulate(heavier_q, 2.0)
    assert DESIGNS.misses > misses and not np.array_equal(other.commands, fresh.commands)
    DESIGNS.clear()
    np.testing.assert_array_equal(simulate(heavier_q, 2.0).states, other.states)


def test_a_batch_runs_blas_with_one_thread_and_restores_it():
    blas = ThreadpoolController()
    before = [(i["filepath"], i["num_threads"]) for i in blas.info() if i["user_api"] == "blas"]
    with one_blas_thread():
        assert all(i["num_threads"] == 1 for i in blas.info() if i["user_api"] == "blas")
    assert [(i["filepath"], i["num_threads"]) for i in blas.info() if i["user_api"] == "blas"] == before
