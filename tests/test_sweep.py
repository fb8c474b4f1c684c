"""Parameter sweeps (issue 15): each row is the single flight's, bad input is refused before any
flight, samples are reproducible, progress and cancellation work, tables round-trip through CSV
and Parquet."""

from __future__ import annotations

import csv
import math
import os
import threading
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import nrotor_core as nc
from nrotor_core.changes import apply_change, rotor_efficiency_change
from nrotor_core.prediction import STEP_AT, standard_step
from nrotor_core.preset import controller_vehicle
from nrotor_core.sweeps import FAIL_ROTOR, METRICS, SweepError, Uniform, chunks, flight_metrics, plan_sweep, sweep

pytestmark = pytest.mark.engine  # ~10 s of CPU (a hundred flights, child processes): the slower tier

PRESETS = Path(__file__).resolve().parent.parent / "presets"
#: short flights: the step at 0.1 s, held 1.4 s
DURATION = 1.5


@pytest.fixture(scope="module")
def cf() -> nc.Preset:
    return nc.load_preset(PRESETS / "crazyflie2.yaml")


def same(a, b) -> bool:
    """Equal, NaN equal to NaN (a row holds NaN where a metric is not defined)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def single_flight(preset, change: dict, test: str, fail: int | None = None, duration=DURATION):
    """The flight of one row, built by hand with the change language and flown by nc.simulate."""
    p = apply_change(preset, change)
    if fail is not None:
        p = apply_change(p, rotor_efficiency_change(p, fail - 1, 0.0))
    if test == "hover":
        p = standard_step(p, "z", amplitude=0.0, hold=duration - STEP_AT)
    else:
        p = standard_step(p, test[5:], hold=duration - STEP_AT)
    return p, nc.simulate(p)


# ------------------------------------------------------------------ rows are single flights
def test_each_row_is_the_single_flight_of_its_values(cf):
    masses, gains = [0.028, 0.036], [5.0, 20.0]
    table = sweep(cf, {"vehicle.mass": masses, "controller.pid.position.x.kp": gains, FAIL_ROTOR: [None, 3]},
                  test="step-x", duration=DURATION)  # fmt: skip
    assert len(table) == table.planned == 8 and table.complete
    assert table.names[:4] == ("flight", "vehicle.mass", "controller.pid.position.x.kp", FAIL_ROTOR)
    i = 0
    for m in masses:  # the grid's order: the last key fastest
        for kp in gains:
            for fail in (None, 3):
                row = table.row(i)
                assert (row["flight"], row["vehicle.mass"], row["controller.pid.position.x.kp"], row[FAIL_ROTOR]) == (
                    i, m, kp, fail)  # fmt: skip
                change = {"vehicle": {"mass": m}, "controller": {"pid": {"position": {"x": {"kp": kp}}}}}
                flown, run = single_flight(cf, change, "step-x", fail)
                expected = flight_metrics(run, flown, "step-x")
                for name in (*METRICS, "crash"):
                    assert same(row[name], expected[name]), (i, name, row[name], expected[name])
                assert row["error"] == ""
                # the metrics say what the flight did (computed here from its arrays)
                assert row["stable"] == (run.crash is None)
                assert row["peak_thrust_share"] == pytest.approx(float((run.commands / 0.15).max()), rel=1e-12)
                assert row["worst_hover_error"] == pytest.approx(
                    float(np.linalg.norm(run.states[:, :3] - run.references[:, :3], axis=1).max()), rel=1e-12
                )
                if fail is None:
                    assert row["stable"] and row["trim_margin"] == pytest.approx(nc.trim(flown.vehicle).margin)
                    assert row["overshoot_percent"] == pytest.approx(run.metrics()["x"]["overshoot_percent"])
                else:  # a quad-rotor cannot hover on three rotors
                    assert not row["stable"] and math.isnan(row["trim_margin"]) and row["crash"]
                i += 1
    # stiffer x gains overshoot more (the flights really differ by their values)
    assert table["overshoot_percent"][2] > 2 * table["overshoot_percent"][0]


def test_a_failed_rotor_is_a_failure_the_controller_does_not_know(cf):
    plan = plan_sweep(cf, {FAIL_ROTOR: [2], "vehicle.mass": [0.034]}, test="hover")
    flown = plan.flight(plan.point(0))
    assert flown.vehicle.rotors[1].efficiency == 0.0 and flown.vehicle.mass == 0.034
    believed = controller_vehicle(flown.vehicle, flown.controller)
    assert list(believed.efficiency) == [1.0, 1.0, 1.0, 1.0]
    assert believed.mass == 0.034  # the mass change is known, the failure is not


def test_element_paths_change_that_list_element(cf):
    plan = plan_sweep(cf, {"vehicle.rotors[2].thrust_max": [0.16]}, test="hover")
    flown = plan.flight(plan.point(0))
    assert [r.thrust_max for r in flown.vehicle.rotors] == [0.15, 0.15, 0.16, 0.15]


def test_sweeps_on_several_threads_and_one_give_the_same_table(cf):
    vary = {"controller.type": ["pid", "lqr"], "vehicle.mass": [0.03, 0.033], "controller.lqr.y.R": [0.5, 2.0]}
    one = sweep(cf, vary, test="step-y", duration=DURATION, workers=1)
    two = sweep(cf, vary, test="step-y", duration=DURATION, workers=2, chunk=1)
    assert one.info["workers"] == 1 and two.info["workers"] == 2
    assert one.names == two.names
    for name in one.names:
        assert all(same(a, b) for a, b in zip(one.columns[name], two.columns[name], strict=True)), name
    # the LQR weight matters under LQR, not under PID
    y_lqr = [r["peak_thrust_share"] for r in one.rows() if r["controller.type"] == "lqr"]
    y_pid = [r["peak_thrust_share"] for r in one.rows() if r["controller.type"] == "pid"]
    assert y_lqr[0] != y_lqr[1] and y_pid[0] == y_pid[1]


def test_chunks_flown_in_child_processes_give_the_same_table(cf):
    vary = {"controller.type": ["pid", "lqr"], "vehicle.mass": [0.029, 0.035], FAIL_ROTOR: [None, 4]}
    here = sweep(cf, vary, test="step-z", duration=DURATION, processes=False, chunk=2)
    there = sweep(cf, vary, test="step-z", duration=DURATION, processes=True, chunk=2)
    assert here.info["runner"] == "threads" and here.info["processes"] == [os.getpid()]
    assert there.info["runner"] == "processes" and os.getpid() not in there.info["processes"]
    for name in here.names:
        assert all(same(a, b) for a, b in zip(here.columns[name], there.columns[name], strict=True)), name


def test_a_hover_sweep_over_noise_seeds_flies_each_seed(cf):
    est = nc.load_preset(PRESETS / "crazyflie2_estimation.yaml")
    table = sweep(est, {"estimation.seed": [1, 2, 3]}, test="hover", duration=1.0, metrics=["stable",
                  "worst_hover_error"])  # fmt: skip
    assert table.names == ("flight", "estimation.seed", "stable", "worst_hover_error", "crash", "error")
    errors = table["worst_hover_error"]
    assert len(set(errors.tolist())) == 3 and np.all(errors > 0)  # noisy sensors: each seed its own flight
    for row in table.rows():
        flown = standard_step(apply_change(est, {"estimation": {"seed": row["estimation.seed"]}}), "z", amplitude=0.0,
                              hold=1.0 - STEP_AT)  # fmt: skip
        run = nc.simulate(flown)
        assert row["worst_hover_error"] == flight_metrics(run, flown, "hover")["worst_hover_error"]


def test_the_preset_test_flies_the_presets_own_reference(cf):
    table = sweep(cf, {"controller.pid.position.x.kd": [4.0]}, test="preset", duration=6.0)
    flown = apply_change(cf, {"controller": {"pid": {"position": {"x": {"kd": 4.0}}}}}).replace(scenario=())
    run = nc.simulate(flown, 6.0)
    assert table.row(0)["overshoot_percent"] == flight_metrics(run, flown, "preset")["overshoot_percent"]
    assert math.isfinite(table.row(0)["overshoot_percent"])  # the preset steps x again at 4 s


def test_a_refused_combination_is_a_row_that_says_why(cf):
    # each value flies on its own; 58 g on a rotor limited to 0.13 N cannot hover with zero torque
    table = sweep(cf, {"vehicle.mass": [0.032, 0.058], "vehicle.rotors[0].thrust_max": [0.15, 0.13]}, test="hover",
                  duration=1.0)  # fmt: skip
    rows = table.rows()
    assert [bool(r["error"]) for r in rows] == [False, False, False, True]
    assert "hover" in rows[3]["error"] and not rows[3]["stable"] and math.isnan(rows[3]["worst_hover_error"])


# ------------------------------------------------------------------ samples
def test_a_random_sample_is_reproducible_and_stays_in_its_ranges(cf):
    vary = {"vehicle.mass": Uniform(0.028, 0.036), "controller.pid.position.x.kp": [5.0, 10.0, 20.0]}
    a = sweep(cf, vary, sample=6, seed=7, duration=1.0, test="step-x", metrics=["stable"])
    b = sweep(cf, vary, sample=6, seed=7, duration=1.0, test="step-x", metrics=["stable"])
    c = plan_sweep(cf, vary, sample=6, seed=8)
    assert a.columns == b.columns and len(a) == 6
    masses = a["vehicle.mass"]
    assert np.all((masses >= 0.028) & (masses <= 0.036)) and len(set(masses.tolist())) == 6
    assert set(a["controller.pid.position.x.kp"].tolist()) <= {5.0, 10.0, 20.0}
    assert [c.point(i) for i in range(6)] != [tuple(r[k] for k in vary) for r in a.rows()]


# ------------------------------------------------------------------ bad input, before any flight
@pytest.fixture
def no_flight(monkeypatch):
    flown = []
    monkeypatch.setattr(chunks, "fly", lambda f, *a, **k: flown.append(f))
    yield flown
    assert flown == [], "a flight ran before the input was refused"


@pytest.mark.parametrize(("vary", "kwargs", "error", "words"), [
    ({"vehicle.mas": [0.03]}, {}, nc.PresetError, ["vehicle.mas", "unknown key", "mass"]),
    ({"vehicle.mass": [0.03, -1.0]}, {}, nc.PresetError, ["vehicle.mass", "[0.0001, 1000] kg", "-1"]),
    ({"controller.pid.position.x.kp": [2e6]}, {}, nc.PresetError, ["controller.pid.position.x.kp", "[0, 1e+06]"]),
    ({"vehicle.rotors[4].efficiency": [0.5]}, {}, nc.PresetError, ["vehicle.rotors", "rotor 5 (position 4) does not exist"]),
    ({"vehicle.mass": []}, {}, nc.PresetError, ["vehicle.mass", "empty"]),
    ({"vehicle..mass": [1]}, {}, nc.PresetError, ["not a field path"]),
    ({FAIL_ROTOR: [0]}, {}, nc.PresetError, ["fail_rotor", "from 1", "1 to 4"]),
    ({"reference.x.final": [1.0]}, {}, nc.PresetError, ["reference", "test='preset'"]),
    ({"vehicle.mass": Uniform(0.03, 0.04)}, {}, nc.PresetError, ["needs a random sample"]),
    ({"vehicle.mass": [0.03]}, {"test": "step-q"}, nc.PresetError, ["test", "step-x"]),
    ({"vehicle.mass": [0.03]}, {"metrics": ["speed"]}, nc.PresetError, ["unknown metric", "overshoot_percent"]),
    ({"estimation.seed": range(60), "vehicle.mass": np.linspace(0.02, 0.04, 60), "vehicle.gravity": [9.81] * 60,
      "controller.pid.position.x.kp": np.linspace(1, 10, 60)}, {}, SweepError,
     ["12,960,000 flights", "60 x 60 x 60 x 60", "--yes"]),
])  # fmt: skip
def test_bad_input_is_refused_before_any_flight_naming_the_field(cf, no_flight, vary, kwargs, error, words):
    with pytest.raises(error) as info:
        sweep(cf, vary, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    for w in words:
        assert w in message, (w, message)


def test_a_grid_over_the_limit_flies_when_confirmed(cf):
    vary = {
        "estimation.seed": range(60),
        "vehicle.mass": np.linspace(0.02, 0.04, 60),
        "controller.pid.position.x.kp": np.linspace(1, 10, 60),
        "controller.pid.position.y.kp": [1.0, 2.0] * 30,
    }
    plan = plan_sweep(cf, vary, max_flights=None)
    assert plan.n_flights == 12_960_000
    assert plan.point(12_960_000 - 1) == (59, 0.04, 10.0, 2.0)  # decoded from the index, never listed
    assert plan.point(61) == (0, 0.02, float(np.linspace(1, 10, 60)[1]), 2.0)  # the last key fastest


def test_range_ends_are_checked_too(cf, no_flight):
    with pytest.raises(nc.PresetError, match=r"vehicle\.mass.*got -0\.5"):
        sweep(cf, {"vehicle.mass": Uniform(-0.5, 0.04)}, sample=3)


# ------------------------------------------------------------------ progress, cancel
def test_progress_counts_every_flight_in_the_calling_thread(cf):
    calls = []
    sweep(cf, {"vehicle.mass": [0.03, 0.031, 0.032, 0.033, 0.034]}, test="hover", duration=0.5, chunk=2,
          progress=lambda done, total: calls.append((done, total, threading.current_thread())))  # fmt: skip
    assert calls[0][:2] == (0, 5) and calls[-1][:2] == (5, 5)
    assert [c[0] for c in calls] == sorted(c[0] for c in calls)
    assert {c[2] for c in calls} == {threading.current_thread()}


def test_a_cancelled_sweep_returns_the_flights_that_finished(cf):
    vary = {"vehicle.mass": list(np.linspace(0.028, 0.036, 12))}
    full = sweep(cf, vary, test="hover", duration=0.5, metrics=["worst_hover_error"])
    stop = threading.Event()

    def progress(done, total):
        if done >= 2:
            stop.set()

    part = sweep(cf, vary, test="hover", duration=0.5, metrics=["worst_hover_error"], chunk=1, workers=1,
                 progress=progress, cancel=stop)  # fmt: skip
    assert not part.complete and 2 <= len(part) < 12 and part.planned == 12
    for row in part.rows():
        assert row == full.row(row["flight"])


def test_a_background_thread_can_run_and_cancel_a_sweep(cf):
    """The dashboard's way: the sweep in a thread, progress from it, cancel from another."""
    stop, out, seen = threading.Event(), {}, []

    def work():
        out["table"] = sweep(cf, {"vehicle.mass": list(np.linspace(0.028, 0.036, 200))}, test="hover",
                             duration=0.5, chunk=1, progress=lambda d, n: seen.append(d), cancel=stop)  # fmt: skip

    t = threading.Thread(target=work)
    t.start()
    while t.is_alive() and (not seen or seen[-1] < 1):
        t.join(0.01)
    stop.set()
    t.join(60)
    assert not t.is_alive() and not out["table"].complete and len(out["table"]) < 200


