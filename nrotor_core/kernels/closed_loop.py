"""The closed loop in Numba: reference, controller, allocation, actuators, plant, ground.

One call advances ``n_steps`` plant steps; the engine calls it in chunks, so
every piece of state that must survive a chunk (plant, motors, controller
memory, held commands, step counter) lives in arrays the caller owns.

Controller timing: the outer loop updates at steps ``k % n_outer == 0``, the
inner loop (and allocation) at ``k % n_inner == 0``, reading the state at the
start of that step; between updates their outputs are held (zero-order
hold). ``k`` is the global step index, so chunking does not shift updates.

Ground (``ground`` array ``[enabled, touchdown_speed, touchdown_tilt, bound]``):
the plane z = 0 carries the vehicle. Reaching it faster than
``touchdown_speed`` [m/s] or tilted more than ``touchdown_tilt`` [rad] is a
crash; otherwise the vehicle rests (velocity and body rates zero, flat, yaw
kept) until the thrust lifts it. Leaving the box ``|p_i| <= bound`` or a
non-finite state is a crash too.

Non-finite numbers never reach a record: a non-finite plant state after a step, a
non-finite estimate, or a non-finite controller output (``omega_ref``, ``f_total``,
``tau``, the commands) right after an update is a crash (:data:`CRASH_NONFINITE`, with
``status[2]`` saying which, :data:`NONFINITE_STATE` ...), and the kernel returns before
recording that step. For a non-finite state the crash row is not written either (the
caller rewinds to the last finite step, :mod:`nrotor_core.runner`); every other crash
records the state after the step, which is finite.

The loop's own memory: ``mem`` is the controller's memory (``kernels.control.N_MEM``)
followed by the attitude reference the position loop last asked for
(:data:`M_ATT_REF`, roll, pitch, yaw [rad]; :data:`N_LOOP_MEM` in all). It is recorded
in ``rec_att`` and carried from call to call; a caller that passes the controller's
memory alone (``N_MEM``; the linearisation of :mod:`nrotor_core.analysis`, the batch)
gets it held within the call only (NaN before the first outer update of the call).
"""

import math

import numpy as np
from numba import njit, prange
from numba.extending import intrinsic

from . import control as kc
from . import estimation as ke
from .plant import INLINE, JIT, N_X, quaternion_to_euler, rk4_step, state_from_internal
from .reference import reference_at


@intrinsic
def _borrow(typingctx, arr):
    """The same array without a reference-count owner, so passing it on costs no atomics.

    Every call of a helper kernel increments and decrements the reference count of
    each array it is given; in this loop that was about 60 % of a step. The
    arguments of :func:`closed_loop` are owned by its caller for the whole call,
    so inside it they may be borrowed. Never return a borrowed array or keep it.
    """

    def codegen(context, builder, signature, args):
        src = context.make_array(arr)(context, builder, value=args[0])
        dst = context.make_array(arr)(context, builder)
        context.populate_array(dst, data=src.data, shape=src.shape, strides=src.strides,
                               itemsize=src.itemsize, meminfo=None)  # fmt: skip
        return dst._getvalue()

    return arr(arr), codegen


CRASH_NONE, CRASH_NONFINITE, CRASH_BOUNDS, CRASH_SPEED, CRASH_TILT = range(5)
#: ``status[2]`` of a :data:`CRASH_NONFINITE`: what became non-finite
NONFINITE_STATE, NONFINITE_OUTPUT, NONFINITE_ESTIMATE = 0.0, 1.0, 2.0
G_ENABLED, G_SPEED, G_TILT, G_BOUND = range(4)
#: aux columns: omega_ref (3), f_total, tau (3)
N_AUX = 7
#: the loop's slots after the controller's memory: the attitude reference (roll, pitch, yaw) [rad]
M_ATT_REF = kc.N_MEM
N_LOOP_MEM = kc.N_MEM + 3


@njit(**INLINE)
def measure(x, state, meas):
    """Ideal measurements ``[p, p_dot, psi, psi_dot, omega]`` from the internal state."""
    state_from_internal(x, state)
    for j in range(12):
        meas[j] = state[j]
    for j in range(3):
        meas[12 + j] = x[10 + j]


