"""Reference tab: one signal per channel (x, y, z, yaw) and a quick 'step to' per axis.

A signal's fields depend on its type (constant: value; step: from, to, time; sine and
sawtooth: offset, amplitude, period; see nrotor_core/references.py), so an edit replaces
the whole ``reference:`` section with the four channels shown (waypoints are dropped).
"""

from __future__ import annotations

from nrotor_core.references import _ANGLE, _PERIOD, _POSITION, _TIME, CHANNELS
from nrotor_core.validation import Limit

from ..ranges import add_number
from ..state import on_user_change, set_quietly

TYPES = ("constant", "step", "sine", "sawtooth")
#: how long after 'now' a quick step happens [s]: after the change reaches the sim thread
STEP_LEAD_S = 0.02


def _limit(channel):
    return _ANGLE if channel == "yaw" else _POSITION


class ReferencePanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        self.waypoints_md = gui.add_markdown("", visible=False)
        self.ch = {}
        for i, c in enumerate(CHANNELS):
            lim = _limit(c)
            unit = lim.unit
            with gui.add_folder(f"{c} reference", expand_by_default=c in ("x", "z")):
                h = {
                    "type": gui.add_dropdown(f"{c} type (-)", options=TYPES, initial_value="constant"),
                    "value": add_number(gui, f"{c} value", lim, 0.0, step=0.01),
                    "initial": add_number(gui, f"{c} from", lim, 0.0, step=0.01),
                    "time": add_number(gui, f"{c} step time", _TIME, 0.0, step=0.01),
                    "amplitude": add_number(gui, f"{c} amplitude", Limit(0.0, lim.high, unit), 0.0, step=0.01),
                    "period": add_number(gui, f"{c} period", _PERIOD, 1.0, step=0.01),
                }
                for handle in h.values():
                    on_user_change(handle, lambda _v, c=c: self._send())
                h["step_to"] = add_number(gui, f"step {c} to", lim, 0.0, step=0.01)
                h["step_btn"] = gui.add_button(f"step {c}", hint=f"step the {c} reference from now to the value above")
                h["step_btn"].on_click(lambda _e, i=i, c=c: self._step(i, c))
                self.ch[c] = h
        ctx.syncers.append(self.sync)
        self.sync(ctx.preset)

    # ------------------------------------------------------------ signals <-> fields
    def _signal(self, c) -> dict:
        h = self.ch[c]
        kind = h["type"].value
        v = float(h["value"].value)
        if kind == "constant":
            return {"type": "constant", "value": v}
        if kind == "step":
            return {"type": "step", "initial": float(h["initial"].value), "final": v, "time": float(h["time"].value)}
        return {"type": kind, "offset": v, "amplitude": float(h["amplitude"].value), "period": float(h["period"].value)}

    def _show_type(self, c) -> None:
        h = self.ch[c]
        kind = h["type"].value
        unit = _limit(c).unit
        h["value"].label = f"{c} {'to' if kind == 'step' else 'offset' if kind in ('sine', 'sawtooth') else 'value'} ({unit})"
        h["initial"].visible = h["time"].visible = kind == "step"
        h["amplitude"].visible = h["period"].visible = kind in ("sine", "sawtooth")

    def _send(self) -> None:
        for c in CHANNELS:
            self._show_type(c)
        # the whole section: a merge would keep an old type's fields (and waypoints)
        self.ctx.submitter.replace(("reference",), {c: self._signal(c) for c in CHANNELS})
        self.waypoints_md.visible = False

    def _step(self, i: int, c: str) -> None:
        snap = self.ctx.engine.snapshot()
        h = self.ch[c]
        target = float(h["step_to"].value)
        set_quietly(h["type"], "step")
        set_quietly(h["initial"], round(float(snap.reference[i]), 6))
        set_quietly(h["value"], target)
        set_quietly(h["time"], round(float(snap.t) + STEP_LEAD_S, 4))
        self._send()

    def sync(self, preset) -> None:
        ref = preset.reference
        wp = ref.waypoints
        self.waypoints_md.visible = bool(wp)
        if wp:
            self.waypoints_md.content = (f"This preset flies {len(wp)} waypoints; the fields show the first. "
                                         "Editing a channel replaces the waypoints by these signals.")  # fmt: skip
        for i, c in enumerate(CHANNELS):
            h = self.ch[c]
            if wp:
                set_quietly(h["type"], "constant")
                set_quietly(h["value"], float(wp[0][1 + i]))
            else:
                s = getattr(ref, c)
                set_quietly(h["type"], s.type)
                p = s.params
                if s.type == "constant":
                    set_quietly(h["value"], float(p["value"]))
                elif s.type == "step":
                    set_quietly(h["value"], float(p["final"]))
                    set_quietly(h["initial"], float(p["initial"]))
                    set_quietly(h["time"], float(p["time"]))
                else:
                    set_quietly(h["value"], float(p["offset"]))
                    set_quietly(h["amplitude"], float(p["amplitude"]))
                    set_quietly(h["period"], float(p["period"]))
            self._show_type(c)
