"""Shared vehicles for the physics tests.

Every vehicle is immutable, so the fixtures are session-scoped. The presets
are read from ``presets/`` next to this folder; the other vehicles are built
here from explicit numbers so the tests know their geometry independently of
the code under test.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc

PRESETS_DIR = Path(__file__).resolve().parent.parent / "presets"
PRESET_FILES = sorted(PRESETS_DIR.glob("*.yaml"))

#: A full, non-diagonal, symmetric positive-definite inertia [kg m^2] that
#: satisfies the rigid-body triangle inequality (eigenvalues ~0.029, 0.036, 0.060).
FULL_INERTIA = np.array(
    [
        [0.030, 0.002, -0.001],
        [0.002, 0.035, 0.0015],
        [-0.001, 0.0015, 0.060],
    ]
)

#: CoG offset of the asymmetric vehicles, relative to the geometric centre [m].
COG_OFFSET = (0.03, -0.02)


def load_vehicle(filename: str) -> nc.Vehicle:
    return nc.load_preset(PRESETS_DIR / filename).vehicle


@pytest.fixture(scope="session")
def crazyflie() -> nc.Vehicle:
    """The course's Crazyflie 2.1 in x configuration (presets/crazyflie2.yaml)."""
    return load_vehicle("crazyflie2.yaml")


@pytest.fixture(scope="session")
def quad_1500g() -> nc.Vehicle:
    return load_vehicle("quad_1500g.yaml")


@pytest.fixture(scope="session")
def hexa() -> nc.Vehicle:
    """2 kg hexa-x preset, spins alternating."""
    return load_vehicle("hexa_x.yaml")


@pytest.fixture(scope="session")
def octo() -> nc.Vehicle:
    """6 kg octo-x preset, spins alternating."""
    return load_vehicle("octo_x.yaml")


@pytest.fixture(scope="session")
def asym_quad() -> nc.Vehicle:
    """1.2 kg quad-x with a full non-diagonal inertia, a CoG offset and body drag."""
    return nc.Vehicle(
        mass=1.2,
        inertia=FULL_INERTIA,
        rotors=nc.quad_x(0.25, 0.03, 8.0),
        cog_offset=COG_OFFSET,
        body_drag=(0.10, 0.15, 0.30),
    )


@pytest.fixture(scope="session")
def asym_hexa() -> nc.Vehicle:
    """2 kg hexa-x with a full non-diagonal inertia and a CoG offset (0.04, -0.03) m."""
    return nc.Vehicle(
        mass=2.0,
        inertia=1.5 * FULL_INERTIA,
        rotors=nc.hexa(0.275, 0.016, 9.0),
        cog_offset=(0.04, -0.03),
    )


@pytest.fixture(scope="session")
def smiley() -> nc.Vehicle:
    """The "smiley face" octo-rotor of Figure 2.8 at the script's 0.9 kg (discussion 2.6.2 b)."""
    return nc.Vehicle(mass=0.9, inertia=[0.02, 0.02, 0.035], rotors=nc.smiley_octo())


@pytest.fixture(scope="session", params=PRESET_FILES, ids=[p.stem for p in PRESET_FILES])
def preset_vehicle(request) -> nc.Vehicle:
    """Each preset shipped in presets/."""
    return nc.load_preset(request.param).vehicle


@pytest.fixture
def engines():
    """Engines made through this fixture are stopped after the test, whatever happens."""
    from nrotor_core.engine import Engine

    made = []

    def make(preset, **kw):
        eng = Engine(preset, **kw)
        made.append(eng)
        return eng

    yield make
    for eng in made:
        eng.stop(timeout=5.0)
