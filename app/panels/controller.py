"""Controller tab: PID/LQR switch, gains and weights, loop rates, limits, and the controller's model.

Every edit becomes a patch in the preset format (``{"controller": {...}}``) handed to the
submitter; the engine validates it, designs the LQR gains and swaps the controller in.
"""

from __future__ import annotations

import contextlib

import numpy as np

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
from nrotor_core.validation import LIMITS

from ..ranges import add_number, add_slider, configure_slider
from ..state import on_user_change, set_quietly

#: units of each PID gain per loop (gains are in acceleration units, see control/config.py)
PID_GAIN_UNITS = {
    "position": {"kp": "1/s²", "ki": "1/s³", "kd": "1/s", "filter": "s"},
    "attitude": {"kp": "1/s", "ki": "1/s²", "kd": "-", "filter": "s"},
    "rate": {"kp": "1/s", "ki": "1/s²", "kd": "-", "filter": "s"},
}
PID_GAINS = ("kp", "ki", "kd", "filter")
#: short loop names that keep every label unique (roll is in the attitude and the rate loop)
PID_PREFIX = {"position": "pos", "attitude": "att", "rate": "rate"}

#: LQR channel states (eq. 4.12 and 4.11), their Q units, the integral state, and R's unit
LQR_STATES = {
    "x": (("p_x", "1/m²"), ("v_x", "s²/m²"), ("pitch", "1/rad²"), ("∫p_x", "1/(m² s²)"), "s²/rad²"),
    "y": (("p_y", "1/m²"), ("v_y", "s²/m²"), ("roll", "1/rad²"), ("∫p_y", "1/(m² s²)"), "s²/rad²"),
    "z": (("p_z", "1/m²"), ("v_z", "s²/m²"), ("∫p_z", "1/(m² s²)"), "1/N²"),
    "yaw": (("yaw", "1/rad²"), ("∫yaw", "1/(rad² s²)"), "s²/rad²"),
}
LQR_RATE_STATES = (("ω", "s²/rad²"), ("∫ω", "1/rad²"), "1/(N m)²")


def _span_fallback(gain: str, kp: float) -> float:
    return {"kp": 1.0, "ki": max(kp, 1.0), "kd": max(kp / 4.0, 0.1), "filter": 0.05}[gain]


class ControllerPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        p = ctx.preset
        c = p.controller
        self.type = gui.add_dropdown("controller (type)", options=("PID", "LQR"), initial_value=c.type.upper(),
                                     hint="PID cascade (sec. 4.3) or LQR per decoupled channel (eq. 4.12)")  # fmt: skip
        on_user_change(self.type, lambda v: self._set_type(v.lower()))

        with gui.add_folder("loop rates", expand_by_default=False):
            self.rates = {}
            for key, name in (("inner_rate_hz", "inner rate"), ("outer_rate_hz", "outer rate")):
                value = getattr(c, key)
                num = add_number(gui, name, RATE_LIMIT, 500.0 if value == CONTINUOUS else float(value), step=1.0)
                cont = gui.add_checkbox(f"{name} continuous (-)", initial_value=value == CONTINUOUS,
                                        hint="evaluate the loop at every plant step")  # fmt: skip
                num.disabled = value == CONTINUOUS
                self.rates[key] = (num, cont)
                on_user_change(num, lambda _v, key=key: self._send_rate(key))
                on_user_change(cont, lambda _v, key=key: self._send_rate(key))
            self.rates_md = gui.add_markdown("")

        self.pid = {}
        with gui.add_folder("PID gains", expand_by_default=True):
            for group, channels in PID_GROUPS.items():
                with gui.add_folder(f"{group} loop", expand_by_default=group == "position"):
                    for ch in channels:
                        with gui.add_folder(f"{group} {ch}", expand_by_default=group == "position" and ch == "x"):
                            g = c.pid.gains(group, ch)
                            for gain in PID_GAINS:
                                limit = FILTER if gain == "filter" else GAIN
                                h = add_slider(gui, f"{PID_PREFIX[group]} {ch} {gain}", limit, getattr(g, gain),
                                               unit=PID_GAIN_UNITS[group][gain],
                                               fallback=_span_fallback(gain, g.kp))  # fmt: skip
                                on_user_change(h, lambda v, gr=group, ch=ch, gn=gain: self._patch(
                                    {"pid": {gr: {ch: {gn: float(v)}}}}))  # fmt: skip
                                self.pid[(group, ch, gain)] = h

        self.lqr = {}
        with gui.add_folder("LQR weights", expand_by_default=False):
            gui.add_markdown("Diagonal Q per channel state and scalar R (eq. 4.12, 4.11); "
                             "the gains are redesigned when a weight changes.")  # fmt: skip
            for ch in LQR_CHANNELS:
                *states, r_unit = LQR_STATES[ch]
                with gui.add_folder(f"LQR {ch}", expand_by_default=False):
                    self._lqr_channel(gui, ("lqr", ch), ch, c.lqr.weights(ch), states, r_unit, LQR_CHANNELS[ch])
            for axis in LQR_RATE_AXES:
                *states, r_unit = LQR_RATE_STATES
                with gui.add_folder(f"LQR rate {axis}", expand_by_default=False):
                    self._lqr_channel(gui, ("lqr", "rate", axis), f"{axis} rate", c.lqr.rate[axis], states, r_unit, 1)

        self.limits = {}
        with gui.add_folder("output limits", expand_by_default=False):
            for key, limit in LIMIT_RANGES.items():
                h = add_slider(gui, key.replace("_", " "), limit, getattr(c.limits, key), full=True)
                on_user_change(h, lambda v, key=key: self._patch({"limits": {key: float(v)}}))
                self.limits[key] = h

        self.model_folder = gui.add_folder("controller's model", expand_by_default=False)
        with self.model_folder:
            gui.add_markdown("What the controller believes about the vehicle (sec. 3.1.3). It keeps "
                             "its model when you change the true vehicle.")  # fmt: skip
            self.match = gui.add_button("match the true vehicle", hint="the controller's model becomes the true vehicle")
            self.match.on_click(lambda _e: self._match())
            vc = p.vehicle_for_controller
            self.model_mass = add_slider(gui, "model mass", LIMITS["vehicle.mass"], vc.mass)
            on_user_change(self.model_mass, lambda v: self._patch({"model": {"mass": float(v)}}))
            J = np.diag(vc.inertia)
            self.model_J = []
            for i, axis in enumerate("xyz"):
                h = add_slider(gui, f"model J{axis}", LIMITS["vehicle.inertia.principal"], float(J[i]))
                on_user_change(h, lambda _v: self._patch({"model": {"inertia": [float(x.value) for x in self.model_J]}}))
                self.model_J.append(h)
            L = float(np.max(np.hypot(*p.vehicle.positions.T)))
            self.model_cog = []
            for i, axis in enumerate("xy"):
                h = add_slider(gui, f"model CoG {axis}", LIMITS["vehicle.cog_offset"], vc.cog_offset[i],
                               fallback=0.5 * L)  # fmt: skip
                on_user_change(h, lambda _v: self._patch({"model": {"cog_offset": [float(x.value) for x in self.model_cog]}}))
                self.model_cog.append(h)
            self.model_eff = []
            self._build_model_eff(vc, enter=False)
            self.model_md = gui.add_markdown("")
        self._last_md = None
        ctx.syncers.append(self.sync)
        ctx.on_layout(self._on_layout)
        self._update_text(p)

    # ------------------------------------------------------------ building
    def _lqr_channel(self, gui, path, name, weights, states, r_unit, n):
        qs = []
        for i, (state, unit) in enumerate(states):
            value = weights.Q[i] if i < len(weights.Q) else 1.0
            h = add_number(gui, f"{name} Q {state}", WEIGHT, value, unit=unit, step=1e-6)
            h.visible = i < n or weights.integral
            on_user_change(h, lambda _v, path=path: self._send_lqr(path))
            qs.append(h)
        r = add_number(gui, f"{name} R", R_WEIGHT, weights.R, unit=r_unit, step=1e-9)
        on_user_change(r, lambda _v, path=path: self._send_lqr(path))
        integ = gui.add_checkbox(f"{name} integral action (-)", initial_value=weights.integral,
                                 hint="one more state: the integral of the channel's error")  # fmt: skip
        on_user_change(integ, lambda _v, path=path: self._send_lqr(path))
        self.lqr[path] = (qs, r, integ, n)

    def _build_model_eff(self, vc, enter=True):
        with self.ctx.rebuild_lock:
            if len(self.model_eff) != vc.n_rotors:
                self._rebuild_model_eff(vc, enter)

    def _rebuild_model_eff(self, vc, enter):
        for h in self.model_eff:
            h.remove()
        self.model_eff = []
        with self.model_folder if enter else contextlib.nullcontext():
            for i, e in enumerate(vc.efficiency):
                h = add_slider(self.ctx.gui, f"model rotor {i + 1} efficiency", LIMITS["rotor.efficiency"], float(e),
                               full=True)  # fmt: skip
                on_user_change(h, lambda _v: self._patch({"model": {"efficiency": [float(x.value) for x in self.model_eff]}}))
                self.model_eff.append(h)

    # ------------------------------------------------------------ requests
    def _patch(self, controller_patch: dict) -> None:
        self.ctx.submitter.patch({"controller": controller_patch})

    def _set_type(self, kind: str) -> None:
        """PID <-> LQR; the merge keeps every other setting (gains of both stay tuned)."""
        self._patch({"type": kind})

    def _send_rate(self, key):
        num, cont = self.rates[key]
        num.disabled = cont.value
        self._patch({key: CONTINUOUS if cont.value else float(num.value)})

    def _send_lqr(self, path):
        qs, r, integ, n = self.lqr[path]
        n_states = n + (1 if integ.value else 0)
        for i, h in enumerate(qs):
            h.visible = i < n_states
        weights = {"Q": [float(h.value) for h in qs[:n_states]], "R": float(r.value), "integral": bool(integ.value)}
        patch = weights
        for key in reversed(path[1:]):
            patch = {key: patch}
        self._patch({"lqr": patch})

    def _match(self):
        """The controller's model becomes the true vehicle: every override removed."""
        self.ctx.submitter.replace(("controller", "model"), {})

        def show():
            self.sync(self.ctx.engine.preset)

        self.ctx.submitter.call("match-model-show", show)

    # ------------------------------------------------------------ showing
    def _on_layout(self, vehicle):
        self._build_model_eff(self.ctx.preset.vehicle_for_controller)

    def sync(self, preset) -> None:
        c = preset.controller
        set_quietly(self.type, c.type.upper())
        for key, (num, cont) in self.rates.items():
            value = getattr(c, key)
            set_quietly(cont, value == CONTINUOUS)
            num.disabled = value == CONTINUOUS
            if value != CONTINUOUS:
                set_quietly(num, float(value))
        for (group, ch, gain), h in self.pid.items():
            configure_slider(h, getattr(c.pid.gains(group, ch), gain))
        for path, (qs, r, integ, n) in self.lqr.items():
            w = c.lqr.rate[path[2]] if path[1] == "rate" else c.lqr.weights(path[1])
            for i, h in enumerate(qs):
                if i < len(w.Q):
                    set_quietly(h, float(w.Q[i]))
                h.visible = i < n + (1 if w.integral else 0)
            set_quietly(r, float(w.R))
            set_quietly(integ, bool(w.integral))
        for key, h in self.limits.items():
            set_quietly(h, getattr(c.limits, key))
        vc = preset.vehicle_for_controller
        configure_slider(self.model_mass, vc.mass)
        for h, v in zip(self.model_J, np.diag(vc.inertia)):
            configure_slider(h, float(v))
        for h, v in zip(self.model_cog, vc.cog_offset):
            configure_slider(h, float(v))
        self._build_model_eff(vc)
        for h, v in zip(self.model_eff, vc.efficiency):
            set_quietly(h, float(v))
        self._update_text(preset)

    def tick(self, preset) -> None:
        """Refresh the true-vs-model table and the realised rates (cheap; called a few times a second)."""
        self._update_text(preset)

    def _update_text(self, preset) -> None:
        c, v, vc = preset.controller, preset.vehicle, preset.vehicle_for_controller
        dt = preset.simulation.dt
        rows = ["| | model | true |", "|---|---|---|", f"| mass (kg) | {vc.mass:.4g} | {v.mass:.4g} |"]
        for i, axis in enumerate("xyz"):
            rows.append(f"| J{axis} (kg m²) | {vc.inertia[i, i]:.4g} | {v.inertia[i, i]:.4g} |")
        for i, axis in enumerate("xy"):
            rows.append(f"| CoG {axis} (m) | {vc.cog_offset[i]:.4g} | {v.cog_offset[i]:.4g} |")
        for i, (em, et) in enumerate(zip(vc.efficiency, v.efficiency)):
            flag = " ⚠" if abs(em - et) > 1e-9 else ""
            rows.append(f"| rotor {i + 1} efficiency (-) | {em:.3g} | {et:.3g}{flag} |")
        same = "matches the true vehicle" if vc == v else "**differs from the true vehicle**"
        model_md = f"The model {same}.\n\n" + "\n".join(rows)
        rate_md = f"Realised (whole plant steps of {dt * 1e3:g} ms): inner {rate_hz(c.inner_rate_hz, dt):.4g} Hz, outer {rate_hz(c.outer_rate_hz, dt):.4g} Hz."  # fmt: skip
        if (model_md, rate_md) != self._last_md:
            self._last_md = (model_md, rate_md)
            self.model_md.content = model_md
            self.rates_md.content = rate_md

