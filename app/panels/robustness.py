"""Robustness tab (issue 15): a sweep over two parameters as a heat map, the current
configuration marked, a chosen cell previewed and applied only on confirmation.

The user picks two field paths of the preset format (``controller.pid.position.x.kp``,
``vehicle.mass``, ``vehicle.cog_offset[0]``, ...), a range and a number of values for
each, a test and a metric. **Run sweep** flies the full grid on the engine's current
configuration in :class:`app.robustness_job.SweepProcess` (a child process at low
priority: the live engine keeps real time); this tab's own thread waits for it and draws
the map (:mod:`app.robustness_map`). The first parameter runs across, the second upwards.

viser reports no clicks on a GUI image, so the cell is chosen with the two **Cell**
dropdowns (their values are the grid's). Choosing one frames that cell on the map, shows
its row of the table, and flies the cell's configuration as a ghost: the standard step
response of the test's channel before (solid) and with (dashed) that cell's values. Nothing
changes in the engine until **Apply this cell**.

**Course picture** fills in the classic figure: the (kp, kd) plane of the x position loop
around the current gains, test ``step-x``, metric ``settles`` (the flight settled within 2
% before it ended: the stable, damped region; crashed flights are black).
"""

from __future__ import annotations

import logging
import math
import queue
import threading

import numpy as np
import viser

from nrotor_core.changes import merge_change
from nrotor_core.sweeps import TESTS, field_change, parse_path

from ..context import plain
from ..robustness_map import METRIC_CHOICES, cell_of, metric_grid, render, value_range
from ..uplot_data import decimate

log = logging.getLogger("nrotor-lab")

#: values per parameter the tab allows (a 30 x 30 map is 900 flights, about a minute)
VALUES_RANGE = (2, 30)
COURSE = {"p1": "controller.pid.position.x.kp", "p2": "controller.pid.position.x.kd", "test": "step-x",
          "metric": "settles", "n": 10}  # fmt: skip
NO_CELL = "-"
PREVIEW_POINTS = 400


def value_at(data, path: str):
    """The value at field path ``path`` in the preset data ``data`` (None if there is none)."""
    try:
        for part in parse_path(path):
            data = data[part]
    except (KeyError, IndexError, TypeError, ValueError):
        return None
    return data


def grid_values(low: float, high: float, n: int) -> list:
    """``n`` evenly spaced values from ``low`` to ``high``."""
    return [float(v) for v in np.linspace(low, high, n)]


def value_labels(values) -> list[str]:
    """Dropdown labels of a parameter's values, distinct (more digits until they are)."""
    for digits in (4, 6, 9, 12, 17):
        labels = [f"{v:.{digits}g}" for v in values]
        if len(set(labels)) == len(labels):
            return labels
    return [f"{i + 1}: {v!r}" for i, v in enumerate(values)]


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        f = float(v)
        return "∞" if math.isinf(f) else "–" if math.isnan(f) else f"{f:.4g}"
    return plain(v) if v else "–"


