"""Slow numbers for display, off the GUI callbacks, the render loop and the simulation thread.

One thread polls the engine's configuration version every :attr:`Background.POLL_S`. When
it changes, first the true vehicle's trim margin and failure table (``nc.trim``,
``nc.single_failure_report``, milliseconds) if the vehicle is another one (a scenario's
rotor failure shows within a poll), then the closed-loop analysis (``nc.analyse``, tens of
milliseconds, :func:`app.analysis_job.analyse`) if anything it depends on changed: the
latest configuration wins, versions that came and went during an analysis are skipped.
The Rotors tab says when the vehicle has crashed, and the step metrics of the last step
(``nrotor_core.metrics.channel_metrics`` on the engine's history) are computed each second.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from .analysis_job import analyse, trim_text
from .chart_content import history_view
from .panels.analysis import format_steps

log = logging.getLogger("nrotor-lab")

CHANNELS = (("x", 0, False), ("y", 1, False), ("z", 2, False), ("yaw", 3, True))


def last_step_metrics(hist: dict) -> tuple[dict, float]:
    """``channel_metrics`` of each channel from just before its last reference jump."""
    from nrotor_core.metrics import channel_metrics

    view = history_view(hist)
    if view is None:
        return {}, 0.0
    t = view["t"]
    window = float(t[-1] - t[0]) if len(t) else 0.0
    ys = {"x": view["position"][:, 0], "y": view["position"][:, 1], "z": view["position"][:, 2],
          "yaw": view["attitude"][:, 2]}  # fmt: skip
    out = {}
    for name, col, angle in CHANNELS:
        r = view["reference"][:, col]
        y = ys[name]
        if not np.all(np.isfinite(r)):
            out[name] = None
            continue
        jumps = np.flatnonzero(np.abs(np.diff(r)) > 1e-9)
        k0 = int(jumps[-1]) if len(jumps) else 0
        # a steadily moving reference (sine) has jumps everywhere: report tracking only
        if len(jumps) > 3:
            out[name] = channel_metrics(t, y, r, angle=angle) | {"step": False}
            continue
        out[name] = channel_metrics(t[k0:], y[k0:], r[k0:], angle=angle)
    return out, window


#: the parts of a preset ``nc.analyse`` reads (a new reference or scenario leaves the analysis as it is)
ANALYSED = ("vehicle", "controller", "simulation", "estimation")


def analysed_part(preset) -> dict:
    """What of ``preset`` the analysis depends on, as plain data."""
    data = preset.to_dict()
    return {key: data.get(key) for key in ANALYSED}


class Background:
    """Slow display numbers: trim and analysis when the configuration changes, step metrics each second."""

    POLL_S = 0.02
    STEPS_EVERY_S = 1.0

    def __init__(self, engine, analysis_panel, rotors_panel):
        self.engine = engine
        self.analysis_panel = analysis_panel
        self.rotors_panel = rotors_panel
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="nrotor-lab-background", daemon=True)
        #: configuration version whose true vehicle the Rotors tab's trim shows (tests)
        self.trim_version: int | None = None
        #: configuration version the Analysis tab shows (tests, benchmark)
        self.analysis_version: int | None = None
        #: wall seconds of each analysis (benchmark)
        self.analysis_seconds: list = []

    def start(self):
        self._thread.start()

    def stop(self):
        self._stop.set()
        self._thread.join(2.0)

    def _trim(self, version: int, vehicle, shown: dict | None) -> dict:
        """The trim and failure table of ``vehicle`` (plain data ``shown`` last time)."""
        data = vehicle.to_dict()
        if data != shown:
            self.rotors_panel.show_trim(*trim_text(vehicle))
        self.trim_version = version
        return data

    def _analyse(self, version: int, preset) -> None:
        out = analyse(preset)
        self.analysis_seconds.append(out.seconds)
        del self.analysis_seconds[:-1000]
        if out.result is None:
            self.analysis_panel.show_analysis(out.error)
        else:
            self.analysis_panel.show_result(out.result, preset, version, out.seconds)
        self.analysis_version = version

    def _run(self):
        shown_vehicle, seen_version, analysed = None, None, None
        next_steps = 0.0
        while not self._stop.wait(self.POLL_S):
            try:
                cfg = self.engine.configuration
                if cfg.version != seen_version:
                    seen_version = cfg.version
                    shown_vehicle = self._trim(cfg.version, cfg.preset.vehicle, shown_vehicle)
                    part = analysed_part(cfg.preset)
                    if part != analysed:
                        analysed = part  # (once, even if showing it fails)
                        self._analyse(cfg.version, cfg.preset)
                    else:
                        self.analysis_version = cfg.version
                show_crash = getattr(self.rotors_panel, "show_crash", None)
                if show_crash is not None:
                    show_crash(self.engine.crash)
                now = time.monotonic()
                if now >= next_steps:
                    next_steps = now + self.STEPS_EVERY_S
                    metrics, window = last_step_metrics(self.engine.history())
                    if metrics:
                        self.analysis_panel.show_steps(format_steps(metrics, round(window)))
            except Exception:
                log.exception("background computation failed")
