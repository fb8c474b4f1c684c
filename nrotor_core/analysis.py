"""Analysis of the linearised closed loop (sec. 4.2, 4.3.2), modelled exactly as simulated.

Three views, all built by linearising the **same Numba kernels the
simulation runs** (central differences about hover), so the verdict and the
simulation agree:

1. **Full loop** - the discrete map of one controller hyper-period
   (``lcm(n_inner, n_outer)`` plant steps) of the complete sampled system:
   non-linear plant with RK4 and actuators, controller memory, held
   commands, the true vehicle vs the controller's belief. Its eigenvalues
   decide ``stable``.
2. **Outer channels** (x, y, z, yaw) **as flown**: each one's outer loop at the
   outer rate around its inner loop at the inner rate, the motors (the
   first-order lag of ``motor_time_constant``, solved exactly over the plant
   step as the plant kernel does), the allocation and the rigid body (eq. 4.8
   in actuator inputs, eq. A.26, of the true vehicle), with the commands held
   between updates. The channel is the full loop's own block at hover (sec.
   4.3.3), so a channel goes unstable exactly when the full loop does through
   it (a slow motor under the attitude loop, say).
3. **Inner axes** (roll, pitch and yaw rate, eq. 4.11) at the inner rate with
   the same motors, the outer loop open.

Per channel: eigenvalues and gain/phase margins (python-control
``stability_margins`` on the frequency response) with the loop broken at the
channel's input: the outer loop's output (``omega_ref`` for x, y and yaw,
``f_total`` for z) or the inner loop's torque request. The outer channels'
return ratio is that of the loop lifted over one outer period (exact when the
inner period divides the outer one, as at 500 / 100 Hz; otherwise the first
outer period of the hyper-period stands for the others).

In the full-wrench mode of tilted rotors (:data:`nrotor_core.kernels.control.MODE_WRENCH`)
x and y fly on the sideways force, not through pitch and roll, so the cascade's x and y
channels do not exist: they are left out (:attr:`Analysis.note` says so); the full sampled
loop, which linearises the kernels themselves, is exact in every mode.

Eigenvalues are reported as continuous-time equivalents ``log(mu) / T`` [1/s].
The separation ratio of sec. 4.3.2 compares what the outer loop was designed
to take as infinitely fast with the outer loop designed that way: the slowest
of the inner axes' eigenvalues (motors included) and of the motors' own pole
``1 / motor_time_constant`` (f_total reaches the vehicle through the motors
alone), over the fastest eigenvalue of the outer channels on their design model
(eq. 4.10: inner loop ideal, thrust at once; :attr:`ChannelAnalysis.design_eigenvalues`).
Sec. 4.3.2 asks for 5-10; below 5 warns.
"""

from __future__ import annotations

import collections
import itertools
import math
import threading
from dataclasses import dataclass, field

import control
import numpy as np
from scipy.linalg import expm

from .estimation import initial_estimator_memory, noise_free
from .kernels import closed_loop as kcl
from .kernels import control as kc
from .kernels import estimation as ke
from .kernels import plant as kp
from .linearisation import actuator_model, outer_model
from .packing import setup_loop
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
# input index of each channel: outer u = [f_total, wx, wy, wz]; inner u = [tx, ty, tz]
_OUTER_INPUT = {"x": 2, "y": 1, "z": 0, "yaw": 3}
SEPARATION_WARNING = 5.0


