"""The Tuning tab's logic without a browser (issue 13): responses cut from a flight and given to
the configuration that flew them, the overlay and its pins, the chart's requirement lines, the
metrics table, the ghost prediction and the suggestion (applied only when confirmed), and the
Reference tab's repeating test; the panel on a real server and Engine with no client."""

from __future__ import annotations

import math
import os
import tempfile
import threading
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from app import tuning
from app.tuning_jobs import LatestWorker
from nrotor_core.changes import apply_change
from nrotor_core.config.reference import Reference, excitation
from nrotor_core.config.requirements import StepRequirement
from nrotor_core.prediction import predict_step
from servers import raw_tab, serving, wait_until

PRESETS = Path(__file__).resolve().parent.parent / "presets"
TAU = 0.2  # time constant of the synthetic first-order responses [s]


@pytest.fixture(scope="module")
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


def first_order_flight(hold=1.0, steps=6, dt=0.005, amplitude=0.5):
    """A history whose x reference is a square wave of +-amplitude held ``hold`` s and whose x
    follows it as a first-order lag of :data:`TAU` (z at 1 m, yaw 0)."""
    t = np.arange(0.0, steps * hold + 1e-9, dt)
    level = np.where((np.floor(t / hold) % 2) == 0, amplitude, -amplitude)
    x = np.zeros_like(t)
    for k in range(1, t.size):  # exact discretisation of dx/dt = (r - x) / TAU, r held from sample k - 1
        x[k] = level[k - 1] + (x[k - 1] - level[k - 1]) * math.exp(-dt / TAU)
    state = np.zeros((t.size, 12))
    state[:, 0], state[:, 2] = x, 1.0
    ref = np.zeros((t.size, 4))
    ref[:, 0], ref[:, 2] = level, 1.0
    return {"t": t, "state": state, "reference": ref}


def config(kp):
    return {"controller": {"pid": {"position": {"x": {"kp": kp, "kd": 5.0}}}}, "reference": {"x": kp}}


# ------------------------------------------------------------------ finding responses
def test_each_step_is_cut_normalised_and_given_to_the_configuration_that_flew_all_of_it():
    hist = first_order_flight(hold=2.0, steps=6)
    tracker = tuning.ResponseTracker(longest=4.0)
    change_at = 5.1  # version 2 flies from between two observations, during the step at t = 4
    for t_obs in np.arange(0.0, 12.0 + 1e-9, 0.25):
        version = 1 if t_obs < change_at else 2
        tracker.observe(float(t_obs), version, lambda v=version: config(10.0 if v == 1 else 12.0))
    found = tracker.collect(hist, {"x": 2.0})
    x = [(r.t0, version) for channel, r, _key, _data, version in found if channel == "x"]
    # steps at 2, 4, 6, 8, 10 s (the one at 0 has no 'before'); the one at 4 s saw both versions
    assert [round(t0, 6) for t0, _v in x] == [2.0, 6.0, 8.0, 10.0]
    assert [v for _t0, v in x] == [1, 2, 2, 2]
    r = next(r for channel, r, *_rest in found if channel == "x" and round(r.t0, 6) == 6.0)
    # a first-order lag normalised: 1 - exp(-t / tau) (the step comes from a level settled for 10 tau)
    expected = 1.0 - np.exp(-r.t / TAU)
    np.testing.assert_allclose(r.y, expected, atol=1e-4)
    assert r.metrics["rise_time"] == pytest.approx(TAU * math.log(9.0), abs=0.01)  # 10 % -> 90 %
    assert r.metrics["overshoot_percent"] == 0.0
    assert tracker.collect(hist, {"x": 2.0}) == []  # each response once


def test_a_response_cut_short_by_the_next_step_is_dropped():
    hist = first_order_flight(hold=0.5, steps=6)
    tracker = tuning.ResponseTracker(longest=4.0)
    for t_obs in np.arange(0.0, 3.0 + 1e-9, 0.25):
        tracker.observe(float(t_obs), 1, lambda: config(10.0))
    assert tracker.collect(hist, {"x": 1.0}) == []  # each held 0.5 s, the window asks for 1 s


