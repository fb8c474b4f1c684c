"""The dashboard's state between the GUI and the engine, without a browser: the Submitter's
coalescing and ordering (app/state.py) and the bound controls following the engine's
configuration (app/bindings.py), on a real Engine (no simulation thread: the caller applies
its inbox) and a real viser server on a loopback port with no client."""

from __future__ import annotations

import contextlib
import threading
import time

import pytest

import nrotor_core as nc
from app.bindings import KEEP, Bindings, Call, Follower, View, change_at
from app.state import Submitter, deep_merge
from nrotor_core.changes import Replace
from nrotor_core.control.config import GAIN
from nrotor_core.validation import LIMITS
from servers import PRESETS, user_edit, wait_until


# ------------------------------------------------------------------ a slow stand-in engine
class SlowEngine:
    """Takes ``delay`` s per submit, as validation, packing and an LQR design do."""

    def __init__(self, delay=0.05, fail_on=None):
        self.delay, self.fail_on = delay, fail_on
        self.submitted, self.calls = [], []

    def submit(self, change):
        time.sleep(self.delay)
        if self.fail_on is not None and self.fail_on(change):
            raise nc.PresetError("refused", "controller")
        self.submitted.append(change)


@contextlib.contextmanager
def submitter(engine, errors=None):
    sub = Submitter(engine, on_error=lambda e, w: (errors if errors is not None else []).append((str(e), w)))
    try:
        yield sub
    finally:
        sub.stop()


def test_burst_becomes_few_changes_with_the_latest_value():
    eng = SlowEngine()
    with submitter(eng) as sub:
        for i in range(50):
            sub.patch({"controller": {"pid": {"position": {"x": {"kp": float(i)}}}}})
            time.sleep(0.002)
        assert sub.flush()
    assert len(eng.submitted) < 10
    assert eng.submitted[-1] == {"controller": {"pid": {"position": {"x": {"kp": 49.0}}}}}
    assert sub.events_in == 50 and sub.changes_out == len(eng.submitted)


def test_merged_changes_keep_every_field_and_calls_keep_their_order():
    eng = SlowEngine(delay=0.05)
    with submitter(eng) as sub:
        sub.patch({"a": 0})  # the worker is busy with this one while the rest arrives
        time.sleep(0.01)
        sub.patch({"controller": {"pid": {"x": 1}}})
        sub.patch({"controller": {"pid": {"y": 2}}})
        sub.call("k", lambda: eng.calls.append(("call", len(eng.submitted))))
        sub.patch({"controller": {"pid": {"y": 3}}})
        assert sub.flush()
    assert eng.submitted == [{"a": 0}, {"controller": {"pid": {"x": 1, "y": 2}}}, {"controller": {"pid": {"y": 3}}}]
    assert eng.calls == [("call", 2)]  # after the changes made before it, before the one after


def test_a_later_element_update_merges_into_a_pending_replace():
    pending = {"controller": {"model": {"efficiency": Replace([1.0, 1.0, 1.0, 1.0])}}}
    merged = deep_merge(pending, {"controller": {"model": {"efficiency": {2: 0.5}}}})
    assert merged == {"controller": {"model": {"efficiency": Replace([1.0, 1.0, 0.5, 1.0])}}}
    assert pending["controller"]["model"]["efficiency"] == Replace([1.0, 1.0, 1.0, 1.0])  # not modified
    # a later Replace or value replaces; element updates merge with element updates
    assert deep_merge(merged, {"controller": {"model": {"efficiency": Replace([0.0] * 4)}}}) == {
        "controller": {"model": {"efficiency": Replace([0.0] * 4)}}}  # fmt: skip
    assert deep_merge({"inertia": {0: {0: 1.0}}}, {"inertia": {0: {1: 2.0}, 2: {2: 3.0}}}) == {
        "inertia": {0: {0: 1.0, 1: 2.0}, 2: {2: 3.0}}}  # fmt: skip


def test_outcomes_say_pending_applied_with_its_version_or_refused():
    release = threading.Event()

    class Eng(SlowEngine):
        version = 7

        def submit(self, change):
            release.wait(5.0)
            if change.get("bad"):
                raise nc.PresetError("must be in [0, 1], got 2", "vehicle.rotors[0].efficiency")
            self.version += 1
            return type("Change", (), {"version": self.version, "wait": lambda self, t: True, "applied": None})()

    errors = []
    with submitter(Eng(), errors) as sub:
        first = sub.patch({"good": 1})
        assert sub.outcome(first) is None  # on its way
        release.set()
        assert sub.flush()
        assert sub.outcome(first) == (True, 8)
        bad = sub.patch({"bad": True})
        assert sub.flush()
        assert sub.outcome(bad) == (False, None)
    assert errors == [("vehicle.rotors[0].efficiency: must be in [0, 1], got 2", "change refused")]


