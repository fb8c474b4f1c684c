"""The caller's side of configuration changes: validate, merge, pack, then enqueue.

The engine is the only place that merges changes, and it merges them into the newest
*submitted* configuration (:attr:`Configurator.base`), with the change language of
:mod:`nrotor_core.changes` (:func:`~nrotor_core.changes.merge_change`,
:func:`~nrotor_core.changes.apply_change`, :func:`~nrotor_core.changes.apply_event`;
:class:`~nrotor_core.changes.Replace` and integer-key element updates included).
Everything here runs in the caller's thread under one lock, so concurrent submitters
never lose each other's changes, and the simulation thread never validates or packs
(an LQR design takes about 0.2 s): it receives whole packed configurations
(:class:`nrotor_core.packing.Packed`) by reference.

A live change may not change the number of rotors (:func:`~nrotor_core.changes.check_rotor_count`,
the one rule; scenario events meet it in :func:`~nrotor_core.changes.apply_event`).

**Scenarios** (:mod:`nrotor_core.scenario_player`). The configurator keeps the scenario's
*origin* (what a rewind restores) and the newest posted :class:`~nrotor_core.scenario_player.Plan`
while a run is armed. Then the base of a change is the run's configuration after the
events fired so far, and the configurations of the remaining events are derived again on
top of the changed one (a :class:`~.commands.Continue`), so neither the user's change
nor a later event is lost: if an event fires between the change being validated and being
applied, the simulation thread takes the configuration that includes both.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from ..changes import add_mass_change, apply_change, check_rotor_count, merge_change, rotor_efficiency_change
from ..errors import PresetError
from ..packing import InconsistentPacking, Packed, pack
from ..presets import Preset, preset_from_dict
from ..scenario_player import Plan, PlayState, derive_chain
from .commands import Change, Continue, Install, Play, Reset, StopScenario, Ticket

__all__ = ["Configurator", "revalidate"]


def revalidate(preset) -> Preset:
    """A :class:`Preset` validated again from its data (every way into the engine is checked)."""
    if not isinstance(preset, Preset):
        raise PresetError(f"must be a Preset, got {type(preset).__name__}", "preset")
    return preset_from_dict(preset.to_dict(), source=preset.source)


def _validate(data: dict, base: Preset) -> Preset:
    return preset_from_dict(data, source=base.source)


class Configurator:
    """Validates and packs configurations in the caller's thread and posts them (module notes).

    Parameters
    ----------
    preset : Preset
        The first configuration (validated), packed as version 0.
    post : callable
        Puts a :class:`~.commands.Command` on the engine's inbox.
    service : callable
        ``service(ticket, timeout)``: wait until the simulation side applied a ticket.
    play : callable
        The simulation side's current :class:`~nrotor_core.scenario_player.PlayState`.
    record_hz : float
        History rows per simulated second (packed into each configuration).
    engine : object
        The owner of the tickets made here (their ``wait`` services it).
    now : callable
        The engine's clock.
    """

    def __init__(self, preset: Preset, *, post: Callable, service: Callable, play: Callable, record_hz: float,
                 engine=None, now: Callable):  # fmt: skip
        self.lock = threading.Lock()
        self._post = post
        self._service = service
        self._play = play
        self._record_hz = record_hz
        self._engine = engine
        self._now = now
        self._base_cfg = preset  # newest submitted configuration (no run armed)
        self._next_version = 0
        self.origin = preset  # what a rewind restores
        self.runs = 0
        self.posted: Plan | None = None  # newest posted plan while a run is armed
        #: testing hook: called as ``hook(stage)`` while a live change is between its
        #: validation and its application (``"validated"``, then ``"packed"``)
        self.hook: Callable | None = None
        self.first = self.pack_next(preset)

    # ---------------------------------------------------------- packing
    def pack(self, preset: Preset, version: int) -> Packed:
        """Trim, LQR design, allocation, plant arrays: everything the kernel needs."""
        try:
            return pack(preset, version, record_hz=self._record_hz)
        except (PresetError, InconsistentPacking):
            raise
        except Exception as err:  # noqa: BLE001 - TrimError, LayoutError, a failed LQR design...
            raise PresetError(f"the configuration cannot be applied: {type(err).__name__}: {err}") from None

    def pack_next(self, preset: Preset) -> Packed:
        """:meth:`pack` with the next version number (the caller holds :attr:`lock`, or is ``__init__``)."""
        packed = self.pack(preset, self._next_version)
        self._next_version += 1
        return packed

    def initial_play(self) -> PlayState:
        """``Engine(...)``: the first configuration's scenario (if any) armed at t = 0."""
        preset = self.origin
        if not preset.scenario:
            return PlayState()
        self.runs = 1
        plan = Plan(1, preset.scenario, 0, derive_chain(preset, preset.scenario, 0, self.pack_next, self.first))
        self.posted = plan
        return PlayState(plan, True)

    # ------------------------------------------------------------- base
    @property
    def base(self) -> Preset:
        """The newest submitted configuration, which the next change is merged into; while a
        scenario run is armed, the run's configuration after the events fired so far."""
        return self.base_and_fired()[0]

    def base_and_fired(self) -> tuple:
        """``(base, events fired in it)``, read together (fired is None when no run is armed)."""
        plan = self.posted
        if plan is None:
            return self._base_cfg, None
        n = self._play().fired_in(plan)
        return plan.after(n).preset, n

    def _stage(self, stage: str) -> None:
        if self.hook is not None:
            self.hook(stage)

    def _change(self, what: str, version: int, preset: Preset, t0: float) -> Change:
        ch = Change(self._engine, what, version, preset, now=self._now)
        ch.submitted = t0
        return ch

    # ------------------------------------------------------ live changes
    def submit(self, changes: dict) -> Change:
        t0 = self._now()
        if not isinstance(changes, dict):
            raise PresetError(f"a change must be a mapping in the preset format, got {type(changes).__name__}")
        with self.lock:
            base, first = self.base_and_fired()
            preset = _validate(merge_change(base.to_dict(), changes), base)
            check_rotor_count(base, preset)
            self._stage("validated")
            return self._queue_config(preset, t0, "change", fired=first)

    def submit_preset(self, preset: Preset) -> Change:
        t0 = self._now()
        preset = revalidate(preset)
        with self.lock:
            base, first = self.base_and_fired()
            check_rotor_count(base, preset)
            self._stage("validated")
            return self._queue_config(preset, t0, "preset", fired=first)

    def rotor_efficiency(self, index: int, value: float, kind: str) -> Change:
        """A change of rotor ``index`` (0-based) of the true vehicle; logged with its number from 1."""
        t0 = self._now()
        with self.lock:
            base, first = self.base_and_fired()
            preset = apply_change(base, rotor_efficiency_change(base, index, value))
            self._stage("validated")
            old = base.vehicle.rotors[index].efficiency
            words = {"rotor_failure": "failed", "rotor_repair": "repaired"}.get(kind, "efficiency")
            text = f"rotor {index + 1} {words}: efficiency {old:g} -> {value:g}"
            return self._queue_config(preset, t0, kind, event=(kind, text), fired=first)

    def add_mass(self, dm: float) -> Change:
        t0 = self._now()
        with self.lock:
            base, first = self.base_and_fired()
            preset = apply_change(base, add_mass_change(base, dm))
            self._stage("validated")
            text = f"payload {dm:+g} kg: mass {base.vehicle.mass:g} -> {preset.vehicle.mass:g} kg"
            return self._queue_config(preset, t0, "payload", event=("payload", text), fired=first)

    def _queue_config(self, preset, t0, what, *, reset=False, event=None, fired=None) -> Change:
        """Pack and post a validated configuration (the caller holds :attr:`lock`).

        ``fired``: while a run is armed, how many of its events had fired in the
        configuration ``preset`` was derived from; the events the thread fires meanwhile
        are then applied again on top of ``preset``."""
        if not reset and preset.scenario != self.base.scenario:
            self.origin = preset  # a new timeline starts from the configuration that brought it
        if not reset and self.posted is not None:  # a run is armed: later events go on top
            return self._queue_continuation(preset, t0, what, event, fired)
        packed = self.pack_next(preset)
        self._base_cfg = preset
        change = self._change(what, packed.version, preset, t0)
        self._stage("packed")
        self._post(Install(change, packed, reset, event))
        return change

    def _queue_continuation(self, preset: Preset, t0: float, what: str, event, fired=None) -> Change:
        plan = self.posted
        first = self._play().fired_in(plan) if fired is None else max(fired, plan.first)
        new = Plan(plan.run, plan.events, first, derive_chain(preset, plan.events, first, self.pack_next))
        self.posted = new
        change = self._change(what, new.chain[0].version, preset, t0)
        self._stage("packed")
        self._post(Continue(change, new, event))
        return change

    # ------------------------------------------------- rewinds and loads
    def load(self, preset: Preset) -> Change:
        t0 = self._now()
        preset = revalidate(preset)
        with self.lock:
            return self._queue_play(preset, t0, "load", event=("preset", f"loaded preset {preset.name!r}"), load=True)

    def reset(self, start: str | None) -> Ticket:
        with self.lock:
            if self.posted is not None:  # a run is armed: replay it from the start
                return self._queue_play(self._origin_with_start(start), self._now(), "reset",
                                        event=("reset", "reset: the scenario plays from the start"))  # fmt: skip
            base = self._base_cfg
            if start is not None and start != base.simulation.start:
                data = base.to_dict()
                data["simulation"]["start"] = start
                return self._queue_config(_validate(data, base), self._now(), "reset", reset=True,
                                          event=("reset", f"reset to the initial state, start: {start}"))  # fmt: skip
            ticket = Ticket(self._engine, "reset", now=self._now)
            self._post(Reset(ticket))
            return ticket

    def play(self) -> Change:
        t0 = self._now()
        with self.lock:
            origin = self.origin
            if not origin.scenario:
                raise PresetError("this configuration has no scenario (a 'scenario:' list of timed events, "
                                  "see presets/README.md)", "scenario")  # fmt: skip
            text = f"scenario: play from the start ({len(origin.scenario)} events)"
            return self._queue_play(origin, t0, "scenario", event=("scenario", text))

    def stop(self, timeout: float | None) -> bool:
        """Disarm the run; returns once the simulation side did (False: none was armed)."""
        with self.lock:
            plan = self.posted
            if plan is None:
                return False
            ticket = Ticket(self._engine, "scenario_stop", now=self._now)
            self._post(StopScenario(ticket))
            self._service(ticket, timeout)  # the simulation side never takes this lock
            n = ticket.result if ticket.done and ticket.error is None else self._play().fired_in(plan)
            self._base_cfg = plan.after(n).preset
            self.posted = None
        return True

    def _origin_with_start(self, start: str | None) -> Preset:
        origin = self.origin
        if start is None or start == origin.simulation.start:
            return origin
        data = origin.to_dict()
        data["simulation"]["start"] = start
        return _validate(data, origin)

    def _queue_play(self, origin: Preset, t0: float, what: str, *, event, load: bool = False) -> Change:
        """Rewind to ``origin`` and arm its scenario (disarm if it has none): pack the whole
        chain here, then post it. The caller holds :attr:`lock`."""
        events = origin.scenario
        if events:
            plan = Plan(self.runs + 1, events, 0, derive_chain(origin, events, 0, self.pack_next))
            packed = plan.chain[0]
        else:
            plan, packed = None, self.pack_next(origin)
        self.runs += 1
        self.origin = origin
        self._base_cfg = origin
        self.posted = plan
        change = self._change(what, packed.version, origin, t0)
        self._post(Play(change, plan, packed, event, load))
        return change
