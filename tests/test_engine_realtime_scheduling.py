"""Real-time scheduling of the simulation thread (``Engine(realtime=True)``,
nrotor_core/engine/realtime.py): granted where the system permits it, refused cleanly where
not, and left again by a thread that uses too much of a core."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import pytest

import nrotor_core as nc
from nrotor_core.engine import Engine
from nrotor_core.engine import realtime as rt
from servers import wait_until

pytestmark = pytest.mark.engine

PRESETS = Path(__file__).resolve().parent.parent / "presets"


def permitted() -> bool:
    """Whether this process may give a thread SCHED_FIFO (tried on a thread of its own)."""
    import threading

    out = []

    def probe():
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt.RT_PRIORITY))
            out.append(True)
        except OSError:
            out.append(False)

    t = threading.Thread(target=probe)
    t.start()
    t.join()
    return out[0]


def policy(engine) -> int:
    return os.sched_getscheduler(engine._worker.thread.native_id)


@pytest.fixture
def engine_factory():
    made = []

    def make(**kw):
        e = Engine(nc.load_preset(PRESETS / "crazyflie2.yaml"), **kw)
        made.append(e)
        e.start()
        assert wait_until(lambda: e.counters.steps > 100), "the flight did not start"
        return e

    yield make
    for e in made:
        e.stop()


def test_the_thread_runs_under_the_policy_the_engine_reports(engine_factory):
    plain = engine_factory()
    assert not plain.realtime and policy(plain) == os.SCHED_OTHER
    asked = engine_factory(realtime=True)
    assert asked.realtime == permitted()
    assert policy(asked) == (os.SCHED_FIFO if asked.realtime else os.SCHED_OTHER)
    if asked.realtime:
        assert os.sched_getparam(asked._worker.thread.native_id).sched_priority == rt.RT_PRIORITY
    assert os.sched_getscheduler(0) == os.SCHED_OTHER, "only the simulation thread changes its scheduling"


def test_a_refusal_is_logged_once_and_the_flight_goes_on(engine_factory, monkeypatch, caplog):
    def refuse(*_a):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.setattr(rt, "_refusal_logged", False)
    with caplog.at_level(logging.INFO, logger="nrotor_core.engine"):
        a = engine_factory(realtime=True)
        b = engine_factory(realtime=True)
    assert not a.realtime and not b.realtime
    said = [r.getMessage() for r in caplog.records if "real-time scheduling not permitted" in r.getMessage()]
    assert len(said) == 1 and "ulimit -r" in said[0]
    steps = a.counters.steps
    assert wait_until(lambda: a.counters.steps > steps + 100) and a.status == "running"


@pytest.mark.skipif(not permitted(), reason="this system grants no real-time scheduling (the refusal is tested above)")
def test_a_thread_using_more_than_its_share_of_a_core_leaves_real_time(engine_factory, monkeypatch, caplog):
    monkeypatch.setattr(rt, "MAX_CPU_FRACTION", -1.0)  # every thread uses more than that
    with caplog.at_level(logging.WARNING, logger="nrotor_core.engine"):
        e = engine_factory(realtime=True)
        assert wait_until(lambda: not e.realtime)
    assert policy(e) == os.SCHED_OTHER
    assert any("left real-time scheduling" in r.getMessage() for r in caplog.records)
    steps = e.counters.steps
    assert wait_until(lambda: e.counters.steps > steps + 100) and e.status == "running"
