"""The closed loop of :mod:`nrotor_core.kernels.closed_loop` in plain NumPy.

A reference for benchmarks: reference generator, cascaded PID or LQR
controller, thrust allocation with priorities, actuators and plant, ground
plane, recording -- the same model and the same arithmetic as the Numba kernel
:func:`nrotor_core.kernels.closed_loop.closed_loop`, written the way a NumPy
user would write it: the three channels of a loop level as one small array,
the rotors of the allocation as one array, the reference precomputed for the
whole chunk, ``math`` for the few true scalars, the plant step of
``benchmarks/numpy_plant.py``. No Numba and no deliberate slow-downs.

:func:`closed_loop` has the kernel's signature and contract (arrays of
:func:`nrotor_core.simulation.setup_loop`; ``x``, ``motor``, ``cmd``, ``mem``
and ``status`` updated in place; returns the number of recorded rows).

Model (identical to the kernel, see :mod:`nrotor_core.kernels.control`):

* timing: outer loop at steps ``k % n_outer == 0``, inner loop and allocation
  at ``k % n_inner == 0`` (global step ``k``), both reading the state at the
  start of the step; outputs held in between;
* PID: ``u = kp e + I + D`` with the derivative on the measurement through a
  first-order filter, integrator advanced after the output, clamped, and
  frozen while the output saturates in the direction of the error; position
  error and velocity rotated into the yaw frame; x through pitch, y through
  roll (``atan(a / g)``), z through the collective, rate loops times the
  controller model's ``J``;
* LQR: ``u = -K [e, v, angle, int]`` per channel, integrals frozen while the
  output saturates further, no rate that tilts past ``max_tilt``;
  ``tau_i = -K_i [omega_i - omega_ref,i, int]``;
* rate loops (both): the torque request about each axis limited to the
  allocation's authority at hover (``cs[C_TAU_LO:]``, ``cs[C_TAU_HI:]``; PID:
  as accelerations over ``J_ii``), the integrator frozen while the unlimited
  request lies beyond it in the direction of the error;
* collective: ``(m g + df) / max(cos roll cos pitch, 0.5)`` within the thrust range;
* allocation: roll/pitch torque first (scaled down by bisection only if no
  collective fits), then the collective nearest to the request that fits,
  then the yaw torque scaled to what still fits; commands are produced
  thrusts over the believed efficiency, 0 for rotors believed failed;
* ground: non-finite state or leaving the box is a crash; below z = 0, too
  fast or too tilted is a crash, otherwise the vehicle rests flat with its yaw.
"""

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy_plant  # the plant step of bench_plant.py, reused as it is

# --- layout of the packed arrays (nrotor_core.kernels.control / closed_loop) --------------------
C_TYPE, C_MASS, C_G, C_MAX_TILT, C_MAX_RATE, C_MAX_YAW_RATE, C_FMIN, C_FMAX = range(8)
C_TAU_LO, C_TAU_HI = 8, 11  # torque authority at hover per axis (3 each)
TYPE_PID = 0
K_P, K_I, K_D, K_FILTER, K_ILIMIT = range(5)
A_DT, A_PX, A_PY, A_PZ, A_LO, A_HI, A_EFF = range(7)
M_INT, M_DER, M_PREV_W, M_OMEGA_REF, M_F_TOTAL, M_TAU = 0, 9, 18, 21, 24, 25
N_AUX = 7
G_ENABLED, G_SPEED, G_TILT, G_BOUND = range(4)
CRASH_NONE, CRASH_NONFINITE, CRASH_BOUNDS, CRASH_SPEED, CRASH_TILT = range(5)
BIG = 1.0e300
# pid rows of the three loop levels, LQR rows and the integrators the LQR outer channels use
POSITION, ATTITUDE, RATE = slice(0, 3), slice(3, 6), slice(6, 9)
LQR_OUTER, LQR_RATE = slice(0, 4), slice(4, 7)
LQR_OUTER_INT = np.array([0, 1, 2, 5])  # x, y, z, yaw


