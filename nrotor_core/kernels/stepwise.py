"""The closed loop of :mod:`.closed_loop` in pieces, for a loop that calls a student's Python code.

:func:`.closed_loop.closed_loop` runs the whole step (sense, control, record, plant) inside one
Numba call, which cannot call back into Python. When a student's controller or equations of
motion fly (:mod:`nrotor_core.exercises.student_runner`), a Python loop steps the flight and
calls the pieces here between the student's calls, so everything that is not the student's
code is still compiled and is the same code the built-in loop runs:

* :func:`sense` - the ideal measurement or the estimators, and the reference, at step ``k``;
* :func:`builtin_control` - the built-in (black-box) controller's updates and allocation;
* :func:`record` - one history row (the kernel's own ``_record``);
* :func:`plant_step` - the reference plant's RK4 step and the ground;
* :func:`stage_thrusts` and :func:`finish_student_step` - the actuator model around a step
  of the student's equations of motion (the thrust produced at the RK4 stage times, then the
  new internal state, the motors and the ground);
* :func:`reference_derivative` - eq. 2.15 without drag on the 12-state, the model a student's
  ``state_derivative`` is compared with along the flight (the residual);
* :func:`command_wrench` - the total thrust and torques a student's commands ask for (the
  ``internals`` columns of the history).
"""

import math

from numba import njit

from . import closed_loop as kcl
from . import control as kc
from . import estimation as ke
from .plant import (
    B_MOTOR_TAU,
    JIT,
    R_DZ,
    R_EFF,
    R_FMAX,
    R_FMIN,
    R_KX,
    R_KY,
    R_KZ,
    internal_from_state,
    rk4_step,
    state_from_internal,
)  # fmt: skip
from .reference import reference_at


@njit(**JIT)
def sense(k, dt, x, motor, body, rotors, ref_signals, ref_waypoints, est, emem, state, meas, ref):
    """``state`` (the true 12-state), ``meas`` (what the controllers see) and ``ref`` at step ``k``.

    Returns False when the estimate became non-finite (nothing else is then valid)."""
    if est[ke.E_ON] == 0.0:
        kcl.measure(x, state, meas)
    else:
        ke.estimate(k, x, motor, body, rotors, est, emem, state, meas)
        if not kcl._meas_finite(meas):
            return False
    reference_at(ref_signals, ref_waypoints, k * dt, ref)
    return True


@njit(**JIT)
def builtin_control(k, meas, ref, cs, pid, lqr, Jc, alloc, n_inner, n_outer, h_inner, h_outer, mem, cmd, att,
                    scratch):  # fmt: skip
    """The built-in controller's updates due at step ``k`` (as in the closed-loop kernel).

    Returns 1 when nothing non-finite came out (or nothing was due), 0 when an output became
    non-finite."""
    updated = False
    if k % n_outer == 0:
        int_x, int_y = mem[kc.M_INT + kc.P_X], mem[kc.M_INT + kc.P_Y]
        kc.outer_update(meas, ref, cs, pid, lqr, mem, h_outer)
        kcl.attitude_reference(meas, ref, cs, pid, mem, int_x, int_y, att)
        updated = True
    if k % n_inner == 0:
        kc.inner_update(meas, cs, pid, lqr, Jc, mem, h_inner)
        kc.allocate_wrench(mem[kc.M_F_LAT], mem[kc.M_F_LAT + 1], mem[kc.M_F_TOTAL], mem[kc.M_F_WEIGHT],
                           mem[kc.M_F_WEIGHT + 1], mem[kc.M_F_WEIGHT + 2], mem[kc.M_TAU], mem[kc.M_TAU + 1],
                           mem[kc.M_TAU + 2], alloc, scratch, cmd)  # fmt: skip
        updated = True
    if updated and not kcl._outputs_finite(mem, cmd):
        return 0
    return 1


@njit(**JIT)
def record(row, t, state, meas, ref, cmd, motor, rotors, mem, x, att,
           rec_t, rec_state, rec_ref, rec_cmd, rec_thrust, rec_aux, rec_est, rec_rates, rec_att):  # fmt: skip
    """One history row, as the closed-loop kernel writes it."""
    kcl._record(row, t, state, meas, ref, cmd, motor, rotors, mem, x, att,
                rec_t, rec_state, rec_ref, rec_cmd, rec_thrust, rec_aux, rec_est, rec_rates, rec_att)  # fmt: skip


@njit(**JIT)
def plant_step(x, motor, cmd, dt, body, J, J_inv, rotors, work, target, ground, status, t_next):
    """The reference plant's step (RK4 with the actuator model) and the ground; False on a crash."""
    rk4_step(x, motor, cmd, dt, body, J, J_inv, rotors, work, target)
    return kcl.ground_contact(x, ground, status, t_next)


@njit(**JIT)
def crash_state(x, est, state, meas):
    """The row of a crash: the true state after the step (``meas`` too when ideal)."""
    if est[ke.E_ON] == 0.0:
        kcl.measure(x, state, meas)
    else:
        state_from_internal(x, state)


