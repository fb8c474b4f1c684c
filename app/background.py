"""Slow numbers for display, off the GUI callbacks, the render loop and the simulation thread.

Closed-loop analysis (``nc.analyse``, seconds) and the true vehicle's trim margin
(``nc.trim``, ``nc.single_failure_report``) run in a child process
(:mod:`app.analysis_job`); the step metrics of the last step
(``nrotor_core.metrics.channel_metrics`` on the engine's history, milliseconds) in this
module's thread.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from .analysis_job import AnalysisProcess, compute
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
    """Slow display numbers: analysis and trim when the configuration changes, step metrics each second.

    Analysis and trim run in :class:`~app.analysis_job.AnalysisProcess` (another process, so
    they never hold this process's GIL); if it cannot start or dies, they run in this thread.
    """

    POLL_S = 0.25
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
        if "trim" in texts:
            self.rotors_panel.show_trim(texts["trim"], texts["failures"])

    def _run(self):
        shown_cfg, shown_vehicle = None, None  # what the panels show or are being computed for
        changed_at = None
        next_steps = 0.0
        while not self._stop.wait(self.POLL_S):
            try:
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
                data = self.engine.preset.to_dict()
                if data != shown_cfg and not busy:
                    changed_at = changed_at or time.monotonic()
                    if shown_cfg is None or time.monotonic() - changed_at >= self.DEBOUNCE_S:
                        with_trim = data["vehicle"] != shown_vehicle
                        shown_cfg, shown_vehicle, changed_at = data, data["vehicle"], None
                        if self._worker is not None:
                            self._worker.send(data, with_trim)
                        else:
                            self._show(compute(data, with_trim))
                now = time.monotonic()
                if now >= next_steps:
                    next_steps = now + self.STEPS_EVERY_S
                    metrics, window = last_step_metrics(self.engine.history())
                    if metrics:
                        self.analysis_panel.show_steps(format_steps(metrics, round(window)))
            except Exception:
                log.exception("background computation failed")
