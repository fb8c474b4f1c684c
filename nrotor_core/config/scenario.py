"""Scenarios: a timeline of events for demonstrations (the preset's ``scenario:`` section).

Each event is a mapping with a time ``t`` [s] and exactly one action::

    scenario:
      - {t: 5.0, rotor_efficiency: {rotor: 3, value: 0.0}}   # rotor numbers from 1, true vehicle
      - {t: 6.0, fail_rotor: 2}                               # efficiency 0
      - {t: 7.0, repair_rotor: 2}                             # efficiency 1
      - {t: 8.0, add_mass: 0.010}                             # kg on the true vehicle (payload)
      - {t: 12.0, controller: {outer_rate_hz: 20}}            # any controller field
      - {t: 13.0, vehicle: {cog_offset: [0.005, 0.0]}}        # true vehicle; the controller keeps its belief
      - {t: 14.0, reference: {x: {type: constant, value: 0.5}}}
      - {t: 14.5, estimation: {sensors: {mocap: {latency: 5}}}}     # any estimation field
      - {t: 15.0, kick: {force: [0.05, 0, 0], torque: [0, 0, 0], duration: 0.05}}

Data and checks only: an event is applied to a configuration by
:func:`nrotor_core.changes.apply_event`. Changes of the true vehicle leave the
controller's belief as it was (see :func:`nrotor_core.changes.true_vehicle_change`).

A kick is the impulse of ``force`` (inertial frame, N) and ``torque`` (body frame, N m) held
for ``duration``: it is spread over the ``n = max(1, round(duration / dt))`` plant steps from
the step of ``t``, each adding ``force * duration / (m n)`` to the velocity and
``J^-1 torque * duration / n`` to the body rates (:mod:`nrotor_core.runner`).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..describe import describe_change
from ..errors import PresetError
from ..validation import Limit, check_number, check_vector, reject_unknown

ACTIONS = (
    "rotor_efficiency",
    "fail_rotor",
    "repair_rotor",
    "add_mass",
    "controller",
    "vehicle",
    "reference",
    "estimation",
    "kick",
)
MAX_EVENTS = 1000
_TIME = Limit(0.0, 1.0e6, "s")


@dataclass(frozen=True)
class Event:
    """One timed action: ``kind`` is one of :data:`ACTIONS`, ``value`` its plain-data payload."""

    t: float
    kind: str
    value: object

    def to_dict(self) -> dict:
        return {"t": self.t, self.kind: self.value}

    def describe(self) -> str:
        """What the event does, in words (:func:`nrotor_core.describe.describe_change`)."""
        return describe_change(self.kind, self.value)


def scenario_from_dict(data, path: str = "scenario", n_rotors: int | None = None) -> tuple[Event, ...]:
    """Validate a ``scenario:`` list into events sorted by time (the payloads' fields are
    validated when the event is applied to a configuration, see
    :func:`nrotor_core.changes.apply_event`)."""
    if data is None:
        return ()
    if not isinstance(data, list):
        raise PresetError("must be a list of events {t: ..., <action>: ...}", path)
    if len(data) > MAX_EVENTS:
        raise PresetError(f"at most {MAX_EVENTS} events, got {len(data)}", path)
    events = []
    for i, item in enumerate(data):
        epath = f"{path}[{i}]"
        if not isinstance(item, dict):
            raise PresetError("must be a mapping {t: ..., <action>: ...}", epath)
        reject_unknown(item, ("t",) + ACTIONS, epath)
        if "t" not in item:
            raise PresetError("missing required field 't'", f"{epath}.t")
        t = check_number(item["t"], f"{epath}.t", _TIME)
        actions = [k for k in item if k != "t"]
        if len(actions) != 1:
            raise PresetError(f"needs exactly one action of {', '.join(ACTIONS)}, got {len(actions)}", epath)
        kind = actions[0]
        events.append(Event(t, kind, _payload(kind, item[kind], f"{epath}.{kind}", n_rotors)))
    return tuple(sorted(events, key=lambda e: e.t))


def _rotor_number(v, path, n_rotors):
    if isinstance(v, bool) or not isinstance(v, int) or v < 1 or (n_rotors is not None and v > n_rotors):
        top = n_rotors if n_rotors is not None else "N"
        raise PresetError(f"must be a rotor number in [1, {top}], got {v!r}", path)
    return v


def _payload(kind, v, path, n_rotors):
    if kind == "rotor_efficiency":
        if not isinstance(v, dict):
            raise PresetError("must be {rotor: number from 1, value: efficiency}", path)
        reject_unknown(v, ("rotor", "value"), path)
        for k in ("rotor", "value"):
            if k not in v:
                raise PresetError(f"missing required field '{k}'", f"{path}.{k}")
        return {"rotor": _rotor_number(v["rotor"], f"{path}.rotor", n_rotors),
                "value": check_number(v["value"], f"{path}.value", Limit(0.0, 1.0, ""))}  # fmt: skip
    if kind in ("fail_rotor", "repair_rotor"):
        return _rotor_number(v, path, n_rotors)
    if kind == "add_mass":
        return check_number(v, path, Limit(-1000.0, 1000.0, "kg"))
    if kind == "kick":
        if not isinstance(v, dict):
            raise PresetError("must be {force: [fx, fy, fz], torque: [tx, ty, tz], duration: s}", path)
        reject_unknown(v, ("force", "torque", "duration"), path)
        return {
            "force": list(check_vector(v.get("force", [0.0, 0.0, 0.0]), f"{path}.force", 3, Limit(-1e5, 1e5, "N"))),
            "torque": list(check_vector(v.get("torque", [0.0, 0.0, 0.0]), f"{path}.torque", 3,
                                        Limit(-1e4, 1e4, "N m"))),
            "duration": check_number(v.get("duration", 0.05), f"{path}.duration", Limit(0.0, 10.0, "s")),
        }  # fmt: skip
    if not isinstance(v, dict):
        raise PresetError(f"must be a mapping of {kind} fields", path)
    return _plain(v)


def _plain(v):
    """``v`` as plain dicts and lists (the loader's line-tracking mappings stay in the loader)."""
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_plain(x) for x in v]
    return v


def event_step(t: float, dt: float) -> int:
    """The plant step at which an event at ``t`` [s] applies with plant step ``dt``: the
    nearest one, ``round(t / dt)`` (as in :func:`nrotor_core.simulation.simulate` and the engine)."""
    return round(t / dt)
