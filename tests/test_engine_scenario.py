"""The real-time engine plays a preset's scenario (nrotor_core.engine, nrotor_core.scenario_player).

Most tests step an engine without its thread (``step`` runs in the test's thread, no
clock), so event times are exact and nothing depends on the machine's speed; the threaded
tests check structure (where packing happened, at which step an event fired), not timing.
"""

from __future__ import annotations

import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core.engine import Ticket
from nrotor_core.engine.commands import Step
from nrotor_core.runner import kick_impulse
from nrotor_core.simulation import simulate

PRESETS = Path(__file__).resolve().parent.parent / "presets"
TIMEOUT = 20.0  # s; generous on purpose


@pytest.fixture(scope="module")
def cf() -> nc.Preset:
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


def with_scenario(preset, events, check_scenario=True, **sim) -> nc.Preset:
    data = preset.to_dict()
    data["scenario"] = events
    data["simulation"].update(sim)
    return nc.preset_from_dict(data, check_scenario=check_scenario)


CONFIG_EVENTS = [
    {"t": 0.3, "add_mass": 0.003},
    {"t": 0.5, "controller": {"type": "lqr"}},  # type change: controller memory zeroed
    {"t": 0.7, "rotor_efficiency": {"rotor": 2, "value": 0.8}},
    {"t": 0.8, "controller": {"outer_rate_hz": 50}},
    {"t": 0.9, "reference": {"z": {"type": "constant", "value": 1.2}}},
]

TWO = [{"t": 0.2, "add_mass": 0.004}, {"t": 0.4, "controller": {"outer_rate_hz": 50}}]


def scenario_texts(eng):
    return [e.text for e in eng.events if e.kind == "scenario" and e.text.startswith("t = ")]


# ------------------------------------------------------------- equivalence
def test_engine_run_is_simulate_step_for_step(cf, engines):
    """Chunks end exactly at each event's step, the same configurations are swapped in:
    the engine's rows are simulate()'s rows, bit for bit."""
    p = with_scenario(cf, CONFIG_EVENTS, record_every=5)
    ref = simulate(p, duration=1.2)
    eng = engines(p, record_hz=200.0)
    done = 0
    for n in (1, 7, 13, 250, 3, 129, 401, 396):  # chunk boundaries that do not fall on the events
        done += eng.step(n)
    assert done == 1200
    h = eng.history()
    n = h["t"].shape[0]
    assert n == 240
    for key, col in (("state", "states"), ("commands", "commands"), ("thrusts", "thrusts"), ("internals", "internals")):
        np.testing.assert_allclose(h[key], getattr(ref, col)[:n], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(h["t"], ref.t[:n])
    # the same events, at the same times, in the log and in the status
    assert [(round(t, 9), text) for t, text in ref.events] == [
        (round(f.t, 9), f.text) for f in eng.scenario_status().fired]  # fmt: skip
    assert scenario_texts(eng) == [f"t = {e.t:g} s: {e.describe()}" for e in p.scenario]
    assert [e.t for e in eng.events if e.kind == "scenario"] == pytest.approx([e.t for e in p.scenario])
    final = eng.preset
    assert final.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.003)
    assert final.controller.type == "lqr" and final.controller.outer_rate_hz == 50
    assert final.vehicle.rotors[1].efficiency == 0.8
    assert final.vehicle_for_controller.rotors[1].efficiency == 1.0  # the controller does not know
    st = eng.scenario_status()
    assert st.armed and not st.playing and st.finished and st.next_index is None


def test_events_fire_at_their_exact_step(cf, engines):
    p = with_scenario(cf, TWO)
    eng = engines(p)
    assert eng.step(199) == 199
    st = eng.scenario_status()
    assert st.fired == () and st.next_index == 0 and st.next_t == 0.2
    assert st.time_to_next == pytest.approx(0.001)
    assert eng.preset.vehicle.mass == cf.vehicle.mass
    assert eng.step(1) == 1  # k = 200: the event applies at this step boundary
    st = eng.scenario_status()
    assert [f.index for f in st.fired] == [0] and st.fired[0].t == pytest.approx(0.2)
    assert eng.preset.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.004)
    assert st.next_index == 1 and st.next_text == p.scenario[1].describe()
    assert st.mark(0) == "done" and st.mark(1) == "next"
    assert eng.step(1000) == 1000  # one step() call across an event: cut there, still exact
    assert eng.scenario_status().fired[1].t == pytest.approx(0.4)
    assert eng.preset.controller.outer_rate_hz == 50


