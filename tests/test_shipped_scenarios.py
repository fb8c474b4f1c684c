"""Each shipped demonstration scenario (presets/demo_*.yaml) runs headless to the outcome its
file promises (issue 6): the hexa and the octo survive their propeller failures, the payload
dip is recovered by integral action, the rate drop crashes only once nc.analyse calls the
rate unstable, the mass-mismatch offset is the analytic one, and the flip shows the
Euler-angle jump at pitch 90 deg while the motion stays continuous, and the tilted hexa
holds its roll through a push and a sideways step.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from nrotor_core.rotation import body_rates_from_euler_rates, rotation_matrix

PRESETS_DIR = Path(__file__).resolve().parent.parent / "presets"
TESTED = {
    "demo_hexa_rotor_failure", "demo_octo_rotor_failures", "demo_crazyflie_payload",
    "demo_crazyflie_rate_drop", "demo_crazyflie_mass_mismatch", "demo_crazyflie_flip_gimbal_lock",
    "demo_hexa_tilted_hover",
}  # fmt: skip
#: shipped presets whose scenario is not a demonstration tested here (none so far)
OTHER_SCENARIOS: set[str] = set()


def load(name):
    return nc.load_preset(PRESETS_DIR / f"{name}.yaml")


def with_type(preset, kind):
    return preset.replace(controller=dataclasses.replace(preset.controller, type=kind))


def wrap(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def position_error(r):
    return np.linalg.norm(r.states[:, :3] - r.references[:, :3], axis=1)


def test_every_shipped_scenario_has_an_outcome_test():
    with_scenario = {p.stem for p in PRESETS_DIR.glob("*.yaml") if nc.load_preset(p).scenario}
    assert with_scenario == TESTED | OTHER_SCENARIOS


def test_every_scenario_runs_to_its_end_or_its_intended_crash():
    for name in sorted(TESTED):
        p = load(name)
        r = nc.simulate(p)
        assert [t for t, _ in r.events] == pytest.approx([e.t for e in p.scenario if r.crash is None
                                                          or e.t <= r.crash.time])  # fmt: skip
        assert r.crash is None or name == "demo_crazyflie_rate_drop", (name, r.crash)


# ------------------------------------------------------------- propeller failures
FAILURES = {
    # name: (failed rotors in order, event times, end of the hover phase, bound in hover [m])
    "demo_hexa_rotor_failure": ([1], [3.0], 6.0, 0.05),
    "demo_octo_rotor_failures": ([1, 4], [3.0, 8.0], 12.0, 0.05),
}


@pytest.mark.parametrize("name", list(FAILURES))
def test_the_failures_are_survivable_by_eq_4_1(name):
    """Not luck: the trim of the damaged vehicle keeps every rotor strictly inside its limits."""
    p = load(name)
    rotors, *_ = FAILURES[name]
    damaged = p.vehicle
    for k in rotors:
        damaged = damaged.with_rotor(k - 1, efficiency=0.0)
        assert nc.trim(damaged).margin > 0.1 * damaged.weight / damaged.n_rotors
        assert nc.actuation_report(damaged, healthy_only=True).full_rank
    first = nc.single_failure_report(p.vehicle)[rotors[0] - 1]
    assert first.can_hover and first.margin > 0


def test_the_hexa_needs_its_ppnnpn_spins():
    """The standard alternating hexa cannot hover on five with margin; PPNNPN can after rotors 1-4."""
    ppnnpn = load("demo_hexa_rotor_failure").vehicle
    assert [np.sign(r.c) for r in ppnnpn.rotors] == [-1, -1, 1, 1, -1, 1]
    assert [c.can_hover for c in nc.single_failure_report(ppnnpn)] == [True] * 4 + [False] * 2
    standard = load("hexa_x").vehicle
    assert not any(c.can_hover for c in nc.single_failure_report(standard))


@pytest.mark.parametrize("kind", ["pid", "lqr"])
@pytest.mark.parametrize("name", list(FAILURES))
def test_propeller_failure_is_survived(name, kind):
    p = with_type(load(name), kind)
    rotors, times, hover_end, bound = FAILURES[name]
    fails = [e for e in p.scenario if e.kind == "fail_rotor"]
    assert [e.value for e in fails] == rotors and [e.t for e in fails] == times
    r = nc.simulate(p)
    assert r.crash is None
    assert r.t[-1] == pytest.approx(p.simulation.duration)
    err = position_error(r)
    hover = (r.t >= times[0]) & (r.t < hover_end)
    assert err[hover].max() < bound  # the dip and drift after each failure stay small
    assert err[hover].max() > 1e-3  # ... but they happen: the failure is real
    # the failed rotors produce nothing from their failure on
    for k, t in zip(rotors, times, strict=False):
        assert np.all(r.thrusts[r.t > t + 1e-9, k - 1] == 0.0)
    # the 1 m x step on the remaining rotors, and the end: back near the reference
    after = r.t > hover_end
    assert r.states[after, 0].max() < 1.1
    assert err[-1] < 0.02
    assert np.degrees(np.abs(r.states[-1, 6:9])).max() < 1.0


@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_the_standard_hexa_does_not_survive_the_same_scenario(kind):
    """Same airframe, same events, alternating spins: the trim needs rotor 4 at zero thrust."""
    p = with_type(load("demo_hexa_rotor_failure"), kind)
    p = p.replace(vehicle=p.vehicle.replace(rotors=load("hexa_x").vehicle.rotors))
    r = nc.simulate(p)
    assert r.crash is not None or position_error(r).max() > 1.0


# ----------------------------------------------------------------------- payload
@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_payload_dip_is_bounded_and_integral_action_returns_to_the_reference(kind):
    p = with_type(load("demo_crazyflie_payload"), kind)
    (pick, dm), (drop, dm2) = [(e.t, e.value) for e in p.scenario]
    assert dm > 0 and dm2 == -dm
    r = nc.simulate(p)
    assert r.crash is None
    z, t, z_ref = r.states[:, 2], r.t, r.references[:, 2]
    carrying = (t >= pick) & (t < drop)
    dip = (z_ref - z)[carrying].max()
    assert 2e-3 < dip < 0.06  # it sinks (the feed-forward is short of the new weight), boundedly
    # within 3 s of the pick-up the integrator has brought it back within 2 cm, and keeps it there
    assert np.abs(z - z_ref)[carrying & (t > pick + 3.0)].max() < 0.02
    # after the release: a bounded rise, then back within 2 cm
    assert (z - z_ref)[t >= drop].max() < 0.06
    assert np.abs(z - z_ref)[t > drop + 3.0].max() < 0.02
    # the rotors carried the payload: mean thrust over the last carrying second is (m + dm) g
    veh = p.vehicle
    last = carrying & (t > drop - 1.0)
    assert r.thrusts[last].sum(axis=1).mean() == pytest.approx((veh.mass + dm) * veh.gravity, rel=0.01)


# --------------------------------------------------------------------- rate drop
def test_rate_drop_crashes_only_after_the_rate_analyse_calls_unstable():
    p = load("demo_crazyflie_rate_drop")
    assert p.controller.type == "pid"
    changes = [(e.t, e.value["outer_rate_hz"]) for e in p.scenario if e.kind == "controller"]
    rates = [p.controller.outer_rate_hz] + [rate for _, rate in changes]
    assert rates == sorted(rates, reverse=True)
    stable = {}
    with _quiet():
        for rate in rates:
            stable[rate] = nc.analyse(p, controller=dataclasses.replace(p.controller, outer_rate_hz=rate)).stable
    # the prediction: stable down to some rate, unstable from the next one on
    first_bad = next(i for i, rate in enumerate(rates) if not stable[rate])
    assert first_bad >= 2  # several stable steps are shown before
    assert all(stable[rate] for rate in rates[:first_bad])
    assert not any(stable[rate] for rate in rates[first_bad:])
    t_unstable = changes[first_bad - 1][0]  # when the first unstable rate comes into force

    r = nc.simulate(p)
    assert r.crash is not None, "the rate drop should end in the predicted instability"
    assert r.crash.time > t_unstable
    assert r.t[-1] == pytest.approx(r.crash.time) and np.all(np.isfinite(r.states))
    # before the unstable rate each push dies out; after it the motion grows out of it
    t, x = r.t, np.abs(r.states[:, 0])
    kicks = [e.t for e in p.scenario if e.kind == "kick"]
    last_stable_kick = max(k for k in kicks if k < t_unstable)
    assert (
        x[(t > t_unstable - 0.5) & (t < t_unstable)].max()
        < 0.5 * x[(t > last_stable_kick) & (t < last_stable_kick + 0.5)].max()
    )
    # at the unstable rate, once the push's own transient (its stable modes) has died out the
    # remaining oscillation grows: the last second before the next change is well above the
    # motion 1.5 to 2.5 s after the push
    first_unstable_kick = min(k for k in kicks if k > t_unstable)
    settled = (t > first_unstable_kick + 1.5) & (t < first_unstable_kick + 2.5)
    end = changes[first_bad][0] if first_bad < len(changes) else r.crash.time
    late = (t > end - 1.0) & (t < end)
    assert x[late].max() > 3.0 * x[settled].max()


class _quiet:
    """Silence python-control's 'evaluation above Nyquist frequency' at low rates."""

    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", UserWarning)

    def __exit__(self, *exc):
        return self._w.__exit__(*exc)


