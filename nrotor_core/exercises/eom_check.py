"""Check a student's equations of motion against the reference model (exercise 1, sec. 3.1.3-3.1.4).

:func:`check_eom` compares the functions of a student's file with
:func:`nrotor_core.dynamics.state_derivative` (eq. 2.15, the thrusts taken as the produced
forces, no body drag, as in the script's template) at :data:`N_CASES_PER_VEHICLE` states and
thrust sets per vehicle: hover (level at rest with the thrusts of eq. 4.1, where every
acceleration is zero), level, yawed, tilted and spinning states (pitch within +-80 deg: eq.
2.15 is singular at +-90 deg), on a symmetric quad-rotor, a quad-rotor with a CoG offset and a
full inertia matrix, an asymmetric 5-rotor vehicle with a full inertia under g = 3.71 m/s^2,
and the preset's vehicle if one is named. A function passes when every component agrees to
:data:`RTOL` relative to the size of the terms of its equation.

The functions checked are those the file defines, of (all optional, but at least
``state_derivative`` or both ``translation`` and ``rotation``):

========================================  ====================================================
``state_derivative(full_state, thrusts,   the all-in-one block (Figure 3.16-3.17): (12,)
params)``                                 ``[p_dot, p_ddot, psi_dot, psi_ddot]``, eq. 2.15
``translation(full_state, thrusts,        (3,) ``p_ddot``, eq. 2.5 without drag (eq. 2.15a)
params)``
``rotation(full_state, thrusts, params)`` (3,) ``psi_ddot``, eq. 2.14 with eq. 2.8 (2.15b, c)
``body_torques(thrusts, params)``         (3,) ``tau^(B)`` of eq. 2.8 (Figure 3.20)
``body_rates_derivative(omega, thrusts,   (3,) ``omega_dot``, eq. 3.2
params)``
``rotation_matrix(psi)``                  (3, 3) ``(I)R(B)``, eq. 2.3
``euler_rate_matrix(psi)``                (3, 3) ``T(psi)``, eq. 2.11
``euler_rate_matrix_inv(psi)``            (3, 3) ``T^-1(psi)``, eq. 2.13
``euler_rate_matrix_dot(psi, psi_dot)``   (3, 3) ``T_dot``, eq. A.6
========================================  ====================================================

A block that disagrees is reported with its worst component, case and values, and with the
mistake(s) that reproduce it exactly (:mod:`nrotor_core.exercises.diagnosis`), or, when none
does, with the kinds of case it fails on.

The states, thrust sets and vehicles are :mod:`.eom_cases`'s; the report's classes are
:mod:`.eom_report`'s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics import STATE_NAMES, body_torques
from ..dynamics import state_derivative as reference_state_derivative
from ..validation import Limit
from .compiled import NumbaVariant, try_njit
from .diagnosis import PIPELINES, Mistake, Pieces, recognise, relative_errors
from .eom_cases import FAMILIES, FAMILY_COUNTS, N_CASES_PER_VEHICLE, Case, check_vehicles, make_cases
from .eom_report import RTOL, BlockResult, EomReport, FunctionResult, Worst
from .loader import ExerciseError, call_checked, has_function, load_exercise, require_function, source_name
from .params import resolve, writable

#: the tolerances a check may be asked for
RTOL_LIMIT = Limit(0.0, 1e-3, "", low_open=True)


_STATE_DOT_NAMES = tuple(f"full_state_dot[{i}] (d {n}/dt)" for i, n in enumerate(STATE_NAMES))
_FULL_ORDER = "[p_dot, p_ddot, psi_dot, psi_ddot] (sec. 3.1.2)"


@dataclass(frozen=True)
class _Block:
    name: str
    columns: slice
    components: tuple
    pipeline: str | None
    equation: str


@dataclass(frozen=True)
class _Function:
    name: str
    params: tuple
    shape: tuple
    what: str
    blocks: tuple


def _names(prefix, n=3):
    return tuple(f"{prefix}[{i}]" for i in range(n))


def _matrix_names(prefix):
    return tuple(f"{prefix}[{i}, {j}]" for i in range(3) for j in range(3))


FUNCTIONS = (
    _Function("state_derivative", ("full_state", "thrusts", "params"), (12,), f"12 numbers {_FULL_ORDER}", (
        _Block("p_dot", slice(0, 3), _STATE_DOT_NAMES[0:3], None, "d/dt p, eq. A.2a"),
        _Block("p_ddot", slice(3, 6), _STATE_DOT_NAMES[3:6], "translation", "eq. 2.15a"),
        _Block("psi_dot", slice(6, 9), _STATE_DOT_NAMES[6:9], None, "d/dt psi, eq. A.2c"),
        _Block("psi_ddot", slice(9, 12), _STATE_DOT_NAMES[9:12], "rotation", "eq. 2.15b, c"))),
    _Function("translation", ("full_state", "thrusts", "params"), (3,), "p_ddot, 3 numbers",
              (_Block("p_ddot", slice(0, 3), _names("p_ddot"), "translation", "eq. 2.5 without drag"),)),
    _Function("rotation", ("full_state", "thrusts", "params"), (3,), "psi_ddot, 3 numbers",
              (_Block("psi_ddot", slice(0, 3), _names("psi_ddot"), "rotation", "eq. 2.14 with eq. 2.8"),)),
    _Function("body_torques", ("thrusts", "params"), (3,), "tau = [tau_x, tau_y, tau_z]",
              (_Block("tau", slice(0, 3), _names("tau"), "torques", "eq. 2.8, Figure 3.20"),)),
    _Function("body_rates_derivative", ("omega", "thrusts", "params"), (3,), "omega_dot, 3 numbers",
              (_Block("omega_dot", slice(0, 3), _names("omega_dot"), "body_rates_derivative", "eq. 3.2"),)),
    _Function("rotation_matrix", ("psi",), (3, 3), "the 3x3 matrix (I)R(B)",
              (_Block("R", slice(0, 9), _matrix_names("R"), "rotation_matrix", "eq. 2.3"),)),
    _Function("euler_rate_matrix", ("psi",), (3, 3), "the 3x3 matrix T(psi)",
              (_Block("T", slice(0, 9), _matrix_names("T"), "t_matrix", "eq. 2.11"),)),
    _Function("euler_rate_matrix_inv", ("psi",), (3, 3), "the 3x3 matrix T^-1(psi)",
              (_Block("T_inv", slice(0, 9), _matrix_names("T_inv"), "t_inverse", "eq. 2.13"),)),
    _Function("euler_rate_matrix_dot", ("psi", "psi_dot"), (3, 3), "the 3x3 matrix T_dot(psi, psi_dot)",
              (_Block("T_dot", slice(0, 9), _matrix_names("T_dot"), "t_derivative", "eq. A.6"),)),
)  # fmt: skip
FUNCTION_NAMES = tuple(f.name for f in FUNCTIONS)


def _arguments(fn: _Function, case: Case, omega: np.ndarray) -> tuple[tuple, dict]:
    s = case.state
    by_name = {"full_state": s, "thrusts": case.thrusts, "params": case.params, "omega": omega,
               "psi": s[6:9], "psi_dot": s[9:12]}  # fmt: skip
    args = tuple(by_name[p] for p in fn.params)
    shown = {p: by_name[p] for p in fn.params if p != "params"}
    return args, shown


def _expected(cases, vehicles: dict, pieces: Pieces) -> dict:
    """The reference for each function (K, d): eq. 2.15 from nrotor_core.dynamics, the matrices
    from nrotor_core.rotation (through the pieces), eq. 3.2 from the pieces."""
    full = np.array([reference_state_derivative(vehicles[c.vehicle], c.state, c.thrusts) for c in cases])
    ok = {}
    return {
        "state_derivative": full,
        "translation": full[:, 3:6],
        "rotation": full[:, 9:12],
        "body_torques": np.array([body_torques(vehicles[c.vehicle], c.thrusts) for c in cases]),
        "body_rates_derivative": PIPELINES["body_rates_derivative"].evaluate(pieces, ok)[0],
        "rotation_matrix": pieces.R.reshape(len(cases), 9),
        "euler_rate_matrix": pieces.T.reshape(len(cases), 9),
        "euler_rate_matrix_inv": pieces.T_inv.reshape(len(cases), 9),
        "euler_rate_matrix_dot": pieces.T_dot.reshape(len(cases), 9),
    }


def _kinematic_scale(expected_block) -> np.ndarray:
    return np.max(np.abs(expected_block), axis=1)


def _order_mistakes(fn: _Function, block: _Block, got_block, expected, cases, rtol) -> tuple:
    """A block that is another block of the output, the zero vector or a piece of the state."""
    states = np.array([c.state for c in cases])
    candidates = {}
    if fn.name == "state_derivative":
        for other in fn.blocks:
            if other.name != block.name:
                candidates[f"order.{block.name}_is_{other.name}"] = (
                    expected[:, other.columns],
                    f"full_state_dot[{block.columns.start}:{block.columns.stop}] holds {other.name}: the order is "
                    f"{_FULL_ORDER}")  # fmt: skip
        for name, cols in (("p", slice(0, 3)), ("psi", slice(6, 9))):
            candidates[f"order.{block.name}_is_{name}"] = (
                states[:, cols],
                f"full_state_dot[{block.columns.start}:{block.columns.stop}] holds {name} itself: it is the "
                f"derivative of the state, {_FULL_ORDER}")  # fmt: skip
    candidates[f"zero.{block.name}"] = (
        np.zeros_like(got_block),
        f"{block.name} is zero: it is not computed yet ({block.equation})",
    )
    scale = np.maximum(_kinematic_scale(expected[:, block.columns]), 1.0)
    for key, (value, text) in candidates.items():
        if np.all(relative_errors(got_block, value, scale) <= rtol):
            return ((Mistake(key, block.name, text),),)
    return ()


def _hints(fail_cases: np.ndarray, cases, descriptions: dict) -> tuple[dict, tuple]:
    families = [f for f in FAMILY_COUNTS if any(fail_cases[k] for k, c in enumerate(cases) if c.family == f)]
    vehicles = list(dict.fromkeys(c.vehicle for k, c in enumerate(cases) if fail_cases[k]))
    all_vehicles = list(dict.fromkeys(c.vehicle for c in cases))
    hints = []
    if "hover" in families:
        hints.append("it is wrong even at hover (level, at rest, thrusts of eq. 4.1), where every acceleration "
                     "is zero (sec. 4.1): look at gravity, the total thrust and the torques first")  # fmt: skip
    elif "level" in families:
        hints.append("it is wrong at level attitude without rotation: look at the thrust and torque terms "
                     "(eq. 2.4, 2.8), not at the rotation matrices")  # fmt: skip
    elif "yawed" in families or "tilted" in families:
        hints.append(
            "right at level attitude, wrong when "
            + ("yawed" if "yawed" in families else "tilted")
            + ": look at how the attitude enters, (I)R(B) of eq. 2.3 and T(psi) of eq. 2.11, 2.13"
        )
    elif families == ["spinning"]:
        hints.append("right while the vehicle does not turn, wrong when it does: look at the rate terms, "
                     "omega x J omega (eq. 2.8) and T_dot(psi, psi_dot) psi_dot (eq. 2.14, A.6)")  # fmt: skip
    if vehicles and len(vehicles) < len(all_vehicles):
        hints.append(
            "wrong only on "
            + "; ".join(f"{v} ({descriptions.get(v, '')})" for v in vehicles)
            + ": what is special about it?"
        )
    return {"families": families, "vehicles": vehicles}, tuple(hints)


def _check_function(fn: _Function, func, source, cases, pieces, expected, descriptions, rtol) -> FunctionResult:
    K = len(cases)
    d = int(np.prod(fn.shape))
    got = np.empty((K, d))
    for k, case in enumerate(cases):
        args, shown = _arguments(fn, case, pieces.omega[k])
        try:
            got[k] = call_checked(func, fn.name, args, fn.shape, source=source, shown=shown, what=fn.what).ravel()
        except ExerciseError as err:
            return FunctionResult(fn.name, False, error=str(err))
    blocks = []
    for block in fn.blocks:
        exp = expected[:, block.columns]
        mine = got[:, block.columns]
        pipeline = PIPELINES.get(block.pipeline)
        scale = _kinematic_scale(exp) if pipeline is None else pipeline.evaluate(pieces, {})[1]
        err = relative_errors(mine, exp, scale)
        max_err = float(np.max(err))
        if max_err <= rtol:
            blocks.append(BlockResult(block.name, block.equation, True, max_err))
            continue
        k, j = np.unravel_index(int(np.argmax(err)), err.shape)
        _args, shown = _arguments(fn, cases[k], pieces.omega[k])
        inputs = ", ".join(f"{n} = [{', '.join(f'{v:.6g}' for v in np.ravel(a))}]" for n, a in shown.items())
        worst = Worst(block.components[j], int(k), cases[k].vehicle, cases[k].family, inputs, float(exp[k, j]),
                      float(mine[k, j]), float(err[k, j]))  # fmt: skip
        mistakes = _order_mistakes(fn, block, mine, expected, cases, rtol)
        if not mistakes and block.pipeline is not None:
            mistakes = tuple(recognise(mine, pieces, PIPELINES[block.pipeline], rtol))
        failing, hints = _hints(np.any(err > rtol, axis=1), cases, descriptions)
        blocks.append(BlockResult(block.name, block.equation, False, max_err, worst, mistakes, failing,
                                  () if mistakes else hints))  # fmt: skip
    return FunctionResult(fn.name, all(b.passed for b in blocks), tuple(blocks))


def _functions_present(module) -> list[_Function]:
    present = [fn for fn in FUNCTIONS if has_function(module, fn.name)]
    names = {fn.name for fn in present}
    if "state_derivative" not in names and not {"translation", "rotation"} <= names:
        raise ExerciseError("defines neither state_derivative(full_state, thrusts, params) (the all-in-one block, "
                            "sec. 3.1.3) nor translation(...) and rotation(...) (block by block, sec. 3.1.4): "
                            "start from `nrotor exercise new eom`", source_name(module))  # fmt: skip
    for fn in present:
        require_function(module, fn.name, fn.params)
    return present


def _setup(preset):
    vehicles = check_vehicles()
    if preset is not None:
        p = resolve(preset)
        vehicles.insert(0, (f"preset {p.name}", "the preset's vehicle", p.vehicle))
    return vehicles


def check_eom(source, preset=None, *, rtol: float = RTOL) -> EomReport:
    """Check the equations of motion in ``source`` against eq. 2.15 (see the module docstring).

    Parameters
    ----------
    source : path or module
        The student's file (loaded fresh, :func:`~nrotor_core.exercises.loader.load_exercise`)
        or a module already loaded.
    preset : Preset, preset name or file, optional
        Its (true) vehicle is checked as well, without body drag.
    rtol : float
        Relative tolerance (default :data:`RTOL`).

    Returns
    -------
    EomReport
        Never raises for anything in the student's file: a file that does not load or a
        function that raises is reported in it.

    Raises
    ------
    PresetError
        ``preset`` names no preset or is invalid.
    ExerciseError
        ``rtol`` is outside :data:`RTOL_LIMIT`.
    """
    if isinstance(rtol, bool) or not isinstance(rtol, (int, float)) or not RTOL_LIMIT.contains(float(rtol)):
        raise ExerciseError(f"rtol: must be in {RTOL_LIMIT.describe()}, got {rtol!r:.20}")
    vehicles = _setup(preset)
    name = str(source) if not hasattr(source, "__name__") else source_name(source)
    try:
        module = load_exercise(source)
        present = _functions_present(module)
    except ExerciseError as err:
        return EomReport(name, False, error=str(err))
    cases = make_cases(vehicles)
    by_name = {n: v.replace(body_drag=(0.0, 0.0, 0.0)) for n, _d, v in vehicles}
    pieces = Pieces.build([c.state for c in cases], [c.thrusts for c in cases], [c.params for c in cases])
    expected = _expected(cases, by_name, pieces)
    descriptions = {n: d for n, d, _v in vehicles}
    src = source_name(module)
    results = tuple(_check_function(fn, getattr(module, fn.name), src, cases, pieces, expected[fn.name],
                                    descriptions, rtol) for fn in present)  # fmt: skip
    return EomReport(src, all(r.passed for r in results), results, len(cases),
                     tuple((n, d) for n, d, _v in vehicles), rtol)  # fmt: skip


def numba_eom(source, preset=None) -> NumbaVariant:
    """Try to compile the file's ``state_derivative`` with Numba (see :mod:`~nrotor_core.exercises.compiled`).

    It is called with the same ``(full_state, thrusts, params)`` as in plain Python
    (``params`` an :class:`~nrotor_core.exercises.params.EomParams`) on a few cases of the
    check, and its results compared with the plain-Python ones.

    Raises
    ------
    ExerciseError
        The file does not load or has no ``state_derivative`` of the right signature.
    """
    module = load_exercise(source)
    require_function(module, "state_derivative", ("full_state", "thrusts", "params"))
    cases = [c for c in make_cases(_setup(preset)) if c.family == "spinning"][::97]

    def run(functions, _compiled):
        f = functions["state_derivative"]
        return [np.asarray(f(c.state.copy(), c.thrusts.copy(), writable(c.params)), dtype=float) for c in cases]

    return try_njit(module, ("state_derivative",), run, source_name(module))


# the cases' and the report's public names are imported from eom_cases and eom_report, and still offered here
__all__ = ["FAMILIES", "FUNCTION_NAMES", "N_CASES_PER_VEHICLE", "RTOL", "BlockResult", "Case", "EomReport",
           "FunctionResult", "Worst", "check_eom", "check_vehicles", "make_cases", "numba_eom"]  # fmt: skip
