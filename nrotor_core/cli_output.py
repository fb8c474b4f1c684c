"""How ``nrotor``'s commands answer: exit statuses, tables and matrices for people, strict JSON for scripts.

Every line a command prints goes through :func:`_emit`, which escapes it to one printable line
(:func:`nrotor_core.errors.escape_text`) or, with ``--json``, writes the payload with
:func:`json_text`: a value that is not finite becomes null and is listed under ``non_finite``.
"""

from __future__ import annotations

import json
import math

import numpy as np

from .errors import escape_text

EXIT_OK, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 2, 1


def _fmt(v) -> str:
    if isinstance(v, str):
        return escape_text(v)
    if v is None:
        return "-"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    return f"{v + 0.0:.6g}"  # + 0.0 prints -0.0 as 0


def _table(headers, rows) -> str:
    cells = [[str(h) for h in headers]] + [[_fmt(v) for v in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=False)) for r in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _matrix(M, row_names, col_names) -> str:
    return _table([""] + list(col_names), [[r] + list(map(float, row)) for r, row in zip(row_names, M, strict=False)])


def _strict(value, where: str, found: list):
    """``value`` as plain JSON data; a non-finite number becomes None and its field goes to ``found``."""
    if isinstance(value, dict):
        return {str(k): _strict(v, f"{where}.{k}" if where else str(k), found) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_strict(v, f"{where}[{i}]", found) for i, v in enumerate(value)]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        if math.isfinite(value):
            return float(value)
        found.append({"field": where, "value": str(float(value))})
        return None
    return value


def json_text(payload: dict) -> str:
    """``payload`` as strict JSON (RFC 8259: no NaN, no Infinity).

    A value that is not finite (a diverged flight) is written as ``null``, and a
    key ``non_finite`` lists each such field with what it was (``"nan"``,
    ``"inf"``, ``"-inf"``); output without one has no such key.
    """
    found: list = []
    data = _strict(payload, "", found)
    if found:
        data["non_finite"] = found
    return json.dumps(data, allow_nan=False)


def _emit(args, payload: dict, lines) -> None:
    """``--json``: the payload; else the lines, each escaped to one printable line."""
    if isinstance(lines, str):
        lines = [lines]
    text = "\n".join(escape_text(line) for block in lines for line in str(block).split("\n"))
    print(json_text(payload) if args.json else text)