# ------------------------------------------------------------------ mass mismatch
def test_mass_mismatch_offset_is_the_analytic_one_and_the_integrator_removes_it():
    p = load("demo_crazyflie_mass_mismatch")
    pid = p.controller.pid
    assert p.controller.type == "pid" and pid.gains("position", "z").ki == 0.0
    assert p.controller.model == {}  # it starts right
    (t_model, change), (t_int, int_change) = [(e.t, e.value) for e in p.scenario]
    m_model, m_true = change["model"]["mass"], p.vehicle.mass
    kp_z = pid.gains("position", "z").kp
    # kernels/control.py::outer_update, PID: a_z = kp e - kd v (+ I), f = m_model (g + a_z) / tilt;
    # level steady hover f = m_true g  ->  e = (m_true / m_model - 1) g / kp
    e_expected = (m_true / m_model - 1.0) * p.vehicle.gravity / kp_z
    assert e_expected > 0.02  # worth showing: more than the 2 cm the integrator is held to
    r = nc.simulate(p)
    assert r.crash is None
    t, e = r.t, r.references[:, 2] - r.states[:, 2]
    assert np.abs(e[t < t_model]).max() < 1e-6  # the right model, no integral: exact hover
    settled = (t > t_int - 1.0) & (t < t_int)
    assert e[settled].mean() == pytest.approx(e_expected, rel=0.01)
    assert e[settled].max() - e[settled].min() < 1e-3 * e_expected  # steady
    assert int_change["pid"]["position"]["z"]["ki"] > 0
    assert np.abs(e[t > t_int + 3.0]).max() < 0.02
    assert abs(e[-1]) < 0.2 * e_expected


