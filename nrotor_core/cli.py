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
import os
import re
import sys

import numpy as np

from . import sweep_cli
from .cli_input import ARGUMENT
from .cli_output import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_OK, json_text
from .errors import NRotorError, escape_text
from .exercise_cli import (
    CHECK_TIMEOUT,
    EXERCISE_KINDS,
    EXERCISE_VARIANTS,
    EXIT_CHECK_FAILED,
    cmd_exercise_check,
    cmd_exercise_new,
    run_check,
)
from .flight_cli import cmd_analyse, cmd_simulate
from .inspect_cli import (
    _MODELS,
    ROTATION_ROUNDING,
    ROUNDING_ULPS,
    cmd_allocate,
    cmd_eom,
    cmd_layout,
    cmd_linearize,
    cmd_rotation,
    cmd_trim,
    cmd_validate,
    rounding_resolution,
)

# this module is the parser, main and dispatch; the commands live beside it, one group each, named
# like sweep_cli (inspect_cli, flight_cli, exercise_cli), and what they share in cli_input (PRESET,
# numbers) and cli_output (tables, strict JSON, exit statuses). The names scripts and tests import
# from nrotor_core.cli are re-exported here.
__all__ = [
    "ARGUMENT",
    "CHECK_TIMEOUT",
    "DESCRIPTION",
    "EPILOG",
    "EXERCISE_KINDS",
    "EXERCISE_VARIANTS",
    "EXIT_BAD_INPUT",
    "EXIT_CHECK_FAILED",
    "EXIT_INTERNAL",
    "EXIT_OK",
    "ROTATION_ROUNDING",
    "ROUNDING_ULPS",
    "build_parser",
    "cmd_allocate",
    "cmd_analyse",
    "cmd_eom",
    "cmd_exercise_check",
    "cmd_exercise_new",
    "cmd_layout",
    "cmd_linearize",
    "cmd_rotation",
    "cmd_simulate",
    "cmd_trim",
    "cmd_validate",
    "json_text",
    "main",
    "rounding_resolution",
    "run_check",
]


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
