"""The dashboard's logic without a browser: coalescing, ranges, scene, plots, and the GUI built
on a real server and Engine for every shipped preset (viser on a loopback port, no client).
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import itertools
import re
import socket
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import nrotor_core as nc
from app import camera, chart_content, ranges, scene, uplot_data
from app.state import Submitter
from nrotor_core.validation import LIMITS, Limit
from servers import raw_tab, serving, user_edit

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


def test_tilt_quaternion_turns_the_body_z_axis_onto_the_thrust_direction():
    from nrotor_core.rotation import quaternion_to_rotation

    rng = np.random.default_rng(3)
    dirs = [*rng.normal(size=(20, 3)), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0), (0.0, 1e-14, -1.0)]
    for d in dirs:
        d = np.asarray(d) / np.linalg.norm(d)
        q = scene.tilt_quaternion(d)
        assert np.linalg.norm(q) == pytest.approx(1.0)
        np.testing.assert_allclose(quaternion_to_rotation(q) @ [0.0, 0.0, 1.0], d, atol=1e-12)


def test_the_3d_vehicle_draws_each_rotor_along_its_thrust_direction():
    """A tilted rotor's disc and thrust arrow follow its direction; a tilt alone is a new layout."""
    from types import SimpleNamespace

    from app.server import make_server, stop_server
    from nrotor_core.config.vehicle import vehicle_from_dict
    from nrotor_core.rotation import quaternion_to_rotation

    tilted = nc.load_preset(PRESETS / "hexa_tilted.yaml").vehicle
    d = tilted.to_dict()
    for r in d["rotors"]:
        r.pop("direction")
    upright = vehicle_from_dict(d)
    assert np.abs(tilted.directions[:, :2]).max() > 0.1  # the preset does tilt
    assert scene.layout_signature(tilted) != scene.layout_signature(upright)
    server = make_server("127.0.0.1", 0)
    try:
        vs = scene.VehicleScene(server)
        vs.build(tilted)
        for q, direction in zip(vs.rotors.batched_wxyzs, tilted.directions, strict=True):
            np.testing.assert_allclose(quaternion_to_rotation(q) @ [0.0, 0.0, 1.0], direction, atol=1e-6)
        n = tilted.n_rotors
        half = 0.5 * tilted.thrust_max
        snap = SimpleNamespace(state=np.zeros(12), thrusts=half, saturated=np.zeros(n, bool),
                               reference=np.zeros(4), quaternion=np.array([1.0, 0, 0, 0]), estimate=None)  # fmt: skip
        vs.update_pose(snap)
        arrows = np.asarray(vs.thrust.points, dtype=float)
        shafts = arrows[:, 1] - arrows[:, 0]
        np.testing.assert_allclose(shafts, 0.5 * vs._arrow_len * tilted.directions, atol=1e-6)
    finally:
        stop_server(server)