def test_a_newer_call_with_the_same_key_takes_over_the_older_ones_outcome():
    gate = threading.Event()
    ran = []
    with submitter(SlowEngine(delay=0.0)) as sub:
        sub.call("block", gate.wait)
        a = sub.call("k", lambda: ran.append("a"))
        b = sub.call("k", lambda: ran.append("b"))
        gate.set()
        assert sub.flush()
        assert ran == ["b"] and sub.outcome(a) == sub.outcome(b) == (True, None)


def test_a_refused_call_is_announced_with_its_own_words():
    errors = []

    def refuse():
        raise nc.PresetError("the controller's model cannot hover", "controller.model")

    with submitter(SlowEngine(delay=0.0), errors) as sub:
        sub.call("load", refuse, what="upload x.yaml was not loaded")
        assert sub.flush()
    assert errors == [("controller.model: the controller's model cannot hover", "upload x.yaml was not loaded")]


# ------------------------------------------------------------------ on a real engine
@pytest.fixture
def cf():
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


def test_replace_goes_through_engine_submit_and_replaces_the_field(engines, cf):
    """No whole preset is built on the engine's configuration: a Replace travels in the change."""
    eng = engines(cf)
    with submitter(eng) as sub:
        sine = {"type": "sine", "offset": 1.0, "amplitude": 0.5, "period": 3.0}
        sub.patch({"reference": {"x": Replace({"type": "step", "initial": 0.0, "final": 1.0, "time": 9.0})}})
        sub.patch({"reference": {"x": Replace(sine)}})  # merged: only the latest is sent
        sub.patch({"controller": {"model": {"mass": 0.030}}})
        assert sub.flush()
        assert eng.preset.reference.x.to_dict() == sine  # no field of the step left over
        assert eng.preset.controller.model == {"mass": 0.030}
        sub.patch({"controller": {"model": Replace({})}})
        assert sub.flush()
        assert eng.preset.controller.model == {}
        assert sub.changes_out == 2


def test_a_new_rotor_count_is_built_on_the_newest_submitted_configuration(engines, cf):
    """A layout with another rotor count restarts the flight from a whole new preset; a change
    submitted just before (not yet taken by the sim thread: here the engine is paused) is in it."""
    from app.panels.vehicle import fly_rotors

    eng = engines(cf)
    eng.start(paused=True)
    eng.submit({"controller": {"pid": {"position": {"x": {"kp": 3.0}}}}})
    assert eng.preset.controller.pid.position["x"].kp == cf.controller.pid.position["x"].kp != 3.0  # still flying
    assert eng.submitted.controller.pid.position["x"].kp == 3.0
    rotors = cf.vehicle.to_dict()["rotors"]
    fifth = {**rotors[0], "x": 0.0, "y": 0.0}
    assert fly_rotors(eng, [*rotors, fifth]).wait(10.0)
    assert eng.preset.vehicle.n_rotors == 5
    assert eng.preset.controller.pid.position["x"].kp == 3.0


# ------------------------------------------------------------------ bindings on a real viser server
@pytest.fixture
def gui_engine(engines, cf):
    from app.server import make_server, stop_server

    server = make_server("127.0.0.1", 0)
    eng = engines(cf)
    errors = []
    sub = Submitter(eng, on_error=lambda e, w: errors.append(str(e)))
    try:
        yield server.gui, eng, sub, errors
    finally:
        sub.stop()
        stop_server(server)


def test_change_at_builds_element_updates():
    assert change_at(("vehicle", "inertia", 0, 0), 1.7e-5) == {"vehicle": {"inertia": {0: {0: 1.7e-5}}}}
    assert change_at(("controller", "type"), "lqr") == {"controller": {"type": "lqr"}}


def test_a_refresh_shows_the_engines_values_without_sending_a_change(gui_engine):
    gui, eng, sub, _ = gui_engine
    b = Bindings(eng, sub, gui)
    kp = b.slider(("controller", "pid", "position", "x", "kp"), "pos x kp", GAIN)
    mass = b.slider(("vehicle", "mass"), "mass", LIMITS["vehicle.mass"])
    eng.submit({"controller": {"pid": {"position": {"x": {"kp": 7.5}}}}, "vehicle": {"mass": 0.040}}).wait(5.0)
    events = sub.events_in
    assert b.refresh()
    assert kp.value == 7.5 and mass.value == pytest.approx(0.040)
    assert sub.events_in == events  # showing is not an edit
    assert b.view.version == eng.config_version


