"""The instructor's table: one row per student, from that student's engine, sortable.

Each row: name, controller type, the last step's overshoot and settling time per channel
against the preset's ``requirements:`` (``app.background.last_step_metrics`` on the engine's
history, as the student's Analysis tab shows them), flying / paused / crashed / error, open
tabs, and when the configuration last changed. Reading a row takes the engine's history and a
few milliseconds of numpy; nothing here writes to a session.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from ..background import CHANNELS, last_step_metrics
from ..context import plain

#: the sort keys offered, and what each sorts by
SORT_KEYS = ("name", "status", "controller", "last change", "requirements met")
HISTORY_S = 20.0


@dataclass
class Row:
    name: str
    controller: str
    status: str  # "flying" | "paused" | "crashed" | "error"
    detail: str  # the crash's or error's reason, else ""
    channels: dict = field(default_factory=dict)  # channel -> (overshoot %, settling s, met: bool) or None
    last_change: float = 0.0  # wall time
    tabs: int = 0

    @property
    def met(self) -> int:
        return sum(1 for c in self.channels.values() if c is not None and c[2])


def channel_verdicts(metrics: dict, requirements) -> dict:
    """``{channel: (overshoot %, settling s, met)}`` of each channel with a step, else None."""
    out = {}
    for name, _col, _angle in CHANNELS:
        m = metrics.get(name)
        if not m or not m.get("step") or m.get("overshoot_percent") is None:
            out[name] = None
            continue
        req = requirements[name]
        os_, ts = float(m["overshoot_percent"]), m.get("settling_time")
        met = os_ <= req.overshoot and ts is not None and ts <= req.settling
        out[name] = (os_, None if ts is None else float(ts), bool(met))
    return out


def row_of(session) -> Row:
    """The row of one :class:`~app.classroom.sessions.StudentSession`."""
    eng = session.engine
    preset = eng.preset
    status = eng.status
    detail = ""
    if status == "crashed":
        crash = eng.crash
        detail = str(getattr(crash, "reason", crash) or "")
    elif status == "error":
        detail = str(eng.error or "")
    shown = {"running": "flying"}.get(status, status)
    try:
        metrics, _window = last_step_metrics(eng.history(seconds=HISTORY_S))
    except Exception:  # noqa: BLE001 - a history mid-reset: no metrics this time
        metrics = {}
    return Row(session.name, preset.controller.type, shown, detail, channel_verdicts(metrics, preset.requirements),
               session.last_change, session.open_tabs)  # fmt: skip


_STATUS_ORDER = {"crashed": 0, "error": 1, "paused": 2, "flying": 3}


def sort_rows(rows: list[Row], key: str) -> list[Row]:
    """``rows`` by ``key`` (one of :data:`SORT_KEYS`); ties by name."""
    by = {
        "name": lambda r: (r.name.casefold(),),
        "status": lambda r: (_STATUS_ORDER.get(r.status, 9), r.name.casefold()),
        "controller": lambda r: (r.controller, r.name.casefold()),
        "last change": lambda r: (-r.last_change, r.name.casefold()),
        "requirements met": lambda r: (-r.met, r.name.casefold()),
    }.get(key)
    if by is None:
        raise ValueError(f"sort key must be one of {', '.join(SORT_KEYS)}, got {key!r}")
    return sorted(rows, key=by)


def _cell(v) -> str:
    if v is None:
        return "-"
    os_, ts, met = v
    t = "not settled" if ts is None else f"{ts:.2f} s"
    return f"{'✓' if met else '✗'} {os_:.0f} % / {t}"


def _ago(t: float, now: float) -> str:
    s = max(0.0, now - t)
    return f"{s:.0f} s ago" if s < 120 else f"{s / 60:.0f} min ago"


def table_markdown(rows: list[Row], now: float | None = None) -> str:
    """The rows as a markdown table (names escaped)."""
    now = time.time() if now is None else now
    head = "| student | controller | " + " | ".join(c for c, _, _ in CHANNELS) + " | state | tabs | last change |"
    lines = [head, "|" + "---|" * (len(CHANNELS) + 5)]
    for r in rows:
        state = r.status + (f": {plain(r.detail)}" if r.detail else "")
        cells = " | ".join(_cell(r.channels.get(c)) for c, _, _ in CHANNELS)
        lines.append(
            f"| {plain(r.name)} | {r.controller} | {cells} | {state} | {r.tabs} | {_ago(r.last_change, now)} |"
        )
    if not rows:
        lines.append("| (no student yet) |" + " |" * (len(CHANNELS) + 4))
    return "Step per channel: ✓/✗ against the preset's requirements, overshoot / settling time (2 %).\n\n" + "\n".join(
        lines
    )
