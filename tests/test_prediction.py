"""The ghost response (issue 13): the standard step flown with a candidate change, before applying it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core.changes import apply_change
from nrotor_core.config.reference import Reference, Signal
from nrotor_core.prediction import STEP_AT, predict_step, standard_step

PRESETS = Path(__file__).resolve().parent.parent / "presets"


@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


@pytest.fixture(scope="module")
def turned(cf):
    """The Crazyflie resting at yaw 90 deg."""
    return cf.replace(reference=Reference(yaw=Signal("constant", {"value": math.pi / 2})))


def _pid(channel_gains: dict) -> dict:
    return {"controller": {"pid": {"position": channel_gains}}}


def test_the_prediction_is_the_flight_of_the_candidate_configuration(turned):
    change = _pid({"x": {"kp": 6.0}})
    predicted = predict_step(turned, "x", change)
    run = nc.simulate(standard_step(apply_change(turned, change), "x"))
    k0 = round(STEP_AT / turned.simulation.dt)
    np.testing.assert_allclose(predicted.t, run.t[k0:] - run.t[k0], atol=1e-12)
    rest, a = predicted.before, predicted.size
    assert a == pytest.approx(0.5)
    # resting at yaw 90 deg, the x loop's step is along inertial y (Figure 4.3)
    psi = math.pi / 2
    p_heading_x = math.cos(psi) * run.states[k0:, 0] + math.sin(psi) * run.states[k0:, 1]
    np.testing.assert_allclose(predicted.y, (p_heading_x - rest) / a, atol=1e-6)


def test_an_x_step_after_a_yaw_turn_is_flown_by_the_x_gains_not_the_y_gains(turned):
    base = predict_step(turned, "x").y
    x_changed = predict_step(turned, "x", _pid({"x": {"kp": 3.0}})).y
    y_changed = predict_step(turned, "x", _pid({"y": {"kp": 3.0}})).y
    assert np.max(np.abs(x_changed - base)) > 0.05
    np.testing.assert_allclose(y_changed, base, atol=1e-9)


def test_more_derivative_gain_damps_the_overshoot_and_slows_the_rise(cf):
    light = predict_step(cf, "z", _pid({"z": {"kd": 6.0}})).metrics
    heavy = predict_step(cf, "z", _pid({"z": {"kd": 24.0}})).metrics
    assert heavy["overshoot_percent"] < light["overshoot_percent"]
    assert heavy["rise_time"] > light["rise_time"]


def test_an_invalid_candidate_is_refused_with_its_field(cf):
    with pytest.raises(nc.PresetError) as exc:
        predict_step(cf, "x", _pid({"x": {"kp": -1.0}}))
    assert exc.value.path == "controller.pid.position.x.kp"


def test_the_lqr_prediction_designs_the_candidate_weights(cf):
    lqr = {"controller": {"type": "lqr"}}
    slow = predict_step(cf, "yaw", {"controller": {"type": "lqr", "lqr": {"yaw": {"R": 3.0}}}}).metrics
    fast = predict_step(cf, "yaw", lqr).metrics
    assert fast["rise_time"] < slow["rise_time"]


@pytest.mark.parametrize("ctrl_type", ["pid", "lqr"])
@pytest.mark.parametrize("channel", ["x", "y", "z", "yaw"])
def test_the_default_preset_meets_its_requirements_in_every_standard_step(cf, channel, ctrl_type):
    import dataclasses

    preset = cf.replace(controller=dataclasses.replace(cf.controller, type=ctrl_type))
    response = predict_step(preset, channel)
    assert response.meets(cf.requirements[channel]), response.metrics