def test_the_window_is_the_hold_of_the_repeating_test(cf):
    square = excitation(cf.reference, "x", 0.5, 1.5)
    assert tuning.step_window(square, "x") == pytest.approx(1.5)
    steps = excitation(cf.reference, "all", None, 2.0)
    assert tuning.step_window(steps, "yaw") == pytest.approx(2.0)
    assert tuning.step_window(excitation(cf.reference, "x", 0.5, 10.0), "x") == pytest.approx(4.0)  # at most 4 s
    assert tuning.step_window(Reference(), "z") == pytest.approx(4.0)


# ------------------------------------------------------------------ the overlay
def _make(t, y):
    from nrotor_core.metrics import normalised_metrics
    from nrotor_core.responses import StepResponse

    return StepResponse("x", 1.0, 0.0, 0.5, t, y, True, normalised_metrics(t, y))


def test_the_overlay_keeps_the_last_five_configurations_labelled_by_what_changed_and_pins_stay():
    ov = tuning.Overlay("x")
    data = [config(10.0 + i) for i in range(8)]
    ov.add(_make(*_curve(1.0)), tuning.config_key(data[0]), data[0])
    ov.add(_make(*_curve(1.1)), tuning.config_key(data[0]), data[0])  # the same configuration again
    assert len(ov.traces) == 1 and ov.latest.response.y[10] == pytest.approx(_curve(1.1)[1][10])
    ov.pin("A")
    for d in data[1:7]:  # six more configurations
        ov.add(_make(*_curve(1.0)), tuning.config_key(d), d)
    assert len(ov.traces) == tuning.KEEP
    assert "kp 16" in ov.latest.label and "kp 15" not in ov.latest.label  # what changed against the one before
    assert "reference" not in ov.latest.label  # not what flies a step
    assert ov.pins["A"].label == "as flown first"  # pinned before, still there
    ov.clear(keep_pins=True)  # another preset: its first trace is compared with the pin
    assert ov.traces == [] and ov.pins["A"].label == "as flown first"
    ov.unpin("A")
    assert ov.pins["A"] is None
    with pytest.raises(ValueError, match="pin slot"):
        ov.pin("C")


def _curve(scale):
    t = np.linspace(0.0, 2.0, 101)
    return t, 1.0 - np.exp(-t / (TAU * scale))


def test_difference_and_the_channel_a_change_tunes():
    old = {"controller": {"pid": {"position": {"x": {"kp": 10.0, "kd": 5.0}}}, "type": "pid"}}
    new = {"controller": {"pid": {"position": {"x": {"kp": 12.0, "kd": 5.0}}}, "type": "pid"}}
    assert tuning.difference(old, new) == {"controller": {"pid": {"position": {"x": {"kp": 12.0}}}}}
    assert tuning.difference(old, old) is None
    assert tuning.channel_of_change({"controller": {"pid": {"position": {"z": {"kd": 1.0}}}}}) == "z"
    assert tuning.channel_of_change({"controller": {"pid": {"attitude": {"yaw": {"kp": 1.0}}}}}) == "yaw"
    assert tuning.channel_of_change({"controller": {"lqr": {"y": {"R": 1.0}}}}) == "y"
    assert tuning.channel_of_change({"controller": {"pid": {"rate": {"roll": {"kp": 1.0}}}}}) is None
    assert tuning.channel_of_change({"vehicle": {"mass": 0.03}}) is None