def test_event_at_zero_applies_before_the_first_step(cf, engines):
    p = with_scenario(cf, [{"t": 0.0, "add_mass": 0.002}])
    eng = engines(p)
    assert eng.preset.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.002)
    assert eng.scenario_status().fired[0].t == 0.0
    ref = simulate(replace(p, simulation=replace(p.simulation, record_every=5)), duration=0.2)
    eng.step(200)
    np.testing.assert_allclose(eng.history()["state"], ref.states[:40], rtol=0, atol=1e-12)


def test_kick_event_goes_the_way_of_a_live_kick_with_the_same_total_impulse(cf, engines):
    kick = {"force": [0.05, 0.0, 0.0], "torque": [0.0, 1e-5, 0.0], "duration": 0.05}
    p = with_scenario(cf, [{"t": 0.5, "kick": kick}])
    eng = engines(p)
    applied = []
    runner = eng._sim.runner
    inner = runner._apply_pulses

    def spy():  # velocity / body-rate change the pulses add at each boundary
        before = runner.x[3:6].copy(), runner.x[10:13].copy()
        active = inner()
        if active:
            applied.append((runner.k, runner.x[3:6] - before[0], runner.x[10:13] - before[1]))
        return active

    runner._apply_pulses = spy
    eng.step(1000)
    dv, dw = kick_impulse(p.vehicle, p.scenario[0])
    # one equal share at each of the 50 plant steps of its 50 ms, from the event's step on
    assert [k for k, _, _ in applied] == list(range(500, 550))
    np.testing.assert_allclose(sum(a[1] for a in applied), dv, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(sum(a[2] for a in applied), dw, rtol=1e-12, atol=1e-15)
    for _, a, b in applied:
        np.testing.assert_allclose(a, dv / 50, rtol=1e-12, atol=1e-18)
        np.testing.assert_allclose(b, dw / 50, rtol=1e-12, atol=1e-18)
    # the same as a live kick at the same step
    live = engines(cf)
    live.step(500)
    live.kick(**kick)
    live.step(500)
    np.testing.assert_array_equal(eng.history()["state"], live.history()["state"])
    # and simulate() flies the same kick: the same rows
    ref = simulate(replace(p, simulation=replace(p.simulation, record_every=5)), duration=1.0)
    np.testing.assert_array_equal(eng.history()["state"], ref.states[:200])


# ------------------------------------------------------------- play / stop / reset
def test_play_rewinds_to_the_configuration_before_the_events(cf, engines):
    p = with_scenario(cf, TWO)
    eng = engines(p)
    origin = eng.preset
    eng.step(500)
    assert eng.preset != origin and len(eng.scenario_status().fired) == 2
    ch = eng.play_scenario()
    assert ch.done and eng.preset == origin == eng.scenario_origin
    assert eng.snapshot().t == 0.0 and eng.history()["t"].shape[0] <= 1
    st = eng.scenario_status()
    assert st.armed and st.playing and st.fired == () and st.next_index == 0
    eng.step(500)
    assert len(eng.scenario_status().fired) == 2  # replays
    assert eng.preset.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.004)


def test_reset_while_armed_replays_the_scenario(cf, engines):
    p = with_scenario(cf, TWO)
    eng = engines(p)
    eng.step(500)
    eng.reset()
    assert eng.preset == eng.scenario_origin and eng.scenario_status().fired == ()
    eng.step(300)
    assert [f.index for f in eng.scenario_status().fired] == [0]
    eng.reset(start="ground")  # the start goes into the origin, the scenario plays from t = 0
    assert eng.preset.simulation.start == "ground" and eng.scenario_origin.simulation.start == "ground"
    assert eng.preset.vehicle.mass == cf.vehicle.mass and eng.snapshot().state[2] == 0.0
    assert eng.scenario_status().playing


