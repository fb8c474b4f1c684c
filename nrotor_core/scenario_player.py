"""Playing a preset's scenario in the real-time engine: the packed timeline and its status.

The engine (:mod:`nrotor_core.engine`) plays a scenario as a *run*: ``play_scenario``
(or ``load_preset`` / ``reset`` while a run is armed) rewinds to the configuration the
scenario starts from and arms the events; each fires when the simulated time reaches its
``t`` (at plant step :func:`~nrotor_core.config.scenario.event_step`; the loop runner of
:mod:`nrotor_core.runner`, which ``simulate`` uses too, fires them).

A configuration event needs :func:`~nrotor_core.packing.setup_loop` (trim, LQR design:
up to 0.2 s), which the simulation thread must never wait for. So when a run is armed,
the caller's thread derives and packs the configuration after *every* remaining event
(:func:`derive_chain`, with :func:`~nrotor_core.changes.apply_event`, the one change rule
of :mod:`nrotor_core.changes`): a :class:`Plan`. The simulation thread only swaps in
``plan.after(n)`` when the ``n``-th event fires. A live change made while a run is armed
is applied to the configuration after the events fired so far, and the chain of the
remaining events is derived again on top of it (a new :class:`Plan` of the same run), so
neither the user's change nor a later event is lost.

Everything here is immutable: the engine publishes its position in the run as one
:class:`PlayState` reference, and :func:`scenario_status` makes the
:class:`ScenarioStatus` that ``Engine.scenario_status()`` returns from it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from .changes import apply_event
from .config.scenario import Event, event_step
from .errors import PresetError

__all__ = ["FiredEvent", "Plan", "PlayState", "ScenarioStatus", "derive_chain", "scenario_status"]


@dataclass(frozen=True)
class FiredEvent:
    """A scenario event that fired: its index in the timeline, the simulated time it fired [s]
    and its description (:meth:`nrotor_core.scenario.Event.describe`)."""

    index: int
    t: float
    text: str


@dataclass(frozen=True)
class ScenarioStatus:
    """Where the engine is in its scenario (``Engine.scenario_status()``). Immutable.

    Attributes
    ----------
    events : tuple of nrotor_core.scenario.Event
        The timeline, sorted by time (empty: the configuration has no scenario).
    armed : bool
        A run is on: pending events fire when their time comes, and ``reset`` replays the
        scenario from the start. ``stop_scenario`` disarms it; ``play_scenario`` arms it.
    playing : bool
        Armed and at least one event is still to come.
    t : float
        Simulated time [s] this status refers to (seconds since the rewind).
    next_index : int or None
        Index in ``events`` of the next event (None: none is to come or not armed).
    next_t : float or None
        Its time [s].
    next_text : str or None
        Its description.
    time_to_next : float or None
        ``next_t - t`` [s of simulated time], at least 0.
    fired : tuple of FiredEvent
        The events fired in this run, in order.
    """

    events: tuple = ()
    armed: bool = False
    playing: bool = False
    t: float = 0.0
    next_index: int | None = None
    next_t: float | None = None
    next_text: str | None = None
    time_to_next: float | None = None
    fired: tuple = ()

    @property
    def finished(self) -> bool:
        """Armed, and every event has fired."""
        return self.armed and bool(self.events) and not self.playing

    def mark(self, index: int) -> str:
        """``"done"``, ``"next"`` or ``"pending"`` for event ``index``."""
        if index < len(self.fired):
            return "done"
        return "next" if index == self.next_index else "pending"


@dataclass(frozen=True, eq=False)
class Plan:
    """A scenario run's packed configurations: ``chain[j]`` is the configuration once the
    events ``events[:first + j]`` have fired (a kick shares its predecessor's entry).

    ``run`` identifies the run (a rewind starts a new one; a live change during the run
    makes a new plan of the same run with ``first`` = the events fired when it was made).
    The entries are packed configurations (:class:`nrotor_core.packing.Packed`: ``.preset``, ``.version``).
    """

    run: int
    events: tuple
    first: int
    chain: tuple

    def after(self, n: int):
        """The packed configuration once ``n`` (>= ``first``) events have fired."""
        return self.chain[min(max(n, self.first), len(self.events)) - self.first]


@dataclass(frozen=True, eq=False)
class PlayState:
    """The simulation thread's position in the run, replaced whole: the plan it follows
    (None: no scenario), whether it is armed, how many events fired and which."""

    plan: Plan | None = None
    armed: bool = False
    n: int = 0
    fired: tuple = ()

    def fired_in(self, plan: Plan) -> int:
        """Events of ``plan``'s run fired so far (``plan.first`` if this state is of another run)."""
        if self.plan is not None and self.plan.run == plan.run:
            return max(self.n, plan.first)
        return plan.first

    def next_event(self) -> Event | None:
        if not self.armed or self.plan is None or self.n >= len(self.plan.events):
            return None
        return self.plan.events[self.n]

    def next_step(self, dt: float) -> int | None:
        """Plant step of the next armed event (None: none)."""
        e = self.next_event()
        return None if e is None else event_step(e.t, dt)


def derive_chain(start, events: tuple, first: int, pack: Callable, start_packed=None) -> tuple:
    """The packed configurations of a run from ``start`` with ``events[first:]`` still to fire.

    ``chain[0]`` is ``pack(start)`` (or ``start_packed``, already packed), ``chain[j + 1]``
    the configuration after ``events[first + j]`` applied to ``chain[j]``'s preset with
    :func:`~nrotor_core.changes.apply_event`. Runs in the caller's thread.

    Raises
    ------
    PresetError
        An event cannot be applied to the configuration it meets (naming the event;
        :func:`~nrotor_core.changes.apply_event` also refuses one that would change the
        number of rotors, which needs a preset load).
    """
    out = [start_packed if start_packed is not None else pack(start)]
    preset = start
    for i in range(first, len(events)):
        e = events[i]
        if e.kind == "kick":  # an impulse, no configuration
            out.append(out[-1])
            continue
        try:
            preset = apply_event(preset, e)
            out.append(pack(preset))
        except PresetError as err:
            raise PresetError(f"event {i + 1} of {len(events)} (t = {e.t:g} s, {e.describe()}) cannot be applied: {err}",
                              "scenario") from None  # fmt: skip
    return tuple(out)


def scenario_status(state: PlayState, timeline: tuple, t: float) -> ScenarioStatus:
    """The :class:`ScenarioStatus` of ``state`` at simulated time ``t``; ``timeline`` is shown
    when no run was ever armed for the current preset (``state.plan`` is None)."""
    events = state.plan.events if state.plan is not None else tuple(timeline)
    nxt = state.next_event()
    if nxt is None:
        return ScenarioStatus(events, state.armed, False, t, fired=state.fired)
    return ScenarioStatus(events, True, True, t, state.n, nxt.t, nxt.describe(), max(0.0, nxt.t - t), state.fired)
