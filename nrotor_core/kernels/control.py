"""Controller kernels: PID channel, outer and inner loop updates, thrust allocation.

Array conventions (built by :func:`nrotor_core.control.pack.controller_arrays`):

``cs`` (N_CS,)
    Scalars, indices ``C_*``: type (0 PID, 1 LQR), the controller model's mass
    and g, output limits, total-thrust range, and the torque authority of the
    allocation at hover per body axis, ``cs[C_TAU_LO + i] < 0 < cs[C_TAU_HI + i]``
    (:func:`nrotor_core.control.allocation.torque_authority`; ``-+BIG`` on a
    side without authority). The rate loops clamp their torque request to it.
    ``cs[C_MODE]`` chooses how the outer loop makes a force (see "Modes" below);
    ``cs[C_HOLD_ROLL]``, ``cs[C_HOLD_PITCH]`` the attitude the full-wrench mode holds
    (NaN: the attitude measured at its first outer update); ``cs[C_F_LAT]`` the sideways
    force the allocation delivers at hover along body x or y [N] (full-wrench mode's limit).
``pid`` (9, 5)
    Rows ``P_X, P_Y, P_Z`` (position, output m/s^2), ``A_ROLL, A_PITCH, A_YAW``
    (attitude, output rad/s), ``R_ROLL, R_PITCH, R_YAW`` (body rates, output
    rad/s^2); columns ``kp, ki, kd, filter, integral_limit``.
``lqr`` (7, 4)
    Rows ``L_X, L_Y`` (gains on ``[p - r, v, angle, int(p - r)]``), ``L_Z``
    (``[p - r, v, -, int]``), ``L_YAW`` (``[yaw - r, -, -, int]``),
    ``L_RROLL, L_RPITCH, L_RYAW`` (``[omega - omega_ref, int, -, -]``):
    ``u = -K x``; a zero integral gain means no integral action.
``Jc`` (3, 3)
    The controller model's inertia.
``alloc`` (N, 9)
    Per rotor: collective direction ``d_T`` (trim thrust / m g), the three
    torque columns of a right inverse of the healthy layout, the produced
    thrust bounds ``lo, hi`` the controller believes in, the two columns that
    give a body-frame sideways force ``f_x``, ``f_y`` (zero unless rotors tilt),
    its efficiency.
``mem`` (N_MEM,)
    The controller's memory: integrators, derivative filters, the previous
    gyro reading and the held outputs ``omega_ref``, ``f_total``, ``tau``, the
    sideways force request ``f_x, f_y`` (body frame) and the attitude held in
    full-wrench mode.

Measurements ``meas`` (15,): ``[p, p_dot, psi, psi_dot, omega]``.

Modes (``cs[C_MODE]``):

* :data:`MODE_CASCADE` (every vehicle whose rotors cannot set all six of force and
  torque, i.e. every untilted one): sec. 4.3's cascade. The only force is ``f_total``
  along ``z^(B)``; x and y are flown by tilting (eq. 4.12: pitch for x, roll for y).
  The sideways request stays 0: the allocation asks tilted rotors for none.
* :data:`MODE_WRENCH` (a controller model whose ``M_wrench`` has rank 6, tilted rotors
  only): the outer loop asks for the force itself. The position loops give a desired
  acceleration in the yaw frame ``a`` (PID: the same gains, m/s^2 per m; LQR: x and y
  designed like z, the double integrator ``m p'' = F``), the force is ``F = m (a + g
  e_z)`` turned into the body frame by the measured roll and pitch (``(B)R(A1)`` of eq.
  2.2: ``f_x, f_y, f_z``), and the attitude loop holds a roll and pitch of its own
  (``cs[C_HOLD_*]``, by default the attitude the vehicle starts in) with the yaw
  reference: attitude and position are independent, so the vehicle can hover in place
  tilted. The allocation produces the six-dimensional wrench.
"""

import math

from numba import njit

from .plant import INLINE, JIT

