"""Reference tab: one signal per channel (x, y, z, yaw) and a quick 'step to' per axis.

A signal's fields depend on its type (constant: value; step: from, to, time; sine and
sawtooth: offset, amplitude, period; see nrotor_core/config/reference.py). Each box is bound
to one parameter of its channel's signal (:mod:`app.bindings`) and sends just that, e.g.
``{"reference": {"x": {"final": 1.5}}}``; a new type replaces the channel's signal whole
(``Replace``), made of the boxes of that channel. A preset flying waypoints shows the first
one; editing a channel then replaces the waypoints by the four signals shown.
"""

from __future__ import annotations

from nrotor_core.changes import Replace
from nrotor_core.references import _ANGLE, _PERIOD, _POSITION, _TIME, CHANNELS
from nrotor_core.validation import Limit

from ..bindings import KEEP
from ..ranges import add_number
from ..state import set_quietly

TYPES = ("constant", "step", "sine", "sawtooth")
#: how long after 'now' a quick step happens [s]: after the change reaches the sim thread
STEP_LEAD_S = 0.02
#: which box shows which parameter of each signal type
FIELDS = {
    "constant": {"value": "value"},
    "step": {"value": "final", "initial": "initial", "time": "time"},
    "sine": {"value": "offset", "amplitude": "amplitude", "period": "period"},
    "sawtooth": {"value": "offset", "amplitude": "amplitude", "period": "period"},
}


def _limit(channel):
    return _ANGLE if channel == "yaw" else _POSITION


class ReferencePanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        b = ctx.bindings
        self.waypoints_md = gui.add_markdown("", visible=False)
        self.ch = {}
        for i, c in enumerate(CHANNELS):
            lim = _limit(c)
            with gui.add_folder(f"{c} reference", expand_by_default=c in ("x", "z")):
                h = {"type": b.dropdown(("reference", c, "type"), f"{c} type", TYPES,
                                        read=lambda view, c=c: self._type(view, c),
                                        write=lambda kind, view, c=c: self._send_type(view, c, kind))}  # fmt: skip
                for box, name, limit, default in (("value", f"{c} value", lim, 0.0), ("initial", f"{c} from", lim, 0.0),
                                                  ("time", f"{c} step time", _TIME, 0.0),
                                                  ("amplitude", f"{c} amplitude", Limit(0.0, lim.high, lim.unit), 0.0),
                                                  ("period", f"{c} period", _PERIOD, 1.0)):  # fmt: skip
                    h[box] = b.number(("reference", c, box), name, limit, step=0.01,
                                      read=lambda view, c=c, box=box, default=default: self._param(view, c, box, default),
                                      write=lambda v, view, c=c, box=box: self._send_param(view, c, box, float(v)))  # fmt: skip
                h["step_to"] = add_number(gui, f"step {c} to", lim, 0.0, step=0.01)
                h["step_btn"] = gui.add_button(f"step {c}", hint=f"step the {c} reference from now to the value above")
                h["step_btn"].on_click(lambda _e, i=i, c=c: self._step(i, c))
                self.ch[c] = h
        b.after(self._after_refresh)
        self._after_refresh(b.view)

    # ------------------------------------------------------------ signals <-> fields
    @staticmethod
    def _type(view, c) -> str:
        signal = view.at(("reference", c))
        return signal["type"] if isinstance(signal, dict) else "constant"

    @staticmethod
    def _param(view, c, box, default):
        """What box ``box`` of channel ``c`` shows: the parameter it stands for in the signal's type
        (KEEP for a box the type does not have: it keeps its value, hidden)."""
        wp = view.at(("reference", "waypoints"))
        if wp:
            return float(wp[0][c]) if box == "value" else KEEP
        signal = view.at(("reference", c))
        if not isinstance(signal, dict):
            return KEEP
        key = FIELDS[signal["type"]].get(box)
        return float(signal[key]) if key is not None else KEEP

    def _signal(self, c, kind: str | None = None) -> dict:
        """Channel ``c``'s signal of type ``kind`` (default: the type shown) made of its boxes."""
        h = self.ch[c]
        kind = kind or h["type"].value
        return {"type": kind, **{key: float(h[box].value) for box, key in FIELDS[kind].items()}}

    def _send_type(self, view, c, kind) -> dict:
        self._show_type(c, kind)
        if view.at(("reference", "waypoints")):
            return self._all_channels()
        return {"reference": {c: Replace(self._signal(c, kind))}}

    def _send_param(self, view, c, box, value) -> dict | None:
        if view.at(("reference", "waypoints")):
            return self._all_channels()
        key = FIELDS[self.ch[c]["type"].value].get(box)
        if key is None:
            return None
        return {"reference": {c: {key: value}}}

    def _all_channels(self) -> dict:
        """The four signals shown, replacing the waypoints."""
        self.waypoints_md.visible = False
        return {"reference": {"waypoints": None, **{c: Replace(self._signal(c)) for c in CHANNELS}}}

    def _show_type(self, c, kind=None) -> None:
        h = self.ch[c]
        kind = kind or h["type"].value
        unit = _limit(c).unit
        name = {"step": "to", "sine": "offset", "sawtooth": "offset"}.get(kind, "value")
        text = f"{c} {name} ({unit})"
        if h["value"].label != text:
            h["value"].label = text
        for box, want in (("initial", kind == "step"), ("time", kind == "step"),
                          ("amplitude", kind in ("sine", "sawtooth")), ("period", kind in ("sine", "sawtooth"))):  # fmt: skip
            if h[box].visible != want:
                h[box].visible = want

    def _step(self, i: int, c: str) -> None:
        """From now to 'step to': a step signal starting at the reference flown now."""
        snap = self.ctx.engine.snapshot()
        h = self.ch[c]
        signal = {"type": "step", "initial": round(float(snap.reference[i]), 6), "final": float(h["step_to"].value),
                  "time": round(float(snap.t) + STEP_LEAD_S, 4)}  # fmt: skip
        set_quietly(h["type"], "step")
        for box, key in FIELDS["step"].items():
            set_quietly(h[box], signal[key])
        self._show_type(c, "step")
        if self.ctx.bindings.view.at(("reference", "waypoints")):
            change = self._all_channels()
            change["reference"][c] = Replace(signal)
        else:
            change = {"reference": {c: Replace(signal)}}
        self.ctx.submitter.patch(change)

    # ------------------------------------------------------------ showing
    def _after_refresh(self, view) -> None:
        wp = view.at(("reference", "waypoints"))
        self.waypoints_md.visible = bool(wp)
        if wp:
            text = (f"This preset flies {len(wp)} waypoints; the fields show the first. "
                    "Editing a channel replaces the waypoints by these signals.")  # fmt: skip
            if self.waypoints_md.content != text:
                self.waypoints_md.content = text
        for c in CHANNELS:
            self._show_type(c)
