"""The course's exercises in the lab (issue 16): students write the equations of motion and a controller.

Typical use::

    from nrotor_core import exercises as ex

    ex.new_exercise("eom", "my_eom.py", "crazyflie2")          # the template, to fill in
    report = ex.check_eom("my_eom.py")                           # against eq. 2.15
    print(report.text())                                         # worst component, mistake named

    ex.new_exercise("controller", "my_controller.py", "crazyflie2")
    report = ex.check_controller("my_controller.py", "crazyflie2")   # standard steps, mismatch
    print(report.text())

The modules, bottom to top: ``loader`` (import a student's file as a fresh module, call its
functions with one-line messages), ``params`` (what ``params`` holds; a controller's declared
gains), ``diagnosis`` (the reference model in pieces and the common mistakes planted into it),
``compiled`` (a Numba variant of the student's code), ``templates`` (the files students start
from, in ``template_sources/``); the EOM check: ``eom_cases`` (the states, thrust sets and
vehicles it evaluates at), ``eom_report`` (its results, printable) and ``eom_check`` (the
comparison with eq. 2.15); the controller check: ``controller_program`` (a controller file
loaded, called at its rates, compiled), ``controller_flight`` (the closed loop around the
plant), ``controller_report`` (each flight judged, and the report) and ``controller_check``
(the flights of the check). They sit on top of the physics (``dynamics``, ``rotation``,
``trim``), ``prediction``, ``responses`` and the plant kernel; nothing below imports them.
"""

from __future__ import annotations

from .compiled import NumbaVariant, numba_memory
from .controller_check import MISMATCH_DURATION, check_controller
from .controller_flight import Flight, fly
from .controller_program import ControllerProgram, StudentController, load_controller, numba_controller
from .controller_report import MISMATCH_FACTOR, ControllerReport, MismatchCheck, StepCheck
from .diagnosis import Mistake, catalogue
from .eom_check import FUNCTION_NAMES, check_eom, numba_eom
from .eom_report import RTOL, BlockResult, EomReport, FunctionResult, Worst
from .loader import ExerciseError, load_exercise
from .params import EomParams, GainSpec, controller_params, eom_params, gain_values, read_gain_specs
from .templates import (
    CONTROLLER_ARCHITECTURES,
    EOM_VARIANTS,
    controller_template,
    default_filename,
    eom_template,
    new_exercise,
    template_text,
    write_template,
)  # fmt: skip

__all__ = [
    "CONTROLLER_ARCHITECTURES", "EOM_VARIANTS", "FUNCTION_NAMES", "MISMATCH_DURATION", "MISMATCH_FACTOR", "RTOL",
    "BlockResult", "ControllerProgram", "ControllerReport", "EomParams", "EomReport", "ExerciseError", "Flight",
    "FunctionResult", "GainSpec", "MismatchCheck", "Mistake", "NumbaVariant", "StepCheck", "StudentController",
    "Worst", "catalogue", "check_controller", "check_eom", "controller_params", "controller_template",
    "default_filename", "eom_params", "eom_template", "fly", "gain_values", "load_controller", "load_exercise",
    "new_exercise", "numba_controller", "numba_eom", "numba_memory", "read_gain_specs", "template_text",
    "write_template",
]  # fmt: skip