@dataclass(frozen=True)
class ChannelAnalysis:
    """One channel: eigenvalues [1/s, continuous equivalent], stability and margins.

    Attributes
    ----------
    eigenvalues : ndarray
        Of the channel's closed loop as flown [1/s]: an outer channel with its inner
        loop and the motors, an inner axis with the motors.
    stable : bool
        Every eigenvalue of its sampled closed loop inside the unit circle.
    gain_margin : float or None
        python-control's ``stability_margins`` gain margin, a ratio: ``1 / |L|``
        at the phase crossover (phase of the return ratio ``L`` at -180 deg) whose
        margin is nearest 1 in the log sense. ``> 1``: the loop tolerates a gain
        increase by that factor; ``< 1``: a gain-*reduction* margin, the loop goes
        unstable when its gain is lowered to that factor (conditionally stable).
        None where the phase never crosses -180 deg (no gain limit found).
    phase_margin_deg : float or None
        ``180 + angle(L)`` at the gain crossover (``|L| = 1``) [deg].
    z_eigenvalues : ndarray
        The eigenvalues of the sampled channel loop in the z-plane (``exp(lambda h)``).
    sample_time : float
        ``h`` [s], the channel loop's update period.
    omega : ndarray
        Frequencies of :attr:`loop_response` [rad/s], up to Nyquist ``pi / h``.
    loop_response : ndarray
        The return ratio ``L(exp(j omega h))`` with the loop broken at the channel's input
        (the Bode plot; the margins are read off it).
    design_eigenvalues : ndarray
        The same channel on the model the cascade is designed on (sec. 4.3.2) [1/s]: an
        outer channel with the inner loop infinitely fast and the thrust at once (eq. 4.10
        at the outer rate), an inner axis with the torques at once (eq. 4.11, no motor
        lag). Without motor lag an inner axis's are its :attr:`eigenvalues`.
    crossovers : tuple or None
        ``(phase crossover, gain crossover)`` [rad/s]: where :attr:`gain_margin` and
        :attr:`phase_margin_deg` are read (python-control's ``stability_margins``; an entry
        None where there is no crossover). None: not computed (the margins come from elsewhere).
    """

    eigenvalues: np.ndarray
    stable: bool
    gain_margin: float | None
    phase_margin_deg: float | None
    z_eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    sample_time: float = 0.0
    omega: np.ndarray = field(default_factory=lambda: np.zeros(0))
    loop_response: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    design_eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    crossovers: tuple | None = None

    @property
    def gain_margin_db(self) -> float | None:
        """The gain margin in dB, ``20 log10(gain_margin)``; negative for a gain-reduction margin."""
        gm = self.gain_margin
        return float(20.0 * np.log10(gm)) if gm is not None and np.isfinite(gm) and gm > 0 else None

    @property
    def conditionally_stable(self) -> bool:
        """Stable, with a gain margin below 0 dB: lowering the loop gain by that margin destabilises it."""
        db = self.gain_margin_db
        return bool(self.stable and db is not None and db < 0.0)

    def to_dict(self) -> dict:
        return {
            "eigenvalues": [[float(e.real), float(e.imag)] for e in self.eigenvalues],
            "stable": bool(self.stable),
            "gain_margin": _finite(self.gain_margin),
            "phase_margin_deg": _finite(self.phase_margin_deg),
            "gain_margin_db": _finite(self.gain_margin_db),
            "conditionally_stable": self.conditionally_stable,
            "design_eigenvalues": [[float(e.real), float(e.imag)] for e in self.design_eigenvalues],
        }


@dataclass(frozen=True)
class Analysis:
    """Result of :func:`analyse`.

    Attributes
    ----------
    stable : bool
        The full sampled closed loop is stable (every eigenvalue of its
        hyper-period map inside the unit circle).
    spectral_radius : float
        Largest eigenvalue magnitude of that map.
    eigenvalues : ndarray
        Its eigenvalues as continuous-time equivalents [1/s].
    channels : dict
        ``x, y, z, yaw`` (outer, inner loop ideal) and ``roll_rate,
        pitch_rate, yaw_rate`` (inner) -> :class:`ChannelAnalysis`.
    separation_ratio : float
        :attr:`separation_inner` over :attr:`separation_outer` (sec. 4.3.2).
    separation_warning : bool
        ``separation_ratio < 5``.
    outer_rate_hz, inner_rate_hz : float
        Rates realised on the plant step.
    separation_inner : float
        The slowest of what the outer loop takes as infinitely fast [1/s]: the inner
        axes' eigenvalues as flown (motors included) and the motors' own pole
        ``1 / motor_time_constant`` (inf without motor lag), as magnitudes.
    separation_inner_from : str
        Where it comes from: an inner axis (``"yaw_rate"``) or ``"motors"``.
    separation_outer : float
        The fastest eigenvalue magnitude of the outer channels on their design model
        (:attr:`ChannelAnalysis.design_eigenvalues`) [1/s].
    separation_outer_from : str
        The outer channel it belongs to.
    motor_time_constant : float
        The true vehicle's motor lag the channels include [s].
    note : str
        What the channels leave out (the full-wrench mode's x and y); empty otherwise.
    """

    stable: bool
    spectral_radius: float
    eigenvalues: np.ndarray
    channels: dict
    separation_ratio: float
    separation_warning: bool
    outer_rate_hz: float
    inner_rate_hz: float
    separation_inner: float = math.inf
    separation_inner_from: str = ""
    separation_outer: float = 0.0
    separation_outer_from: str = ""
    motor_time_constant: float = 0.0
    note: str = ""

    def to_dict(self) -> dict:
        return {
            "stable": bool(self.stable),
            "spectral_radius": float(self.spectral_radius),
            "separation_ratio": _finite(self.separation_ratio),
            "separation_warning": bool(self.separation_warning),
            "outer_rate_hz": self.outer_rate_hz,
            "inner_rate_hz": self.inner_rate_hz,
            "channels": {k: v.to_dict() for k, v in self.channels.items()},
            "separation": {
                "inner": _finite(self.separation_inner),
                "inner_from": self.separation_inner_from,
                "outer": _finite(self.separation_outer),
                "outer_from": self.separation_outer_from,
            },
            "motor_time_constant": float(self.motor_time_constant),
            **({"note": self.note} if self.note else {}),
        }


