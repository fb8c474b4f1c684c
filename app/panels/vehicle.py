"""Vehicle tab: the true (simulated) vehicle's mass, CoG offset, inertia, drag, motor lag and layout.

Each control is bound to one field of ``vehicle:`` (:mod:`app.bindings`); a vector's
controls send one element each (``{"vehicle": {"inertia": {0: {0: v}}}}`` on a full 3x3
inertia, whose off-diagonal terms stay). Changing the true vehicle does not change what
the controller believes: the first edit of a field the controller's model does not
override yet pins the model at the field's old value (``controller.model``: a
:class:`nrotor_core.changes.KeepBelief` change, the rule the engine's events use), so a student
sees the effect of a model mismatch. 'match the true vehicle' (Controller tab) undoes that.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import nrotor_core as nc
from nrotor_core.changes import KeepBelief, Replace
from nrotor_core.describe import number_text, unit_text
from nrotor_core.validation import LIMITS

from ..bindings import change_at
from ..context import plain


def _drag_fallback(vehicle) -> float:
    """A drag coefficient that balances the weight at 5 m/s [N s²/m²]: the slider's span."""
    return vehicle.weight / 25.0


def true_vehicle_field_change(view, name: str, element: tuple, value) -> dict:
    """``vehicle.<name>`` (or one element of it) set to ``value``, as a
    :class:`~nrotor_core.changes.KeepBelief` change: the engine pins the controller's model at
    the field's old value in the configuration the change meets, if the model does not
    override it yet (the controller keeps believing the vehicle it had). ``view`` is unused:
    nothing is built from the values on screen."""
    return {"vehicle": KeepBelief(change_at((name, *element), value))}


def inertia_element(view, i: int) -> tuple:
    """Where the i-th principal moment sits in ``vehicle.inertia``: ``(i,)`` in 3 principal values,
    ``(i, i)`` in a 3x3 matrix (its off-diagonal terms are left as they are)."""
    J = view.at(("vehicle", "inertia"))
    return (i, i) if isinstance(J[0], list) else (i,)


def fly_rotors(engine, rotors: list[dict], *, restart: bool = True):
    """Fly ``rotors`` (rotor dicts of the preset format) as the true vehicle's, the controller told
    (its per-rotor beliefs dropped): in flight when the count is the flying one's, else, if
    ``restart``, by ``Engine.load_preset`` (a change may not change the number of rotors), which
    restarts the flight. Returns the engine's Change, or None when nothing was sent.

    The new preset is built on the newest *submitted* configuration (``Engine.submitted``), not
    the one flying, so a change submitted a moment before is kept."""
    newest = engine.submitted
    if len(rotors) == newest.vehicle.n_rotors:
        return engine.submit({"vehicle": {"rotors": Replace(rotors)},
                              "controller": {"model": {"rotors": None, "efficiency": None}}})  # fmt: skip
    if not restart:
        return None
    tree = newest.to_dict()
    tree["vehicle"]["rotors"] = rotors
    tree["controller"]["model"].pop("rotors", None)
    tree["controller"]["model"].pop("efficiency", None)
    return engine.load_preset(nc.preset_from_dict(tree))


class VehiclePanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        b = ctx.bindings
        v = b.view.preset.vehicle
        L = float(np.max(np.hypot(*v.positions.T)))
        gui.add_markdown("The simulated (true) vehicle. The controller keeps its own model of it "
                         "(Controller tab, 'controller's model').")  # fmt: skip

        def scalar(name, label, limit, **kw):
            return b.slider(("vehicle", name), label, limit,
                            write=lambda val, view: true_vehicle_field_change(view, name, (), float(val)), **kw)  # fmt: skip

        def element(name, i, label, limit, **kw):
            return b.slider(("vehicle", name, i), label, limit,
                            write=lambda val, view: true_vehicle_field_change(view, name, (i,), float(val)), **kw)  # fmt: skip

        self.mass = scalar("mass", "mass", LIMITS["vehicle.mass"])
        self.cog = [element("cog_offset", i, f"CoG offset {a}", LIMITS["vehicle.cog_offset"], fallback=0.5 * L)
                    for i, a in enumerate("xy")]  # fmt: skip
        self.J = [b.slider(("vehicle", "inertia", i), f"J{a}", LIMITS["vehicle.inertia.principal"],
                           read=lambda view, i=i: float(view.preset.vehicle.inertia[i, i]),
                           write=lambda val, view, i=i: true_vehicle_field_change(
                               view, "inertia", inertia_element(view, i), float(val)))
                  for i, a in enumerate("xyz")]  # fmt: skip
        self.full_inertia_md = gui.add_markdown("", visible=False)
        self.drag = [element("body_drag", i, f"body drag {a}", LIMITS["vehicle.body_drag"], fallback=_drag_fallback(v))
                     for i, a in enumerate("xyz")]  # fmt: skip
        self.tau = scalar("motor_time_constant", "motor time constant", LIMITS["vehicle.motor_time_constant"],
                          fallback=0.05, factor=4.0)  # fmt: skip

        with gui.add_folder("rotor layout", expand_by_default=True):
            self.layouts = self._layouts()
            names = tuple(self.layouts) or ("(none)",)
            self.layout = gui.add_dropdown("layout from preset (-)", options=names, initial_value=names[0])
            self.apply_layout = gui.add_button("use this layout",
                                               hint="replace the rotors (positions, spins, limits) by the preset's")  # fmt: skip
            self.apply_layout.on_click(lambda _e: self._use_layout(self.layout.value))
            self.layout_md = gui.add_markdown("")
        self._scale = None
        ctx.syncers.append(self.sync)
        self.sync(b.view.preset)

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
        """``vehicle.<field>`` set whole to ``value``, the controller's belief left as it was."""
        value = Replace(list(value)) if isinstance(value, (list, tuple)) else value
        self.ctx.submitter.patch(true_vehicle_field_change(self.ctx.bindings.view, field, (), value))

    def _use_layout(self, name: str) -> None:
        """Fly with the rotors of another preset; the rest of the vehicle stays.

        Same rotor count: a change in flight (the rotor list replaced, the controller's per-rotor
        beliefs about the old rotors dropped). Another count: ``Engine.load_preset`` (a change
        may not change the number of rotors), which restarts the flight.
        """
        path = self.layouts.get(name)
        if path is None:
            return
        eng = self.ctx.engine

        def run():
            rotors = nc.load_preset(path).vehicle.to_dict()["rotors"]
            same = len(rotors) == eng.configuration.preset.vehicle.n_rotors
            change = fly_rotors(eng, rotors)
            if same:
                change.wait(2.0)
                self.ctx.notify("Vehicle", f"now flying the rotor layout of {path.stem}")
            else:
                self.ctx.notify("Vehicle", f"{len(rotors)} rotors from {path.stem}: the flight restarted")
            return change

        self.ctx.submitter.call("layout", run, what="rotor layout not applied")

    # ------------------------------------------------------------ showing
    def sync(self, preset) -> None:
        """What is not a bound control: the rotor table, the full-inertia note, and slider spans
        that scale with the vehicle (its size, its weight)."""
        v = preset.vehicle
        scale = (float(np.max(np.hypot(*v.positions.T))), _drag_fallback(v))
        if scale != self._scale:
            self._scale = scale
            for h in self.cog:
                h._nrotor_span["fallback"] = 0.5 * scale[0]
            for h in self.drag:
                h._nrotor_span["fallback"] = scale[1]
        rows = ["| rotor | x (m) | y (m) | c (m) | thrust (N) |", "|---|---|---|---|---|"]
        for i, r in enumerate(v.rotors):
            rows.append(f"| {i + 1} | {number_text(r.x)} | {number_text(r.y)} | {r.c:+.3g} | "
                        f"{number_text(r.thrust_min)} - {number_text(r.thrust_max)} |")  # fmt: skip
        text = f"Current: {v.n_rotors} rotors.\n\n" + "\n".join(rows)
        if self.layout_md.content != text:
            self.layout_md.content = text
        J = v.inertia
        full = bool(np.count_nonzero(J - np.diag(np.diag(J))) > 0)
        if self.full_inertia_md.visible != full:
            self.full_inertia_md.visible = full
        if full:
            off = ", ".join(f"J{a}{b} {number_text(J[i, j])}" for (i, a), (j, b) in (((0, "x"), (1, "y")), ((0, "x"), (2, "z")),
                                                                                  ((1, "y"), (2, "z"))))  # fmt: skip
            text = (f"The inertia is a full matrix; these sliders set its diagonal, the off-diagonal terms stay "
                    f"({plain(off)} {unit_text('kg m^2')}).")  # fmt: skip
            if self.full_inertia_md.content != text:
                self.full_inertia_md.content = text
