"""A student's file ready to fly: loaded under the watchdog, its functions checked, maybe compiled.

:func:`load_live` reads an EOM or controller file into a :class:`LiveCode` (the module, the
functions the engine calls, the declared rates and gains); running the file's top level is
guarded by the :mod:`.watchdog` (an endless loop at module level is stopped after
:data:`LOAD_LIMIT_S`). :func:`compile_live` then tries Numba on it
(:mod:`nrotor_core.exercises.compiled`): a function is compiled only when its code has no
``while`` loop and does not call itself (compiled code cannot be interrupted by the watchdog,
see there) and when the compiled results agree with plain Python; otherwise it runs as Python
and :attr:`LiveCode.how` says why.

:func:`checked_call` is the one way the engine calls a student's function: under the
watchdog, its CPU time measured, its result checked (shape, real numbers, finite); every
failure is an :class:`~.loader.ExerciseError` naming the file and line.
"""

from __future__ import annotations

import ast
import math
import time
import types
from dataclasses import dataclass, field, replace

import numpy as np

from .compiled import NumbaVariant, numba_memory
from .controller_program import ControllerProgram, load_controller, numba_controller
from .eom_check import numba_eom
from .loader import (
    ExerciseError,
    _student_frame,
    describe_exception,
    describe_inputs,
    has_function,
    load_exercise,
    require_function,
    source_name,
)  # fmt: skip
from .params import writable
from .watchdog import StudentTimeout, watchdog

__all__ = [
    "CALL_LIMIT_S",
    "KINDS",
    "LOAD_LIMIT_S",
    "LiveCode",
    "checked_call",
    "compile_live",
    "load_live",
    "uninterruptible_reason",
]  # fmt: skip

KINDS = ("eom", "controller")
#: the longest the top level of a student's file may run [s]
LOAD_LIMIT_S = 2.0
#: the longest one call of a student's function may run before the watchdog stops it [s]
CALL_LIMIT_S = 0.5
#: the same for the first call of a compiled function (Numba may compile it again for the flight's
#: argument types there, which takes seconds; a compiled function has no while loop) [s]
FIRST_CALL_LIMIT_S = 60.0
EOM_SIGNATURE = ("full_state", "thrusts", "params")


@dataclass(frozen=True, eq=False)
class LiveCode:
    """One loaded version of a student's file.

    Attributes
    ----------
    kind : "eom" or "controller"
    source : str
    module : module
    functions : dict
        ``{name: function}`` the engine calls, plain Python.
    compiled : dict
        ``{name: compiled function}`` where Numba compiled them (empty otherwise).
    architecture : str
        ``"single"``/``"cascade"`` for a controller; ``"all-in-one"``/``"blocks"`` for EOM.
    rates : dict
        A controller's declared rates ``{"RATE_HZ": hz}`` or ``{"OUTER_RATE_HZ", "INNER_RATE_HZ"}``.
    gains : dict
        A controller's ``PARAMS`` as ``{name: GainSpec}`` (the dashboard's sliders).
    how : str
        One line: "compiled with Numba" or why it runs as Python.
    """

    kind: str
    source: str
    module: types.ModuleType
    functions: dict
    architecture: str
    rates: dict = field(default_factory=dict)
    gains: dict = field(default_factory=dict)
    compiled: dict = field(default_factory=dict)
    how: str = "Python (compiling with Numba ...)"

    @property
    def is_compiled(self) -> bool:
        return bool(self.compiled)

    def calls(self) -> dict:
        """``{name: callable}`` to fly: the compiled ones where there are."""
        return {**self.functions, **self.compiled}


