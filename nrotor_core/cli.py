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
import os
import re
import sys

import numpy as np

from . import actuators, dynamics, linearisation, presets
from .analysis import analyse
from .errors import NRotorError, PresetError, SingularityError, escape_text
from .simulation import simulate
from .trim import single_failure_report, torque_ranges, trim
from .userpresets import resolve_preset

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
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _matrix(M, row_names, col_names) -> str:
    return _table([""] + list(col_names), [[r] + list(map(float, row)) for r, row in zip(row_names, M)])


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
    payload = {
        "M_layout": rep.matrix.tolist(),
        "rank": rep.rank,
        "condition_number": rep.condition_number if np.isfinite(rep.condition_number) else None,
        "missing_actuation": list(rep.missing),
        "trim": trim_info,
        "authority": {k: {"min": a, "max": b} for k, (a, b) in ranges.items()},
        "single_failure": [
            {"rotor": c.rotor + 1, "can_hover": c.can_hover, "margin": c.margin,
             "full_actuation": c.full_actuation, "reason": c.reason}
            for c in failures
        ],
    }  # fmt: skip
    text = [
        "M_layout (eq. 2.17), columns = rotors, positions relative to the CoG:",
        _matrix(rep.matrix, actuators.ACTUATORS, _rotor_names(v.n_rotors)),
        "",
        f"rank: {rep.rank} of 4" + ("" if rep.full_rank else " -- cannot actuate independently:"),
        *[f"  - {m}" for m in rep.missing],
        f"condition number: {_fmt(rep.condition_number)}",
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
    _emit(args, payload, "\n".join(text))


def cmd_trim(args):
    v = _load(args).vehicle
    t = trim(v)
    payload = {"thrusts": t.thrusts.tolist(), "margin": t.margin, "commands": t.commands.tolist(),
               "limiting_rotors": [i + 1 for i in t.limiting]}  # fmt: skip
    text = [
        f"equilibrium thrusts (eq. 4.1), m g = {v.weight:.6g} N:",
        _table(
            ["rotor", "thrust [N]", "command [N]", "min [N]", "max [N]", "efficiency"],
            [
                [i + 1, t.thrusts[i], t.commands[i], r.thrust_min, r.thrust_max, r.efficiency]
                for i, r in enumerate(v.rotors)
            ],
        ),  # fmt: skip
        f"margin to the nearest thrust limit: {t.margin:.6g} N (rotors {', '.join(str(i + 1) for i in t.limiting)})",
    ]
    _emit(args, payload, "\n".join(text))


_MODELS = {
    "thrusts": lambda v, yaw: linearisation.hover_model(v, yaw),
    "actuators": lambda v, yaw: linearisation.actuator_model(v, yaw),
    "outer": lambda v, yaw: linearisation.outer_model(v, yaw),
    "inner": lambda v, yaw: linearisation.inner_model(v),
}
_MODEL_EQ = {"thrusts": "eq. 4.8 / A.25", "actuators": "eq. A.26", "outer": "eq. 4.10", "inner": "eq. 4.11"}


def cmd_linearize(args):
    v = _load(args).vehicle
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
    d = dynamics.state_derivative(v, args.state, args.thrusts)
    resolution = rounding_resolution(lambda s, f: dynamics.state_derivative(v, s, f), args.state, args.thrusts)
    resolution = np.where(np.isfinite(resolution), resolution, 0.0)  # unknown: round nothing
    rounded = (np.abs(d) <= resolution) & (d != 0.0)
    d = np.where(rounded, 0.0, d)
    names = [f"d({n})/dt" for n in dynamics.STATE_NAMES]
    text = ["state derivative (eq. 2.15):", _table(["", "value"], zip(names, d))]
    if rounded.any():
        text.append(f"(shown as 0: {', '.join(n for n, r in zip(names, rounded) if r)}, zero to rounding: below "
                    f"{ROUNDING_ULPS} eps x the magnitude of the terms they sum)")  # fmt: skip
    _emit(args, {"state_dot": d.tolist(), "resolution": resolution.tolist()}, text)


def cmd_simulate(args):
    p = _load(args)
    result = simulate(p, args.duration)
    if args.out:
        try:
            result.to_csv(args.out)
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
    if args.out:
        text.append(f"wrote {escape_text(args.out)}")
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
    ]
    _emit(args, payload, text)


