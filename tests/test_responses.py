"""Step responses cut out of a repeating test (issue 13), checked on responses known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core.config.reference import excitation
from nrotor_core.config.requirements import StepRequirement
from nrotor_core.responses import cut_step_responses

DT = 0.001


def _first_order(t, steps, tau):
    """The exact response of ``tau y' + y = r`` to a piecewise-constant reference ``steps``:
    list of (time, value); y starts at the first value."""
    y = np.empty_like(t)
    level, t_last, y_last = steps[0][1], 0.0, steps[0][1]
    edges = steps[1:] + [(math.inf, None)]
    j = 0
    for k, tk in enumerate(t):
        while tk >= edges[j][0] - 1e-12:
            y_last = level + (y_last - level) * math.exp(-(edges[j][0] - t_last) / tau)
            t_last, level = edges[j][0], edges[j][1]
            j += 1
        y[k] = level + (y_last - level) * math.exp(-(tk - t_last) / tau)
    return y


def _reference(t, steps):
    r = np.full_like(t, steps[0][1])
    for ts, v in steps[1:]:
        r[t >= ts - 1e-12] = v
    return r


def test_first_order_steps_up_and_down_give_the_same_normalised_response_and_its_exact_metrics():
    tau, hold = 0.2, 4.0
    t = np.arange(0.0, 16.0, DT)
    steps = [(0.0, 0.0), (1.0, 0.5), (5.0, -0.5), (9.0, 0.25), (13.0, 0.25 + 1e-3)]
    y, r = _first_order(t, steps, tau), _reference(t, steps)
    cuts = cut_step_responses(t, y, r, "x", hold=hold)
    assert [c.t0 for c in cuts] == pytest.approx([1.0, 5.0, 9.0, 13.0], abs=DT / 2)
    assert [c.size for c in cuts] == pytest.approx([0.5, -1.0, 0.75, 1e-3])
    assert [c.complete for c in cuts] == [True, True, True, False]  # the last lasts 3 s of 4
    for c in cuts[:3]:
        np.testing.assert_allclose(c.y, 1.0 - np.exp(-c.t / tau), atol=1e-8)  # aligned, 0 -> 1 (e^-20 left)
        m = c.metrics
        assert m["rise_time"] == pytest.approx(tau * math.log(9.0), abs=2 * DT)
        assert m["settling_time"] == pytest.approx(tau * math.log(50.0), abs=2 * DT)
        assert m["overshoot_percent"] == 0.0
        assert m["iae"] == pytest.approx(tau * (1.0 - math.exp(-c.t[-1] / tau)), rel=1e-4)
        assert abs(m["steady_state_error"]) < 1e-6


def test_overshoot_of_a_second_order_response_matches_its_damping():
    zeta, wn = 0.3, 6.0
    t = np.arange(0.0, 8.0, DT)
    wd = wn * math.sqrt(1 - zeta**2)
    s = np.clip(t - 2.0, 0.0, None)
    frac = 1 - np.exp(-zeta * wn * s) * (np.cos(wd * s) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * s))
    r = np.where(t >= 2.0, 1.3, 0.3)
    (cut,) = cut_step_responses(t, 0.3 + frac, r, "z")
    want = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert cut.metrics["overshoot_percent"] == pytest.approx(want, rel=1e-4)
    assert not cut.meets(StepRequirement(overshoot=10, settling=3))
    assert cut.meets(StepRequirement(overshoot=want + 1, settling=cut.metrics["settling_time"] + 0.01))


def test_yaw_is_measured_the_short_way_round_across_pi():
    t = np.arange(0.0, 6.0, DT)
    r = np.where(t >= 1.0, -math.pi + 0.1, math.pi - 0.3)  # a +0.4 rad step across +-pi
    y = np.where(t >= 1.0, r - 0.4 * np.exp(-(t - 1.0) / 0.1), r)
    y = (y + math.pi) % (2 * math.pi) - math.pi  # as the state stores it
    (cut,) = cut_step_responses(t, y, r, "yaw")
    assert cut.size == pytest.approx(0.4)
    np.testing.assert_allclose(cut.y, 1 - np.exp(-cut.t / 0.1), atol=1e-9)


def test_a_flight_of_the_repeating_test_gives_one_response_per_step(crazyflie_preset):
    preset = crazyflie_preset.replace(reference=excitation(crazyflie_preset.reference, "x", hold=2.0))
    run = nc.simulate(preset, duration=8.0)
    cuts = cut_step_responses(run.t, run.states[:, 0], run.references[:, 0], "x", hold=2.0)
    assert [round(c.t0, 3) for c in cuts] == [2.0, 4.0, 6.0]  # t = 0 starts at the first level
    assert [round(c.size, 6) for c in cuts] == [-1.0, 1.0, -1.0]
    for c in cuts:  # the tuned Crazyflie: < 10 % overshoot, settled within the 2 s hold
        assert c.metrics["overshoot_percent"] < 10 and c.metrics["settling_time"] is not None


@pytest.fixture
def crazyflie_preset():
    from pathlib import Path

    return nc.load_preset(Path(__file__).resolve().parent.parent / "presets" / "crazyflie2.yaml")


def test_a_ramp_or_a_sine_reference_is_no_step_and_a_step_after_it_is_still_found():
    """A reference that changes at every sample (the sawtooth and sine references) holds no step;
    a step held after it is cut out as usual, in the heading frame of a yaw that ramped before."""
    from nrotor_core.responses import history_step_responses

    tau = 0.2
    t = np.arange(0.0, 12.0, DT)
    ramp = t < 4.0
    ref = np.zeros((t.size, 4))
    ref[:, 0] = np.where(ramp, 0.5 * np.sin(2 * np.pi * t / 2.0), 0.0)  # x: a sine, then 0, then a step at 6 s
    ref[t >= 6.0, 0] = 0.5
    ref[:, 3] = np.where(ramp, 0.25 * t, 1.0)  # yaw: a ramp to 1 rad, then held
    state = np.zeros((t.size, 12))
    state[:, 0] = _first_order(t, [(0.0, 0.0), (6.0, 0.5)], tau)  # x^(I) after the ramp, heading 1 rad
    state[:, 5] = ref[:, 3]
    xy_inertial = np.column_stack([np.cos(1.0) * state[:, 0], np.sin(1.0) * state[:, 0]])
    ref_inertial = np.column_stack([np.cos(1.0) * ref[:, 0], np.sin(1.0) * ref[:, 0]])
    state[:, 0:2] = np.where(ramp[:, None], 0.0, xy_inertial)
    ref[:, 0:2] = np.where(ramp[:, None], ref[:, 0:2], ref_inertial)
    assert cut_step_responses(t[ramp], ref[ramp, 0], ref[ramp, 0], "x") == []  # every sample moves: no step
    assert cut_step_responses(t[ramp], ref[ramp, 3], ref[ramp, 3], "yaw") == []
    cuts = history_step_responses({"t": t, "state": state, "reference": ref})
    x = [c for c in cuts["x"] if c.size > 0.1]
    assert [c.t0 for c in x] == pytest.approx([6.0], abs=DT / 2)  # the heading-frame x step, size 0.5
    assert x[0].size == pytest.approx(0.5)
    np.testing.assert_allclose(x[0].y, 1.0 - np.exp(-x[0].t / tau), atol=1e-8)