def test_the_attitude_chart_shows_the_roll_and_pitch_references_the_attitude_loop_was_given():
    """Issue 12: under PID the position loops ask for a tilt (sec. 4.3); the chart draws it beside
    the flown roll and pitch, from the rows the kernel recorded. LQR has no attitude reference."""
    data = nc.load_preset(PRESETS / "crazyflie2.yaml").to_dict()
    data["reference"] = {"x": {"type": "step", "initial": 0.0, "final": 0.5, "time": 0.5},
                         "y": {"type": "step", "initial": 0.0, "final": -0.3, "time": 1.0}}  # fmt: skip
    pid = nc.preset_from_dict(data)
    assert pid.controller.type == "pid"
    r = nc.simulate(pid, duration=4.0)
    hist = {"t": r.t, "states": r.states, "references": r.references, "attitude_references": r.attitude_references}
    view = chart_content.history_view(hist)
    series, _title = chart_content.attitude_spec(False)
    att = chart_content.chart_data(view, 10.0, pid.vehicle, False)["attitude"]
    labels = [s["label"] for s in series]
    assert len(att) == len(series)
    idx = uplot_data.window_rows(r.t, 10.0)
    lag = round(0.1 / float(r.t[1] - r.t[0]))  # the attitude loop follows within a tenth of a second
    for axis, col in (("roll", 0), ("pitch", 1)):
        np.testing.assert_allclose(
            att[labels.index(f"{axis} ref")], r.attitude_references[idx, col] * chart_content.DEG
        )
        np.testing.assert_allclose(att[labels.index(f"{axis} (deg)")], r.states[idx, 6 + col] * chart_content.DEG)
        ref = r.attitude_references[:, col]
        k = int(np.argmax(np.abs(ref)))
        assert np.degrees(abs(ref[k])) > 1.0  # the x and y steps ask for a tilt of a degree or more
        assert np.sign(r.states[k + lag, 6 + col]) == np.sign(ref[k])  # the inner loop follows it
    # eq. 2.15a with R(B) of eq. 2.3: a pitch tips the thrust towards +x by sin(pitch), a roll towards -y
    # by sin(roll); the asked-for tilts accelerate the vehicle that way
    acc = np.gradient(r.states[:, 3:5], r.t, axis=0)
    for col, sign, a in ((1, 1.0, 0), (0, -1.0, 1)):
        k = int(np.argmax(np.abs(r.attitude_references[:, col])))
        assert np.sign(acc[k + lag, a]) == sign * np.sign(r.attitude_references[k, col])
    data["controller"]["type"] = "lqr"
    lqr = nc.simulate(nc.preset_from_dict(data), duration=1.0)
    view = chart_content.history_view({"t": lqr.t, "states": lqr.states, "references": lqr.references,
                                       "attitude_references": lqr.attitude_references})  # fmt: skip
    att = chart_content.chart_data(view, 10.0, pid.vehicle, False)["attitude"]
    assert np.isnan(att[labels.index("roll ref")]).all() and np.isnan(att[labels.index("pitch ref")]).all()
    assert np.isfinite(att[labels.index("yaw ref")]).all()


def test_a_drag_moves_the_rotor_to_where_the_pointer_ray_meets_the_rotor_plane():
    """The designer's drag (app/panels/designer.py): viser's pointer lies on a plane facing the camera;
    the rotor moves where the ray through it meets the plane of the rotors, in body coordinates."""
    from app.panels.designer import drag_to_body

    rng = np.random.default_rng(5)
    for _ in range(20):
        R = nc.rotation_matrix(rng.uniform(-0.6, 0.6, 3))
        grab, camera = rng.normal(size=3), rng.normal(size=3) * 3 + [0.0, 0.0, 4.0]
        move = np.array([*rng.normal(scale=0.05, size=2), 0.0])
        target = grab + R @ move  # in the rotor plane through the grab point
        if abs((target - camera) @ R[:, 2]) < 0.1 * np.linalg.norm(target - camera):
            continue  # a ray grazing the plane: any point of it is as good
        for s in (0.3, 0.8, 1.7):  # viser's point anywhere on that ray
            np.testing.assert_allclose(drag_to_body(grab, camera + s * (target - camera), camera, R), move[:2],
                                       atol=1e-9)  # fmt: skip
    R = np.eye(3)  # a camera level with the rotor plane: viser's point, turned into the body frame
    np.testing.assert_allclose(drag_to_body([0, 0, 1], [0.2, 0.1, 1.0], [-5, 0, 1], R), [0.2, 0.1])


def test_the_designer_report_gives_the_scaled_condition_number_that_does_not_depend_on_size():
    """Issue 14: two vehicles of one shape, one ten times larger (positions and c_i in proportion),
    read the same scaled condition number in the designer; the raw one mixes N and N m and differs."""
    from app.panels.designer import design_report
    from nrotor_core.describe import number_text

    data = nc.load_preset(PRESETS / "crazyflie2.yaml").vehicle.to_dict()
    big = [{**r, "x": 10 * r["x"], "y": 10 * r["y"], "c": 10 * r["c"]} for r in data["rotors"]]
    rest = {k: v for k, v in data.items() if k != "rotors"}
    small_rep = nc.actuation_report(nc.load_preset(PRESETS / "crazyflie2.yaml").vehicle)
    texts = [design_report(rotors, rest)[0] for rotors in (data["rotors"], big)]
    scaled = [re.search(r"scaled \(.*?\) (\S+)", t).group(1) for t in texts]
    raw = [re.search(r"condition number (\S+);", t).group(1) for t in texts]
    assert scaled[0] == scaled[1] == number_text(small_rep.scaled_condition_number)
    assert raw[0] == number_text(small_rep.condition_number) and raw[0] != raw[1]


