"""Scenario tab: the preset's timeline of timed events, the next one with a countdown, play and stop.

The engine plays the scenario (``Engine.play_scenario``, ``stop_scenario``,
``scenario_status``; see the *Scenarios* notes of :mod:`nrotor_core.engine`); this panel
only shows ``scenario_status()`` and turns the two buttons into requests. Arming a
scenario packs the configuration after every event (LQR designs), so the buttons go
through the :class:`~app.state.Submitter` worker, in order with the other requests: the GUI
callback returns at once and the simulation thread never waits. The handles live on
``server.gui``, so every browser tab shows the same timeline.
"""

from __future__ import annotations

from nrotor_core.describe import describe_change

from ..context import plain

NO_SCENARIO = "This preset has no scenario (timed events for a demonstration); see `presets/README.md`."
#: events listed around the next one (a long timeline is shown as a window)
BEFORE, AFTER = 4, 16
MARKS = {"done": "✓", "next": "▶", "pending": "○"}


def _esc(text: str) -> str:
    """``text`` shown literally in markdown (event descriptions contain ``_``, ``*``, brackets)."""
    return plain(text)


def event_text(event) -> str:
    """What an event does, in words (:func:`nrotor_core.describe.describe_change`)."""
    return describe_change(event.kind, event.value)


def _t(t: float) -> str:
    return f"{t:g} s"


def _next_text(st) -> str:
    if st.next_index is not None and st.next_index < len(st.events):
        return event_text(st.events[st.next_index])
    return st.next_text or ""


def format_summary(st) -> str:
    """One line: what the scenario is doing, and the next event with its countdown."""
    n = len(st.events)
    if not n:
        return NO_SCENARIO
    done = len(st.fired)
    if st.playing:
        return (f"**playing** · {done} of {n} events done · t = {st.t:.1f} s  \n"
                f"next: **{_esc(_next_text(st))}** at {_t(st.next_t)}, in **{st.time_to_next:.1f} s**")  # fmt: skip
    if st.armed:
        return f"**finished**: all {n} events fired · t = {st.t:.1f} s"
    return f"**stopped** · {done} of {n} events fired; 'play from start' plays them from the beginning"


def format_timeline(st) -> str:
    """The events, one line each: mark (done / next / pending), time, description."""
    if not st.events:
        return ""
    fired = {f.index: f for f in st.fired}
    centre = st.next_index if st.next_index is not None else len(st.fired)
    lo = max(0, centre - BEFORE)
    hi = min(len(st.events), lo + BEFORE + AFTER)
    lines = []
    if lo:
        lines.append(f"- … {lo} earlier events")
    for i in range(lo, hi):
        e = st.events[i]
        mark = st.mark(i)
        text = f"{MARKS[mark]} {_t(e.t)} · {_esc(event_text(e))}"
        if mark == "done":
            text += f" · done at {fired[i].t:.3f} s"
        elif mark == "next":
            text = f"**{text} · next**"
        elif not st.armed:
            text += " · not armed"
        lines.append(f"- {text}")
    if hi < len(st.events):
        lines.append(f"- … {len(st.events) - hi} later events")
    return "\n".join(lines)


class ScenarioPanel:
    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        self.summary = gui.add_markdown(NO_SCENARIO)
        self.play = gui.add_button("play from start", hint="restore the preset as loaded, restart the flight at "
                                   "t = 0 and play every event at its time")  # fmt: skip
        self.stop = gui.add_button("stop scenario", hint="no further event fires; the configuration stays as it is")
        self.play.on_click(lambda _e: self._play())
        self.stop.on_click(lambda _e: self._stop())
        gui.add_markdown("**Timeline** (simulated seconds since the start):")
        self.timeline = gui.add_markdown("")
        self._last = None

    def _play(self) -> None:
        eng = self.ctx.engine

        def run():
            change = eng.play_scenario()
            eng.resume()
            return change

        self.ctx.submitter.call("scenario", run)

    def _stop(self) -> None:
        self.ctx.submitter.call("scenario", self.ctx.engine.stop_scenario)

    def tick(self, status) -> None:
        """Show ``Engine.scenario_status()`` (from the render loop); sends only what changed."""
        if status is None:
            return
        summary, timeline = format_summary(status), format_timeline(status)
        has = bool(status.events)
        if (summary, timeline, has, status.armed) == self._last:
            return
        self._last = (summary, timeline, has, status.armed)
        if self.summary.content != summary:
            self.summary.content = summary
        if self.timeline.content != timeline:
            self.timeline.content = timeline
        if self.play.disabled != (not has):
            self.play.disabled = not has
        if self.stop.disabled != (not status.armed):
            self.stop.disabled = not status.armed
