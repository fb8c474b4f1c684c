"""``nrotor``: inspect presets from the command line.

Human-readable tables by default, ``--json`` for scripts (strict JSON: a value
that is not finite is written as null and listed under ``non_finite``). Exit
status 0 on success, 2 on bad input (one line on stderr, no traceback).

Every line printed goes through :func:`nrotor_core.errors.escape_text`, so a
preset name, key or file name with control characters prints as one visible
line. ``PRESET`` is resolved by :func:`nrotor_core.userpresets.resolve_preset`:
a file, or the name of a shipped or saved preset.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import re
import sys
from pathlib import Path

import numpy as np

from . import actuators, dynamics, exercises, linearisation, presets, sweep_cli
from .analysis import analyse
from .errors import NRotorError, PresetError, SingularityError, escape_text
from .explore import explore_allocation, explore_rotation, figure_2_8_letters
from .simulation import simulate, simulate_euler_replay
from .trim import single_failure_report, torque_ranges, trim
from .userpresets import resolve_preset
from .validation import Limit, check_number, check_vector

EXIT_OK, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 2, 1


# ------------------------------------------------------------------ output
def _fmt(v) -> str:
    if isinstance(v, str):
        return escape_text(v)
    if v is None:
        return "-"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    return f"{v + 0.0:.6g}"  # + 0.0 prints -0.0 as 0


def _table(headers, rows) -> str:
    cells = [[str(h) for h in headers]] + [[_fmt(v) for v in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=False)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _matrix(M, row_names, col_names) -> str:
    return _table([""] + list(col_names), [[r] + list(map(float, row)) for r, row in zip(row_names, M, strict=False)])


def _strict(value, where: str, found: list):
    """``value`` as plain JSON data; a non-finite number becomes None and its field goes to ``found``."""
    if isinstance(value, dict):
        return {str(k): _strict(v, f"{where}.{k}" if where else str(k), found) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_strict(v, f"{where}[{i}]", found) for i, v in enumerate(value)]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        if math.isfinite(value):
            return float(value)
        found.append({"field": where, "value": str(float(value))})
        return None
    return value


def json_text(payload: dict) -> str:
    """``payload`` as strict JSON (RFC 8259: no NaN, no Infinity).

    A value that is not finite (a diverged flight) is written as ``null``, and a
    key ``non_finite`` lists each such field with what it was (``"nan"``,
    ``"inf"``, ``"-inf"``); output without one has no such key.
    """
    found: list = []
    data = _strict(payload, "", found)
    if found:
        data["non_finite"] = found
    return json.dumps(data, allow_nan=False)


def _emit(args, payload: dict, lines) -> None:
    """``--json``: the payload; else the lines, each escaped to one printable line."""
    if isinstance(lines, str):
        lines = [lines]
    text = "\n".join(escape_text(line) for block in lines for line in str(block).split("\n"))
    print(json_text(payload) if args.json else text)


def _load(args, **kwargs):
    """The preset named on the command line (a file, or a shipped or saved preset's name)."""
    return presets.load_preset(resolve_preset(args.preset), **kwargs)


def _rotor_names(n):
    return [f"f{i + 1}" for i in range(n)]


# ---------------------------------------------------------------- commands
def cmd_validate(args):
    p = _load(args)
    v = p.vehicle
    _emit(
        args,
        {"valid": True, "name": p.name, "rotors": v.n_rotors, "mass": v.mass},
        f"{escape_text(args.preset)}: valid ({escape_text(p.name)}: {v.n_rotors} rotors, {v.mass:g} kg)",
    )


def cmd_layout(args):
    # a layout that cannot hover or actuate every torque is what this command explains
    v = _load(args, flyable=False).vehicle
    rep = actuators.actuation_report(v)
    ranges = torque_ranges(v)
    failures = single_failure_report(v)
    try:
        t = trim(v)
        trim_info = {"thrusts": t.thrusts.tolist(), "margin": t.margin}
        trim_text = f"trim margin: {t.margin:.6g} N (rotors at it: {', '.join(str(i + 1) for i in t.limiting)})"
    except NRotorError as err:
        trim_info = {"error": str(err)}
        trim_text = f"trim: impossible: {err}"
    letters = figure_2_8_letters(v)
    wrench = {
        "tilted": rep.tilted,
        "M_wrench": rep.wrench_matrix.tolist(),
        "wrench_rank": rep.wrench_rank,
        "fully_actuated": rep.fully_actuated,
        "wrench_condition_number": _finite_or_none(rep.wrench_condition_number),
        "wrench_scaled_condition_number": _finite_or_none(rep.wrench_scaled_condition_number),
        "wrench_missing_actuation": list(rep.wrench_missing),
        "directions": v.directions.tolist(),
    }
    payload = {
        "M_layout": rep.matrix.tolist(),
        "rank": rep.rank,
        "condition_number": rep.condition_number if np.isfinite(rep.condition_number) else None,
        "scaled_condition_number": rep.scaled_condition_number if np.isfinite(rep.scaled_condition_number) else None,
        "arm_length": rep.arm_length,
        "missing_actuation": list(rep.missing),
        "trim": trim_info,
        "authority": {k: {"min": a, "max": b} for k, (a, b) in ranges.items()},
        "single_failure": [
            {"rotor": c.rotor + 1, "can_hover": c.can_hover, "margin": c.margin,
             "full_actuation": c.full_actuation, "reason": c.reason}
            for c in failures
        ],
    }  # fmt: skip
    payload.update(wrench)
    if letters is not None:
        payload["figure_2_8"] = letters
    text = _layout_matrix_text(v, rep) + [
        trim_text,
        "",
        "torque authority at hover (each torque alone, f_total = m g, others zero) [N m]:",
        _table(["torque", "min", "max"], [[k, a, b] for k, (a, b) in ranges.items()]),
        "",
        "single-rotor failure (discussion 2.6.2 b iii):",
        _table(
            ["rotor", "can hover", "margin [N]", "full actuation", "why not"],
            [[c.rotor + 1, c.can_hover, c.margin, c.full_actuation, c.reason or ""] for c in failures],
        ),
    ]
    if letters is not None:
        text += ["", *_figure_2_8_text(letters)]
    _emit(args, payload, "\n".join(text))


def _finite_or_none(v):
    return v if np.isfinite(v) else None


def _layout_matrix_text(v, rep) -> list[str]:
    """``nrotor layout``'s matrix, rank and condition lines: ``M_layout`` (eq. 2.17) for rotors along
    ``z^(B)``, ``M_wrench`` (6 x N) with the thrust directions for tilted ones."""
    conditions = (f"(rows in N and N m, so it changes with the size); scaled: {{}} (torques over the arm length "
                  f"L = {rep.arm_length:.4g} m: the layout's shape alone)")  # fmt: skip
    if not rep.tilted:
        return [
            "M_layout (eq. 2.17), columns = rotors, positions relative to the CoG:",
            _matrix(rep.matrix, actuators.ACTUATORS, _rotor_names(v.n_rotors)),
            "",
            f"rank: {rep.rank} of 4" + ("" if rep.full_rank else " -- cannot actuate independently:"),
            *[f"  - {m}" for m in rep.missing],
            f"condition number: {_fmt(rep.condition_number)} " + conditions.format(_fmt(rep.scaled_condition_number)),
            f"thrust directions: every rotor along z^(B) (sec. 2.1 ii), so no thrust combination gives a sideways "
            f"force (M_wrench, force and torque, 6 x {v.n_rotors}: rank {rep.wrench_rank} of 6)",
        ]
    tilts = [[i + 1, *r.direction, np.degrees(r.tilt)] for i, r in enumerate(v.rotors)]
    six = ("every body force and torque can be set independently: it can hover in place at a tilted attitude "
           "(a controller whose model has rank 6 flies the full-wrench mode)")  # fmt: skip
    return [
        "thrust directions d_i (unit vectors, body frame; the script's rotors: 0 0 1):",
        _table(["rotor", "d_x", "d_y", "d_z", "tilt [deg]"], tilts),
        "",
        "M_wrench (6 x N, rotors tilted: eq. 2.4 and 2.8 with thrust f_i d_i at (x_i, y_i) and drag torque "
        "c_i f_i d_i), columns = rotors, positions relative to the CoG:",
        _matrix(rep.wrench_matrix, actuators.WRENCH, _rotor_names(v.n_rotors)),
        "",
        f"rank: {rep.wrench_rank} of 6" + (f": {six}" if rep.fully_actuated else " -- cannot actuate independently:"),
        *[f"  - {m}" for m in rep.wrench_missing],
        f"condition number: {_fmt(rep.wrench_condition_number)} "
        + conditions.format(_fmt(rep.wrench_scaled_condition_number)),
        f"M_layout (rows f_z, tau_x, tau_y, tau_z of M_wrench: the cascade's actuators): rank {rep.rank} of 4"
        + ("" if rep.full_rank else ": " + "; ".join(rep.missing)),
    ]


def _figure_2_8_text(letters: dict) -> list[str]:
    """The positions a preset chose for Figure 2.8's open letters a-d, as lines."""
    mouth = letters["mouth"]
    lines = [
        "Figure 2.8 (discussion 2.6.2 b) leaves a, b, c and d open; this preset chose "
        f"a = {letters['a']:.4g} m, b = {letters['b']:.4g} m and (c, d) per rotor (positions about the geometric "
        "centre):",
        _table(["#", "x letter", "x [m]", "y letter", "y [m]"],
               [[r["rotor"], r["x_letter"], r["x"], r["y_letter"], r["y"]] for r in letters["rotors"]]),
    ]  # fmt: skip
    if mouth is not None:
        lines.append(f"rotors 3-7 on an arc of radius {mouth['radius']:.3g} m from {mouth['from_deg']:.3g} to "
                     f"{mouth['to_deg']:.3g} deg (the smiley's mouth)")  # fmt: skip
    return lines


def cmd_trim(args):
    v = _load(args).vehicle
    t = trim(v)
    payload = {"thrusts": t.thrusts.tolist(), "margin": t.margin, "commands": t.commands.tolist(),
               "limiting_rotors": [i + 1 for i in t.limiting]}  # fmt: skip
    eq = ("eq. 4.1 with the six rows of M_wrench: [0, 0, m g, 0, 0, 0], no sideways force; the thrusts add up to "
          f"{t.thrusts.sum():.6g} N, their part along z^(B) to m g" if v.tilted else "eq. 4.1")  # fmt: skip
    text = [
        f"equilibrium thrusts ({eq}), m g = {v.weight:.6g} N:",
        _table(
            ["rotor", "thrust [N]", "command [N]", "min [N]", "max [N]", "efficiency"],
            [
                [i + 1, t.thrusts[i], t.commands[i], r.thrust_min, r.thrust_max, r.efficiency]
                for i, r in enumerate(v.rotors)
            ],
        ),
        f"margin to the nearest thrust limit: {t.margin:.6g} N (rotors {', '.join(str(i + 1) for i in t.limiting)})",
    ]
    _emit(args, payload, "\n".join(text))


_MODELS = {
    "thrusts": lambda v, yaw: linearisation.hover_model(v, yaw),
    "actuators": lambda v, yaw: linearisation.actuator_model(v, yaw),
    "outer": lambda v, yaw: linearisation.outer_model(v, yaw),
    "inner": lambda v, yaw: linearisation.inner_model(v),
    "wrench": lambda v, yaw: linearisation.wrench_model(v, yaw),
}
_MODEL_EQ = {"thrusts": "eq. 4.8 / A.25", "actuators": "eq. A.26", "outer": "eq. 4.10", "inner": "eq. 4.11",
             "wrench": "eq. A.26 with the six body-frame force and torque components as inputs"}  # fmt: skip


#: what a number given on the command line may be: finite, and small enough that the equations it
#: enters stay finite (an angle of 1e308 rad prints as inf deg, a thrust of 1e308 N overflows eq. 2.15)
ARGUMENT = Limit(-1e6, 1e6, "")


def cmd_linearize(args):
    v = _load(args).vehicle
    args.yaw = check_number(args.yaw, "--yaw", ARGUMENT)
    lm = _MODELS[args.model](v, args.yaw)
    payload = {"A": lm.A.tolist(), "B": lm.B.tolist(), "states": list(lm.states), "inputs": list(lm.inputs)}
    text = [
        f"linearisation about hover at yaw {args.yaw:g} rad ({_MODEL_EQ[args.model]}):",
        "A =",
        _matrix(lm.A, lm.states, lm.states),
        "",
        "B =",
        _matrix(lm.B, lm.states, lm.inputs),
    ]
    _emit(args, payload, "\n".join(text))


#: A derivative smaller than this many units in the last place of the sum of its terms'
#: magnitudes is zero to rounding (eq. 2.15 adds a few dozen products per component).
ROUNDING_ULPS = 64


def rounding_resolution(func, state, thrusts) -> np.ndarray:
    """Per component of ``func(state, thrusts)``, the size below which it is zero to rounding.

    ``ROUNDING_ULPS * eps * sum_j |z_j d func / d z_j|`` over the inputs ``z`` (state
    and thrusts): each term is one input's first-order contribution, so the sum is the
    magnitude of the terms the component adds up (for a torque ``sum_i c_i f_i / J`` it
    is ``sum_i |c_i f_i| / J`` exactly). Central differences with a relative step of
    1e-6; a zero input contributes nothing.
    """
    z = np.concatenate([np.asarray(state, float), np.asarray(thrusts, float)])
    n = len(state)
    scale = np.zeros_like(np.asarray(func(z[:n], z[n:]), float))
    h = 1e-6
    for j in np.flatnonzero(z):
        up, down = z.copy(), z.copy()
        up[j] *= 1.0 + h
        down[j] *= 1.0 - h
        try:
            scale += np.abs(func(up[:n], up[n:]) - func(down[:n], down[n:])) / (2.0 * h)
        except SingularityError:  # a step onto pitch = +-90 deg: this input's terms unknown
            scale += np.inf
    return ROUNDING_ULPS * np.finfo(float).eps * scale


def cmd_eom(args):
    v = _load(args).vehicle
    if len(args.thrusts) != v.n_rotors:
        raise PresetError(f"needs {v.n_rotors} values, one per rotor, got {len(args.thrusts)}", "--thrusts")
    args.state = list(check_vector(args.state, "--state", 12, ARGUMENT))
    args.thrusts = [check_number(f, f"--thrusts (rotor {i + 1})", ARGUMENT) for i, f in enumerate(args.thrusts)]
    d = dynamics.state_derivative(v, args.state, args.thrusts)
    if not np.all(np.isfinite(d)):
        raise PresetError("the state derivative of eq. 2.15 is not finite at this state and these thrusts "
                          "(the numbers overflow): give smaller ones", "--state")  # fmt: skip
    resolution = rounding_resolution(lambda s, f: dynamics.state_derivative(v, s, f), args.state, args.thrusts)
    resolution = np.where(np.isfinite(resolution), resolution, 0.0)  # unknown: round nothing
    rounded = (np.abs(d) <= resolution) & (d != 0.0)
    d = np.where(rounded, 0.0, d)
    names = [f"d({n})/dt" for n in dynamics.STATE_NAMES]
    text = ["state derivative (eq. 2.15):", _table(["", "value"], zip(names, d, strict=False))]
    if rounded.any():
        text.append(f"(shown as 0: {', '.join(n for n, r in zip(names, rounded, strict=False) if r)}, zero to rounding: below "
                    f"{ROUNDING_ULPS} eps x the magnitude of the terms they sum)")  # fmt: skip
    _emit(args, {"state_dot": d.tolist(), "resolution": resolution.tolist()}, text)


def _euler_replay(p, args):
    """The flight recorded at every step and its Euler-angle replay (``--euler-replay``, 2.6.3 f)."""
    return simulate_euler_replay(p, args.duration)


def cmd_simulate(args):
    p = _load(args)
    replay = None
    if args.euler_replay:
        result, replay = _euler_replay(p, args)
    else:
        result = simulate(p, args.duration)
    replay_out = None
    if args.out:
        try:
            result.to_csv(args.out)
            if replay is not None:  # beside it: run.csv -> run_euler_replay.csv
                out = Path(args.out)
                replay_out = str(out.with_name(f"{out.stem}_euler_replay{out.suffix or '.csv'}"))
                replay.to_csv(replay_out)
        except OSError as err:
            raise PresetError(f"cannot write {args.out}: {err.strerror}", "--out") from None
    crash = result.crash
    payload = {
        "preset": p.name,
        "duration": float(result.t[-1]) if len(result.t) else 0.0,
        "crashed": crash is not None,
        "crash": None if crash is None else {"time": crash.time, "reason": crash.reason},
        "metrics": result.metrics(),
        "events": [{"time": t, "event": text} for t, text in result.events],
        "estimation": {
            "rms": result.estimation_metrics(),
            "estimators": {"attitude": p.estimation.attitude.estimator, "position": p.estimation.position.estimator},
        },
    }
    if len(result.t):
        end = result.states[-1]
        payload["final"] = {"time": float(result.t[-1]), "position": end[0:3].tolist(),
                            "speed": float(np.linalg.norm(end[3:6])), "attitude_deg": np.degrees(end[6:9]).tolist()}  # fmt: skip
    rows = []
    for ch, m in payload["metrics"].items():
        rows.append([ch, m.get("rise_time"), m.get("overshoot_percent"), m.get("settling_time"),
                     m.get("steady_state_error"), m["rms_error"]])  # fmt: skip
    crash_text = f"at t = {crash.time:.3f} s: {escape_text(crash.reason)}" if crash else ""
    text = [
        f"{escape_text(p.name)}: {payload['duration']:.3f} s simulated with {p.controller.type.upper()}"
        + (f" -- CRASH {crash_text}" if crash else ""),
        _table(["channel", "rise [s]", "overshoot [%]", "settling 2% [s]", "steady err", "rms err"], rows),
    ]
    if "final" in payload:
        f = payload["final"]
        pos = ", ".join(f"{round(v, 4) + 0.0:.4f}" for v in f["position"])
        roll, pitch, yaw = (round(a, 2) + 0.0 for a in f["attitude_deg"])
        text.append(f"at the end (t = {f['time']:.3f} s): position ({pos}) m, speed {round(f['speed'], 4) + 0.0:.4f} m/s, "
                    f"roll {roll:.2f} deg, pitch {pitch:.2f} deg, yaw {yaw:.2f} deg")  # fmt: skip
    for ch, m in payload["metrics"].items():
        if m.get("wrapped"):
            what = (
                "the same heading: nothing to turn, so no rise, overshoot or settling"
                if m["step_size"] == 0.0
                else f"a turn of {m['step_size']:+.3g} rad the short way round, which the metrics measure"
            )
            text.append(f"{ch}: the reference jumped by {m['reference_step_size']:+.3g} rad, {what}")  # fmt: skip
    if not p.estimation.ideal:
        e = payload["estimation"]["rms"]
        text.append(f"estimation ({p.estimation.attitude.estimator} attitude, {p.estimation.position.estimator} "
                    f"position), RMS error: position {e['position']:.3g} m, velocity {e['velocity']:.3g} m/s, "
                    f"attitude {e['attitude']:.3g} rad, Euler rates {e['euler_rates']:.3g} rad/s")  # fmt: skip
    text += [f"t = {t:.3f} s: {escape_text(what)}" for t, what in result.events]
    if replay is not None:
        k = replay.parted_index
        payload["euler_replay"] = {
            "parted_at": replay.parted_at,
            "flight_pitch_at_parting_deg": None if k is None else math.degrees(result.states[k, 7]),
            "replay_pitch_at_parting_deg": None if k is None else math.degrees(replay.states[k, 7]),
            "attitude_error_at_parting_deg": None if k is None else math.degrees(replay.attitude_error[k]),
            "stopped_at": replay.stopped_at,
            "reason": replay.reason,
            "max_euler_rate": replay.max_euler_rate,
            "summary": replay.summary(result.states),
        }
        text.append("Euler-angle replay (eq. 2.15 integrated with RK4 on [p, p_dot, psi, psi_dot], fed this "
                    "quaternion flight's produced thrusts and kicks, discussion 2.6.3 f): "
                    + replay.summary(result.states))  # fmt: skip
    if args.out:
        text.append(f"wrote {escape_text(args.out)}")
    if replay_out is not None:
        payload["euler_replay"]["csv"] = replay_out
        text.append(f"wrote the Euler-angle replay to {escape_text(replay_out)}")
    _emit(args, payload, text)
    if crash and not args.json:
        print(f"nrotor simulate: crash {crash_text}", file=sys.stderr)


def _db(v) -> str:
    return "-" if v is None else f"{v:+.3g}"


def cmd_analyse(args):
    p = _load(args)
    a = analyse(p)
    payload = a.to_dict()
    rows, notes = [], []
    for name, ch in a.channels.items():
        eig = ", ".join(f"{e.real:.3g}{e.imag:+.3g}j" if abs(e.imag) > 1e-9 else f"{e.real:.3g}"
                        for e in ch.eigenvalues)  # fmt: skip
        gm = _db(ch.gain_margin_db) + (" (cond.)" if ch.conditionally_stable else "")
        rows.append([name, ch.stable, gm, ch.phase_margin_deg, eig])
        if ch.conditionally_stable:
            notes.append(f"{name}: conditionally stable: gain margin {ch.gain_margin_db:.3g} dB is a gain-reduction "
                         f"margin: the loop tolerates a gain reduction by up to {-ch.gain_margin_db:.3g} dB "
                         f"(to {ch.gain_margin:.3g} x), and goes unstable if its gain drops further")  # fmt: skip
    lag = f", motor lag {a.motor_time_constant:g} s" if a.motor_time_constant > 0 else ", no motor lag"
    fast = "the motors' pole 1/tau" if a.separation_inner_from == "motors" else a.separation_inner_from
    separation = (f" (slowest inner pole {a.separation_inner:.3g} 1/s: {fast}; fastest outer pole "
                  f"{a.separation_outer:.3g} 1/s: {a.separation_outer_from}, inner loop ideal)"
                  if a.separation_inner_from and a.separation_outer_from else "")  # fmt: skip
    text = [
        f"{escape_text(p.name)}: {p.controller.type.upper()}, outer {a.outer_rate_hz:g} Hz, inner {a.inner_rate_hz:g} Hz"
        + lag,
        f"full sampled loop: {'stable' if a.stable else 'UNSTABLE'} (spectral radius {a.spectral_radius:.4f})",
        f"inner/outer separation ratio: {a.separation_ratio:.3g}{separation}"
        + ("  -- WARNING: below 5, the cascade assumption of sec. 4.3.2 is weak" if a.separation_warning else ""),
        "channels as flown: x, y and yaw around their inner loop and the motors, z through the motors, "
        "the rate axes with the motors",
        _table(["channel", "stable", "gain margin [dB]", "phase margin [deg]", "eigenvalues [1/s]"], rows),
        "gain margin: how much the loop gain (loop broken at the channel's input) may change before the loop "
        "goes unstable; above 0 dB an increase, below 0 dB a reduction (cond. = conditionally stable); "
        "'-': the phase never crosses -180 deg, no gain limit found",
        *notes,
        *([a.note] if a.note else []),
    ]
    _emit(args, payload, text)


# --------------------------------------------------------------- explorers
_FRAME_AXES = {f: [f"{a}^({f})" for a in "xyz"] for f in ("I", "A1", "A2", "B", "B'")}
#: matrix entries of the rotations explorer below this print as 0 (cos(pi / 2) is 6e-17 in floating point)
ROTATION_ROUNDING = 1e-12


def _rotation_matrix_text(title: str, M, rows: str, cols: str) -> list[str]:
    """A frame transformation ``(rows)R(cols)``: rows are coordinates in ``rows``, columns in ``cols``."""
    M = np.where(np.abs(M) < ROTATION_ROUNDING, 0.0, M)
    return [title, _matrix(M, _FRAME_AXES[rows], _FRAME_AXES[cols]), ""]


def _angle(value: float, deg: bool, name: str) -> float:
    value = check_number(value, f"--{name}", ARGUMENT)
    return math.radians(value) if deg else value


def cmd_rotation(args):
    r = explore_rotation(*(_angle(getattr(args, k), args.deg, k) for k in ("roll", "pitch", "yaw")))
    payload = r.to_dict()
    payload["angles_deg"] = {k: math.degrees(payload["angles"][k]) for k in ("roll", "pitch", "yaw")}
    deg = payload["angles_deg"]
    rates = ["roll_dot", "pitch_dot", "yaw_dot"]
    text = [
        f"roll {deg['roll']:.6g} deg, pitch {deg['pitch']:.6g} deg, yaw {deg['yaw']:.6g} deg "
        f"({r.roll:.6g}, {r.pitch:.6g}, {r.yaw:.6g} rad), intrinsic (z, y', x'') Euler angles (sec. 2.3.1)",
        "",
        *_rotation_matrix_text("(A1)R(I): yaw about z^(I) (eq. 2.1), I coordinates to A1's:", r.R_yaw, "A1", "I"),
        *_rotation_matrix_text("(A2)R(A1): pitch about y^(A1) (Figure 2.6):", r.R_pitch, "A2", "A1"),
        *_rotation_matrix_text("(B)R(A2): roll about x^(A2) (Figure 2.6):", r.R_roll, "B", "A2"),
        *_rotation_matrix_text("(B)R(I) = (B)R(A2) (A2)R(A1) (A1)R(I), yaw first (eq. 2.2):", r.B_R_I, "B", "I"),
        *_rotation_matrix_text("(I)R(B) = (B)R(I)^T, body to inertial (eq. 2.3):", r.I_R_B, "I", "B"),
        *_rotation_matrix_text("the other order, (A1)R(I) (A2)R(A1) (B)R(A2): roll first, the intrinsic "
                               "(x, y', z'') angles of sec. 2.3.3, to another body frame B':", r.B_R_I_other, "B'", "I"),
        *_rotation_matrix_text("difference, (B)R(I) minus (B')R(I) (2.6.3 b):", r.difference, "B", "I"),
        "T(psi), omega = T psi_dot (eq. 2.10, 2.11); det T = cos(pitch) = "
        + (f"{r.det_T:.6g}:" if abs(r.det_T) >= ROTATION_ROUNDING else "0 (to rounding):"),
        _matrix(np.where(np.abs(r.T) < ROTATION_ROUNDING, 0.0, r.T), ["omega_x", "omega_y", "omega_z"], rates),
        "",
    ]  # fmt: skip
    if r.T_inv is not None:
        text += ["T^-1(psi), psi_dot = T^-1 omega (eq. 2.13):",
                 _matrix(np.where(np.abs(r.T_inv) < ROTATION_ROUNDING, 0.0, r.T_inv), rates,
                         ["omega_x", "omega_y", "omega_z"]), ""]  # fmt: skip
    else:
        text += [f"T^-1(psi) does not exist: {r.T_inv_reason}", ""]
    text.append("frames (Figure 2.6): each frame's axes in inertial coordinates, one column per axis:")
    for name in ("A1", "A2", "B"):
        text += _rotation_matrix_text(f"{name}:", r.frames[name], "I", name)[:2]
    text += ["", *r.notes, f"(matrix entries below {ROTATION_ROUNDING:g} print as 0; --json has them as computed)"]
    _emit(args, payload, text)


def cmd_allocate(args):
    p = _load(args, flyable=False)  # a layout that cannot hover is what this command explains
    v = p.vehicle
    if args.wrench is not None:
        args.wrench = list(check_vector(args.wrench, "--wrench", len(args.wrench), ARGUMENT))
    r = explore_allocation(v, args.wrench)
    payload = {"preset": p.name, **r.to_dict()}
    hover = args.wrench is None
    names = r.actuators
    six = len(names) == 6
    mname = "M_wrench" if six else "M_layout"
    wrench = ", ".join(f"{a} {x:.4g}" for a, x in zip(names, r.wrench, strict=True))
    solutions = (f"the solutions form a {r.null_dimension}-dimensional set: any one plus a combination of the "
                 f"null space of {mname} (basis below)" if r.null_dimension else "at most one solution (no null space)")  # fmt: skip
    text = [
        f"{escape_text(p.name)}: thrusts f with " + (
            "M_wrench f = w (tilted rotors: eq. 2.4 and 2.8 with each thrust along its rotor's direction)"
            if six else "M_layout f = w (eq. 2.17)") + f", w = [{wrench}] [N, N m]"
        + (" (hover, eq. 4.1)" if hover else ""),
        f"rank {r.rank} of {len(names)}, {r.n_rotors} rotors: {solutions}",
        f"within the thrust limits: {'yes' if r.feasible else 'NO SOLUTION'}"
        + (f" (max margin {r.margin:.4g} N, rotors at it: {', '.join(map(str, r.limiting_rotors))})"
           if r.feasible else ""),
    ]  # fmt: skip
    headers = ["#", "min [N]", "max [N]", "pseudo-inverse [N]"]
    columns = [r.lower, r.upper, r.pseudo_inverse]
    if r.feasible:
        headers += ["max margin [N]", "lowest [N]", "highest [N]"]
        columns += [r.max_margin, r.thrust_range[:, 0], r.thrust_range[:, 1]]
    else:
        headers.append("nearest [N]")
        columns.append(r.nearest)
    if r.closed_form is not None:
        headers.append("closed form [N]")
        columns.append(r.closed_form)
    text.append(_table(headers, [[i + 1, *(c[i] for c in columns)] for i in range(r.n_rotors)]))
    if r.feasible:
        text.append("lowest / highest: each rotor's range over every solution within the limits (linear programmes)")
    if r.pseudo_inverse_violations:
        text.append("the pseudo-inverse M^+ w (least norm) breaks the limits (sec. 4.3.1): "
                    + "; ".join(x.text() for x in r.pseudo_inverse_violations))  # fmt: skip
    else:
        text.append("the pseudo-inverse M^+ w (least norm) is within the limits")
    if not r.feasible:
        text += [
            f"no solution: {r.reason}",
            "nearest attainable actuation (least squares within the limits, torques over the arm length "
            f"{r.arm_length:.4g} m):",
            _table(["actuator", "wanted", "attainable", "short by"],
                   [[a, r.wrench[k], r.attainable[k], r.shortfall[k]] for k, a in enumerate(names)]),
        ]  # fmt: skip
    if r.null_dimension:
        text += [f"null space of {mname} (orthonormal columns: thrust changes that change no actuator):",
                 _matrix(r.null_basis, _rotor_names(r.n_rotors), [f"n{k + 1}" for k in range(r.null_dimension)])]  # fmt: skip
    if r.closed_form_inverse is not None:
        text += [
            "symmetric quad (rows of M_layout orthogonal, 2.6.5 c): f_i = f_total / 4 + y_i tau_x / sum y^2 "
            "- x_i tau_y / sum x^2 + c_i tau_z / sum c^2, i.e. M_layout^-1 =",
            _matrix(r.closed_form_inverse, _rotor_names(r.n_rotors), actuators.ACTUATORS),
        ]
    _emit(args, payload, text)


# --------------------------------------------------------------- exercises
EXIT_CHECK_FAILED = 1
#: how long ``nrotor exercise check`` lets a student's file run [s]
CHECK_TIMEOUT = 120.0
EXERCISE_KINDS = ("eom", "controller")
EXERCISE_VARIANTS = (*exercises.EOM_VARIANTS, *exercises.CONTROLLER_ARCHITECTURES)


def _exercise_preset(args):
    """The PRESET of an exercise command as a Preset; without one the exercises' default (the Crazyflie)."""
    return presets.load_preset(resolve_preset(args.preset or exercises.params.DEFAULT_PRESET))


def cmd_exercise_new(args):
    preset = _exercise_preset(args)
    path = Path(args.output or exercises.default_filename(args.kind, args.variant))
    exercises.new_exercise(args.kind, path, preset, variant=args.variant, overwrite=args.force)
    variant = args.variant or ("all-in-one" if args.kind == "eom" else "cascade")
    name = preset.name
    payload = {"kind": args.kind, "variant": variant, "path": str(path), "preset": name}
    what = "equations of motion (sec. 3.1.3-3.1.4)" if args.kind == "eom" else "controller (sec. 4.3)"
    _emit(args, payload, [
        f"wrote {escape_text(str(path))}: the {what} template, {variant}, filled in from the preset "
        f"{escape_text(name)!r}",
        f"fill in its functions, then: nrotor exercise check {args.kind} {escape_text(str(path))}"
        + (f" {escape_text(args.preset)}" if args.preset else ""),
    ])  # fmt: skip


def _check_child(conn, kind, source, preset, numba):
    """Run one check and send ``{"passed", "lines", "data"}`` (or what went wrong) to ``conn``."""
    try:
        os.dup2(2, 1)  # the student's prints go to stderr: stdout is the report (strict JSON with --json)
        sys.stdout = sys.stderr
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            if kind == "eom":
                report = exercises.check_eom(source, preset)
                data, lines = report.to_dict(), report.lines()
                if numba:
                    try:
                        variant = exercises.numba_eom(source, preset)
                        data["numba"], line = variant.to_dict(), variant.message
                    except NRotorError as err:
                        data["numba"], line = None, str(err)
                    lines.append(escape_text(f"Numba: {line}"))
            else:
                report = exercises.check_controller(source, preset, numba=numba)
                data, lines = report.to_dict(), report.lines()
        conn.send({"passed": bool(report.passed), "lines": lines, "data": data})
    except NRotorError as err:
        conn.send({"bad_input": str(err)})
    except BaseException as err:  # noqa: BLE001 - whatever it was, the parent says so
        conn.send({"internal": f"{type(err).__name__}: {err}"})
    finally:
        conn.close()


def run_check(kind: str, source, preset, *, numba: bool = False, timeout: float = CHECK_TIMEOUT) -> dict:
    """The check of ``kind`` on ``source`` in a child process, stopped after ``timeout`` s.

    Returns ``{"passed", "lines", "data"}`` from the check, ``{"timed_out": True}``, ``{"bad_input":
    message}``, ``{"internal": message}`` or ``{"died": exitcode}`` (the child ended without a report).
    A student's function that never returns stops the child, not the caller.
    """
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    receiver, sender = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_check_child, args=(sender, kind, source, preset, numba), daemon=True)
    proc.start()
    sender.close()
    try:
        if not receiver.poll(timeout):
            return {"timed_out": True}
        try:
            return receiver.recv()
        except EOFError:
            proc.join(5.0)
            return {"died": proc.exitcode}
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join(5.0)
        receiver.close()


