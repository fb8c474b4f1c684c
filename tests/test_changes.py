"""The change language (nrotor_core.changes): merge, Replace, element updates, KeepBelief."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core.changes import KeepBelief, Replace, apply_change

PRESETS = Path(__file__).resolve().parent.parent / "presets"


@pytest.fixture(scope="module")
def hexa():
    return nc.load_preset(PRESETS / "hexa_x.yaml")


@pytest.fixture(scope="module")
def mismatch():
    return nc.load_preset(PRESETS / "demo_crazyflie_mass_mismatch.yaml")


def test_replace_sets_a_field_whole_where_a_mapping_would_merge(hexa):
    believing = apply_change(hexa, {"controller": {"model": {"mass": 2.0}}})
    merged = apply_change(believing, {"controller": {"model": {}}})
    replaced = apply_change(believing, {"controller": {"model": Replace({})}})
    assert merged.controller.model == {"mass": 2.0}
    assert replaced.controller.model == {}
    assert replaced.vehicle_for_controller == replaced.vehicle


def test_integer_keys_update_one_element_and_leave_the_others(hexa):
    full = np.array([[0.2, 0.01, -0.003], [0.01, 0.21, 0.002], [-0.003, 0.002, 0.36]])
    p = apply_change(hexa, {"vehicle": {"inertia": Replace(full.tolist())}})
    q = apply_change(p, {"vehicle": {"inertia": {0: {0: 0.25}}, "rotors": {3: {"efficiency": 0.4}}}})
    want = full.copy()
    want[0, 0] = 0.25
    np.testing.assert_array_equal(q.vehicle.inertia, want)  # the off-diagonal terms stay
    assert list(q.vehicle.efficiency) == [1, 1, 1, 0.4, 1, 1]
    with pytest.raises(nc.PresetError) as exc:
        apply_change(hexa, {"vehicle": {"rotors": {6: {"efficiency": 0.0}}}})
    assert exc.value.path == "vehicle.rotors" and "0 to 5" in str(exc.value)


def test_keep_belief_pins_the_old_value_the_controller_believed(hexa):
    p = apply_change(hexa, {"vehicle": KeepBelief({"mass": hexa.vehicle.mass + 0.3})})
    assert p.vehicle.mass == pytest.approx(hexa.vehicle.mass + 0.3)
    assert p.vehicle_for_controller.mass == hexa.vehicle.mass  # the controller did not learn of it
    # a second payload, merged on the configuration it meets, keeps the first belief
    q = apply_change(p, {"vehicle": KeepBelief({"mass": p.vehicle.mass + 0.3})})
    assert q.vehicle_for_controller.mass == hexa.vehicle.mass


def test_keep_belief_of_one_rotor_pins_the_rotor_list_the_controller_knew(hexa):
    p = apply_change(hexa, {"vehicle": KeepBelief({"rotors": {1: {"efficiency": 0.0}}})})
    assert list(p.vehicle.efficiency) == [1, 0, 1, 1, 1, 1]
    assert list(p.vehicle_for_controller.efficiency) == [1, 1, 1, 1, 1, 1]
    # a belief the change sets itself is not overridden by the pins
    q = apply_change(hexa, {"vehicle": KeepBelief({"rotors": {1: {"efficiency": 0.0}}}),
                            "controller": {"model": Replace({"efficiency": [1, 0, 1, 1, 1, 1]})}})  # fmt: skip
    assert list(q.vehicle_for_controller.efficiency) == [1, 0, 1, 1, 1, 1]


def test_keep_belief_keeps_a_model_override_that_exists(mismatch):
    believed = mismatch.vehicle_for_controller.mass
    p = apply_change(mismatch, {"vehicle": KeepBelief({"mass": 0.05})})
    assert p.vehicle.mass == 0.05 and p.vehicle_for_controller.mass == believed
