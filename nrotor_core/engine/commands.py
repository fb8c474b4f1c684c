"""Requests to the simulation thread: tickets, and one typed command per request.

Every request (a configuration change, an event, pause, step, speed...) is a
:class:`Command` put on the :class:`Inbox`, a FIFO the simulation thread drains at a step
boundary; the simulation side dispatches on the command's type
(:mod:`nrotor_core.engine.simulator`). The caller keeps the command's :class:`Ticket`
(a :class:`Change` for a configuration) and may :meth:`~Ticket.wait` for it.
"""

from __future__ import annotations

import collections
import threading
import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass

from ..packing import Packed
from ..preset import Preset
from ..runner import Kick
from ..scenario_player import Plan

__all__ = ["ApplyKick", "Change", "Command", "Configuration", "Continue", "Inbox", "Install", "Pause", "Play",
           "Raise", "Reset", "ResetCounters", "Resume", "SetSpeed", "Step", "StopScenario", "Ticket", "UseRunner"]  # fmt: skip


class Ticket:
    """Handle of a request to the engine; :meth:`wait` until the engine applied it.

    Times are the engine's clock (``time.perf_counter()`` unless the engine was given
    another clock): ``submitted`` (the request was made), ``queued`` (validated and
    packed, put on the engine's inbox), ``applied`` (the simulation thread applied it,
    at a step boundary) and ``first_step`` (the first chunk after it started computing;
    ``None`` until then). ``step`` is the plant step boundary at which it was applied
    (``t``: its simulated time [s]).
    """

    def __init__(self, engine=None, what: str = "", *, now=time.perf_counter):
        self._engine = weakref.ref(engine) if engine is not None else (lambda: None)
        self._now = now
        self.what = what
        self.submitted = now()
        self.queued: float | None = None
        self.applied: float | None = None
        self.first_step: float | None = None
        self.step: int | None = None
        self.t: float | None = None
        self.result = None
        self.error: str | None = None
        self._done = threading.Event()

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the request was applied (or ``timeout`` s); True if it was applied."""
        eng = self._engine()
        if eng is not None and not self._done.is_set():
            eng._service(self, timeout)
        else:
            self._done.wait(timeout)
        return self._done.is_set() and self.error is None

    @property
    def latency(self) -> float | None:
        """Seconds from the request to the start of the first step that used it."""
        return None if self.first_step is None else self.first_step - self.submitted

    def _finish(self, result=None, error: str | None = None) -> None:
        if self.applied is None:
            self.applied = self._now()
        self.result = result
        self.error = error
        self._done.set()

    def __repr__(self):
        state = "done" if self.done else "pending"
        return f"<{type(self).__name__} {self.what} {state}>"


class Change(Ticket):
    """A submitted configuration change: ``version`` is the engine's
    :attr:`~nrotor_core.engine.Engine.config_version` once it is applied; ``preset`` the
    whole configuration it installs."""

    def __init__(self, engine, what, version: int, preset: Preset, *, now=time.perf_counter):
        super().__init__(engine, what, now=now)
        self.version = version
        self.preset = preset


@dataclass(frozen=True)
class Configuration:
    """A configuration version and its preset, read together."""

    version: int
    preset: Preset


# ------------------------------------------------------------------ commands
@dataclass(eq=False)
class Command:
    """A request for the simulation thread; ``ticket`` reports its outcome."""

    ticket: Ticket


@dataclass(eq=False)
class Pause(Command):
    pass


@dataclass(eq=False)
class Resume(Command):
    pass


@dataclass(eq=False)
class Step(Command):
    n: int


@dataclass(eq=False)
class Reset(Command):
    """Back to the configuration's initial state."""


@dataclass(eq=False)
class SetSpeed(Command):
    speed: float


@dataclass(eq=False)
class ResetCounters(Command):
    pass


@dataclass(eq=False)
class ApplyKick(Command):
    kick: Kick


@dataclass(eq=False)
class Install(Command):
    """Swap in a packed configuration (``reset``: and start its flight from its initial state);
    ``event``: ``(kind, text)`` logged when applied."""

    packed: Packed
    reset: bool = False
    event: tuple | None = None


@dataclass(eq=False)
class Play(Command):
    """Rewind to ``packed`` (a run's start, or a preset loaded) and follow ``plan`` (None:
    no scenario); ``load``: a preset load (its rule for running, see the engine's notes)."""

    plan: Plan | None
    packed: Packed
    event: tuple | None = None
    load: bool = False


@dataclass(eq=False)
class Continue(Command):
    """A live change while a run is armed: ``plan`` derived on top of it (same run)."""

    plan: Plan
    event: tuple | None = None


@dataclass(eq=False)
class StopScenario(Command):
    pass


@dataclass(eq=False)
class UseRunner(Command):
    """Fly from now on with ``factory(packed)``'s runner (the flight restarts: a reset follows)."""

    factory: Callable
    event: tuple


@dataclass(eq=False)
class Raise(Command):
    """Testing hook: raise ``exc`` in the simulation thread."""

    exc: BaseException


class Inbox:
    """FIFO of commands with a wake-up event for the simulation thread."""

    def __init__(self, now=time.perf_counter):
        self._queue: collections.deque = collections.deque()
        self.wake = threading.Event()
        self._now = now

    def put(self, command: Command) -> None:
        command.ticket.queued = self._now()
        self._queue.append(command)
        self.wake.set()

    def pop(self) -> Command | None:
        try:
            return self._queue.popleft()
        except IndexError:
            return None

    def __len__(self) -> int:
        return len(self._queue)
