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

**Tilted rotors** (:attr:`nrotor_core.config.vehicle.Vehicle.tilted`): the columns solve
the four rows of ``M_layout`` (thrust along ``z^(B)``, torques) exactly and, among those
solutions, give the least sideways force ``(f_x, f_y)`` (none where ``M_wrench`` has rank 6);
two more columns give a sideways force alone, for the full-wrench mode
(:data:`nrotor_core.kernels.control.MODE_WRENCH`). The collective direction is the trim's,
which tilted rotors solve with all six rows (no sideways force, :mod:`nrotor_core.trim`).

Priority when limits bind (see :func:`nrotor_core.kernels.control.allocate_wrench`):
roll and pitch torque first, then the collective thrust, then the sideways force, then
yaw torque.
:func:`torque_authority` is the torque this allocation can produce about each
axis at hover; the rate loops limit their requests to it (anti-windup).
"""

from __future__ import annotations

import numpy as np

from ..actuators import actuation_report, layout_matrix, wrench_matrix
from ..config.vehicle import Vehicle
from ..kernels import control as kc
from ..trim import trim


def allocation_arrays(vehicle_c: Vehicle) -> np.ndarray:
    """(N, 9) allocation table of the controller model (columns ``A_*`` of the kernel)."""
    t = trim(vehicle_c)
    M = layout_matrix(vehicle_c, healthy_only=True)
    eff = vehicle_c.efficiency
    table = np.zeros((vehicle_c.n_rotors, kc.N_ALLOC))
    table[:, kc.A_DT] = t.thrusts / vehicle_c.weight
    if vehicle_c.tilted:
        P, side = tilted_directions(vehicle_c)
        table[:, kc.A_PX : kc.A_PZ + 1] = P
        table[:, kc.A_FX : kc.A_FY + 1] = side
    else:
        P = np.linalg.pinv(M)
        table[:, kc.A_PX : kc.A_PZ + 1] = P[:, 1:4]
    table[:, kc.A_LO] = eff * vehicle_c.thrust_min
    table[:, kc.A_HI] = eff * vehicle_c.thrust_max
    table[:, kc.A_EFF] = eff
    return table


def tilted_directions(vehicle_c: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """``(P, S)``: (N, 3) torque and (N, 2) sideways-force directions of tilted rotors (healthy ones only).

    With ``M4`` the healthy ``M_layout`` (rows ``f_z, tau``), ``L`` the sideways rows of
    ``M_wrench`` (``f_x, f_y``) and ``Z`` an orthonormal basis of the null space of ``M4``:
    ``P = (I - Z (L Z)^+ L) M4^+`` restricted to the torque columns, so ``M4 P = [0; I]``
    exactly (the torque alone, no thrust along ``z^(B)``) with the least sideways force
    ``L P`` that any such columns have (none when ``M_wrench`` has rank 6); ``S = Z (L Z)^+``
    gives a sideways force and nothing of ``M4``'s (exactly, when ``M_wrench`` has rank 6).
    ``(L Z)^+`` leaves out the directions in which a sideways force costs more than 1 /
    :data:`SIDE_EFFICIENCY` newtons of thrust moved per newton (:func:`_side_inverse`).
    """
    W = wrench_matrix(vehicle_c, healthy_only=True)
    M4, L = W[2:6], W[0:2]
    P4 = np.linalg.pinv(M4)
    _, s, Vt = np.linalg.svd(M4, full_matrices=True)
    tol = max(M4.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)
    Z = Vt[int(np.sum(s > tol)) :].T
    G = _side_inverse(L @ Z) if Z.shape[1] else np.zeros((0, 2))
    P = P4 - Z @ (G @ (L @ P4))
    return P[:, 1:4], Z @ G


#: a sideways force direction that gives less than this many newtons per newton of thrust moved
#: between the rotors (singular values of ``L Z``) is not used: cancelling or making a sideways force
#: there would shuffle large thrusts (e.g. a slight inward tilt: 0.001 N per N), so it is left alone
SIDE_EFFICIENCY = 0.05


def _side_inverse(LZ: np.ndarray) -> np.ndarray:
    """``(L Z)^+`` over the singular directions with at least :data:`SIDE_EFFICIENCY` N of sideways
    force per N of thrust (a truncated pseudo-inverse)."""
    U, s, Vt = np.linalg.svd(LZ, full_matrices=False)
    keep = s >= SIDE_EFFICIENCY
    return (Vt[keep].T / s[keep]) @ U[:, keep].T


#: the least sideways force at hover, as a fraction of the weight, for the full-wrench mode: below it
#: (a rank-6 layout whose tilts barely push sideways, e.g. a slight inward tilt) the cascade, which
#: tilts the whole thrust, moves the vehicle better; 0.1 m g is a sideways acceleration of about 1 m/s^2
MIN_SIDE_FORCE = 0.1


def fully_actuated(vehicle_c: Vehicle) -> bool:
    """Whether the controller model's ``M_wrench`` of its healthy rotors has rank 6: it can set every body
    force and torque (the full-wrench mode needs this and :func:`wrench_mode`'s sideways force)."""
    return vehicle_c.tilted and actuation_report(vehicle_c, healthy_only=True).fully_actuated


def wrench_mode(vehicle_c: Vehicle, table: np.ndarray | None = None) -> bool:
    """Whether the controller flies the full-wrench mode (:data:`nrotor_core.kernels.control.MODE_WRENCH`):
    :func:`fully_actuated`, and the sideways force the allocation delivers at hover
    (:func:`side_force_authority`) is at least :data:`MIN_SIDE_FORCE` of the weight."""
    return fully_actuated(vehicle_c) and side_force_authority(vehicle_c, table) >= MIN_SIDE_FORCE * vehicle_c.weight


def side_force_authority(vehicle_c: Vehicle, table: np.ndarray | None = None) -> float:
    """The sideways force [N] the allocation delivers at hover along body x and y, the least of
    the four directions ``+-x``, ``+-y`` (each alone, no torque, ``f_total = m g``); 0 when the
    layout is not fully actuated."""
    if not fully_actuated(vehicle_c):
        return 0.0
    if table is None:
        table = allocation_arrays(vehicle_c)
    W = wrench_matrix(vehicle_c)
    eff = vehicle_c.efficiency
    big = 4.0 * float(np.sum(np.abs(W[:2]), axis=0) @ np.abs(table[:, kc.A_HI])) + 1.0
    cmd = np.empty(vehicle_c.n_rotors)
    scratch = np.empty(vehicle_c.n_rotors)
    reach = []
    for axis in (0, 1):
        for sign in (-1.0, 1.0):
            side = [0.0, 0.0]
            side[axis] = sign * big
            kc.allocate_wrench(side[0], side[1], vehicle_c.weight, 0.0, 0.0, vehicle_c.weight, 0.0, 0.0, 0.0, table,
                               scratch, cmd)  # fmt: skip
            reach.append(max(0.0, sign * float(W[axis] @ (cmd * eff))))
    return float(min(reach))


def allocate(vehicle_c: Vehicle, f_total: float, tau, side=None) -> np.ndarray:
    """Rotor thrust *commands* for the requested actuation (Python entry point of the kernel).

    Within the limits the thrusts produced (command x efficiency) satisfy
    ``M_layout f = [f_total, tau_x, tau_y, tau_z]`` exactly. ``side`` (tilted rotors): a
    body-frame sideways force ``(f_x, f_y)`` [N] as well (:func:`tilted_directions`); without
    it, tilted rotors give the least sideways force the layout allows. Beyond the rotors' bounds
    the force is cut back along the line from the level hover's ``[0, 0, m g]`` to the request
    (:func:`nrotor_core.kernels.control.allocate_wrench`).
    """
    table = allocation_arrays(vehicle_c)
    cmd = np.zeros(vehicle_c.n_rotors)
    tau = np.asarray(tau, dtype=float)
    if side is None:
        kc.allocate(float(f_total), float(tau[0]), float(tau[1]), float(tau[2]), table, np.empty_like(cmd), cmd)
    else:
        fx, fy = (float(v) for v in side)
        kc.allocate_wrench(fx, fy, float(f_total), 0.0, 0.0, vehicle_c.weight, float(tau[0]), float(tau[1]),
                           float(tau[2]), table, np.empty_like(cmd), cmd)  # fmt: skip
    return cmd


def torque_authority(vehicle_c: Vehicle, table: np.ndarray | None = None) -> np.ndarray:
    """(3, 2) ``[lo, hi]`` torque [N m] the allocation produces about each body axis at hover.

    For axis ``i`` (roll, pitch, yaw) alone (the other two torques zero) at
    the hover request ``f_total = m g``: the torque the allocation kernel
    delivers for an unreachably large request of either sign, evaluated on the
    controller model's layout (``M_layout`` times the produced thrusts). Within
    this range a request about that axis alone is reproduced exactly; beyond it
    the allocation scales it down, so a larger request only winds up the
    rate-loop integrators.

    This is the allocation's own authority, with its fixed collective and
    torque directions and its priorities (roll and pitch may move the
    collective, yaw may not). It is not :func:`nrotor_core.trim.torque_ranges`,
    which optimises over every thrust combination: on a hexa-rotor that range
    can be larger than what this allocation delivers (on
    ``presets/demo_hexa_rotor_failure.yaml``, yaw +-0.288 N m against
    +-0.183 N m), and a request between the two would still wind up.

    A side with no authority (the trim leaves a rotor at a limit, margin 0) is
    ``-+BIG``: no limit there, so that the limit is never active at hover,
    where the loops are linearised (:func:`nrotor_core.analyse`).

    Parameters
    ----------
    vehicle_c : Vehicle
        The controller's model.
    table : (N, 7) ndarray, optional
        Its :func:`allocation_arrays`, if already built.
    """
    if table is None:
        table = allocation_arrays(vehicle_c)
    M = layout_matrix(vehicle_c)
    eff = vehicle_c.efficiency
    # a torque no thrusts within the bounds reach: the request every probe below exceeds
    reach = float(np.abs(M[1:4]).sum(axis=0) @ np.maximum(np.abs(table[:, kc.A_LO]), np.abs(table[:, kc.A_HI])))
    big = 4.0 * reach + 1.0
    tol = 1e-9 * max(reach, 1e-300)
    out = np.empty((3, 2))
    cmd = np.empty(vehicle_c.n_rotors)
    scratch = np.empty(vehicle_c.n_rotors)
    for axis in range(3):
        for col, sign in ((0, -1.0), (1, 1.0)):
            tau = np.zeros(3)
            tau[axis] = sign * big
            kc.allocate(vehicle_c.weight, tau[0], tau[1], tau[2], table, scratch, cmd)
            delivered = sign * float(M[1 + axis] @ (cmd * eff))
            out[axis, col] = sign * delivered if delivered > tol else sign * kc.BIG
    return out