# ------------------------------------------------------------------------- flip
def test_flip_through_pitch_90_deg_jumps_the_euler_angles_not_the_motion():
    p = load("demo_crazyflie_flip_gimbal_lock")
    kick, again = p.scenario  # the pure pitch flip; the same with a little yaw (the Euler replay's, below)
    assert kick.kind == "kick" and kick.value["torque"][0] == kick.value["torque"][2] == 0.0
    r = nc.simulate(p)
    assert r.crash is None
    first = r.t < again.t
    s, t, w = r.states[first], r.t[first], r.body_rates[first]
    after_kick = t > kick.t
    # pitch passes within a few degrees of +90 deg (1 ms samples at ~40 rad/s)
    i = int(np.argmax(np.abs(s[:, 7])))
    assert abs(abs(s[i, 7]) - math.pi / 2) < math.radians(3.0)
    # at that moment roll and yaw jump by pi in one sample ...
    d_roll, d_yaw = wrap(np.diff(s[:, 6])), wrap(np.diff(s[:, 8]))
    j = int(np.argmax(np.abs(d_roll)))
    assert abs(j - i) <= 1
    assert abs(abs(d_roll[j]) - math.pi) < 0.1 and abs(abs(d_yaw[j]) - math.pi) < 0.1
    # ... while the attitude itself (rotation matrix of the Euler angles) moves continuously
    R = np.array([rotation_matrix(a) for a in s[:, 6:9]])
    dR = np.abs(np.diff(R, axis=0)).max(axis=(1, 2))
    assert dR[j] < 0.1 and dR[after_kick[1:]].max() < 0.1
    # and the body rates (recorded as the kernel integrates them) have no jump there either:
    # once the kick (spread over its 10 ms) is over, the change per 1 ms step stays at the
    # controller's angular acceleration
    dw = np.abs(np.diff(w, axis=0)).max(axis=1)
    after_push = t[1:] > kick.t + kick.value["duration"] + 1e-9
    assert dw[j] < 1.0 and dw[after_push].max() < 1.0
    assert w[j, 1] > 30.0  # still pitching fast through vertical
    # away from pitch 90 deg eq. 2.10 from the recorded Euler rates gives the same body rates
    level = np.abs(s[:, 7]) < math.radians(60.0)
    w_euler = np.array(
        [np.ravel(body_rates_from_euler_rates(a, b)) for a, b in zip(s[level, 6:9], s[level, 9:12], strict=False)]
    )
    np.testing.assert_allclose(w_euler, w[level], rtol=0, atol=1e-9)
    # the Euler pitch rate, by contrast, flips sign there (pitch turns back below 90 deg)
    assert s[j, 10] > 30.0 and s[j + 1, 10] < -30.0
    # what the file claims next: the Euler-angle controller answers with a real heading turn ...
    t_jump = t[j + 1]
    detour = (t > t_jump + 0.2) & (t < t_jump + 2.0)
    assert np.degrees(np.abs(wrap(s[detour, 8]))).max() > 60.0
    # ... loses metres of height but not all 10 ...
    loss = p.simulation.position[2] - s[:, 2].min()
    assert 1.0 < loss < 8.0
    # ... and recovers: within 5 cm and 2 deg of the hover point by 6 s after the kick, until the second
    late = t > kick.t + 6.0
    assert position_error(r)[first][late].max() < 0.05
    assert np.degrees(np.abs(wrap(s[late, 6:9]))).max() < 2.0
    # the second push, a little yaw in it, is flown through too: back within 5 cm and 2 deg by 4 s after
    assert again.kind == "kick" and again.value["torque"][2] != 0.0
    end = r.t > again.t + 4.0
    assert position_error(r)[end].max() < 0.05 and np.degrees(np.abs(wrap(r.states[end, 6:9]))).max() < 2.0


