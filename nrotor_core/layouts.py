"""Rotor layout generators: quads, hexa, octo, any evenly spaced N, and Figure 2.8.

Rotors are numbered clockwise seen from above (the Crazyflie's M1..M4 order),
starting at ``first_angle_deg`` measured from the body x axis towards +y.
Spin alternates from one rotor to the next; the first rotor's torque-to-thrust
ratio has the sign of ``first_spin`` (``-1``: ``c_1 < 0``). Each function
returns a tuple of :class:`~nrotor_core.vehicle.Rotor`, ready for
``Vehicle(rotors=...)``.
"""

from __future__ import annotations

import math

from .config.vehicle import Rotor
from .errors import PresetError


def evenly_spaced(
    n: int,
    arm_length: float,
    c: float,
    thrust_max: float,
    *,
    thrust_min: float = 0.0,
    first_angle_deg: float = 0.0,
    first_spin: int = -1,
) -> tuple[Rotor, ...]:
    """``n`` rotors on a circle of radius ``arm_length`` [m], spins alternating.

    ``c`` is the magnitude of every rotor's torque-to-thrust ratio [m]. With an
    odd ``n`` the spins cannot balance: trim then needs unequal thrusts, or is
    impossible (``nrotor layout`` tells).
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise PresetError(f"must be an integer >= 1, got {n!r}", "layout.n")
    if first_spin not in (-1, 1):
        raise PresetError(f"must be -1 or 1, got {first_spin!r}", "layout.first_spin")
    rotors = []
    for k in range(n):
        angle = math.radians(first_angle_deg) - 2.0 * math.pi * k / n
        spin = first_spin * (-1) ** k
        x = arm_length * math.cos(angle)
        y = arm_length * math.sin(angle)
        rotors.append(
            Rotor(
                x=_clean(x, arm_length),
                y=_clean(y, arm_length),
                c=spin * abs(c),
                thrust_max=thrust_max,
                thrust_min=thrust_min,
            )
        )
    return tuple(rotors)


def _clean(v: float, scale: float) -> float:
    """Round away the 1e-17 residue of cos(90 deg) so symmetric layouts are exactly symmetric."""
    return 0.0 if abs(v) < 1e-12 * max(abs(scale), 1.0) else v


def quad_x(arm_length, c, thrust_max, **kw) -> tuple[Rotor, ...]:
    """Quad in x configuration: rotor 1 front-right at -45 deg (the Crazyflie's M1)."""
    return evenly_spaced(4, arm_length, c, thrust_max, first_angle_deg=-45.0, **kw)


def quad_plus(arm_length, c, thrust_max, **kw) -> tuple[Rotor, ...]:
    """Quad in plus configuration: rotor 1 on the body x axis."""
    return evenly_spaced(4, arm_length, c, thrust_max, first_angle_deg=0.0, **kw)


def hexa(arm_length, c, thrust_max, *, configuration: str = "x", **kw) -> tuple[Rotor, ...]:
    """Hexa-rotor; ``configuration`` ``"x"`` (rotor 1 at -30 deg) or ``"plus"`` (at 0 deg)."""
    return evenly_spaced(6, arm_length, c, thrust_max, first_angle_deg=_first(configuration, 6), **kw)


def octo(arm_length, c, thrust_max, *, configuration: str = "x", **kw) -> tuple[Rotor, ...]:
    """Octo-rotor; ``configuration`` ``"x"`` (rotor 1 at -22.5 deg) or ``"plus"`` (at 0 deg)."""
    return evenly_spaced(8, arm_length, c, thrust_max, first_angle_deg=_first(configuration, 8), **kw)


def _first(configuration: str, n: int) -> float:
    if configuration == "x":
        return -180.0 / n
    if configuration == "plus":
        return 0.0
    raise PresetError(f"must be 'x' or 'plus', got {configuration!r}", "layout.configuration")


def smiley_octo(*, c: float = 0.015) -> tuple[Rotor, ...]:
    """The "smiley face" octo-rotor of Figure 2.8 (discussion point 2.6.2 b).

    The figure fixes rotor 1 at ``x = 0.2`` m, the handedness of each rotor
    (``+ - + + - - - +``), thrust limits of 0..1 N for rotors 1-7 and 0..10 N
    for rotor 8, and leaves the positions ``a, b, c, d`` open. The values
    chosen here draw the face: eyes (rotors 1, 2) at ``y = a = 0.15`` m and
    ``x = 0.2``, ``b = -0.2`` m; a mouth (rotors 3-7) on an arc of radius
    0.25 m from 210 to 330 deg; the big rotor 8 as the nose at (0, 0.05) m.
    Rotors 1-7 have ``|c| = c``; rotor 8's larger propeller is given a third
    of it (with the same ``c`` no thrusts balance the yaw torque at the
    script's 0.9 kg). A design to scrutinise, not to copy: ``nrotor layout``
    shows its small trim margin, lopsided yaw authority and the failures it
    cannot survive.
    """
    a, b = 0.15, -0.2
    c = abs(c)
    rotors = [Rotor(x=0.2, y=a, c=+c, thrust_max=1.0), Rotor(x=b, y=a, c=-c, thrust_max=1.0)]
    for k, spin in enumerate((+1, +1, -1, -1, -1)):
        angle = math.radians(210.0 + 30.0 * k)
        rotors.append(Rotor(x=0.25 * math.cos(angle), y=0.25 * math.sin(angle), c=spin * c, thrust_max=1.0))
    rotors.append(Rotor(x=0.0, y=0.05, c=+c / 3.0, thrust_max=10.0))
    return tuple(rotors)
