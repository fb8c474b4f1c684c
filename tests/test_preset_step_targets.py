"""Step targets of issue 3 for every flying shipped preset, with its own gains (issue 6).

For PID and LQR: a 1 m step in x, in y and in z and a 90 deg yaw step, each with overshoot
below 10 % and 2 % settling below 3 s. Each step starts from the preset's own initial
hover point (the flip demonstration hovers at 10 m), with the preset's scenario removed:
the scenario is what a demonstration does to the vehicle, the step targets are about its
tuning. The gains are the file's; nothing is tuned here.

A preset that flies on its sensors (an estimator on, issue 7) has the looser settling bound
:data:`SETTLING_ON_SENSORS_S`: with realistic noise the true position wanders by about 1 cm
in hover, so the 2 cm band of a 1 m step is left and re-entered by noise alone.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

import nrotor_core as nc
from nrotor_core.references import Reference, Signal

PRESETS_DIR = Path(__file__).resolve().parent.parent / "presets"
#: presets that are not meant to meet the targets, with the reason
EXCLUDED = {
    "smiley_octo": "teaching preset of Figure 2.8 that flies poorly by design: its scarce yaw torque "
    "(`nrotor layout`) gives 13 % (PID) and 39 % (LQR) overshoot on a 90 deg yaw step",
}
FLYING = [p for p in sorted(PRESETS_DIR.glob("*.yaml")) if p.stem not in EXCLUDED]
CHANNELS = {"x": 1.0, "y": 1.0, "z": 1.0, "yaw": math.pi / 2}
COLUMN = {"x": 0, "y": 1, "z": 2, "yaw": 8}
STEP_TIME = 1.0
SETTLING_S = 3.0
#: 2 % settling bound of presets whose controllers fly on estimated state [s]
SETTLING_ON_SENSORS_S = 4.5


def test_the_exclusions_are_shipped_presets():
    assert all((PRESETS_DIR / f"{name}.yaml").exists() for name in EXCLUDED)
    assert len(FLYING) >= 8


def step_reference(preset, channel):
    """Constant hover at the preset's initial position and yaw, with one channel stepped."""
    sim = preset.simulation
    base = dict(zip(("x", "y", "z"), sim.position, strict=False), yaw=sim.attitude[2])
    ref = Reference()
    for c, v in base.items():
        ref = ref.replace_channel(c, Signal("constant", {"value": v}))
    step = {"initial": base[channel], "final": base[channel] + CHANNELS[channel], "time": STEP_TIME}
    return ref.replace_channel(channel, Signal("step", step))


@pytest.fixture(scope="module", params=FLYING, ids=[p.stem for p in FLYING])
def preset(request):
    p = nc.load_preset(request.param)
    return p.replace(scenario=())


@pytest.mark.parametrize("kind", ["pid", "lqr"])
@pytest.mark.parametrize("channel", list(CHANNELS))
def test_step_targets(preset, kind, channel):
    assert preset.simulation.start == "hover"
    ctrl = dataclasses.replace(preset.controller, type=kind)
    r = nc.simulate(preset, 10.0, controller=ctrl, reference=step_reference(preset, channel))
    assert r.crash is None, r.crash
    m = r.metrics()[channel]
    assert m["step"] and m["step_time"] == pytest.approx(STEP_TIME)
    assert m["step_size"] == pytest.approx(CHANNELS[channel])
    assert m["overshoot_percent"] < 10.0, m
    bound = SETTLING_S if preset.estimation.ideal else SETTLING_ON_SENSORS_S
    assert m["settling_time"] is not None and m["settling_time"] < bound, m
    # it really arrives (2 % band at the end), and the other position channels hold still
    col = COLUMN[channel]
    assert abs(r.states[-1, col] - r.references[-1, list(CHANNELS).index(channel)]) < 0.02 * CHANNELS[channel]
    others = [c for c in range(3) if c != col]
    assert abs(r.states[:, others] - r.references[:, others]).max() < 0.1
