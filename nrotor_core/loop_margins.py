"""Gain and phase margins of a sampled loop broken at one variable, from its frequency
response (python-control's ``stability_margins``), remembered by the loop's matrices.
"""

from __future__ import annotations

import collections
import threading

import control
import numpy as np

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
