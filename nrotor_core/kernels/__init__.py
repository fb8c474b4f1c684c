"""Numba kernels: the hot loops, plain functions over plain arrays.

Nothing here knows about Python objects; the wrappers in the modules above
validate inputs once and pack vehicles into the arrays described in
:mod:`nrotor_core.kernels.plant`.
"""

from .. import _numba_setup  # noqa: F401  (must run before any @njit(cache=True))
