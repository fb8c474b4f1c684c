"""The reference generator (sec. 3.1.2) and the step-response metrics.

Reference values are checked against the formulas of the module docstring of
``nrotor_core.references``; metrics against synthetic responses whose rise time,
overshoot, settling time and steady-state error are known in closed form (first- and
second-order systems) or by root finding on the formula.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from scipy.optimize import brentq

import nrotor_core as nc
from nrotor_core.metrics import channel_metrics
from nrotor_core.references import Reference, Signal, reference_from_dict, reference_values


# ================================================================ references
def ref_with(channel, data):
    return reference_from_dict({channel: data})


def test_constant_and_bare_number():
    r = reference_from_dict({"x": {"type": "constant", "value": 0.7}, "y": -1.25})
    for t in (0.0, 3.3, 1000.0):
        x, y, z, yaw = reference_values(r, t)
        assert (x, y) == (0.7, -1.25)
        assert z == 1.0 and yaw == 0.0  # defaults: hover at 1 m, yaw 0


def test_step_is_initial_before_its_time_and_final_from_it_on():
    r = ref_with("z", {"type": "step", "initial": 1.0, "final": 2.5, "time": 2.0})
    assert reference_values(r, 0.0)[2] == 1.0
    assert reference_values(r, 1.999)[2] == 1.0
    assert reference_values(r, 2.0)[2] == 2.5
    assert reference_values(r, 50.0)[2] == 2.5


@pytest.mark.parametrize("t", [0.0, 0.5, 1.0, 1.5, 2.0, 2.7, 13.1])
def test_sine_is_offset_plus_amplitude_sin_2pi_t_over_T(t):
    o, A, T = 0.3, 0.8, 2.0
    r = ref_with("y", {"type": "sine", "offset": o, "amplitude": A, "period": T})
    assert reference_values(r, t)[1] == pytest.approx(o + A * math.sin(2 * math.pi * t / T), abs=1e-12)


def test_sine_quarter_periods():
    r = ref_with("x", {"type": "sine", "offset": 1.0, "amplitude": 0.5, "period": 4.0})
    np.testing.assert_allclose(
        reference_values(r, [0.0, 1.0, 2.0, 3.0, 4.0])[:, 0], [1.0, 1.5, 1.0, 0.5, 1.0], atol=1e-12
    )


def test_sawtooth_rises_from_offset_minus_amplitude_to_offset_plus_amplitude_then_jumps_back():
    o, A, T = 2.0, 0.5, 4.0
    r = ref_with("x", {"type": "sawtooth", "offset": o, "amplitude": A, "period": T})
    ts = [0.0, 1.0, 2.0, 3.0, 3.999, 4.0, 5.0, 10.0]
    want = [o - A, o - A / 2, o, o + A / 2, o + A * (2 * 3.999 / 4 - 1), o - A, o - A / 2, o]
    np.testing.assert_allclose(reference_values(r, ts)[:, 0], want, atol=1e-9)
    # linear within a period: constant slope 2 A / T
    t = np.linspace(0.1, 3.9, 50)
    np.testing.assert_allclose(np.diff(reference_values(r, t)[:, 0]) / np.diff(t), 2 * A / T, rtol=1e-9)


def test_yaw_channel_takes_angles():
    r = ref_with("yaw", {"type": "step", "initial": 0.0, "final": math.pi / 2, "time": 1.0})
    assert reference_values(r, 0.5)[3] == 0.0 and reference_values(r, 1.0)[3] == pytest.approx(math.pi / 2)


def test_at_vectorised_matches_scalar():
    r = reference_from_dict({
        "x": {"type": "sine", "offset": 0.0, "amplitude": 1.0, "period": 3.0},
        "y": {"type": "sawtooth", "offset": 0.5, "amplitude": 0.2, "period": 1.5},
        "z": {"type": "step", "initial": 1.0, "final": 2.0, "time": 0.7},
        "yaw": 0.3,
    })  # fmt: skip
    ts = np.linspace(0.0, 5.0, 23)
    many = reference_values(r, ts)
    assert many.shape == (23, 4)
    for k, t in enumerate(ts):
        np.testing.assert_array_equal(many[k], reference_values(r, float(t)))


def test_waypoints_hold_from_their_time_until_the_next():
    r = reference_from_dict({"waypoints": [
        {"t": 1.0, "x": 1.0, "y": 2.0, "z": 3.0, "yaw": 0.5},
        {"t": 2.5, "x": -1.0, "z": 1.5},
        {"t": 4.0, "y": 0.25, "z": 2.0, "yaw": -1.0},
    ]})  # fmt: skip
    # the first waypoint holds from t = 0, even though it is timed at 1 s
    np.testing.assert_array_equal(reference_values(r, 0.0), [1.0, 2.0, 3.0, 0.5])
    np.testing.assert_array_equal(reference_values(r, 2.4999), [1.0, 2.0, 3.0, 0.5])
    # missing fields are 0
    np.testing.assert_array_equal(reference_values(r, 2.5), [-1.0, 0.0, 1.5, 0.0])
    np.testing.assert_array_equal(reference_values(r, 3.9), [-1.0, 0.0, 1.5, 0.0])
    np.testing.assert_array_equal(reference_values(r, 4.0), [0.0, 0.25, 2.0, -1.0])
    np.testing.assert_array_equal(reference_values(r, 1e5), [0.0, 0.25, 2.0, -1.0])


def test_replace_channel_changes_one_channel_and_drops_waypoints():
    wp = reference_from_dict({"waypoints": [{"t": 0, "x": 5.0, "z": 2.0}]})
    r = wp.replace_channel("y", Signal("constant", {"value": 0.4}))
    assert r.waypoints == ()
    np.testing.assert_array_equal(reference_values(r, 1.0), [0.0, 0.4, 1.0, 0.0])
    base = Reference()
    r2 = base.replace_channel("x", Signal("step", {"initial": 0.0, "final": 1.0, "time": 1.0}))
    assert reference_values(base, 2.0)[0] == 0.0 and reference_values(r2, 2.0)[0] == 1.0


def test_to_dict_round_trips():
    data = {
        "x": {"type": "sine", "offset": 0.1, "amplitude": 0.2, "period": 3.0},
        "y": {"type": "sawtooth", "offset": 0.0, "amplitude": 1.0, "period": 2.0},
        "z": {"type": "step", "initial": 1.0, "final": 2.0, "time": 1.0},
        "yaw": {"type": "constant", "value": 0.5},
    }
    r = reference_from_dict(data)
    assert reference_from_dict(r.to_dict()) == r
    wp = reference_from_dict({"waypoints": [{"t": 0, "x": 1.0}, {"t": 2, "z": 3.0}]})
    assert reference_from_dict(wp.to_dict()) == wp


BAD_REFERENCES = [
    ({"x": {"type": "step", "initial": 0.0, "final": 1.0}}, "reference.x.time"),
    ({"x": {"type": "sinus", "offset": 0.0, "amplitude": 1.0, "period": 1.0}}, "reference.x.type"),
    ({"z": {"type": "sine", "offset": 1.0, "amplitude": -1.0, "period": 2.0}}, "reference.z.amplitude"),
    ({"x": {"type": "sawtooth", "offset": 0.0, "amplitude": 1.0, "period": 0.0}}, "reference.x.period"),
    ({"x": {"type": "step", "initial": 0.0, "final": 1.0, "time": -1.0}}, "reference.x.time"),
    ({"x": {"type": "step", "initial": 0.0, "final": 1.0, "time": 1.0, "slope": 2.0}}, "reference.x.slope"),
    ({"yaw": {"type": "constant", "value": "north"}}, "reference.yaw.value"),
    ({"y": {"type": "constant", "value": float("nan")}}, "reference.y.value"),
    ({"x": 5000.0}, "reference.x"),
    ({"x": True}, "reference.x"),
    ({"x": [0.0, 1.0]}, "reference.x"),
    ({"roll": 0.0}, "reference.roll"),
    ({"waypoints": []}, "reference.waypoints"),
    ({"waypoints": {"t": 0}}, "reference.waypoints"),
    ({"waypoints": [{"t": 0.0, "z": 1.0}, {"t": 0.0, "z": 2.0}]}, "reference.waypoints[1].t"),
    ({"waypoints": [{"t": 0.0, "z": 1.0}, {"t": 2.0, "w": 2.0}]}, "reference.waypoints[1].w"),
    ({"waypoints": [{"t": 0.0}, 3.0]}, "reference.waypoints[1]"),
    ({"waypoints": [{"t": 0.0, "x": 1e4}]}, "reference.waypoints[0].x"),
    ({"waypoints": [{"t": 0.0}], "x": 1.0}, "reference"),
    ([1.0, 2.0], "reference"),
]


@pytest.mark.parametrize("data, path", BAD_REFERENCES, ids=[p for _, p in BAD_REFERENCES])
def test_bad_reference_raises_preset_error_naming_the_path(data, path):
    with pytest.raises(nc.PresetError) as info:
        reference_from_dict(data)
    assert info.value.path == path
    assert path in str(info.value)


def test_bad_reference_in_a_preset_file_names_path_and_line(crazyflie):
    text = yaml.safe_dump({"name": "t", "vehicle": crazyflie.to_dict()}, sort_keys=False)
    text += "reference:\n  x: {type: step, initial: 0.0, final: 1.0, time: 1.0}\n  z: {type: sine, offset: 1.0}\n"
    line = text.splitlines().index("  z: {type: sine, offset: 1.0}") + 1
    with pytest.raises(nc.PresetError) as info:
        nc.parse_preset(text)
    assert info.value.path == "reference.z.amplitude"
    assert info.value.line == line


# ================================================================ metrics
DT = 1e-3


def first_order(t, t0, r0, r1, tau, gain=1.0):
    s = np.clip(t - t0, 0.0, None)
    return r0 + gain * (r1 - r0) * (1.0 - np.exp(-s / tau))


def second_order_unit(s, zeta, wn):
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2), 0 < zeta < 1."""
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    return 1.0 - np.exp(-zeta * wn * s) / math.sqrt(1 - zeta**2) * np.sin(wd * s + phi)


