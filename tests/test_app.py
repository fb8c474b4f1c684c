"""The dashboard's logic without a browser: coalescing, ranges, scene, plots, and the GUI built
on a real server and Engine for every shipped preset (viser on a loopback port, no client).
"""

from __future__ import annotations

import contextlib
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from servers import serving

import nrotor_core as nc
from app import plots, ranges, scene
from app.state import Submitter
from nrotor_core.validation import LIMITS, Limit

PRESETS = Path(__file__).resolve().parent.parent / "presets"
PRESET_FILES = sorted(PRESETS.glob("*.yaml"))


def wait_until(predicate, timeout=30.0):  # generous: CI shares two cores
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


# ------------------------------------------------------------------ coalescing
class SlowEngine:
    """Takes ``delay`` s per submit, as validation, packing and an LQR design do."""

    def __init__(self, delay=0.05, fail_on=None):
        self.delay, self.fail_on = delay, fail_on
        self.submitted, self.calls = [], []
        self.preset = None

    def submit(self, patch):
        time.sleep(self.delay)
        if self.fail_on is not None and self.fail_on(patch):
            raise nc.PresetError("refused", "controller")
        self.submitted.append(patch)


def test_burst_becomes_few_changes_with_the_latest_value():
    eng = SlowEngine()
    sub = Submitter(eng, on_error=lambda e, w: None)
    try:
        for i in range(50):
            sub.patch({"controller": {"pid": {"position": {"x": {"kp": float(i)}}}}})
            time.sleep(0.002)
        assert sub.flush()
    finally:
        sub.stop()
    assert len(eng.submitted) < 10
    assert eng.submitted[-1] == {"controller": {"pid": {"position": {"x": {"kp": 49.0}}}}}
    assert sub.events_in == 50 and sub.changes_out == len(eng.submitted)


def test_merged_patches_keep_every_field_and_calls_keep_their_order():
    eng = SlowEngine(delay=0.05)
    sub = Submitter(eng, on_error=lambda e, w: None)
    try:
        sub.patch({"a": 0})  # the worker is busy with this one while the rest arrives
        time.sleep(0.01)
        sub.patch({"controller": {"pid": {"x": 1}}})
        sub.patch({"controller": {"pid": {"y": 2}}})
        sub.call("k", lambda: eng.calls.append(("call", len(eng.submitted))))
        sub.patch({"controller": {"pid": {"y": 3}}})
        assert sub.flush()
    finally:
        sub.stop()
    assert eng.submitted == [{"a": 0}, {"controller": {"pid": {"x": 1, "y": 2}}}, {"controller": {"pid": {"y": 3}}}]
    assert eng.calls == [("call", 2)]  # after the patches made before it, before the one after


def test_refused_change_is_reported_and_the_worker_goes_on():
    errors = []
    eng = SlowEngine(delay=0.0, fail_on=lambda p: p.get("bad"))
    sub = Submitter(eng, on_error=lambda e, w: errors.append((str(e), w)))
    try:
        sub.patch({"bad": True})
        assert sub.flush()
        sub.patch({"good": True})
        assert sub.flush()
    finally:
        sub.stop()
    assert errors == [("controller: refused", "change refused")]
    assert eng.submitted == [{"good": True}]


def test_replace_is_sent_as_a_whole_preset_and_replaces_the_subtree():
    cf = nc.load_preset(PRESETS / "crazyflie2.yaml")

    class Eng(SlowEngine):
        def submit_preset(self, preset):
            self.submitted.append(preset)

    eng = Eng(delay=0.0)
    eng.preset = cf
    sub = Submitter(eng, on_error=lambda e, w: None)
    try:
        sine = {"type": "sine", "offset": 0.0, "amplitude": 0.5, "period": 3.0}
        sub.replace(("reference", "x"), {"type": "step", "initial": 0.0, "final": 1.0, "time": 9.0})
        sub.replace(("reference", "x"), sine)  # the same path: only the latest is sent
        assert sub.flush()
    finally:
        sub.stop()
    assert len(eng.submitted) <= 2
    assert eng.submitted[-1].reference.x.to_dict() == sine  # no field of the step left over


