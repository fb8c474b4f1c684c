"""Shared vehicles for the physics tests, and the test tiers.

Every vehicle is immutable, so the fixtures are session-scoped. The presets
are read from ``presets/`` next to this folder; the other vehicles are built
here from explicit numbers so the tests know their geometry independently of
the code under test.

Tiers (markers registered in pyproject.toml), decided per test file by
:func:`tier_of` when the tests are collected, so a new file lands in one
without being told:

* ``browser``: the file imports tests/browser.py (or playwright), or the test
  or one of its fixtures imports it inside a function: headless Chromium
  against the real dashboard server;
* ``engine``: the file is named ``test_engine*``, ``test_app*`` or
  ``test_dashboard*``, or uses tests/servers.py: the real-time engine thread,
  the dashboard server in-process;
* ``fast``: everything else (model, control, presets, estimation, CLI),
  except the few files in :data:`SLOW_FILES`, measured too costly for it
  (they go to ``engine``).

A test that carries one of these markers itself keeps it. ``python3 -m pytest
-m fast`` runs one tier; plain ``python3 -m pytest`` runs all three.
"""

from __future__ import annotations

import functools
import inspect
import re
import types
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


TIERS = ("fast", "engine", "browser")
ENGINE_FILES = ("test_engine", "test_app", "test_dashboard")  # name prefixes
#: Files (name prefixes) that would be fast by the rules but cost too much for that tier, with
#: their CPU seconds (tests and their subprocesses, warm Numba cache, 2-core development box).
SLOW_FILES = {
    "test_readme": "engine",  # ~30 s: the README's Python block and each of its commands in a subprocess
    "test_exercises": "engine",  # ~25 s: students' solutions checked on many cases, some compiled by Numba
    "test_tuning": "engine",  # ~13 s: gain suggestions searched, then flown again
    "test_discussion_points": "engine",  # ~11 s: every command of presets/README.md's table, as the README's
    "test_cli_processes": "engine",  # ~24 s: the console script and `exercise check`, a process each
}


#: an import of tests/browser.py or of playwright, anywhere in a function's source
_BROWSER_IMPORT = re.compile(r"^\s*(?:from|import)\s+(?:browser|playwright)\b", re.M)


@functools.cache
def _imports_browser(func) -> bool:
    try:
        return bool(_BROWSER_IMPORT.search(inspect.getsource(func)))
    except (OSError, TypeError):  # no source to read
        return False


def _needs_browser(item) -> bool:
    """Whether the test, or a fixture it uses (directly or not), imports the browser inside a function."""
    funcs = [getattr(item, "function", None)]
    info = getattr(item, "_fixtureinfo", None)
    if info is not None:
        funcs += [d.func for defs in info.name2fixturedefs.values() for d in defs]
    return any(f is not None and _imports_browser(f) for f in funcs)


def _uses(module: types.ModuleType, packages: set[str]) -> bool:
    """Whether ``module`` imported one of ``packages`` or a name defined in one."""
    for value in vars(module).values():
        where = value.__name__ if isinstance(value, types.ModuleType) else getattr(value, "__module__", None)
        if isinstance(where, str) and where.partition(".")[0] in packages:
            return True
    return False


def tier_of(path: Path, module: types.ModuleType | None = None) -> str:
    """The tier of every test in the test file at ``path`` (see the module docstring)."""
    if module is not None and _uses(module, {"browser", "playwright"}):
        return "browser"
    if path.name.startswith(ENGINE_FILES) or (module is not None and _uses(module, {"servers"})):
        return "engine"
    return next((tier for prefix, tier in SLOW_FILES.items() if path.name.startswith(prefix)), "fast")


@pytest.hookimpl(tryfirst=True)  # before -m deselects by marker
def pytest_collection_modifyitems(items):
    tiers: dict[Path, str] = {}
    for item in items:
        if any(item.get_closest_marker(t) for t in TIERS):
            continue
        if item.path not in tiers:
            tiers[item.path] = tier_of(item.path, getattr(item, "module", None))
        item.add_marker("browser" if _needs_browser(item) else tiers[item.path])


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
