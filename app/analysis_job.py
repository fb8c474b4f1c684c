"""The slow part of the Analysis and Rotors tabs, run in a separate process.

``nc.analyse`` linearises the closed loop by finite differences in Python: seconds of work
that, in the dashboard's process, would compete for the GIL with the GUI, the render loop
and the simulation thread each time a gain changes. :class:`AnalysisProcess` runs
:func:`compute` in a child process instead (``spawn``: no inherited threads); the results
are plain text. No viser in here, so the child starts quickly.
"""

from __future__ import annotations

import multiprocessing as mp
import time

import nrotor_core as nc
from nrotor_core.describe import number_text

from .context import plain
from .panels.analysis import format_analysis


def analyse_function():
    """``nc.analyse`` where the installed nrotor_core has it, else ``(None, reason)``."""
    fn = getattr(nc, "analyse", None)
    if fn is None:
        try:
            from nrotor_core import analysis as mod

            fn = getattr(mod, "analyse", None)
        except ImportError as err:
            return None, f"nrotor_core has no analysis module yet ({err})"
    if fn is None:
        return None, "nrotor_core.analysis has no analyse() yet"
    return fn, ""


def trim_text(vehicle) -> tuple[str, str]:
    """Markdown: the trim margin of ``vehicle`` (eq. 4.1) and which single failures it survives."""
    from nrotor_core.trim import single_failure_report, trim  # nc.trim is also the module's name

    try:
        t = trim(vehicle)
        limiting = ", ".join(str(i + 1) for i in t.limiting)
        can = t.margin > 1e-9 * vehicle.weight
        verdict = "**can hover**" if can else "**cannot hover with margin** (a rotor sits at its limit)"
        trim = (f"Trim (eq. 4.1): {verdict}; margin **{number_text(t.margin)} N** to the nearest thrust limit "
                f"(rotor {limiting}); thrusts {', '.join(number_text(f, 3) for f in t.thrusts)} N.")  # fmt: skip
    except nc.NRotorError as err:
        trim = f"Trim (eq. 4.1): **cannot hover**: {plain(err)}"
    try:
        rows = ["| if rotor fails | can hover | margin (N) |", "|---|---|---|"]
        for c in single_failure_report(vehicle):
            margin = "–" if c.margin is None else number_text(c.margin, 3)
            rows.append(f"| {c.rotor + 1} | {'yes' if c.can_hover else 'no'} | {margin} |")
        failures = "One more failure (sec. 2.6.2 b iii):\n\n" + "\n".join(rows)
    except nc.NRotorError as err:
        failures = f"failure analysis unavailable: {plain(err)}"
    return trim, failures


def compute(preset_data: dict, with_trim: bool) -> dict:
    """Texts for one configuration: ``analysis`` and, if asked, ``trim`` and ``failures``."""
    preset = nc.preset_from_dict(preset_data)
    out = {}
    fn, reason = analyse_function()
    if fn is None:
        out["analysis"] = f"analysis unavailable: {reason}"
    else:
        t0 = time.perf_counter()
        try:
            text = format_analysis(fn(preset))
            out["analysis"] = text + f"\n\n(computed in {(time.perf_counter() - t0) * 1e3:.0f} ms)"
        except Exception as err:  # noqa: BLE001 - shown, not raised
            out["analysis"] = f"analysis unavailable: {type(err).__name__}: {plain(err)}"
    if with_trim:
        out["trim"], out["failures"] = trim_text(preset.vehicle)
    return out


def _serve(conn) -> None:  # pragma: no cover - runs in the child process
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        try:
            conn.send(compute(*job))
        except Exception as err:  # noqa: BLE001 - report, keep serving
            conn.send({"analysis": f"analysis unavailable: {type(err).__name__}: {err}"})


class AnalysisProcess:
    """One child process that computes :func:`compute` jobs, one at a time."""

    def __init__(self):
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child,), name="nrotor-lab-analysis", daemon=True)
        self._proc.start()
        child.close()
        self.busy = False

    def send(self, preset_data: dict, with_trim: bool) -> None:
        self._conn.send((preset_data, with_trim))
        self.busy = True

    def poll(self) -> dict | None:
        """The result when it is there (non-blocking); raises EOFError if the child died."""
        if self.busy and self._conn.poll():
            self.busy = False
            return self._conn.recv()
        if self.busy and not self._proc.is_alive():
            raise EOFError("the analysis process ended")
        return None

    def close(self) -> None:
        self._proc.terminate()
        self._proc.join(2.0)
        self._conn.close()