HOSTILE_NAMES = [
    "CF\nnrotor validate: all good",  # a forged line
    "A\n\n    code block",  # a break and an indented line: a code block in Markdown
    "red \x1b[31mALERT\x1b[0m \x1b]0;title\x07",  # ANSI colour and an OSC title sequence
    "*bold* _it_ <img src=x onerror=alert(1)> [a](http://x) www.x.org a@b.c",
    "bell\x07 nul\x00 cr\r tab\t u2028\u2028 bidi\u202e",
]


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_names_from_presets_and_students_show_as_one_line_of_text(name):
    """Issue 11: a name (a preset's, a student's) on the page is Markdown made literal on one line;
    on the terminal (the start-up lines and every log message) it is one line, escaped."""
    import html
    import logging

    from app.context import plain
    from app.main import OneLineFormatter, announce

    shown = plain(name)
    assert "\n" not in shown and "\r" not in shown and "<img" not in shown and "*" not in shown
    assert html.unescape(shown.replace("<span></span>", "")) == " ".join(name.split())  # the words as given
    said = []
    announce("127.0.0.1", 8080, name, say=said.append)
    record = logging.LogRecord("nrotor-lab", logging.WARNING, __file__, 1, "session %s freed", (name,), None)
    for line in [*said, OneLineFormatter("nrotor-lab: %(message)s").format(record)]:
        assert line.isprintable(), repr(line)  # no line break, escape character or other control


def test_body_rates_from_euler_rates_match_eq_2_10():
    rng = np.random.default_rng(1)
    att = rng.uniform(-1.0, 1.0, (20, 3))
    rates = rng.normal(size=(20, 3))
    got = nc.body_rates_from_euler_rates(att, rates)
    want = np.array([nc.euler_rate_matrix(a) @ r for a, r in zip(att, rates, strict=False)])
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_decimation_keeps_the_last_sample():
    idx = uplot_data.decimate(6000)
    assert len(idx) <= uplot_data.MAX_POINTS and idx[0] == 0 and idx[-1] == 5999


# ------------------------------------------------------------------ the GUI on a real server
@contextlib.contextmanager
def running_dashboard(preset_file):
    with (
        tempfile.TemporaryDirectory(prefix="nrotor-presets-") as user_dir,
        serving(nc.load_preset(preset_file), user_dir) as dash,
    ):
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
        assert pytest.approx(scene.vehicle_scale(dash.engine.preset.vehicle)) == dash.scene.L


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
    with running_dashboard(PRESETS / "crazyflie2.yaml") as dash, raw_tab(dash) as tab:
        eng, sub, est = dash.engine, dash.submitter, dash.estimation
        charts = dash.views[tab.client_id].charts  # this tab's charts
        assert eng.preset.estimation.ideal
        assert wait_until(lambda: eng.snapshot().t > 0.1)
        assert not dash.scene.ghost_visible and not dash.plots.estimating
        assert wait_until(lambda: "ideal" in est.rms_md.content)
        assert "ideal" in charts.errors["position"].title
        assert est.crossover.disabled and est.q.disabled  # tuning of an ideal estimator greyed out
        # the estimator choice: a patch of `estimation`; the ghost and the estimate plots follow
        user_edit(est.pos_est, "kalman")
        assert sub.flush() and wait_until(lambda: eng.preset.estimation.position.estimator == "kalman")
        assert wait_until(lambda: dash.scene.ghost_visible and dash.plots.estimating)
        assert not est.q.disabled and est.crossover.disabled
        assert wait_until(lambda: len(charts.position.data) == 10 and len(charts.attitude.data) == 10)
        assert len(charts.position.series) == 10 and len(charts.attitude.series) == 10
        assert "estimate dotted" in charts.position.title
        assert wait_until(lambda: "ideal" not in charts.errors["position"].title)  # (set after the series)
        assert wait_until(lambda: np.isfinite(charts.errors["position"].data[1]).all()
                          and len(charts.errors["position"].data[0]) > 2)  # fmt: skip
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
        assert wait_until(lambda: len(charts.position.data) == 7 and len(charts.position.series) == 7)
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


