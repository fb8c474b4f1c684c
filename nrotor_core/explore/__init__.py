"""Explorers for the discussion points of chapter 2: numbers a student can turn over.

* :mod:`~nrotor_core.explore.rotations` (2.6.3 a-c, 2.6.4 a-b): the three coordinate
  rotations of eq. 2.1-2.3 for a roll, pitch and yaw, their product in the script's order
  and in another (they do not commute), ``T(psi)`` and its inverse, the intermediate frames
  and gimbal lock.
* :mod:`~nrotor_core.explore.allocation` (2.6.5 a-c, 4.3.1): for a layout and a desired
  ``[f_total, tau_x, tau_y, tau_z]``, the set of rotor thrusts that produce it, the
  pseudo-inverse's choice beside the max-margin one, the nearest attainable actuation when
  none does, and the closed form of a symmetric quad.

They sit on top of the physics (``rotation``, ``actuators``, ``trim``); nothing below
imports them. ``nrotor rotation`` and ``nrotor allocate`` print them.
"""

from __future__ import annotations

from .allocation import AllocationReport, Violation, explore_allocation, figure_2_8_letters, hover_wrench
from .rotations import GimbalLock, RotationReport, explore_rotation

__all__ = [
    "AllocationReport",
    "GimbalLock",
    "RotationReport",
    "Violation",
    "explore_allocation",
    "explore_rotation",
    "figure_2_8_letters",
    "hover_wrench",
]
