"""``nrotor``: inspect presets from the command line.

Human-readable tables by default, ``--json`` for scripts. Exit status 0 on
success, 2 on bad input (message on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys

import numpy as np

from . import actuators, dynamics, linearisation, presets
from .trim import single_failure_report, torque_ranges, trim
from .errors import NRotorError, PresetError

EXIT_OK, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 2, 1


# ------------------------------------------------------------------ output
def _fmt(v) -> str:
    if isinstance(v, str):
        return v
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


def _emit(args, payload: dict, text: str) -> None:
    print(json.dumps(payload) if args.json else text)


def _rotor_names(n):
    return [f"f{i + 1}" for i in range(n)]


# ---------------------------------------------------------------- commands
def cmd_validate(args):
    p = presets.load_preset(args.preset)
    v = p.vehicle
    _emit(
        args,
        {"valid": True, "name": p.name, "rotors": v.n_rotors, "mass": v.mass},
        f"{args.preset}: valid ({p.name}: {v.n_rotors} rotors, {v.mass:g} kg)",
    )


def cmd_layout(args):
    # a layout that cannot hover or actuate every torque is what this command explains
    v = presets.load_preset(args.preset, flyable=False).vehicle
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
    v = presets.load_preset(args.preset).vehicle
    t = trim(v)
    payload = {"thrusts": t.thrusts.tolist(), "margin": t.margin, "commands": t.commands.tolist(),
               "limiting_rotors": [i + 1 for i in t.limiting]}  # fmt: skip
    text = [
        f"equilibrium thrusts (eq. 4.1), m g = {v.weight:.6g} N:",
        _table(
            ["rotor", "thrust [N]", "command [N]", "min [N]", "max [N]", "efficiency"],
            [[i + 1, t.thrusts[i], t.commands[i], r.thrust_min, r.thrust_max, r.efficiency]
             for i, r in enumerate(v.rotors)],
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
    v = presets.load_preset(args.preset).vehicle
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


def cmd_eom(args):
    v = presets.load_preset(args.preset).vehicle
    if len(args.thrusts) != v.n_rotors:
        raise PresetError(f"needs {v.n_rotors} values, one per rotor, got {len(args.thrusts)}", "--thrusts")
    d = dynamics.state_derivative(v, args.state, args.thrusts)
    names = [f"d({n})/dt" for n in dynamics.STATE_NAMES]
    _emit(args, {"state_dot": d.tolist()}, "state derivative (eq. 2.15):\n" + _table(["", "value"], zip(names, d)))


def cmd_simulate(args):
    from .simulation import simulate

    p = presets.load_preset(args.preset)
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
    text = [
        f"{p.name}: {payload['duration']:.3f} s simulated with {p.controller.type.upper()}"
        + (f" -- CRASH at t = {crash.time:.3f} s: {crash.reason}" if crash else ""),
        _table(["channel", "rise [s]", "overshoot [%]", "settling 2% [s]", "steady err", "rms err"], rows),
    ]
    if not p.estimation.ideal:
        e = payload["estimation"]["rms"]
        text.append(f"estimation ({p.estimation.attitude.estimator} attitude, {p.estimation.position.estimator} "
                    f"position), RMS error: position {e['position']:.3g} m, velocity {e['velocity']:.3g} m/s, "
                    f"attitude {e['attitude']:.3g} rad, Euler rates {e['euler_rates']:.3g} rad/s")  # fmt: skip
    text += [f"t = {t:.3f} s: {what}" for t, what in result.events]
    if args.out:
        text.append(f"wrote {args.out}")
    _emit(args, payload, "\n".join(text))
    if crash and not args.json:
        print(f"nrotor simulate: crash at t = {crash.time:.3f} s: {crash.reason}", file=sys.stderr)


def cmd_analyse(args):
    from .analysis import analyse

    p = presets.load_preset(args.preset)
    a = analyse(p)
    payload = a.to_dict()
    rows = []
    for name, ch in a.channels.items():
        eig = ", ".join(f"{e.real:.3g}{e.imag:+.3g}j" if abs(e.imag) > 1e-9 else f"{e.real:.3g}"
                        for e in ch.eigenvalues)  # fmt: skip
        rows.append([name, ch.stable, ch.gain_margin, ch.phase_margin_deg, eig])
    text = [
        f"{p.name}: {p.controller.type.upper()}, outer {a.outer_rate_hz:g} Hz, inner {a.inner_rate_hz:g} Hz",
        f"full sampled loop: {'stable' if a.stable else 'UNSTABLE'} (spectral radius {a.spectral_radius:.4f})",
        f"inner/outer separation ratio: {a.separation_ratio:.3g}"
        + ("  -- WARNING: below 5, the cascade assumption of sec. 4.3.2 is weak" if a.separation_warning else ""),
        _table(["channel", "stable", "gain margin", "phase margin [deg]", "eigenvalues [1/s]"], rows),
    ]
    _emit(args, payload, "\n".join(text))


# ------------------------------------------------------------------ parser
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="nrotor", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name, func, help_):
        p = sub.add_parser(name, help=help_, description=help_)
        p._negative_number_matcher = _NEGATIVE_NUMBER  # "-1e-3" is a value, not an option
        p.add_argument("preset", metavar="PRESET", help="preset YAML file")
        p.add_argument("--json", action="store_true", help="machine-readable output")
        p.set_defaults(func=func)
        return p

    add("validate", cmd_validate, "check a preset and report the first error")
    add("layout", cmd_layout, "M_layout, rank, condition number, authority and single-failure report")
    add("trim", cmd_trim, "equilibrium thrusts of eq. 4.1 and their margin")
    p = add("linearize", cmd_linearize, "A and B of the linearisation about hover")
    p.add_argument("--yaw", type=float, default=0.0, metavar="RAD", help="yaw of the hover point [rad]")
    p.add_argument("--model", choices=sorted(_MODELS), default="thrusts",
                   help="inputs: rotor thrusts (eq. 4.8, default), actuators (A.26), or the outer/inner loop")  # fmt: skip
    p = add("eom", cmd_eom, "state derivative of eq. 2.15 at a state and thrusts")
    p.add_argument("--state", type=float, nargs=12, required=True, metavar="S",
                   help="px py pz vx vy vz roll pitch yaw roll_rate pitch_rate yaw_rate")  # fmt: skip
    p.add_argument("--thrusts", type=float, nargs="+", required=True, metavar="F", help="produced thrust per rotor [N]")
    p = add("simulate", cmd_simulate, "fly the preset's reference in closed loop; step metrics per channel")
    p.add_argument("--duration", type=float, default=None, metavar="T", help="seconds (default: the preset's)")
    p.add_argument("--out", metavar="CSV", help="write the run: t, 12-state, references, produced thrusts")
    add("analyse", cmd_analyse, "eigenvalues, stability, margins and inner/outer separation of the closed loop")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except NRotorError as err:
        print(f"nrotor {args.command}: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return EXIT_OK
    except Exception as err:  # a bug: say so briefly; NROTOR_DEBUG=1 shows the traceback
        if os.environ.get("NROTOR_DEBUG"):
            raise
        print(f"nrotor {args.command}: internal error: {type(err).__name__}: {err} "
              "(rerun with NROTOR_DEBUG=1 for details)", file=sys.stderr)  # fmt: skip
        return EXIT_INTERNAL
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