# ------------------------------------------------------------------ parser
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

DESCRIPTION = "nrotor: inspect an N-rotor preset from the command line, with the course script's equations."
EPILOG = (
    "PRESET is a preset file (e.g. presets/hexa_x.yaml) or the name of a shipped or saved preset "
    "(e.g. hexa_x). Every command takes --json for scripts. Exit status: 0 success, 2 bad input "
    "(a one-line message on stderr)."
)


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line, escaped usage error (exit status 2)."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {escape_text(message)} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="nrotor", description=DESCRIPTION, epilog=EPILOG)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name, func, help_):
        p = sub.add_parser(name, help=help_, description=help_)
        p._negative_number_matcher = _NEGATIVE_NUMBER  # "-1e-3" is a value, not an option
        p.add_argument("preset", metavar="PRESET",
                       help="a preset file, or the name of a shipped or saved preset (with or without .yaml)")  # fmt: skip
        p.add_argument("--json", action="store_true", help="machine-readable output (strict JSON)")
        p.set_defaults(func=func)
        return p

    add("validate", cmd_validate, "check a preset and report the first error")
    add("layout", cmd_layout, "M_layout, rank, condition number, authority and single-failure report")
    add("trim", cmd_trim, "equilibrium thrusts of eq. 4.1 and their margin")
    p = add("linearize", cmd_linearize, "A and B of the linearisation about hover")
    p.add_argument("--yaw", type=float, default=0.0, metavar="RAD", help="yaw of the hover point [rad]")
    p.add_argument("--model", choices=sorted(_MODELS), default="thrusts",
                   help="inputs: rotor thrusts (eq. 4.8, default), actuators (A.26), or the outer/inner loop")  # fmt: skip
    p = add("eom", cmd_eom, "state derivative of eq. 2.15 at a state and thrusts; values zero to rounding print as 0")
    p.add_argument("--state", type=float, nargs=12, required=True, metavar="S",
                   help="px py pz vx vy vz roll pitch yaw roll_rate pitch_rate yaw_rate")  # fmt: skip
    p.add_argument("--thrusts", type=float, nargs="+", required=True, metavar="F",
                   help="produced thrust per rotor, rotor 1 first [N]")  # fmt: skip
    p = add("simulate", cmd_simulate, "fly the preset's reference in closed loop; step metrics per channel")
    p.add_argument("--duration", type=float, default=None, metavar="T", help="seconds (default: the preset's)")
    p.add_argument("--out", metavar="CSV", help="write the run: t, 12-state, references, produced thrusts")
    add("analyse", cmd_analyse, "eigenvalues, stability, margins (gain in dB, phase in deg) and inner/outer "
                                "separation of the closed loop")  # fmt: skip
    return parser


def _say_error(command: str, message) -> None:
    """One escaped line on stderr: ``nrotor COMMAND: message``."""
    print(f"nrotor {command}: {escape_text(message)}", file=sys.stderr)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        # non-finite numbers (a diverged flight) are reported in the output, not as numpy warnings
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            args.func(args)
    except NRotorError as err:
        _say_error(args.command, err)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return EXIT_OK
    except Exception as err:  # a bug: say so briefly; NROTOR_DEBUG=1 shows the traceback
        if os.environ.get("NROTOR_DEBUG"):
            raise
        _say_error(args.command, f"internal error: {type(err).__name__}: {err} (rerun with NROTOR_DEBUG=1 for details)")
        return EXIT_INTERNAL
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
