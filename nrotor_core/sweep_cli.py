"""``nrotor sweep``: fly a preset over a grid or a random sample of field values (issue 15).

::

    nrotor sweep crazyflie2 --vary vehicle.mass=0.024:0.040:17 --vary controller.pid.position.x.kp=5,10,20 \\
        --test step-x --out sweep.parquet [--sample N --seed S] [--dask ADDRESS|local:N] [--yes] [--json]

``cli.py`` adds the command with :func:`add_parser` (``sweep_cli.add_parser(subparsers)``);
``python3 -m nrotor_core.sweep_cli PRESET ...`` runs the same command on its own.

``--vary PATH=VALUES`` (repeatable): ``PATH`` is a field path of the preset format
(``vehicle.rotors[2].efficiency``: list positions from 0) or ``fail_rotor`` (rotor numbers
from 1; a failure the controller does not know), and ``VALUES`` one of

* ``LOW:HIGH:N`` - N evenly spaced values from LOW to HIGH (integers if LOW, HIGH and the
  step are whole numbers: ``estimation.seed=0:99:100``);
* ``LOW:HIGH`` - a continuous range, drawn from at random (needs ``--sample``);
* ``A,B,C`` - these values (numbers, ``none``, ``true``/``false``, or text such as
  ``controller.type=pid,lqr``).

Every path and value is checked before the first flight (one line naming the field and
its range, exit status 2); a grid of more than 10 million flights needs ``--yes``. A
progress bar on stderr shows the flights done, flights per second and the time left.
Ctrl-C stops after the running flights, writes the flights that finished to ``--out``
and says so (exit status 130). ``--out`` ending in ``.parquet`` writes Parquet
(pyarrow), anything else CSV.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time

import numpy as np

from .errors import NRotorError, PresetError, escape_text
from .presets import load_preset
from .sweeps import MAX_FLIGHTS, METRICS, TESTS, SweepError, SweepInterrupted, Uniform, sweep
from .userpresets import resolve_preset

__all__ = ["add_parser", "cmd_sweep", "main", "parse_values"]

EXIT_OK, EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 2, 1, 130
_INT = re.compile(r"[-+]?\d+")
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")
HELP = "fly the preset over a grid or a random sample of field values; one row per flight (Parquet or CSV)"


def _number(text: str, where: str):
    text = text.strip()
    if _INT.fullmatch(text):
        return int(text)
    try:
        v = float(text)
    except ValueError:
        raise PresetError(f"{text!r} is not a number", where) from None
    if not math.isfinite(v):
        raise PresetError(f"{text!r} is not a finite number", where)
    return v


def _item(text: str):
    t = text.strip()
    if t.lower() in ("none", "null"):
        return None
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    try:
        return _number(t, "")
    except PresetError:
        return t


def parse_values(text: str, where: str = "--vary"):
    """The values of one ``--vary`` (module notes): a list, or a :class:`Uniform` range."""
    if not text.strip():
        raise PresetError("no values after '=' (give LOW:HIGH:N, LOW:HIGH or A,B,C)", where)
    if ":" in text:
        parts = text.split(":")
        if len(parts) not in (2, 3):
            raise PresetError(f"{text!r}: a range is LOW:HIGH:N (a grid) or LOW:HIGH (with --sample)", where)
        low, high = _number(parts[0], where), _number(parts[1], where)
        if len(parts) == 2:
            return Uniform(float(low), float(high))
        n = _number(parts[2], where)
        if not isinstance(n, int) or n < 1:
            raise PresetError(f"the range {text!r} is empty: its third number is how many values (1 or more), "
                              f"got {parts[2].strip()!r}", where)  # fmt: skip
        if n == 1:
            return [low]
        values = np.linspace(low, high, n)
        step = (high - low) / (n - 1)
        if isinstance(low, int) and isinstance(high, int) and float(step).is_integer():
            return [int(low + i * int(step)) for i in range(n)]
        return [float(v) for v in values]
    return [_item(t) for t in text.split(",")]


def _vary(specs) -> dict:
    vary = {}
    for spec in specs:
        key, sep, values = spec.partition("=")
        key = key.strip()
        if not sep or not key:
            raise PresetError(f"{spec!r}: write PATH=VALUES, e.g. vehicle.mass=0.024:0.040:17", "--vary")
        if key in vary:
            raise PresetError(f"{key} is given twice", "--vary")
        vary[key] = parse_values(values, f"--vary {key}")
    return vary


class ProgressBar:
    """Flights done, flights per second and time left on ``stream`` (redrawn in place on a
    terminal, else a line per tenth of the sweep)."""

    def __init__(self, stream=None, width: int = 30):
        self.stream = stream or sys.stderr
        self.width = width
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.perf_counter()
        self.last = -1.0
        self.tenth = -1

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if self.tty and done < total and now - self.last < 0.1:
            return
        tenth = 10 * done // max(total, 1)
        if not self.tty and tenth == self.tenth and done < total:
            return
        self.last, self.tenth = now, tenth
        elapsed = now - self.t0
        rate = done / elapsed if elapsed > 0 and done else 0.0
        left = (total - done) / rate if rate > 0 else math.nan
        filled = int(self.width * done / max(total, 1))
        bar = "#" * filled + "." * (self.width - filled)
        text = (f"[{bar}] {done:,}/{total:,} flights  {rate:.1f} flights/s  "
                f"{_duration(left) + ' left' if math.isfinite(left) else 'starting'}")  # fmt: skip
        self.stream.write(("\r" + text + " " * 4) if self.tty else text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _duration(s: float) -> str:
    s = round(s)
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


def _check_out(path: str) -> None:
    """Refuse an output that cannot be written, before any flight."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise PresetError(f"cannot write {path}: the folder {folder} does not exist", "--out")
    if os.path.isdir(path):
        raise PresetError(f"cannot write {path}: it is a folder", "--out")
    if str(path).lower().endswith((".parquet", ".pq")):
        try:
            import pyarrow  # noqa: F401 - only to say what is missing before any flight
        except ImportError:
            raise SweepError("writing Parquet needs pyarrow: python3 -m pip install pyarrow, or write a .csv") from None


