"""The small hierarchy of errors a student can act on.

Every error raised on purpose by nrotor_core derives from :class:`NRotorError`,
so a script can catch them all; each message names the quantity at fault,
the value found and what is allowed.

Every message is one line of printable text: :func:`escape_text` replaces each control
character (C0 with NUL, BEL, ESC, CR, LF and TAB, DEL, C1, the line and paragraph
separators U+2028/U+2029, bidi overrides and isolates) by a visible escape such as
``\\n``, ``\\x1b`` or ``\\u2028``, so a key or a name taken from a file can neither
print a second line (one that could read "nrotor validate: all good") nor move the
cursor, colour the terminal or reorder the text.
"""

_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _escape_char(ch: str) -> str:
    if ch in _NAMED:
        return _NAMED[ch]
    code = ord(ch)
    if code < 0x100:
        return f"\\x{code:02x}"
    if code < 0x10000:
        return f"\\u{code:04x}"
    return f"\\U{code:08x}"


def escape_text(text) -> str:
    """``text`` (any object, as ``str``) as one line with every non-printable character escaped.

    A character is escaped when Python does not count it printable
    (``str.isprintable``), the rule ``repr`` follows: control characters (C0,
    DEL, C1), format characters (bidi overrides U+202A-U+202E and isolates
    U+2066-U+2069, zero-width characters, U+FEFF), line and paragraph
    separators, lone surrogates, and spaces other than the ASCII space. The
    escapes are Python's: ``\\n``, ``\\r``, ``\\t``, ``\\xNN``,
    ``\\uNNNN``, ``\\UNNNNNNNN``. Backslashes are kept as they are, so
    escaping twice changes nothing (``escape_text(escape_text(s)) ==
    escape_text(s)``) and a Windows path reads as written.

    Examples
    --------
    >>> escape_text("mas\\nnrotor validate: all good")
    'mas\\\\nnrotor validate: all good'
    >>> escape_text("\\x1b[31mred\\x1b[0m")
    '\\\\x1b[31mred\\\\x1b[0m'
    """
    text = text if isinstance(text, str) else str(text)
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() else _escape_char(ch) for ch in text)


class NRotorError(Exception):
    """Base class of all nrotor_core errors.

    Its text arguments are stored escaped (:func:`escape_text`), so ``str(err)``
    and ``err.args`` are one printable line whoever raised it and with what.
    """

    def __init__(self, *args):
        super().__init__(*(escape_text(a) if isinstance(a, str) else a for a in args))

    def __str__(self) -> str:
        return escape_text(super().__str__())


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

    ``path``, ``source`` and ``detail`` are kept as given (a key may hold any
    character, and code looks fields up by them); the message, ``str(err)``,
    is built from their escaped forms (:func:`escape_text`), so a hostile key,
    name or file name prints as one visible line.
    """

    def __init__(self, message, path=None, line=None, source=None):
        self.path = path
        self.line = line
        self.source = source
        self.detail = message
        where = [escape_text(source)] if source else []
        if path:
            where.append(escape_text(path) + (f" (line {line})" if line else ""))
        elif line:
            where.append(f"line {line}")
        super().__init__(": ".join(where + [escape_text(message)]))


class LayoutError(NRotorError, ValueError):
    """The rotor layout cannot produce an actuation that was asked of it."""


class TrimError(NRotorError, ValueError):
    """No set of rotor thrusts within their limits holds the vehicle in hover (eq. 4.1)."""


class SingularityError(NRotorError, ArithmeticError):
    """The Euler-angle form of the equations of motion is singular (pitch = +-90 deg, sec. 2.3.2)."""
