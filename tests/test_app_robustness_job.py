"""The Robustness tab's child process (app/robustness_job.py): the rows it flies are
``nc.sweep``'s in this process, bit for bit; a refused field is one message before any flight;
Stop keeps the flights that finished; it runs at the lowest priority in a session of its own;
and a cell's preview is ``predict_step`` before and after the change."""

from __future__ import annotations

import math
import os
import threading
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from app.robustness_job import NICE, SweepProcess
from nrotor_core.prediction import predict_step

PRESET = Path(__file__).resolve().parent.parent / "presets" / "crazyflie2.yaml"
KP, KD = "controller.pid.position.x.kp", "controller.pid.position.x.kd"


@pytest.fixture(scope="module")
def preset():
    return nc.load_preset(PRESET)


@pytest.fixture(scope="module")
def child():
    proc = SweepProcess()
    yield proc
    proc.close()


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def test_the_childs_rows_are_the_local_sweeps_bit_for_bit(child, preset):
    vary = {KP: [4.0, 10.0, 30.0], KD: [1.0, 5.0]}
    seen = []
    columns, complete = child.sweep(preset.to_dict(), vary, "step-x", lambda d, t: seen.append((d, t)))
    local = nc.sweep(preset, vary, test="step-x", processes=False)
    assert complete and seen[-1] == (6, 6)
    assert set(columns) == set(local.columns)
    for name, values in local.columns.items():
        assert len(columns[name]) == 6
        assert all(_same(a, b) for a, b in zip(columns[name], values, strict=True)), name


def test_the_child_runs_at_the_lowest_priority_in_a_session_of_its_own(child):
    assert os.getpriority(os.PRIO_PROCESS, child.pid) == NICE == 19
    assert os.getsid(child.pid) != os.getsid(0)


def test_a_refused_field_is_one_message_naming_it_before_any_flight(child, preset):
    seen = []
    with pytest.raises(ValueError, match=r"vehicle\.mas.*did you mean 'mass'"):
        child.sweep(preset.to_dict(), {"vehicle.mas": [0.03], KD: [1.0]}, "step-x", lambda d, t: seen.append(d))
    assert seen == []
    with pytest.raises(ValueError, match=r"vehicle\.mass.*got -2"):
        child.sweep(preset.to_dict(), {"vehicle.mass": [0.03, -2], KD: [1.0]}, "step-x")
    # and it keeps serving
    columns, complete = child.sweep(preset.to_dict(), {KP: [10.0], KD: [5.0]}, "hover")
    assert complete and columns["stable"] == [True]


def test_stop_keeps_the_flights_that_finished(child, preset):
    vary = {"vehicle.mass": [float(m) for m in np.linspace(0.028, 0.036, 40)], KD: [4.0, 5.0, 6.0, 7.0, 8.0]}
    stopped = threading.Event()

    def progress(done, total):
        if done > 0 and not stopped.is_set():
            stopped.set()
            child.stop()

    columns, complete = child.sweep(preset.to_dict(), vary, "hover", progress)
    flights = [int(f) for f in columns["flight"]]
    assert not complete and 0 < len(flights) < 200
    assert len(set(flights)) == len(flights) and all(0 <= f < 200 for f in flights)
    assert all(columns["stable"])
    # a stop that comes after the sweep is harmless: the next sweep runs whole
    columns, complete = child.sweep(preset.to_dict(), {KP: [10.0], KD: [5.0]}, "hover")
    assert complete and len(columns["flight"]) == 1


def test_a_preview_is_the_standard_step_before_and_after_the_change(child, preset):
    change = {"controller": {"pid": {"position": {"x": {"kp": 20.0, "kd": 2.0}}}}}
    now, ghost = child.preview(preset.to_dict(), change, "x")
    before, after = predict_step(preset, "x"), predict_step(preset, "x", change)
    assert now == ([float(v) for v in before.t], [float(v) for v in before.y])
    assert ghost == ([float(v) for v in after.t], [float(v) for v in after.y])
    assert max(ghost[1]) > max(now[1])  # the less damped cell overshoots more