def step_ref(t, t0, r0, r1):
    return np.where(t < t0 - 1e-12, r0, r1)


@pytest.mark.parametrize("r0, r1", [(0.5, 2.0), (2.0, -1.0)])
def test_first_order_step_metrics(r0, r1):
    """y = r0 + d (1 - e^{-s/tau}): rise 10-90 % = tau ln 9, 2 % settling = tau ln 50, no overshoot."""
    tau, t0 = 0.4, 1.0
    t = np.arange(0.0, 10.0 + DT / 2, DT)
    m = channel_metrics(t, first_order(t, t0, r0, r1, tau), step_ref(t, t0, r0, r1))
    assert m["step"] is True
    assert m["step_time"] == pytest.approx(t0)
    assert m["step_size"] == pytest.approx(r1 - r0)
    assert m["rise_time"] == pytest.approx(tau * math.log(9.0), abs=2 * DT)
    assert m["settling_time"] == pytest.approx(tau * math.log(50.0), abs=2 * DT)
    assert m["overshoot_percent"] == pytest.approx(0.0, abs=1e-12)
    assert m["steady_state_error"] == pytest.approx(0.0, abs=1e-8)


def _crossings(f, s_max, n=200001):
    """All roots of f on (0, s_max], bracketed on a fine grid and refined with brentq."""
    s = np.linspace(1e-9, s_max, n)
    v = f(s)
    idx = np.flatnonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)
    return [brentq(f, s[i], s[i + 1], xtol=1e-12) for i in idx]


