"""Vehicle tab: the true (simulated) vehicle's mass, CoG offset, inertia, drag, motor lag and layout.

Changing the true vehicle does not change what the controller believes: the first edit of
a field pins the controller's model at its old value (``controller.model``, by
:func:`nrotor_core.changes.true_vehicle_change`, the rule the engine's events use), so a
student sees the effect of a model mismatch. 'match the true vehicle' (Controller tab)
undoes that.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import nrotor_core as nc
from nrotor_core.changes import true_vehicle_change
from nrotor_core.validation import LIMITS

from ..ranges import add_slider, configure_slider
from ..state import on_user_change


def _drag_fallback(vehicle) -> float:
    """A drag coefficient that balances the weight at 5 m/s [N s²/m²]: the slider's span."""
    return vehicle.weight / 25.0


class VehiclePanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        v = ctx.preset.vehicle
        L = float(np.max(np.hypot(*v.positions.T)))
        gui.add_markdown("The simulated (true) vehicle. The controller keeps its own model of it "
                         "(Controller tab, 'controller's model').")  # fmt: skip
        self.mass = add_slider(gui, "mass", LIMITS["vehicle.mass"], v.mass)
        on_user_change(self.mass, lambda val: self._send("mass", float(val)))
        self.cog = [add_slider(gui, f"CoG offset {a}", LIMITS["vehicle.cog_offset"], v.cog_offset[i], fallback=0.5 * L)
                    for i, a in enumerate("xy")]  # fmt: skip
        for h in self.cog:
            on_user_change(h, lambda _v: self._send("cog_offset", [float(x.value) for x in self.cog]))
        J = np.diag(v.inertia)
        self.J = [add_slider(gui, f"J{a}", LIMITS["vehicle.inertia.principal"], float(J[i])) for i, a in enumerate("xyz")]
        for h in self.J:
            on_user_change(h, lambda _v: self._send("inertia", [float(x.value) for x in self.J]))
        self.full_inertia_md = gui.add_markdown("", visible=False)
        self.drag = [add_slider(gui, f"body drag {a}", LIMITS["vehicle.body_drag"], v.body_drag[i],
                                fallback=_drag_fallback(v)) for i, a in enumerate("xyz")]  # fmt: skip
        for h in self.drag:
            on_user_change(h, lambda _v: self._send("body_drag", [float(x.value) for x in self.drag]))
        self.tau = add_slider(gui, "motor time constant", LIMITS["vehicle.motor_time_constant"], v.motor_time_constant,
                              fallback=0.05, factor=4.0)  # fmt: skip
        on_user_change(self.tau, lambda val: self._send("motor_time_constant", float(val)))

        with gui.add_folder("rotor layout", expand_by_default=True):
            self.layouts = self._layouts()
            names = tuple(self.layouts) or ("(none)",)
            self.layout = gui.add_dropdown("layout from preset (-)", options=names, initial_value=names[0])
            self.apply_layout = gui.add_button("use this layout",
                                               hint="replace the rotors (positions, spins, limits) by the preset's")  # fmt: skip
            self.apply_layout.on_click(lambda _e: self._use_layout(self.layout.value))
            self.layout_md = gui.add_markdown("")
        ctx.syncers.append(self.sync)
        self._show_layout(v)

    def _layouts(self) -> dict[str, Path]:
        out = {}
        for path in sorted(Path(self.ctx.shipped_dir).glob("*.yaml")):
            try:
                out[f"{path.stem} ({nc.load_preset(path).vehicle.n_rotors} rotors)"] = path
            except nc.NRotorError:
                continue
        return out

    # ------------------------------------------------------------ requests
    def _send(self, field: str, value) -> None:
        """A change of the true vehicle that leaves the controller's belief as it was."""
        self.ctx.submitter.patch(true_vehicle_change(self.ctx.engine.preset, {field: value}))

    def _use_layout(self, name: str) -> None:
        """Fly with the rotors of another preset; the rest of the vehicle stays.

        Same rotor count: a change in flight. Another count: ``Engine.load_preset`` (a change
        may not change the number of rotors), which restarts the flight.
        """
        path = self.layouts.get(name)
        if path is None:
            return
        eng = self.ctx.engine

        def run():
            rotors = nc.load_preset(path).vehicle.to_dict()["rotors"]
            p = eng.preset
            tree = p.to_dict()
            tree["vehicle"]["rotors"] = rotors
            # the controller's per-rotor beliefs were about the old rotors: drop them
            tree["controller"]["model"].pop("rotors", None)
            tree["controller"]["model"].pop("efficiency", None)
            new = nc.preset_from_dict(tree)
            if len(rotors) == p.vehicle.n_rotors:
                eng.submit_preset(new).wait(2.0)
                self.ctx.notify("Vehicle", f"now flying the rotor layout of {path.stem}")
            else:
                eng.load_preset(new)
                self.ctx.notify("Vehicle", f"{len(rotors)} rotors from {path.stem}: the flight restarted")
            self.ctx.sync_all(eng.preset)

        self.ctx.submitter.call("layout", run)

    # ------------------------------------------------------------ showing
    def _show_layout(self, v) -> None:
        rows = ["| rotor | x (m) | y (m) | c (m) | thrust (N) |", "|---|---|---|---|---|"]
        for i, r in enumerate(v.rotors):
            rows.append(f"| {i + 1} | {r.x:.4g} | {r.y:.4g} | {r.c:+.3g} | {r.thrust_min:g} - {r.thrust_max:g} |")
        self.layout_md.content = f"Current: {v.n_rotors} rotors.\n\n" + "\n".join(rows)
        J = v.inertia
        full = np.count_nonzero(J - np.diag(np.diag(J))) > 0
        self.full_inertia_md.visible = bool(full)
        if full:
            self.full_inertia_md.content = "The inertia is a full matrix; these sliders set its diagonal only."

    def sync(self, preset) -> None:
        v = preset.vehicle
        L = float(np.max(np.hypot(*v.positions.T)))
        configure_slider(self.mass, v.mass)
        for h, x in zip(self.cog, v.cog_offset):
            h._nrotor_span["fallback"] = 0.5 * L
            configure_slider(h, x)
        for h, x in zip(self.J, np.diag(v.inertia)):
            configure_slider(h, float(x))
        for h, x in zip(self.drag, v.body_drag):
            h._nrotor_span["fallback"] = _drag_fallback(v)
            configure_slider(h, x)
        configure_slider(self.tau, v.motor_time_constant)
        self._show_layout(v)