def test_stop_disarms_and_keeps_the_configuration(cf, engines):
    p = with_scenario(cf, TWO)
    eng = engines(p)
    eng.step(300)
    assert eng.stop_scenario() is True
    assert eng.stop_scenario() is False  # nothing armed any more
    eng.step(500)
    st = eng.scenario_status()
    assert not st.armed and not st.playing and [f.index for f in st.fired] == [0]
    assert st.mark(1) == "pending"
    assert eng.preset.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.004)
    assert eng.preset.controller.outer_rate_hz == cf.controller.outer_rate_hz  # event 2 never fired
    eng.submit({"controller": {"pid": {"position": {"x": {"kp": 7.0}}}}})  # merged into what flies
    assert eng.preset.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.004)
    eng.reset()  # not armed: a plain reset, the configuration stays
    assert eng.preset.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.004)
    assert eng.preset.controller.pid.position["x"].kp == 7.0
    eng.play_scenario()  # armed again: the origin
    assert eng.preset == eng.scenario_origin and eng.scenario_status().playing


def test_load_preset_arms_and_a_preset_without_scenario_disarms(cf, engines):
    eng = engines(cf)
    st = eng.scenario_status()
    assert st.events == () and not st.armed and not st.playing
    with pytest.raises(nc.PresetError, match="no scenario"):
        eng.play_scenario()
    p = with_scenario(cf, TWO)
    eng.step(100)
    eng.load_preset(p)
    st = eng.scenario_status()
    assert st.armed and st.playing and st.events == p.scenario and eng.snapshot().t == 0.0
    eng.step(300)
    eng.load_preset(cf)
    st = eng.scenario_status()
    assert st.events == () and not st.armed and st.fired == ()
    eng.step(1000)
    assert scenario_texts(eng) == ["t = 0.2 s: payload +4 g"]  # only the one fired before the load
    assert eng.preset.vehicle.mass == cf.vehicle.mass


def test_no_scenario_changes_nothing(cf, engines):
    a, b = engines(cf), engines(cf)
    for n in (1, 250, 749):
        a.step(n)
    b.step(1000)
    np.testing.assert_array_equal(a.history()["state"], b.history()["state"])
    assert not [e for e in a.events if e.kind == "scenario"]


def test_a_scenario_that_cannot_be_applied_is_refused_when_armed(cf, engines):
    eng = engines(cf)
    with pytest.raises(nc.PresetError, match=r"scenario\[0\]\.controller\.outer_rate_hz"):
        with_scenario(cf, [{"t": 1.0, "controller": {"outer_rate_hz": -5}}])  # refused when validated ...
    bad = with_scenario(cf, [{"t": 1.0, "controller": {"outer_rate_hz": -5}}], check_scenario=False)
    version = eng.config_version
    with pytest.raises(nc.PresetError, match=r"scenario\[0\]\.controller|event 1 of 1 \(t = 1 s"):
        eng.load_preset(bad)
    assert eng.config_version == version and eng.preset == cf and not eng.scenario_status().armed


# ------------------------------------------------------------- live changes during a run
def test_live_change_keeps_the_users_change_and_later_events(cf, engines):
    p = with_scenario(cf, TWO + [{"t": 0.6, "fail_rotor": 3}])
    eng = engines(p)
    eng.step(300)  # event 1 fired
    ch = eng.submit({"controller": {"pid": {"position": {"x": {"kp": 7.0}}}}})
    assert ch.wait(TIMEOUT) and eng.config_version == ch.version
    assert eng.preset.controller.pid.position["x"].kp == 7.0
    assert eng.preset.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.004)  # event 1 not undone
    eng.add_mass(0.001)  # a true-vehicle event of the user, also between two scenario events
    eng.step(400)
    final = eng.preset
    assert final.controller.pid.position["x"].kp == 7.0  # the user's change stays ...
    assert final.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.005)
    assert final.controller.outer_rate_hz == 50  # ... and later events still apply
    assert final.vehicle.rotors[2].efficiency == 0.0
    assert len(eng.scenario_status().fired) == 3
    eng.play_scenario()  # the rewind restores the preset as loaded (user changes dropped)
    assert eng.preset == eng.scenario_origin and eng.preset.controller.pid.position["x"].kp == 10.0