@pytest.mark.parametrize("zeta, wn", [(0.3, 5.0), (0.5, 4.0), (0.7, 3.0)])
@pytest.mark.parametrize("r0, r1", [(0.0, 1.0), (1.0, -1.0)])
def test_second_order_step_metrics(zeta, wn, r0, r1):
    """Overshoot exp(-pi zeta / sqrt(1 - zeta^2)); rise and 2 % settling by root finding on the formula."""
    t0, t_end = 0.5, 12.0
    d = r1 - r0
    t = np.arange(0.0, t_end + DT / 2, DT)
    s = np.clip(t - t0, 0.0, None)
    y = r0 + d * second_order_unit(s, zeta, wn)
    m = channel_metrics(t, y, step_ref(t, t0, r0, r1))

    def unit(x):
        return second_order_unit(x, zeta, wn)

    os_expected = 100.0 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    rise_expected = _crossings(lambda x: unit(x) - 0.9, 5.0)[0] - _crossings(lambda x: unit(x) - 0.1, 5.0)[0]
    band = _crossings(lambda x: unit(x) - 1.02, t_end - t0) + _crossings(lambda x: unit(x) - 0.98, t_end - t0)
    settle_expected = max(band)
    assert m["overshoot_percent"] == pytest.approx(os_expected, abs=0.01)
    assert m["rise_time"] == pytest.approx(rise_expected, abs=2 * DT)
    assert m["settling_time"] == pytest.approx(settle_expected, abs=2 * DT)
    assert m["steady_state_error"] == pytest.approx(0.0, abs=1e-6)
    assert m["step_size"] == pytest.approx(d)


