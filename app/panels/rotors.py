"""Rotors tab: efficiency (0-1) and a fail toggle per rotor, with the trim margin that results.

Efficiency and failure act on the true vehicle only (``Engine.set_rotor_efficiency``,
``fail_rotor``, ``repair_rotor``): the controller is not told. The trim margin and the
hover verdict (``nc.trim``, ``nc.single_failure_report``) are computed by the analysis
worker, off the GUI and simulation threads.
"""

from __future__ import annotations

from nrotor_core.validation import LIMITS

from ..ranges import add_slider
from ..state import on_user_change, set_quietly


class RotorsPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        gui.add_markdown("Damage or fail a rotor of the true vehicle; the controller does not know.")
        self.folder = gui.add_folder("rotors", expand_by_default=True)
        self.eff, self.fail = [], []
        self._build(ctx.preset.vehicle)
        self.trim_md = gui.add_markdown("trim: computing...")
        self.failure_md = gui.add_markdown("")
        ctx.syncers.append(self.sync)
        ctx.on_layout(self._build)

    def _build(self, vehicle) -> None:
        with self.ctx.rebuild_lock:
            if len(self.eff) == vehicle.n_rotors:
                return
            self._rebuild(vehicle)

    def _rebuild(self, vehicle) -> None:
        for h in self.eff + self.fail:
            h.remove()
        self.eff, self.fail = [], []
        gui = self.ctx.gui
        with self.folder:
            for i, r in enumerate(vehicle.rotors):
                failed = r.efficiency <= 0.0
                e = add_slider(gui, f"rotor {i + 1} efficiency", LIMITS["rotor.efficiency"], 1.0 if failed else r.efficiency,
                               full=True, hint="produced thrust and drag torque per unit command")  # fmt: skip
                e.disabled = failed
                f = gui.add_checkbox(f"rotor {i + 1} failed (-)", initial_value=failed)
                on_user_change(e, lambda v, i=i: self._set_efficiency(i, float(v)))
                on_user_change(f, lambda v, i=i: self._set_failed(i, bool(v)))
                self.eff.append(e)
                self.fail.append(f)

    def _set_efficiency(self, i: int, value: float) -> None:
        eng = self.ctx.engine
        self.ctx.submitter.call(("efficiency", i), lambda: eng.set_rotor_efficiency(i, value))

    def _set_failed(self, i: int, failed: bool) -> None:
        eng = self.ctx.engine
        self.eff[i].disabled = failed
        if failed:
            self.ctx.submitter.call(("fail", i), lambda: eng.fail_rotor(i))
        else:
            def repair():
                eng.repair_rotor(i).wait(2.0)
                set_quietly(self.eff[i], float(eng.preset.vehicle.rotors[i].efficiency))

            self.ctx.submitter.call(("fail", i), repair)

    def sync(self, preset) -> None:
        v = preset.vehicle
        self._build(v)
        for i, r in enumerate(v.rotors):
            failed = r.efficiency <= 0.0
            set_quietly(self.fail[i], failed)
            self.eff[i].disabled = failed
            if not failed:
                set_quietly(self.eff[i], float(r.efficiency))

    def show_trim(self, text: str, failures: str) -> None:
        """Called by the analysis worker with the margin of the current true vehicle."""
        if self.trim_md.content != text:
            self.trim_md.content = text
        if self.failure_md.content != failures:
            self.failure_md.content = failures