def reference_series(signals, waypoints, t):
    """``[x, y, z, yaw]`` at every time of ``t`` (K,), as (K, 4); same rules as ``reference_at``."""
    out = np.empty((t.size, 4))
    if waypoints.shape[0] > 0 and not math.isnan(waypoints[0, 0]):
        # the last waypoint j >= 1 whose time has come (NaN padding never has), else the first
        reached = waypoints[1:, 0][None, :] <= t[:, None]
        last = waypoints.shape[0] - 1 - np.argmax(reached[:, ::-1], axis=1)
        out[:] = waypoints[np.where(reached.any(axis=1), last, 0), 1:5]
        return out
    edge = 1e-9  # as the kernel: t = k * period counts as period k however the division rounds
    for c, row in enumerate(signals):
        kind, a, b, p = int(row[0]), row[1], row[2], row[3]
        if kind == 0:
            out[:, c] = a
        elif kind == 1:
            out[:, c] = np.where(t < p, a, b)
        elif kind == 2:
            out[:, c] = a + b * np.sin(2.0 * np.pi * t / p)
        elif kind == 3:
            phase = t / p - np.floor(t / p)
            out[:, c] = a + b * (2.0 * phase - 1.0)
        elif kind == 4:  # square: offset, amplitude, period, duty
            cycles = t / p + edge
            out[:, c] = np.where(cycles - np.floor(cycles) < row[4], a + b, a - b)
        else:  # steps: start, hold, n, initial, values
            start, hold, n, initial = a, b, int(p), row[4]
            k = np.floor((t - start) / hold + edge).astype(np.int64) % n
            out[:, c] = np.where(t < start - edge * hold, initial, row[5 + k])
    return out


