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

The parts: :mod:`.sampled_loop` (the full loop and the channel replica, linearised on the
kernels), :mod:`.channel_analysis` (each channel's eigenvalues and margins), :mod:`.loop_margins`
(the margins off the frequency response) and :mod:`.analysis_results` (the result types).
"""

from __future__ import annotations

import math

import numpy as np

from .analysis_results import Analysis, ChannelAnalysis
from .channel_analysis import _channels, _continuous
from .kernels import control as kc
from .kernels import plant as kp
from .packing import setup_loop
from .sampled_loop import INNER_AXES, OUTER_CHANNELS, _full_loop, _replica

__all__ = ["INNER_AXES", "OUTER_CHANNELS", "SEPARATION_WARNING", "Analysis", "ChannelAnalysis", "analyse"]

SEPARATION_WARNING = 5.0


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