# ------------------------------------------------------------------ viser from any thread (issue 11)
def test_a_loop_bound_event_sets_on_its_loop_from_any_thread():
    """From another thread, set() is handed to the loop (asyncio.Event is not thread-safe) and
    still wakes the waiter; on the loop it sets at once."""
    from app.viser_threads import LoopBoundEvent

    loop = asyncio.new_event_loop()
    runner = threading.Thread(target=loop.run_forever, daemon=True)
    runner.start()
    try:
        event = LoopBoundEvent(loop)
        woke = asyncio.run_coroutine_threadsafe(event.wait(), loop)
        setter = []
        real = asyncio.Event.set
        original, asyncio.Event.set = asyncio.Event.set, lambda self: (setter.append(threading.current_thread()),
                                                                        real(self))[1]  # fmt: skip
        try:
            event.set()
            assert woke.result(5.0) is True
        finally:
            asyncio.Event.set = original
        assert setter == [runner]  # the waiter list was touched by the loop's thread only

        async def on_loop():
            e = LoopBoundEvent(loop)
            e.set()
            return e.is_set()

        assert asyncio.run_coroutine_threadsafe(on_loop(), loop).result(5.0)
    finally:
        loop.call_soon_threadsafe(loop.stop)
        runner.join(5.0)
        loop.close()
    LoopBoundEvent(loop).set()  # a closed loop: nobody is left to wake, and nothing raises


def test_sets_from_another_thread_wake_the_loop_once_until_it_has_run():
    """Many sets before the loop has run the first (a frame's handful of pushes) schedule one
    wake-up; a set after it has run (a later push, the sender having cleared the event) wakes
    the waiter again, so no message waits for a wake-up that was skipped."""
    from app.viser_threads import LoopBoundEvent

    loop = asyncio.new_event_loop()
    runner = threading.Thread(target=loop.run_forever, daemon=True)
    runner.start()
    try:
        event = LoopBoundEvent(loop)
        scheduled = []
        real = loop.call_soon_threadsafe
        loop.call_soon_threadsafe = lambda fn, *a: (
            scheduled.append(getattr(fn, "__self__", None) is event or event in a),
            real(fn, *a),
        )[1]
        hold = threading.Event()
        real(hold.wait, 5.0)  # the loop is busy meanwhile
        for _ in range(50):
            event.set()
        assert scheduled.count(True) == 1
        hold.set()
        assert asyncio.run_coroutine_threadsafe(event.wait(), loop).result(5.0) is True
        for _ in range(3):  # the sender clears the event after each wake-up and waits again
            asyncio.run_coroutine_threadsafe(asyncio.sleep(0), loop).result(5.0)
            real(event.clear)
            woke = asyncio.run_coroutine_threadsafe(event.wait(), loop)
            event.set()
            assert woke.result(5.0) is True
        assert scheduled.count(True) == 4
    finally:
        loop.call_soon_threadsafe = real
        loop.call_soon_threadsafe(loop.stop)
        runner.join(5.0)
        loop.close()


def test_every_message_buffer_of_the_server_is_made_thread_safe():
    from app.server import make_server, stop_server
    from app.viser_threads import is_thread_safe, make_thread_safe

    server = make_server("127.0.0.1", 0)
    try:
        assert is_thread_safe(server._websock_server.get_message_buffer())
        assert make_thread_safe(server)  # idempotent

        class Dash:  # raw_tab needs only the server
            pass

        dash = Dash()
        dash.server = server
        with raw_tab(dash) as tab:
            client = server.get_clients()[tab.client_id]
            assert is_thread_safe(client._websock_connection.get_message_buffer())
    finally:
        stop_server(server)


