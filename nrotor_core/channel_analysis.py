"""The channels of the replica analysed: eigenvalues as flown and on the design model,
stability and margins, one :class:`~nrotor_core.analysis_results.ChannelAnalysis` each.

The channels, their models and the loop broken for the margins: :mod:`nrotor_core.analysis`.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from .analysis_results import ChannelAnalysis
from .kernels import control as kc
from .linearisation import outer_model
from .loop_margins import _margins
from .sampled_loop import (
    _LOOP_SLOT,
    _O_MEM,
    _OUTER_MEMORY,
    INNER_AXES,
    OUTER_CHANNELS,
    _hyper_period,
    _lift,
    _live,
    _Replica,
)


def _continuous(mu: np.ndarray, T: float) -> np.ndarray:
    mu = mu[np.abs(mu) > 1e-12]
    return np.log(mu.astype(complex)) / T


def _eigen(Phi: np.ndarray, T: float):
    """(z-plane eigenvalues of the coordinates that evolve, their continuous equivalents)."""
    live = _live(Phi)
    mu = np.linalg.eigvals(Phi[np.ix_(live, live)]) if live.size else np.zeros(0, complex)
    return np.sort_complex(mu), np.sort_complex(_continuous(mu, T))


def _channels(rep: _Replica, vehicle) -> dict:
    """Every channel as flown: eigenvalues, stability and margins (see :mod:`nrotor_core.analysis`)."""
    out = {}
    L = _hyper_period(rep)
    design = _design_eigenvalues(rep, vehicle)
    wrench = rep.mode == kc.MODE_WRENCH
    for name in (*OUTER_CHANNELS, *INNER_AXES):
        if wrench and name in ("x", "y"):  # they fly on the sideways force: no cascade channel (nrotor_core.analysis)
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