# ------------------------------------------------------------------ ranges
@pytest.mark.parametrize("key", sorted(LIMITS))
@pytest.mark.parametrize("nominal", [0.0, 1e-5, 0.032, 6.0, 400.0])
def test_slider_span_stays_inside_the_validation_limit(key, nominal):
    limit = LIMITS[key]
    lo, hi, step = ranges.span(limit, nominal)
    assert limit.contains(lo) and limit.contains(hi) and lo < hi and step > 0
    if limit.contains(nominal):
        assert lo <= nominal or nominal < lo + step


def test_open_lower_end_is_never_offered():
    lo, _, step = ranges.span(Limit(0.0, 10.0, "kg", low_open=True), 1.0)
    assert lo == step > 0


def test_labels_show_their_unit():
    assert ranges.label("mass", "kg") == "mass (kg)"
    assert ranges.label("efficiency", "") == "efficiency (-)"


# ------------------------------------------------------------------ scene and plots
def test_scene_scales_with_the_vehicle():
    cf = nc.load_preset(PRESETS / "crazyflie2.yaml").vehicle
    octo = nc.load_preset(PRESETS / "octo_x.yaml").vehicle
    L_cf, L_octo = scene.vehicle_scale(cf), scene.vehicle_scale(octo)
    assert L_cf == pytest.approx(0.046, rel=0.01) and L_octo == pytest.approx(0.5, rel=0.01)
    assert 0 < scene.disc_radius(cf) < L_cf and 0 < scene.disc_radius(octo) < L_octo


def test_rotor_colours_spin_damage_failure():
    v = nc.load_preset(PRESETS / "crazyflie2.yaml").vehicle
    c = scene.rotor_colours(v)
    assert tuple(c[0]) == tuple(scene.SPIN_COLOURS[-1]) and tuple(c[1]) == tuple(scene.SPIN_COLOURS[1])
    damaged = scene.rotor_colours(v.with_rotor(1, efficiency=0.6))
    assert not np.array_equal(damaged[1], c[1]) and np.array_equal(damaged[0], c[0])
    assert tuple(scene.rotor_colours(v.with_rotor(2, efficiency=0.0))[2]) == tuple(scene.FAILED)
    assert scene.rotor_label(2, v.with_rotor(2, efficiency=0.0).rotors[2]) == "3 FAILED"


def test_body_rates_from_euler_rates_match_eq_2_10():
    rng = np.random.default_rng(1)
    att = rng.uniform(-1.0, 1.0, (20, 3))
    rates = rng.normal(size=(20, 3))
    got = nc.body_rates_from_euler_rates(att, rates)
    want = np.array([nc.euler_rate_matrix(a) @ r for a, r in zip(att, rates)])
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_decimation_keeps_the_last_sample():
    idx = plots.decimate(6000)
    assert len(idx) <= plots.MAX_POINTS and idx[0] == 0 and idx[-1] == 5999


# ------------------------------------------------------------------ the GUI on a real server
@contextlib.contextmanager
def running_dashboard(preset_file):
    with tempfile.TemporaryDirectory(prefix="nrotor-presets-") as user_dir, \
            serving(nc.load_preset(preset_file), user_dir) as dash:
        yield dash


def _inputs(dash):
    return list(dash.server.gui._gui_input_handle_from_uuid.values())


@pytest.mark.parametrize("preset_file", PRESET_FILES, ids=[p.stem for p in PRESET_FILES])
def test_gui_builds_with_ranges_from_the_limits_and_units(preset_file):
    with running_dashboard(preset_file) as dash:
        assert wait_until(lambda: dash.engine.snapshot().t > 0.1)
        handles = _inputs(dash)
        assert len(handles) > 80
        for h in handles:
            opts = getattr(h, "_nrotor_span", None)
            if opts is not None:
                limit = opts["limit"]
                assert limit.contains(h.min) and limit.contains(h.max), (h.label, h.min, h.max, limit)
                assert h.min <= h.value <= h.max, (h.label, h.value)
            label = getattr(h, "label", None)
            if label and type(h).__name__ in ("GuiSliderHandle", "GuiNumberHandle", "GuiCheckboxHandle",
                                              "GuiDropdownHandle", "GuiTextHandle"):  # fmt: skip
                assert label.endswith(")"), f"control without a unit: {label!r}"
        assert len(dash.rotors.eff) == dash.engine.preset.vehicle.n_rotors
        assert dash.scene.L == pytest.approx(scene.vehicle_scale(dash.engine.preset.vehicle))


