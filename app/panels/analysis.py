"""Analysis tab: closed-loop eigenvalues and margins per channel, the inner/outer separation
ratio, and the step metrics of the last step. The numbers come from ``nc.analyse`` and
``nrotor_core.metrics.channel_metrics``, run by :mod:`app.background` (never in a GUI
callback or the simulation thread); this module only formats them.
"""

from __future__ import annotations

import math

import numpy as np

SEPARATION_WARNING = 5.0


def _fmt(x, spec=".3g", unit=""):
    if x is None:
        return "–"
    try:
        xf = float(x)
    except (TypeError, ValueError):
        return str(x)
    if math.isinf(xf):
        return "∞"
    if math.isnan(xf):
        return "–"
    return f"{xf:{spec}}{unit}"


def _eig(e) -> str:
    e = complex(e)
    if abs(e.imag) < 1e-9 * max(1.0, abs(e.real)):
        return f"{e.real:.3g}"
    return f"{e.real:.3g}±{abs(e.imag):.3g}j"


def format_analysis(result) -> str:
    """Markdown of an ``nc.analyse`` result: verdict, separation ratio, one line per channel."""
    lines = [f"Closed loop: {'**stable**' if result.stable else '**UNSTABLE**'}."]
    ratio = getattr(result, "separation_ratio", None)
    if ratio is not None:
        warn = (f" ⚠ **below {SEPARATION_WARNING:g}**: the inner loop is not much faster than the outer "
                "one, so the cascade's design assumption (sec. 4.3) does not hold.") if ratio < SEPARATION_WARNING else ""  # fmt: skip
        lines.append(f"Inner/outer separation ratio: **{_fmt(ratio)}**{warn}")
    lines.append("")
    for name, ch in result.channels.items():
        eig = np.asarray(getattr(ch, "eigenvalues", []), dtype=complex).ravel()
        eig = sorted((e for e in eig if e.imag >= -1e-12), key=lambda e: -e.real)  # pairs once, slowest first
        poles = ", ".join(_eig(e) for e in eig[:3]) + (" ..." if len(eig) > 3 else "")
        gm = getattr(ch, "gain_margin", None)
        gm_txt = (f"{gm:.3g} ({20 * math.log10(gm):+.3g} dB)" if gm is not None and np.isfinite(gm) and gm > 0
                  else _fmt(gm))  # fmt: skip
        verdict = "stable" if ch.stable else "**unstable**"
        lines.append(f"- **{name}**: {verdict} · poles {poles} 1/s · gain margin {gm_txt} · "
                     f"phase margin {_fmt(getattr(ch, 'phase_margin_deg', None), '.3g', '°')}")  # fmt: skip
    return "\n".join(lines)


def format_steps(metrics: dict, window_s: float) -> str:
    """Markdown of the step metrics per channel (``{channel: channel_metrics dict or None}``)."""
    lines = [f"Last step per channel (history of the last {window_s:g} s; 'step to' in the Reference tab):", ""]
    for name, m in metrics.items():
        unit = "rad" if name == "yaw" else "m"
        if not m or not m.get("step"):
            rms = _fmt(m.get("rms_error") if m else None, ".3g", f" {unit}")
            lines.append(f"- **{name}**: no single step · RMS tracking error {rms}")
            continue
        settling = _fmt(m["settling_time"], ".3g", " s") if m["settling_time"] is not None else "not settled yet"
        lines.append(
            f"- **{name}**: step {_fmt(m['step_size'], '+.3g', ' ' + unit)} at {m['step_time']:.2f} s · "
            f"rise {_fmt(m['rise_time'], '.3g', ' s')} · overshoot {_fmt(m['overshoot_percent'], '.3g', ' %')} · "
            f"settling (2 %) {settling} · steady-state error {_fmt(m['steady_state_error'], '.3g', ' ' + unit)} · "
            f"RMS {_fmt(m['rms_error'], '.3g', ' ' + unit)}"
        )  # fmt: skip
    return "\n".join(lines)


class AnalysisPanel:
    def __init__(self, ctx):
        gui = ctx.gui
        self.analysis_md = gui.add_markdown("analysis: computing...")
        self.steps_md = gui.add_markdown("")

    def show_analysis(self, text: str) -> None:
        if self.analysis_md.content != text:
            self.analysis_md.content = text

    def show_steps(self, text: str) -> None:
        if self.steps_md.content != text:
            self.steps_md.content = text