def test_steady_state_error_of_a_response_that_stops_short():
    """Settles 0.05 below a unit step: sse = 0.05, and 5 % off the target is never within 2 %."""
    t = np.arange(0.0, 10.0 + DT / 2, DT)
    y = first_order(t, 1.0, 0.0, 1.0, 0.3, gain=0.95)
    m = channel_metrics(t, y, step_ref(t, 1.0, 0.0, 1.0))
    assert m["steady_state_error"] == pytest.approx(0.05, abs=1e-9)
    assert m["settling_time"] is None
    assert m["overshoot_percent"] == 0.0
    # 10 % and 90 % of the step: 0.95 (1 - e^{-s/tau}) = 0.1 and 0.9
    rise = 0.3 * (math.log(1 - 0.1 / 0.95) - math.log(1 - 0.9 / 0.95))
    assert m["rise_time"] == pytest.approx(rise, abs=2 * DT)


def test_steady_state_error_window_is_at_least_0_2_s():
    """One second after the step: 10 % would be 0.1 s, so the last 0.2 s are averaged."""
    t = np.arange(0.0, 1.5 + DT / 2, DT)
    r = step_ref(t, 0.5, 0.0, 1.0)
    s = t - 0.5
    err = np.where(s >= 0.9 - 1e-9, 0.1, np.where(s >= 0.8 - 1e-9, 0.3, 0.0))
    m = channel_metrics(t, r - err, r)
    assert m["steady_state_error"] == pytest.approx(0.2, abs=0.01)


def test_steady_state_error_window_is_the_last_10_percent():
    """A 10 s run (step at its start): the last 1 s is averaged, nothing before it."""
    t0 = 0.01
    t = np.arange(0.0, 10.0 + t0 + DT / 2, DT)
    r = step_ref(t, t0, 0.0, 1.0)
    err = np.where(t >= t[-1] - 1.0 - 1e-9, 0.04, 0.5)  # 0.04 over the last 1 s, 0.5 before
    m = channel_metrics(t, r - err, r)
    # 10 % of the run or of the time since the step: 1.0 s either way (to 1 ms)
    assert m["steady_state_error"] == pytest.approx(0.04, abs=1e-3)


def test_settling_is_zero_when_always_inside_the_band():
    t = np.arange(0.0, 3.0, DT)
    r = step_ref(t, 1.0, 0.0, 1.0)
    y = r.copy()
    y[t >= 1.0] = 1.0 + 0.01 * np.sin(7 * t[t >= 1.0])
    assert channel_metrics(t, y, r)["settling_time"] == 0.0


def test_rms_error_of_a_constant_offset_and_of_a_sine():
    t = np.arange(0.0, 8.0, DT)  # 8 whole periods of 1 s
    r = np.full_like(t, 1.0)
    m = channel_metrics(t, r + 0.03, r)
    assert m["rms_error"] == pytest.approx(0.03, rel=1e-12)
    assert m["step"] is False
    m = channel_metrics(t, r + 0.2 * np.sin(2 * np.pi * t), r)
    assert m["rms_error"] == pytest.approx(0.2 / math.sqrt(2), rel=1e-6)


def test_a_reference_that_changes_more_than_once_is_not_a_step():
    t = np.arange(0.0, 6.0, DT)
    r = np.where(t < 2, 0.0, np.where(t < 4, 1.0, 0.5))
    m = channel_metrics(t, r, r)
    assert m["step"] is False and m["rms_error"] == 0.0
    sine = np.sin(t)
    assert channel_metrics(t, sine, sine)["step"] is False


def test_yaw_error_is_wrapped_for_rms():
    """Hovering at yaw ~ +-pi: a measured -3.14 rad is close to a reference of +3.13 rad, not 6.27 rad away."""
    t = np.arange(0.0, 2 * np.pi * 4, DT)
    r = np.full_like(t, math.pi - 0.01)
    y_true = math.pi - 0.01 + 0.02 * np.sin(t)  # crosses +pi, measured wrapped to [-pi, pi)
    y = (y_true + np.pi) % (2 * np.pi) - np.pi
    assert np.any(y < 0)  # the measurement really wraps
    m = channel_metrics(t, y, r, angle=True)
    assert m["rms_error"] == pytest.approx(0.02 / math.sqrt(2), rel=1e-3)