# ------------------------------------------------------------------ files
def test_tables_round_trip_through_csv_and_parquet(cf, tmp_path):
    table = sweep(cf, {FAIL_ROTOR: [None, 1], "vehicle.mass": [0.03]}, test="step-z", duration=1.0)
    table.to_csv(tmp_path / "s.csv")
    table.to_parquet(tmp_path / "s.parquet")
    with open(tmp_path / "s.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == list(table.names) and len(rows) == 2
    back = pq.read_table(tmp_path / "s.parquet")
    assert back.column_names == list(table.names)
    assert str(back.schema.field("stable").type) == "bool" and str(back.schema.field("settling_time").type) == "double"
    meta = back.schema.metadata[b"nrotor_sweep"].decode()
    assert '"test": "step-z"' in meta and '"complete": true' in meta
    for name in table.names:
        for i, value in enumerate(table.columns[name]):
            text = rows[i][name]
            if value is None or (isinstance(value, float) and not math.isfinite(value)):  # no value: no nan, no inf
                assert text == "" and back.column(name)[i].as_py() is None
            elif isinstance(value, float):
                assert same(float(text), value) and same(back.column(name)[i].as_py(), value)
            else:
                assert text == str(value) and back.column(name)[i].as_py() == value
    assert rows[1]["fail_rotor"] == "1" and rows[1]["stable"] == "False" and rows[1]["crash"]
