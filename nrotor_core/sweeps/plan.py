"""What a sweep flies: field paths, their values, the test, and each flight's preset.

A **vary key** is a field path of the preset format (:mod:`nrotor_core.changes`): names
joined by dots, ``[i]`` for the element at list position ``i`` (from 0, as in every
message: ``vehicle.rotors[2].efficiency`` is rotor 3's), e.g. ``vehicle.mass``,
``controller.pid.position.x.kp``, ``controller.lqr.z.R``, ``estimation.seed``. Each
flight's values become one change in the change language (an element update for
``[i]``: ``{"vehicle": {"rotors": {2: {"efficiency": 0.5}}}}``), merged into the preset
and validated exactly as a preset file is. With ``controller.model`` empty the controller
believes the true vehicle, so ``vehicle.mass`` changes what both fly and believe; pin the
model in the preset to study a mismatch.

The key :data:`FAIL_ROTOR` takes rotor numbers **from 1** (as people count rotors) or
``None``: that rotor of the true vehicle fails (efficiency 0) and the controller does not
know (:func:`nrotor_core.changes.rotor_efficiency_change`, applied after the other keys).

The **tests** (:data:`TESTS`): ``step-x``, ``step-y``, ``step-z``, ``step-yaw`` (the
standard step of :func:`nrotor_core.prediction.standard_step`: hover at rest at the
resting reference, then that channel steps), ``hover`` (the same hover with no step:
for mismatches and failures), ``preset`` (the preset's own reference and initial state,
no scenario) and ``scenario`` (the preset's own reference and its scenario events).

:func:`plan_sweep` checks everything before any flight runs: each path, each value on its
own (a refused one raises :class:`~nrotor_core.errors.PresetError` naming the field and
its allowed range), the test, the metrics and the number of flights. A *combination* of
values that are each valid can still be refused (too heavy for its thrust): that flight
is a row whose ``error`` says why, not an error of the sweep.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace

import numpy as np

from ..changes import apply_change, check_scenario_chain, merge_change, rotor_efficiency_change
from ..config.reference import EXCITATION_HOLD
from ..config.simulation import LIMITS
from ..errors import NRotorError, PresetError
from ..prediction import STEP_AT, standard_step
from ..preset import Preset, build_preset
from ..validation import check_number
from .metrics import METRICS

__all__ = ["FAIL_ROTOR", "MAX_FLIGHTS", "TESTS", "SweepError", "SweepPlan", "Uniform", "field_change",
           "parse_path", "plan_sweep"]  # fmt: skip

#: the vary key of a rotor failure unknown to the controller (rotor numbers from 1, or None)
FAIL_ROTOR = "fail_rotor"
#: a grid larger than this many flights needs ``max_flights=None`` (the CLI's ``--yes``)
MAX_FLIGHTS = 10_000_000
#: test name -> what it flies (module notes)
TESTS = {
    "step-x": "the standard step of x (prediction.standard_step)",
    "step-y": "the standard step of y",
    "step-z": "the standard step of z",
    "step-yaw": "the standard step of yaw",
    "hover": "hover at rest at the resting reference, no step",
    "preset": "the preset's own reference and initial state, no scenario",
    "scenario": "the preset's own reference and its scenario events",
}
#: fields the step and hover tests set themselves (varying them would change nothing)
_SET_BY_STEP = ("reference", "scenario", "simulation.duration", "simulation.initial_state", "simulation.start",
                "simulation.record_every")  # fmt: skip
_NEVER = ("name", "description", "version", "scenario")
_NAME = r"[A-Za-z_][A-Za-z0-9_]*"
_PATH = re.compile(rf"{_NAME}(?:\.{_NAME}|\[\d+\])*")
_TOKEN = re.compile(rf"\.?({_NAME})|\[(\d+)\]")


class SweepError(NRotorError, ValueError):
    """A sweep that cannot be run as asked (too many flights, no Dask, a bad cluster address)."""


@dataclass(frozen=True)
class Uniform:
    """A continuous range ``[low, high]`` for a random sample (``sample=N``): each flight
    draws its value uniformly from it. A grid needs a list of values instead."""

    low: float
    high: float

    def __post_init__(self):
        for name in ("low", "high"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise PresetError(f"must be a finite number, got {v!r}", f"Uniform.{name}")
        if not self.low < self.high:
            raise PresetError(f"is empty: low ({self.low:g}) must be below high ({self.high:g})", "Uniform")


def parse_path(path: str) -> tuple:
    """The parts of a field path: names (str) and list positions (int), e.g.
    ``"vehicle.rotors[2].efficiency"`` -> ``("vehicle", "rotors", 2, "efficiency")``."""
    if not isinstance(path, str) or not _PATH.fullmatch(path):
        raise PresetError(f"{path!r} is not a field path: names joined by dots, [i] for a list element (e.g. "
                          "vehicle.mass, controller.pid.position.x.kp, vehicle.rotors[2].efficiency)", "vary")  # fmt: skip
    return tuple(name if name else int(index) for name, index in _TOKEN.findall(path))


def field_change(path: str, value) -> dict:
    """The change (preset format, :mod:`nrotor_core.changes`) that sets ``path`` to ``value``."""
    change = value
    for part in reversed(parse_path(path)):
        change = {part: change}
    return change


def _plain(value):
    """``value`` as plain data (a NumPy scalar becomes a Python one)."""
    return value.item() if isinstance(value, np.generic) else value


@dataclass(frozen=True, eq=False)
class SweepPlan:
    """The flights of a sweep, checked (:func:`plan_sweep`); picklable, so a cluster's workers
    build the same flights.

    Attributes
    ----------
    preset : Preset
        The base configuration.
    test : str
        One of :data:`TESTS`.
    duration : float or None
        Seconds flown (step tests: the step is held ``duration - STEP_AT`` s; default
        :data:`~nrotor_core.config.reference.EXCITATION_HOLD`); None: the test's default.
    keys : tuple of str
        The vary keys, in the order given.
    grid : tuple of tuples
        The values of each key (a grid flies every combination, the last key fastest).
    sampled : tuple of tuples or None
        A random sample: one tuple of values per flight (None: the grid).
    metrics : tuple of str
        Metric columns (:data:`nrotor_core.sweeps.metrics.METRICS`).
    seed : int
        Seed of the sample.
    """

    preset: Preset
    test: str
    duration: float | None
    keys: tuple
    grid: tuple
    sampled: tuple | None
    metrics: tuple
    seed: int = 0

    @property
    def n_flights(self) -> int:
        return len(self.sampled) if self.sampled is not None else math.prod(len(v) for v in self.grid)

    def point(self, i: int) -> tuple:
        """The values of flight ``i`` (0-based, in the table's order)."""
        if self.sampled is not None:
            return self.sampled[i]
        out = []
        for values in reversed(self.grid):
            i, r = divmod(i, len(values))
            out.append(values[r])
        return tuple(reversed(out))

    def points(self, start: int, stop: int) -> list:
        return [self.point(i) for i in range(start, stop)]

    def flight(self, point) -> Preset:
        """The preset flown for the values ``point`` (validated; the test applied).

        Raises
        ------
        PresetError
            The combination is refused (naming the field).
        """
        data = self.preset.to_dict()
        fail = None
        for key, value in zip(self.keys, point, strict=True):
            if key == FAIL_ROTOR:
                fail = value
            else:
                data = merge_change(data, field_change(key, value))
        preset = build_preset(data, source=self.preset.source)
        if fail is not None:
            preset = apply_change(preset, rotor_efficiency_change(preset, int(fail) - 1, 0.0))
        if self.test == "scenario":
            check_scenario_chain(preset)
        return apply_test(preset, self.test, self.duration)


def apply_test(preset: Preset, test: str, duration: float | None = None) -> Preset:
    """``preset`` set up to fly ``test`` (module notes) for ``duration`` s (None: the test's default)."""
    if test.startswith("step-"):
        hold = EXCITATION_HOLD if duration is None else duration - STEP_AT
        return standard_step(preset, test[5:], hold=hold)
    if test == "hover":
        total = preset.simulation.duration if duration is None else duration
        return standard_step(preset, "z", amplitude=0.0, hold=total - STEP_AT)
    sim = preset.simulation if duration is None else replace(preset.simulation, duration=duration)
    return preset.replace(simulation=sim, scenario=preset.scenario if test == "scenario" else ())


def _check_values(preset: Preset, key: str, values, sample) -> tuple:
    """The values of ``key`` as a tuple (or a :class:`Uniform`), each checked on its own."""
    where = f"vary {key}"
    if isinstance(values, Uniform):
        if sample is None:
            raise PresetError(f"a range {values.low:g} to {values.high:g} needs a random sample (sample=N); "
                              "a grid needs a list of values", where)  # fmt: skip
        candidates = (values.low, values.high)
    else:
        if isinstance(values, (str, bytes, dict)) or not hasattr(values, "__iter__"):
            raise PresetError(f"must be a list of values, got {values!r:.60}", where)
        values = tuple(_plain(v) for v in values)
        if not values:
            raise PresetError("is empty: give at least one value", where)
        candidates = values
    if key == FAIL_ROTOR:
        n = preset.vehicle.n_rotors
        for v in candidates:
            if v is not None and (isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= n):
                raise PresetError(f"rotor numbers count from 1: each value must be None or an integer from 1 to {n}, "
                                  f"got {v!r}", where)  # fmt: skip
        return values
    for v in dict.fromkeys(candidates, None) if _hashable(candidates) else candidates:
        try:
            apply_change(preset, field_change(key, v))
        except PresetError as err:
            if err.path == key:  # the message names the field, its range and the value
                raise
            raise PresetError(f"{err.detail} (with {key} = {v!r})", err.path or where) from None
    return values


def _hashable(values) -> bool:
    try:
        hash(values)
    except TypeError:
        return False
    return True


def _check_key(key, test: str) -> None:
    if key == FAIL_ROTOR:
        return
    parts = parse_path(key)
    if parts[0] in _NEVER:
        raise PresetError(f"{parts[0]} cannot be varied (vary fields of vehicle, controller, estimation, "
                          "simulation or reference)", "vary")  # fmt: skip
    if test.startswith("step-") or test == "hover":
        for fixed in _SET_BY_STEP:
            if key == fixed or key.startswith((fixed + ".", fixed + "[")):
                raise PresetError(f"{key}: the {test} test sets {fixed} itself (it flies its own reference from "
                                  "hover at rest); vary it with test='preset' or 'scenario'", "vary")  # fmt: skip


def plan_sweep(preset: Preset, vary: dict, *, test: str = "step-x", metrics=None, sample: int | None = None,
               seed: int = 0, duration: float | None = None, max_flights: int | None = MAX_FLIGHTS) -> SweepPlan:  # fmt: skip
    """Check a sweep and return its :class:`SweepPlan` (nothing is flown).

    Parameters are those of :func:`nrotor_core.sweeps.sweep`.

    Raises
    ------
    PresetError
        A path that is not a field, a value the validation refuses (naming the field and
        its allowed range), an empty list of values, an unknown test or metric.
    SweepError
        A grid of more than ``max_flights`` flights.
    """
    if not isinstance(preset, Preset):
        raise PresetError(f"must be a Preset (nrotor_core.load_preset), got {type(preset).__name__}", "preset")
    if test not in TESTS:
        raise PresetError(f"must be one of {', '.join(TESTS)}, got {test!r}", "test")
    if duration is not None:
        duration = check_number(duration, "duration", LIMITS["duration"])
        if (test.startswith("step-") or test == "hover") and duration <= STEP_AT:
            raise PresetError(f"must be longer than {STEP_AT:g} s for the {test} test (it steps at {STEP_AT:g} s), "
                              f"got {duration:g} s", "duration")  # fmt: skip
    if sample is not None and (isinstance(sample, bool) or not isinstance(sample, int) or sample < 1):
        raise PresetError(f"must be a whole number of flights (1 or more), got {sample!r}", "sample")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise PresetError(f"must be an integer >= 0, got {seed!r}", "seed")
    chosen = tuple(METRICS) if metrics is None else tuple(metrics)
    for m in chosen:
        if m not in METRICS:
            raise PresetError(f"unknown metric {m!r} (known: {', '.join(METRICS)})", "metrics")
    if not isinstance(vary, dict) or not vary:
        raise PresetError("give at least one field to vary, e.g. {'vehicle.mass': [0.025, 0.03, 0.035]}", "vary")
    keys = tuple(vary)
    for key in keys:
        if not isinstance(key, str):
            raise PresetError(f"a field path must be text, got {key!r}", "vary")
        _check_key(key, test)
    if sample is None and max_flights is not None:  # before checking each value (a long list takes a while)
        sizes = [len(v) if hasattr(v, "__len__") and not isinstance(v, (str, bytes, dict, Uniform)) else 1
                 for v in vary.values()]  # fmt: skip
        n = math.prod(sizes)
        if n > max_flights:
            raise SweepError(f"the grid has {n:,} flights ({' x '.join(map(str, sizes))}), more than "
                             f"{max_flights:,}: confirm it (--yes, max_flights=None) or take a random sample "
                             "(--sample N)")  # fmt: skip
    grid = [_check_values(preset, key, vary[key], sample) for key in keys]
    sampled = None
    if sample is not None:
        rng = np.random.default_rng(seed)
        columns = []
        for values in grid:
            if isinstance(values, Uniform):
                columns.append([float(v) for v in rng.uniform(values.low, values.high, size=sample)])
            else:
                columns.append([values[i] for i in rng.integers(0, len(values), size=sample)])
        sampled = tuple(zip(*columns, strict=True))
        grid = [(values.low, values.high) if isinstance(values, Uniform) else values for values in grid]
    return SweepPlan(preset, test, duration, keys, tuple(grid), sampled, chosen, seed)
