"""Control allocation (sec. 2.5, 4.3.2): ``[f_total, tau_x, tau_y, tau_z]`` to rotor thrusts.

Built on the controller model's layout, using only the rotors it believes
healthy (efficiency > 0):

* the **collective direction** ``d_T = f_hover / (m g)``: scaling the trim
  thrusts of eq. 4.1 changes the total thrust and no torque ("thrust
  conversion" of Figure 4.2), and it keeps every rotor as far from its limits
  as the trim does;
* the **torque directions**: the last three columns of the pseudo-inverse of
  the healthy ``M_layout``, each giving one unit of torque and nothing else
  (the pseudo-inverse is fine for these adjustments; sec. 4.3.1 warns against
  it only for the equilibrium itself).

Priority when limits bind (see :func:`nrotor_core.kernels.control.allocate`):
roll and pitch torque first, then the collective thrust, then yaw torque.
"""

from __future__ import annotations

import numpy as np

from ..actuators import layout_matrix
from ..kernels import control as kc
from ..trim import trim
from ..vehicle import Vehicle


def allocation_arrays(vehicle_c: Vehicle) -> np.ndarray:
    """(N, 7) allocation table of the controller model (columns ``A_*`` of the kernel)."""
    t = trim(vehicle_c)
    M = layout_matrix(vehicle_c, healthy_only=True)
    P = np.linalg.pinv(M)
    eff = vehicle_c.efficiency
    table = np.zeros((vehicle_c.n_rotors, 7))
    table[:, kc.A_DT] = t.thrusts / vehicle_c.weight
    table[:, kc.A_PX : kc.A_PZ + 1] = P[:, 1:4]
    table[:, kc.A_LO] = eff * vehicle_c.thrust_min
    table[:, kc.A_HI] = eff * vehicle_c.thrust_max
    table[:, kc.A_EFF] = eff
    return table


def allocate(vehicle_c: Vehicle, f_total: float, tau) -> np.ndarray:
    """Rotor thrust *commands* for the requested actuation (Python entry point of the kernel).

    Within the limits the thrusts produced (command x efficiency) satisfy
    ``M_layout f = [f_total, tau_x, tau_y, tau_z]`` exactly.
    """
    table = allocation_arrays(vehicle_c)
    cmd = np.zeros(vehicle_c.n_rotors)
    tau = np.asarray(tau, dtype=float)
    kc.allocate(float(f_total), float(tau[0]), float(tau[1]), float(tau[2]), table, np.empty_like(cmd), cmd)
    return cmd