@njit(**JIT)
def ground_contact(x, ground, status, t):
    """Apply the ground plane after a step; returns False on a crash (written to ``status``)."""
    for j in range(N_X):
        if not math.isfinite(x[j]):
            status[0], status[1], status[2] = CRASH_NONFINITE, t, 0.0
            return False
    bound = ground[G_BOUND]
    for j in range(3):
        if abs(x[j]) > bound:
            status[0], status[1], status[2] = CRASH_BOUNDS, t, x[j]
            return False
    if ground[G_ENABLED] == 0.0 or x[2] >= 0.0:
        return True
    qx, qy = x[7], x[8]
    tilt = math.acos(min(1.0, max(-1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))
    if -x[5] > ground[G_SPEED]:
        status[0], status[1], status[2] = CRASH_SPEED, t, -x[5]
        return False
    if tilt > ground[G_TILT]:
        status[0], status[1], status[2] = CRASH_TILT, t, tilt
        return False
    _, _, yaw = quaternion_to_euler(x[6], x[7], x[8], x[9])
    x[2] = 0.0
    for j in (3, 4, 5, 10, 11, 12):
        x[j] = 0.0
    x[6] = math.cos(0.5 * yaw)
    x[7] = 0.0
    x[8] = 0.0
    x[9] = math.sin(0.5 * yaw)
    return True


@njit(**INLINE)
def attitude_reference(meas, ref, cs, pid, mem, int_x, int_y, att):
    """The roll and pitch the position loop asks the attitude loop for, and the yaw reference.

    Called right after :func:`.control.outer_update` with the x and y position
    integrators it started from (``int_x``, ``int_y``): PID's tilt reference is
    a local of that update (eq. 4.12, small angles: ``pitch_ref = atan(a_x / g)``,
    ``roll_ref = atan(-a_y / g)``), rebuilt here with its operations in its order
    (``u = kp e + I + D`` of :func:`.control.pid_channel` with the derivative
    state it stored), so the value is the one the attitude loop chased.
    LQR has no attitude reference (its outer loop commands body rates):
    roll and pitch are NaN. In the full-wrench mode (:data:`.control.MODE_WRENCH`) roll and
    pitch are the attitude it holds, PID or LQR. ``att`` (3,) gets ``[roll, pitch, yaw]`` [rad].
    """
    att[2] = ref[3]
    if cs[kc.C_MODE] == kc.MODE_WRENCH:  # the attitude it holds, whatever the position loop does
        att[0] = mem[kc.M_HOLD]
        att[1] = mem[kc.M_HOLD + 1]
        return
    if cs[kc.C_TYPE] != kc.TYPE_PID:
        att[0] = math.nan
        att[1] = math.nan
        return
    g = cs[kc.C_G]
    max_tilt = cs[kc.C_MAX_TILT]
    a_tilt = g * math.tan(max_tilt)
    yaw = meas[8]
    cy, sy = math.cos(yaw), math.sin(yaw)
    ex, ey = ref[0] - meas[0], ref[1] - meas[1]
    ebx = cy * ex + sy * ey
    eby = -sy * ex + cy * ey
    ax = kc.clamp(pid[kc.P_X, kc.K_P] * ebx + int_x + mem[kc.M_DER + kc.P_X], -a_tilt, a_tilt)
    ay = kc.clamp(pid[kc.P_Y, kc.K_P] * eby + int_y + mem[kc.M_DER + kc.P_Y], -a_tilt, a_tilt)
    att[1] = kc.clamp(math.atan(ax / g), -max_tilt, max_tilt)
    att[0] = kc.clamp(math.atan(-ay / g), -max_tilt, max_tilt)


@njit(**INLINE)
def _outputs_finite(mem, cmd):
    """The controller's held outputs ``omega_ref``, ``f_total``, ``tau`` and the commands are finite.

    One test of their sum (a NaN or an infinity makes it non-finite; finite values this
    loop produces are far from overflowing a sum), cheaper than one per value."""
    total = 0.0
    for a in range(N_AUX):
        total += mem[kc.M_OMEGA_REF + a]
    for i in range(cmd.shape[0]):
        total += cmd[i]
    return math.isfinite(total)


@njit(**INLINE)
def _meas_finite(meas):
    total = 0.0
    for j in range(kc.N_MEAS):
        total += meas[j]
    return math.isfinite(total)


@njit(**INLINE)
def _keep_attitude_reference(mem, att, hold):
    if hold:
        for j in range(3):
            mem[M_ATT_REF + j] = att[j]


@njit(**JIT)
def closed_loop(
    x, motor, cmd, mem, emem, k0, n_steps, dt,
    body, J, J_inv, rotors,
    cs, pid, lqr, Jc, alloc, n_inner, n_outer, h_inner, h_outer,
    ref_signals, ref_waypoints, ground, est,
    record_every, rec_t, rec_state, rec_ref, rec_cmd, rec_thrust, rec_aux, rec_est, rec_rates, rec_att, status,
):  # fmt: skip
    """Advance the closed loop ``n_steps`` steps from global step ``k0``.

    ``x`` (13,), ``motor`` (N,), ``cmd`` (N,), ``mem`` (N_LOOP_MEM,: the controller's
    memory and the attitude reference, see the module notes) and the estimators'
    memory ``emem`` (N_EMEM,) are updated in place. The controllers read the ideal
    :func:`measure` while ``est[E_ON] == 0``, else the sensors and estimators of
    :func:`.estimation.estimate`. A row is recorded at every step ``k`` with
    ``k % record_every == 0`` (after the controller's update, before the plant step)
    and after a crash with a finite state; ``rec_est`` gets the estimated 12-state
    (the true one when ideal), ``rec_rates`` the true body rates ``omega`` [rad/s],
    ``rec_att`` the attitude reference of :func:`attitude_reference`. Returns the
    number of rows written; ``status`` (3,) gets ``[crash code, time, value]`` (code
    0: none; for :data:`CRASH_NONFINITE` the value says what, ``NONFINITE_*``, and
    the time is that of the first non-finite number).
    """
    x, motor, cmd, mem, emem = _borrow(x), _borrow(motor), _borrow(cmd), _borrow(mem), _borrow(emem)
    body, J, J_inv, rotors = _borrow(body), _borrow(J), _borrow(J_inv), _borrow(rotors)
    cs, pid, lqr, Jc, alloc = _borrow(cs), _borrow(pid), _borrow(lqr), _borrow(Jc), _borrow(alloc)
    ref_signals, ref_waypoints, ground, est = (
        _borrow(ref_signals),
        _borrow(ref_waypoints),
        _borrow(ground),
        _borrow(est),
    )
    rec_t, rec_state, rec_ref, rec_est = _borrow(rec_t), _borrow(rec_state), _borrow(rec_ref), _borrow(rec_est)
    rec_cmd, rec_thrust, rec_aux, status = _borrow(rec_cmd), _borrow(rec_thrust), _borrow(rec_aux), _borrow(status)
    rec_rates, rec_att = _borrow(rec_rates), _borrow(rec_att)
    n = rotors.shape[0]
    work = np.empty((5, N_X))
    target = np.empty(n)
    scratch = np.empty(n)
    state = np.empty(12)
    meas = np.empty(kc.N_MEAS)
    ref = np.empty(4)
    att = np.empty(3)
    hold = mem.shape[0] >= N_LOOP_MEM
    for j in range(3):
        att[j] = mem[M_ATT_REF + j] if hold else math.nan
    rows = 0
    ideal = est[ke.E_ON] == 0.0
    for j in range(n_steps):
        k = k0 + j
        t = k * dt
        if ideal:
            measure(x, state, meas)
        else:
            ke.estimate(k, x, motor, body, rotors, est, emem, state, meas)
            if not _meas_finite(meas):
                status[0], status[1], status[2] = CRASH_NONFINITE, t, NONFINITE_ESTIMATE
                _keep_attitude_reference(mem, att, hold)
                return rows
        reference_at(ref_signals, ref_waypoints, t, ref)
        updated = False
        if k % n_outer == 0:
            int_x, int_y = mem[kc.M_INT + kc.P_X], mem[kc.M_INT + kc.P_Y]
            kc.outer_update(meas, ref, cs, pid, lqr, mem, h_outer)
            attitude_reference(meas, ref, cs, pid, mem, int_x, int_y, att)
            updated = True
        if k % n_inner == 0:
            kc.inner_update(meas, cs, pid, lqr, Jc, mem, h_inner)
            kc.allocate_wrench(mem[kc.M_F_LAT], mem[kc.M_F_LAT + 1], mem[kc.M_F_TOTAL], mem[kc.M_F_WEIGHT],
                               mem[kc.M_F_WEIGHT + 1], mem[kc.M_F_WEIGHT + 2], mem[kc.M_TAU], mem[kc.M_TAU + 1],
                               mem[kc.M_TAU + 2], alloc, scratch, cmd)  # fmt: skip
            updated = True
        if updated and not _outputs_finite(mem, cmd):
            status[0], status[1], status[2] = CRASH_NONFINITE, t, NONFINITE_OUTPUT
            _keep_attitude_reference(mem, att, hold)
            return rows
        if k % record_every == 0 and rows < rec_t.shape[0]:
            _record(rows, t, state, meas, ref, cmd, motor, rotors, mem, x, att,
                    rec_t, rec_state, rec_ref, rec_cmd, rec_thrust, rec_aux, rec_est, rec_rates, rec_att)  # fmt: skip
            rows += 1
        rk4_step(x, motor, cmd, dt, body, J, J_inv, rotors, work, target)
        if not ground_contact(x, ground, status, t + dt):
            if status[0] != CRASH_NONFINITE and rows < rec_t.shape[0]:
                if ideal:
                    measure(x, state, meas)
                else:  # the true state at the crash, the estimate last made
                    state_from_internal(x, state)
                _record(rows, t + dt, state, meas, ref, cmd, motor, rotors, mem, x, att,
                        rec_t, rec_state, rec_ref, rec_cmd, rec_thrust, rec_aux, rec_est, rec_rates, rec_att)  # fmt: skip
                rows += 1
            _keep_attitude_reference(mem, att, hold)
            return rows
    _keep_attitude_reference(mem, att, hold)
    return rows


@njit(**INLINE)
def _record(row, t, state, meas, ref, cmd, motor, rotors, mem, x, att,
            rec_t, rec_state, rec_ref, rec_cmd, rec_thrust, rec_aux, rec_est, rec_rates, rec_att):  # fmt: skip
    rec_t[row] = t
    for j in range(12):  # element loops: slice copies cost views and reference counting per step
        rec_state[row, j] = state[j]
        rec_est[row, j] = meas[j]
    for j in range(4):
        rec_ref[row, j] = ref[j]
    for i in range(rotors.shape[0]):
        rec_cmd[row, i] = cmd[i]
        rec_thrust[row, i] = motor[i] * rotors[i, 5]
    for a in range(N_AUX):
        rec_aux[row, a] = mem[kc.M_OMEGA_REF + a]
    for j in range(3):
        rec_rates[row, j] = x[10 + j]
        rec_att[row, j] = att[j]


@njit(**dict(JIT, parallel=True))
def closed_loop_batch(
    x, motor, cmd, mem, emem, n_steps, dt,
    body, J, J_inv, rotors,
    cs, pid, lqr, Jc, alloc, n_inner, n_outer, h_inner, h_outer,
    ref_signals, ref_waypoints, ground, est,
    record_every, rec_t, rec_state, rec_ref, rec_cmd, rec_thrust, rec_aux, rec_est, rec_rates, rec_att, status, rows,
):  # fmt: skip
    """:func:`closed_loop` over B parameter sets at once (``prange``); every array gains a leading axis B."""
    for b in prange(x.shape[0]):
        rows[b] = closed_loop(
            x[b], motor[b], cmd[b], mem[b], emem[b], 0, n_steps, dt,
            body[b], J[b], J_inv[b], rotors[b],
            cs[b], pid[b], lqr[b], Jc[b], alloc[b], n_inner[b], n_outer[b], h_inner[b], h_outer[b],
            ref_signals[b], ref_waypoints[b], ground[b], est[b],
            record_every, rec_t[b], rec_state[b], rec_ref[b], rec_cmd[b], rec_thrust[b], rec_aux[b], rec_est[b],
            rec_rates[b], rec_att[b], status[b],
        )  # fmt: skip