def cmd_exercise_check(args):
    if not math.isfinite(args.timeout) or args.timeout <= 0:
        raise PresetError(f"must be a positive number of seconds, got {args.timeout!r}", "--timeout")
    source = Path(args.file)
    if not source.is_file():
        raise exercises.ExerciseError("no such file" if not source.exists() else "is not a regular file", args.file)
    # eom: the preset's vehicle joins the check's own only when named; controller: the vehicle flown
    preset = _exercise_preset(args) if args.preset or args.kind == "controller" else None
    result = run_check(args.kind, str(source), preset, numba=args.numba, timeout=args.timeout)
    if "bad_input" in result:
        raise PresetError(result["bad_input"])
    if "internal" in result:
        raise RuntimeError(result["internal"])
    what = f"{args.kind} check of {escape_text(args.file)}"
    payload = {"kind": args.kind, "file": args.file, "passed": bool(result.get("passed")), "timed_out": False,
               "timeout": args.timeout, "report": result.get("data")}  # fmt: skip
    if result.get("timed_out"):
        payload["timed_out"] = True
        payload["error"] = (f"did not finish within {args.timeout:g} s: a function in the file may never return "
                            "(an endless loop?); stopped (--timeout sets the limit)")  # fmt: skip
        lines = [f"{what}: FAILED", f"error: {payload['error']}"]
    elif "died" in result:
        payload["error"] = f"the check's process ended (exit code {result['died']}) before it reported"
        lines = [f"{what}: FAILED", f"error: {payload['error']}"]
    else:
        lines = result["lines"]
    _emit(args, payload, lines)
    return EXIT_OK if payload["passed"] else EXIT_CHECK_FAILED