def test_yaw_step_of_90_deg_metrics():
    tau, t0 = 0.25, 1.0
    t = np.arange(0.0, 8.0, DT)
    r = step_ref(t, t0, 0.0, math.pi / 2)
    m = channel_metrics(t, first_order(t, t0, 0.0, math.pi / 2, tau), r, angle=True)
    assert m["rise_time"] == pytest.approx(tau * math.log(9.0), abs=2 * DT)
    assert m["settling_time"] == pytest.approx(tau * math.log(50.0), abs=2 * DT)
    assert m["overshoot_percent"] == pytest.approx(0.0, abs=1e-12)


def test_yaw_step_across_plus_minus_pi_is_measured_the_short_way():
    """A reference step from 3.0 to -3.0 rad is a turn of 2 pi - 6 = +0.283 rad: the controller wraps
    its yaw error (outer loop) and turns the short way. A clean first-order turn that never passes the
    target has no overshoot and the first-order rise time tau ln 9."""
    tau, t0 = 0.4, 1.0
    delta = 2 * math.pi - 6.0
    t = np.arange(0.0, 10.0, DT)
    r = step_ref(t, t0, 3.0, -3.0)
    turn = first_order(t, t0, 3.0, 3.0 + delta, tau)  # 3.0 -> 3.283 rad, i.e. -3.0 rad wrapped
    y = (turn + np.pi) % (2 * np.pi) - np.pi
    m = channel_metrics(t, y, r, angle=True)
    assert m["steady_state_error"] == pytest.approx(0.0, abs=1e-6)
    assert m["overshoot_percent"] == pytest.approx(0.0, abs=1e-9)
    assert m["rise_time"] == pytest.approx(tau * math.log(9.0), abs=2 * DT)


@pytest.mark.parametrize("turns", [1, 2, -1, -3])
def test_a_yaw_step_of_whole_turns_asks_for_no_turn_and_says_it_wrapped(turns):
    """A reference jump of 2 pi k is the same heading: the vehicle, correctly, does not move. There is
    nothing to rise to or overshoot (None, not a division by a zero step), and the jump is reported."""
    t = np.arange(0.0, 6.0, DT)
    jump = 2 * math.pi * turns
    r = step_ref(t, 1.0, 0.3, 0.3 + jump)
    y = np.full_like(t, 0.3)  # holds its heading
    m = channel_metrics(t, y, r, angle=True)
    assert m["step"] is True and m["wrapped"] is True
    assert m["step_time"] == pytest.approx(1.0, abs=DT)
    assert m["step_size"] == pytest.approx(0.0, abs=1e-9)
    assert m["reference_step_size"] == pytest.approx(jump)
    assert m["rise_time"] is None and m["overshoot_percent"] is None and m["settling_time"] is None
    assert m["steady_state_error"] == pytest.approx(0.0, abs=1e-9)  # it is where it should be
    assert m["rms_error"] == pytest.approx(0.0, abs=1e-9)
    assert all(v is None or math.isfinite(v) for v in m.values() if not isinstance(v, bool))


def test_a_yaw_step_of_whole_turns_that_drifts_keeps_its_wrapped_steady_state_error():
    t = np.arange(0.0, 6.0, DT)
    r = step_ref(t, 1.0, 0.0, 2 * math.pi)
    y = np.full_like(t, -0.05)  # 0.05 rad short of the heading, before and after
    m = channel_metrics(t, y, r, angle=True)
    assert m["wrapped"] is True and m["rise_time"] is None
    assert m["steady_state_error"] == pytest.approx(0.05, abs=1e-9)


def test_a_yaw_step_of_three_quarter_turns_is_the_quarter_turn_back_and_says_it_wrapped():
    """+3 pi / 2 is -pi / 2 the short way: a clean first-order turn of -pi / 2 has the first-order
    rise time tau ln 9 and no overshoot, and the step says it wrapped."""
    tau, t0 = 0.3, 1.0
    t = np.arange(0.0, 8.0, DT)
    r = step_ref(t, t0, 0.0, 1.5 * math.pi)
    y = first_order(t, t0, 0.0, -0.5 * math.pi, tau)
    m = channel_metrics(t, y, r, angle=True)
    assert m["wrapped"] is True
    assert m["step_size"] == pytest.approx(-0.5 * math.pi)
    assert m["reference_step_size"] == pytest.approx(1.5 * math.pi)
    assert m["rise_time"] == pytest.approx(tau * math.log(9.0), abs=2 * DT)
    assert m["overshoot_percent"] == pytest.approx(0.0, abs=1e-9)