def test_a_refresh_writes_only_the_controls_whose_value_changed(gui_engine):
    """A gain change shows in its own control; the other controls are not written again (a
    refresh is every control: 165 on the Crazyflie). A control whose own value moved meanwhile
    (a stale or refused entry) shows the engine's value again, changed or not."""
    gui, eng, sub, _ = gui_engine
    b = Bindings(eng, sub, gui)
    kp = b.slider(("controller", "pid", "position", "x", "kp"), "pos x kp", GAIN)
    ki = b.slider(("controller", "pid", "position", "x", "ki"), "pos x ki", GAIN)
    shown = []
    for binding in b._items:
        binding.show = lambda h, v, r, show=binding.show: (shown.append(h), show(h, v, r))
    assert b.refresh() and shown == [kp, ki]
    shown.clear()
    eng.submit({"controller": {"pid": {"position": {"x": {"kp": 7.5}}}}}).wait(5.0)
    assert b.refresh() and shown == [kp] and kp.value == 7.5
    shown.clear()
    ki_value = ki.value
    ki.value = ki_value + 1.0  # written behind the bindings' back
    assert b.refresh() and shown == [ki] and ki.value == ki_value
    shown.clear()
    assert b.refresh(recentre=True) and shown == [kp, ki]  # a preset load shows (and re-centres) them all


def test_an_edit_in_flight_keeps_what_the_user_typed_until_it_is_applied(gui_engine):
    gui, eng, sub, _ = gui_engine
    b = Bindings(eng, sub, gui)
    kp = b.slider(("controller", "pid", "position", "x", "kp"), "pos x kp", GAIN)
    ki = b.slider(("controller", "pid", "position", "x", "ki"), "pos x ki", GAIN)
    gate = threading.Event()
    sub.call("block", gate.wait)  # the worker is busy: the edit below waits in the queue
    user_edit(kp, 12.0)
    eng.submit({"controller": {"pid": {"position": {"x": {"ki": 1.5}}}}}).wait(5.0)  # e.g. another tab
    assert not b.refresh()  # kp's edit is in flight: it keeps 12, the rest follows the engine
    assert kp.value == 12.0 and ki.value == 1.5
    gate.set()
    assert sub.flush()
    assert eng.preset.controller.pid.position["x"].kp == 12.0
    assert eng.preset.controller.pid.position["x"].ki == 1.5  # the other field was not sent back
    assert b.refresh() and kp.value == 12.0


def test_a_refresh_from_another_thread_cannot_land_inside_a_browser_edit(gui_engine):
    """viser sets an edited value, then runs the callbacks that send it. A refresh (the follower
    thread showing the engine's configuration) that lands between the two wrote the engine's old
    value into the control, the callback sent that, and the edit was lost (CI saw a dropdown
    set to 'ideal' stay 'kalman'). Refreshes now run on viser's loop: after the edit, not inside."""
    gui, eng, sub, _ = gui_engine
    b = Bindings(eng, sub, gui)
    kp = b.slider(("controller", "pid", "position", "x", "kp"), "pos x kp", GAIN)
    before = eng.preset.controller.pid.position["x"].kp
    shown = []
    other = threading.Thread(target=lambda: shown.append(b.refresh()))

    async def refresh_meanwhile(event):  # runs first: after viser set the value, before the binding reads it
        if event.client is not None:
            other.start()
            other.join(1.0)  # the old code refreshed here, in the other thread

    kp._impl.update_cb.insert(0, refresh_meanwhile)
    user_edit(kp, before + 3.0)
    other.join(10.0)
    assert sub.flush()
    assert eng.preset.controller.pid.position["x"].kp == before + 3.0
    assert kp.value == before + 3.0  # the refresh did not undo what the user set
    assert shown == [False]  # it came after the edit: kp kept its edit in flight


def test_a_refused_edit_is_kept_until_released_then_the_engine_value_shows(gui_engine):
    gui, eng, sub, errors = gui_engine
    b = Bindings(eng, sub, gui)
    eff = b.slider(("vehicle", "rotors", 1, "efficiency"), "rotor 2 efficiency", LIMITS["rotor.efficiency"],
                   full=True, write=lambda v, view: {"vehicle": {"rotors": {1: {"efficiency": float(v)}}},
                                                     "simulation": {"dt": -1.0}})  # fmt: skip
    user_edit(eff, 0.5)
    assert sub.flush() and errors and "simulation.dt" in errors[0]
    assert not b.refresh() and eff.value == 0.5  # the user may still be typing
    b.release()
    assert b.refresh() and eff.value == 1.0