def wrap_angle(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class NumpyController:
    """Outer loop, inner loop and allocation; ``mem`` has the kernel's layout and is updated in place."""

    def __init__(self, cs, pid, lqr, Jc, alloc):
        self.pid_type = cs[C_TYPE] == TYPE_PID
        self.m, self.g = float(cs[C_MASS]), float(cs[C_G])
        self.max_tilt = float(cs[C_MAX_TILT])
        self.f_min, self.f_max = float(cs[C_FMIN]), float(cs[C_FMAX])
        self.a_lo = self.f_min / self.m - self.g
        self.a_hi = self.f_max / self.m - self.g
        self.a_tilt = self.g * math.tan(self.max_tilt)
        mr, myr = float(cs[C_MAX_RATE]), float(cs[C_MAX_YAW_RATE])
        self.rate_hi = np.array([mr, mr, myr])
        self.pid = np.array(pid, dtype=float)
        self.pos_lo = np.array([-self.a_tilt, -self.a_tilt, self.a_lo])
        self.pos_hi = np.array([self.a_tilt, self.a_tilt, self.a_hi])
        # LQR outer channels x, y, z, yaw: gains on [e, v, angle, int] and output limits
        self.K_outer = np.array(lqr[LQR_OUTER], dtype=float)
        self.K_rate = np.array(lqr[LQR_RATE], dtype=float)
        self.lqr_hi = np.array([mr, mr, self.m * self.a_hi, myr])
        self.lqr_lo = np.array([-mr, -mr, self.m * self.a_lo, -myr])
        self.Jc = np.array(Jc, dtype=float)
        # rate loops: torque authority at hover per axis; PID in its output units (over J_ii)
        self.tau_lo = np.array(cs[C_TAU_LO : C_TAU_LO + 3], dtype=float)
        self.tau_hi = np.array(cs[C_TAU_HI : C_TAU_HI + 3], dtype=float)
        self.acc_lo = self.tau_lo / np.diag(self.Jc)
        self.acc_hi = self.tau_hi / np.diag(self.Jc)
        # allocation: per-rotor columns, the rotors believed healthy, those with a collective share
        alloc = np.asarray(alloc, dtype=float)
        self.healthy = alloc[:, A_EFF] > 0.0
        self.d_T, self.p_x, self.p_y, self.p_z = (alloc[:, c].copy() for c in (A_DT, A_PX, A_PY, A_PZ))
        self.lo, self.hi, self.eff = (alloc[:, c].copy() for c in (A_LO, A_HI, A_EFF))
        self.with_dt = self.healthy & (self.d_T > 1e-12)
        self.without_dt = self.healthy & ~(self.d_T > 1e-12)

    # ------------------------------------------------------------ PID
    def pid_level(self, rows, mem, e, d_meas, h, lo, hi):
        """Three PID channels at once (``rows`` a slice of the gain table); returns the outputs."""
        kp, ki, kd, filt, ilim = self.pid[rows].T
        a = filt / (filt + h)
        d = a * mem[M_DER:][rows] + (1.0 - a) * (-kd * d_meas)
        mem[M_DER:][rows] = d
        integ = mem[M_INT:][rows]
        u_free = kp * e + integ + d
        u = np.clip(u_free, lo, hi)
        frozen = ((u_free > hi) & (e > 0.0)) | ((u_free < lo) & (e < 0.0))
        integ[:] = np.where(frozen, integ, np.clip(integ + ki * e * h, -ilim, ilim))
        return u

    # ------------------------------------------------------------ loops
    def outer_update(self, meas, ref, mem, h):
        """Position and yaw errors -> ``mem[M_F_TOTAL]`` and ``mem[M_OMEGA_REF:+3]``."""
        roll, pitch, yaw = meas[6], meas[7], meas[8]
        cy, sy = math.cos(yaw), math.sin(yaw)
        to_yaw = np.array([[cy, sy], [-sy, cy]])
        e_b = to_yaw @ (ref[0:2] - meas[0:2])
        v_b = to_yaw @ meas[3:5]
        ez = ref[2] - meas[2]
        eyaw = wrap_angle(ref[3] - yaw)
        if self.pid_type:
            acc = self.pid_level(POSITION, mem, np.array([e_b[0], e_b[1], ez]), np.array([v_b[0], v_b[1], meas[5]]),
                                 h, self.pos_lo, self.pos_hi)  # fmt: skip
            # small-angle relations: p_x'' = g pitch, p_y'' = -g roll
            roll_ref, pitch_ref = np.clip(
                np.arctan(np.array([-acc[1], acc[0]]) / self.g), -self.max_tilt, self.max_tilt
            )
            e_att = np.array([roll_ref - roll, pitch_ref - pitch, eyaw])
            w = self.pid_level(ATTITUDE, mem, e_att, meas[9:12], h, -self.rate_hi, self.rate_hi)
            df = self.m * acc[2]
        else:
            integ = mem[LQR_OUTER_INT]
            X = np.array([
                [-e_b[0], v_b[0], pitch, integ[0]],
                [-e_b[1], v_b[1], roll, integ[1]],
                [-ez, meas[5], 0.0, integ[2]],
                [-eyaw, 0.0, 0.0, integ[3]],
            ])  # fmt: skip
            u = -(self.K_outer * X).sum(axis=1)
            out = np.clip(u, self.lqr_lo, self.lqr_hi)
            err = X[:, 0]
            grow = (self.K_outer[:, 3] != 0.0) & ~(
                ((u > self.lqr_hi) & (err < 0.0)) | ((u < self.lqr_lo) & (err > 0.0))
            )
            mem[LQR_OUTER_INT] = np.where(grow, integ + err * h, integ)
            # x -> pitch rate, y -> roll rate; no rate that tilts further once at the limit
            w = out[[1, 0, 3]]
            for i, angle in ((0, roll), (1, pitch)):
                if (angle >= self.max_tilt and w[i] > 0.0) or (angle <= -self.max_tilt and w[i] < 0.0):
                    w[i] = 0.0
            df = out[2]
        tilt_cos = max(math.cos(roll) * math.cos(pitch), 0.5)
        mem[M_F_TOTAL] = min(max((self.m * self.g + df) / tilt_cos, self.f_min), self.f_max)
        mem[M_OMEGA_REF : M_OMEGA_REF + 3] = w

    def inner_update(self, meas, mem, h):
        """Body-rate errors -> body torques ``mem[M_TAU:+3]``."""
        w = meas[12:15]
        e = mem[M_OMEGA_REF : M_OMEGA_REF + 3] - w
        if self.pid_type:
            acc = self.pid_level(RATE, mem, e, (w - mem[M_PREV_W : M_PREV_W + 3]) / h, h, self.acc_lo, self.acc_hi)
            mem[M_TAU : M_TAU + 3] = self.Jc @ acc
        else:
            K = self.K_rate
            integ = mem[M_INT + 6 : M_INT + 9]
            u = -(K[:, 0] * -e + K[:, 1] * integ)
            mem[M_TAU : M_TAU + 3] = np.clip(u, self.tau_lo, self.tau_hi)
            err = -e
            grow = (K[:, 1] != 0.0) & ~(((u > self.tau_hi) & (err < 0.0)) | ((u < self.tau_lo) & (err > 0.0)))
            integ[:] = np.where(grow, integ + err * h, integ)
        mem[M_PREV_W : M_PREV_W + 3] = w

    # ------------------------------------------------------------ allocation
    def collective_range(self, s, d_rp):
        """Total thrusts F for which ``F d_T + s d_rp`` fits the bounds: (ok, F_lo, F_hi)."""
        d = s * d_rp
        lo, hi = self.lo - d, self.hi - d
        m0 = self.without_dt
        if np.any((lo[m0] > 1e-12) | (hi[m0] < -1e-12)):
            return False, 0.0, 0.0
        m = self.with_dt
        f_lo = max(-BIG, np.max(lo[m] / self.d_T[m], initial=-BIG))
        f_hi = min(BIG, np.min(hi[m] / self.d_T[m], initial=BIG))
        return f_lo <= f_hi, f_lo, f_hi

    def shares(self, f_total, tau):
        """``(f, s, s_z, d_rp)``: collective, roll/pitch share, yaw share, roll/pitch thrusts."""
        d_rp = self.p_x * tau[0] + self.p_y * tau[1]
        ok, f_lo, f_hi = self.collective_range(1.0, d_rp)
        s = 1.0
        if not ok:
            lo_s, hi_s = 0.0, 1.0
            for _ in range(40):
                mid = 0.5 * (lo_s + hi_s)
                if self.collective_range(mid, d_rp)[0]:
                    lo_s = mid
                else:
                    hi_s = mid
            s = lo_s
            ok, f_lo, f_hi = self.collective_range(s, d_rp)
        f = min(max(f_total, f_lo), f_hi) if ok else f_total
        # largest yaw share in [0, 1] that keeps every healthy rotor within its bounds
        base = f * self.d_T + s * d_rp
        dz = self.p_z * tau[2]
        up = self.healthy & (dz > 0.0) & (base + dz > self.hi)
        down = self.healthy & (dz < 0.0) & (base + dz < self.lo)
        limits = np.concatenate(((self.hi[up] - base[up]) / dz[up], (self.lo[down] - base[down]) / dz[down]))
        s_z = min(1.0, np.min(np.maximum(0.0, limits), initial=1.0))
        return f, s, s_z, d_rp

    def allocate(self, f_total, tau):
        """Rotor commands (N,) for ``[f_total, tau]`` within the believed thrust bounds, with priorities."""
        f, s, s_z, d_rp = self.shares(f_total, tau)
        produced = f * self.d_T + s * d_rp + s_z * self.p_z * tau[2]
        return np.where(self.healthy, produced / np.where(self.healthy, self.eff, 1.0), 0.0)


def ground_contact(x, ground):
    """The ground plane after a step: ``(crash code, value)``; a resting vehicle is set flat in ``x``."""
    if not np.all(np.isfinite(x)):
        return CRASH_NONFINITE, 0.0
    out = np.abs(x[0:3]) > ground[G_BOUND]
    if out.any():
        return CRASH_BOUNDS, float(x[np.argmax(out)])
    if ground[G_ENABLED] == 0.0 or x[2] >= 0.0:
        return CRASH_NONE, 0.0
    qw, qx, qy, qz = x[6:10]
    tilt = math.acos(min(1.0, max(-1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))
    if -x[5] > ground[G_SPEED]:
        return CRASH_SPEED, float(-x[5])
    if tilt > ground[G_TILT]:
        return CRASH_TILT, tilt
    yaw = math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))
    x[2] = 0.0
    x[3:6] = 0.0
    x[10:13] = 0.0
    x[6:10] = [math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)]
    return CRASH_NONE, 0.0