# ------------------------------------------------------------------ chart and table
def test_the_chart_draws_the_requirement_and_each_trace_on_one_grid():
    req = StepRequirement(overshoot=8.0, settling=1.5)
    r = _make(*_curve(1.0))  # 2 s long
    arrays = tuning.chart_data({"latest": r}, req, 3.0)
    t = arrays[0]
    assert len(arrays) == 1 + len(tuning.SLOTS)
    latest = arrays[tuning.SLOT_INDEX["latest"]]
    # linear interpolation of samples 20 ms apart: off by at most h^2/8 max|y''| = 0.02^2 / 8 / TAU^2 = 1.25e-3
    np.testing.assert_allclose(latest[t <= 2.0], 1.0 - np.exp(-t[t <= 2.0] / TAU), atol=1.3e-3)
    assert np.all(np.isnan(latest[t > 2.0 + 1e-9]))  # nothing drawn past its end
    assert np.all(np.isnan(arrays[tuning.SLOT_INDEX["pin A"]]))
    np.testing.assert_allclose(arrays[tuning.SLOT_INDEX["overshoot limit"]], 1.08, rtol=1e-6)
    upper, lower = arrays[tuning.SLOT_INDEX["settled +2 %"]], arrays[tuning.SLOT_INDEX["settled -2 %"]]
    assert np.all(np.isnan(upper[t < 1.5])) and np.allclose(upper[t >= 1.5], 1.02)
    assert np.allclose(lower[t >= 1.5], 0.98)


def test_the_table_has_one_row_per_trace_its_verdict_and_the_change_against_the_row_before():
    fast, slow = _make(*_curve(1.0)), _make(*_curve(3.0))  # 2 % settling tau ln 50: 0.78 s, and 2.35 s > 2 s long
    req = StepRequirement(overshoot=10.0, settling=1.0)
    rows = tuning.table_rows([("previous 1", "as flown first", fast, None), ("latest", "kp 5", slow, fast)], req)
    assert [r[-1] for r in rows] == ["pass", "fail"]  # settled in 0.78 s; never within its 2 s
    rise_fast, rise_slow = TAU * math.log(9.0), 3 * TAU * math.log(9.0)
    assert rows[1][2].startswith(nc.describe.number_text(slow.metrics["rise_time"], 3))
    assert f"(+{nc.describe.number_text(slow.metrics['rise_time'] - fast.metrics['rise_time'], 2)})" in rows[1][2]
    assert slow.metrics["rise_time"] - fast.metrics["rise_time"] == pytest.approx(rise_slow - rise_fast, abs=0.03)
    md = tuning.table_markdown([("latest", "kp 5", slow, fast)], req)
    assert md.count("\n") == 2 and "fail" in md


# ------------------------------------------------------------------ background worker
def test_the_worker_runs_only_the_latest_waiting_job():
    worker = LatestWorker("test-latest")
    gate, started, ran = threading.Event(), threading.Event(), []
    worker.submit(lambda: (started.set(), gate.wait(10)))
    assert started.wait(10)
    for i in range(5):  # while the first runs: only the last of these may run
        worker.submit(lambda i=i: ran.append(i))
    gate.set()
    assert worker.wait_idle(10)
    assert ran == [4] and worker.dropped == 4
    worker.stop()


# ------------------------------------------------------------------ the panels on a real server
@pytest.fixture(scope="module")
def dash(cf):
    with serving(cf, Path(tempfile.mkdtemp())) as d:
        yield d


def test_excite_sets_the_repeating_test_with_the_boxes_amplitudes(dash):
    ref = dash.reference
    ref.excite_amplitude.value, ref.excite_yaw.value, ref.excite_hold.value = 0.3, 30.0, 2.0
    base = dash.engine.preset.reference
    built = ref.excitation_reference("all")
    assert built.x == excitation(base, "all", 0.3, 2.0).x
    assert built.yaw == excitation(base, "all", math.radians(30.0), 2.0).yaw
    ref.excite("z")
    assert dash.submitter.flush()
    assert wait_until(lambda: dash.engine.preset.reference.z.type == "square")
    z = dash.engine.preset.reference.z.params
    assert z["amplitude"] == pytest.approx(0.3) and z["period"] == pytest.approx(4.0)  # a step every 2 s
    assert wait_until(lambda: dash.reference.ch["z"]["type"].value == "square")
    ref.excite_amplitude.value, ref.excite_yaw.value, ref.excite_hold.value = 0.5, 45.0, 4.0


