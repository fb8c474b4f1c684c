"""nrotor_core: model, simulate and control an N-rotor vehicle (the course script's chapters 2-4).

Typical use::

    import nrotor_core as nc
    preset = nc.load_preset("presets/crazyflie2.yaml")
    veh = preset.vehicle
    nc.layout_matrix(veh)             # M_layout, eq. 2.17
    nc.equilibrium_thrusts(veh)       # eq. 4.1
    A, B = nc.hover_linearisation(veh)  # eq. 4.8 / A.25

The names below are loaded on first use (PEP 562), so ``import nrotor_core.presets`` or
``nc.load_preset`` does not import Numba's kernels or python-control; ``nc.simulate`` does.
The modules, bottom to top: ``errors`` and ``validation``; the section schemas in
``config/``; the aggregate ``preset``; ``yamlio``; the change language ``changes``; the
front door ``presets``; the physics (``rotation``, ``actuators``, ``trim``, ``dynamics``,
``linearisation``) and packing for the kernels (``control/``, ``estimation``, ``packing``);
the one loop runner ``runner``; then ``simulation`` (and ``batch``, many flights at once), the
real-time ``engine/`` package,
``analysis`` (on ``analysis_results``, ``sampled_loop``, ``loop_margins`` and ``channel_analysis``)
and ``explore/`` (the rotations and allocation explorers of sec. 2.6), and on
top of them ``responses``, ``prediction`` and ``tuning`` (the tuning loop of issue 13) and
``exercises/`` (the course's exercises). No module imports one above it.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: public name -> module it lives in
_EXPORTS = {
    "actuators": ("ACTUATORS", "ActuationReport", "actuation_report", "layout_matrix"),
    "dynamics": ("STATE_NAMES", "PlantTrajectory", "body_torques", "integrate", "integrate_trajectory",
                 "state_derivative"),
    "errors": ("LayoutError", "NRotorError", "PresetError", "SingularityError", "TrimError"),
    "layouts": ("evenly_spaced", "hexa", "octo", "quad_plus", "quad_x", "smiley_octo"),
    "linearisation": ("LinearModel", "actuator_model", "hover_linearisation", "hover_model", "inner_model",
                      "outer_model"),
    "presets": ("Preset", "dump_preset", "load_preset", "parse_preset", "preset_from_dict", "vehicle_from_dict"),
    "rotation": ("body_rates_from_euler_rates", "euler_rate_matrix", "euler_rate_matrix_dot",
                 "euler_rate_matrix_inv", "rotation_matrix"),
    "trim": ("FailureCase", "TrimResult", "equilibrium_thrusts", "single_failure_report", "torque_ranges", "trim"),
    "simulation": ("SimulationResult", "simulate"),
    "batch": ("simulate_batch",),
    "analysis": ("Analysis", "analyse"),
    "engine": ("Engine",),
    "explore": ("explore_allocation", "explore_rotation"),
    "prediction": ("predict_step", "standard_step"),
    "tuning": ("suggest_gains",),
    "sweeps": ("SweepInterrupted", "SweepTable", "Uniform", "sweep"),
    "config.vehicle": ("Rotor", "Vehicle"),
}  # fmt: skip
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}

# ``trim`` names a module and its function: importing the module would bind the module here
# (the import system sets the attribute), so the function is bound before that can happen.
from .trim import trim  # noqa: E402, F401 - re-exported

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'nrotor_core' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
