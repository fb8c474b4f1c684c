"""The results of the closed-loop analysis: :class:`ChannelAnalysis` (one channel) and
:class:`Analysis` (the whole loop), and their JSON form (``to_dict``).

What the numbers mean and how they are computed: :mod:`nrotor_core.analysis`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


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
    """Result of :func:`~nrotor_core.analysis.analyse`.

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