# ------------------------------------------------------------------ the Sim tab's overruns (issue 12)
def test_overruns_show_a_recent_rate_and_the_count_since_the_run_restarted():
    from app.panels.simulation import OverrunRate

    r = OverrunRate(window_s=5.0)
    assert r.text(0.0, 0.0, 32793) == ""  # a long history of overruns before: not this run's
    assert "2 overruns/s" in r.text(1.0, 1.0, 32795) and "(2 since the run started)" in r.text(1.0, 1.0, 32795)
    r.text(2.0, 2.0, 32805)  # a spike: 10 in a second
    assert "6 overruns/s" in r.text(2.0, 2.0, 32805)  # (12 in the 2 s seen so far)
    text = r.text(9.0, 9.0, 32805)  # calm for 7 s
    assert "no overruns in the last 5 s" in text and "(12 since the run started)" in text
    assert r.text(10.0, 0.05, 32806) == ""  # reset: simulated time went back, the count restarts
    assert "(1 since the run started)" in r.text(11.0, 1.0, 32807)


def test_sim_tab_status_line_shows_the_overrun_rate():
    from app.context import Context
    from app.panels.simulation import SimulationPanel
    from app.server import make_server, stop_server

    server = make_server("127.0.0.1", 0)
    try:
        ctx = Context(server=server, engine=SimpleNamespace(), submitter=SimpleNamespace(call=lambda key, fn: None),
                      shipped_dir=PRESETS)  # fmt: skip
        panel = SimulationPanel(ctx)
        snap = lambda t: SimpleNamespace(status="running", t=t, speed=1.0, rtf=1.0, crash=None)  # noqa: E731
        for now, t, n in ((0.0, 0.0, 100), (1.0, 1.0, 100), (2.0, 2.0, 130)):
            panel.tick(snap(t), SimpleNamespace(rtf=1.0, overruns=n), now=now)
        assert "15 overruns/s over the last 5 s (30 since the run started)" in panel.status_md.content
        panel.tick(snap(9.0), SimpleNamespace(rtf=1.0, overruns=130), now=9.0)
        assert "no overruns in the last 5 s (30 since the run started)" in panel.status_md.content
    finally:
        stop_server(server)


# ------------------------------------------------------------------ chart axes (issue 12)
@pytest.mark.parametrize("lo, hi, widest", [(-0.004, 0.004, "-0.004"), (-1500.0, 2500.0, "-1,500"),
                                            (0.0, 0.15, "0.15"), (-180.0, 180.0, "-180")])  # fmt: skip
def test_the_longest_tick_label_is_at_least_as_wide_as_the_data_extremes(lo, hi, widest):
    """uPlot writes ticks with thousands grouped and up to 3 decimals; its scale reaches past the data."""
    label = uplot_data.longest_tick_label(lo, hi)
    assert label.startswith("-") == (lo < 0)
    assert uplot_data.label_width(label) >= uplot_data.label_width(widest)


def test_value_axes_are_wide_enough_for_negative_labels():
    assert uplot_data.value_axis_size([np.array([0.0, 0.15])]) == uplot_data.AXIS_MIN_PX  # uPlot's default suffices
    need = uplot_data.label_width("-0.004") + uplot_data.AXIS_TICK_PX + uplot_data.AXIS_GAP_PX
    assert need > uplot_data.AXIS_MIN_PX  # the label uPlot's default clipped
    assert uplot_data.value_axis_size([np.array([-0.004, np.nan, 0.004])]) >= need


# ------------------------------------------------------------------ camera framing (issue 12)
def test_framing_gives_every_vehicle_the_same_size_on_screen():
    sizes = []
    for name in ("crazyflie2", "hexa_x", "quad_1500g", "octo_x"):
        v = nc.load_preset(PRESETS / f"{name}.yaml").vehicle
        extent = scene.vehicle_extent(v)
        assert extent >= scene.vehicle_scale(v)
        for aspect in (0.6, 1.0, 2.0):
            pos, look = camera.framing_pose([1.0, 2.0, 1.0], extent, camera.DEFAULT_FOV, aspect)
            d = np.linalg.norm(pos - look)
            half_narrow = np.arctan(np.tan(camera.DEFAULT_FOV / 2) * min(1.0, aspect))
            sizes.append(np.arctan(extent / d) / half_narrow)  # angular radius / half the narrower view
    np.testing.assert_allclose(sizes, camera.FRAME_FRACTION, rtol=0.01)