def test_a_yaw_step_within_half_a_turn_does_not_wrap_and_a_position_step_never_does():
    t = np.arange(0.0, 6.0, DT)
    r = step_ref(t, 1.0, 0.0, 1.0)
    y = first_order(t, 1.0, 0.0, 1.0, 0.2)
    yaw = channel_metrics(t, y, r, angle=True)
    assert yaw["wrapped"] is False and yaw["reference_step_size"] == yaw["step_size"] == pytest.approx(1.0)
    r = step_ref(t, 1.0, 0.0, 2 * math.pi)  # 2 pi metres is a step like any other
    x = channel_metrics(t, first_order(t, 1.0, 0.0, 2 * math.pi, 0.2), r)
    assert x["wrapped"] is False and x["step_size"] == pytest.approx(2 * math.pi)
    assert x["rise_time"] == pytest.approx(0.2 * math.log(9.0), abs=2 * DT)


def test_a_simulated_full_turn_yaw_step_does_not_turn_the_vehicle_and_its_metrics_say_so():
    """The Crazyflie asked to yaw from 0 to 2 pi: its controller wraps the yaw error (Figure 4.3), so
    it holds its heading, and the metrics report the wrapped reference rather than a failed step."""
    from nrotor_core.userpresets import resolve_preset  # a shipped preset by name

    preset = nc.load_preset(resolve_preset("crazyflie2"))
    ref = reference_from_dict({"z": 1.0, "yaw": {"type": "step", "initial": 0.0, "final": 2 * math.pi, "time": 1.0}})
    result = nc.simulate(preset, duration=4.0, reference=ref)
    assert result.crash is None
    assert np.max(np.abs(result.states[:, 8])) < 1e-6  # yaw never moved
    m = result.metrics()["yaw"]
    assert m["step"] is True and m["wrapped"] is True and m["step_size"] == pytest.approx(0.0, abs=1e-9)
    assert m["rise_time"] is None and m["overshoot_percent"] is None


def test_result_metrics_use_the_recorded_channels():
    """SimulationResult.metrics applies channel_metrics to x, y, z and yaw (state column 8)."""
    from nrotor_core.simulation import SimulationResult

    t = np.arange(0.0, 6.0, DT)
    n = t.size
    states = np.zeros((n, 12))
    refs = np.zeros((n, 4))
    refs[:, 0] = step_ref(t, 1.0, 0.0, 1.0)
    states[:, 0] = first_order(t, 1.0, 0.0, 1.0, 0.2)
    refs[:, 2] = 1.0
    states[:, 2] = 1.01
    refs[:, 3] = step_ref(t, 2.0, 0.0, 1.0)
    states[:, 8] = first_order(t, 2.0, 0.0, 1.0, 0.3)
    res = SimulationResult(t, states, refs, np.zeros((n, 4)), np.zeros((n, 4)), np.zeros((n, 7)),
                           np.zeros((n, 4), dtype=bool))  # fmt: skip
    m = res.metrics()
    assert set(m) == {"x", "y", "z", "yaw"}
    assert m["x"]["rise_time"] == pytest.approx(0.2 * math.log(9), abs=2 * DT)
    assert m["y"]["step"] is False and m["y"]["rms_error"] == 0.0
    assert m["z"]["step"] is False and m["z"]["rms_error"] == pytest.approx(0.01)
    assert m["yaw"]["step_time"] == pytest.approx(2.0)
    assert m["yaw"]["settling_time"] == pytest.approx(0.3 * math.log(50), abs=2 * DT)


# ------------------------------------------------------------ periodic references (issue 13)
def _jumps(ref, channel, t):
    v = reference_values(ref, t)[:, "xyz".index(channel) if channel != "yaw" else 3]
    return t[1:][np.abs(np.diff(v)) > 1e-12]


