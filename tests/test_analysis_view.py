"""What the Analysis tab draws (app/analysis_view.py), on loops whose answers are known by hand.

* damping and time constant of poles placed here (``s = -zeta wn +- j wn sqrt(1 - zeta^2)``),
  in the s-plane and mapped to the z-plane by ``z = exp(s h)``;
* the margins of ``L(s) = K / (s (s + 1) (s + 2))``: the phase crosses -180 deg at
  ``w = sqrt(2)`` where ``|L| = K / 6``, so the gain margin is ``6 / K``;
* the pole map's rows, the unit circle, the Bode plot's margin segments, the separation
  rule of sec. 4.3.2 and the channel labels.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import control
import numpy as np
import pytest

import nrotor_core as nc
from app import analysis_view as av
from app.uplot_data import send_data

PRESETS = __import__("pathlib").Path(__file__).resolve().parent.parent / "presets"


def channel(eigs, h=0.01, omega=None, response=None, stable=True):
    eigs = np.asarray(eigs, dtype=complex)
    return SimpleNamespace(eigenvalues=eigs, z_eigenvalues=np.exp(eigs * h), sample_time=h, stable=stable,
                           omega=np.zeros(0) if omega is None else omega,
                           loop_response=np.zeros(0, complex) if response is None else response)  # fmt: skip


def pair(zeta, wn):
    re, im = -zeta * wn, wn * math.sqrt(1.0 - zeta**2)
    return [complex(re, im), complex(re, -im)]


@pytest.mark.parametrize("in_z", [False, True])
def test_the_summary_gives_the_lowest_damping_and_the_fastest_time_constant(in_z):
    ch = channel([*pair(0.3, 10.0), *pair(0.8, 2.0), -50.0 + 0j])
    s = av.pole_summary(ch, in_z)
    assert s.damping == pytest.approx(0.3, rel=1e-6)
    assert s.fastest_s == pytest.approx(1.0 / 50.0, rel=1e-6)  # the real pole at -50 1/s decays fastest


def test_a_growing_pole_has_negative_damping_and_no_time_constant():
    s = av.pole_summary(channel([complex(0.5, 3.0), complex(0.5, -3.0)]), False)
    assert s.damping < 0 and s.fastest_s is None


def third_order(K, h=None):
    """``K / (s (s + 1) (s + 2))`` on a log grid: (omega, L)."""
    omega = np.logspace(-2, 2, 400)
    L = control.frequency_response(control.tf([K], [1.0, 3.0, 2.0, 0.0]), omega).complex
    return omega, np.asarray(L).ravel()


@pytest.mark.parametrize("K", [1.0, 2.0, 4.0])
def test_the_margins_of_a_third_order_loop(K):
    omega, L = third_order(K)
    m = av.margins(channel([-1.0], omega=omega, response=L))
    assert m.w_phase == pytest.approx(math.sqrt(2.0), rel=1e-3)
    assert m.gain_db == pytest.approx(20.0 * math.log10(6.0 / K), abs=0.02)
    # the gain crossover: |L(j w)| = 1, and the phase margin 180 deg + the phase there
    w = m.w_gain
    assert K / (w * math.sqrt(1 + w**2) * math.sqrt(4 + w**2)) == pytest.approx(1.0, rel=1e-3)
    phase = -90.0 - math.degrees(math.atan(w)) - math.degrees(math.atan(w / 2.0))
    assert m.phase_deg == pytest.approx(180.0 + phase, abs=0.05)


def test_the_bode_plot_draws_each_margin_at_its_crossover():
    omega, L = third_order(2.0)
    ch = channel([-1.0], omega=omega, response=L)
    m = av.margins(ch)
    mag, ph = av.bode(ch, m)
    assert np.all(np.diff(mag[0]) >= 0) and np.all(np.diff(ph[0]) >= 0)  # a log axis in order
    seg = np.isfinite(mag[3])
    assert np.all(mag[0][seg] == m.w_phase)
    assert sorted(mag[3][seg]) == pytest.approx([-m.gain_db, 0.0], abs=0.02)  # from |L| up to 0 dB
    seg = np.isfinite(ph[3])
    assert np.all(ph[0][seg] == m.w_gain)
    lo, hi = sorted(ph[3][seg])
    assert lo == pytest.approx(-180.0) and hi - lo == pytest.approx(m.phase_deg, abs=0.05)
    assert np.all(ph[2] == -180.0)
    # the curves themselves: |L| in dB and its phase at the plotted frequencies
    keep = np.isin(mag[0], omega)
    L_at = np.interp(mag[0][keep], omega, np.abs(L))
    np.testing.assert_allclose(mag[1][keep], 20 * np.log10(L_at), rtol=1e-6, atol=1e-9)


def test_the_pole_map_holds_each_pole_once_unjoined_and_the_unit_circle():
    ch = channel([*pair(0.5, 20.0), -5.0 + 0j])
    before = channel([*pair(0.5, 10.0), -2.0 + 0j])
    data = av.pole_map(ch, before, True)
    x = data[0]
    assert np.all(np.diff(x) >= 0)
    for col, want in ((1, ch.z_eigenvalues), (2, before.z_eigenvalues)):
        got = np.array([complex(a, b) for a, b in zip(x, data[col], strict=True) if np.isfinite(b)])
        np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(want), rtol=1e-12)
        finite = np.isfinite(data[col])
        assert not np.any(finite[1:] & finite[:-1])  # a gap row after each point: uPlot joins none
    for col in (3, 4):
        finite = np.isfinite(data[col])
        np.testing.assert_allclose(x[finite] ** 2 + data[col][finite] ** 2, 1.0, rtol=1e-12)
    # the s-plane: the poles themselves and the line Re = 0
    s = av.pole_map(ch, None, False)
    got = np.array([complex(a, b) for a, b in zip(s[0], s[1], strict=True) if np.isfinite(b)])
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(ch.eigenvalues), rtol=1e-12)
    assert np.all(s[0][np.isfinite(s[3])] == 0.0)


def test_square_ranges_keep_a_circle_round():
    (x0, x1), (y0, y1) = av.square_ranges(av.pole_map(channel([-1.0 + 0j]), None, True))
    assert x1 - x0 == pytest.approx(y1 - y0) and x0 < -1 and x1 > 1 and y0 < -1 and y1 > 1


def fake_result(inner, outer):
    return SimpleNamespace(separation_ratio=inner / outer, separation_inner=inner, separation_inner_from="roll_rate",
                           separation_outer=outer, separation_outer_from="x")  # fmt: skip


def test_the_separation_rule_of_sec_4_3_2_warns_below_5():
    text, broken = av.separation(fake_result(40.0, 10.0))
    assert broken and "Separation broken" in text and "5-10 times" in text
    text, broken = av.separation(fake_result(60.0, 10.0))
    assert not broken and "Separation broken" not in text
    assert "x (heading frame)" in text and "roll rate" in text


def test_x_and_y_say_they_act_in_the_heading_frame():
    assert av.channel_label("x") == "x (heading frame)" and av.channel_label("y") == "y (heading frame)"
    assert av.channel_label("z") == "z" and av.channel_label("pitch_rate") == "pitch rate"
    for name in av.CHANNELS:
        assert av.channel_of_label(av.channel_label(name)) == name
    with pytest.raises(ValueError, match="no channel is labelled"):
        av.channel_of_label("w")


def test_a_continuous_rate_makes_its_channels_continuous():
    cf = nc.load_preset(PRESETS / "crazyflie2.yaml")
    assert av.discrete(cf, "x") and av.discrete(cf, "roll_rate")
    data = cf.to_dict()
    data["controller"]["inner_rate_hz"] = "continuous"
    p = nc.preset_from_dict(data)
    assert av.discrete(p, "x") and not av.discrete(p, "roll_rate")


def test_chart_data_goes_out_as_float32():
    sent = []
    chart = SimpleNamespace(_impl=SimpleNamespace(props=SimpleNamespace(data=None), removed=False),
                            _queue_update=lambda name, value: sent.append((name, value)))  # fmt: skip
    send_data(chart, (np.arange(3.0), np.array([0.1, np.nan, 2.0])))
    ((name, value),) = sent
    assert name == "data" and all(a.dtype == np.float32 for a in value)
    np.testing.assert_array_equal(value[1], np.array([0.1, np.nan, 2.0], dtype=np.float32))
    assert chart._impl.props.data is value
    chart._impl.removed = True
    with pytest.raises(RuntimeError, match="removed"):
        send_data(chart, (np.arange(3.0),))


def test_rounding_noise_is_drawn_as_zero():
    """Issue 11: a vehicle that holds roll and pitch level has angles of 1e-14 deg of rounding noise;
    the chart drew them full height with axis labels '-0, 0, 0, 0'. What is sent is rounded to 1e-9."""
    sent = []
    chart = SimpleNamespace(_impl=SimpleNamespace(props=SimpleNamespace(data=None), removed=False),
                            _queue_update=lambda name, value: sent.append(value))  # fmt: skip
    noise = np.array([1e-14, -3e-15, 7e-16, np.nan])
    send_data(chart, (np.arange(4.0), noise, np.array([2e-9, 0.004, -1.5, 1e4])))
    (data,) = sent
    assert np.array_equal(data[1][:3], [0.0, 0.0, 0.0]) and not np.signbit(data[1][:3]).any()  # no "-0"
    assert np.isnan(data[1][3])  # a gap stays a gap
    np.testing.assert_allclose(data[2], [2e-9, 0.004, -1.5, 1e4], rtol=1e-6)  # what is not noise is kept


def test_the_summary_line_has_the_margins_python_control_reads_off_the_loop_response():
    cf = nc.load_preset(PRESETS / "crazyflie2.yaml")
    result = nc.analyse(cf)
    for name, ch in result.channels.items():
        m = av.margins(ch)
        line = av.summary_line(name, ch, av.discrete(cf, name))
        assert line.startswith(av.channel_label(name) + ": stable")
        assert f"PM {m.phase_deg:.3g}°" in line
        assert (f"GM {m.gain_db:.3g} dB" in line) if m.gain_db is not None else ("GM –" in line)


def test_a_negative_gain_margin_says_a_lower_gain_destabilises():
    """L = 2 / (s - 1): stable in closed loop (the pole at -1), its phase crosses -180 deg at
    omega = 0 where |L| = 2, so python-control's gain margin is 1/2 (-6 dB): half the gain puts
    the closed-loop pole at s = 0, less makes it unstable. The note says so; a positive margin
    needs no note."""
    L = control.tf([2.0], [1.0, -1.0])
    gm = control.stability_margins(L)[0]
    db = 20.0 * np.log10(gm)
    assert db < 0.0 and "lower destabilises" in av.margin_note(db) and f"{-db:.3g} dB" in av.margin_note(db)
    for factor, stable in ((0.9, False), (1.1, True)):  # the gain scaled around the margin
        poles = control.poles(control.feedback(factor * gm * L, 1))
        assert (np.max(np.real(poles)) < 0) == stable
    assert av.margin_note(6.0) == "" and av.margin_note(None) == ""


def test_the_margins_nc_analyse_read_are_those_python_control_reads_off_the_response():
    """The tab takes the margins and crossovers ``nc.analyse`` computed (``ch.crossovers``) instead
    of reading them off the same response a second time: both ways give the same numbers."""
    from dataclasses import replace

    for preset in ("crazyflie2.yaml", "hexa_x.yaml"):
        result = nc.analyse(nc.load_preset(PRESETS / preset))
        for name, ch in result.channels.items():
            assert ch.crossovers is not None, name
            kept, again = av.margins(ch), av.margins(replace(ch, crossovers=None))
            for a, b in zip(dataclasses.astuple(kept), dataclasses.astuple(again), strict=True):
                assert (a is None) == (b is None), (preset, name, kept, again)
                if a is not None:
                    assert a == pytest.approx(b, rel=1e-9, abs=1e-9), (preset, name, kept, again)
