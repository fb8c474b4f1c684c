"""The sampled closed loop at hover, linearised on the kernels the simulation runs.

Two linearisations (central differences of the Numba kernels, see :mod:`nrotor_core.analysis`):
:func:`_full_loop`, the map of one controller hyper-period of the complete sampled system
(plant, actuators, controller memory, estimators); and :func:`_replica`, the same loop as
linear maps on plant, actuators, held commands and controller memory (:class:`_Replica`),
lifted by :func:`_lift` over plant steps onto one channel's coordinates (:data:`OUTER_CHANNELS`,
:data:`INNER_AXES`), open or broken at its loop variable.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from .estimation import initial_estimator_memory, noise_free
from .kernels import closed_loop as kcl
from .kernels import control as kc
from .kernels import estimation as ke
from .kernels import plant as kp
from .linearisation import actuator_model
from .runner import allocate_records

OUTER_CHANNELS = {"x": [0, 3, 7], "y": [1, 4, 6], "z": [2, 5], "yaw": [8]}
INNER_AXES = {"roll_rate": 0, "pitch_rate": 1, "yaw_rate": 2}
# controller memory slots of each channel (an eigenvector living only in memory goes by these)
_OUTER_MEMORY = {
    "x": [kc.M_INT + kc.P_X, kc.M_DER + kc.P_X, kc.M_INT + kc.A_PITCH, kc.M_DER + kc.A_PITCH, kc.M_OMEGA_REF + 1],
    "y": [kc.M_INT + kc.P_Y, kc.M_DER + kc.P_Y, kc.M_INT + kc.A_ROLL, kc.M_DER + kc.A_ROLL, kc.M_OMEGA_REF + 0],
    "z": [kc.M_INT + kc.P_Z, kc.M_DER + kc.P_Z, kc.M_F_TOTAL],
    "yaw": [kc.M_INT + kc.A_YAW, kc.M_DER + kc.A_YAW, kc.M_OMEGA_REF + 2],
}
_INNER_MEMORY = {
    name: [kc.M_INT + kc.R_ROLL + i, kc.M_DER + kc.R_ROLL + i, kc.M_PREV_W + i, kc.M_TAU + i]
    for name, i in INNER_AXES.items()
}


def _jacobian(f, z0, scale):
    """Central-difference Jacobian of ``f`` at ``z0`` with per-coordinate steps ``scale``."""
    cols = []
    for j in range(z0.size):
        e = np.zeros_like(z0)
        e[j] = scale[j]
        cols.append((f(z0 + e) - f(z0 - e)) / (2.0 * scale[j]))
    return np.column_stack(cols)


def _live(Jm):
    """Indices of coordinates that evolve; a memory slot whose update is the identity (e.g.
    an integrator with zero gain, or the other controller type's states) is a constant."""
    eye = np.eye(Jm.shape[0])
    return np.array([j for j in range(Jm.shape[0]) if np.max(np.abs(Jm[j] - eye[j])) > 1e-7], dtype=int)


# --------------------------------------------------------------- full loop
def _full_loop(setup, hover_ref):
    """Eigenvalues of the hyper-period map; with estimation on, its state includes the
    estimators' memory (noise, biases and dropouts off; rates, latency and gains kept),
    so a motion-capture latency that destabilises the loop shows here too."""
    c = setup.ctrl
    n = setup.motor0.size
    est = noise_free(setup.est)
    periods = [c.n_inner, c.n_outer]
    if not setup.estimation.ideal:
        periods += [int(est[ke.E_N_GYRO]), int(est[ke.E_N_ACC]), int(est[ke.E_N_MOCAP])]
    L = 1
    for p in periods:
        L = L * p // math.gcd(L, p)
    sig = np.zeros((4, 4))
    sig[:, 1] = hover_ref  # constant reference at the hover point
    wp = np.zeros((0, 5))
    ground = setup.ground.copy()
    ground[kcl.G_ENABLED] = 0.0
    ground[kcl.G_BOUND] = 1e12
    rec = allocate_records(1, n)
    n_mem = kc.N_MEM
    # the estimators' states: everything in emem but the covariance (a constant at its steady
    # state), the bias random walk (off) and the delay-line rows beyond the latency (unused)
    if setup.estimation.ideal:
        e_idx = np.zeros(0, dtype=int)
    else:
        e_idx = np.r_[ke.M_GYRO : ke.M_GYRO + 3, ke.M_ACC : ke.M_P, ke.M_EST : ke.M_RING + 6 * int(est[ke.E_LATENCY])]
    args = (*setup.kernel_args()[:-4], sig, wp, ground, est)

    def unpack(z):
        x = np.empty(kp.N_X)
        kp.internal_from_state(z[:12], x)
        emem = emem0.copy()
        emem[e_idx] = z[12 + 2 * n + n_mem :]
        return x, z[12 : 12 + n].copy(), z[12 + n : 12 + 2 * n].copy(), z[12 + 2 * n : 12 + 2 * n + n_mem].copy(), emem

    def f(z):
        x, motor, cmd, mem, emem = unpack(z)
        status = np.zeros(3)
        kcl.closed_loop(x, motor, cmd, mem, emem, 0, L, setup.dt, *args, 1 << 60, *rec, status)
        s = np.empty(12)
        kp.state_from_internal(x, s)
        return np.concatenate([s, motor, cmd, mem, emem[e_idx]])

    # operating point: hover at the reference with the controller's feed-forward
    s0 = np.zeros(12)
    s0[0:3] = hover_ref[:3]
    s0[8] = hover_ref[3]
    x_op = np.empty(kp.N_X)
    kp.internal_from_state(s0, x_op)
    # the controller's commands at hover (setup's are for the preset's reference at t = 0) and
    # the motors at them: with a motor lag they would otherwise start off hover and turn the
    # vehicle during the settling period, and the Jacobian would be taken about that motion
    c = setup.ctrl
    meas = np.zeros(kc.N_MEAS)
    meas[:12] = s0
    mem = setup.mem0.copy()
    kc.outer_update(meas, hover_ref, c.cs, c.pid, c.lqr, mem, c.h_outer)
    kc.inner_update(meas, c.cs, c.pid, c.lqr, c.Jc, mem, c.h_inner)
    cmd = np.empty(n)
    kc.allocate(mem[kc.M_F_TOTAL], *mem[kc.M_TAU : kc.M_TAU + 3], c.alloc, np.empty(n), cmd)
    rotors = setup.plant[3]
    motor = np.clip(cmd, rotors[:, kp.R_FMIN], rotors[:, kp.R_FMAX])
    emem0 = initial_estimator_memory(est, x_op, motor, setup.plant[0], rotors)
    z0 = np.concatenate([s0, motor, cmd, mem, emem0[e_idx]])
    # settle held values (commands, memory) at the operating point for one period
    z0 = f(z0)
    z0[:12] = s0
    z0[12 : 12 + n] = np.clip(z0[12 + n : 12 + 2 * n], rotors[:, kp.R_FMIN], rotors[:, kp.R_FMAX])
    weight = float(setup.plant[0][kp.B_MASS] * setup.plant[0][kp.B_GRAVITY])
    scale = np.concatenate([np.full(12, 1e-6), np.full(2 * n, 1e-6 * weight), np.full(n_mem + e_idx.size, 1e-6)])
    Jm = _jacobian(f, z0, scale)
    live = _live(Jm)
    mu = np.linalg.eigvals(Jm[np.ix_(live, live)])
    return mu, L * setup.dt


# ---------------------------------------------------------- channel models
#: plant states (eq. 4.8 order) of each channel as flown: an outer channel with its inner axis
_CHANNEL_STATES = {"x": [0, 3, 7, 10], "y": [1, 4, 6, 9], "z": [2, 5], "yaw": [8, 11],
                   "roll_rate": [9], "pitch_rate": [10], "yaw_rate": [11]}  # fmt: skip
#: the actuator (row of M_layout: f_total, tau_x, tau_y, tau_z) each channel drives
_CHANNEL_ACTUATOR = {"x": 2, "y": 1, "z": 0, "yaw": 3, "roll_rate": 1, "pitch_rate": 2, "yaw_rate": 3}
#: the inner axis under each outer channel (z has none: f_total goes to the allocation)
_INNER_OF = {"x": "pitch_rate", "y": "roll_rate", "yaw": "yaw_rate"}
#: the loop variable of each channel, where its loop is broken for the margins: the memory
#: slot its controller writes and the next stage reads (inner loop, allocation)
_LOOP_SLOT = {"x": kc.M_OMEGA_REF + 1, "y": kc.M_OMEGA_REF + 0, "z": kc.M_F_TOTAL, "yaw": kc.M_OMEGA_REF + 2,
              **{name: kc.M_TAU + i for name, i in INNER_AXES.items()}}  # fmt: skip
#: Jacobian entries below this fraction of their row's largest are rounding (a symmetric
#: difference of an input that enters only at second order, such as the tilt compensation)
_ROUNDING = 1e-9


@dataclass(frozen=True, eq=False)
class _Replica:
    """The sampled loop at hover as linear maps on ``z = [x (12), a (4), u (4), mem (N_MEM)]``.

    ``x`` is the plant's deviation from hover (eq. 4.8 order), ``a`` the actuators the
    motors produce (``f_total, tau``, eq. 2.16; with no motor lag a dead copy of ``u``),
    ``u`` the command held since the last allocation in the same units, ``mem`` the
    controller's memory. Each map is (n, n) and the identity on what it leaves alone;
    one plant step is ``plant``, a controller update ``outer`` or ``inner`` followed by
    ``alloc``, in the kernel's order (:mod:`nrotor_core.kernels.closed_loop`).
    """

    plant: np.ndarray
    plant_ideal: np.ndarray  # the same plant step with the actuators at once (no motor lag)
    outer: np.ndarray
    inner: np.ndarray
    alloc: np.ndarray
    jo: np.ndarray  # outer_update's Jacobian, d mem' / d [meas, mem]
    n_inner: int
    n_outer: int
    dt: float
    mode: float = kc.MODE_CASCADE

    def coords(self, name: str) -> list[int]:
        """The channel's coordinates in ``z`` (its own block at hover, sec. 4.3.3)."""
        act = _CHANNEL_ACTUATOR[name]
        mem = list(_INNER_MEMORY[name]) if name in INNER_AXES else list(_OUTER_MEMORY[name])
        if name in _INNER_OF:
            mem += _INNER_MEMORY[_INNER_OF[name]]
        return [*_CHANNEL_STATES[name], _O_A + act, _O_U + act, *(_O_MEM + j for j in mem)]


_O_A, _O_U, _O_MEM = 12, 16, 20
_N_Z = _O_MEM + kc.N_MEM


def _clean(J: np.ndarray) -> np.ndarray:
    big = np.max(np.abs(J), axis=1, keepdims=True)
    return np.where(np.abs(J) > _ROUNDING * big, J, 0.0)


def _plant_step(vehicle, tau: float, dt: float) -> np.ndarray:
    """One plant step of eq. 4.8 in actuator inputs (eq. A.26) and the motors, exact for the
    linear model with the command held: ``a' = (u - a) / tau`` (``tau = 0``: ``a = u``)."""
    lm = actuator_model(vehicle, 0.0)
    P = np.eye(_N_Z)
    if tau > 0.0:
        Ac = np.zeros((20, 20))
        Ac[:12, :12], Ac[:12, 12:16] = lm.A, lm.B
        Ac[12:16, 12:16], Ac[12:16, 16:20] = -np.eye(4) / tau, np.eye(4) / tau
        E = expm(Ac * dt)
        P[:16, :16], P[:16, _O_U : _O_U + 4] = E[:16, :16], E[:16, 16:20]
    else:
        Ac = np.zeros((16, 16))
        Ac[:12, :12], Ac[:12, 12:16] = lm.A, lm.B
        E = expm(Ac * dt)
        P[:12, :12], P[:12, _O_U : _O_U + 4] = E[:12, :12], E[:12, 12:16]
        P[_O_A : _O_A + 4, _O_A : _O_A + 4] = 0.0
        P[_O_A : _O_A + 4, _O_U : _O_U + 4] = np.eye(4)  # produced = commanded, at once
    return P


def _tilted(rotors: np.ndarray) -> bool:
    """Whether a plant rotor table has a thrust direction other than +z (``R_DX..R_DZ``)."""
    d = rotors[:, kp.R_DX : kp.R_DZ + 1]
    return bool(np.any(d[:, :2] != 0.0) or np.any(d[:, 2] != 1.0))


def _replica(setup, vehicle, hover_ref) -> _Replica:
    """Linearise the controller kernels and the allocation at hover; the plant from ``vehicle``
    (the true one: mass, inertia, motor lag) and the true rotors (layout, efficiency)."""
    c = setup.ctrl
    weight_c = float(c.cs[kc.C_MASS] * c.cs[kc.C_G])
    ref = np.array([hover_ref[0], hover_ref[1], hover_ref[2], 0.0])  # the channels are yaw-invariant
    meas0 = np.zeros(kc.N_MEAS)
    meas0[0:3] = ref[:3]
    mem0 = setup.mem0.copy()
    mem0[kc.M_OMEGA_REF : kc.M_OMEGA_REF + 3] = 0.0
    mem0[kc.M_TAU : kc.M_TAU + 3] = 0.0
    mem0[kc.M_F_TOTAL] = weight_c

    def outer(v):
        mem = mem0 + v[kc.N_MEAS :]
        kc.outer_update(meas0 + v[: kc.N_MEAS], ref, c.cs, c.pid, c.lqr, mem, c.h_outer)
        return mem

    def inner(v):
        mem = mem0 + v[kc.N_MEAS :]
        kc.inner_update(meas0 + v[: kc.N_MEAS], c.cs, c.pid, c.lqr, c.Jc, mem, c.h_inner)
        return mem

    rotors = setup.plant[3]
    if _tilted(rotors):  # f_z and the torques of M_wrench (the sideways force is not an actuator here)
        produced = rotors[:, kp.R_DZ : kp.R_KZ + 1].T.copy()
    else:
        produced = np.vstack([np.ones(len(rotors)), rotors[:, kp.R_Y], -rotors[:, kp.R_X], rotors[:, kp.R_C]])
    produced = produced * rotors[:, kp.R_EFF]  # M_layout of the true rotors, times their efficiency
    scratch, cmd = np.empty(len(rotors)), np.empty(len(rotors))

    def allocation(v):
        kc.allocate(weight_c + v[0], v[1], v[2], v[3], c.alloc, scratch, cmd)
        return produced @ cmd

    v0 = np.zeros(kc.N_MEAS + kc.N_MEM)
    jo = _clean(_jacobian(outer, v0, np.full(v0.size, 1e-6)))
    ji = _clean(_jacobian(inner, v0, np.full(v0.size, 1e-6)))
    G = _jacobian(allocation, np.zeros(4), np.full(4, 1e-7 * weight_c))
    Cm = np.zeros((kc.N_MEAS, _N_Z))  # meas = [p, p_dot, psi, psi_dot, omega]; omega = psi_dot at hover
    Cm[0:12, 0:12] = np.eye(12)
    Cm[12:15, 9:12] = np.eye(3)
    mem = slice(_O_MEM, _N_Z)

    def update(J):
        U = np.eye(_N_Z)
        U[mem, :] = J[:, : kc.N_MEAS] @ Cm
        U[mem, mem] += J[:, kc.N_MEAS :]
        return U

    A = np.eye(_N_Z)
    A[_O_U : _O_U + 4, :] = 0.0
    A[_O_U : _O_U + 4, _O_MEM + kc.M_F_TOTAL] = G[:, 0]
    A[_O_U : _O_U + 4, _O_MEM + kc.M_TAU : _O_MEM + kc.M_TAU + 3] = G[:, 1:]
    tau = float(setup.plant[0][kp.B_MOTOR_TAU])
    return _Replica(_plant_step(vehicle, tau, setup.dt), _plant_step(vehicle, 0.0, setup.dt), update(jo),
                    update(ji), A, jo, c.n_inner, c.n_outer, setup.dt, float(c.cs[kc.C_MODE]))  # fmt: skip


def _lift(rep: _Replica, idx, n_steps: int, outer_on: bool, *, ideal: bool = False, brk: int | None = None):
    """``n_steps`` plant steps from ``k = 0`` of the replica restricted to the coordinates ``idx``.

    Without ``brk``: the map ``Phi``. With ``brk`` (the position in ``idx`` of a loop
    variable): the loop broken there, ``xi' = Phi xi + Gamma v``, ``y = H xi`` on the
    other coordinates ``xi``: ``y`` is what the first update that writes the variable
    (at ``k = 0``) writes, ``v`` what every stage that reads it reads instead.
    """
    idx = np.asarray(idx)
    keep = np.arange(idx.size) if brk is None else np.array([i for i in range(idx.size) if i != brk])
    sub = {name: M[np.ix_(idx, idx)] for name, M in
           (("plant", rep.plant_ideal if ideal else rep.plant), ("outer", rep.outer), ("inner", rep.inner),
            ("alloc", rep.alloc))}  # fmt: skip
    events = set(range(0, n_steps, rep.n_inner)) | (set(range(0, n_steps, rep.n_outer)) if outer_on else set())
    events = sorted(events) + [n_steps]
    powers = {}
    n = keep.size
    Phi, Gam, H = np.eye(n), np.zeros((n, 1)), None
    for k, k_next in itertools.pairwise(events):
        ops = (["outer"] if outer_on and k % rep.n_outer == 0 else []) + (
            ["inner", "alloc"] if k % rep.n_inner == 0 else [])  # fmt: skip
        for name in ops:
            M = sub[name]
            if brk is not None and H is None and np.any(M[brk] != np.eye(idx.size)[brk]):
                H = M[brk, keep][None, :] @ Phi  # the variable written, from the period's start
            Mk = M[np.ix_(keep, keep)]
            Gam = Mk @ Gam + (M[keep, brk][:, None] if brk is not None else 0.0)
            Phi = Mk @ Phi
        gap = k_next - k
        if gap not in powers:
            powers[gap] = np.linalg.matrix_power(sub["plant"][np.ix_(keep, keep)], gap)
        Phi, Gam = powers[gap] @ Phi, powers[gap] @ Gam
    if brk is None:
        return Phi
    return Phi, Gam, (np.zeros((1, n)) if H is None else H)


def _hyper_period(rep: _Replica) -> int:
    return rep.n_inner * rep.n_outer // math.gcd(rep.n_inner, rep.n_outer)
