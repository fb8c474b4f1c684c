"""The one loop runner (nrotor_core.runner) behind simulate() and the engine: kicks as impulses
over fixed plant steps, events at round(t / dt), chunking that cannot change a flight, the
packing boundary, finite results after a divergence, and the recorded body rates and
attitude reference.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core import packing
from nrotor_core.batch import simulate_batch
from nrotor_core.changes import apply_change
from nrotor_core.config.reference import Reference, Signal
from nrotor_core.packing import InconsistentPacking, pack, setup_loop
from nrotor_core.rotation import rotation_matrix
from nrotor_core.runner import Kick, LoopRunner, Records
from nrotor_core.scenario_player import Plan, PlayState, derive_chain
from nrotor_core.simulation import simulate

PRESETS = Path(__file__).resolve().parent.parent / "presets"


@pytest.fixture(scope="module")
def cf() -> nc.Preset:
    """The Crazyflie with a fixed reference: hover at (0, 0, 1), an x step of 0.5 m at 0.3 s."""
    p = nc.load_preset(PRESETS / "crazyflie2.yaml")
    ref = Reference().replace_channel("x", Signal("step", {"initial": 0.0, "final": 0.5, "time": 0.3}))
    return p.replace(reference=ref)


def with_events(preset, events, **sim):
    data = preset.to_dict()
    data["scenario"] = events
    data["simulation"].update(sim)
    return nc.preset_from_dict(data)


EVENTS = [
    {"t": 0.1004, "kick": {"force": [0.03, -0.01, 0.02], "torque": [2e-5, 0.0, -1e-5], "duration": 0.037}},
    {"t": 0.12, "add_mass": 0.002},
    {"t": 0.13, "kick": {"force": [0.0, 0.02, 0.0], "duration": 0.05}},  # overlaps the first
    {"t": 0.25, "controller": {"outer_rate_hz": 50}},
    {"t": 0.4, "fail_rotor": 2},
    {"t": 0.45, "controller": {"type": "lqr"}},
    {"t": 0.5, "kick": {"torque": [0.0, 3e-5, 0.0], "duration": 0.0004}},  # shorter than a step: one step
]


def fly(preset, chunks, record_every=1):
    """The runner over ``chunks`` steps, as simulate() sets it up; returns (records, runner)."""
    events = preset.scenario

    def packer(p):
        return pack(p, record_every=record_every)

    chain = derive_chain(preset, events, 0, packer)
    runner = LoopRunner(chain[0])
    runner.arm(PlayState(Plan(0, events, 0, chain), True))
    rec = Records(sum(chunks) // record_every + 2, chain[0].n_rotors)
    for n in chunks:
        runner.advance(n, rec)
    return rec, runner


# ------------------------------------------------------------------ kicks
def test_a_kick_is_its_impulse_spread_evenly_over_its_plant_steps(cf):
    """F d / m on the velocity, J^-1 tau d on the body rates (true mass and inertia), in
    n = round(d / dt) equal shares at the boundaries from the one it starts at.

    The controllers update at 10 Hz here (steps 0, 100, 200, ...) and the vehicle hovers at
    rest, so from step 101 on the kicked flight differs from the other by the kick alone:
    the velocity is linear in it, the body rates nearly (no gyroscopic coupling at rest)."""
    slow = dataclasses.replace(cf.controller, inner_rate_hz=10.0, outer_rate_hz=10.0)
    heavy = cf.vehicle.replace(mass=0.04)  # the controller believes 0.032 kg: the true mass counts
    p = cf.replace(reference=Reference(), vehicle=heavy,
                   controller=dataclasses.replace(slow, model={"mass": cf.vehicle.mass}))  # fmt: skip
    a, b, c = (LoopRunner(pack(p)) for _ in range(3))  # a: the force, c: the torque, b: neither
    for r in (a, b, c):
        r.advance(101, Records(110, 4))
    f, tq, d = np.array([0.02, -0.01, 0.03]), np.array([0.0, 2e-6, 0.0]), 0.0123  # one axis: no omega x J omega
    pulse = a.kick(Kick(tuple(f), (0.0, 0.0, 0.0), d))
    c.kick(Kick((0.0, 0.0, 0.0), tuple(tq), d))
    n = 12  # round(12.3 ms / 1 ms)
    assert (pulse.first, pulse.steps) == (101, n)
    dv, dw = f * d / 0.04, np.linalg.solve(cf.vehicle.inertia, tq) * d
    for i in range(n + 3):
        for r in (a, b, c):
            r.advance(1, Records(4, 4))
        shares = min(i + 1, n) / n
        np.testing.assert_allclose(a.x[3:6] - b.x[3:6], shares * dv, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(c.x[10:13] - b.x[10:13], shares * dw, rtol=1e-9, atol=1e-15)
    assert a.pulses == [] and c.pulses == [] and a.k == 101 + n + 3
    # shorter than a step: one step carries it all
    assert a.kick(Kick((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0004)).steps == 1


def test_a_kick_response_does_not_depend_on_how_the_steps_are_cut(cf):
    p = with_events(cf, EVENTS)
    one, r1 = fly(p, [700])
    rng = np.random.default_rng(3)
    cuts = []
    while sum(cuts) < 700:
        cuts.append(int(min(rng.integers(1, 40), 700 - sum(cuts))))
    many, r2 = fly(p, cuts)
    assert one.rows == many.rows == 700
    for a, b in zip(one.arrays, many.arrays, strict=False):
        np.testing.assert_array_equal(a[: one.rows], b[: many.rows])
    assert [f.index for f in r1.play.fired] == list(range(len(EVENTS)))
    assert r1.play.fired == r2.play.fired


def test_events_fire_at_the_nearest_step(cf):
    """round(t / dt): t = 0.1004 s fires at step 100, 0.1006 s at step 101 (dt = 1 ms)."""
    p = with_events(cf, [{"t": 0.1004, "add_mass": 0.001}, {"t": 0.1006, "add_mass": 0.001}])
    _rec, runner = fly(p, [100])
    assert [f.t for f in runner.play.fired] == [pytest.approx(0.1)]
    runner.advance(1, Records(4, 4))
    assert [f.t for f in runner.play.fired] == [pytest.approx(0.1), pytest.approx(0.101)]


def test_simulate_is_the_runner(cf):
    p = with_events(cf, EVENTS)
    r = simulate(p, duration=0.699)
    rec, runner = fly(p, [700])
    np.testing.assert_array_equal(r.states, rec.columns()["state"])
    assert [(t, text) for t, text in r.events] == [(f.t, f.text) for f in runner.play.fired]


# ------------------------------------------------------------ packing boundary
def test_the_packing_boundary_refuses_arrays_of_inconsistent_sizes(cf, monkeypatch):
    setup = setup_loop(cf)
    setup.check()  # consistent
    bad = [
        dataclasses.replace(setup, cmd0=np.zeros(3)),
        dataclasses.replace(setup, motor0=np.zeros(5)),
        dataclasses.replace(setup, mem0=np.zeros(10)),
        dataclasses.replace(setup, emem0=np.zeros(7)),
        dataclasses.replace(setup, est=np.zeros(3)),
        dataclasses.replace(setup, x0=np.zeros(12)),
        dataclasses.replace(setup, ctrl=dataclasses.replace(setup.ctrl, alloc=setup.ctrl.alloc[:3])),
        dataclasses.replace(setup, ctrl=dataclasses.replace(setup.ctrl, n_inner=0)),
    ]
    for s in bad:
        with pytest.raises(InconsistentPacking, match="internal error"):
            s.check()
    # an allocation of three rows for a four-rotor plant, whatever made it, never reaches a kernel
    real = packing.controller_arrays

    def three_rows(*args):
        arrays = real(*args)
        return dataclasses.replace(arrays, alloc=arrays.alloc[:3])

    monkeypatch.setattr(packing, "controller_arrays", three_rows)
    with pytest.raises(InconsistentPacking, match="3 rows for 4 rotors"):
        setup_loop(cf)


def test_a_runner_refuses_a_configuration_with_another_rotor_count(cf):
    runner = LoopRunner(pack(cf))
    hexa = nc.load_preset(PRESETS / "hexa_x.yaml")
    with pytest.raises(InconsistentPacking, match="6 rotors cannot replace one of 4"):
        runner.swap(pack(hexa))
    runner.load(pack(hexa))  # a new flight may
    assert runner.cmd.shape == (6,)


# ------------------------------------------------------------------ divergence
def diverging(preset, **controller):
    """Body drag with a 50 ms step and a spinning start: explicit RK4 blows up to NaN in 0.1 s."""
    p = apply_change(preset, {
        "vehicle": {"body_drag": [1.0, 1.0, 1.0]},
        "simulation": {"dt": 0.05, "ground": False, "bounds": 1e5,
                       "initial_state": {"position": [0, 0, 1], "body_rates": [100, 100, 100]}},
    })  # fmt: skip
    return p.replace(controller=dataclasses.replace(p.controller, **controller)) if controller else p


NUMBERS = ("t", "states", "references", "commands", "thrusts", "internals", "estimates", "body_rates")


def assert_finite_result(r):
    for name in NUMBERS:
        assert np.all(np.isfinite(getattr(r, name))), name
    assert np.all(np.isfinite(r.attitude_references[:, 2]))


@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_a_diverging_flight_ends_at_its_last_finite_state(cf, kind, tmp_path):
    p = diverging(cf, type=kind)
    r = simulate(p, duration=5.0)
    assert r.crash is not None and "non-finite" in r.crash.reason
    assert_finite_result(r)
    # the state became non-finite at crash.time; the last row is the step before
    assert r.t[-1] == pytest.approx(r.crash.time - p.simulation.dt)
    assert np.all(np.diff(r.t) > 0)
    # every output a user reads is finite: CSV, metrics, JSON
    r.to_csv(tmp_path / "run.csv")
    data = np.loadtxt(tmp_path / "run.csv", delimiter=",", skiprows=1, ndmin=2)
    assert data.shape[0] == r.t.size and np.all(np.isfinite(data))
    json.dumps(r.metrics(), allow_nan=False)
    json.dumps(r.estimation_metrics(), allow_nan=False)
    # the batch gives the same
    (b,) = simulate_batch([p], duration=5.0)
    assert b.crash.code == r.crash.code and b.crash.time == r.crash.time
    np.testing.assert_array_equal(b.states, r.states)


def test_a_diverging_estimate_is_a_crash_before_it_is_recorded(cf):
    """Sensors and estimators on: the estimate diverges with the state; nothing non-finite is kept."""
    est = nc.load_preset(PRESETS / "crazyflie2_estimation.yaml").estimation
    p = diverging(cf).replace(estimation=est)
    r = simulate(p, duration=5.0)
    assert r.crash is not None and "non-finite" in r.crash.reason
    assert_finite_result(r)


# ------------------------------------------------------- what is recorded
def test_the_attitude_reference_is_what_the_attitude_loop_chased(cf):
    """Attitude PID with kp only: omega_ref = kp (angle_ref - angle) wherever it is not
    saturated, at the rows of an outer update (ideal estimation: the row's state is what the
    loop read), and the recorded angle_ref is that reference."""
    gains = {"roll": {"kp": 9.0, "ki": 0.0, "kd": 0.0}, "pitch": {"kp": 11.0, "ki": 0.0, "kd": 0.0}}
    p = apply_change(cf, {"controller": {"outer_rate_hz": 100, "pid": {"attitude": gains}}})
    p = p.replace(reference=Reference().replace_channel("x", Signal("step", {"initial": 0.0, "final": 1.0, "time": 0.2}))
                  .replace_channel("y", Signal("step", {"initial": 0.0, "final": -0.5, "time": 0.5})))  # fmt: skip
    r = simulate(p, duration=3.0)
    assert r.crash is None
    att, s, w_ref = r.attitude_references, r.states, r.internals[:, 0:3]
    outer = np.round(r.t / p.simulation.dt).astype(int) % 10 == 0
    free = outer & (np.abs(w_ref[:, 0]) < p.controller.limits.max_rate - 1e-9) & (
        np.abs(w_ref[:, 1]) < p.controller.limits.max_rate - 1e-9)  # fmt: skip
    assert free.sum() > 200
    np.testing.assert_allclose(w_ref[free, 0], 9.0 * (att[free, 0] - s[free, 6]), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(w_ref[free, 1], 11.0 * (att[free, 1] - s[free, 7]), rtol=1e-9, atol=1e-12)
    # the tilt it asked for is real: the x step pitches forward (eq. 4.12), the y step rolls
    assert att[:, 1].max() > 0.1 and att[:, 0].max() > 0.05
    assert np.abs(att[:, :2]).max() <= p.controller.limits.max_tilt + 1e-12
    np.testing.assert_array_equal(att[:, 2], r.references[:, 3])  # yaw: the reference's


def test_lqr_has_no_attitude_reference_and_says_so_with_nan(cf):
    p = cf.replace(controller=dataclasses.replace(cf.controller, type="lqr"))
    r = simulate(p, duration=1.0)
    assert np.all(np.isnan(r.attitude_references[:, :2]))
    np.testing.assert_array_equal(r.attitude_references[:, 2], r.references[:, 3])
    assert np.all(np.isfinite(r.states))


def test_body_rates_are_the_integrated_ones_through_pitch_90_deg():
    """On the flip demo the rotation between two rows is exp(omega dt) to second order, at
    every row, including where the Euler angles jump (pitch 90 deg)."""
    p = nc.load_preset(PRESETS / "demo_crazyflie_flip_gimbal_lock.yaml")
    r = simulate(p, duration=3.0)
    dt = p.simulation.dt
    R = np.array([rotation_matrix(a) for a in r.states[:, 6:9]])
    rel = np.einsum("kji,kjl->kil", R[:-1], R[1:])  # R_k^T R_k+1 (body frame)
    vee = 0.5 * np.stack(
        [rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0], rel[:, 1, 0] - rel[:, 0, 1]], axis=1
    )
    w_mid = 0.5 * (r.body_rates[:-1] + r.body_rates[1:])
    # (a row is recorded after the kick's share of its step: skip the steps of the kick itself)
    kick = p.scenario[0]  # (the second flip comes after these 3 s)
    smooth = ~((r.t[1:] > kick.t - 1e-9) & (r.t[1:] < kick.t + kick.value["duration"] + 1e-9))
    near = smooth & (np.abs(np.abs(r.states[:-1, 7]) - math.pi / 2) < math.radians(5.0))
    assert near.sum() >= 1 and np.abs(r.body_rates[:, 1]).max() > 30.0
    np.testing.assert_allclose(vee[smooth] / dt, w_mid[smooth], rtol=0, atol=0.05)
    np.testing.assert_allclose(vee[near] / dt, w_mid[near], rtol=0, atol=0.02)
