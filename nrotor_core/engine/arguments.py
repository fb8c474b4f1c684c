"""The limits of the :class:`~.facade.Engine`'s arguments and their checks.

Every argument of the public API is checked here, in the caller's thread, before anything
is built or queued: a value outside its limit raises :class:`~nrotor_core.errors.PresetError`
naming the argument, and nothing changes. The configurations themselves are validated by
:mod:`.configurator`.
"""

from __future__ import annotations

import numpy as np

from ..errors import PresetError
from ..presets import Preset, preset_from_dict
from ..runner import Kick
from ..validation import Limit, check_number, check_vector

__all__ = [
    "CHUNK_LIMIT", "HISTORY_LIMIT", "KICK_DURATION", "KICK_FORCE", "KICK_TORQUE", "LAG_LIMIT", "PAYLOAD",
    "RECORD_LIMIT", "SPEED_LIMIT", "check_efficiency", "check_history_seconds", "check_options", "check_payload",
    "check_speed", "check_start", "check_steps", "make_kick",
]  # fmt: skip

SPEED_LIMIT = Limit(0.1, 10.0, "x")
HISTORY_LIMIT = Limit(1.0, 600.0, "s")
RECORD_LIMIT = Limit(1.0, 10000.0, "Hz")
CHUNK_LIMIT = Limit(1.0e-4, 0.1, "s")
LAG_LIMIT = Limit(0.01, 10.0, "s")
KICK_DURATION = Limit(0.0, 10.0, "s", low_open=True)
KICK_FORCE = Limit(-1.0e4, 1.0e4, "N")
KICK_TORQUE = Limit(-1.0e3, 1.0e3, "N m")
PAYLOAD = Limit(-1000.0, 1000.0, "kg")


def check_options(preset, history_seconds, record_hz, chunk_seconds, max_lag, priority) -> tuple:
    """``Engine(...)``'s arguments checked, in this order: ``(preset, history_seconds, record_hz,
    chunk_seconds, max_lag)`` (a preset mapping validated into a :class:`Preset`)."""
    if isinstance(preset, dict):
        preset = preset_from_dict(preset)
    if not isinstance(preset, Preset):
        raise PresetError(f"must be a Preset or a preset mapping, got {type(preset).__name__}", "preset")
    history_seconds = check_number(history_seconds, "history_seconds", HISTORY_LIMIT)
    record_hz = check_number(record_hz, "record_hz", RECORD_LIMIT)
    chunk_seconds = check_number(chunk_seconds, "chunk_seconds", CHUNK_LIMIT)
    max_lag = check_number(max_lag, "max_lag", LAG_LIMIT)
    if priority is not None and (isinstance(priority, bool) or not isinstance(priority, int)
                                 or not -20 <= priority <= 19):  # fmt: skip
        raise PresetError(f"must be an integer nice value in [-20, 19], got {priority!r}", "priority")
    return preset, history_seconds, record_hz, chunk_seconds, max_lag


def check_steps(n) -> int:
    """The plant steps of ``Engine.step``, an integer in [1, 100000000]."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 100_000_000:
        raise PresetError(f"must be an integer in [1, 100000000], got {n!r}", "steps")
    return int(n)


def check_start(start: str | None) -> str | None:
    """The ``start`` of ``Engine.reset``: "hover", "ground" or None."""
    if start is not None and start not in ("hover", "ground"):
        raise PresetError(f"must be 'hover' or 'ground', got {start!r}", "simulation.start")
    return start


def check_speed(speed) -> float:
    return check_number(speed, "speed", SPEED_LIMIT)


def make_kick(force, torque, duration) -> Kick:
    """The :class:`~nrotor_core.runner.Kick` of ``Engine.kick``'s arguments."""
    return Kick(tuple(check_vector(force, "kick.force", 3, KICK_FORCE)),
                tuple(check_vector(torque, "kick.torque", 3, KICK_TORQUE)),
                check_number(duration, "kick.duration", KICK_DURATION))  # fmt: skip


def check_efficiency(value) -> float:
    return check_number(value, "rotor efficiency", Limit(0.0, 1.0, ""))


def check_payload(dm) -> float:
    return check_number(dm, "payload", PAYLOAD)


def check_history_seconds(seconds) -> float | None:
    """The ``seconds`` of ``Engine.history`` (None: all kept)."""
    if seconds is not None:
        seconds = check_number(seconds, "seconds", Limit(0.0, 1e9, "s"))
    return seconds