class RobustnessPanel:
    """The tab's controls and map (module notes). ``process`` is made on the first sweep."""

    def __init__(self, ctx):
        self.ctx = ctx
        gui = ctx.gui
        gui.add_markdown("Fly the current configuration over a grid of two parameters and map a metric "
                         "(each cell one non-linear flight). The sweep runs in a low-priority process: "
                         "the live flight keeps real time.")  # fmt: skip
        self.course = gui.add_button("Course picture: x loop (kp, kd)")
        self.p1 = gui.add_text("across: field path (-)", COURSE["p1"], hint="a field path, e.g. vehicle.mass")
        self.lo1 = gui.add_number("across from (field unit)", 0.0)
        self.hi1 = gui.add_number("across to (field unit)", 200.0)
        self.n1 = gui.add_number("across values (-)", COURSE["n"], min=VALUES_RANGE[0], max=VALUES_RANGE[1], step=1)
        self.p2 = gui.add_text(
            "up: field path (-)", COURSE["p2"], hint="a field path, e.g. controller.pid.position.x.kd"
        )
        self.lo2 = gui.add_number("up from (field unit)", 0.0)
        self.hi2 = gui.add_number("up to (field unit)", 60.0)
        self.n2 = gui.add_number("up values (-)", COURSE["n"], min=VALUES_RANGE[0], max=VALUES_RANGE[1], step=1)
        self.test = gui.add_dropdown("test (-)", tuple(TESTS), initial_value=COURSE["test"])
        self.metric = gui.add_dropdown("metric (-)", tuple(METRIC_CHOICES), initial_value=COURSE["metric"])
        self.run_button = gui.add_button("Run sweep", icon=viser.Icon.PLAYER_PLAY)
        self.stop_button = gui.add_button("Stop sweep", icon=viser.Icon.PLAYER_STOP, disabled=True)
        self.progress = gui.add_progress_bar(0.0, visible=False)
        self.status = gui.add_markdown("Run a sweep to see its map.")
        self.image = gui.add_image(np.full((8, 8, 3), 255, np.uint8), label="Robustness map", format="png",
                                   visible=False)  # fmt: skip
        self.axes_md = gui.add_markdown("", visible=False)
        self.cell1 = gui.add_dropdown("cell across (field unit)", (NO_CELL,), disabled=True)
        self.cell2 = gui.add_dropdown("cell up (field unit)", (NO_CELL,), disabled=True)
        self.cell_md = gui.add_markdown("")
        self.preview_plot = gui.add_uplot(
            (np.zeros(2), np.zeros(2), np.zeros(2)),
            (viser.uplot.Series(label="t (s)"), viser.uplot.Series(label="now", stroke="#2864c8", width=1.5),
             {**viser.uplot.Series(label="cell (ghost)", stroke="#888888", width=1.5), "dash": (6.0, 4.0)}),
            title="Step response: now and with the cell's values", aspect=1.6,
            scales={"x": viser.uplot.Scale(time=False, auto=True)}, visible=False)  # fmt: skip
        self.apply_button = gui.add_button("Apply this cell", icon=viser.Icon.CHECK, disabled=True)

        self.process = None
        self.result = None  # the last sweep: paths, grids, test, columns, complete
        self.selected = None  # (i1, i2)
        self.current = None  # (f1, f2): the current configuration in cell units
        self.rtf = None  # the engine's real-time factor over the last sweep
        self.drawn = 0  # maps drawn (tests)
        self.loads = 0  # presets loaded since the tab was built (a sweep flown before one is dropped)
        self._lock = threading.Lock()
        self._jobs: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._work, name="nrotor-lab-robustness", daemon=True)
        self._thread.start()

        self.course.on_click(lambda _e: self.set_course())
        self.run_button.on_click(lambda _e: self.request_run())
        self.stop_button.on_click(lambda _e: self._stop_sweep())
        self.metric.on_update(lambda _e: self.redraw())
        self.cell1.on_update(lambda _e: self._on_cell())
        self.cell2.on_update(lambda _e: self._on_cell())
        self.apply_button.on_click(lambda _e: self.apply())
        ctx.syncers.append(self._on_configuration)

    # ------------------------------------------------------------ requests from the GUI
    def set_course(self) -> None:
        """The classic picture's set-up around the current x-loop gains."""
        data = self.ctx.engine.preset.to_dict()
        kp = value_at(data, COURSE["p1"]) or 10.0
        kd = value_at(data, COURSE["p2"]) or 5.0
        self.p1.value, self.lo1.value, self.hi1.value, self.n1.value = COURSE["p1"], 0.0, 20.0 * kp, COURSE["n"]
        self.p2.value, self.lo2.value, self.hi2.value, self.n2.value = COURSE["p2"], 0.0, 12.0 * kd, COURSE["n"]
        self.test.value, self.metric.value = COURSE["test"], COURSE["metric"]

    def spec(self) -> dict:
        """The sweep the controls ask for; ValueError (one line naming the control) if none."""
        out = {"test": self.test.value}
        for key, path, lo, hi, n in (("1", self.p1, self.lo1, self.hi1, self.n1),
                                     ("2", self.p2, self.lo2, self.hi2, self.n2)):  # fmt: skip
            name = path.label
            count = n.value
            if not (isinstance(count, (int, float)) and float(count).is_integer()
                    and VALUES_RANGE[0] <= count <= VALUES_RANGE[1]):  # fmt: skip
                raise ValueError(f"{n.label}: a whole number from {VALUES_RANGE[0]} to {VALUES_RANGE[1]}, got {count}")
            if not all(math.isfinite(float(b.value)) for b in (lo, hi)) or float(lo.value) == float(hi.value):
                raise ValueError(f"{name}: 'from' and 'to' must be two different numbers")
            field = path.value.strip()
            try:
                parse_path(field)
            except Exception as err:  # noqa: BLE001 - PresetError: shown as it says
                raise ValueError(f"{name}: {err}") from None
            out["p" + key], out["g" + key] = field, grid_values(float(lo.value), float(hi.value), int(count))
        if out["p1"] == out["p2"]:
            raise ValueError(f"Across and Up are the same field ({out['p1']}): choose two")
        return out

    def request_run(self) -> None:
        try:
            spec = self.spec()
        except ValueError as err:
            self.status.content = f"**Not run**: {plain(err)}"
            return
        self.run_button.disabled = True
        self.stop_button.disabled = False
        self._jobs.put(("sweep", spec))

    def _stop_sweep(self) -> None:
        if self.process is not None:
            self.process.stop()

    def _on_cell(self) -> None:
        with self._lock:
            r = self.result
            if r is None or NO_CELL in (self.cell1.value, self.cell2.value):
                return
            i1 = r["labels1"].index(self.cell1.value)
            i2 = r["labels2"].index(self.cell2.value)
            if self.selected == (i1, i2):
                return
            self.selected = (i1, i2)
        self.redraw()
        self._show_cell()
        self.apply_button.disabled = False
        self._jobs.put(("preview", (i1, i2)))

    def cell_change(self) -> dict | None:
        """The change (preset format) that sets the chosen cell's two values."""
        with self._lock:
            r, sel = self.result, self.selected
        if r is None or sel is None:
            return None
        return merge_change(field_change(r["p1"], r["g1"][sel[0]]), field_change(r["p2"], r["g2"][sel[1]]))

    def apply(self) -> None:
        """Fly the chosen cell's configuration (the only place this tab changes the engine)."""
        change = self.cell_change()
        if change is None:
            return
        self.ctx.submitter.patch(change)
        r, (i1, i2) = self.result, self.selected
        self.ctx.notify("Robustness", f"applied {r['p1']} = {r['g1'][i1]:.4g}, {r['p2']} = {r['g2'][i2]:.4g}")

    def on_preset_loaded(self, preset) -> None:
        """Another preset flies: the map (of the configuration before) is dropped, a sweep still
        flying on it is stopped; the controls keep their fields and ranges for the next run."""
        with self._lock:
            self.loads += 1
            had = self.result is not None
            self.result, self.selected, self.current = None, None, None
        # (after the map is dropped: a drawing in flight checks for it under the lock, and what
        # it drew before is cleared here; not under the lock, as the cell dropdowns call back)
        self._clear_map()
        self._stop_sweep()
        if had:
            self.status.content = (f"The map was of the configuration before **{plain(preset.name)}** was loaded: "
                                   "Run sweep to map this one.")  # fmt: skip

    def _clear_map(self) -> None:
        self.image.visible = self.axes_md.visible = self.preview_plot.visible = False
        self.cell1.options, self.cell2.options = (NO_CELL,), (NO_CELL,)
        self.cell1.value = self.cell2.value = NO_CELL
        self.cell1.disabled = self.cell2.disabled = self.apply_button.disabled = True
        self.cell_md.content = ""

    # ------------------------------------------------------------ the worker thread
    def _work(self) -> None:
        while True:
            kind, arg = self._jobs.get()
            if kind == "close":
                return
            try:
                if kind == "sweep":
                    self._run_sweep(arg)
                elif kind == "preview":
                    self._run_preview(arg)
            except Exception as err:  # shown, the tab keeps working
                log.exception("robustness %s failed", kind)
                self.status.content = f"**{kind} failed**: {plain(err)}"
                if self.process is not None and not self.process.alive:
                    self.process = None  # the next job starts a new one
            finally:
                if kind == "sweep":
                    self.run_button.disabled = False
                    self.stop_button.disabled = True
                    self.progress.visible = False

    def _ensure_process(self):
        if self.process is None:
            from ..robustness_job import SweepProcess

            self.process = SweepProcess()
        return self.process

    def _run_sweep(self, spec: dict) -> None:
        n = len(spec["g1"]) * len(spec["g2"])
        self.status.content = f"Flying {n} flights of {spec['test']} (starting the sweep process) ..."
        self.progress.value, self.progress.visible = 0.0, True
        engine = self.ctx.engine
        loads = self.loads
        data = engine.preset.to_dict()
        snap0 = engine.snapshot()

        def progress(done, total):
            self.progress.value = 100.0 * done / max(total, 1)
            self.status.content = f"Flying {total} flights of {spec['test']}: {done} done ..."

        try:
            columns, complete = self._ensure_process().sweep(data, {spec["p1"]: spec["g1"], spec["p2"]: spec["g2"]},
                                                             spec["test"], progress)  # fmt: skip
        except ValueError as err:
            self.status.content = f"**Not run**: {plain(err)}"
            return
        if self.loads != loads:  # a preset was loaded meanwhile: this map is not of what flies
            self.status.content = "The sweep was stopped: another preset was loaded. Run sweep to map it."
            return
        snap1 = engine.snapshot()
        wall = snap1.wall - snap0.wall
        self.rtf = (snap1.t - snap0.t) / (wall * snap0.speed) if wall > 0 and snap0.status == "running" else None
        result = dict(spec, columns=columns, complete=complete, labels1=value_labels(spec["g1"]),
                      labels2=value_labels(spec["g2"]))  # fmt: skip
        with self._lock:
            self.result, self.selected = result, None
            self.current = self._current_cell(engine.preset, result)
        done = len(columns["flight"])
        rtf = f" · live engine at {self.rtf:.3f}x real time meanwhile" if self.rtf is not None else ""
        self.status.content = f"{done} of {n} flights of {spec['test']}" + ("" if complete else " (stopped)") + rtf
        self.cell1.options, self.cell2.options = (NO_CELL, *result["labels1"]), (NO_CELL, *result["labels2"])
        self.cell1.value, self.cell2.value = NO_CELL, NO_CELL
        self.cell1.disabled = self.cell2.disabled = False
        self.apply_button.disabled = True
        self.preview_plot.visible = False
        self.cell_md.content = "Choose a cell (Cell across, Cell up) to preview it."
        self.redraw()

    def _run_preview(self, cell) -> None:
        change = self.cell_change()
        r = self.result
        if change is None or r is None or self.selected != cell:
            return
        channel = r["test"][5:] if r["test"].startswith("step-") else "x"
        try:
            now, ghost = self._ensure_process().preview(self.ctx.engine.preset.to_dict(), change, channel)
        except ValueError as err:
            self.cell_md.content += f"\n\nPreview unavailable: {plain(err)}"
            return
        if self.selected != cell:
            return  # another cell was chosen meanwhile: its preview follows
        t = np.asarray((ghost or now or ([0.0, 1.0], [0.0, 0.0]))[0])
        keep = decimate(len(t), PREVIEW_POINTS)

        def on(resp):
            if resp is None:
                return np.full(len(keep), np.nan)
            return np.interp(t[keep], np.asarray(resp[0]), np.asarray(resp[1]))

        with self._lock:
            if self.selected != cell or self.result is not r:
                return  # another cell was chosen, or a preset load dropped the map, meanwhile
            self.preview_plot.data = (t[keep], on(now), on(ghost))
            self.preview_plot.title = (f"Standard {channel} step (normalised): now, and dashed with the cell's values"
                                       + (" (the cell crashes)" if ghost is None else ""))  # fmt: skip
            self.preview_plot.visible = True

    # ------------------------------------------------------------ drawing
    def _current_cell(self, preset, result):
        data = preset.to_dict()
        f1 = cell_of(value_at(data, result["p1"]), result["g1"])
        f2 = cell_of(value_at(data, result["p2"]), result["g2"])
        return None if f1 is None or f2 is None else (f1, f2)

    def _on_configuration(self, preset) -> None:
        with self._lock:
            r = self.result
            if r is None:
                return
            current = self._current_cell(preset, r)
            if current == self.current:
                return
            self.current = current
        self.redraw()

    def grid(self):
        """``(values, crashed)`` of the last sweep for the chosen metric (None before one)."""
        with self._lock:
            r = self.result
        if r is None:
            return None
        return metric_grid(r["columns"], self.metric.value, len(r["g1"]), len(r["g2"]))

    def redraw(self) -> None:
        with self._lock:
            r, current, selected = self.result, self.current, self.selected
        if r is None:
            return
        metric = self.metric.value
        label, yes_no = METRIC_CHOICES[metric]
        values, crashed = metric_grid(r["columns"], metric, len(r["g1"]), len(r["g2"]))
        picture = render(values, crashed, yes_no=yes_no, current=current, selected=selected)
        text = self._axes_text(r, label, yes_no, values, current)
        with self._lock:  # (a preset load may have dropped this map while it was drawn)
            if self.result is not r:
                return
            self.image.image = picture
            self.image.visible = True
            self.axes_md.content = text
            self.axes_md.visible = True
            self.drawn += 1

    def _axes_text(self, r, label, yes_no, values, current) -> str:
        g1, g2 = r["g1"], r["g2"]
        lines = [f"→ **{plain(r['p1'])}** from {g1[0]:.4g} to {g1[-1]:.4g} ({len(g1)} values)  ",
                 f"↑ **{plain(r['p2'])}** from {g2[0]:.4g} to {g2[-1]:.4g} ({len(g2)} values)  "]  # fmt: skip
        if yes_no:
            lines.append(f"{plain(label)}: green yes, red no; black: crashed; grey: refused.  ")
        else:
            span = value_range(values)
            scale = f"purple {span[0]:.4g} → yellow {span[1]:.4g}" if span else "no finite value"
            lines.append(f"{plain(label)}: {scale}; dark red: never settled; black: crashed; grey: none.  ")
        data = self.ctx.engine.preset.to_dict()
        now = f"{plain(r['p1'])} = {_fmt(value_at(data, r['p1']))}, {plain(r['p2'])} = {_fmt(value_at(data, r['p2']))}"
        if current is None:
            lines.append(f"Current configuration ({now}): not a number on this map.")
        else:
            inside = all(-0.5 <= f <= n - 0.5 for f, n in zip(current, (len(g1), len(g2)), strict=True))
            lines.append(f"⚪ current configuration: {now}" + ("" if inside else " (outside the map)") + ".")
        return "\n".join(lines)

    def _show_cell(self) -> None:
        with self._lock:
            r, sel = self.result, self.selected
        if r is None or sel is None:
            return
        i1, i2 = sel
        flight = i1 * len(r["g2"]) + i2
        cols = r["columns"]
        try:
            k = [int(f) for f in cols["flight"]].index(flight)
        except ValueError:
            self.cell_md.content = "This cell was not flown (the sweep was stopped)."
            return
        parts = [f"**{plain(r['p1'])} = {r['g1'][i1]:.4g}, {plain(r['p2'])} = {r['g2'][i2]:.4g}** (framed)"]
        if cols.get("error", [""] * (k + 1))[k]:
            parts.append(f"refused: {plain(cols['error'][k])}")
        else:
            parts.extend(
                f"- {plain(label)}: {_fmt(cols[m][k])}" for m, (label, _) in METRIC_CHOICES.items() if m in cols
            )
            if cols.get("crash", [""] * (k + 1))[k]:
                parts.append(f"- crash: {plain(cols['crash'][k])}")
        parts.append("Nothing changes until **Apply this cell**.")
        self.cell_md.content = "\n".join(parts)

    def close(self) -> None:
        self._jobs.put(("close", None))
        if self.process is not None:
            self.process.close()