def _finite(v):
    return None if v is None or not np.isfinite(v) else float(v)


def _continuous(mu: np.ndarray, T: float) -> np.ndarray:
    mu = mu[np.abs(mu) > 1e-12]
    return np.log(mu.astype(complex)) / T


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


def _eigen(Phi: np.ndarray, T: float):
    """(z-plane eigenvalues of the coordinates that evolve, their continuous equivalents)."""
    live = _live(Phi)
    mu = np.linalg.eigvals(Phi[np.ix_(live, live)]) if live.size else np.zeros(0, complex)
    return np.sort_complex(mu), np.sort_complex(_continuous(mu, T))


def _channels(rep: _Replica, vehicle) -> dict:
    """Every channel as flown: eigenvalues, stability and margins (see the module docstring)."""
    out = {}
    L = _hyper_period(rep)
    design = _design_eigenvalues(rep, vehicle)
    wrench = rep.mode == kc.MODE_WRENCH
    for name in (*OUTER_CHANNELS, *INNER_AXES):
        if wrench and name in ("x", "y"):  # they fly on the sideways force: no cascade channel (module notes)
            continue
        idx = rep.coords(name)
        outer_on = name in OUTER_CHANNELS
        n_steps, period = (L, L * rep.dt) if outer_on else (rep.n_inner, rep.n_inner * rep.dt)
        mu, lam = _eigen(_lift(rep, idx, n_steps, outer_on), period)
        h = (rep.n_outer if outer_on else rep.n_inner) * rep.dt
        brk = idx.index(_O_MEM + _LOOP_SLOT[name])
        Phi, Gam, H = _lift(rep, idx, rep.n_outer if outer_on else rep.n_inner, outer_on, brk=brk)
        gm, pm, omega, resp, crossovers = _margins(Phi, Gam, H, h)
        if outer_on:
            lam_design = design[name]
        else:
            lam_design = _eigen(_lift(rep, idx, rep.n_inner, False, ideal=True), rep.n_inner * rep.dt)[1]
        z = np.sort_complex(np.exp(lam * h))  # at the channel's own update period (mu is over n_steps)
        out[name] = ChannelAnalysis(lam, bool(np.all(np.abs(mu) < 1.0)), gm, pm, z, h, omega, resp, lam_design,
                                    crossovers)  # fmt: skip
    return out


