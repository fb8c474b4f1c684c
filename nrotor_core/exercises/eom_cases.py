"""The states, thrust sets and vehicles an EOM check evaluates a student's functions at.

:func:`check_vehicles` are the vehicles every check uses (a symmetric quad-rotor, a quad-rotor
with a CoG offset and a full inertia matrix, an asymmetric 5-rotor vehicle with a full inertia
under g = 3.71 m/s^2); :func:`make_cases` draws :data:`FAMILY_COUNTS` states and thrust sets
per vehicle from a fixed seed, in the families of :data:`FAMILIES` (hover, level, yawed, tilted
and spinning; pitch within +-:data:`MAX_PITCH`: eq. 2.15 is singular at +-90 deg).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config.vehicle import Rotor, Vehicle
from ..trim import equilibrium_thrusts
from .params import EomParams, eom_params

#: states and thrust sets per vehicle, by family
FAMILY_COUNTS = {"hover": 1, "level": 40, "yawed": 40, "tilted": 119, "spinning": 200}
N_CASES_PER_VEHICLE = sum(FAMILY_COUNTS.values())
FAMILIES = {
    "hover": "level at rest with the thrusts of eq. 4.1 (every acceleration is zero, sec. 4.1)",
    "level": "level (psi = 0), not turning, any thrusts",
    "yawed": "yawed only (roll = pitch = 0), not turning",
    "tilted": "any attitude (|pitch| <= 80 deg), not turning (psi_dot = 0)",
    "spinning": "any attitude and Euler-angle rates up to 10 rad/s",
}
MAX_PITCH = math.radians(80.0)
MAX_RATE = 10.0
SEED = 20160314


def _vehicle(mass, inertia, rotors, *, gravity=9.81, cog=(0.0, 0.0)) -> Vehicle:
    return Vehicle(mass=mass, inertia=inertia, gravity=gravity, cog_offset=cog,
                   rotors=tuple(Rotor(x=x, y=y, c=c, thrust_max=fmax) for x, y, c, fmax in rotors))  # fmt: skip


def check_vehicles() -> list[tuple[str, str, Vehicle]]:
    """The vehicles every EOM check uses: ``(name, what it tests, Vehicle)``, numbers given here."""
    a = 0.1
    quad = [(a, -a, -0.01, 4.0), (-a, -a, 0.01, 4.0), (-a, a, -0.01, 4.0), (a, a, 0.01, 4.0)]
    b = 0.15
    quad_big = [(b, -b, -0.012, 6.0), (-b, -b, 0.012, 6.0), (-b, b, -0.012, 6.0), (b, b, 0.012, 6.0)]
    penta = [(0.25, 0.02, 0.015, 5.0), (0.05, 0.22, -0.011, 4.0), (-0.2, 0.12, 0.02, 6.0),
             (-0.17, -0.16, -0.008, 5.0), (0.09, -0.24, 0.005, 3.0)]  # fmt: skip
    return [
        ("quad_x", "symmetric quad-rotor in x, diagonal inertia", _vehicle(0.5, [2.5e-3, 2.5e-3, 4.5e-3], quad)),
        ("quad_cog_full", "quad-rotor with its CoG 14 mm off centre and a full inertia matrix",
         _vehicle(0.8, [[6e-3, 4e-4, -3e-4], [4e-4, 7e-3, 2.5e-4], [-3e-4, 2.5e-4, 1.2e-2]], quad_big,
                  cog=(0.012, -0.008))),
        ("penta_asym", "asymmetric 5-rotor vehicle, full inertia, CoG offset, g = 3.71 m/s^2",
         _vehicle(1.2, [[0.021, -0.0015, 0.001], [-0.0015, 0.026, -0.002], [0.001, -0.002, 0.04]], penta,
                  gravity=3.71, cog=(-0.02, 0.015))),
    ]  # fmt: skip


@dataclass(frozen=True, eq=False)
class Case:
    """One state and thrust set on one vehicle."""

    vehicle: str
    family: str
    state: np.ndarray
    thrusts: np.ndarray
    params: EomParams


def make_cases(vehicles, seed: int = SEED) -> list[Case]:
    """:data:`FAMILY_COUNTS` cases per vehicle (``(name, description, Vehicle)``), from a fixed seed."""
    rng = np.random.default_rng(seed)
    cases = []
    for name, _what, veh in vehicles:
        veh = veh.replace(body_drag=(0.0, 0.0, 0.0))
        params = eom_params(veh)
        for family, count in FAMILY_COUNTS.items():
            for _ in range(count):
                s = np.zeros(12)
                s[0:3] = rng.uniform(-5.0, 5.0, 3)
                s[3:6] = rng.uniform(-3.0, 3.0, 3)
                if family == "hover":
                    s[3:6] = 0.0
                    f = equilibrium_thrusts(veh)
                else:
                    f = rng.uniform(veh.thrust_min, veh.thrust_max)
                if family == "yawed":
                    s[8] = rng.uniform(-math.pi, math.pi)
                elif family in ("tilted", "spinning"):
                    s[6:9] = rng.uniform(-math.pi, math.pi), rng.uniform(-MAX_PITCH, MAX_PITCH), rng.uniform(
                        -math.pi, math.pi)  # fmt: skip
                if family == "spinning":
                    s[9:12] = rng.uniform(-MAX_RATE, MAX_RATE, 3)
                cases.append(Case(name, family, s, np.asarray(f, dtype=float), params))
    return cases


__all__ = ["FAMILIES", "FAMILY_COUNTS", "N_CASES_PER_VEHICLE", "Case", "check_vehicles", "make_cases"]