def test_a_previewed_gain_is_flown_ahead_and_drawn_without_being_applied(dash):
    panel = dash.tuning
    kp = dash.engine.preset.controller.pid.position["x"].kp
    change = {"controller": {"pid": {"position": {"x": {"kp": kp + 7.0}}}}}
    panel._preview(change, None)
    assert panel.predictor.wait_idle(20)
    ghost = panel.ghosts["x"]
    preset = dash.engine.preset
    expected = predict_step(apply_change(preset, change), "x", hold=panel._window("x"), amplitude=ghost.response.size)
    np.testing.assert_allclose(ghost.response.y, expected.y)
    assert dash.engine.preset.controller.pid.position["x"].kp == kp  # a preview applies nothing
    assert panel.selected == "x"
    drawn = panel.chart.data[tuning.SLOT_INDEX["predicted"]]
    assert np.isfinite(drawn).sum() > 10
    assert any("predicted" in str(s.get("label")) for s in panel.chart.series)
    panel._preview({"controller": {"pid": {"position": {"x": {"kp": -1.0}}}}}, None)  # refused by validation
    assert panel.predictor.wait_idle(20)
    assert panel.ghosts["x"].error and "kp" in panel.ghosts["x"].error
    # (the verdict line follows the chart by TEXT_AFTER_S, so that the page draws the chart first)
    assert wait_until(lambda: "not flown" in panel.status_md.content.replace("&#58;", ":"))


def test_a_suggestion_is_shown_and_applied_only_when_confirmed(dash, monkeypatch):
    from app.panels import tuning as panel_module

    monkeypatch.setattr(panel_module, "SUGGEST_BUDGET_S", 1.0)
    panel = dash.tuning
    before = dash.engine.preset.controller.pid.position["z"]
    panel.channel.value = tuning.CHANNEL_LABELS["z"]
    panel._start_suggestion()
    drawn = lambda: np.isfinite(panel.chart.data[tuning.SLOT_INDEX["suggested"]]).sum() > 10  # noqa: E731
    assert wait_until(lambda: panel.suggestion is not None and drawn() and not panel.apply_button.disabled, 60)
    s = panel.suggestion
    assert s.channel == "z"
    assert dash.engine.preset.controller.pid.position["z"] == before  # shown, not applied
    # searched in a child process at the lowest priority: the live engine keeps the cores it asks for
    assert panel._child.alive and panel._child.pid != os.getpid()
    assert os.getpriority(os.PRIO_PROCESS, panel._child.pid) == 19
    panel._apply_suggestion()
    assert dash.submitter.flush()
    gains = s.change["controller"]["pid"]["position"]["z"]
    assert wait_until(lambda: dash.engine.preset.controller.pid.position["z"].kp == pytest.approx(gains["kp"]))
    assert panel.suggestion is None and panel.apply_button.disabled


def test_requirements_edited_in_the_tab_go_to_the_preset_and_impossible_ones_are_said_so(dash, monkeypatch):
    from app.panels import tuning as panel_module

    monkeypatch.setattr(panel_module, "SUGGEST_BUDGET_S", 1.0)
    panel = dash.tuning
    _overshoot, settling = panel.requirements["z"]
    with raw_tab(dash) as browser_tab:  # an edit as a browser sends it
        browser_tab.edit(settling, 0.3)
        assert wait_until(lambda: dash.submitter.events_in > 0 and dash.submitter.flush())
    assert wait_until(lambda: dash.engine.preset.requirements["z"].settling == pytest.approx(0.3))
    assert "requirements" in nc.dump_preset(dash.engine.preset)  # saved with the preset
    assert wait_until(lambda: "0.3 s" in panel.status_md.content.replace("&#46;", ".") or panel.selected != "z")
    panel.channel.value = tuning.CHANNEL_LABELS["z"]
    panel._start_suggestion()
    assert wait_until(lambda: panel.suggestion is not None and not panel.suggester.busy, 60)
    assert not panel.suggestion.meets
    text = panel.suggest_md.content.replace("&#46;", ".").replace("&#58;", ":")
    assert "cannot be met" in text and not panel.apply_button.disabled  # it may still be flown, if asked