def load_live(kind: str, path) -> LiveCode:
    """Load ``path`` as an exercise of ``kind`` (plain Python; see :func:`compile_live`).

    Raises
    ------
    ExerciseError
        The file does not load (syntax error, exception or endless loop at its top level) or
        lacks the functions, rates or gains the lab needs (file and line in the message).
    """
    if kind not in KINDS:
        raise ExerciseError(f"the exercise kind must be one of {', '.join(KINDS)}, got {kind!r:.20}")
    try:
        with watchdog.guard("the file's top level", LOAD_LIMIT_S):
            module = load_exercise(path)
    except StudentTimeout as exc:
        line = _line_of(exc, str(path))
        raise ExerciseError(f"running the file took longer than {LOAD_LIMIT_S:g} s (an endless loop at its top "
                            "level?) and was stopped", path, line) from None  # fmt: skip
    if kind == "controller":
        program = load_controller(module)
        return LiveCode(kind, program.source, module, dict(program.functions), program.architecture,
                        dict(program.rates), dict(program.gains))  # fmt: skip
    source = source_name(module)
    if has_function(module, "state_derivative"):
        f = require_function(module, "state_derivative", EOM_SIGNATURE)
        return LiveCode(kind, source, module, {"state_derivative": f}, "all-in-one")
    if has_function(module, "translation") and has_function(module, "rotation"):
        functions = {n: require_function(module, n, EOM_SIGNATURE) for n in ("translation", "rotation")}
        return LiveCode(kind, source, module, functions, "blocks")
    raise ExerciseError("defines neither state_derivative(full_state, thrusts, params) nor translation(...) and "
                        "rotation(...) (sec. 3.1.4): start from `nrotor exercise new eom`", source)  # fmt: skip


def _line_of(exc: BaseException, filename: str):
    frame = _student_frame(exc, filename)
    return frame.lineno if frame else None


# ----------------------------------------------------------------------------- Numba
def uninterruptible_reason(module) -> str | None:
    """Why the file's code must stay Python for the watchdog to reach it, or None.

    A ``while`` loop (it might never end) or a function calling itself: compiled, neither
    could be stopped."""
    text = getattr(module, "__source_text__", None)
    if text is None:
        return None
    tree = ast.parse(text)
    for node in ast.walk(tree):
        if isinstance(node, ast.While):
            return f"it has a while loop (line {node.lineno}), which compiled code could not be stopped in"
        if isinstance(node, ast.FunctionDef):
            for inner in ast.walk(node):
                if isinstance(inner, ast.Call) and isinstance(inner.func, ast.Name) and inner.func.id == node.name:
                    return (
                        f"{node.name} calls itself (line {inner.lineno}), which compiled code could not be stopped in"
                    )
    return None


def compile_live(code: LiveCode, preset, params) -> LiveCode:
    """``code`` with its Numba-compiled functions where they compile and agree (else as it was,
    with :attr:`LiveCode.how` saying why it stays Python). ``params``: a controller's params
    (:func:`~.params.controller_params`); ignored for EOM. Slow (a second or more): call it
    outside the engine's thread."""
    why = uninterruptible_reason(code.module)
    if why:
        return replace(code, compiled={}, how=f"Python: {why}")
    try:
        if code.kind == "controller":
            variant = numba_controller(_program(code), params)
        elif code.architecture == "all-in-one":
            variant = numba_eom(code.module, preset)
        else:
            return replace(code, compiled={}, how="Python: the block-by-block EOM is flown as Python")
    except ExerciseError as err:
        return replace(code, compiled={}, how=f"Python: {err.detail}")
    return _from_variant(code, variant)


def _program(code: LiveCode) -> ControllerProgram:
    return ControllerProgram(code.source, code.module, code.architecture, code.functions, code.rates, code.gains)


def _from_variant(code: LiveCode, variant: NumbaVariant) -> LiveCode:
    if variant.compiled and variant.agrees:
        return replace(code, compiled={n: variant.functions[n] for n in code.functions},
                       how="compiled with Numba (it agrees with plain Python)")  # fmt: skip
    return replace(code, compiled={}, how=variant.message if not variant.compiled else
                   f"Python: {variant.message}")  # fmt: skip


def compiled_params(params):
    """``params`` for compiled functions (Numba compiles for writable arrays)."""
    return writable(params)


def compiled_memory(memory: dict):
    """A controller's memory for its compiled functions: a typed dict of the float entries."""
    return numba_memory({k: v for k, v in memory.items() if isinstance(v, (int, float)) and not isinstance(v, bool)})