# cs indices
C_TYPE, C_MASS, C_G, C_MAX_TILT, C_MAX_RATE, C_MAX_YAW_RATE, C_FMIN, C_FMAX = range(8)
C_TAU_LO = 8  # torque authority at hover, lower ends (roll, pitch, yaw) [N m]
C_TAU_HI = 11  # upper ends (roll, pitch, yaw) [N m]
C_MODE = 14  # MODE_CASCADE or MODE_WRENCH
C_HOLD_ROLL, C_HOLD_PITCH = 15, 16  # attitude held in MODE_WRENCH [rad]; NaN: the first one measured
C_F_LAT = 17  # sideways force the allocation delivers at hover along body x or y [N] (MODE_WRENCH's limit)
N_CS = 18
TYPE_PID, TYPE_LQR = 0, 1
MODE_CASCADE, MODE_WRENCH = 0, 1
# pid rows and columns
P_X, P_Y, P_Z, A_ROLL, A_PITCH, A_YAW, R_ROLL, R_PITCH, R_YAW = range(9)
K_P, K_I, K_D, K_FILTER, K_ILIMIT = range(5)
# lqr rows
L_X, L_Y, L_Z, L_YAW, L_RROLL, L_RPITCH, L_RYAW = range(7)
# alloc columns (efficiency last)
A_DT, A_PX, A_PY, A_PZ, A_LO, A_HI, A_FX, A_FY, A_EFF = range(9)
N_ALLOC = 9
# mem layout: integrators, derivative filter states (same channel order as pid rows), ...
M_INT = 0  # 9 integrators, indexed by pid row (LQR uses the rows of its channels)
M_DER = 9  # 9 derivative filter states
M_PREV_W = 18  # previous gyro reading (3)
M_OMEGA_REF = 21  # held outer outputs: omega_ref (3), f_total
M_F_TOTAL = 24
M_TAU = 25  # held inner output (3)
M_F_LAT = 28  # held outer output: body-frame sideways force f_x, f_y (MODE_WRENCH; else 0)
M_HOLD = 30  # attitude held in MODE_WRENCH: roll, pitch [rad]
M_HOLD_SET = 32  # 1 once M_HOLD is set (at the first outer update in MODE_WRENCH)
M_F_WEIGHT = 33  # MODE_WRENCH: the weight's share of the force request, m g along z^(I) in body axes (3)
N_MEM = 36
N_MEAS = 15

BIG = 1.0e300


