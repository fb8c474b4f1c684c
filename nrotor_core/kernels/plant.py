"""The plant in Numba: actuators, rigid-body equations of motion, RK4.

Array conventions (all float64, built by :func:`nrotor_core.vehicle.plant_arrays`):

``body`` (6,)
    ``[m, g, c_dx, c_dy, c_dz, motor_time_constant]``.
``J``, ``J_inv`` (3, 3)
    Inertia about the CoG in body axes, and its inverse.
``rotors`` (N, 12)
    One row per rotor: ``[x, y, c, thrust_min, thrust_max, efficiency]`` where
    ``(x, y)`` is the rotor's position relative to the **centre of gravity**
    (the body-frame origin of sec. 2.1), so a CoG offset already moved every
    lever arm; then its wrench per newton of thrust, ``[d_x, d_y, d_z, k_x, k_y,
    k_z]``: the unit thrust direction ``d`` in the body frame and the torque
    ``k = r x d + c d`` about the CoG (:func:`nrotor_core.config.vehicle.unit_wrenches`;
    ``[0, 0, 1, y, -x, c]`` for a rotor along +z, as in the script).

The internal state (13,) is singularity-free: ``[p (3, inertial), pdot (3,
inertial), q (4, unit quaternion w, x, y, z, body to inertial), omega (3, body
rates)]``. The script's 12-state ``[p, pdot, psi, psidot]`` with
``psi = (roll gamma, pitch beta, yaw alpha)`` (intrinsic z-y'-x'', sec. 2.3.1)
is produced from it for output.

Actuator model, per rotor: the command is saturated to ``[thrust_min,
thrust_max]`` and held for the step (zero-order hold); the motor follows it
with a first-order lag of time constant ``tau`` (solved exactly, so RK4 sees the
true thrust at each stage time; ``tau = 0`` means at once); the produced thrust
and drag torque are ``efficiency`` times the motor's thrust (a damaged
propeller). Drag torque is ``tau_i = c_i f_i`` (sec. 2.2), about the rotor's axis.

Tilted rotors (discussion 2.6.4 d): the thrust force is ``sum f_i d_i`` in the body frame
(eq. 2.4 generalised) and the torque ``sum f_i (r_i x d_i + c_i d_i)`` (eq. 2.8
generalised). The sideways force ``(f_x, f_y)`` is added to the body force only when it is
not zero, so a vehicle whose rotors all point along +z steps through exactly the
operations it did before rotors could tilt (bit for bit the same trajectory).
"""

import math

import numpy as np
from numba import njit

#: every kernel: njit is nopython mode; nogil lets the UI thread run meanwhile; cached on disk.
#: error_model="numpy" drops the ZeroDivisionError branches (every divisor here is validated or
#: floored), which lets Numba remove reference counting in the fused step loop.
JIT = {"nogil": True, "cache": True, "error_model": "numpy"}
#: small helpers of the step loop, inlined into it (about 2x faster, bit-identical results)
INLINE = dict(JIT, inline="always")

# body vector
B_MASS, B_GRAVITY, B_DRAG_X, B_DRAG_Y, B_DRAG_Z, B_MOTOR_TAU = range(6)
N_BODY = 6
# rotor table columns: position about the CoG, limits, efficiency; then the unit wrench
R_X, R_Y, R_C, R_FMIN, R_FMAX, R_EFF = range(6)
R_DX, R_DY, R_DZ, R_KX, R_KY, R_KZ = range(6, 12)
N_ROTOR_COLS = 12
# internal state
X_P, X_V, X_Q, X_W = 0, 3, 6, 10
N_X = 13
# smallest |cos(pitch)| used when converting body rates to Euler rates
COS_PITCH_FLOOR = 1e-12