# ----------------------------------------------------------------------------- calling
class CallStats:
    """Seconds per call of one function, judged against its loop period every :data:`WINDOW` calls.

    Wall time (``perf_counter``, a fraction of a microsecond; the thread's CPU clock is a system
    call of several microseconds here, more than the rest of the step loop): the median of a
    window is a call that the scheduler did not interrupt, so a loaded machine does not fault
    a student's code that would keep up on its own."""

    WINDOW = 50

    def __init__(self, name: str, period_s: float, what: str, first_limit_s: float = CALL_LIMIT_S):
        self.name, self.period_s, self.what = name, period_s, what
        self.first_limit_s = first_limit_s  # the watchdog's limit for the first call
        self.times: list = []
        self.last_median = 0.0
        self.calls = 0

    def add(self, cpu_s: float, source: str) -> None:
        self.calls += 1
        times = self.times
        times.append(cpu_s)
        if len(times) >= self.WINDOW:
            times.sort()
            median = times[len(times) // 2]
            times.clear()
            self.last_median = median
            if median > self.period_s:
                raise ExerciseError(f"{self.name} takes {median * 1e3:.3g} ms per call (median of "
                                    f"{self.WINDOW}), longer than its loop period of {self.period_s * 1e3:.3g} ms "
                                    f"({self.what}): the flight cannot keep up; make it faster or lower the rate",
                                    source)  # fmt: skip


def checked_call(func, name: str, args: tuple, shape: tuple, *, source: str, what: str, shown, stats: CallStats):
    """``func(*args)`` under the watchdog, as a float array of ``shape`` with finite numbers.

    ``shown()`` returns the inputs named in a message. Raises :class:`ExerciseError`."""
    c0 = time.perf_counter()
    limit = CALL_LIMIT_S if stats.calls else stats.first_limit_s
    watchdog.enter(name, limit)
    try:
        out = func(*args)
        fired = watchdog.leave()
    except StudentTimeout as exc:
        watchdog.leave()
        line = _line_of(exc, source)
        raise ExerciseError(f"{name} ran longer than {limit:g} s (an endless loop?) and was stopped by the "
                            f"watchdog" + (f" at line {line}" if line else ""), source, line) from None  # fmt: skip
    except NotImplementedError as err:
        watchdog.leave()
        line = _line_of(err, source)
        raise ExerciseError(f"{name} is not written yet: write it and delete the `raise NotImplementedError` line",
                            source, line) from None  # fmt: skip
    except Exception as err:  # noqa: BLE001 - whatever the student's code raises is reported
        watchdog.leave()
        line = _line_of(err, source)
        raise ExerciseError(f"{name} raised {describe_exception(err)}; input: {describe_inputs(shown())}", source,
                            line) from None  # fmt: skip
    if fired:
        raise ExerciseError(f"{name} ran longer than {limit:g} s and was stopped by the watchdog", source)
    stats.add(time.perf_counter() - c0, source)
    if type(out) is np.ndarray and out.dtype == np.float64 and out.shape == shape:
        arr = out
    else:
        arr = _as_result(out, name, shape, what, source, shown)
    if not math.isfinite(float(arr.sum())):
        bad = int(np.flatnonzero(~np.isfinite(arr.ravel()))[0])
        raise ExerciseError(f"{name} returned a non-finite number ({arr.ravel()[bad]}) at index {bad}: it must "
                            f"return {what}; input: {describe_inputs(shown())}", source)  # fmt: skip
    return arr


def _as_result(out, name, shape, what, source, shown) -> np.ndarray:
    if out is None:
        raise ExerciseError(f"{name} returned None (no `return`?): it must return {what}, shape {shape}", source)
    if np.iscomplexobj(out):
        raise ExerciseError(f"{name} returned complex numbers: it must return {what} (real), shape {shape}", source)
    try:
        arr = np.asarray(out, dtype=float)
    except (TypeError, ValueError):
        raise ExerciseError(f"{name} returned {type(out).__name__}, not numbers: it must return {what}, shape "
                            f"{shape}", source) from None  # fmt: skip
    if arr.shape != shape:
        raise ExerciseError(f"{name} returned shape {arr.shape}: it must return {what}, shape {shape}; input: "
                            f"{describe_inputs(shown())}", source)  # fmt: skip
    return arr
