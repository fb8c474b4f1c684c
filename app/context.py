"""What every panel shares: the engine, the submitter, the viser server and a few helpers."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger("nrotor-lab")

#: Speed range of ``Engine.set_speed`` (interface contract in nrotor_core/engine.py).
SPEED_RANGE = (0.1, 10.0)


@dataclass
class Context:
    """Shared by the panels. ``gui`` is ``server.gui``: handles made on it are the same in every tab."""

    server: object
    engine: object
    submitter: object
    shipped_dir: Path
    #: callables run after a whole new configuration (a preset load) to refresh every control
    syncers: list = field(default_factory=list)
    #: callables(vehicle) run when the rotor layout changes (rotor count or geometry)
    layout_listeners: list = field(default_factory=list)
    #: held while controls are removed and rebuilt (the render loop and a preset load may both do it)
    rebuild_lock: threading.RLock = field(default_factory=threading.RLock)

    @property
    def gui(self):
        return self.server.gui

    @property
    def preset(self):
        return self.engine.preset

    def notify(self, title: str, body: str, *, error: bool = False, client=None) -> None:
        """A notification in one browser tab (``client``) or in all of them."""
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for c in clients:
            try:
                c.add_notification(title, body, color="red" if error else "blue", auto_close_seconds=8.0,
                                   with_close_button=True)  # fmt: skip
            except Exception:
                log.debug("notification failed", exc_info=True)

    def sync_all(self, preset=None) -> None:
        """Show ``preset`` (default: the engine's) in every control, without it counting as edits."""
        preset = preset or self.engine.preset
        for sync in self.syncers:
            try:
                sync(preset)
            except Exception:
                log.exception("syncing a panel failed")

    def on_layout(self, fn: Callable) -> None:
        self.layout_listeners.append(fn)
