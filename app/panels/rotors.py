"""Rotors tab: efficiency (0-1) and a fail toggle per rotor, with the trim margin that results.

Efficiency and failure act on the true vehicle only (``Engine.set_rotor_efficiency``,
``fail_rotor``, ``repair_rotor``): the controller is not told. Both controls are bound to
``vehicle.rotors[i].efficiency`` (:mod:`app.bindings`), so a scenario's failure shows here.
The trim margin and the hover verdict (``nc.trim``, ``nc.single_failure_report``) are
computed by :mod:`app.background` for every new configuration, and it says so when the
vehicle has crashed.
"""

from __future__ import annotations

from nrotor_core.validation import LIMITS

from ..bindings import KEEP, Call
from ..context import plain


def crash_words(crash) -> str | None:
    """Plain text: why and when the vehicle crashed (``Engine.crash``), or None."""
    if crash is None:
        return None
    reason = getattr(crash, "reason", None) or str(crash)
    t = getattr(crash, "time", None)
    when = f" at t = {t:.2f} s" if isinstance(t, (int, float)) else ""
    return f"The vehicle has crashed{when}: {reason}. Reset (Sim tab) to fly again."


class RotorsPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        gui.add_markdown("Damage or fail a rotor of the true vehicle; the controller does not know.")
        self.folder = gui.add_folder("rotors", expand_by_default=True)
        self.eff, self.fail = [], []
        self._build(ctx.bindings.view.preset.vehicle)
        self.crash_md = gui.add_markdown("", visible=False)
        self._crash_told = None
        self.trim_md = gui.add_markdown("trim: computing...")
        self.failure_md = gui.add_markdown("")
        ctx.bindings.after(self._after_refresh)
        ctx.on_layout(self._build)

    def _build(self, vehicle) -> None:
        with self.ctx.rebuild_lock:
            if len(self.eff) == vehicle.n_rotors:
                return
            self._rebuild(vehicle.n_rotors)

    def _rebuild(self, n_rotors: int) -> None:
        b = self.ctx.bindings
        b.unbind(self.eff + self.fail)
        for h in self.eff + self.fail:
            h.remove()
        self.eff, self.fail = [], []
        eng = self.ctx.engine
        with self.folder:
            for i in range(n_rotors):
                path = ("vehicle", "rotors", i, "efficiency")

                def efficiency(view, path=path):  # a failed rotor's slider keeps its last value, greyed out
                    e = view.at(path)
                    return KEEP if e is KEEP or e is None or e <= 0.0 else float(e)

                e = b.slider(path, f"rotor {i + 1} efficiency", LIMITS["rotor.efficiency"], full=True,
                             hint="produced thrust and drag torque per unit command", read=efficiency,
                             write=lambda v, _view, i=i: Call(("efficiency", i),
                                                              lambda v=float(v): eng.set_rotor_efficiency(i, v)))  # fmt: skip

                def failed(view, path=path):
                    e = view.at(path)
                    return e if e is KEEP else (e or 0.0) <= 0.0

                f = b.checkbox(path, f"rotor {i + 1} failed", read=failed,
                               write=lambda on, _view, i=i: self._failed_request(i, bool(on)))  # fmt: skip
                if f.value:
                    e.value = 1.0
                e.disabled = bool(f.value)
                self.eff.append(e)
                self.fail.append(f)

    def _failed_request(self, i: int, failed: bool) -> Call:
        eng = self.ctx.engine
        self.eff[i].disabled = failed
        if failed:
            return Call(("fail", i), lambda: eng.fail_rotor(i))
        return Call(("fail", i), lambda: eng.repair_rotor(i))

    def _after_refresh(self, view) -> None:
        for e, f in zip(list(self.eff), list(self.fail), strict=False):
            if e.disabled != bool(f.value):
                e.disabled = bool(f.value)

    def show_trim(self, text: str, failures: str) -> None:
        """Called by the analysis worker with the margin of the current true vehicle."""
        if self.trim_md.content != text:
            self.trim_md.content = text
        if self.failure_md.content != failures:
            self.failure_md.content = failures

    def show_crash(self, crash) -> None:
        """Say the vehicle has crashed (``Engine.crash``), here and once in a notification in every
        tab (a preset that crashes as soon as it is loaded says so wherever the user is); None:
        it flies."""
        words = crash_words(crash)
        if words:
            text = f"**{plain(words)}** The trim below is the configuration's."
            if self.crash_md.content != text:
                self.crash_md.content = text
            if not self.crash_md.visible:
                self.crash_md.visible = True
            if words != self._crash_told:
                self._crash_told = words
                self.ctx.notify("Crashed", words, error=True)
        else:
            self._crash_told = None
            if self.crash_md.visible:
                self.crash_md.visible = False