@njit(**INLINE)
def saturate(command, rotors, out):
    """Clip each rotor command to its ``[thrust_min, thrust_max]``."""
    for i in range(rotors.shape[0]):
        c = command[i]
        if c < rotors[i, R_FMIN]:
            c = rotors[i, R_FMIN]
        elif c > rotors[i, R_FMAX]:
            c = rotors[i, R_FMAX]
        out[i] = c


@njit(**INLINE)
def wrench(motor, decay, target, rotors):
    """Body force and torques (eq. 2.16, generalised to tilted rotors) from the motors' thrusts.

    Each motor's thrust is ``target + (motor - target) * decay`` (the exact
    first-order response after some elapsed time; ``decay = 0`` gives the
    target), times its efficiency: ``f_i``. Returns ``(f_x, f_y, f_z, tau_x, tau_y,
    tau_z) = sum_i f_i [d_i, r_i x d_i + c_i d_i]`` (body frame; ``f_z`` is ``f_total``
    and ``f_x = f_y = 0`` when every rotor points along +z).
    """
    f_x = 0.0
    f_y = 0.0
    f_z = 0.0
    tau_x = 0.0
    tau_y = 0.0
    tau_z = 0.0
    for i in range(rotors.shape[0]):
        f = rotors[i, R_EFF] * (target[i] + (motor[i] - target[i]) * decay)
        f_x += f * rotors[i, R_DX]
        f_y += f * rotors[i, R_DY]
        f_z += f * rotors[i, R_DZ]
        tau_x += f * rotors[i, R_KX]
        tau_y += f * rotors[i, R_KY]
        tau_z += f * rotors[i, R_KZ]
    return f_x, f_y, f_z, tau_x, tau_y, tau_z


@njit(**INLINE)
def rigid_body_derivative(x, f_total, tau_x, tau_y, tau_z, body, J, J_inv, dx):
    """:func:`wrench_derivative` with the thrust along +z of the body frame only (the script's rotors)."""
    wrench_derivative(x, 0.0, 0.0, f_total, tau_x, tau_y, tau_z, body, J, J_inv, dx)