def test_panel_actions_reach_the_engine():
    with running_dashboard(PRESETS / "crazyflie2.yaml") as dash:
        eng, sub = dash.engine, dash.submitter
        # PID -> LQR keeps the tuned gains (a merged {"type": "lqr"} would reset them)
        sub.patch({"controller": {"pid": {"position": {"x": {"kp": 3.0}}}}})
        dash.controller._set_type("lqr")
        assert sub.flush() and wait_until(lambda: eng.preset.controller.type == "lqr")
        assert eng.preset.controller.pid.position["x"].kp == 3.0
        dash.controller._set_type("pid")
        assert sub.flush() and wait_until(lambda: eng.preset.controller.type == "pid")
        # true mass changes, the controller's belief stays (pinned), then 'match' drops the pin
        dash.vehicle._send("mass", 0.036)
        assert sub.flush() and wait_until(lambda: eng.preset.vehicle.mass == 0.036)
        assert eng.preset.vehicle_for_controller.mass == 0.032
        dash.controller._match()
        assert sub.flush() and wait_until(lambda: eng.preset.controller.model == {})
        assert eng.preset.vehicle_for_controller.mass == 0.036
        # another layout with the same rotor count flies on; another count reloads
        dash.vehicle._use_layout(next(k for k in dash.vehicle.layouts if k.startswith("quad_1500g")))
        assert sub.flush() and wait_until(lambda: eng.preset.vehicle.rotors[0].thrust_max == 7.0)
        dash.vehicle._use_layout(next(k for k in dash.vehicle.layouts if k.startswith("hexa_x")))
        assert sub.flush() and wait_until(lambda: eng.preset.vehicle.n_rotors == 6)
        assert wait_until(lambda: len(dash.scene.colours) == 6 and len(dash.rotors.eff) == 6)
        # a quick step: the reference steps from now
        dash.reference.ch["z"]["step_to"].value = 1.5
        dash.reference._step(2, "z")
        assert sub.flush() and wait_until(lambda: eng.preset.reference.z.type == "step")
        assert eng.preset.reference.z.params["final"] == 1.5
        assert wait_until(lambda: eng.snapshot().reference[2] == 1.5)
        # analysis text and trim text appear (or say why not)
        assert wait_until(lambda: "stable" in dash.analysis.analysis_md.content.lower()
                          or "unavailable" in dash.analysis.analysis_md.content, timeout=30)  # fmt: skip
        assert wait_until(lambda: "Trim" in dash.rotors.trim_md.content, timeout=30)


# ------------------------------------------------------------------ estimation (issue 7)
def user_edit(handle, value):
    """``value`` as a browser edit: set it (a Python assignment, ignored by ``on_user_change``),
    then run the handle's callbacks with an event that carries a client, as viser does."""
    import asyncio

    from viser import GuiEvent

    handle.value = value
    event = GuiEvent(client=object(), client_id=1, target=handle)
    for cb in list(handle._impl.update_cb):
        result = cb(event)
        if asyncio.iscoroutine(result):
            asyncio.run(result)


def test_ghost_quaternion_has_the_rotation_matrix_of_eq_2_3():
    from nrotor_core.rotation import quaternion_to_rotation

    rng = np.random.default_rng(7)
    for _ in range(20):
        est = rng.normal(size=12)
        est[7] = rng.uniform(-1.4, 1.4)  # pitch away from gimbal lock
        pos, q = scene.estimate_pose(est)
        np.testing.assert_array_equal(pos, est[:3])
        assert np.linalg.norm(q) == pytest.approx(1.0)
        np.testing.assert_allclose(quaternion_to_rotation(q), nc.rotation_matrix(est[6:9]), atol=1e-12)


@pytest.mark.parametrize("gyro_rate", [1.0, 7.0, 50.0, 1000.0, 10000.0])
@pytest.mark.parametrize("crossover", [0.01, 1.0, 20.0, 100.0])
def test_coupled_estimation_ranges_are_accepted_by_the_validator(gyro_rate, crossover):
    from app.panels.estimation import crossover_limit, min_gyro_rate
    from nrotor_core.estimation import estimation_from_dict

    lim = crossover_limit(gyro_rate)
    lo, hi, _ = ranges.span(lim, crossover, factor=10.0)
    for f_c in (lo, hi):  # both ends of the crossover slider at this gyro rate
        estimation_from_dict({"sensors": {"gyro": {"rate_hz": gyro_rate}}, "attitude": {"crossover_hz": f_c}})
    rate = min_gyro_rate(crossover)  # the lowest gyro rate the box offers at this crossover
    estimation_from_dict({"sensors": {"gyro": {"rate_hz": rate}}, "attitude": {"crossover_hz": crossover}})
    with pytest.raises(nc.PresetError):
        estimation_from_dict({"sensors": {"gyro": {"rate_hz": rate - 1.0}}, "attitude": {"crossover_hz": crossover}})


