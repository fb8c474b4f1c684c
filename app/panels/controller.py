"""Controller tab: PID/LQR switch, gains and weights, loop rates, limits, and the controller's model.

Every control is bound to one field of ``controller:`` (:mod:`app.bindings`): it shows the
engine's value and an edit sends that field only, e.g.
``{"controller": {"pid": {"position": {"x": {"kp": 8.0}}}}}`` or one element of the model's
efficiency list ``{"controller": {"model": {"efficiency": {1: 0.5}}}}``; the engine validates
it, designs the LQR gains and swaps the controller in.

Under each channel's gains (PID and LQR) one line says what the analysis of the loop found
(:meth:`ControllerPanel.show_analysis`, run after each new ``nc.analyse`` result): the poles'
lowest damping and fastest time constant, the gain margin in dB and the phase margin in
degrees (:func:`app.analysis_view.summary_line`). The attitude roll and pitch loops are
part of the y and x channels (sec. 4.3.2: the outer channel as flown, its inner loop inside).
"""

from __future__ import annotations

import contextlib
import copy

import numpy as np

from nrotor_core.changes import Replace
from nrotor_core.control.config import (
    CONTINUOUS,
    FILTER,
    GAIN,
    LIMIT_RANGES,
    LQR_CHANNELS,
    LQR_RATE_AXES,
    PID_GROUPS,
    R_WEIGHT,
    RATE_LIMIT,
    WEIGHT,
    rate_hz,
)  # fmt: skip
from nrotor_core.describe import PID_GAIN_UNITS, number_text, unit_text
from nrotor_core.validation import LIMITS

from .. import analysis_view as av
from ..bindings import KEEP, change_at

PID_GAINS = ("kp", "ki", "kd", "filter")
#: short loop names that keep every label unique (roll is in the attitude and the rate loop)
PID_PREFIX = {"position": "pos", "attitude": "att", "rate": "rate"}

#: LQR channel states (eq. 4.12 and 4.11), their Q units, the integral state, and R's unit
LQR_STATES = {
    "x": (("p_x", "1/m^2"), ("v_x", "s^2/m^2"), ("pitch", "1/rad^2"), ("∫p_x", "1/(m^2 s^2)"), "s^2/rad^2"),
    "y": (("p_y", "1/m^2"), ("v_y", "s^2/m^2"), ("roll", "1/rad^2"), ("∫p_y", "1/(m^2 s^2)"), "s^2/rad^2"),
    "z": (("p_z", "1/m^2"), ("v_z", "s^2/m^2"), ("∫p_z", "1/(m^2 s^2)"), "1/N^2"),
    "yaw": (("yaw", "1/rad^2"), ("∫yaw", "1/(rad^2 s^2)"), "s^2/rad^2"),
}
LQR_RATE_STATES = (("ω", "s^2/rad^2"), ("∫ω", "1/rad^2"), "1/(N m)^2")
#: the analysed channel each gain folder belongs to: (PID group or "lqr"/"lqr rate", channel) -> channel
SUMMARY_CHANNEL = {("position", "x"): "x", ("position", "y"): "y", ("position", "z"): "z",
                   ("attitude", "roll"): "y", ("attitude", "pitch"): "x", ("attitude", "yaw"): "yaw",
                   ("rate", "roll"): "roll_rate", ("rate", "pitch"): "pitch_rate", ("rate", "yaw"): "yaw_rate",
                   ("lqr", "x"): "x", ("lqr", "y"): "y", ("lqr", "z"): "z", ("lqr", "yaw"): "yaw",
                   ("lqr rate", "roll"): "roll_rate", ("lqr rate", "pitch"): "pitch_rate",
                   ("lqr rate", "yaw"): "yaw_rate"}  # fmt: skip


def _span_fallback(gain: str, kp: float) -> float:
    return {"kp": 1.0, "ki": max(kp, 1.0), "kd": max(kp / 4.0, 0.1), "filter": 0.05}[gain]


# ------------------------------------------------------------------ the controller's model
def model_vector_change(view, name: str, index, value) -> dict:
    """Set element ``index`` of the controller's belief about vector field ``name`` (``cog_offset``,
    ``inertia``: ``index`` an int, or ``(i, j)`` in a 3x3 inertia).

    If the model already overrides the field, an element update of that override; if not (the
    controller believes the true vehicle there), the override is created from the true
    vehicle's value with this one element changed.
    """
    model = view.preset.controller.model
    idx = index if isinstance(index, tuple) else (index,)
    if name in model:
        return {"controller": {"model": change_at((name, *idx), value)}}
    current = copy.deepcopy(view.at(("vehicle", name)))  # the view is shared: never change it
    node = current
    for i in idx[:-1]:
        node = node[i]
    node[idx[-1]] = value
    return {"controller": {"model": {name: Replace(current)}}}


