"""Markers a change in the preset format may hold (the change language, :mod:`nrotor_core.changes`).

They sit at the bottom of the package so that every layer can recognise them: the change
language merges them, :mod:`nrotor_core.describe` says them in words.
"""

from __future__ import annotations

from .errors import PresetError


class Replace:
    """A value in a change that replaces its field whole: ``{"controller": {"model": Replace({})}}``
    empties the controller's model, where ``{"model": {}}`` would merge nothing into it.

    Use it for vectors and whole sections a control owns (a reference signal of a new type,
    a rotor list); plain mappings merge key by key.
    """

    __slots__ = ("value",)

    def __init__(self, value):
        self.value = value

    def __repr__(self):
        return f"Replace({self.value!r})"

    def __eq__(self, other):
        return isinstance(other, Replace) and other.value == self.value

    __hash__ = None


class KeepBelief:
    """A change of the true vehicle the controller does not learn of, in a change:
    ``{"vehicle": KeepBelief({"mass": 0.040})}``. When it is merged, every field it changes
    that the controller's model does not override yet is first written into the model at its
    value before the change (an empty model means "believe the true vehicle", so without this
    the controller would learn of every payload and damaged propeller). It is merged into the
    configuration it meets (the engine's newest), so it can never pin a stale value.
    """

    __slots__ = ("value",)

    def __init__(self, value: dict):
        if not isinstance(value, dict):
            raise PresetError(f"must be a mapping of vehicle fields, got {type(value).__name__}", "vehicle")
        self.value = value

    def __repr__(self):
        return f"KeepBelief({self.value!r})"
