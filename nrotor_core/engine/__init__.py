"""The real-time engine: the closed loop in its own thread, paced to the wall clock.

``from nrotor_core.engine import Engine`` (the interface contract is the docstring of
:mod:`nrotor_core.engine.facade`). The package, one responsibility per module:

- :mod:`.facade` - the public :class:`Engine`, thin; its docstring is the contract
- :mod:`.arguments` - the limits of the public API's arguments and their checks
- :mod:`.commands` - tickets and one typed command per request
- :mod:`.configurator` - validating, merging and packing changes in the caller's thread
- :mod:`.simulator` - the simulation thread's loop and the commands' effects
- :mod:`.worker` - starting, stopping and feeding that thread (inbox, run lock)
- :mod:`.pacing` - deadlines, lateness, catch-up and realignment against an injectable clock
- :mod:`.history` - the lock-free history ring
- :mod:`.telemetry` - snapshots, counters, the event log's entries, and the engine's lock-free reads of them
- :mod:`.signals` - stopping every engine at exit and on SIGINT/SIGTERM

The flight itself is :class:`nrotor_core.runner.LoopRunner`, the loop ``simulate()`` runs too.
"""

from ..scenario_player import FiredEvent, ScenarioStatus
from .commands import Change, Configuration, Ticket
from .facade import Engine
from .pacing import Clock, ManualClock, SystemClock
from .signals import install_signal_handlers, stop_all
from .telemetry import Counters, Event, Snapshot

__all__ = [
    "Change", "Clock", "Configuration", "Counters", "Engine", "Event", "FiredEvent", "ManualClock", "ScenarioStatus",
    "Snapshot", "SystemClock", "Ticket", "install_signal_handlers", "stop_all",
]  # fmt: skip