def _strict(value):
    """Plain JSON data: a non-finite number becomes null."""
    if isinstance(value, dict):
        return {str(k): _strict(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _write(table, path: str) -> None:
    try:
        table.write(path)
    except OSError as err:
        raise PresetError(f"cannot write {path}: {err.strerror or err}", "--out") from None


def _report(args, preset, table, interrupted: bool) -> None:
    s = table.summary()
    info = table.info
    payload = {"preset": preset.name, "test": table.test, "parameters": list(table.parameters),
               "flights": len(table), "planned": table.planned, "complete": table.complete,
               "interrupted": interrupted, "out": args.out, "runner": info.get("runner"),
               "workers": info.get("workers"), "seconds": info.get("seconds"),
               "flights_per_second": info.get("flights_per_second"), "summary": s}  # fmt: skip
    if args.json:
        print(json.dumps(_strict(payload), allow_nan=False))
        return
    rate = info.get("flights_per_second") or 0.0
    kind = {"threads": "threads", "processes": "local processes", "dask": "Dask workers"}.get(info.get("runner"), "")
    runner = f"{info.get('workers')} {kind}"
    lines = [
        f"{escape_text(preset.name)}: {len(table):,} of {table.planned:,} flights of {table.test} in "
        f"{info.get('seconds', 0.0):.1f} s ({rate:.1f} flights/s on {runner}): {s['stable']:,} stable, "
        f"{len(table) - s['stable'] - s['refused']:,} crashed, {s['refused']:,} refused",
    ]
    for m in table.metrics:
        if m != "stable":
            r = s[m]
            lines.append(f"  {m:<20} " + ("no finite value" if r is None else
                                          f"min {r['min']:.4g}  median {r['median']:.4g}  max {r['max']:.4g}"))  # fmt: skip
    lines.append(f"wrote {escape_text(args.out)}")
    print("\n".join(lines))


def cmd_sweep(args) -> None:
    """The ``sweep`` command (``args`` from :func:`add_parser`'s parser)."""
    preset = load_preset(resolve_preset(args.preset))
    vary = _vary(args.vary)
    metrics = None if args.metrics is None else [m.strip() for m in args.metrics.split(",") if m.strip()]
    _check_out(args.out)
    bar = None if args.quiet else ProgressBar()
    try:
        table = sweep(preset, vary, test=args.test, metrics=metrics, sample=args.sample, seed=args.seed,
                      duration=args.duration, client=args.dask, progress=bar, workers=args.workers,
                      chunk=args.chunk, processes=args.processes,
                      max_flights=None if args.yes else MAX_FLIGHTS)  # fmt: skip
    except SweepInterrupted as stop:
        if bar is not None:
            bar.close()
        _write(stop.table, args.out)
        print(f"nrotor sweep: interrupted: wrote the {len(stop.table):,} flights that finished (of "
              f"{stop.table.planned:,}) to {escape_text(args.out)}", file=sys.stderr)  # fmt: skip
        _report(args, preset, stop.table, True)
        raise KeyboardInterrupt from None
    if bar is not None:
        bar.close()
    _write(table, args.out)
    _report(args, preset, table, False)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``sweep`` command to ``subparsers`` (of ``nrotor``'s parser); returns its parser."""
    p = subparsers.add_parser("sweep", help=HELP, description=HELP,
                              epilog="VALUES: LOW:HIGH:N (N evenly spaced), LOW:HIGH (random, with --sample) or "
                                     "A,B,C. PATH: a field of the preset format (vehicle.mass, "
                                     "controller.pid.position.x.kp, vehicle.rotors[2].efficiency, estimation.seed) "
                                     "or fail_rotor (rotor numbers from 1, a failure the controller does not "
                                     "know).")  # fmt: skip
    p._negative_number_matcher = _NEGATIVE_NUMBER
    p.add_argument("preset", metavar="PRESET", help="a preset file, or the name of a shipped or saved preset")
    p.add_argument("--vary", action="append", required=True, metavar="PATH=VALUES",
                   help="a field and its values (repeat for each field)")  # fmt: skip
    p.add_argument("--test", choices=list(TESTS), default="step-x",
                   help="what each flight flies (default step-x: the standard step of x)")  # fmt: skip
    p.add_argument("--out", required=True, metavar="FILE", help="the table: .parquet (pyarrow) or .csv")
    p.add_argument("--metrics", metavar="M,M", help=f"metric columns (default all: {', '.join(METRICS)})")
    p.add_argument("--duration", type=float, metavar="T", help="seconds per flight (default: the test's)")
    p.add_argument("--sample", type=int, metavar="N", help="fly N flights drawn at random instead of the grid")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of --sample (default 0)")
    p.add_argument("--dask", metavar="ADDRESS|local:N",
                   help="fly on a Dask cluster: a scheduler address, or local:N for N local worker processes")  # fmt: skip
    p.add_argument("--workers", type=int, metavar="N", help="local threads (default: the cores)")
    p.add_argument("--no-processes", dest="processes", action="store_false", default=None,
                   help="fly in threads of this process only (no set-up processes)")  # fmt: skip
    p.add_argument("--chunk", type=int, metavar="N", help="flights per chunk (default: automatic)")
    p.add_argument("--yes", action="store_true", help=f"fly a grid of more than {MAX_FLIGHTS:,} flights")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="machine-readable summary (strict JSON)")
    p.set_defaults(func=cmd_sweep)
    return p


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {escape_text(message)} (see {self.prog} --help)\n")


def main(argv=None) -> int:
    """``python3 -m nrotor_core.sweep_cli PRESET ...``: the ``sweep`` command on its own,
    with ``nrotor``'s exit statuses (0, 2 bad input, 1 internal error, 130 interrupted)."""
    parser = _Parser(prog="nrotor")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = parser.parse_args(["sweep", *(sys.argv[1:] if argv is None else argv)])
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            args.func(args)
    except NRotorError as err:
        print(f"nrotor sweep: {escape_text(err)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    except Exception as err:  # a bug: say so briefly; NROTOR_DEBUG=1 shows the traceback
        if os.environ.get("NROTOR_DEBUG"):
            raise
        print(f"nrotor sweep: internal error: {type(err).__name__}: {err} (rerun with NROTOR_DEBUG=1)",
              file=sys.stderr)  # fmt: skip
        return EXIT_INTERNAL
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
