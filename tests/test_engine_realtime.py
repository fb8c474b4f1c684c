"""The engine in real time flies exactly what simulate() flies (issue 12): the shipped demos and
a preset with overlapping kicks and configuration events, plus a kick and a change made live,
at 1x, 4x and 10x, with and without a thread burning CPU in Python beside it.

The engine's speed and the load only decide how many steps each chunk has and how late it
is; the runner cuts the steps at kicks and events itself, so the rows must be simulate()'s.
Live actions are replayed in simulate() as scenario events at the step the engine applied
them (their tickets say which). Every wait is on the engine's state, with generous timeouts.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core.config.reference import Reference, Signal
from nrotor_core.simulation import simulate

PRESETS = Path(__file__).resolve().parent.parent / "presets"
TIMEOUT = 60.0  # s; generous on purpose (a loaded 2-core machine)
DEMOS = sorted(p.stem for p in PRESETS.glob("demo_*.yaml"))

EVENTS = [
    {"t": 0.1004, "kick": {"force": [0.03, -0.01, 0.02], "torque": [2e-5, 0.0, -1e-5], "duration": 0.037}},
    {"t": 0.12, "add_mass": 0.002},
    {"t": 0.13, "kick": {"force": [0.0, 0.02, 0.0], "duration": 0.05}},  # overlaps the first kick
    {"t": 0.25, "controller": {"outer_rate_hz": 50}},
    {"t": 0.42, "fail_rotor": 2},
    {"t": 0.45, "reference": {"z": {"type": "constant", "value": 1.2}}},
    {"t": 0.55, "controller": {"type": "lqr"}},
    {"t": 0.7, "kick": {"torque": [0.0, 3e-5, 0.0], "duration": 0.0004}},  # shorter than a step
    {"t": 0.85, "vehicle": {"cog_offset": [0.002, 0.0]}},
]
LIVE_KICK = {"force": (0.0, 0.0, 0.015), "torque": (1e-5, 0.0, 0.0), "duration": 0.021}
LIVE_CHANGE = {"controller": {"lqr": {"x": {"R": 2.0}}}}


def wait_until(predicate, timeout=TIMEOUT):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.002)
    return predicate()


class Burner:
    """A thread burning CPU in pure Python (it holds the GIL whenever it runs)."""

    def __init__(self):
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        x = 0
        while not self.stop.is_set():
            for i in range(2000):
                x = (x * 31 + i) % 1000003

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(5.0)


@pytest.fixture(scope="module", autouse=True)
def compiled():
    """Compile (or load) the kernels before any clock runs: a first compilation takes a minute."""
    simulate(built_preset(), duration=0.01)


def built_preset() -> nc.Preset:
    p = nc.load_preset(PRESETS / "crazyflie2.yaml")
    ref = Reference().replace_channel("x", Signal("step", {"initial": 0.0, "final": 0.5, "time": 0.3}))
    data = p.replace(reference=ref).to_dict()
    data["scenario"] = EVENTS
    return nc.preset_from_dict(data)


def fly(engines, preset, speed, seconds, *, load=False, live=False):
    """Fly ``preset`` in real time to ``seconds`` of simulated time; returns the engine and the
    preset that replays it in simulate() (its scenario, and the live actions at their steps)."""
    eng = engines(preset, record_hz=200.0, history_seconds=max(30.0, seconds + 5.0))
    events = [e.to_dict() for e in preset.scenario]
    with Burner() if load else _nothing():
        eng.set_speed(speed)
        eng.start()
        if live:
            assert wait_until(lambda: eng.snapshot().t > 0.31)
            kick = eng.kick(**LIVE_KICK)
            assert kick.wait(TIMEOUT)
            assert wait_until(lambda: eng.snapshot().t > 0.61)
            change = eng.submit(LIVE_CHANGE)
            assert change.wait(TIMEOUT)
            dt = preset.simulation.dt
            events.append({"t": kick.step * dt, "kick": {k: list(v) if isinstance(v, tuple) else v
                                                         for k, v in LIVE_KICK.items()}, "live": True})  # fmt: skip
            events.append({"t": change.step * dt, **LIVE_CHANGE, "live": True})
        assert wait_until(lambda: eng.snapshot().t >= seconds or eng.status == "crashed")
        eng.pause()
    assert eng.status in ("paused", "crashed")
    data = preset.to_dict()
    data["scenario"] = [{k: v for k, v in e.items() if k != "live"} for e in events]
    data["simulation"]["record_every"] = 5  # the engine's 200 rows per second of a 1 kHz plant
    replayed = nc.preset_from_dict(data)
    live = [(e["t"], next(k for k in e if k not in ("t", "live"))) for e in events if e.get("live")]
    return eng, replayed, {(round(e.t, 9), e.describe()) for e in replayed.scenario if (e.t, e.kind) in live}


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def assert_same_flight(eng, replayed, live=frozenset()):
    h = eng.history()
    k = h["t"].size
    ref = simulate(replayed, duration=h["t"][-1] + 0.5 * replayed.simulation.dt)
    assert k > 10 and ref.t.size >= k
    np.testing.assert_array_equal(h["t"], ref.t[:k])
    for key, field in (("state", "states"), ("commands", "commands"), ("thrusts", "thrusts"),
                       ("internals", "internals"), ("body_rates", "body_rates")):  # fmt: skip
        np.testing.assert_allclose(h[key], getattr(ref, field)[:k], rtol=0, atol=1e-12, err_msg=key)
    # the scenario's events fired at the same steps as in simulate() (which also lists the live ones)
    fired = [(round(f.t, 9), f.text) for f in eng.scenario_status().fired]
    expected = [(round(t, 9), text) for t, text in ref.events if (round(t, 9), text) not in live]
    assert fired == expected[: len(fired)] and len(fired) >= len([t for t, _ in expected if t < h["t"][-1]])
    if eng.crash is not None:
        assert ref.crash is not None and ref.crash.time == pytest.approx(eng.crash.time, abs=1e-12)


@pytest.mark.parametrize("load", [False, True], ids=["idle", "loaded"])
@pytest.mark.parametrize("speed", [1.0, 4.0, 10.0])
def test_real_time_flight_with_kicks_events_and_live_actions_is_simulate(engines, speed, load):
    eng, replayed, live = fly(engines, built_preset(), speed, 1.0, load=load, live=True)
    assert len(replayed.scenario) == len(EVENTS) + 2 and len(live) == 2
    assert eng.preset.controller.lqr.x.R == 2.0  # the live change went in (after the LQR switch)
    assert_same_flight(eng, replayed, live)


@pytest.mark.parametrize("name", DEMOS)
def test_shipped_demos_in_real_time_are_simulate(engines, name):
    p = nc.load_preset(PRESETS / f"{name}.yaml")
    eng, replayed, _live = fly(engines, p, 10.0, min(p.simulation.duration, 12.0))
    assert_same_flight(eng, replayed)


@pytest.mark.parametrize("speed, load", [(1.0, True), (4.0, False), (10.0, True)])
def test_rate_drop_demo_does_not_drift_from_simulate_at_its_kicks(engines, speed, load):
    """The case that drifted (0.13 m after 6 s): kicks at 1, 4 and 7 s, rate drops between."""
    p = nc.load_preset(PRESETS / "demo_crazyflie_rate_drop.yaml")
    seconds = {1.0: 1.3, 4.0: 4.5, 10.0: 7.5}[speed]
    eng, replayed, _live = fly(engines, p, speed, seconds, load=load)
    assert len(eng.scenario_status().fired) >= 1
    assert_same_flight(eng, replayed)


def test_objects_alive_when_an_engine_starts_are_kept_out_of_full_collections(engines):
    """A full garbage collection holds the GIL the simulation thread needs at every chunk; the
    objects alive at the start (the libraries') are frozen out of it, new garbage is still
    collected."""
    import gc

    class Cycle:
        pass

    before = Cycle()
    before.me = before  # alive, in a reference cycle: a collection would have to walk it
    eng = engines(nc.load_preset(Path(__file__).resolve().parent.parent / "presets" / "crazyflie2.yaml"))
    eng.start()
    assert gc.get_freeze_count() > 0
    frozen_ids = {id(o) for o in gc.get_objects(generation=None)}  # the collector's lists: frozen ones not in them
    assert id(before) not in frozen_ids
    garbage = Cycle()
    garbage.me = garbage
    del garbage
    assert gc.collect() >= 1  # garbage made after the start is collected as ever
    eng.stop()
