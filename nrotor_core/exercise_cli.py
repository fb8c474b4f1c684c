"""``nrotor exercise``: ``new`` writes a template to fill in, ``check`` checks a filled-in file.

The check runs in a child process (:func:`run_check`), stopped after a timeout, so that a
student's function that never returns does not hang the command.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
from pathlib import Path

import numpy as np

from . import exercises, presets
from .cli_output import EXIT_OK, _emit
from .errors import NRotorError, PresetError, escape_text
from .userpresets import resolve_preset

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
