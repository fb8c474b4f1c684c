"""nrotor_core: model, actuators, trim and linearisation of an N-rotor vehicle.

The physics of chapters 2 and 4 of the course script. Typical use::

    import nrotor_core as nc
    preset = nc.load_preset("presets/crazyflie2.yaml")
    veh = preset.vehicle
    nc.layout_matrix(veh)             # M_layout, eq. 2.17
    nc.equilibrium_thrusts(veh)       # eq. 4.1
    A, B = nc.hover_linearisation(veh)  # eq. 4.8 / A.25
"""

from . import _numba_setup  # noqa: F401  (before any kernel is compiled)
from .actuators import ACTUATORS, ActuationReport, actuation_report, layout_matrix
from .dynamics import STATE_NAMES, PlantTrajectory, body_torques, integrate, integrate_trajectory, state_derivative
from .errors import LayoutError, NRotorError, PresetError, SingularityError, TrimError
from .layouts import evenly_spaced, hexa, octo, quad_plus, quad_x, smiley_octo
from .linearisation import LinearModel, actuator_model, hover_linearisation, hover_model, inner_model, outer_model
from .presets import Preset, dump_preset, load_preset, parse_preset, preset_from_dict, vehicle_from_dict
from .rotation import body_rates_from_euler_rates, euler_rate_matrix, euler_rate_matrix_dot, euler_rate_matrix_inv, rotation_matrix
from .trim import FailureCase, TrimResult, equilibrium_thrusts, single_failure_report, torque_ranges, trim
from .simulation import SimulationResult, simulate, simulate_batch
from .analysis import Analysis, analyse
from .engine import Engine
from .vehicle import Rotor, Vehicle

__version__ = "0.1.0"

__all__ = [
    "ACTUATORS", "STATE_NAMES", "body_rates_from_euler_rates", "ActuationReport", "Analysis", "Engine", "SimulationResult", "analyse", "simulate",
    "simulate_batch", "FailureCase", "LayoutError", "LinearModel",
    "NRotorError", "PlantTrajectory", "Preset", "PresetError", "Rotor", "SingularityError",
    "TrimError", "TrimResult", "Vehicle", "actuation_report", "actuator_model", "body_torques",
    "dump_preset", "equilibrium_thrusts", "euler_rate_matrix", "euler_rate_matrix_dot",
    "euler_rate_matrix_inv", "evenly_spaced", "hexa", "hover_linearisation", "hover_model",
    "inner_model", "integrate", "integrate_trajectory", "layout_matrix", "load_preset", "octo",
    "outer_model", "parse_preset", "preset_from_dict", "quad_plus", "quad_x", "rotation_matrix",
    "single_failure_report", "smiley_octo", "state_derivative", "torque_ranges", "trim",
    "vehicle_from_dict",
]  # fmt: skip