def test_estimation_panel_reaches_the_engine_and_syncs_to_a_preset():
    with running_dashboard(PRESETS / "crazyflie2.yaml") as dash:
        eng, sub, est = dash.engine, dash.submitter, dash.estimation
        assert eng.preset.estimation.ideal
        assert wait_until(lambda: eng.snapshot().t > 0.1)
        assert not dash.scene.ghost_visible and not dash.plots.estimating
        assert wait_until(lambda: "ideal" in est.rms_md.content)
        assert "ideal" in dash.plots.errors["position"].title
        assert est.crossover.disabled and est.q.disabled  # tuning of an ideal estimator greyed out
        # the estimator choice: a patch of `estimation`; the ghost and the estimate plots follow
        user_edit(est.pos_est, "kalman")
        assert sub.flush() and wait_until(lambda: eng.preset.estimation.position.estimator == "kalman")
        assert wait_until(lambda: dash.scene.ghost_visible and dash.plots.estimating)
        assert not est.q.disabled and est.crossover.disabled
        assert wait_until(lambda: len(dash.plots.position.data) == 10 and len(dash.plots.attitude.data) == 8)
        assert "estimate dotted" in dash.plots.position.title
        assert "ideal" not in dash.plots.errors["position"].title
        assert wait_until(lambda: np.isfinite(dash.plots.errors["position"].data[1]).all()
                          and len(dash.plots.errors["position"].data[0]) > 2)  # fmt: skip
        assert wait_until(lambda: "RMS estimation error over the last" in est.rms_md.content)
        # sensor fields, each a patch of its sensor
        user_edit(est.latency, 3)
        user_edit(est.sliders[("gyro", "bias", 1)], 0.004)
        user_edit(est.dropout, 0.2)
        assert sub.flush() and wait_until(lambda: eng.preset.estimation.mocap.latency == 3)
        assert eng.preset.estimation.gyro.bias[1] == pytest.approx(0.004)
        assert eng.preset.estimation.gyro.bias[0] == pytest.approx(0.002)  # the other axes kept
        assert eng.preset.estimation.mocap.dropout == pytest.approx(0.2)
        # coupled ranges: a slow gyro lowers the crossover's end, a fast crossover raises the gyro's minimum
        user_edit(est.gyro_rate, 20.0)
        assert est.crossover.max < 20.0 / (2 * np.pi)
        user_edit(est.crossover, 2.5)
        assert est.gyro_rate.min == 16.0
        assert sub.flush() and wait_until(lambda: eng.preset.estimation.attitude.crossover_hz == 2.5)
        assert eng.preset.estimation.gyro.rate_hz == 20.0 and dash.error_md.visible is False
        # back to ideal: the ghost hides, the charts lose their estimate series
        user_edit(est.pos_est, "ideal")
        assert sub.flush() and wait_until(lambda: not dash.scene.ghost_visible and not dash.plots.estimating)
        assert wait_until(lambda: len(dash.plots.position.data) == 7)
        # a preset load shows the preset's values
        loaded = nc.load_preset(PRESETS / "crazyflie2_estimation.yaml")
        eng.load_preset(loaded)
        dash.ctx.sync_all(eng.preset)
        e = loaded.estimation
        assert (est.att_est.value, est.att_src.value, est.pos_est.value) == ("complementary", "mocap", "kalman")
        assert est.crossover.value == pytest.approx(e.attitude.crossover_hz)
        assert est.latency.value == e.mocap.latency and est.dropout.value == pytest.approx(e.mocap.dropout)
        assert est.gyro_rate.value == e.gyro.rate_hz and est.gyro_rate.min == 7.0
        assert est.sliders[("gyro", "noise", None)].value == pytest.approx(e.gyro.noise)
        assert est.r.value == pytest.approx(e.position.measurement_noise)
        assert "complementary" in est.summary_md.content and "10 ms" in est.summary_md.content
        assert wait_until(lambda: dash.scene.ghost_visible and dash.plots.estimating)
