"""'Suggest gains' (issue 13): a suggestion meets the requirements when flown again; an
impossible requirement is said to be impossible."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

import nrotor_core as nc
from nrotor_core.config.requirements import Requirements, StepRequirement
from nrotor_core.prediction import predict_step
from nrotor_core.tuning import suggest_gains

PRESETS = Path(__file__).resolve().parent.parent / "presets"


@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


def _with_requirement(preset, channel, **req):
    channels = dict(preset.requirements.channels)
    channels[channel] = StepRequirement(**req)
    return preset.replace(requirements=Requirements(channels))


@pytest.mark.parametrize("ctrl_type", ["pid", "lqr"])
def test_a_suggestion_flown_again_meets_the_requirement(cf, ctrl_type):
    preset = _with_requirement(cf, "z", overshoot=5.0, settling=2.0)
    preset = preset.replace(controller=dataclasses.replace(preset.controller, type=ctrl_type))
    s = suggest_gains(preset, "z", time_budget=6.0)
    assert s.meets, s.message
    again = predict_step(preset, "z", s.change)  # validated and flown by the public path
    m = again.metrics
    assert m["overshoot_percent"] <= 5.0 and m["settling_time"] is not None and m["settling_time"] <= 2.0
    assert again.meets(preset.requirements["z"])
    assert s.flights > 10 and "overshoot" in s.message


def test_an_impossible_settling_time_is_reported_as_impossible(cf):
    # a 0.5 m x step with the tilt held to max_tilt cannot take less than a bang-bang move:
    # accelerate at g tan(max_tilt) for half the way, brake for the other half
    a_max = cf.vehicle.gravity * math.tan(cf.controller.limits.max_tilt)
    assert 2.0 * math.sqrt(0.5 / a_max) > 0.3
    preset = _with_requirement(cf, "x", overshoot=10.0, settling=0.3)
    s = suggest_gains(preset, "x", time_budget=3.0)
    assert not s.meets
    assert "cannot be met" in s.message and "0.3 s" in s.message


def test_an_unknown_channel_is_refused(cf):
    with pytest.raises(nc.PresetError, match="x, y, z, yaw"):
        suggest_gains(cf, "roll")
