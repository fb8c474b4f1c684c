"""The real-time engine (nrotor_core.engine): semantics, not timing.

Most tests drive an engine without its thread (``step`` then runs in the
test's thread, no clock) or run it at speed 10; every wait has a generous
timeout so a loaded 2-core machine passes, and no assertion is about how fast
something happened.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core import runner as runner_mod
from nrotor_core.changes import apply_change
from nrotor_core.config.reference import Reference
from nrotor_core.engine import install_signal_handlers
from nrotor_core.simulation import initial_state, simulate

PRESETS = Path(__file__).resolve().parent.parent / "presets"
TIMEOUT = 20.0  # s; generous on purpose


@pytest.fixture(scope="module")
def cf() -> nc.Preset:
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


def wait_until(predicate, timeout=TIMEOUT, every=0.005):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(every)
    return predicate()


# ------------------------------------------------------------- equivalence
def test_chunked_engine_reproduces_simulate_bit_for_bit(cf, engines):
    """Same kernel, k continuous across chunks: the engine's rows are simulate()'s rows."""
    sim = replace(cf.simulation, record_every=5)
    ref = simulate(cf.replace(simulation=sim), duration=1.0)
    eng = engines(cf, record_hz=200.0)
    sizes = [1, 7, 13, 250, 3, 129]
    done = 0
    i = 0
    while done < 1000:
        n = min(sizes[i % len(sizes)], 1000 - done)
        assert eng.step(n) == n
        done += n
        i += 1
    h = eng.history()
    assert h["t"].shape[0] == 200
    np.testing.assert_array_equal(h["t"], ref.t[:200])
    np.testing.assert_array_equal(h["state"], ref.states[:200])
    np.testing.assert_array_equal(h["commands"], ref.commands[:200])
    np.testing.assert_array_equal(h["thrusts"], ref.thrusts[:200])
    np.testing.assert_array_equal(h["internals"], ref.internals[:200])
    np.testing.assert_array_equal(h["saturated"], ref.saturated[:200])
    snap = eng.snapshot()
    assert snap.k == 1000 and snap.t == pytest.approx(1.0)


# ------------------------------------------------------------ configuration
def test_many_threads_submitting_never_tear_the_configuration(cf, engines):
    """Each observed configuration (and the state computed with it) is one that was submitted."""
    eng = engines(cf)
    eng.set_speed(10.0)
    eng.start()
    submitted = {}  # version -> (kp, reference x); version 0 is the preset's own
    lock = threading.Lock()
    errors = []
    stop = threading.Event()

    def submitter(seed):
        rng = np.random.default_rng(seed)
        for _ in range(15):
            v = float(rng.uniform(5.0, 12.0))
            # three fields that must always change together, one of them used by the kernel
            ch = eng.submit({
                "controller": {"pid": {"position": {"x": {"kp": v, "ki": v / 20.0}, "y": {"kp": v}}}},
                "reference": {"y": v / 100.0},  # a bare number: a constant signal
            })  # fmt: skip
            with lock:
                submitted[ch.version] = (v, v / 100.0)
            time.sleep(float(rng.uniform(0.0, 0.01)))

    seen = []

    def observer():
        while not stop.is_set():
            cfg = eng.configuration
            if cfg.version == 0:
                time.sleep(0.0005)
                continue
            pid = cfg.preset.controller.pid
            kp_x, ki_x, kp_y = pid.position["x"].kp, pid.position["x"].ki, pid.position["y"].kp
            ref_x = cfg.preset.reference.y.params["value"]
            if not (kp_x == kp_y and ki_x == pytest.approx(kp_x / 20) and ref_x == pytest.approx(kp_x / 100)):
                errors.append(("torn preset", cfg.version, kp_x, ki_x, kp_y, ref_x))
            snap = eng.snapshot()
            seen.append((cfg.version, kp_x, ref_x, snap.config_version, float(snap.reference[1])))
            time.sleep(0.0005)

    threads = [threading.Thread(target=submitter, args=(s,), daemon=True) for s in range(6)]
    observers = [threading.Thread(target=observer, daemon=True) for _ in range(2)]
    try:
        for t in observers + threads:
            t.start()
        for t in threads:
            t.join(TIMEOUT)
        assert len(submitted) == 6 * 15, "a submitter failed"
        last = max(submitted)
        submitted[last + 1] = submitted[last]  # an empty change: the same configuration again
        assert eng.submit({}).wait(TIMEOUT)  # everything before it is applied too
    finally:
        stop.set()
        for t in observers:
            t.join(TIMEOUT)
    assert not errors, errors[:5]
    assert len(submitted) == 6 * 15 + 1  # with the empty change
    assert sorted(submitted) == list(range(1, last + 2))  # versions are dense and unique
    assert len(seen) > 10
    for version, kp_x, ref_x, snap_version, snap_ref in seen:
        assert (kp_x, ref_x) == pytest.approx(submitted[version])
        # the snapshot's reference was computed by the kernel with that version's arrays
        if snap_version in submitted:
            assert snap_ref == pytest.approx(submitted[snap_version][1])
    assert eng.config_version == last + 1
    final = eng.preset.controller.pid.position["x"].kp
    assert final == pytest.approx(submitted[last][0])
    assert eng.status == "running"


def test_invalid_change_is_rejected_and_the_running_configuration_stays(cf, engines):
    eng = engines(cf)
    before = eng.configuration
    with pytest.raises(nc.PresetError, match=r"controller\.pid\.position\.x\.kp"):
        eng.submit({"controller": {"pid": {"position": {"x": {"kp": -1.0}}}}})
    with pytest.raises(nc.PresetError, match="did you mean"):
        eng.submit({"controller": {"pid": {"positon": {}}}})
    hexa = nc.load_preset(PRESETS / "hexa_x.yaml").vehicle.to_dict()["rotors"]  # a valid layout of 6
    with pytest.raises(nc.PresetError, match="number of rotors"):
        eng.submit({"vehicle": {"rotors": hexa, "mass": 2.0, "inertia": [0.02, 0.02, 0.04]}})
    with pytest.raises(nc.PresetError, match="speed"):
        eng.set_speed(20.0)
    with pytest.raises(nc.PresetError):
        eng.fail_rotor(4)
    with pytest.raises(nc.PresetError):
        eng.add_mass(-1.0)  # mass would be negative
    with pytest.raises(nc.PresetError):
        eng.kick(force=(float("nan"), 0, 0))
    after = eng.configuration
    assert after.version == before.version and after.preset == before.preset
    # a valid change still goes through afterwards
    ch = eng.submit({"controller": {"pid": {"position": {"x": {"kp": 9.0}}}}})
    assert ch.wait(TIMEOUT) and eng.config_version == ch.version == 1
    assert eng.preset.controller.pid.position["x"].kp == 9.0


def test_controller_type_change_zeroes_integrators_other_changes_keep_memory(cf, engines):
    eng = engines(cf)
    eng.submit({"reference": {"z": 1.3}})
    eng.step(600)
    ints = eng.snapshot().integrators.copy()
    assert np.any(ints != 0.0)
    assert eng.submit({"controller": {"pid": {"position": {"z": {"kp": 60.0}}}}}).wait(TIMEOUT)
    np.testing.assert_array_equal(eng.snapshot().integrators, ints)  # bumpless
    assert eng.submit({"controller": {"type": "lqr"}}).wait(TIMEOUT)
    np.testing.assert_array_equal(eng.snapshot().integrators, 0.0)
    assert eng.step(1000) == 1000
    assert eng.crash is None


# -------------------------------------------------------- pause, step, reset
def test_pause_step_resume_reset(cf, engines):
    eng = engines(cf)
    eng.set_speed(10.0)
    eng.start()
    assert eng.status == "running"
    assert wait_until(lambda: eng.snapshot().t > 0.2)
    assert eng.pause() and eng.status == "paused"
    s1 = eng.snapshot()
    time.sleep(0.1)
    s2 = eng.snapshot()
    assert s2.k == s1.k and s2.status == "paused"  # nothing moves while paused
    assert eng.step() == 1 and eng.snapshot().k == s1.k + 1
    assert eng.step(37) == 37 and eng.snapshot().k == s1.k + 38
    assert eng.status == "paused"
    assert eng.resume() and eng.status == "running"
    assert wait_until(lambda: eng.snapshot().k > s1.k + 100)
    # step while running: pauses first
    assert eng.step(5) == 5 and eng.status == "paused"
    k = eng.snapshot().k
    assert eng.snapshot().k == k
    # reset: back to the initial state, still paused, history restarts
    eng.reset()
    snap = eng.snapshot()
    assert snap.t == 0.0 and snap.k == 0 and eng.status == "paused"
    np.testing.assert_allclose(snap.state, initial_state(cf.simulation), atol=1e-15)
    assert eng.history()["t"].size == 0
    assert any(e.kind == "reset" for e in eng.events)
    # reset while running keeps running
    eng.resume()
    assert wait_until(lambda: eng.snapshot().t > 0.1)
    eng.reset()
    assert eng.status == "running"
    assert eng.snapshot().t < 0.1 + 0.06  # restarted (a chunk at 10x is 50 ms)


def test_reset_from_the_ground(cf, engines):
    eng = engines(cf)
    eng.reset(start="ground")
    snap = eng.snapshot()
    assert eng.preset.simulation.start == "ground"
    assert snap.position[2] == 0.0 and np.all(snap.thrusts == 0.0)
    eng.step(3000)  # the controller takes off to the reference
    assert eng.crash is None
    assert eng.snapshot().position[2] > 0.5
    eng.reset(start="hover")
    assert eng.snapshot().position[2] == pytest.approx(cf.simulation.position[2])


def test_speed_and_counters(cf, engines):
    eng = engines(cf)
    eng.start(paused=True)
    assert eng.status == "paused"
    eng.set_speed(10.0)
    assert eng.speed == 10.0 and eng.snapshot().speed == 10.0
    eng.resume()
    assert wait_until(lambda: eng.snapshot().t > 1.0)
    c = eng.counters
    assert c.steps >= 1000 and c.chunks > 0 and c.lateness_p99 >= c.lateness_p50
    assert c.rtf > 0.0 and c.cpu_seconds > 0.0


def test_history_is_decimated_and_bounded(cf, engines):
    eng = engines(cf, history_seconds=1.0, record_hz=100.0)
    eng.step(3000)
    h = eng.history()
    assert np.all(np.diff(h["t"]) == pytest.approx(0.01))  # 100 Hz of a 1 kHz plant
    assert h["t"][-1] == pytest.approx(2.99)
    assert 1.0 <= h["t"][-1] - h["t"][0] < 1.2
    last = eng.history(seconds=0.5)
    assert last["t"][0] == pytest.approx(2.49) and last["t"][-1] == h["t"][-1]
    assert set(h) == {
        "t",
        "state",
        "reference",
        "commands",
        "thrusts",
        "internals",
        "saturated",
        "estimate",
        "body_rates",
        "attitude_reference",
    }


# ------------------------------------------------------------------- events
def test_kick_changes_velocity_and_rates_by_the_impulse(cf, engines):
    hover = cf.replace(reference=Reference())  # at rest: no gyroscopic coupling in the step
    a, b, c = engines(hover), engines(hover), engines(hover)
    for e in (a, b, c):
        e.step(101)  # step 101 is no controller update: the response is the plant's alone
    f, tq, d = np.array([0.02, -0.01, 0.03]), np.array([1e-5, 0.0, -2e-5]), 0.001  # one plant step
    a.kick(force=f, duration=d)
    c.kick(torque=tq, duration=d)
    for e in (a, b, c):
        e.step(1)
    dv = a.snapshot().state[3:6] - b.snapshot().state[3:6]
    np.testing.assert_allclose(dv, f * d / cf.vehicle.mass, rtol=1e-9)  # translation is linear in v
    dw = c.snapshot().body_rates - b.snapshot().body_rates
    np.testing.assert_allclose(dw, np.linalg.solve(cf.vehicle.inertia, tq) * d, rtol=1e-6, atol=1e-8)
    ev = [e for e in a.events if e.kind == "kick"]
    assert len(ev) == 1 and ev[0].t == pytest.approx(0.101)


def test_long_kick_is_spread_over_its_duration(cf, engines):
    a = engines(cf, history_seconds=5.0)
    b = engines(cf, history_seconds=5.0)
    a.kick(force=(0.0, 0.0, 0.02), duration=0.1)
    for e in (a, b):
        e.step(50)  # half-way through the kick
    dv_half = a.snapshot().state[5] - b.snapshot().state[5]
    assert 0.02 * 0.05 / cf.vehicle.mass * 0.5 < dv_half < 0.02 * 0.05 / cf.vehicle.mass * 1.5
    a.step(2000)
    assert a.crash is None and abs(a.snapshot().position[2] - 1.0) < 0.05  # the controller recovers


def test_rotor_failure_and_payload_are_unknown_to_the_controller(cf, engines):
    eng = engines(cf)
    eng.step(10)
    ch = eng.fail_rotor(2)
    assert ch.wait(TIMEOUT)
    p = eng.preset
    assert p.vehicle.rotors[2].efficiency == 0.0
    assert list(p.vehicle_for_controller.efficiency) == [1.0, 1.0, 1.0, 1.0]
    eng.step(5)
    assert eng.snapshot().thrusts[2] == 0.0 and eng.snapshot().commands[2] > 0.0
    assert eng.add_mass(0.004).wait(TIMEOUT)
    p = eng.preset
    assert p.vehicle.mass == pytest.approx(0.036)
    assert p.vehicle_for_controller.mass == pytest.approx(0.032)
    assert eng.repair_rotor(2).wait(TIMEOUT)
    assert eng.set_rotor_efficiency(1, 0.7).wait(TIMEOUT)
    p = eng.preset
    assert [r.efficiency for r in p.vehicle.rotors] == [1.0, 0.7, 1.0, 1.0]
    assert list(p.vehicle_for_controller.efficiency) == [1.0, 1.0, 1.0, 1.0]
    kinds = [(e.kind, e.t) for e in eng.events]
    assert kinds[:2] == [("rotor_failure", pytest.approx(0.01)), ("payload", pytest.approx(0.015))]
    assert [k for k, _ in kinds[2:]] == ["rotor_repair", "rotor_efficiency"]


def test_load_preset_with_another_rotor_count(cf, engines):
    eng = engines(cf)
    eng.step(100)
    hexa = nc.load_preset(PRESETS / "hexa_x.yaml")
    eng.load_preset(hexa)
    snap = eng.snapshot()
    assert eng.preset.name == hexa.name and snap.t == 0.0 and snap.commands.shape == (6,)
    assert eng.step(200) == 200 and eng.history()["thrusts"].shape[1] == 6
    with pytest.raises(nc.PresetError, match="number of rotors"):
        eng.submit_preset(cf)
    assert eng.submit_preset(hexa.replace(name="hexa 2")).wait(TIMEOUT)
    assert eng.snapshot().k == 200  # flight state kept


# ------------------------------------------------------ crashes and errors
def test_destabilising_gains_end_in_a_crash_with_the_reason(cf, engines):
    eng = engines(cf)
    eng.set_speed(10.0)
    eng.start()
    assert wait_until(lambda: eng.snapshot().t > 0.2)
    eng.submit({"controller": {"outer_rate_hz": 2}})  # far below the separation: unstable (nc.analyse)
    assert wait_until(lambda: eng.status == "crashed")
    crash = eng.crash
    assert crash is not None and crash.reason and crash.time > 0.2
    snap = eng.snapshot()
    assert snap.status == "crashed" and snap.crash == crash.reason
    assert np.all(np.isfinite(snap.state))
    h = eng.history()
    assert h["t"].size > 10 and h["t"][-1] == pytest.approx(crash.time, abs=0.01)
    assert [e.kind for e in eng.events].count("crash") == 1
    # stays put: no resume or step until reset
    assert eng.resume() is False and eng.step(10) == 0 and eng.status == "crashed"
    time.sleep(0.05)
    assert eng.snapshot().k == snap.k
    eng.submit({"controller": {"outer_rate_hz": 100}}).wait(TIMEOUT)
    eng.reset()
    assert eng.status == "paused" and eng.crash is None and eng.snapshot().t == 0.0
    assert eng.resume()
    assert wait_until(lambda: eng.snapshot().t > 0.5)
    assert eng.status == "running"


def diverging(cf):
    """Body drag with a 50 ms step and spinning start: explicit RK4 blows up to NaN within 0.1 s."""
    return apply_change(cf, {
        "vehicle": {"body_drag": [1.0, 1.0, 1.0]},
        "simulation": {"dt": 0.05, "ground": False, "bounds": 1e5,
                       "initial_state": {"position": [0, 0, 1], "body_rates": [100, 100, 100]}},
    })  # fmt: skip


def test_non_finite_divergence_keeps_a_finite_state(cf, engines):
    """A flight that diverges to NaN: crash with the reason, the last finite state shown, and
    nothing non-finite in the snapshot or the history; the same rows as simulate()."""
    p = diverging(cf)
    ref = simulate(p, duration=5.0)
    assert ref.crash is not None and "non-finite" in ref.crash.reason
    eng = engines(p, record_hz=1000.0)
    assert eng.step(100) < 100
    assert eng.status == "crashed" and "non-finite" in eng.crash.reason
    assert eng.crash.time == pytest.approx(ref.crash.time)
    snap = eng.snapshot()
    numbers = [snap.state, snap.quaternion, snap.body_rates, snap.reference, snap.commands, snap.thrusts,
               snap.internals, snap.integrators, snap.estimate]  # fmt: skip
    assert all(np.all(np.isfinite(v)) for v in numbers)
    assert snap.t == pytest.approx(ref.t[-1]) and snap.t < eng.crash.time
    h = eng.history()
    assert all(np.all(np.isfinite(v)) for k, v in h.items() if k != "attitude_reference")
    np.testing.assert_array_equal(h["state"], ref.states)
    np.testing.assert_array_equal(h["t"], ref.t)
    assert [e.kind for e in eng.events].count("crash") == 1


def test_exception_in_the_simulation_thread_is_reported(cf, engines):
    eng = engines(cf)
    eng.set_speed(10.0)
    eng.start()
    assert wait_until(lambda: eng.snapshot().t > 0.1)
    eng._inject_exception(RuntimeError("injected boom"))
    assert wait_until(lambda: eng.status == "error")
    assert "injected boom" in eng.error and "RuntimeError" in eng.error
    assert "injected boom" in eng.error_traceback
    assert eng.snapshot().status == "error" and "injected boom" in eng.snapshot().error
    assert eng.events[-1].kind == "error"
    assert eng.alive  # reported, not dead
    k = eng.snapshot().k
    assert eng.resume() is False and eng.step(3) == 0
    assert eng.snapshot().k == k
    eng.reset()
    assert eng.status == "paused" and eng.error is None
    assert eng.resume() and wait_until(lambda: eng.snapshot().t > 0.2)
    assert eng.stop() and eng.status == "stopped" and not eng.alive


def test_exception_inside_a_chunk_restores_the_step_boundary(cf, engines, monkeypatch):
    eng = engines(cf)
    eng.step(123)
    before = eng.snapshot()
    real = runner_mod.kcl.closed_loop

    def broken(x, motor, *args):
        x[:] = np.nan  # half-way through a chunk
        raise FloatingPointError("kernel failed")

    monkeypatch.setattr(runner_mod.kcl, "closed_loop", broken)
    assert eng.step(10) == 0
    assert eng.status == "error" and "kernel failed" in eng.error
    after = eng.snapshot()
    assert after.k == before.k
    np.testing.assert_array_equal(after.state, before.state)
    monkeypatch.setattr(runner_mod.kcl, "closed_loop", real)
    eng.reset()
    assert eng.step(10) == 10


# ----------------------------------------------------------------- shutdown
def test_stop_joins_promptly(cf, engines):
    eng = engines(cf)
    eng.start()
    assert wait_until(lambda: eng.snapshot().t > 0.02)
    assert eng.stop(timeout=TIMEOUT) is True
    assert not eng.alive and eng.status == "stopped" and eng.snapshot().status == "stopped"
    # a stopped engine can still be configured and stepped without a clock
    assert eng.submit({"reference": {"z": 1.2}}).wait(TIMEOUT)
    assert eng.step(5) == 5


@pytest.mark.parametrize(
    "signum, default, exc",
    [(signal.SIGTERM, signal.SIG_DFL, SystemExit), (signal.SIGINT, signal.default_int_handler, KeyboardInterrupt)],
    ids=["SIGTERM", "SIGINT"],
)
def test_signals_stop_all_engines(cf, engines, signum, default, exc):
    """With the signal's default disposition of a foreground Python process before it.

    That disposition is set here, not inherited: a process started in the background of a
    non-interactive shell (``python3 -m pytest &``) inherits SIGINT ignored, and
    ``install_signal_handlers`` then carries on as that previous handler would (stops the
    engines, raises nothing), which would make this test depend on how pytest was started.
    """
    eng = engines(cf)
    eng.start()
    inherited = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signum, default)
    try:
        assert install_signal_handlers()[signum] is default
        with pytest.raises(exc):
            os.kill(os.getpid(), signum)
            for _ in range(1000):  # the handler runs between bytecodes of the main thread
                time.sleep(0.001)
        assert not eng.alive and eng.status == "stopped"
    finally:
        for s, h in inherited.items():
            signal.signal(s, h)
