"""A Numba-compiled variant of a student's function, where the code happens to allow it.

:func:`try_njit` compiles a function with ``numba.njit`` (nopython mode, not cached: nothing
is written next to the student's file) by calling it once on sample arguments, and compares
the compiled result with the plain-Python one. What it reports is a :class:`NumbaVariant`:
whether it compiled, whether it agrees, the one-line reason when it did not, and the
compiled function. The student's code is the same in both: ``params`` is a named tuple
(``params.mass`` reads the same), and a controller's ``memory`` is a ``numba.typed.Dict``
of ``str -> float`` (:func:`numba_memory`) that behaves like a ``dict`` of floats.

The engine's use of a compiled student function (inside the real-time loop) comes later;
this is the interface it will call.
"""

from __future__ import annotations

import re
import types
from dataclasses import dataclass, field

import numba
import numpy as np
from numba import types as nb_types
from numba.typed import Dict as TypedDict

from ..errors import escape_text
from .loader import describe_exception

#: relative agreement asked of the compiled function with the plain-Python one
AGREEMENT_RTOL = 1e-9


@dataclass(frozen=True)
class NumbaVariant:
    """Whether a student's function(s) compiled with Numba, and the compiled functions.

    Attributes
    ----------
    names : tuple of str
        The functions compiled.
    compiled : bool
        Every one of them compiled (and ran on the sample inputs).
    agrees : bool or None
        The compiled results equal the plain-Python ones at the sample inputs (to
        :data:`AGREEMENT_RTOL`); None when it did not compile.
    message : str
        One line: what compiled, or why not (Numba's first reason and the line).
    functions : dict
        ``{name: compiled dispatcher}`` (empty when it did not compile).
    """

    names: tuple
    compiled: bool
    agrees: bool | None
    message: str
    functions: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"names": list(self.names), "compiled": self.compiled, "agrees": self.agrees, "message": self.message}


def numba_memory(values: dict | None = None):
    """An empty (or filled) ``numba.typed.Dict`` of ``str -> float64``: a controller's memory in Numba."""
    d = TypedDict.empty(key_type=nb_types.unicode_type, value_type=nb_types.float64)
    for k, v in (values or {}).items():
        d[k] = float(v)
    return d


_LOCATION = re.compile(r'File "([^"]+)", line (\d+)')
_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")


def numba_reason(err: BaseException, source: str | None = None) -> str:
    """Numba's reason for not compiling, on one line, with the line of the student's file."""
    text = _ANSI.sub("", str(err))
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    skip = ("Failed in ", "During: ", "File ", "^", "- Resolution failure", "Internal error", "Rewrite",
            "Resolution failure", "This error may have been caused", "For more information", "Documentation")  # fmt: skip
    reason = None
    for i, ln in enumerate(lines):
        if ln.startswith(skip) or ln.startswith(">"):
            continue
        reason = ln
        if ln.endswith("found for signature:") and i + 1 < len(lines):
            reason = f"{ln} {lines[i + 1]}"
        break
    reason = reason or (lines[0] if lines else type(err).__name__)
    where = ""
    for path, line in _LOCATION.findall(text):
        if source is None or path == source:
            where = f" (line {line})"
            break
    return escape_text(f"{reason[:240]}{where}")


def jit_module_functions(module) -> dict:
    """``{name: numba dispatcher}`` for every function defined in ``module``'s own file.

    Each function is rebuilt on one shared copy of the module's globals in which the
    module's functions are the compiled ones, so a function that calls a helper of the same
    file (``allocate``, ``body_rates``, ``translation``...) calls the compiled helper.
    Dispatchers compile on their first call.
    """
    shared = dict(vars(module))
    own = {n: f for n, f in vars(module).items()
           if isinstance(f, types.FunctionType) and f.__module__ == module.__name__}  # fmt: skip
    for name, f in own.items():
        clone = types.FunctionType(f.__code__, shared, f.__name__, f.__defaults__, f.__closure__)
        shared[name] = numba.njit(clone)
    return {n: shared[n] for n in own}


def try_njit(module, names, run, source: str | None = None) -> NumbaVariant:
    """Compile the functions ``names`` of ``module`` with ``numba.njit`` and run them.

    ``run(functions, compiled) -> list of arrays`` calls the functions given (``{name:
    callable}``) on the sample inputs, the same call for the plain-Python and the compiled
    functions (``compiled`` says which, e.g. to pass a :func:`numba_memory`), each with fresh
    inputs; the results are compared to :data:`AGREEMENT_RTOL`.
    """
    names = tuple(names)
    python = {n: getattr(module, n) for n in names}
    try:
        jitted = jit_module_functions(module)
        compiled = {n: jitted[n] if n in jitted else numba.njit(python[n]) for n in names}
    except Exception as err:  # noqa: BLE001 - Numba's errors have no common base worth naming
        return NumbaVariant(names, False, None, f"numba.njit refused it: {describe_exception(err)}")
    try:
        fast = run(compiled, True)
    except Exception as err:  # noqa: BLE001 - a typing error, an unsupported feature, a runtime error
        return NumbaVariant(names, False, None, "does not compile with Numba, so it runs in plain Python: "
                                                f"{numba_reason(err, source)}")  # fmt: skip
    try:
        slow = run(python, False)
    except Exception as err:  # noqa: BLE001 - reported, not raised
        return NumbaVariant(names, True, None, f"compiled, but the plain-Python call failed: {describe_exception(err)}",
                            compiled)  # fmt: skip
    agrees = all(np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float), rtol=AGREEMENT_RTOL,
                             atol=AGREEMENT_RTOL * max(1.0, float(np.max(np.abs(b))) if np.size(b) else 1.0))
                 for a, b in zip(fast, slow, strict=True))  # fmt: skip
    message = f"{', '.join(names)} compiled with Numba" + (
        " and agrees with the plain-Python run" if agrees else ", but its results differ from the plain-Python run"
    )
    return NumbaVariant(names, True, agrees, message, compiled)