# ------------------------------------------------------------- the fully actuated hexa
@pytest.mark.parametrize("kind", ["pid", "lqr"])
def test_the_tilted_hexa_holds_its_roll_through_a_push_and_a_sideways_step(kind):
    """demo_hexa_tilted_hover's timeline, as its header states it (discussion 2.6.4 d): rank 6 makes
    attitude and position independent, so a push is undone in about a second and a 0.5 m step in x
    is flown without tilting (a vehicle with parallel rotors must tilt to accelerate sideways)."""
    p = with_type(load("demo_hexa_tilted_hover"), kind)
    (push, step) = p.scenario
    assert push.kind == "kick" and step.kind == "reference"
    r = nc.simulate(p)
    assert r.crash is None
    t, roll, pitch, pos = r.t, r.states[:, 6], r.states[:, 7], r.states[:, :3]
    held, home = math.radians(10.0), np.array([0.0, 0.0, 1.0])
    pushed = (t > push.t) & (t < step.t)
    off = np.abs(roll - held) > math.radians(0.05)
    away = np.abs(pos - home).max(axis=1) > 0.01
    assert (off | away)[pushed].any()  # the push moves it
    assert np.abs(roll[pushed] - held).max() < math.radians(1.0)
    assert np.abs(pos[pushed] - home).max() < 0.05
    assert not (off | away)[pushed & (t > push.t + 1.5)].any()  # back within 0.05 deg and 1 cm by 6.5 s
    stepping = t > step.t
    assert np.abs(roll[stepping] - held).max() < math.radians(0.002)  # the roll stays: no tilt to move
    assert np.abs(pitch[stepping]).max() < math.radians(0.002)
    assert np.abs(pos[stepping & (t > step.t + 2.6), 0] - 0.5).max() < 0.02 * 0.5  # within 2 % from 11.6 s
    np.testing.assert_allclose(pos[-1, 1:], home[1:], atol=0.01)  # y and z where they were