def _design_eigenvalues(rep: _Replica, vehicle) -> dict:
    """The outer channels on their design model (sec. 4.3.2): eq. 4.10 at the outer rate,
    ``psi_dot = omega_ref`` and ``f_total`` at once, with the outer controller's linearisation."""
    h = rep.n_outer * rep.dt
    om = outer_model(vehicle, 0.0)
    Ac = np.zeros((13, 13))
    Ac[:9, :9], Ac[:9, 9:] = om.A, om.B
    E = expm(Ac * h)
    Ad, Bd = E[:9, :9], E[:9, 9:]
    n = 9 + kc.N_MEM
    Cm = np.zeros((kc.N_MEAS, n))  # the outer loop measures p, p_dot, psi and psi_dot = omega_ref
    Cm[0:9, 0:9] = np.eye(9)
    Cm[9:12, 9 + kc.M_OMEGA_REF : 9 + kc.M_OMEGA_REF + 3] = np.eye(3)
    Cm[12:15, 9 + kc.M_OMEGA_REF : 9 + kc.M_OMEGA_REF + 3] = np.eye(3)
    Mem = rep.jo[:, : kc.N_MEAS] @ Cm
    Mem[:, 9:] += rep.jo[:, kc.N_MEAS :]
    Su = np.zeros((4, kc.N_MEM))  # u = [Delta f_total, omega_ref] from the updated memory
    Su[0, kc.M_F_TOTAL] = 1.0
    Su[1:, kc.M_OMEGA_REF : kc.M_OMEGA_REF + 3] = np.eye(3)
    D = np.zeros((n, n))
    D[:9, :9] = Ad
    D[:9] += Bd @ Su @ Mem
    D[9:] = Mem
    out = {}
    for name, states in OUTER_CHANNELS.items():
        idx = states + [9 + j for j in _OUTER_MEMORY[name]]
        out[name] = _eigen(D[np.ix_(idx, idx)], h)[1]
    return out


#: frequency points of the margins' response, log-spaced from MARGIN_OMEGA_MIN to Nyquist
#: (python-control's stability_margins interpolates between them; 150 points give the
#: margins of 4000 to about 1e-5 relative)
MARGIN_POINTS = 150
MARGIN_OMEGA_MIN = 1e-3  # rad/s


#: margins of the loops analysed last, by their matrices (:func:`_margins`)
MARGIN_CACHE_SIZE = 64
_margin_cache: collections.OrderedDict = collections.OrderedDict()
_margin_lock = threading.Lock()


def _margins(Phi, Gam, H, h):
    """``(gain margin, phase margin [deg], omega, L, (phase crossover, gain crossover))`` of the loop ``xi' = Phi xi + Gam v``,
    ``y = H xi`` closed by ``v = y``: the return ratio ``L = -H (z I - Phi)^-1 Gam`` at
    ``z = exp(j omega h)``, ``omega`` [rad/s] up to Nyquist.

    Of the open loop only the states the input reaches and the output sees are kept
    (:func:`_structural_part`: the rest add nothing but cost). The result of the same matrices
    is remembered (:data:`MARGIN_CACHE_SIZE`, its arrays read-only): a gain change alters one
    channel's loop, and the live analysis after it needs the margins of that one only.
    """
    key = (Phi.shape, Phi.tobytes(), Gam.tobytes(), H.tobytes(), float(h))
    with _margin_lock:
        got = _margin_cache.get(key)
        if got is not None:
            _margin_cache.move_to_end(key)
            return got
    got = _compute_margins(Phi, Gam, H, h)
    for a in got[2:4]:
        a.setflags(write=False)
    with _margin_lock:
        _margin_cache[key] = got
        while len(_margin_cache) > MARGIN_CACHE_SIZE:
            _margin_cache.popitem(last=False)
    return got


def _compute_margins(Phi, Gam, H, h):
    omega = np.logspace(np.log10(MARGIN_OMEGA_MIN), np.log10(np.pi / h), MARGIN_POINTS)
    keep = _structural_part(Phi, Gam, H)
    if keep.size == 0:
        return None, None, omega, np.zeros(omega.size, complex), (None, None)
    A, B, C = Phi[np.ix_(keep, keep)], Gam[keep], H[:, keep]
    # margins from the frequency response evaluated on the state-space form (a transfer
    # function of this realisation has many near-cancelling poles and zeros at z = 0 and 1)
    resp = _frequency_response(A, B, -C, omega, h)
    try:
        mag, phase = np.abs(resp), np.unwrap(np.angle(resp))
        gm, pm, _, wpc, wgc, _ = control.stability_margins((mag, phase * 180.0 / np.pi, omega))
    except Exception:  # noqa: BLE001 - margins are informative; None says "not computable"
        return None, None, omega, resp, (None, None)

    def finite(x):
        return float(x) if np.isfinite(x) else None

    return finite(gm), finite(pm), omega, resp, (finite(wpc), finite(wgc))