@njit(**INLINE)
def clamp(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


@njit(**INLINE)
def wrap_angle(a):
    """``a`` wrapped into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(**INLINE)
def pid_channel(pid, row, mem, e, d_meas, h, lo, hi):
    """One PID update; returns the output, saturated to ``[lo, hi]``.

    ``u = kp e + I + D``, with ``D`` the derivative of the measurement
    (``d_meas``) times ``-kd`` through a first-order filter of time constant
    ``filter`` (backward Euler: ``D <- a D + (1 - a)(-kd d_meas)``,
    ``a = filter / (filter + h)``). The integrator is advanced after the
    output (``I <- I + ki e h``, forward Euler), clamped to
    ``+-integral_limit``, and frozen while the output saturates in the
    direction the error pushes (conditional-integration anti-windup).
    """
    kp = pid[row, K_P]
    a = pid[row, K_FILTER] / (pid[row, K_FILTER] + h)
    d = a * mem[M_DER + row] + (1.0 - a) * (-pid[row, K_D] * d_meas)
    mem[M_DER + row] = d
    u_free = kp * e + mem[M_INT + row] + d
    u = clamp(u_free, lo, hi)
    if not ((u_free > hi and e > 0.0) or (u_free < lo and e < 0.0)):
        lim = pid[row, K_ILIMIT]
        mem[M_INT + row] = clamp(mem[M_INT + row] + pid[row, K_I] * e * h, -lim, lim)
    return u


@njit(**INLINE)
def _integrate_error(mem, row, err, h, u_free, lo, hi):
    """LQR integral state ``int(err)``, frozen while ``u = -K x`` saturates further.

    ``err`` is the channel's first state's error (``p - r``, ``yaw - r``,
    ``omega - omega_ref``); with a positive integral gain, integrating a
    positive ``err`` lowers ``u``, so it is frozen while ``u_free < lo`` (and a
    negative one while ``u_free > hi``).
    """
    if not ((u_free > hi and err < 0.0) or (u_free < lo and err > 0.0)):
        mem[M_INT + row] += err * h


@njit(**JIT)
def outer_update(meas, ref, cs, pid, lqr, mem, h):
    """Outer loop (Figure 4.3): position and yaw errors -> ``f_total`` and ``omega_ref``.

    The inertial x-y error and velocity are rotated into the yaw frame by the
    measured yaw. Results are stored in ``mem[M_OMEGA_REF:M_OMEGA_REF+3]`` and
    ``mem[M_F_TOTAL]``.
    """
    g = cs[C_G]
    m = cs[C_MASS]
    roll, pitch, yaw = meas[6], meas[7], meas[8]
    cy, sy = math.cos(yaw), math.sin(yaw)
    ex, ey, ez = ref[0] - meas[0], ref[1] - meas[1], ref[2] - meas[2]
    ebx = cy * ex + sy * ey
    eby = -sy * ex + cy * ey
    vbx = cy * meas[3] + sy * meas[4]
    vby = -sy * meas[3] + cy * meas[4]
    vz = meas[5]
    eyaw = wrap_angle(ref[3] - yaw)
    max_tilt = cs[C_MAX_TILT]
    max_rate = cs[C_MAX_RATE]
    max_yaw_rate = cs[C_MAX_YAW_RATE]
    a_lo = cs[C_FMIN] / m - g
    a_hi = cs[C_FMAX] / m - g
    if cs[C_MODE] == MODE_WRENCH:
        _outer_wrench(meas, cs, pid, lqr, mem, h, ebx, eby, ez, vbx, vby, vz, eyaw, a_lo, a_hi)
        return
    if cs[C_TYPE] == TYPE_PID:
        a_tilt = g * math.tan(max_tilt)
        ax = pid_channel(pid, P_X, mem, ebx, vbx, h, -a_tilt, a_tilt)
        ay = pid_channel(pid, P_Y, mem, eby, vby, h, -a_tilt, a_tilt)
        az = pid_channel(pid, P_Z, mem, ez, vz, h, a_lo, a_hi)
        # small-angle relations of eq. 4.12: p_x'' = g pitch, p_y'' = -g roll
        pitch_ref = clamp(math.atan(ax / g), -max_tilt, max_tilt)
        roll_ref = clamp(math.atan(-ay / g), -max_tilt, max_tilt)
        wx = pid_channel(pid, A_ROLL, mem, roll_ref - roll, meas[9], h, -max_rate, max_rate)
        wy = pid_channel(pid, A_PITCH, mem, pitch_ref - pitch, meas[10], h, -max_rate, max_rate)
        wz = pid_channel(pid, A_YAW, mem, eyaw, meas[11], h, -max_yaw_rate, max_yaw_rate)
        df = m * az
    else:
        k = lqr[L_X]
        u = -(k[0] * -ebx + k[1] * vbx + k[2] * pitch + k[3] * mem[M_INT + P_X])
        wy = clamp(u, -max_rate, max_rate)
        if k[3] != 0.0:
            _integrate_error(mem, P_X, -ebx, h, u, -max_rate, max_rate)
        k = lqr[L_Y]
        u = -(k[0] * -eby + k[1] * vby + k[2] * roll + k[3] * mem[M_INT + P_Y])
        wx = clamp(u, -max_rate, max_rate)
        if k[3] != 0.0:
            _integrate_error(mem, P_Y, -eby, h, u, -max_rate, max_rate)
        k = lqr[L_Z]
        u = -(k[0] * -ez + k[1] * vz + k[3] * mem[M_INT + P_Z])
        df = clamp(u, m * a_lo, m * a_hi)
        if k[3] != 0.0:
            _integrate_error(mem, P_Z, -ez, h, u, m * a_lo, m * a_hi)
        k = lqr[L_YAW]
        u = -(k[0] * -eyaw + k[3] * mem[M_INT + A_YAW])
        wz = clamp(u, -max_yaw_rate, max_yaw_rate)
        if k[3] != 0.0:
            _integrate_error(mem, A_YAW, -eyaw, h, u, -max_yaw_rate, max_yaw_rate)
        # tilt limit: no rate that tilts further once at the limit
        if (pitch >= max_tilt and wy > 0.0) or (pitch <= -max_tilt and wy < 0.0):
            wy = 0.0
        if (roll >= max_tilt and wx > 0.0) or (roll <= -max_tilt and wx < 0.0):
            wx = 0.0
    # collective: trim thrust m g plus the adjustment, compensated for tilt
    tilt_cos = max(math.cos(roll) * math.cos(pitch), 0.5)
    mem[M_F_TOTAL] = clamp((m * g + df) / tilt_cos, cs[C_FMIN], cs[C_FMAX])
    mem[M_OMEGA_REF + 0] = wx
    mem[M_OMEGA_REF + 1] = wy
    mem[M_OMEGA_REF + 2] = wz


@njit(**INLINE)
def _outer_wrench(meas, cs, pid, lqr, mem, h, ebx, eby, ez, vbx, vby, vz, eyaw, a_lo, a_hi):
    """Outer loop of :data:`MODE_WRENCH` (module notes): force from position, attitude held.

    The position channels give the force in the yaw frame ``(F_x, F_y, F_z)``; it is
    turned into the body frame by ``(B)R(A1) = (B)R(A2) (A2)R(A1)`` (Figure 2.6: pitch, then
    roll) of the measured angles and stored as ``f_total`` (``z^(B)``) and the sideways
    request ``mem[M_F_LAT:M_F_LAT+2]``; the weight ``m g`` turned the same way goes to
    ``mem[M_F_WEIGHT:M_F_WEIGHT+3]`` (the allocation's anchor, :func:`allocate_wrench`). Roll and pitch follow the held attitude
    ``mem[M_HOLD:M_HOLD+2]`` (set at the first update: ``cs[C_HOLD_*]``, or the attitude
    measured then where those are NaN), yaw its reference. Sideways accelerations are
    limited to ``min(g tan(max_tilt), cs[C_F_LAT] / m)``.
    """
    g = cs[C_G]
    m = cs[C_MASS]
    roll, pitch = meas[6], meas[7]
    if mem[M_HOLD_SET] == 0.0:
        hr, hp = cs[C_HOLD_ROLL], cs[C_HOLD_PITCH]
        mem[M_HOLD] = roll if math.isnan(hr) else hr
        mem[M_HOLD + 1] = pitch if math.isnan(hp) else hp
        mem[M_HOLD_SET] = 1.0
    roll_ref = mem[M_HOLD]
    pitch_ref = mem[M_HOLD + 1]
    max_rate = cs[C_MAX_RATE]
    max_yaw_rate = cs[C_MAX_YAW_RATE]
    a_side = min(g * math.tan(cs[C_MAX_TILT]), cs[C_F_LAT] / m)
    if cs[C_TYPE] == TYPE_PID:
        fx = m * pid_channel(pid, P_X, mem, ebx, vbx, h, -a_side, a_side)
        fy = m * pid_channel(pid, P_Y, mem, eby, vby, h, -a_side, a_side)
        fz = m * (g + pid_channel(pid, P_Z, mem, ez, vz, h, a_lo, a_hi))
        wx = pid_channel(pid, A_ROLL, mem, roll_ref - roll, meas[9], h, -max_rate, max_rate)
        wy = pid_channel(pid, A_PITCH, mem, pitch_ref - pitch, meas[10], h, -max_rate, max_rate)
        wz = pid_channel(pid, A_YAW, mem, eyaw, meas[11], h, -max_yaw_rate, max_yaw_rate)
    else:
        f_side = m * a_side
        k = lqr[L_X]
        u = -(k[0] * -ebx + k[1] * vbx + k[3] * mem[M_INT + P_X])
        fx = clamp(u, -f_side, f_side)
        if k[3] != 0.0:
            _integrate_error(mem, P_X, -ebx, h, u, -f_side, f_side)
        wy = clamp(-k[2] * (pitch - pitch_ref), -max_rate, max_rate)
        k = lqr[L_Y]
        u = -(k[0] * -eby + k[1] * vby + k[3] * mem[M_INT + P_Y])
        fy = clamp(u, -f_side, f_side)
        if k[3] != 0.0:
            _integrate_error(mem, P_Y, -eby, h, u, -f_side, f_side)
        wx = clamp(-k[2] * (roll - roll_ref), -max_rate, max_rate)
        k = lqr[L_Z]
        u = -(k[0] * -ez + k[1] * vz + k[3] * mem[M_INT + P_Z])
        fz = m * g + clamp(u, m * a_lo, m * a_hi)
        if k[3] != 0.0:
            _integrate_error(mem, P_Z, -ez, h, u, m * a_lo, m * a_hi)
        k = lqr[L_YAW]
        u = -(k[0] * -eyaw + k[3] * mem[M_INT + A_YAW])
        wz = clamp(u, -max_yaw_rate, max_yaw_rate)
        if k[3] != 0.0:
            _integrate_error(mem, A_YAW, -eyaw, h, u, -max_yaw_rate, max_yaw_rate)
    # (B)R(A1): the yaw-frame force in body axes, pitch (A2)R(A1) first, then roll (B)R(A2)
    cb, sb = math.cos(pitch), math.sin(pitch)
    cg, sg = math.cos(roll), math.sin(roll)
    f2x = cb * fx - sb * fz
    f2z = sb * fx + cb * fz
    mem[M_F_LAT] = f2x
    mem[M_F_LAT + 1] = cg * fy + sg * f2z
    mem[M_F_TOTAL] = clamp(-sg * fy + cg * f2z, cs[C_FMIN], cs[C_FMAX])
    w = m * g  # the weight, m g along z^(I), in body axes: what the allocation keeps first
    mem[M_F_WEIGHT] = -sb * w
    mem[M_F_WEIGHT + 1] = sg * cb * w
    mem[M_F_WEIGHT + 2] = cg * cb * w
    mem[M_OMEGA_REF + 0] = wx
    mem[M_OMEGA_REF + 1] = wy
    mem[M_OMEGA_REF + 2] = wz


@njit(**JIT)
def inner_update(meas, cs, pid, lqr, Jc, mem, h):
    """Inner loop (Figure 4.4): body-rate errors -> body torques ``mem[M_TAU:M_TAU+3]``.

    PID: angular acceleration per axis, times the controller model's ``J``.
    LQR: ``tau_i = -K_i [omega_i - omega_ref,i, int(omega_i - omega_ref,i)]`` on eq. 4.11.

    Anti-windup: the request about axis ``i`` is limited to the allocation's
    torque authority at hover, ``[cs[C_TAU_LO + i], cs[C_TAU_HI + i]]`` (a
    torque beyond it is not produced), and the axis's integrator is frozen
    while the unlimited request lies beyond it in the direction the error
    pushes (conditional integration, as in :func:`pid_channel` and the outer
    LQR channels). PID: the limits are those torques over ``J_ii`` (angular
    accelerations, the channel's output units), applied by :func:`pid_channel`
    (exact for a diagonal ``J``; products of inertia add ``J_ij acc_j``).
    LQR: the clamp is on ``tau_i`` itself. The authority is taken per axis
    alone at ``f_total = m g``; in a combined or climbing manoeuvre the
    allocation may deliver less, and the integrator then winds only until the
    request reaches the authority. It lies strictly around 0 (a side without
    authority has no limit), so the limit is never active at hover.
    """
    ax = 0.0
    ay = 0.0
    az = 0.0
    for i in range(3):
        w = meas[12 + i]
        e = mem[M_OMEGA_REF + i] - w
        lo = cs[C_TAU_LO + i]
        hi = cs[C_TAU_HI + i]
        if cs[C_TYPE] == TYPE_PID:
            j = Jc[i, i]
            acc = pid_channel(pid, R_ROLL + i, mem, e, (w - mem[M_PREV_W + i]) / h, h, lo / j, hi / j)
            if i == 0:
                ax = acc
            elif i == 1:
                ay = acc
            else:
                az = acc
        else:
            k = lqr[L_RROLL + i]
            u = -(k[0] * -e + k[1] * mem[M_INT + R_ROLL + i])
            mem[M_TAU + i] = clamp(u, lo, hi)
            if k[1] != 0.0:
                _integrate_error(mem, R_ROLL + i, -e, h, u, lo, hi)
        mem[M_PREV_W + i] = w
    if cs[C_TYPE] == TYPE_PID:
        for r in range(3):
            mem[M_TAU + r] = Jc[r, 0] * ax + Jc[r, 1] * ay + Jc[r, 2] * az


@njit(**JIT)
def _collective_range(s, alloc, f_total):
    """Total thrusts F for which ``F d_T + s d_rp`` fits the bounds; (ok, F_lo, F_hi)."""
    lo_f = -BIG
    hi_f = BIG
    for i in range(alloc.shape[0]):
        if alloc[i, A_EFF] <= 0.0:
            continue
        d = s * f_total[i]
        lo = alloc[i, A_LO] - d
        hi = alloc[i, A_HI] - d
        dt = alloc[i, A_DT]
        if dt > 1e-12:
            lo_f = max(lo_f, lo / dt)
            hi_f = min(hi_f, hi / dt)
        elif lo > 1e-12 or hi < -1e-12:
            return False, 0.0, 0.0
    return lo_f <= hi_f, lo_f, hi_f


@njit(**INLINE)
def _force_share(s, d_rp, f, a, alloc):
    """``(ok, k)``: the largest ``k`` in [0, 1] for which the body force ``a + k (f - a)`` (``f`` the
    request ``[f_x, f_y, f_total]``, ``a`` the anchor) and the roll and pitch torque ``s d_rp`` fit
    every healthy rotor's bounds; ``ok`` False where not even the anchor (``k = 0``) fits."""
    k = 1.0
    for i in range(alloc.shape[0]):
        if alloc[i, A_EFF] <= 0.0:
            continue
        base = s * d_rp[i] + a[0] * alloc[i, A_FX] + a[1] * alloc[i, A_FY] + a[2] * alloc[i, A_DT]
        step = (f[0] - a[0]) * alloc[i, A_FX] + (f[1] - a[1]) * alloc[i, A_FY] + (f[2] - a[2]) * alloc[i, A_DT]
        lo = alloc[i, A_LO]
        hi = alloc[i, A_HI]
        tol = 1e-12 * (abs(lo) + abs(hi) + 1.0)
        if base < lo - tol or base > hi + tol:
            return False, 0.0
        if step > 0.0 and base + step > hi:
            k = min(k, max(0.0, (hi - base) / step))
        elif step < 0.0 and base + step < lo:
            k = min(k, max(0.0, (lo - base) / step))
    return True, k


@njit(**JIT)
def allocate(f_total, tau_x, tau_y, tau_z, alloc, d_rp, cmd):
    """Rotor commands for ``[f_total, tau]`` within the thrust bounds, with priorities.

    Roll and pitch torque come first: they are scaled down (together, keeping
    their direction) only if no collective thrust makes them fit. Then the
    collective is the nearest to ``f_total`` that fits, and last the yaw
    torque is scaled down to what still fits. Within limits the produced
    thrusts reproduce the request exactly (``M_layout f = [f_total, tau]``).
    Commands are the produced thrusts divided by the believed efficiency;
    rotors believed failed get 0. ``d_rp`` is (N,) scratch.
    """
    allocate_wrench(0.0, 0.0, f_total, 0.0, 0.0, 0.0, tau_x, tau_y, tau_z, alloc, d_rp, cmd)


@njit(**JIT)
def allocate_wrench(f_x, f_y, f_total, a_x, a_y, a_z, tau_x, tau_y, tau_z, alloc, d_rp, cmd):
    """:func:`allocate` of the six-dimensional wrench ``[f_x, f_y, f_total, tau]`` (body frame).

    With a sideways force, after roll and pitch torque the body force is kept on the line from
    the anchor ``a = [a_x, a_y, a_z]`` (the weight in body axes, :func:`outer_update` in
    :data:`MODE_WRENCH`) to the request, as far along it as every rotor's bounds allow: the
    weight is carried first and what the position loop adds keeps its direction (a vehicle
    holding a tilt does not trade its sideways force for thrust and drift). Where not even
    the anchor fits, the collective comes first (as in :func:`allocate`) and then the largest
    sideways share in [0, 1]. Yaw torque comes last. With ``f_x = f_y = 0`` (every vehicle in
    :data:`MODE_CASCADE`) this is :func:`allocate` operation for operation.
    """
    n = alloc.shape[0]
    for i in range(n):
        d_rp[i] = alloc[i, A_PX] * tau_x + alloc[i, A_PY] * tau_y
    ok, f_lo, f_hi = _collective_range(1.0, alloc, d_rp)
    s = 1.0
    if not ok:
        lo_s, hi_s = 0.0, 1.0
        for _ in range(40):
            mid = 0.5 * (lo_s + hi_s)
            ok_mid, _a, _b = _collective_range(mid, alloc, d_rp)
            if ok_mid:
                lo_s = mid
            else:
                hi_s = mid
        s = lo_s
        ok, f_lo, f_hi = _collective_range(s, alloc, d_rp)
    f = clamp(f_total, f_lo, f_hi) if ok else f_total
    side = f_x != 0.0 or f_y != 0.0
    s_l = 0.0
    kept = False
    lat_x = f_x
    lat_y = f_y
    if side:  # the body force on the line from the anchor to the request, as far as it fits
        req = (f_x, f_y, f_total)
        anchor = (a_x, a_y, a_z)
        kept, k = _force_share(s, d_rp, req, anchor, alloc)
        if kept:
            f = a_z + k * (f_total - a_z)
            lat_x = a_x + k * (f_x - a_x)
            lat_y = a_y + k * (f_y - a_y)
            s_l = 1.0
    if side and not kept:  # else the collective as above and the largest sideways share s_l in [0, 1]
        s_l = 1.0
        for i in range(n):
            if alloc[i, A_EFF] <= 0.0:
                continue
            base = f * alloc[i, A_DT] + s * d_rp[i]
            dl = alloc[i, A_FX] * f_x + alloc[i, A_FY] * f_y
            if dl > 0.0 and base + dl > alloc[i, A_HI]:
                s_l = min(s_l, max(0.0, (alloc[i, A_HI] - base) / dl))
            elif dl < 0.0 and base + dl < alloc[i, A_LO]:
                s_l = min(s_l, max(0.0, (alloc[i, A_LO] - base) / dl))
    # largest yaw share s_z in [0, 1] that keeps every healthy rotor within bounds
    s_z = 1.0
    for i in range(n):
        if alloc[i, A_EFF] <= 0.0:
            continue
        base = f * alloc[i, A_DT] + s * d_rp[i]
        if side:
            base += s_l * (alloc[i, A_FX] * lat_x + alloc[i, A_FY] * lat_y)
        dz = alloc[i, A_PZ] * tau_z
        if dz > 0.0 and base + dz > alloc[i, A_HI]:
            s_z = min(s_z, max(0.0, (alloc[i, A_HI] - base) / dz))
        elif dz < 0.0 and base + dz < alloc[i, A_LO]:
            s_z = min(s_z, max(0.0, (alloc[i, A_LO] - base) / dz))
    for i in range(n):
        eff = alloc[i, A_EFF]
        if eff <= 0.0:
            cmd[i] = 0.0
        elif side:
            lat = s_l * (alloc[i, A_FX] * lat_x + alloc[i, A_FY] * lat_y)
            cmd[i] = (f * alloc[i, A_DT] + s * d_rp[i] + lat + s_z * alloc[i, A_PZ] * tau_z) / eff
        else:
            cmd[i] = (f * alloc[i, A_DT] + s * d_rp[i] + s_z * alloc[i, A_PZ] * tau_z) / eff