def test_controls_of_list_elements_send_one_element_each(gui_engine):
    """Two sliders on one vector: each edit sends its own element, not the list rebuilt."""
    gui, eng, sub, _ = gui_engine
    b = Bindings(eng, sub, gui)
    cog = [b.slider(("vehicle", "cog_offset", i), f"CoG {a}", LIMITS["vehicle.cog_offset"], fallback=0.02)
           for i, a in enumerate("xy")]  # fmt: skip
    sent = []
    real_patch = sub.patch
    sub.patch = lambda change: (sent.append(change), real_patch(change))[1]
    user_edit(cog[0], 0.004)
    assert sub.flush()
    eng.submit({"vehicle": {"cog_offset": {1: -0.003}}}).wait(5.0)  # a scenario moves y meanwhile
    user_edit(cog[0], 0.005)
    assert sub.flush()
    assert sent == [{"vehicle": {"cog_offset": {0: 0.004}}}, {"vehicle": {"cog_offset": {0: 0.005}}}]
    assert eng.preset.vehicle.cog_offset == (0.005, -0.003)


def test_follower_refreshes_on_a_new_version_and_runs_the_listeners(gui_engine):
    gui, eng, sub, _ = gui_engine
    b = Bindings(eng, sub, gui)
    mass = b.slider(("vehicle", "mass"), "mass", LIMITS["vehicle.mass"])
    seen = []
    stop = threading.Event()
    follower = Follower(eng, b, [lambda p: seen.append(p.vehicle.mass)], stop)
    follower.start()
    try:
        eng.add_mass(0.010).wait(5.0)  # an event on the true vehicle (a scenario's payload)
        assert wait_until(lambda: mass.value == pytest.approx(0.042))
        assert wait_until(lambda: seen and seen[-1] == pytest.approx(0.042))
    finally:
        stop.set()


def test_view_reads_paths_and_keep_leaves_a_control_as_it_is(gui_engine, cf):
    gui, eng, sub, _ = gui_engine
    view = View.of(eng.configuration)
    assert view.at(("vehicle", "rotors", 2, "x")) == cf.vehicle.rotors[2].x
    assert view.at(("vehicle", "nothing"), "none") == "none"
    # a rotor the layout does not have (a row about to be rebuilt): its control keeps its value
    assert view.at(("vehicle", "rotors", 9, "x"), "none") is KEEP
    b = Bindings(eng, sub, gui)
    h = b.bind(gui.add_number("n (-)", initial_value=3.0), read=lambda v: KEEP)
    h.value = 4.0
    b.refresh()
    assert h.value == 4.0


def test_a_call_request_runs_in_the_worker(gui_engine):
    gui, eng, sub, _ = gui_engine
    b = Bindings(eng, sub, gui)
    box = b.bind(gui.add_checkbox("rotor 3 failed (-)", initial_value=False),
                 read=lambda v: v.at(("vehicle", "rotors", 2, "efficiency")) == 0.0,
                 write=lambda on, v: Call(("fail", 2), lambda: eng.fail_rotor(2)) if on else None)  # fmt: skip
    user_edit(box, True)
    assert sub.flush()
    assert eng.preset.vehicle.rotors[2].efficiency == 0.0
    assert eng.preset.vehicle_for_controller.rotors[2].efficiency == 1.0  # the controller was not told
    assert b.refresh() and box.value is True


def test_pinned_vehicle_edits_coalesce_into_one_pinned_change():
    from app.state import Unmergeable, deep_merge
    from nrotor_core.changes import KeepBelief

    a = {"vehicle": KeepBelief({"mass": 0.04})}
    b = {"vehicle": KeepBelief({"inertia": {0: 2e-5}})}
    assert deep_merge({}, a)["vehicle"].value == {"mass": 0.04}  # the first of a batch
    merged = deep_merge(a, b)
    assert isinstance(merged["vehicle"], KeepBelief)
    assert merged["vehicle"].value == {"mass": 0.04, "inertia": {0: 2e-5}}
    with pytest.raises(Unmergeable):
        deep_merge(a, {"vehicle": {"mass": 0.05}})  # a plain change pins nothing: sent after, not merged