@njit(**INLINE)
def wrench_derivative(x, f_x, f_y, f_total, tau_x, tau_y, tau_z, body, J, J_inv, dx):
    """Time derivative of the internal 13-state, written into ``dx``.

    Translation: eq. 2.5 with the thrust of eq. 2.4 and quadratic body drag
    ``-c_d,j v_j |v_j|`` on the body-frame velocity; the thrust force in the
    body frame is ``(f_x, f_y, f_total)`` (sideways only with tilted rotors).
    Rotation: Euler's equation eq. 2.8, ``J omega_dot = tau - omega x J omega``,
    and the quaternion kinematics ``q_dot = q (x) (0, omega) / 2`` in place of
    eq. 2.14, which is singular at pitch +-90 deg.
    """
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    # rotation body -> inertial, (I)R(B) of eq. 2.3, of the quaternion's direction: at the
    # RK4 stages q is not unit (it is renormalised after the step), and 2 / |q|^2 in place
    # of 2 keeps R a rotation there; for a unit q the factor is exactly 2
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    r00 = 1.0 - s * (qy * qy + qz * qz)
    r01 = s * (qx * qy - qw * qz)
    r02 = s * (qx * qz + qw * qy)
    r10 = s * (qx * qy + qw * qz)
    r11 = 1.0 - s * (qx * qx + qz * qz)
    r12 = s * (qy * qz - qw * qx)
    r20 = s * (qx * qz - qw * qy)
    r21 = s * (qy * qz + qw * qx)
    r22 = 1.0 - s * (qx * qx + qy * qy)
    vx, vy, vz = x[3], x[4], x[5]
    # body-frame velocity (R^T v) and the drag force on it, eq. 2.4
    ub = r00 * vx + r10 * vy + r20 * vz
    vb = r01 * vx + r11 * vy + r21 * vz
    wb = r02 * vx + r12 * vy + r22 * vz
    fbx = -body[B_DRAG_X] * ub * abs(ub)
    fby = -body[B_DRAG_Y] * vb * abs(vb)
    fbz = -body[B_DRAG_Z] * wb * abs(wb) + f_total
    if f_x != 0.0 or f_y != 0.0:  # tilted rotors: added only then, so untilted is bit for bit as before
        fbx += f_x
        fby += f_y
    m = body[B_MASS]
    dx[0] = vx
    dx[1] = vy
    dx[2] = vz
    dx[3] = (r00 * fbx + r01 * fby + r02 * fbz) / m
    dx[4] = (r10 * fbx + r11 * fby + r12 * fbz) / m
    dx[5] = (r20 * fbx + r21 * fby + r22 * fbz) / m - body[B_GRAVITY]
    wx, wy, wz = x[10], x[11], x[12]
    dx[6] = -0.5 * (qx * wx + qy * wy + qz * wz)
    dx[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    dx[8] = 0.5 * (qw * wy + qz * wx - qx * wz)
    dx[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    hx = J[0, 0] * wx + J[0, 1] * wy + J[0, 2] * wz
    hy = J[1, 0] * wx + J[1, 1] * wy + J[1, 2] * wz
    hz = J[2, 0] * wx + J[2, 1] * wy + J[2, 2] * wz
    mx = tau_x - (wy * hz - wz * hy)
    my = tau_y - (wz * hx - wx * hz)
    mz = tau_z - (wx * hy - wy * hx)
    dx[10] = J_inv[0, 0] * mx + J_inv[0, 1] * my + J_inv[0, 2] * mz
    dx[11] = J_inv[1, 0] * mx + J_inv[1, 1] * my + J_inv[1, 2] * mz
    dx[12] = J_inv[2, 0] * mx + J_inv[2, 1] * my + J_inv[2, 2] * mz


@njit(**INLINE)
def rk4_step(x, motor, command, dt, body, J, J_inv, rotors, work, target):
    """Advance the internal state ``x`` and the motors' thrusts by one step.

    Classic fourth-order Runge-Kutta with the command held over the step.
    ``work`` (5, 13) and ``target`` (N,) are scratch arrays, so a step
    allocates nothing; ``motor`` (N,) is updated in place with the motors'
    thrusts at the end of the step. The quaternion is renormalised after the
    step.
    """
    n = rotors.shape[0]
    saturate(command, rotors, target)
    tau = body[B_MOTOR_TAU]
    if tau > 0.0:
        d_half = math.exp(-0.5 * dt / tau)
        d_full = d_half * d_half
    else:
        d_half = 0.0
        d_full = 0.0
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    xs = work[4]
    fx, fy, f, tx, ty, tz = wrench(motor, 1.0 if tau > 0.0 else 0.0, target, rotors)
    wrench_derivative(x, fx, fy, f, tx, ty, tz, body, J, J_inv, k1)
    fx, fy, f, tx, ty, tz = wrench(motor, d_half, target, rotors)
    for j in range(N_X):
        xs[j] = x[j] + 0.5 * dt * k1[j]
    wrench_derivative(xs, fx, fy, f, tx, ty, tz, body, J, J_inv, k2)
    for j in range(N_X):
        xs[j] = x[j] + 0.5 * dt * k2[j]
    wrench_derivative(xs, fx, fy, f, tx, ty, tz, body, J, J_inv, k3)
    fx, fy, f, tx, ty, tz = wrench(motor, d_full, target, rotors)
    for j in range(N_X):
        xs[j] = x[j] + dt * k3[j]
    wrench_derivative(xs, fx, fy, f, tx, ty, tz, body, J, J_inv, k4)
    for j in range(N_X):
        x[j] += dt / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    qn = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    for j in range(6, 10):
        x[j] /= qn
    for i in range(n):
        motor[i] = target[i] + (motor[i] - target[i]) * d_full


@njit(**JIT)
def euler_to_quaternion(roll, pitch, yaw, q):
    """Unit quaternion of the intrinsic z-y'-x'' rotation (yaw, then pitch, then roll), sec. 2.3.1."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    q[0] = cr * cp * cy + sr * sp * sy
    q[1] = sr * cp * cy - cr * sp * sy
    q[2] = cr * sp * cy + sr * cp * sy
    q[3] = cr * cp * sy - sr * sp * cy


@njit(**INLINE)
def quaternion_to_euler(qw, qx, qy, qz):
    """Intrinsic z-y'-x'' angles ``(roll, pitch, yaw)`` read off (I)R(B) of eq. 2.3.

    ``R[2,0] = -sin(pitch)``, ``R[2,1] / R[2,2] = tan(roll)``, ``R[1,0] / R[0,0] =
    tan(yaw)``. At pitch = +-90 deg roll and yaw are not unique (gimbal lock,
    sec. 2.3.2); the values returned there are one valid choice.
    """
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    s = -r20
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    return math.atan2(r21, r22), math.asin(s), math.atan2(r10, r00)


@njit(**JIT)
def internal_from_state(state, x):
    """Internal 13-state from the script's 12-state: ``omega = T(psi) psi_dot`` (eq. 2.10, 2.11)."""
    for j in range(6):
        x[j] = state[j]
    roll, pitch, yaw = state[6], state[7], state[8]
    droll, dpitch, dyaw = state[9], state[10], state[11]
    euler_to_quaternion(roll, pitch, yaw, x[6:10])
    sg, cg = math.sin(roll), math.cos(roll)
    sb, cb = math.sin(pitch), math.cos(pitch)
    x[10] = droll - sb * dyaw
    x[11] = cg * dpitch + sg * cb * dyaw
    x[12] = -sg * dpitch + cg * cb * dyaw


@njit(**INLINE)
def state_from_internal(x, state):
    """The script's 12-state from the internal one: ``psi_dot = T^-1(psi) omega`` (eq. 2.13).

    ``T^-1`` does not exist at pitch = +-90 deg; there ``|cos(pitch)|`` is
    floored at ``COS_PITCH_FLOOR`` so the Euler rates are huge but finite.
    """
    for j in range(6):
        state[j] = x[j]
    roll, pitch, yaw = quaternion_to_euler(x[6], x[7], x[8], x[9])
    state[6] = roll
    state[7] = pitch
    state[8] = yaw
    wx, wy, wz = x[10], x[11], x[12]
    sg, cg = math.sin(roll), math.cos(roll)
    cb = math.cos(pitch)
    if abs(cb) < COS_PITCH_FLOOR:
        cb = COS_PITCH_FLOOR if cb >= 0.0 else -COS_PITCH_FLOOR
    tb = math.sin(pitch) / cb
    state[9] = wx + sg * tb * wy + cg * tb * wz
    state[10] = cg * wy - sg * wz
    state[11] = (sg * wy + cg * wz) / cb


@njit(**JIT)
def integrate_plant(x, motor, commands, dt, body, J, J_inv, rotors, states, internals, motors):
    """Integrate ``K = len(commands)`` RK4 steps from the internal state ``x``.

    ``commands`` (K, N) are held one per step. Fills ``states`` (K+1, 12),
    ``internals`` (K+1, 13) and ``motors`` (K+1, N) with the trajectory,
    row 0 being the initial condition. ``x`` and ``motor`` end at the final
    values.
    """
    work = np.empty((5, N_X))
    target = np.empty(rotors.shape[0])
    internals[0, :] = x
    motors[0, :] = motor
    state_from_internal(x, states[0])
    for k in range(commands.shape[0]):
        rk4_step(x, motor, commands[k], dt, body, J, J_inv, rotors, work, target)
        internals[k + 1, :] = x
        motors[k + 1, :] = motor
        state_from_internal(x, states[k + 1])
