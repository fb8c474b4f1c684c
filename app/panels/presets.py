"""Presets tab: load a shipped or saved preset, save as, download and upload YAML.

A loaded preset replaces the whole configuration and starts a clean flight from its initial
state (``Engine.load_preset``): flying even if the last run had crashed or was paused, and
the listeners in :attr:`PresetsPanel.loaded` (the dashboard: fresh plots, every tab's camera
re-framed on the new vehicle) are told. Then every control shows it. A file that does not
validate changes nothing: its message (field path and line) is shown and the flight goes on.
"""

from __future__ import annotations

import logging
import re

import nrotor_core as nc
from nrotor_core.userpresets import (
    check_name,
    list_presets,
    save_user_preset,
    user_preset_dir,
)

from ..context import plain
from ..state import set_quietly

log = logging.getLogger("nrotor-lab")


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "preset"


class PresetsPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        self.entries = {}
        #: callables(preset) run in the Submitter's worker after a load has started the new flight
        self.loaded: list = []
        self.choice = gui.add_dropdown("preset (-)", options=("-",), initial_value="-")
        self.load = gui.add_button("load", hint="replace the configuration and restart the flight")
        self.load.on_click(lambda e: self._load(self.choice.value, e.client))
        gui.add_divider()
        self.name = gui.add_text("save as (name)", initial_value="", hint="letters, digits, space, _ . - (1-64)")
        self.save = gui.add_button("save")
        self.save.on_click(lambda e: self._save(self.name.value, e.client))
        gui.add_markdown(f"Saved presets go to `{ctx.user_dir or user_preset_dir()}`.")
        gui.add_divider()
        self.download = gui.add_button("download YAML", hint="the current configuration as a preset file")
        self.download.on_click(lambda e: self._download(e.client))
        self.upload = gui.add_upload_button(
            "upload YAML", mime_type="*/*", hint="load a preset file from your computer"
        )
        self.upload.on_upload(lambda e: self._upload(e.target.value, e.client))
        self.message = gui.add_markdown("")
        self.refresh()

    # ------------------------------------------------------------ list
    def refresh(self, select: str | None = None) -> None:
        entries = list_presets(self.ctx.shipped_dir, self.ctx.user_dir)
        self.entries = {e.label: e for e in entries}
        options = tuple(self.entries) or ("-",)
        current = select or self.choice.value
        self.choice.options = options
        src = getattr(self.ctx.preset, "source", None)
        if current not in options and src:
            current = next((lab for lab, e in self.entries.items() if str(e.path) == str(src)), None)
        set_quietly(self.choice, current if current in options else options[0])

    def _say(self, text: str, *, error: bool = False, client=None) -> None:
        self.message.content = ("**Error:** " if error else "") + plain(text)
        self.ctx.notify("Presets", text, error=error, client=client)

    # ------------------------------------------------------------ actions
    def _apply(self, preset, what: str, client) -> None:
        def run():
            eng = self.ctx.engine
            eng.load_preset(preset)
            if eng.status != "running":  # after a crash or a pause: a load flies from the start
                eng.resume()
            for fn in list(self.loaded):
                try:
                    fn(preset)
                except Exception:
                    log.exception("a preset-load listener failed")
            self.ctx.sync_all(preset)
            self._say(f"Loaded {what}: {preset.name}.", client=client)

        self.ctx.submitter.call("load", run)

    def _load(self, label: str, client) -> None:
        entry = self.entries.get(label)
        if entry is None:
            return
        try:
            preset = nc.load_preset(entry.path)
        except nc.PresetError as err:
            self._say(str(err), error=True, client=client)
            return
        self._apply(preset, f"'{label}'", client)

    def _save(self, name: str, client, overwrite: bool = False) -> None:
        name = name.strip() if isinstance(name, str) else name
        try:
            check_name(name)
            preset = self.ctx.engine.preset
            preset = preset.replace(name=name, source=None)
            path = save_user_preset(preset, name, overwrite=overwrite, shipped_dir=self.ctx.shipped_dir,
                                    user_dir=self.ctx.user_dir)  # fmt: skip
        except nc.PresetError as err:
            if "already exists" in str(err) and not overwrite and client is not None:
                self._confirm_overwrite(name, client)
                return
            self._say(str(err), error=True, client=client)
            return
        self.refresh(select=f"{name} (saved)")
        self._say(f"Saved '{name}' to {path}.", client=client)

    def _confirm_overwrite(self, name: str, client) -> None:
        """Ask the browser tab that clicked 'save' (a modal there only)."""
        with client.gui.add_modal(f"Overwrite '{name}'?") as modal:
            client.gui.add_markdown(
                f"A saved preset named **{name}** exists. Replace it with the current configuration?"
            )
            yes = client.gui.add_button("overwrite", color="red")
            no = client.gui.add_button("cancel")

            def _yes(_e):
                modal.close()
                self._save(name, client, overwrite=True)

            yes.on_click(_yes)
            no.on_click(lambda _e: modal.close())

    def _download(self, client) -> None:
        if client is None:
            return
        preset = self.ctx.engine.preset
        data = nc.dump_preset(preset).encode("utf-8")
        client.send_file_download(f"{_slug(preset.name)}.yaml", data, save_immediately=True)

    def _upload(self, uploaded, client) -> None:
        name = getattr(uploaded, "name", "upload.yaml")
        try:
            preset = nc.parse_preset(uploaded.content, source=name)
        except nc.PresetError as err:
            self._say(f"{name} was not loaded: {err}", error=True, client=client)
            return
        except Exception as err:  # a validator bug: still answer the tab (not only the server log)
            log.exception("validating the upload %s failed", name)
            self._say(f"{name} was not loaded: it could not be read ({type(err).__name__}: {err})", error=True,
                      client=client)  # fmt: skip
            return
        self._apply(preset, f"upload {name}", client)
