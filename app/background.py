"""Slow numbers for display, off the GUI callbacks, the render loop and the simulation thread.

Closed-loop analysis (``nc.analyse``, seconds) runs in a child process
(:mod:`app.analysis_job`). The true vehicle's trim margin and failure table
(``nc.trim``, ``nc.single_failure_report``, milliseconds) are computed in this module's
thread as soon as the configuration version brings another true vehicle (a scenario's
rotor failure shows within a poll, never behind a running analysis), and the Rotors tab
says when the vehicle has crashed. The step metrics of the last step
(``nrotor_core.metrics.channel_metrics`` on the engine's history) are computed here too.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from .analysis_job import AnalysisProcess, compute, trim_text
from .panels.analysis import format_steps
from .plots import history_view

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


class Background:
    """Slow display numbers: trim at once and analysis (debounced) when the configuration changes,
    step metrics each second.

    Analysis runs in :class:`~app.analysis_job.AnalysisProcess` (another process, so it never
    holds this process's GIL); if it cannot start or dies, it runs in this thread.
    """

    POLL_S = 0.1
    DEBOUNCE_S = 0.3
    STEPS_EVERY_S = 1.0

    def __init__(self, engine, analysis_panel, rotors_panel, *, use_process: bool = True):
        self.engine = engine
        self.analysis_panel = analysis_panel
        self.rotors_panel = rotors_panel
        self.use_process = use_process
        self._worker = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="nrotor-lab-background", daemon=True)
        #: configuration version whose true vehicle the Rotors tab's trim shows (tests)
        self.trim_version: int | None = None

    def start(self):
        if self.use_process:
            try:
                self._worker = AnalysisProcess()
            except Exception:
                log.warning("no analysis process; computing the analysis in-process", exc_info=True)
        self._thread.start()

    def stop(self):
        self._stop.set()
        self._thread.join(2.0)
        if self._worker is not None:
            self._worker.close()

    def _show(self, texts: dict) -> None:
        self.analysis_panel.show_analysis(texts["analysis"])

    def _trim(self, version: int, vehicle, shown: dict | None) -> dict:
        """The trim and failure table of ``vehicle`` (plain data ``shown`` last time)."""
        data = vehicle.to_dict()
        if data != shown:
            self.rotors_panel.show_trim(*trim_text(vehicle))
        self.trim_version = version
        return data

    def _run(self):
        shown_cfg = None  # what the analysis shows or is being computed for
        shown_vehicle, trim_version, data, data_version = None, None, None, None
        changed_at = None
        next_steps = 0.0
        while not self._stop.wait(self.POLL_S):
            try:
                cfg = self.engine.configuration
                if cfg.version != trim_version:
                    shown_vehicle = self._trim(cfg.version, cfg.preset.vehicle, shown_vehicle)
                    trim_version = cfg.version
                show_crash = getattr(self.rotors_panel, "show_crash", None)
                if show_crash is not None:
                    show_crash(self.engine.crash)
                if self._worker is not None:
                    try:
                        texts = self._worker.poll()
                    except (EOFError, OSError):
                        log.warning("the analysis process ended; computing the analysis in-process")
                        self._worker, texts = None, None
                        shown_cfg = None
                    if texts:
                        self._show(texts)
                busy = self._worker is not None and self._worker.busy
                if cfg.version != data_version:
                    data, data_version = cfg.preset.to_dict(), cfg.version
                if data != shown_cfg and not busy:
                    changed_at = changed_at or time.monotonic()
                    if shown_cfg is None or time.monotonic() - changed_at >= self.DEBOUNCE_S:
                        shown_cfg, changed_at = data, None
                        if self._worker is not None:
                            self._worker.send(data, False)
                        else:
                            self._show(compute(data, False))
                now = time.monotonic()
                if now >= next_steps:
                    next_steps = now + self.STEPS_EVERY_S
                    metrics, window = last_step_metrics(self.engine.history())
                    if metrics:
                        self.analysis_panel.show_steps(format_steps(metrics, round(window)))
            except Exception:
                log.exception("background computation failed")
