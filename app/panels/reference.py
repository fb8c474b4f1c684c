"""Reference tab: the repeating standard test, one signal per channel (x, y, z, yaw) and a quick
'step to' per axis.

'excite x / y / z / yaw / all in turn' (issue 13) sets the repeating standard test of
:func:`nrotor_core.config.reference.excitation` in one click: a square wave of +-amplitude about
the channel's resting value, a step every 'step every' seconds (default +-0.5 m, +-45 deg,
every 4 s), or each channel in turn; the Tuning tab overlays the responses to its steps.

A signal's fields depend on its type (constant: value; step: from, to, time; sine and
sawtooth: offset, amplitude, period; square: offset, amplitude, period, duty; steps: rest
value, hold, start, its values listed; see nrotor_core/config/reference.py). Each box is bound
to one parameter of its channel's signal (:mod:`app.bindings`) and sends just that, e.g.
``{"reference": {"x": {"final": 1.5}}}``; a new type replaces the channel's signal whole
(``Replace``), made of the boxes of that channel. A preset flying waypoints shows the first
one; editing a channel then replaces the waypoints by the four signals shown.
"""

from __future__ import annotations

import math

from nrotor_core.changes import Replace
from nrotor_core.config.reference import _DUTY, EXCITATION_AMPLITUDE, EXCITATION_HOLD, Reference, excitation
from nrotor_core.describe import number_text
from nrotor_core.errors import NRotorError
from nrotor_core.references import _ANGLE, _PERIOD, _POSITION, _TIME, CHANNELS
from nrotor_core.validation import Limit

from ..bindings import KEEP
from ..ranges import add_number
from ..state import set_quietly

TYPES = ("constant", "step", "sine", "sawtooth", "square", "steps")
#: how long after 'now' a quick step happens [s]: after the change reaches the sim thread
STEP_LEAD_S = 0.02
#: which box shows which parameter of each signal type
FIELDS = {
    "constant": {"value": "value"},
    "step": {"value": "final", "initial": "initial", "time": "time"},
    "sine": {"value": "offset", "amplitude": "amplitude", "period": "period"},
    "sawtooth": {"value": "offset", "amplitude": "amplitude", "period": "period"},
    "square": {"value": "offset", "amplitude": "amplitude", "period": "period", "duty": "duty"},
    "steps": {"value": "initial", "period": "hold", "time": "start"},
}
#: the boxes a type may hide, and their label per type where it is not the default
OPTIONAL_BOXES = ("initial", "time", "amplitude", "period", "duty")
BOX_NAMES = {"value": {"step": "to", "sine": "offset", "sawtooth": "offset", "square": "offset", "steps": "rest"},
             "period": {"steps": "hold"}, "time": {"steps": "start"}}  # fmt: skip
DEFAULT_BOX_NAMES = {"value": "value", "period": "period", "time": "step time"}
#: the repeating test's step size boxes: positions [m], yaw [deg]
EXCITE_LIMIT = Limit(0.0, 100.0, "m")
EXCITE_YAW_LIMIT = Limit(0.0, 180.0, "deg")
EXCITE_HOLD_LIMIT = Limit(0.05, 1.0e4, "s")


def _limit(channel):
    return _ANGLE if channel == "yaw" else _POSITION


class ReferencePanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        b = ctx.bindings
        self.waypoints_md = gui.add_markdown("", visible=False)
        self._build_excite(gui)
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
                                                  ("period", f"{c} period", _PERIOD, 1.0),
                                                  ("duty", f"{c} duty", _DUTY, 0.5)):  # fmt: skip
                    h[box] = b.number(("reference", c, box), name, limit, step=0.01,
                                      read=lambda view, c=c, box=box, default=default: self._param(view, c, box, default),
                                      write=lambda v, view, c=c, box=box: self._send_param(view, c, box, float(v)))  # fmt: skip
                h["values"] = gui.add_markdown("", visible=False)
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
        signal = {"type": kind, **{key: float(h[box].value) for box, key in FIELDS[kind].items()}}
        if kind == "steps":  # the values flown now if it steps already, else up and down by the amplitude
            now = self.ctx.bindings.view.at(("reference", c))
            if isinstance(now, dict) and now.get("type") == "steps":
                signal["values"] = list(now["values"])
            else:
                v, a = signal["initial"], float(h["amplitude"].value) or EXCITATION_AMPLITUDE[c]
                signal["values"] = [v + a, v - a]
        return signal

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
        units = {"value": _limit(c).unit, "period": "s", "time": "s"}
        for box, names in BOX_NAMES.items():
            text = f"{c} {names.get(kind, DEFAULT_BOX_NAMES[box])} ({units[box]})"
            if h[box].label != text:
                h[box].label = text
        for box in OPTIONAL_BOXES:
            want = box in FIELDS.get(kind, {})
            if h[box].visible != want:
                h[box].visible = want
        signal = self.ctx.bindings.view.at(("reference", c))
        steps = isinstance(signal, dict) and signal.get("type") == "steps" and kind == "steps"
        text = ("values " + ", ".join(number_text(v) for v in signal["values"]) + f" {_limit(c).unit}, each for "
                "the hold, then again") if steps else ""  # fmt: skip
        if h["values"].content != text:
            h["values"].content = text
        if h["values"].visible != steps:
            h["values"].visible = steps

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

    # ------------------------------------------------------------ the repeating standard test
    def _build_excite(self, gui) -> None:
        with gui.add_folder("repeating test", expand_by_default=True):
            gui.add_markdown("One click: the channel steps ±amplitude about where it rests, again and again "
                             "(x and y in the heading frame); the Tuning tab compares the responses.")  # fmt: skip
            self.excite_amplitude = add_number(gui, "excite amplitude", EXCITE_LIMIT, EXCITATION_AMPLITUDE["x"],
                                               step=0.05, hint="step size of x, y and z")  # fmt: skip
            self.excite_yaw = add_number(gui, "excite yaw amplitude", EXCITE_YAW_LIMIT,
                                         math.degrees(EXCITATION_AMPLITUDE["yaw"]), step=1.0)  # fmt: skip
            self.excite_hold = add_number(gui, "step every", EXCITE_HOLD_LIMIT, EXCITATION_HOLD, step=0.5,
                                          hint="seconds between two steps")  # fmt: skip
            self.excite_buttons = {}
            for c in (*CHANNELS, "all"):
                name = "excite all in turn" if c == "all" else f"excite {c}"
                btn = gui.add_button(name, hint="the repeating standard test" + (
                    ": x, y, z, then yaw" if c == "all" else f" of {c}"))  # fmt: skip
                btn.on_click(lambda _e, c=c: self.excite(c))
                self.excite_buttons[c] = btn

    def excitation_reference(self, channel: str):
        """The repeating test of ``channel`` (or "all") with the amplitudes and hold of the boxes,
        about the resting values of the reference flown now."""
        hold = float(self.excite_hold.value)
        amplitude = {"x": float(self.excite_amplitude.value), "y": float(self.excite_amplitude.value),
                     "z": float(self.excite_amplitude.value), "yaw": math.radians(float(self.excite_yaw.value))}  # fmt: skip
        base = self.ctx.engine.preset.reference
        if channel != "all":
            return excitation(base, channel, amplitude[channel], hold)
        each = {c: getattr(excitation(base, "all", amplitude[c], hold), c) for c in CHANNELS}
        return Reference(**each)

    def excite(self, channel: str) -> None:
        """Fly the repeating test of ``channel`` (x, y, z, yaw or all) from now on."""
        try:
            reference = self.excitation_reference(channel)
        except NRotorError as err:
            self.ctx.notify("repeating test not set", str(err), error=True)
            return
        self.ctx.submitter.patch({"reference": Replace(reference.to_dict())})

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