def _frequency_response(A, B, C, omega, h) -> np.ndarray:
    """``C (z I - A)^-1 B`` at ``z = exp(j omega h)``, all frequencies in one stacked solve.

    The same numbers as python-control's ``frequency_response`` of ``ss(A, B, C, 0, h)``
    (checked in the tests), which without Slycot solves one frequency at a time in Python.
    """
    z = np.exp(1j * omega * h)
    n = A.shape[0]
    M = z[:, None, None] * np.eye(n) - A[None, :, :]
    return (C @ np.linalg.solve(M, np.broadcast_to(B, (omega.size, n, 1)).astype(complex)))[:, 0, 0]


def _structural_part(A, B, C) -> np.ndarray:
    """Indices of the states that the input reaches and the output sees, by the sparsity of
    ``(A, B, C)`` (a state outside them does not change the transfer function)."""
    nz = np.abs(A) > 0.0

    def closure(start, forward):
        seen = set(start)
        todo = list(start)
        while todo:
            j = todo.pop()
            nxt = np.flatnonzero(nz[:, j]) if forward else np.flatnonzero(nz[j, :])
            for i in nxt:
                if i not in seen:
                    seen.add(i)
                    todo.append(i)
        return seen

    reached = closure(np.flatnonzero(np.abs(B[:, 0]) > 0.0).tolist(), True)
    seen = closure(np.flatnonzero(np.abs(C[0]) > 0.0).tolist(), False)
    return np.array(sorted(reached & seen), dtype=int)


def analyse(preset, **overrides) -> Analysis:
    """Linearised closed-loop analysis of ``preset`` (overrides as for :func:`~nrotor_core.simulate`).

    The channels are those of the true vehicle (``vehicle`` or ``preset.vehicle``: mass,
    inertia, rotors and motor lag) under the controller designed on its belief, as flown
    (see the module docstring); estimation enters the full loop only.
    """
    setup = setup_loop(preset, **overrides)
    vehicle = overrides.get("vehicle") or preset.vehicle
    sim = overrides.get("simulation") or preset.simulation
    hover_ref = np.array([*sim.position[:2], max(sim.position[2], 1.0), sim.attitude[2]])
    mu, T = _full_loop(setup, hover_ref)
    radius = float(np.max(np.abs(mu))) if mu.size else 0.0
    channels = _channels(_replica(setup, vehicle, hover_ref), vehicle)
    tau = float(setup.plant[0][kp.B_MOTOR_TAU])
    fast = {k: float(np.min(np.abs(ch.eigenvalues))) for k, ch in channels.items()
            if k in INNER_AXES and ch.eigenvalues.size}  # fmt: skip
    if tau > 0.0:
        fast["motors"] = 1.0 / tau
    slow = {k: float(np.max(np.abs(ch.design_eigenvalues))) for k, ch in channels.items()
            if k in OUTER_CHANNELS and ch.design_eigenvalues.size}  # fmt: skip
    inner_from = min(fast, key=fast.get) if fast else ""
    outer_from = max(slow, key=slow.get) if slow else ""
    inner_slow = fast[inner_from] if fast else math.inf
    outer_fast = slow[outer_from] if slow else 0.0
    ratio = float(inner_slow / outer_fast) if outer_fast > 0 else float("inf")
    c = setup.ctrl
    return Analysis(
        stable=radius < 1.0,
        spectral_radius=radius,
        eigenvalues=np.sort_complex(_continuous(mu, T)),
        channels=channels,
        separation_ratio=ratio,
        separation_warning=ratio < SEPARATION_WARNING,
        outer_rate_hz=1.0 / c.h_outer,
        inner_rate_hz=1.0 / c.h_inner,
        separation_inner=inner_slow,
        separation_inner_from=inner_from,
        separation_outer=outer_fast,
        separation_outer_from=outer_from,
        motor_time_constant=tau,
        note=(
            "full-wrench mode (tilted rotors, rank 6): x and y fly on the sideways force, not through pitch and "
            "roll, so they have no cascade channel here; the full sampled loop is exact"
            if c.cs[kc.C_MODE] == kc.MODE_WRENCH
            else ""
        ),
    )
