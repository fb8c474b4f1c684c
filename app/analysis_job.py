"""The slow numbers of the Analysis and Rotors tabs, computed in the dashboard's process.

:func:`analyse` runs ``nc.analyse`` (tens of milliseconds: the closed loop linearised on the
Numba kernels) with BLAS held to one thread, as :mod:`nrotor_core.simulation` does, so that
its matrix work never spreads over the cores the simulation thread needs; :func:`trim_text`
formats the true vehicle's trim (eq. 4.1) and single-failure table (milliseconds).
:mod:`app.background` calls both from its thread.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from threadpoolctl import ThreadpoolController

import nrotor_core as nc
from nrotor_core.describe import number_text

from .context import plain

_BLAS = ThreadpoolController()


@dataclass(frozen=True)
class Outcome:
    """One analysis: the ``nc.analyse`` ``result`` (None if it failed, then ``error`` says why)
    and its wall time ``seconds``."""

    result: object | None
    error: str
    seconds: float


def analyse(preset) -> Outcome:
    """``nc.analyse(preset)`` on one BLAS thread; an error is returned as text, never raised."""
    t0 = time.perf_counter()
    try:
        with _BLAS.limit(limits=1, user_api="blas"):
            result = nc.analyse(preset)
    except Exception as err:  # noqa: BLE001 - shown, not raised
        return Outcome(None, f"analysis unavailable: {type(err).__name__}: {plain(err)}", time.perf_counter() - t0)
    return Outcome(result, "", time.perf_counter() - t0)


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