def test_change_made_before_an_event_fires_but_applied_after_keeps_both(cf, engines):
    """The submitter saw no event fired; the thread fired one before applying the change."""
    p = with_scenario(cf, TWO)
    eng = engines(p)
    eng.step(100)
    with eng._run_lock:  # hold the simulation: both requests wait in the inbox, in this order
        step = Ticket(eng, "step")
        eng._post(Step(step, 200))  # reaches event 1 (t = 0.2)
        ch = eng.submit({"controller": {"pid": {"position": {"x": {"kp": 7.0}}}}})
        assert not step.done and not ch.done
    assert eng._service(ch, TIMEOUT) and step.done and ch.done
    assert eng.snapshot().t == pytest.approx(0.3)
    assert eng.preset.controller.pid.position["x"].kp == 7.0
    assert eng.preset.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.004)
    assert ch.version == eng.config_version and ch.preset == eng.preset
    eng.step(200)
    assert eng.preset.controller.outer_rate_hz == 50 and eng.preset.controller.pid.position["x"].kp == 7.0


def test_threaded_run_with_live_changes(cf, engines):
    p = with_scenario(cf, [{"t": 0.5 + 0.25 * i, "add_mass": 0.001} for i in range(6)])
    eng = engines(p)
    eng.set_speed(10.0)
    eng.start()
    kps = []
    for i in range(8):
        kp = 8.0 + 0.25 * i
        eng.submit({"controller": {"pid": {"position": {"x": {"kp": kp}}}}}).wait(TIMEOUT)
        kps.append(kp)
    st0 = eng.scenario_status()
    assert st0.armed
    assert _wait(lambda: len(eng.scenario_status().fired) == 6)
    assert eng.preset.controller.pid.position["x"].kp == kps[-1]
    assert eng.preset.vehicle.mass == pytest.approx(cf.vehicle.mass + 0.006)
    for f, e in zip(eng.scenario_status().fired, p.scenario, strict=False):
        assert f.t == pytest.approx(e.t, abs=1e-12)  # each at its exact step, in real time too


# ------------------------------------------------------------- crash and the simulation thread
def test_crash_during_a_scenario_pauses_and_the_scenario_stays(cf, engines):
    p = with_scenario(cf, [{"t": 0.1, "fail_rotor": 1}, {"t": 30.0, "add_mass": 0.001}])
    eng = engines(p)
    eng.step(30_000)
    assert eng.status == "crashed"
    st = eng.scenario_status()
    assert st.armed and st.playing and [f.index for f in st.fired] == [0] and st.next_index == 1
    assert eng.preset.vehicle.rotors[0].efficiency == 0.0
    eng.reset()  # replays: rotor 1 works again
    assert eng.status != "crashed" and eng.crash is None  # ("stopped": this engine never had a thread)
    assert eng.preset.vehicle.rotors[0].efficiency == 1.0
    assert eng.scenario_status().fired == ()


def test_lqr_events_are_packed_before_play_returns_never_in_the_simulation_thread(cf, engines):
    lqr_events = [{"t": 0.15, "controller": {"type": "lqr"}}] + [
        {"t": 0.3 + 0.15 * i, "controller": {"lqr": {"x": {"R": 1.0 + i}}}} for i in range(4)]  # fmt: skip
    p = with_scenario(cf, lqr_events)
    eng = engines(cf)
    calls = []
    inner = eng._configurator.pack

    def spy(preset, version):
        calls.append(threading.get_ident())
        return inner(preset, version)

    eng._configurator.pack = spy
    eng.start()  # real time: 1 kHz plant steps
    eng.load_preset(p)
    packed_on_load = len(calls)
    assert packed_on_load == 1 + len(lqr_events)  # the origin and every event's configuration
    assert _wait(lambda: len(eng.scenario_status().fired) == len(lqr_events))
    assert len(calls) == packed_on_load
    eng.play_scenario()
    packed_on_play = len(calls)
    assert packed_on_play == 2 * packed_on_load
    assert _wait(lambda: len(eng.scenario_status().fired) == len(lqr_events))
    assert eng.status == "running"
    engine_thread = eng._worker.thread.ident
    assert engine_thread not in calls and len(calls) == packed_on_play
    assert eng.preset.controller.type == "lqr" and eng.preset.controller.lqr.x.R == 4.0
    for f, e in zip(eng.scenario_status().fired, p.scenario, strict=False):
        assert f.t == pytest.approx(e.t, abs=1e-12)
    c = eng.counters
    print(f"overruns {c.overruns} of {c.chunks} chunks, lateness p99 {c.lateness_p99 * 1e3:.2f} ms, "
          f"max {c.lateness_max * 1e3:.2f} ms")  # fmt: skip


def _wait(predicate, timeout=TIMEOUT):
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()