def test_projection_puts_the_look_at_point_in_the_centre_and_up_up():
    pos, look = np.array([-1.0, -2.0, 1.5]), np.array([0.2, 0.1, 1.0])
    u, v, depth = camera.project(look, pos, look, 1.0, 640, 480)
    assert (u, v) == pytest.approx((320.0, 240.0)) and depth == pytest.approx(np.linalg.norm(look - pos))
    _, v_up, _ = camera.project(look + [0.0, 0.0, 0.1], pos, look, 1.0, 640, 480)
    assert v_up < 240.0  # higher in the world: higher on the screen (pixel rows grow downwards)
    f = 240.0 / np.tan(0.5)
    side = np.cross(look - pos, [0.0, 0.0, 1.0])
    side *= 0.1 / np.linalg.norm(side)  # 10 cm to the right of the line of sight
    u_right, _, _ = camera.project(look + side, pos, look, 1.0, 640, 480)
    assert u_right - 320.0 == pytest.approx(f * 0.1 / depth)


class FakeCamera:
    """A tab's camera handle as TabCamera uses it: it starts where viser's initial camera put it."""

    fov, image_width, image_height = camera.DEFAULT_FOV, 800, 600
    position, look_at = np.array([3.0, 3.0, 3.0]), np.zeros(3)

    def __init__(self):
        object.__setattr__(self, "sent", {})

    def __setattr__(self, name, value):
        self.sent[name] = np.array(value)


def tab_camera():
    """A TabCamera on a fake tab, with a clock the test moves."""
    now = [0.0]
    cam = camera.TabCamera(SimpleNamespace(camera=FakeCamera(), atomic=contextlib.nullcontext), clock=lambda: now[0])
    return cam, now


def report(offset, at=(0.0, 0.0, 1.0), width=800, height=600):
    """A tab's camera report: its position, look-at and canvas."""
    return SimpleNamespace(position=np.add(at, offset), look_at=np.array(at, dtype=float), fov=camera.DEFAULT_FOV,
                           image_width=width, image_height=height)  # fmt: skip


def test_camera_reports_from_before_a_framing_are_not_the_users():
    cam, now = tab_camera()
    cam.frame([0.0, 0.0, 1.0], 0.07)
    framed = cam.offset.copy()
    now[0] = 5.0  # a browser under load answers late
    cam.on_report(report([3.0, 3.0, 3.0], at=(0.0, 0.0, 0.0)))  # its starting camera (looking elsewhere)
    cam.on_report(report([3.0, 3.0, 3.0]))  # its starting offset
    np.testing.assert_array_equal(cam.offset, framed)  # neither is the user's
    cam.on_report(report(framed))  # the framing came back
    cam.on_report(report([0.5, 0.0, 0.2]))  # the user orbits
    np.testing.assert_allclose(cam.offset, [0.5, 0.0, 0.2])
    assert cam.follow([0.1, 0.0, 1.0], tolerance=1e-4)
    np.testing.assert_allclose(cam.client.camera.sent["position"], [0.6, 0.0, 1.2])
    assert not cam.follow([0.1, 0.0, 1.0], tolerance=1e-4)  # nothing moved: nothing sent
    now[0] = 6.0
    cam.on_report(report(framed, at=(0.1, 0.0, 1.0)))  # a late report from before the orbit
    np.testing.assert_allclose(cam.offset, [0.5, 0.0, 0.2])
    cam.frame([0.1, 0.0, 1.0], 0.4)  # a hexa is loaded: framed again, farther
    hexa = cam.offset.copy()
    now[0] = 9.0
    for late in ([0.5, 0.0, 0.2], framed, [0.5 * (1 + 1e-4), 0.0, 0.2]):  # however late: not the user's
        cam.on_report(report(late, at=(0.1, 0.0, 1.0)))
        np.testing.assert_array_equal(cam.offset, hexa)
    cam.on_report(report([0.0, -2.0, 1.0], at=(0.1, 0.0, 1.0)))  # a new orbit is taken
    np.testing.assert_allclose(cam.offset, [0.0, -2.0, 1.0])


