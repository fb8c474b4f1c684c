"""Changes said in words (nrotor_core/describe.py): what a scenario timeline shows a student,
and the one notation for units and numbers."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import nrotor_core as nc
from nrotor_core.changes import Replace
from nrotor_core.describe import describe_change, number_text, unit_text

PRESETS = Path(__file__).resolve().parent.parent / "presets"


@pytest.mark.parametrize("kind, value, text", [
    ("controller", {"outer_rate_hz": 20, "lqr": {"z": {"R": 0.01}}}, "controller: outer loop rate 20 Hz; LQR z R 0.01"),
    ("controller", {"inner_rate_hz": "continuous"}, "controller: inner loop rate continuous"),
    ("controller", {"type": "lqr"}, "controller: type LQR"),
    ("controller", {"pid": {"position": {"z": {"ki": 24.0}}}}, "controller: PID position z ki 24 1/s³"),
    ("controller", {"pid": {"rate": {"roll": {"kd": 0.5}}}}, "controller: PID rate roll kd 0.5"),
    ("controller", {"lqr": {"rate": {"yaw": {"integral": False}}}}, "controller: LQR yaw rate integral action off"),
    ("controller", {"lqr": {"z": {"Q": [1, 0.03, 3], "integral": True}}},
     "controller: LQR z Q 1, 0.03, 3; LQR z integral action on"),
    ("controller", {"limits": {"max_tilt": 0.3}}, "controller: max tilt 0.3 rad"),
    ("controller", {"model": {"mass": 0.027}}, "controller: model mass 0.027 kg"),
    ("controller", {"model": {"efficiency": [0.0, 1.0, 1.0, 1.0, 1.0, 1.0]}},
     "controller: model rotor efficiencies 0, 1, 1, 1, 1, 1"),
    ("controller", {"model": {"efficiency": {1: 0.5}}}, "controller: model rotor 2 efficiency 0.5"),
    ("controller", {"model": Replace({})}, "controller: model matches the true vehicle"),
    ("controller", {"model": {}}, "controller: model matches the true vehicle"),
    ("vehicle", {"cog_offset": [0.005, 0.0]}, "vehicle: CoG offset 0.005, 0 m"),
    ("vehicle", {"inertia": {0: 1.7e-5}}, "vehicle: Jx 1.7e-5 kg m²"),
    ("vehicle", {"inertia": {0: {1: 2e-6}}}, "vehicle: inertia Jxy 2e-6 kg m²"),
    ("vehicle", {"body_drag": {2: 0.3}}, "vehicle: body drag z 0.3 N s²/m²"),
    ("vehicle", {"rotors": {2: {"efficiency": 0.5}}}, "vehicle: rotor 3 efficiency 0.5"),
    ("vehicle", {"motor_time_constant": 0.02}, "vehicle: motor time constant 0.02 s"),
    ("estimation", {"sensors": {"mocap": {"latency": 5}}}, "estimation: motion capture latency 5 samples"),
    ("estimation", {"sensors": {"gyro": {"bias": {1: 0.002}}}}, "estimation: gyro bias y 0.002 rad/s"),
    ("estimation", {"attitude": {"estimator": "complementary", "crossover_hz": 2.0}},
     "estimation: attitude estimator complementary; attitude crossover 2 Hz"),
    ("estimation", {"position": {"use_accelerometer": False}}, "estimation: accelerometer input off"),
    ("reference", {"x": {"type": "constant", "value": 0.5}}, "reference: x constant 0.5 m"),
    ("reference", {"x": {"type": "step", "initial": 0.0, "final": 1.0, "time": 6.0}}, "reference: x step 0 → 1 m at 6 s"),
    ("reference", {"yaw": {"type": "sine", "offset": 0.0, "amplitude": 0.5, "period": 8.0}},
     "reference: yaw sine offset 0 rad, amplitude 0.5 rad, period 8 s"),
    ("reference", {"waypoints": [{"t": 0, "x": 0}, {"t": 5, "x": 1}]}, "reference: 2 waypoints over 5 s"),
    ("add_mass", 0.010, "payload +10 g"),
    ("add_mass", -0.002, "payload -2 g"),
    ("fail_rotor", 1, "fail rotor 1"),
    ("repair_rotor", 2, "repair rotor 2"),
    ("rotor_efficiency", {"rotor": 3, "value": 0.5}, "rotor 3 efficiency → 0.5"),
    ("kick", {"force": [0.05, 0, 0], "torque": [0, 0, 0], "duration": 0.05},
     "kick: force (0.05, 0, 0) N, torque (0, 0, 0) N m for 0.05 s"),
    ("change", {"controller": {"type": "pid"}, "vehicle": {"mass": 0.04}}, "controller: type PID; vehicle: mass 0.04 kg"),
])  # fmt: skip
def test_changes_are_said_in_words(kind, value, text):
    assert describe_change(kind, value) == text


def test_every_event_of_the_shipped_demos_is_said_in_words_without_python_syntax():
    events = [e for path in sorted(PRESETS.glob("demo_*.yaml")) for e in nc.load_preset(path).scenario]
    assert len(events) >= 10
    for e in events:
        text = describe_change(e.kind, e.value)
        assert text and not re.search(r"[{}'\[\]]|\w+_\w+", text), (e, text)  # no dict, no field_name


def test_units_have_one_notation():
    assert unit_text("m/s^2") == "m/s²"
    assert unit_text("kg m^2") == "kg m²"
    assert unit_text("N s^2/m^2") == "N s²/m²"
    assert unit_text("1/(m^2 s^2)") == "1/(m² s²)"
    assert unit_text("rad/s/sqrt(s)") == "rad/s/√s"
    assert unit_text("1/s²") == "1/s²"  # already written: unchanged


@pytest.mark.parametrize("x, text", [(0.032, "0.032"), (1.66e-5, "1.66e-5"), (2.5e5, "2.5e5"), (500.0, "500"),
                                     (0.123456, "0.1235"), (True, "on"), (float("inf"), "∞")])  # fmt: skip
def test_numbers_keep_four_significant_digits_and_a_short_exponent(x, text):
    assert number_text(x) == text
