"""Fly a student's controller on a preset and check it against the preset's requirements (sec. 4.3).

The controller file and how it is called: :mod:`.controller_program`; the closed loop around
the plant: :mod:`.controller_flight`; the verdicts and the report: :mod:`.controller_report`.
:func:`check_controller` flies:

* the **standard step** of each channel (:func:`nrotor_core.prediction.standard_step`: hover
  at rest, +0.5 m in x, y, z or +45 deg in yaw at 0.1 s, held 4 s), cut and measured as the
  built-in controllers' responses are (:func:`nrotor_core.responses.history_step_responses`,
  metrics of :func:`nrotor_core.metrics.normalised_metrics`) and judged against
  ``preset.requirements[channel]`` (overshoot and 2 % settling time);
* a **hover with mismatch**: the true vehicle :data:`~.controller_report.MISMATCH_FACTOR` times
  as heavy as ``params.mass`` (sec. 3.1.3's "_true" versus "_for_controller"), hovering at the
  resting reference for :data:`MISMATCH_DURATION` s; it passes when no crash happens and every
  channel's steady-state error ends within :data:`~.controller_report.MISMATCH_BAND` of its
  standard step (an integral action is needed).
"""

from __future__ import annotations

from ..config.reference import CHANNELS, EXCITATION_HOLD
from ..prediction import STEP_AT, standard_step
from ..validation import Limit
from .controller_flight import fly
from .controller_program import StudentController, load_controller, numba_controller
from .controller_report import MISMATCH_FACTOR, ControllerReport, judge_mismatch, judge_step
from .loader import ExerciseError, source_name
from .params import controller_params, gain_values, resolve, writable

#: length of the mismatch hover [s]
MISMATCH_DURATION = 8.0
#: how long a standard step may be held [s]
HOLD_LIMIT = Limit(0.0, 60.0, "s", low_open=True)


def check_controller(source, preset, *, gains: dict | None = None, hold: float = EXCITATION_HOLD,
                     channels=CHANNELS, mismatch: bool = True, numba: bool = False) -> ControllerReport:  # fmt: skip
    """Fly the controller in ``source`` on ``preset`` (see the module docstring).

    Parameters
    ----------
    source : path or module
        The student's controller file.
    preset : Preset, preset name or file
        The true vehicle, plant step, requirements; the controller's params hold
        ``preset.vehicle_for_controller``.
    gains : dict, optional
        Values for some of the file's ``PARAMS`` (e.g. a dashboard's sliders), each within its
        declared range.
    hold : float
        How long each standard step is flown after the step [s].
    channels : sequence of str
        The standard steps to fly (default all of x, y, z, yaw).
    mismatch : bool
        Also fly the hover with the heavier vehicle.
    numba : bool
        Try to compile the controller with Numba and fly the compiled one if it compiled and
        agrees with the plain-Python one.

    Returns
    -------
    ControllerReport
        Never raises for anything in the student's file (a call that fails or returns a
        wrong shape or a NaN stops the check and is its ``error``).

    Raises
    ------
    PresetError
        ``preset`` names no valid preset.
    ExerciseError
        ``gains`` names an undeclared parameter or a value outside its range, a channel is
        unknown, or ``hold`` is outside :data:`HOLD_LIMIT`.
    """
    p = resolve(preset)
    if isinstance(hold, bool) or not isinstance(hold, (int, float)) or not HOLD_LIMIT.contains(float(hold)):
        raise ExerciseError(f"hold: must be in {HOLD_LIMIT.describe()}, got {hold!r:.20}")
    for c in channels:
        if c not in CHANNELS:
            raise ExerciseError(f"channels: must be among {', '.join(CHANNELS)}, got {c!r:.20}")
    name = str(source) if not hasattr(source, "__name__") else source_name(source)
    try:
        program = load_controller(source)
    except ExerciseError as err:
        return ControllerReport(name, p.name, False, error=str(err))
    values = gain_values(program.gains, gains)
    believed = p.vehicle_for_controller
    params = controller_params(believed, values)
    variant, functions = None, None
    if numba:
        variant = numba_controller(program, params)
        if variant.compiled and variant.agrees:
            functions = variant.functions
            params = writable(params)
    runner = StudentController(program, params, p.simulation.dt, p.vehicle.n_rotors, functions=functions)
    common = {"architecture": program.architecture, "rates": runner.effective_rates, "gains": values, "numba": variant}
    steps = {}
    try:
        for c in channels:
            sp = standard_step(p, c, hold=hold)
            flight = fly(runner, sp.vehicle, sp.reference, sp.simulation, STEP_AT + hold, f"standard {c} step")
            steps[c] = judge_step(c, flight, p.requirements[c], hold)
        check = None
        if mismatch:
            sp = standard_step(p, "z", amplitude=0.0, hold=MISMATCH_DURATION - STEP_AT)
            heavy = sp.vehicle.replace(mass=MISMATCH_FACTOR * believed.mass)
            flight = fly(runner, heavy, sp.reference, sp.simulation, MISMATCH_DURATION, "mismatch hover")
            check = judge_mismatch(flight, heavy.mass, believed.mass)
    except ExerciseError as err:
        return ControllerReport(program.source, p.name, False, steps=steps, error=str(err), **common)
    passed = all(s.passed for s in steps.values()) and (check is None or check.passed)
    return ControllerReport(program.source, p.name, passed, steps=steps, mismatch=check, **common)