@njit(**JIT)
def stage_thrusts(motor, cmd, dt, body, rotors, target, thrusts):
    """The thrust each rotor produces at the RK4 stage times of a step, as :func:`.plant.rk4_step` has it.

    ``target`` (N,) gets the saturated command; ``thrusts`` (3, N) the produced thrust
    (efficiency times the motor's) at the start, the middle and the end of the step."""
    tau = body[B_MOTOR_TAU]
    if tau > 0.0:
        d_half = math.exp(-0.5 * dt / tau)
        d_full = d_half * d_half
        d_start = 1.0
    else:
        d_half = 0.0
        d_full = 0.0
        d_start = 0.0
    for i in range(rotors.shape[0]):
        c = cmd[i]
        if c < rotors[i, R_FMIN]:
            c = rotors[i, R_FMIN]
        elif c > rotors[i, R_FMAX]:
            c = rotors[i, R_FMAX]
        target[i] = c
        e = rotors[i, R_EFF]
        thrusts[0, i] = e * (c + (motor[i] - c) * d_start)
        thrusts[1, i] = e * (c + (motor[i] - c) * d_half)
        thrusts[2, i] = e * (c + (motor[i] - c) * d_full)


@njit(**JIT)
def finish_student_step(new_state, x, motor, target, dt, body, ground, status, t_next):
    """After a step of the student's equations: ``x`` from the new 12-state, the motors moved, the
    ground applied. Returns False on a crash (``status`` written)."""
    for j in range(12):
        if not math.isfinite(new_state[j]):
            status[0], status[1], status[2] = kcl.CRASH_NONFINITE, t_next, kcl.NONFINITE_STATE
            return False
    internal_from_state(new_state, x)
    tau = body[B_MOTOR_TAU]
    d_full = math.exp(-dt / tau) if tau > 0.0 else 0.0
    for i in range(motor.shape[0]):
        motor[i] = target[i] + (motor[i] - target[i]) * d_full
    return kcl.ground_contact(x, ground, status, t_next)


@njit(**JIT)
def reference_derivative(s, f, mass, g, J, J_inv, layout, out):
    """Eq. 2.15 without drag: the 12-state's derivative for produced thrusts ``f`` (N,).

    ``layout`` (3, N) is ``[x_i; y_i; c_i]`` about the CoG (the script's parameters, rotors
    along +z of the body). ``p_ddot = R(psi) [0, 0, sum f] / m - [0, 0, g]`` (eq. 2.5),
    ``omega = T psi_dot`` (eq. 2.10), ``omega_dot = J^-1 (tau - omega x J omega)`` (eq. 2.8) and
    ``psi_ddot = T^-1 (omega_dot - T_dot psi_dot)`` (eq. 2.14)."""
    roll, pitch, yaw = s[6], s[7], s[8]
    dr, dp, dy = s[9], s[10], s[11]
    sg, cg = math.sin(roll), math.cos(roll)
    sb, cb = math.sin(pitch), math.cos(pitch)
    sa, ca = math.sin(yaw), math.cos(yaw)
    ft = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for i in range(f.shape[0]):
        ft += f[i]
        tx += f[i] * layout[1, i]
        ty -= f[i] * layout[0, i]
        tz += f[i] * layout[2, i]
    # third column of R = Rz(yaw) Ry(pitch) Rx(roll) (eq. 2.3)
    r02 = ca * sb * cg + sa * sg
    r12 = sa * sb * cg - ca * sg
    r22 = cb * cg
    out[0], out[1], out[2] = s[3], s[4], s[5]
    out[3] = r02 * ft / mass
    out[4] = r12 * ft / mass
    out[5] = r22 * ft / mass - g
    out[6], out[7], out[8] = dr, dp, dy
    wx = dr - sb * dy
    wy = cg * dp + sg * cb * dy
    wz = -sg * dp + cg * cb * dy
    hx = J[0, 0] * wx + J[0, 1] * wy + J[0, 2] * wz
    hy = J[1, 0] * wx + J[1, 1] * wy + J[1, 2] * wz
    hz = J[2, 0] * wx + J[2, 1] * wy + J[2, 2] * wz
    mx = tx - (wy * hz - wz * hy)
    my = ty - (wz * hx - wx * hz)
    mz = tz - (wx * hy - wy * hx)
    ax = J_inv[0, 0] * mx + J_inv[0, 1] * my + J_inv[0, 2] * mz
    ay = J_inv[1, 0] * mx + J_inv[1, 1] * my + J_inv[1, 2] * mz
    az = J_inv[2, 0] * mx + J_inv[2, 1] * my + J_inv[2, 2] * mz
    # T_dot psi_dot (eq. A.6), then T^-1 (eq. 2.13)
    bx = ax - (-cb * dp * dy)
    by = ay - (-sg * dr * dp + (cg * dr * cb - sg * sb * dp) * dy)
    bz = az - (-cg * dr * dp + (-sg * dr * cb - cg * sb * dp) * dy)
    tb = sb / cb
    out[9] = bx + sg * tb * by + cg * tb * bz
    out[10] = cg * by - sg * bz
    out[11] = (sg * by + cg * bz) / cb


@njit(**JIT)
def command_wrench(cmd, rotors, mem):
    """``mem``'s total-thrust and torque slots (the history's ``internals``) from thrust commands."""
    ft = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for i in range(rotors.shape[0]):
        ft += cmd[i] * rotors[i, R_DZ]
        tx += cmd[i] * rotors[i, R_KX]
        ty += cmd[i] * rotors[i, R_KY]
        tz += cmd[i] * rotors[i, R_KZ]
    mem[kc.M_F_TOTAL] = ft
    mem[kc.M_TAU] = tx
    mem[kc.M_TAU + 1] = ty
    mem[kc.M_TAU + 2] = tz
