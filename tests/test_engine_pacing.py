"""Pacing of the engine against a clock (nrotor_core.engine.pacing), without sleeping: the test
moves a ManualClock and waits on the engine's state. Deadlines, lateness, catch-up, overruns
and realignment are checked where they are computed (Pacer) and end to end (a started engine).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

import nrotor_core as nc
from nrotor_core.config.reference import Reference
from nrotor_core.engine import ManualClock
from nrotor_core.engine.pacing import Pacer
from nrotor_core.simulation import simulate

PRESETS = Path(__file__).resolve().parent.parent / "presets"
TIMEOUT = 30.0
DT = 0.001
EPS = 1e-9  # moved past a deadline, not onto it (sums of floats)


@pytest.fixture(scope="module")
def hover() -> nc.Preset:
    p = nc.load_preset(PRESETS / "crazyflie2.yaml").replace(reference=Reference())
    simulate(p, duration=0.01)  # kernels compiled before any clock runs
    return p


def wait_until(predicate, timeout=TIMEOUT):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.001)
    return predicate()


# ------------------------------------------------------------------- the pacer
def test_deadlines_are_the_simulated_time_of_a_chunks_end_over_the_speed():
    clock = ManualClock(100.0)
    pacer = Pacer(clock, chunk_seconds=0.005, max_lag=0.25)
    pacer.realign(40)
    assert pacer.deadline(45, DT, 1.0) == pytest.approx(100.005)
    assert pacer.deadline(90, DT, 10.0) == pytest.approx(100.005)  # 50 steps at 10x
    clock.advance(0.0123)
    assert pacer.due_steps(40, DT, 1.0) == 12  # boundaries 41 .. 52 are due
    assert pacer.due_steps(52, DT, 1.0) == 0
    assert pacer.due_steps(40, DT, 2.0) == 24


def test_lateness_and_overruns_are_measured_against_each_chunks_own_deadline():
    clock = ManualClock(0.0)
    pacer = Pacer(clock, chunk_seconds=0.005, max_lag=0.25)
    pacer.realign(0)
    clock.advance(0.1)  # 20 chunks of 5 ms are due at once: caught up back to back
    late = [pacer.chunk_done(clock.now(), pacer.deadline(5 * (j + 1), DT, 1.0)) for j in range(20)]
    assert late == pytest.approx([0.1 - 0.005 * (j + 1) for j in range(20)])
    assert pacer.overruns == sum(1 for x in late if x > 0.005)
    p50, _p99, lmax, n = pacer.lateness()
    assert n == 20 and lmax == pytest.approx(0.095) and p50 == pytest.approx(0.0475)


def test_more_than_max_lag_behind_drops_the_backlog():
    clock = ManualClock(0.0)
    pacer = Pacer(clock, chunk_seconds=0.005, max_lag=0.25)
    pacer.realign(0)
    clock.advance(0.2)
    assert not pacer.catch_up(clock.now(), pacer.deadline(5, DT, 1.0), 5, DT, 1.0, 0)  # 0.195 s: catch up
    clock.advance(0.1)
    assert pacer.catch_up(clock.now(), pacer.deadline(5, DT, 1.0), 5, DT, 1.0, 0)  # 0.295 s: drop it
    assert pacer.realigned == 1
    assert pacer.deadline(5, DT, 1.0) == pytest.approx(clock.now())  # this chunk is due now
    assert pacer.due_steps(5, DT, 1.0) == 0  # and nothing of the lost time remains


# ------------------------------------------------------------- a paced engine
def started(engines, preset, **kw):
    clock = ManualClock()
    eng = engines(preset, clock=clock, chunk_seconds=0.005, max_lag=0.25, **kw)
    before = eng.snapshot()
    eng.start()
    assert wait_until(lambda: eng.snapshot() is not before)  # the thread anchored its clock
    return eng, clock


def test_a_paced_engine_is_never_ahead_of_its_clock_and_catches_up(hover, engines):
    eng, clock = started(engines, hover)
    clock.advance(0.05 + EPS)
    assert wait_until(lambda: eng.snapshot().k == 50)  # ten chunks of 5 steps, back to back
    assert eng.counters.lateness_max == pytest.approx(0.045)  # the first chunk was due at 5 ms
    late = [0.05 + EPS - 0.005 * (j + 1) for j in range(10)]  # 45, 40, ..., 5, 0 ms (and EPS)
    assert eng.counters.overruns == sum(x > 0.005 for x in late)  # late by more than a chunk
    clock.advance(0.005)
    assert wait_until(lambda: eng.snapshot().k == 55)
    eng.set_speed(10.0)
    k0 = eng.snapshot().k
    clock.advance(0.1 + EPS)  # 1000 steps due at 10x
    assert wait_until(lambda: eng.snapshot().k == k0 + 1000)
    c = eng.counters
    assert c.realigned == 0 and c.overruns >= 1 and c.steps >= 1055
    assert eng.snapshot().t == pytest.approx((k0 + 1000) * DT)


def test_a_paced_engine_far_behind_realigns_instead_of_racing(hover, engines):
    eng, clock = started(engines, hover)
    clock.advance(0.01 + EPS)
    assert wait_until(lambda: eng.snapshot().k == 10)
    clock.advance(1.0)  # a second lost (the machine stalled): more than max_lag
    assert wait_until(lambda: eng.counters.realigned == 1)
    assert wait_until(lambda: eng.snapshot().k == 15)  # one chunk at once, the rest dropped
    clock.advance(0.005 + EPS)
    assert wait_until(lambda: eng.snapshot().k == 20)
    assert eng.counters.realigned == 1


def test_a_change_reaches_the_plant_within_the_steps_already_due(hover, engines):
    eng, clock = started(engines, hover)
    clock.advance(0.0031)  # within the first chunk: 3 steps due
    change = eng.submit({"controller": {"pid": {"position": {"z": {"kp": 50.0}}}}})
    assert change.wait(TIMEOUT)
    assert change.step == 0  # applied at the boundary it found
    assert wait_until(lambda: eng.snapshot().k == 3)  # and the steps due ran with it at once
    assert change.first_step is not None
    assert eng.snapshot().k == 3