# ------------------------------------------------------------------ parser
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

DESCRIPTION = "nrotor: inspect an N-rotor preset from the command line, with the course script's equations."
EPILOG = (
    "PRESET is a preset file (e.g. presets/hexa_x.yaml) or the name of a shipped or saved preset "
    "(e.g. hexa_x). Every command takes --json for scripts. Exit status: 0 success, 2 bad input "
    "(a one-line message on stderr), 1 an internal error, or for 'nrotor exercise check' a check that failed."
)


class _WrenchAction(argparse.Action):
    """``--wrench``: four numbers, or six (tilted rotors); any other count is a usage error."""

    def __call__(self, parser, namespace, values, option_string=None):
        if len(values) not in (4, 6):
            parser.error(f"argument --wrench: expected 4 numbers (f_total tau_x tau_y tau_z) or, for tilted rotors, "
                         f"6 (f_x f_y f_z tau_x tau_y tau_z), got {len(values)}")  # fmt: skip
        setattr(namespace, self.dest, values)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line, escaped usage error (exit status 2)."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {escape_text(message)} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="nrotor", description=DESCRIPTION, epilog=EPILOG)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name, func, help_, *, preset=True, where=sub, **kwargs):
        p = where.add_parser(name, help=help_, description=help_, **kwargs)
        p._negative_number_matcher = _NEGATIVE_NUMBER  # "-1e-3" is a value, not an option
        if preset:
            p.add_argument("preset", metavar="PRESET",
                           help="a preset file, or the name of a shipped or saved preset (with or without .yaml)")  # fmt: skip
        p.add_argument("--json", action="store_true", help="machine-readable output (strict JSON)")
        p.set_defaults(func=func, command_name=name if where is sub else f"exercise {name}")
        return p

    add("validate", cmd_validate, "check a preset and report the first error")
    add("layout", cmd_layout, "M_layout, rank, condition number, authority and single-failure report")
    add("trim", cmd_trim, "equilibrium thrusts of eq. 4.1 and their margin")
    p = add("linearize", cmd_linearize, "A and B of the linearisation about hover")
    p.add_argument("--yaw", type=float, default=0.0, metavar="RAD", help="yaw of the hover point [rad]")
    p.add_argument("--model", choices=sorted(_MODELS), default="thrusts",
                   help="inputs: rotor thrusts (eq. 4.8, default), actuators (A.26), the six body force and "
                   "torque components (wrench: tilted rotors), or the outer/inner loop")  # fmt: skip
    p = add("eom", cmd_eom, "state derivative of eq. 2.15 at a state and thrusts; values zero to rounding print as 0")
    p.add_argument("--state", type=float, nargs=12, required=True, metavar="S",
                   help="px py pz vx vy vz roll pitch yaw roll_rate pitch_rate yaw_rate")  # fmt: skip
    p.add_argument("--thrusts", type=float, nargs="+", required=True, metavar="F",
                   help="produced thrust per rotor, rotor 1 first [N]")  # fmt: skip
    p = add("simulate", cmd_simulate, "fly the preset's reference in closed loop; step metrics per channel")
    p.add_argument("--duration", type=float, default=None, metavar="T", help="seconds (default: the preset's)")
    p.add_argument(
        "--out",
        metavar="CSV",
        help="write the run: t, 12-state, references, produced thrusts (with "
        "--euler-replay also the replay, to NAME_euler_replay.csv beside it)",
    )
    p.add_argument("--euler-replay", action="store_true",
                   help="also integrate the Euler-angle equations of motion (eq. 2.15) with this flight's thrusts "
                   "and say where they part from the (quaternion) flight, e.g. near pitch 90 deg (discussion "
                   "2.6.3 f)")  # fmt: skip
    add("analyse", cmd_analyse, "eigenvalues, stability, margins (gain in dB, phase in deg) and inner/outer "
                                "separation of the closed loop, each channel with its inner loop and the motors")  # fmt: skip
    p = add("rotation", cmd_rotation, "the rotations of sec. 2.3 for a roll, pitch and yaw: the three matrices of "
            "eq. 2.1-2.3, their product in two orders, T(psi) and its inverse, the frames A1 and A2, gimbal lock "
            "(discussion 2.6.3, 2.6.4)", preset=False)  # fmt: skip
    for name in ("roll", "pitch", "yaw"):
        p.add_argument(f"--{name}", type=float, default=0.0, metavar="ANGLE", help=f"{name} [rad; deg with --deg]")
    p.add_argument("--deg", action="store_true", help="the angles are in degrees")
    p = add("allocate", cmd_allocate, "the rotor thrusts that give an actuation (discussion 2.6.5): the set of "
            "solutions, the pseudo-inverse beside the max-margin choice (sec. 4.3.1), the nearest attainable "
            "actuation when none is within the limits, a symmetric quad's closed form")  # fmt: skip
    p.add_argument("--wrench", type=float, nargs="+", default=None, metavar="W", action=_WrenchAction,
                   help="f_total [N], tau_x, tau_y, tau_z [N m] (default: hover, m g and no torque); for tilted "
                   "rotors also six: f_x, f_y, f_z [N], tau_x, tau_y, tau_z [N m]")  # fmt: skip
    ex = sub.add_parser("exercise", help="the course's exercises: write a template, check a solution",
                        description="the course's exercises (equations of motion, controller): 'new' writes a "
                        "template to fill in, 'check' checks a filled-in file")  # fmt: skip
    ex_sub = ex.add_subparsers(dest="action", required=True, metavar="ACTION")
    p = add("new", cmd_exercise_new, "write the template of an exercise, filled in from a preset", preset=False,
            where=ex_sub)  # fmt: skip
    p.add_argument("kind", choices=EXERCISE_KINDS, help="eom: the equations of motion (sec. 3.1.3-3.1.4); "
                   "controller: a controller (sec. 4.3)")  # fmt: skip
    p.add_argument("preset", metavar="PRESET", nargs="?", default=None,
                   help="the preset whose vehicle (and controller) the template takes (default: the Crazyflie)")  # fmt: skip
    p.add_argument(
        "-o", "--output", metavar="FILE", help="where to write it (default: my_eom.py, my_controller.py, ...)"
    )
    p.add_argument("--variant", choices=EXERCISE_VARIANTS, default=None,
                   help="eom: all-in-one (default) or block-by-block; controller: cascade (default) or single")  # fmt: skip
    p.add_argument("--force", action="store_true", help="replace the file if it exists")
    p = add("check", cmd_exercise_check, "check a filled-in exercise file: the equations of motion against eq. "
            "2.15, or a controller flown on a preset against its requirements. Exit status 0 when the check "
            "passed, 1 when it did not (or did not finish in time), 2 on bad input", preset=False,
            where=ex_sub)  # fmt: skip
    p.add_argument("kind", choices=EXERCISE_KINDS, help="which exercise the file is")
    p.add_argument("file", metavar="FILE", help="the student's file")
    p.add_argument("preset", metavar="PRESET", nargs="?", default=None,
                   help="eom: also check this preset's vehicle; controller: fly this preset (default: the Crazyflie)")  # fmt: skip
    p.add_argument("--numba", action="store_true", help="also try to compile the file's functions with Numba")
    p.add_argument("--timeout", type=float, default=CHECK_TIMEOUT, metavar="S",
                   help=f"stop a check that runs longer than this [s] (default {CHECK_TIMEOUT:g}): a function that "
                   "never returns does not hang it")  # fmt: skip
    sweep_cli.add_parser(sub)  # nrotor sweep (issue 15): its options and notes live in sweep_cli
    return parser


def _say_error(command: str, message) -> None:
    """One escaped line on stderr: ``nrotor COMMAND: message``."""
    print(f"nrotor {command}: {escape_text(message)}", file=sys.stderr)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    name = getattr(args, "command_name", args.command)
    try:
        # non-finite numbers (a diverged flight) are reported in the output, not as numpy warnings
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            status = args.func(args)
    except NRotorError as err:
        _say_error(name, err)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return EXIT_OK
    except Exception as err:  # a bug: say so briefly; NROTOR_DEBUG=1 shows the traceback
        if os.environ.get("NROTOR_DEBUG"):
            raise
        _say_error(name, f"internal error: {type(err).__name__}: {err} (rerun with NROTOR_DEBUG=1 for details)")
        return EXIT_INTERNAL
    return EXIT_OK if status is None else status


if __name__ == "__main__":
    sys.exit(main())
