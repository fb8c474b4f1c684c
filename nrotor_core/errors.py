"""The small hierarchy of errors a student can act on.

Every error raised on purpose by nrotor_core derives from :class:`NRotorError`,
so a script can catch them all; each message names the quantity at fault,
the value found and what is allowed.
"""


class NRotorError(Exception):
    """Base class of all nrotor_core errors."""


class PresetError(NRotorError, ValueError):
    """A preset or a vehicle field is invalid.

    Attributes
    ----------
    path : str or None
        The field path, e.g. ``vehicle.rotors[2].thrust_max``.
    line : int or None
        The 1-based YAML line of the field, where the value came from a file.
    source : str or None
        The file the preset came from.
    detail : str
        The message without the location.
    """

    def __init__(self, message, path=None, line=None, source=None):
        self.path = path
        self.line = line
        self.source = source
        self.detail = message
        where = [source] if source else []
        if path:
            where.append(path + (f" (line {line})" if line else ""))
        elif line:
            where.append(f"line {line}")
        super().__init__(": ".join(where + [message]))


class LayoutError(NRotorError, ValueError):
    """The rotor layout cannot produce an actuation that was asked of it."""


class TrimError(NRotorError, ValueError):
    """No set of rotor thrusts within their limits holds the vehicle in hover (eq. 4.1)."""


class SingularityError(NRotorError, ArithmeticError):
    """The Euler-angle form of the equations of motion is singular (pitch = +-90 deg, sec. 2.3.2)."""