def model_efficiency_change(view, rotor: int, value: float) -> dict:
    """Set the efficiency the controller believes rotor ``rotor`` (0-based) has.

    ``model.efficiency`` (one value per rotor) wins over ``model.rotors``
    (:func:`nrotor_core.preset.controller_vehicle`): an element update of the one the
    model has, or a new efficiency list made of what the controller believes now.
    """
    model = view.preset.controller.model
    if "efficiency" in model:
        return {"controller": {"model": {"efficiency": {rotor: value}}}}
    if "rotors" in model:
        return {"controller": {"model": {"rotors": {rotor: {"efficiency": value}}}}}
    eff = [float(e) for e in view.believed.efficiency]
    eff[rotor] = value
    return {"controller": {"model": {"efficiency": Replace(eff)}}}


def _diag_path(view, section: tuple, i: int) -> tuple:
    """Path of the i-th principal moment in an inertia field: ``(i,)`` or ``(i, i)`` for a 3x3."""
    J = view.at(section)
    return (i, i) if J is not None and isinstance(J[0], list) else (i,)


class ControllerPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        b = self.bindings = ctx.bindings
        view = b.view
        p = view.preset
        self.type = b.dropdown(("controller", "type"), "controller", ("PID", "LQR"), unit="type", shown=str.upper,
                               sent=str.lower,
                               hint="PID cascade (sec. 4.3) or LQR per decoupled channel (eq. 4.12)")  # fmt: skip

        with gui.add_folder("loop rates", expand_by_default=False):
            self.rates = {}
            for key, name in (("inner_rate_hz", "inner rate"), ("outer_rate_hz", "outer rate")):
                path = ("controller", key)
                num = b.number(path, name, RATE_LIMIT, step=1.0,
                               read=lambda v, path=path: KEEP if v.at(path) == CONTINUOUS else float(v.at(path)))  # fmt: skip
                cont = b.checkbox(path, f"{name} continuous", hint="evaluate the loop at every plant step",
                                  read=lambda v, path=path: v.at(path) == CONTINUOUS,
                                  write=lambda on, _v, path=path, num=num: change_at(
                                      path, CONTINUOUS if on else float(num.value)))  # fmt: skip
                if getattr(p.controller, key) == CONTINUOUS:
                    num.value = 500.0
                self.rates[key] = (num, cont)
            self.rates_md = gui.add_markdown("")

        self.summaries: dict = {}  # SUMMARY_CHANNEL key -> markdown handle
        self.summary_text: dict = {}  # channel -> its line (tests)
        self.pid = {}
        with gui.add_folder("PID gains", expand_by_default=True):
            for group, channels in PID_GROUPS.items():
                with gui.add_folder(f"{group} loop", expand_by_default=group == "position"):
                    for ch in channels:
                        with gui.add_folder(f"{group} {ch}", expand_by_default=group == "position" and ch == "x"):
                            g = p.controller.pid.gains(group, ch)
                            for gain in PID_GAINS:
                                self.pid[(group, ch, gain)] = b.slider(
                                    ("controller", "pid", group, ch, gain), f"{PID_PREFIX[group]} {ch} {gain}",
                                    FILTER if gain == "filter" else GAIN, unit=PID_GAIN_UNITS[group][gain],
                                    fallback=_span_fallback(gain, g.kp))  # fmt: skip
                            self._add_summary((group, ch))

        self.lqr = {}
        with gui.add_folder("LQR weights", expand_by_default=False):
            gui.add_markdown("Diagonal Q per channel state and scalar R (eq. 4.12, 4.11); "
                             "the gains are redesigned when a weight changes.")  # fmt: skip
            for ch, n in LQR_CHANNELS.items():
                *states, r_unit = LQR_STATES[ch]
                with gui.add_folder(f"LQR {ch}", expand_by_default=False):
                    self._lqr_channel(("controller", "lqr", ch), ch, states, r_unit, n)
                    self._add_summary(("lqr", ch))
            for axis in LQR_RATE_AXES:
                *states, r_unit = LQR_RATE_STATES
                with gui.add_folder(f"LQR rate {axis}", expand_by_default=False):
                    self._lqr_channel(("controller", "lqr", "rate", axis), f"{axis} rate", states, r_unit, 1)
                    self._add_summary(("lqr rate", axis))

        self.limits = {}
        with gui.add_folder("output limits", expand_by_default=False):
            for key, limit in LIMIT_RANGES.items():
                self.limits[key] = b.slider(("controller", "limits", key), key.replace("_", " "), limit, full=True)

        self.model_folder = gui.add_folder("controller's model", expand_by_default=False)
        with self.model_folder:
            gui.add_markdown("What the controller believes about the vehicle (sec. 3.1.3). It keeps "
                             "its model when you change the true vehicle.")  # fmt: skip
            self.match = gui.add_button(
                "match the true vehicle", hint="the controller's model becomes the true vehicle"
            )
            self.match.on_click(lambda _e: self._match())
            self.model_mass = b.slider(("controller", "model", "mass"), "model mass", LIMITS["vehicle.mass"],
                                       read=lambda v: v.believed.mass)  # fmt: skip
            self.model_J = []
            for i, axis in enumerate("xyz"):
                self.model_J.append(b.slider(
                    ("controller", "model", "inertia", i), f"model J{axis}", LIMITS["vehicle.inertia.principal"],
                    read=lambda v, i=i: float(v.believed.inertia[i, i]),
                    write=lambda val, v, i=i: self._model_inertia(v, i, float(val))))  # fmt: skip
            L = float(np.max(np.hypot(*p.vehicle.positions.T)))
            self.model_cog = []
            for i, axis in enumerate("xy"):
                self.model_cog.append(b.slider(
                    ("controller", "model", "cog_offset", i), f"model CoG {axis}", LIMITS["vehicle.cog_offset"],
                    fallback=0.5 * L, read=lambda v, i=i: float(v.believed.cog_offset[i]),
                    write=lambda val, v, i=i: model_vector_change(v, "cog_offset", i, float(val))))  # fmt: skip
            self.model_eff = []
            self._build_model_eff(p.vehicle.n_rotors, enter=False)
            self.model_md = gui.add_markdown("")
        self._last_md = None
        b.after(self._after_refresh)
        ctx.syncers.append(self._update_text)
        ctx.on_layout(lambda vehicle: self._build_model_eff(vehicle.n_rotors))
        self._after_refresh(view)
        self._update_text(p)

    # ------------------------------------------------------------ building
    def _add_summary(self, key) -> None:
        self.summaries[key] = self.ctx.gui.add_markdown(f"loop {av.channel_label(SUMMARY_CHANNEL[key])}: analysing...")

    def show_analysis(self, result, preset) -> None:
        """The one-line summary of each channel's loop under its gains (an ``nc.analyse`` ``result``
        of ``preset``); a folder of a loop inside another channel (attitude roll and pitch) says which."""
        lines = {}
        for name in av.CHANNELS:
            ch = result.channels.get(name)
            lines[name] = (f"{av.channel_label(name)}: not analysed ({result.note})" if ch is None
                           else av.summary_line(name, ch, av.discrete(preset, name)))  # fmt: skip
        self.summary_text = lines
        for key, md in self.summaries.items():
            channel = SUMMARY_CHANNEL[key]
            text = ("Part of loop " if key[0] == "attitude" else "Loop ") + lines[channel]
            if md.content != text:
                md.content = text

    def _lqr_channel(self, path, name, states, r_unit, n):
        b = self.bindings
        qs = []
        for i, (state, unit) in enumerate(states):
            qs.append(b.number((*path, "Q", i), f"{name} Q {state}", WEIGHT, unit=unit, step=1e-6,
                               read=lambda v, i=i: float(v.at((*path, "Q"))[i]) if i < len(v.at((*path, "Q"))) else KEEP))  # fmt: skip
            if i >= n:  # the integral state's weight: shown (and kept) for when integral action goes on
                qs[-1].value = 1.0 if qs[-1].value == 0.0 else qs[-1].value
        r = b.number((*path, "R"), f"{name} R", R_WEIGHT, unit=r_unit, step=1e-9)
        integ = b.checkbox((*path, "integral"), f"{name} integral action",
                           hint="one more state: the integral of the channel's error",
                           write=lambda on, v: self._lqr_integral(path, n, bool(on), v))  # fmt: skip
        self.lqr[path[1:]] = (qs, r, integ, n)

    def _lqr_integral(self, path, n, on, view) -> dict:
        """Integral action on/off: one more (or one fewer) Q entry, the new one from its box."""
        qs = self.lqr[path[1:]][0]
        Q = [float(q) for q in view.at((*path, "Q"))[:n]]
        if on:
            Q.append(float(qs[n].value))
        for i, h in enumerate(qs):
            h.visible = i < n + (1 if on else 0)
        return change_at(path, {"integral": on, "Q": Replace(Q)})

    def _model_inertia(self, view, i: int, value: float) -> dict:
        model = view.preset.controller.model
        section = ("controller", "model", "inertia") if "inertia" in model else ("vehicle", "inertia")
        return model_vector_change(view, "inertia", _diag_path(view, section, i), value)

    def _build_model_eff(self, n_rotors: int, enter: bool = True) -> None:
        with self.ctx.rebuild_lock:
            if len(self.model_eff) == n_rotors:
                return
            self.bindings.unbind(self.model_eff)
            for h in self.model_eff:
                h.remove()
            self.model_eff = []
            with self.model_folder if enter else contextlib.nullcontext():
                for i in range(n_rotors):
                    self.model_eff.append(self.bindings.slider(
                        ("controller", "model", "efficiency", i), f"model rotor {i + 1} efficiency",
                        LIMITS["rotor.efficiency"], full=True,
                        read=lambda v, i=i: float(v.believed.efficiency[i]),
                        write=lambda val, v, i=i: model_efficiency_change(v, i, float(val))))  # fmt: skip

    # ------------------------------------------------------------ requests
    def _patch(self, controller_change: dict) -> None:
        self.ctx.submitter.patch({"controller": controller_change})

    def _set_type(self, kind: str) -> None:
        """PID <-> LQR; the other settings stay (gains of both stay tuned)."""
        self._patch({"type": kind})

    def _match(self):
        """The controller's model becomes the true vehicle: every override removed."""
        self._patch({"model": Replace({})})

    # ------------------------------------------------------------ showing
    def _after_refresh(self, view) -> None:
        """What depends on more than one field: a rate box greyed out while 'continuous', the Q
        boxes of the states a channel has."""
        for num, cont in self.rates.values():
            if num.disabled != bool(cont.value):
                num.disabled = bool(cont.value)
        for qs, _r, integ, n in self.lqr.values():
            for i, h in enumerate(qs):
                want = i < n + (1 if integ.value else 0)
                if h.visible != want:
                    h.visible = want

    def tick(self, preset) -> None:
        """Refresh the true-vs-model table and the realised rates (cheap; called a few times a second)."""
        self._update_text(preset)

    def _update_text(self, preset) -> None:
        c, v, vc = preset.controller, preset.vehicle, preset.vehicle_for_controller
        dt = preset.simulation.dt
        kg_m2 = unit_text("kg m^2")
        rows = ["| | model | true |", "|---|---|---|",
                f"| mass (kg) | {number_text(vc.mass)} | {number_text(v.mass)} |"]  # fmt: skip
        for i, axis in enumerate("xyz"):
            rows.append(f"| J{axis} ({kg_m2}) | {number_text(vc.inertia[i, i])} | {number_text(v.inertia[i, i])} |")
        for i, axis in enumerate("xy"):
            rows.append(f"| CoG {axis} (m) | {number_text(vc.cog_offset[i])} | {number_text(v.cog_offset[i])} |")
        for i, (em, et) in enumerate(zip(vc.efficiency, v.efficiency, strict=True)):
            flag = " ⚠" if abs(em - et) > 1e-9 else ""
            rows.append(f"| rotor {i + 1} efficiency (-) | {number_text(em, 3)} | {number_text(et, 3)}{flag} |")
        same = "matches the true vehicle" if vc == v else "**differs from the true vehicle**"
        model_md = f"The model {same}.\n\n" + "\n".join(rows)
        rate_md = (f"Realised (whole plant steps of {number_text(dt * 1e3)} ms): inner "
                   f"{number_text(rate_hz(c.inner_rate_hz, dt))} Hz, outer {number_text(rate_hz(c.outer_rate_hz, dt))} Hz.")  # fmt: skip
        if (model_md, rate_md) != self._last_md:
            self._last_md = (model_md, rate_md)
            self.model_md.content = model_md
            self.rates_md.content = rate_md