def closed_loop(
    x, motor, cmd, mem, k0, n_steps, dt,
    body, J, J_inv, rotors,
    cs, pid, lqr, Jc, alloc, n_inner, n_outer, h_inner, h_outer,
    ref_signals, ref_waypoints, ground,
    record_every, rec_t, rec_state, rec_ref, rec_cmd, rec_thrust, rec_aux, status,
):  # fmt: skip
    """Same contract as :func:`nrotor_core.kernels.closed_loop.closed_loop`."""
    plant = numpy_plant.NumpyPlant(body, J, J_inv, rotors)
    ctrl = NumpyController(cs, pid, lqr, Jc, alloc)
    eff = rotors[:, 5]
    refs = reference_series(ref_signals, ref_waypoints, np.arange(k0, k0 + n_steps) * dt)
    xk, mk, ck = np.array(x, dtype=float), np.array(motor, dtype=float), np.array(cmd, dtype=float)
    n_rec = rec_t.shape[0]
    rows = 0

    def record(t, state, ref):
        nonlocal rows
        rec_t[rows] = t
        rec_state[rows] = state
        rec_ref[rows] = ref
        rec_cmd[rows] = ck
        rec_thrust[rows] = mk * eff
        rec_aux[rows] = mem[M_OMEGA_REF : M_OMEGA_REF + N_AUX]
        rows += 1

    for j in range(n_steps):
        k = k0 + j
        t = k * dt
        state = numpy_plant.state_from_internal(xk)
        meas = np.concatenate((state, xk[10:13]))
        ref = refs[j]
        if k % n_outer == 0:
            ctrl.outer_update(meas, ref, mem, h_outer)
        if k % n_inner == 0:
            ctrl.inner_update(meas, mem, h_inner)
            ck = ctrl.allocate(mem[M_F_TOTAL], mem[M_TAU : M_TAU + 3])
        if k % record_every == 0 and rows < n_rec:
            record(t, state, ref)
        xk, mk = plant.step(xk, mk, ck, dt)
        code, value = ground_contact(xk, ground)
        if code != CRASH_NONE:
            status[:] = (code, t + dt, value)
            if rows < n_rec:
                record(t + dt, numpy_plant.state_from_internal(xk), ref)
            break
    x[:] = xk
    motor[:] = mk
    cmd[:] = ck
    return rows
