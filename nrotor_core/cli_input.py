"""How ``nrotor``'s commands read what they are given: PRESET, and the numbers of their options.

``PRESET`` is resolved by :func:`nrotor_core.userpresets.resolve_preset`: a file, or the name of a
shipped or saved preset; a number given on the command line is checked against :data:`ARGUMENT`.
"""

from __future__ import annotations

from . import presets
from .userpresets import resolve_preset
from .validation import Limit

#: what a number given on the command line may be: finite, and small enough that the equations it
#: enters stay finite (an angle of 1e308 rad prints as inf deg, a thrust of 1e308 N overflows eq. 2.15)
ARGUMENT = Limit(-1e6, 1e6, "")


def _load(args, **kwargs):
    """The preset named on the command line (a file, or a shipped or saved preset's name)."""
    return presets.load_preset(resolve_preset(args.preset), **kwargs)