def test_square_wave_levels_and_edges():
    o, A, T, duty = 1.0, 0.5, 8.0, 0.25
    r = reference_from_dict({"z": {"type": "square", "offset": o, "amplitude": A, "period": T, "duty": duty}})
    t = np.arange(0.0, 40.0, 0.001)  # plant steps k dt, as the kernel sees them
    want = np.where(np.mod(t + 1e-9 * T, T) < duty * T, o + A, o - A)
    np.testing.assert_array_equal(reference_values(r, t)[:, 2], want)
    edges = _jumps(r, "z", t)
    np.testing.assert_allclose(edges, r.z.step_times(t[-1]), atol=1e-9)
    assert np.all(np.diff(edges) > 0) and {round(d, 9) for d in np.diff(edges)} == {2.0, 6.0}


def test_steps_sequence_repeats_its_values_after_start():
    values, hold, start = [0.3, -0.2, 0.0], 2.5, 1.0
    r = reference_from_dict({"yaw": {"type": "steps", "values": values, "hold": hold, "start": start}})
    t = np.arange(0.0, 30.0, 0.001)
    v = reference_values(r, t)[:, 3]
    for tk, vk in zip(t[::97], v[::97], strict=False):
        want = values[-1] if tk < start - 1e-12 else values[int((tk - start) / hold + 1e-9) % len(values)]
        assert vk == want, tk
    np.testing.assert_allclose(_jumps(r, "yaw", t), r.yaw.step_times(t[-1]), atol=1e-9)


def test_the_repeating_test_of_one_channel_is_a_square_wave_about_its_level():
    from nrotor_core.config.reference import excitation

    base = reference_from_dict({"x": 0.2, "z": 1.0, "yaw": {"type": "step", "initial": 0, "final": 0.5, "time": 2}})
    r = excitation(base, "yaw", hold=4.0)
    t = np.arange(0.0, 24.0, 0.001)
    v = reference_values(r, t)
    np.testing.assert_array_equal(v[:, 0], 0.2)  # the others rest where they were
    np.testing.assert_array_equal(v[:, 2], 1.0)
    assert set(np.round(v[:, 3], 12)) == {round(0.5 + math.pi / 4, 12), round(0.5 - math.pi / 4, 12)}
    np.testing.assert_allclose(_jumps(r, "yaw", t), [4.0, 8.0, 12.0, 16.0, 20.0], atol=1e-9)


def test_the_repeating_test_of_all_channels_excites_each_in_turn():
    from nrotor_core.config.reference import EXCITATION_AMPLITUDE, excitation

    r = excitation(Reference(), "all", hold=4.0)
    t = np.arange(0.0, 64.0, 0.001)
    v = reference_values(r, t)
    rest = np.array([0.0, 0.0, 1.0, 0.0])
    for i, c in enumerate(("x", "y", "z", "yaw")):
        a = EXCITATION_AMPLITUDE[c]
        for cycle in (0.0, 32.0):  # period 8 holds
            t_up, t_down, t_back = cycle + 8 * i, cycle + 8 * i + 4, cycle + 8 * i + 8
            k = lambda s: round(s / 0.001)  # noqa: E731
            assert v[k(t_up) + 1, i] == rest[i] + a and v[k(t_down) + 1, i] == rest[i] - a
            if t_back < 64:
                assert v[k(t_back) + 1, i] == rest[i]
            others = [j for j in range(4) if j != i]
            np.testing.assert_array_equal(
                v[k(t_up) : k(t_back), others], np.tile(rest[others], (k(t_back) - k(t_up), 1))
            )


@pytest.mark.parametrize("signal, path, word", [
    ({"type": "square", "offset": 0, "amplitude": 0.5, "period": 4, "duty": 0}, "reference.x.duty", "0, 1"),
    ({"type": "square", "offset": 0, "amplitude": -0.5, "period": 4}, "reference.x.amplitude", "0, 1000"),
    ({"type": "steps", "values": list(range(40)), "hold": 1}, "reference.x.values", "32"),
    ({"type": "steps", "values": [], "hold": 1}, "reference.x.values", "1 to 32"),
    ({"type": "steps", "values": [0, 1], "hold": 0}, "reference.x.hold", "0, 1e+06"),
    ({"type": "steps", "values": [0, "a"], "hold": 1}, "reference.x.values[1]", "number"),
])  # fmt: skip
def test_periodic_references_refuse_bad_fields_with_their_path(signal, path, word):
    with pytest.raises(nc.PresetError) as exc:
        reference_from_dict({"x": signal})
    assert exc.value.path == path and word in str(exc.value)
