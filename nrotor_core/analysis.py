"""Analysis of the linearised closed loop (sec. 4.2, 4.3.2), modelled exactly as simulated.

Three views, all built by linearising the **same Numba kernels the
simulation runs** (central differences about hover), so the verdict and the
simulation agree:

1. **Full loop** - the discrete map of one controller hyper-period
   (``lcm(n_inner, n_outer)`` plant steps) of the complete sampled system:
   non-linear plant with RK4 and actuators, controller memory, held
   commands, the true vehicle vs the controller's belief. Its eigenvalues
   decide ``stable``.
2. **Outer channels** (x, y, z, yaw) with the inner loop taken as infinitely
   fast (eq. 4.10, zero-order-hold discretised at the outer rate), and
   3. **inner axes** (eq. 4.11 at the inner rate): per-channel eigenvalues and
   gain/phase margins (python-control ``margin``) with the loop broken at the
   channel's input.

Eigenvalues are reported as continuous-time equivalents ``log(mu) / T`` [1/s];
the separation ratio is the slowest inner eigenvalue magnitude over the
fastest outer one (sec. 4.3.2 asks for 5-10; below 5 warns).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from .control.lqr import discretise
from .kernels import closed_loop as kcl
from .kernels import control as kc
from .kernels import plant as kp
from .linearisation import inner_model, outer_model
from .estimation import initial_estimator_memory, noise_free
from .kernels import estimation as ke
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
        Of the channel's closed loop [1/s].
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
    """

    eigenvalues: np.ndarray
    stable: bool
    gain_margin: float | None
    phase_margin_deg: float | None
    z_eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    sample_time: float = 0.0
    omega: np.ndarray = field(default_factory=lambda: np.zeros(0))
    loop_response: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))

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
        Slowest inner eigenvalue over fastest outer eigenvalue (magnitudes).
    separation_warning : bool
        ``separation_ratio < 5``.
    outer_rate_hz, inner_rate_hz : float
        Rates realised on the plant step.
    """

    stable: bool
    spectral_radius: float
    eigenvalues: np.ndarray
    channels: dict
    separation_ratio: float
    separation_warning: bool
    outer_rate_hz: float
    inner_rate_hz: float

    def to_dict(self) -> dict:
        return {
            "stable": bool(self.stable),
            "spectral_radius": float(self.spectral_radius),
            "separation_ratio": _finite(self.separation_ratio),
            "separation_warning": bool(self.separation_warning),
            "outer_rate_hz": self.outer_rate_hz,
            "inner_rate_hz": self.inner_rate_hz,
            "channels": {k: v.to_dict() for k, v in self.channels.items()},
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
    emem0 = initial_estimator_memory(est, x_op, setup.motor0, setup.plant[0], setup.plant[3])
    z0 = np.concatenate([s0, setup.motor0, setup.cmd0, setup.mem0, emem0[e_idx]])
    # settle held values (commands, memory) at the operating point for one period
    z0 = f(z0)
    z0[:12] = s0
    weight = float(setup.plant[0][kp.B_MASS] * setup.plant[0][kp.B_GRAVITY])
    scale = np.concatenate([np.full(12, 1e-6), np.full(2 * n, 1e-6 * weight), np.full(n_mem + e_idx.size, 1e-6)])
    Jm = _jacobian(f, z0, scale)
    live = _live(Jm)
    mu = np.linalg.eigvals(Jm[np.ix_(live, live)])
    return mu, L * setup.dt


# ---------------------------------------------------------- channel models
def _outer_loop(setup, vehicle_c, hover_ref):
    """Outer loop with ideal inner loop: plant eq. 4.10 at the outer rate + the outer kernel."""
    c = setup.ctrl
    om = outer_model(vehicle_c, hover_ref[3])
    Ad, Bd = discretise(om.A, om.B, c.h_outer)
    m, g = vehicle_c.mass, vehicle_c.gravity

    def controller(plant9, mem):
        meas = np.zeros(kc.N_MEAS)
        meas[0:9] = plant9
        meas[9:12] = mem[kc.M_OMEGA_REF : kc.M_OMEGA_REF + 3]  # psi_dot = omega_ref (ideal inner loop)
        meas[0:3] += hover_ref[:3]
        meas[8] += hover_ref[3]
        mem = mem.copy()
        kc.outer_update(meas, hover_ref, c.cs, c.pid, c.lqr, mem, c.h_outer)
        u = np.array([mem[kc.M_F_TOTAL] - m * g, *mem[kc.M_OMEGA_REF : kc.M_OMEGA_REF + 3]])
        return u, mem

    groups = {k: v + [9 + j for j in _OUTER_MEMORY[k]] for k, v in OUTER_CHANNELS.items()}
    return _loop_analysis(Ad, Bd, controller, setup.mem0, c.h_outer, groups, _OUTER_INPUT, 9)


def _inner_loop(setup, vehicle_c):
    """Inner loop: eq. 4.11 (with the true inertia) at the inner rate + the inner kernel."""
    c = setup.ctrl
    im = inner_model(vehicle_c)
    Ad, Bd = discretise(im.A, im.B, c.h_inner)

    def controller(w, mem):
        meas = np.zeros(kc.N_MEAS)
        meas[12:15] = w
        mem = mem.copy()
        mem[kc.M_OMEGA_REF : kc.M_OMEGA_REF + 3] = 0.0
        kc.inner_update(meas, c.cs, c.pid, c.lqr, c.Jc, mem, c.h_inner)
        return mem[kc.M_TAU : kc.M_TAU + 3].copy(), mem

    channels = {k: [v] + [3 + j for j in _INNER_MEMORY[k]] for k, v in INNER_AXES.items()}
    inputs = dict(INNER_AXES)
    return _loop_analysis(Ad, Bd, controller, setup.mem0, c.h_inner, channels, inputs, 3)


def _loop_analysis(Ad, Bd, controller, mem0, h, channels, inputs, n_plant):
    mem0 = mem0.copy()
    mem0[kc.M_OMEGA_REF : kc.M_OMEGA_REF + 3] = 0.0
    mem0[kc.M_TAU : kc.M_TAU + 3] = 0.0
    u0, _ = controller(np.zeros(n_plant), mem0)

    def closed(z):
        u, mem = controller(z[:n_plant], z[n_plant:])
        return np.concatenate([Ad @ z[:n_plant] + Bd @ (u - u0), mem])

    z0 = np.concatenate([np.zeros(n_plant), mem0])
    scale = np.full(z0.size, 1e-6)
    Jm = _jacobian(closed, z0, scale)
    live = _live(Jm)
    Jl = Jm[np.ix_(live, live)]
    # linear controller: mem' = Ac mem + Bc y, u = Cc mem + Dc y (for the margins)

    def ctrl_map(v):
        u, mem = controller(v[:n_plant], v[n_plant:])
        return np.concatenate([u, mem])

    Jc = _jacobian(ctrl_map, z0, scale)
    n_u = Bd.shape[1]
    out = {}
    pos = {j: i for i, j in enumerate(live)}
    for name, coords in channels.items():
        # the channel's own block: at hover the channels decouple (sec. 4.3.3)
        idx = [pos[j] for j in coords if j in pos]
        mu_c = np.linalg.eigvals(Jl[np.ix_(idx, idx)])
        lam = _continuous(mu_c, h)
        stable = bool(np.all(np.abs(mu_c) < 1.0))
        gm, pm, omega, resp = _margins(Ad, Bd, Jc, n_plant, n_u, live, inputs[name], h)
        out[name] = ChannelAnalysis(np.sort_complex(lam), stable, gm, pm, np.sort_complex(mu_c), h, omega, resp)
    return out


#: frequency points of the margins' response, log-spaced from MARGIN_OMEGA_MIN to Nyquist
#: (python-control's stability_margins interpolates between them; 150 points give the
#: margins of 4000 to about 1e-5 relative)
MARGIN_POINTS = 150
MARGIN_OMEGA_MIN = 1e-3  # rad/s


def _margins(Ad, Bd, Jc, n_plant, n_u, live, col, h):
    """``(gain margin, phase margin [deg], omega, L)`` with the loop broken at input ``col``
    (the other inputs open); ``L`` is the return ratio at ``omega`` [rad/s].

    ``Jc`` linearises the controller, ``[u; mem'] = Jc [y; mem]``; only the
    memory slots in ``live`` that evolve are kept, and of the open loop only the states the
    input reaches and the output sees (:func:`_structural_part`: the other channels' states,
    exactly decoupled at hover, add nothing but cost).
    """
    mem_idx = np.array([j - n_plant for j in live if j >= n_plant], dtype=int)
    rows_u = np.arange(n_u)
    Cc = Jc[np.ix_(rows_u, n_plant + mem_idx)]
    Dc = Jc[np.ix_(rows_u, np.arange(n_plant))]
    Ac = Jc[np.ix_(n_u + mem_idx, n_plant + mem_idx)]
    Bc = Jc[np.ix_(n_u + mem_idx, np.arange(n_plant))]
    m = mem_idx.size
    # open loop from input col: plant (Ad, Bd[:, col]) -> y = x -> controller -> u[col]
    A = np.block([[Ad, np.zeros((n_plant, m))], [Bc, Ac]])
    B = np.vstack([Bd[:, [col]], np.zeros((m, 1))])
    C = np.hstack([Dc[[col], :], Cc[[col], :]])
    omega = np.logspace(np.log10(MARGIN_OMEGA_MIN), np.log10(np.pi / h), MARGIN_POINTS)
    keep = _structural_part(A, B, C)
    if keep.size == 0:
        return None, None, omega, np.zeros(omega.size, complex)
    A, B, C = A[np.ix_(keep, keep)], B[keep], C[:, keep]
    # the controller's linearisation is u = C x (positive sign); the return ratio is -C (zI - A)^-1 B
    # margins from the frequency response evaluated on the state-space form (a transfer
    # function of this realisation has many near-cancelling poles and zeros at z = 0 and 1)
    resp = _frequency_response(A, B, -C, omega, h)
    try:
        mag, phase = np.abs(resp), np.unwrap(np.angle(resp))
        gm, pm, _, _, _, _ = control.stability_margins((mag, phase * 180.0 / np.pi, omega))
    except Exception:  # noqa: BLE001 - margins are informative; None says "not computable"
        return None, None, omega, resp
    return (float(gm) if np.isfinite(gm) else None), (float(pm) if np.isfinite(pm) else None), omega, resp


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
    """Linearised closed-loop analysis of ``preset`` (overrides as for :func:`~nrotor_core.simulate`)."""
    setup = setup_loop(preset, **overrides)
    sim = overrides.get("simulation") or preset.simulation
    hover_ref = np.array([*sim.position[:2], max(sim.position[2], 1.0), sim.attitude[2]])
    mu, T = _full_loop(setup, hover_ref)
    radius = float(np.max(np.abs(mu))) if mu.size else 0.0
    channels = _outer_loop(setup, setup.vehicle_c, hover_ref)
    channels.update(_inner_loop(setup, setup.vehicle_c))
    outer_fast = max((np.max(np.abs(ch.eigenvalues)) for k, ch in channels.items() if k in OUTER_CHANNELS
                      and ch.eigenvalues.size), default=0.0)  # fmt: skip
    inner_slow = min((np.min(np.abs(ch.eigenvalues)) for k, ch in channels.items() if k in INNER_AXES
                      and ch.eigenvalues.size), default=np.inf)  # fmt: skip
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
    )
