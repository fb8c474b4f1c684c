"""What every panel shares: the engine, the submitter, the bound controls, the viser server and a few helpers."""

from __future__ import annotations

import functools
import logging
import re
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

log = logging.getLogger("nrotor-lab")

#: Speed range of ``Engine.set_speed`` (interface contract in nrotor_core/engine.py).
SPEED_RANGE = (0.1, 10.0)

#: every ASCII punctuation character (each one can start Markdown or HTML syntax)
_PUNCTUATION = re.compile(r"[!-/:-@\[-`{-~]")
#: what GitHub-flavoured Markdown turns into a link even when escaped: ``scheme://``, ``www.``, ``a@b.c``
_AUTOLINK = re.compile(r"(&#58;&#47;&#47;|(?<=www)&#46;|&#64;)", re.IGNORECASE)
#: an empty element: splits the text node, so no autolink spans it, and shows nothing
_BREAK = "<span></span>"


def plain(text) -> str:
    """``text`` as literal Markdown for viser's markdown: no emphasis, link, image, HTML tag,
    entity, list or heading is made of it (a preset's name or description, a file name, an
    error message quoting a YAML value: text from any browser tab, shown in all of them).

    Every ASCII punctuation character becomes a numeric character reference (``*`` ->
    ``&#42;``), and an empty ``<span>`` goes before ``://``, after ``www`` and before ``@``:
    viser's Markdown (remark-gfm) turns ``http://x``, ``www.x`` and ``a@b.c`` in the *decoded*
    text into links, which no escape prevents, but an element between the characters does.
    Runs of white space, line breaks included, become one space: a break followed by an
    indented line would make a code block, two breaks a new paragraph. The words read
    exactly as given, on one line.
    """
    one_line = " ".join(str(text).split())
    return _AUTOLINK.sub(lambda m: _BREAK + m.group(), _PUNCTUATION.sub(lambda m: f"&#{ord(m.group())};", one_line))


@dataclass
class Context:
    """Shared by the panels. ``gui`` is ``server.gui``: handles made on it are the same in every tab."""

    server: object
    engine: object
    submitter: object
    shipped_dir: Path
    #: where this dashboard's user saves presets (None: :func:`nrotor_core.userpresets.user_preset_dir`;
    #: a classroom gives each student a folder of their own)
    user_dir: Path | None = None
    #: callables(preset) run whenever the configuration changes, for what is not a bound control
    #: (texts, tables); :class:`app.bindings.Follower` runs them, so does :meth:`sync_all`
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

    @functools.cached_property
    def bindings(self):
        """The bound controls (:class:`app.bindings.Bindings`), made on first use."""
        from .bindings import Bindings

        return Bindings(self.engine, self.submitter, self.gui, self.rebuild_lock)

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
        """Show the engine's configuration in every control now (ranges re-centred), edits in
        flight forgotten: after a preset load or a refused change. ``preset`` is accepted for
        callers that pass the one they just loaded; what is shown is the engine's."""
        from .bindings import View

        view = View.of(self.engine.configuration)
        self.bindings.release()
        self.bindings.refresh(view, recentre=True)
        for sync in list(self.syncers):
            try:
                sync(view.preset)
            except Exception:
                log.exception("syncing a panel failed")

    def on_layout(self, fn: Callable) -> None:
        self.layout_listeners.append(fn)


def header_text(preset) -> str:
    """The page header: the preset's name as a heading and its description, both shown as text."""
    text = f"#### {plain(preset.name)}"
    description = " ".join(str(getattr(preset, "description", "") or "").split())
    return text + (f"\n\n{plain(description)}" if description else "")
