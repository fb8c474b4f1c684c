"""Configuration changes in the engine (nrotor_core.engine.configurator): no change is lost when
a live change races a scenario event, one rotor-count rule, rotor numbers from 1 in the log,
and what load_preset does after a crash.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

import nrotor_core as nc
from nrotor_core.config.reference import Reference

PRESETS = Path(__file__).resolve().parent.parent / "presets"
TIMEOUT = 30.0


@pytest.fixture(scope="module")
def cf() -> nc.Preset:
    return nc.load_preset(PRESETS / "crazyflie2.yaml").replace(reference=Reference())


def with_scenario(preset, events) -> nc.Preset:
    data = preset.to_dict()
    data["scenario"] = events
    return nc.preset_from_dict(data)


def wait_until(predicate, timeout=TIMEOUT):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


TWO = [{"t": 0.2, "add_mass": 0.004}, {"t": 0.4, "controller": {"outer_rate_hz": 50}}]
LIVE = {
    "submit": lambda eng: eng.submit({"controller": {"pid": {"position": {"x": {"kp": 7.0}}}}}),
    "rotor": lambda eng: eng.set_rotor_efficiency(1, 0.6),
    "payload": lambda eng: eng.add_mass(0.001),
}


def has_live(preset, kind) -> bool:
    return {
        "submit": preset.controller.pid.position["x"].kp == 7.0,
        "rotor": preset.vehicle.rotors[1].efficiency == 0.6,
        "payload": preset.vehicle.mass == pytest.approx(0.032 + 0.004 + 0.001),
    }[kind]


# ------------------------------------------------------------------ the race
@pytest.mark.parametrize("stage", ["validated", "packed"])
@pytest.mark.parametrize("kind", list(LIVE))
def test_a_change_and_a_scenario_event_that_race_are_both_kept(cf, engines, kind, stage):
    """The scenario event at 0.2 s fires while the change is between its validation and its
    application (the hook steps the engine across it): the result has both."""
    eng = engines(with_scenario(cf, TWO))
    eng.step(150)
    crossed = []

    def hook(at):
        if at == stage and not crossed:
            crossed.append(eng.step(100))  # fires event 1 (t = 0.2 s) now

    eng._configurator.hook = hook
    ch = LIVE[kind](eng)
    assert ch.wait(TIMEOUT) and crossed == [100]
    assert [f.index for f in eng.scenario_status().fired] == [0]
    p = eng.preset
    assert p.vehicle.mass >= cf.vehicle.mass + 0.004 - 1e-12  # the event ...
    assert has_live(p, kind)  # ... and the change
    assert ch.version == eng.config_version and ch.preset == p
    eng.step(200)  # the next event still applies on top of both
    p = eng.preset
    assert p.controller.outer_rate_hz == 50 and has_live(p, kind)
    assert p.vehicle.mass >= cf.vehicle.mass + 0.004 - 1e-12


# ------------------------------------------------------------ rotor count
def test_one_rule_refuses_a_rotor_count_change_during_a_flight(cf, engines):
    eng = engines(cf)
    hexa = nc.load_preset(PRESETS / "hexa_x.yaml")
    rule = "a change during a flight cannot change the number of rotors \\(4 -> 6\\)"
    with pytest.raises(nc.PresetError, match=rule):
        eng.submit_preset(hexa)
    with pytest.raises(nc.PresetError, match=rule):
        eng.submit({"vehicle": hexa.vehicle.to_dict()})
    assert eng.config_version == 0
    # a scenario event that would do it is refused when the preset is validated
    data = cf.to_dict()
    data["scenario"] = [{"t": 1.0, "vehicle": {"rotors": hexa.vehicle.to_dict()["rotors"]}}]
    with pytest.raises(nc.PresetError, match="number of rotors"):
        nc.preset_from_dict(data)
    eng.load_preset(hexa)  # a load starts a new flight: any count
    assert eng.snapshot().commands.shape == (6,)


# ------------------------------------------------------------ rotor numbers
def test_the_event_log_numbers_rotors_from_1_the_api_indexes_from_0(cf, engines):
    eng = engines(cf)
    eng.fail_rotor(0).wait(TIMEOUT)
    eng.set_rotor_efficiency(3, 0.5).wait(TIMEOUT)
    eng.repair_rotor(0).wait(TIMEOUT)
    texts = [e.text for e in eng.events if e.kind.startswith("rotor")]
    assert texts == ["rotor 1 failed: efficiency 1 -> 0", "rotor 4 efficiency: efficiency 1 -> 0.5",
                     "rotor 1 repaired: efficiency 0 -> 1"]  # fmt: skip
    assert [r.efficiency for r in eng.preset.vehicle.rotors] == [1.0, 1.0, 1.0, 0.5]
    with pytest.raises(nc.PresetError, match=r"\[0, 3\]"):
        eng.fail_rotor(4)


# ------------------------------------------------------- load after a crash
def crash(eng):
    eng.submit({"controller": {"outer_rate_hz": 2}})  # far too slow: unstable ...
    eng.kick(force=(0.05, 0.0, 0.0), duration=0.05)  # ... and pushed: it falls
    assert wait_until(lambda: eng.status == "crashed")


def test_load_after_a_crash_starts_clean_and_runs_if_it_ran(cf, engines):
    eng = engines(cf)
    eng.set_speed(10.0)
    eng.start()
    crash(eng)
    eng.load_preset(cf)
    assert eng.crash is None and eng.error is None
    assert eng.status == "running"  # it was running when it crashed
    assert wait_until(lambda: eng.snapshot().t > 0.2)
    assert eng.preset.controller.outer_rate_hz == cf.controller.outer_rate_hz


def test_load_after_a_crash_while_stepping_stays_paused(cf, engines):
    eng = engines(cf)
    eng.start(paused=True)
    eng.submit({"controller": {"outer_rate_hz": 2}}).wait(TIMEOUT)
    eng.kick(force=(0.05, 0.0, 0.0), duration=0.05).wait(TIMEOUT)
    eng.step(20_000)
    assert eng.status == "crashed"
    eng.load_preset(cf)
    assert eng.status == "paused" and eng.crash is None and eng.snapshot().t == 0.0


def test_a_loaded_scenario_never_plays_at_a_standstill(cf, engines):
    """Paused (or crashed) and then a demo is loaded: it runs, its status says playing and
    the time moves; a reset keeps the mode (paused stays paused)."""
    eng = engines(cf)
    eng.set_speed(10.0)
    eng.start(paused=True)
    demo = with_scenario(cf, TWO)
    eng.load_preset(demo)
    st = eng.scenario_status()
    assert st.playing and eng.status == "running"
    assert wait_until(lambda: len(eng.scenario_status().fired) == 2)
    eng.pause()
    eng.reset()  # replays the scenario, in the mode it is in
    assert eng.status == "paused" and eng.scenario_status().playing and eng.snapshot().t == 0.0
    eng.resume()
    assert wait_until(lambda: len(eng.scenario_status().fired) == 2)  # (its 50 Hz would undo ours)
    crash(eng)
    eng.load_preset(demo)
    assert eng.status == "running" and eng.crash is None and eng.scenario_status().playing
    assert wait_until(lambda: eng.snapshot().t > 0.1)