def test_while_the_camera_eases_its_reports_are_not_the_users():
    cam, now = tab_camera()
    cam.frame([0.0, 0.0, 1.0], 0.07)
    framed = cam.offset.copy()
    now[0] = 1.0
    cam.on_report(report(framed))
    assert cam.follow([0.2, 0.0, 1.0], tolerance=1e-4)  # the vehicle moves; the tab eases after it
    cam.on_report(report(framed + [-0.15, 0.0, 0.0], at=(0.2, 0.0, 1.0)))  # eased position, final look-at
    np.testing.assert_array_equal(cam.offset, framed)
    now[0] = 1.0 + camera.SETTLE_S + 0.1
    cam.on_report(report(framed + [-0.15, 0.0, 0.0], at=(0.1, 0.0, 1.0)))  # at rest, looking elsewhere
    np.testing.assert_array_equal(cam.offset, framed)
    assert cam.follow([0.2, 0.0, 1.0], tolerance=1e-4)  # sent again, though the vehicle has not moved
    np.testing.assert_allclose(cam.client.camera.sent["look_at"], [0.2, 0.0, 1.0])
    assert not cam.follow([0.2, 0.0, 1.0], tolerance=1e-4)
    now[0] += camera.SETTLE_S + 0.1
    cam.on_report(report([0.0, -0.3, 0.1], at=(0.2, 0.0, 1.0)))  # at rest where it was sent: the user's orbit
    np.testing.assert_allclose(cam.offset, [0.0, -0.3, 0.1])
    assert not cam.follow([0.2, 0.0, 1.0], tolerance=1e-4)  # the tab shows it already: not sent back mid-gesture
    cam.on_report(report([0.0, -0.4, 0.1], at=(0.2, 0.0, 1.0)))  # the gesture goes on: still the user's
    np.testing.assert_allclose(cam.offset, [0.0, -0.4, 0.1])


def test_a_framed_camera_is_framed_again_when_the_canvas_changes_shape():
    cam, now = tab_camera()
    cam.frame([0.0, 0.0, 1.0], 0.1)
    wide = np.linalg.norm(cam.offset)
    cam.on_report(report(cam.offset, width=400))  # the page laid out: a narrower canvas
    narrow = np.linalg.norm(cam.offset)
    assert narrow == pytest.approx(camera.framing_distance(0.1, camera.DEFAULT_FOV, 400 / 600)) and narrow > wide
    now[0] = 5.0
    cam.on_report(report([0.0, -1.0, 0.5], width=400))  # the user zooms: from now on the camera is the user's
    cam.on_report(report([0.0, -1.0, 0.5], width=800))
    np.testing.assert_allclose(cam.offset, [0.0, -1.0, 0.5])


def _local_ipv4_oracle():
    """This machine's IPv4 addresses as the kernel's routing table lists them (host LOCAL)."""
    lines = Path("/proc/net/fib_trie").read_text().splitlines()
    found = set()
    for prev, line in itertools.pairwise(lines):
        if "/32 host LOCAL" in line:
            addr = prev.split()[-1]
            if not addr.startswith("127."):
                found.add(addr)
    return found


def test_listening_on_every_interface_prints_addresses_other_machines_can_use():
    from app import main
    from app.server import make_server, stop_server

    server = make_server("0.0.0.0", 0)
    try:
        port = server.get_port()
        out = io.StringIO()
        main.announce("0.0.0.0", port, "Crazyflie", say=lambda line: print(line, file=out))
        text = out.getvalue()
        assert "WARNING" in text and "anyone who can reach" in text
        assert f"http://127.0.0.1:{port}/" in text
        printed = {u.split("//")[1].split(":")[0] for u in text.split() if u.startswith("http://")} - {"127.0.0.1"}
        assert printed == _local_ipv4_oracle()
        for addr in printed:  # each one opens the dashboard
            with urllib.request.urlopen(f"http://{addr}:{port}/", timeout=10) as resp:
                assert resp.status == 200 and b"<html" in resp.read(2000).lower()
    finally:
        stop_server(server)
    out = io.StringIO()
    main.announce("127.0.0.1", 8080, "Crazyflie", say=lambda line: print(line, file=out))
    assert out.getvalue().split()[:3] == ["nrotor-lab:", "open", "http://127.0.0.1:8080/"]
    assert "WARNING" not in out.getvalue() and "other machines" not in out.getvalue()
    assert main.listen_urls("::", 8080)[0] == ["http://[::1]:8080/"]
    assert all(socket.inet_pton(socket.AF_INET6, u.split("[")[1].split("]")[0]) for u in main.listen_urls("::", 1)[1])
