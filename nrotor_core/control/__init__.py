"""Control (sec. 4.3): LQR design, allocation, and packing the controller for the kernels.

The ``controller:`` section itself (data and checks) is :mod:`nrotor_core.config.controller`;
its names are re-exported here.
"""

from ..config.controller import (
    CONTINUOUS,
    ControllerConfig,
    Limits,
    LQRConfig,
    LQRWeights,
    PIDConfig,
    PIDGains,
    controller_from_dict,
    decimation,
    rate_hz,
)  # fmt: skip
from ..preset import controller_vehicle  # (the controller's belief: the vehicle and controller sections together)
from .allocation import allocate, allocation_arrays, torque_authority
from .lqr import channel_gain, channel_models, design_gains, discretise
from .pack import ControllerArrays, controller_arrays

__all__ = [
    "CONTINUOUS", "ControllerArrays", "ControllerConfig", "LQRConfig", "LQRWeights", "Limits", "PIDConfig",
    "PIDGains", "allocate", "allocation_arrays", "channel_gain", "channel_models", "controller_arrays",
    "controller_from_dict", "controller_vehicle", "decimation", "design_gains", "discretise", "rate_hz",
    "torque_authority",
]  # fmt: skip
