"""The live analysis (app/background.py, app/analysis_job.py): in the dashboard's process, on
every configuration that changes what ``nc.analyse`` reads, the latest one winning.

A stand-in engine whose configuration the test sets, and panels that record what they are
asked to show; the waits are on what was shown, never on time.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import threadpoolctl

import nrotor_core as nc
from app import analysis_job
from app.background import Background

CRAZYFLIE = Path(__file__).resolve().parent.parent / "presets" / "crazyflie2.yaml"
TIMEOUT = 60.0


@dataclass(frozen=True)
class Config:
    version: int
    preset: object


class FakeEngine:
    crash = None

    def __init__(self, preset):
        self.configuration = Config(0, preset)

    def set(self, preset):
        self.configuration = Config(self.configuration.version + 1, preset)

    def history(self, seconds=None):
        return {}


class Recorder:
    """Both panels: what was shown, in order; ``gate`` (if set) holds the first analysis shown."""

    def __init__(self):
        self.calls = []
        self.changed = threading.Condition()
        self.gate = None

    def _note(self, *call):
        with self.changed:
            self.calls.append(call)
            self.changed.notify_all()

    def show_result(self, result, preset, version=None, elapsed_s=None):
        if self.gate is not None:
            gate, self.gate = self.gate, None
            with self.changed:  # a wait on "the gate was taken" hears it now (not after TIMEOUT)
                self.changed.notify_all()
            gate.wait(TIMEOUT)
        self._note("analysis", version, result)

    def show_analysis(self, text):
        self._note("text", text)

    def show_steps(self, text):
        pass

    def show_trim(self, trim, failures):
        self._note("trim", trim)

    def wait_for(self, predicate):
        with self.changed:
            assert self.changed.wait_for(lambda: predicate(self.calls), TIMEOUT), self.calls

    def analysed(self):
        return [c[1] for c in self.calls if c[0] == "analysis"]


@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(CRAZYFLIE)


def with_kp(preset, kp):
    data = preset.to_dict()
    data["controller"]["pid"]["position"]["x"]["kp"] = kp
    return nc.preset_from_dict(data)


@pytest.fixture
def running(cf):
    engine, panels = FakeEngine(cf), Recorder()
    bg = Background(engine, panels, panels)
    bg.start()
    yield engine, panels, bg
    bg.stop()


def test_a_gain_change_shows_the_analysis_of_the_new_configuration(cf, running):
    engine, panels, bg = running
    panels.wait_for(lambda calls: 0 in [c[1] for c in calls if c[0] == "analysis"])
    new = with_kp(cf, 2.0 * cf.controller.pid.gains("position", "x").kp)
    engine.set(new)
    panels.wait_for(lambda calls: 1 in [c[1] for c in calls if c[0] == "analysis"])
    shown = next(c[2] for c in panels.calls if c[0] == "analysis" and c[1] == 1)
    np.testing.assert_allclose(np.sort_complex(shown.channels["x"].eigenvalues),
                               np.sort_complex(nc.analyse(new).channels["x"].eigenvalues), rtol=1e-9)  # fmt: skip
    assert bg.analysis_version == 1


def test_the_latest_configuration_wins(cf, running):
    """Versions that come and go while an analysis runs are never analysed."""
    engine, panels, _bg = running
    panels.wait_for(lambda calls: panels.analysed() == [0])
    gate = threading.Event()
    panels.gate = gate  # the next analysis shown waits here
    engine.set(with_kp(cf, 11.0))  # version 1: being analysed while 2 and 3 arrive
    panels.wait_for(lambda calls: panels.gate is None)  # its show_result has started
    engine.set(with_kp(cf, 12.0))
    engine.set(with_kp(cf, 13.0))
    gate.set()
    panels.wait_for(lambda calls: 3 in panels.analysed())
    assert panels.analysed() == [0, 1, 3]


def test_the_trim_comes_first_and_a_new_reference_analyses_nothing(cf, running):
    engine, panels, _bg = running
    panels.wait_for(lambda calls: panels.analysed() == [0])
    assert [c[0] for c in panels.calls][:2] == ["trim", "analysis"]  # the Rotors tab does not wait for the analysis
    data = cf.to_dict()
    data["reference"] = {"x": 0.5, "y": 0.0, "z": 1.0, "yaw": 0.0}
    engine.set(nc.preset_from_dict(data))
    heavier = cf.vehicle.replace(mass=1.1 * cf.vehicle.mass)
    data["vehicle"] = heavier.to_dict()
    engine.set(nc.preset_from_dict(data))  # version 2: another vehicle
    panels.wait_for(lambda calls: 2 in panels.analysed())
    assert panels.analysed() == [0, 2]  # the reference alone (version 1) changed nothing analysed
    kinds = [c[0] for c in panels.calls]
    assert kinds == ["trim", "analysis", "trim", "analysis"]


def test_the_analysis_runs_on_one_blas_thread(cf, monkeypatch):
    seen = []

    def spy(preset):
        seen.append([i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"])
        return "result"

    monkeypatch.setattr(analysis_job.nc, "analyse", spy)
    out = analysis_job.analyse(cf)
    assert out.result == "result" and out.error == ""
    assert seen and all(n == 1 for n in seen[0])


def test_a_failing_analysis_is_shown_as_one_line(cf, monkeypatch):
    def broken(preset):
        raise nc.NRotorError("the loop cannot be linearised here")

    monkeypatch.setattr(analysis_job.nc, "analyse", broken)
    out = analysis_job.analyse(cf)
    assert out.result is None and out.error.startswith("analysis unavailable: NRotorError: the loop cannot")
    assert "\n" not in out.error
