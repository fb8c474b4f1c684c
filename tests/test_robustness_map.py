"""The Robustness tab's picture (app/robustness_map.py) and its field-path helpers
(app/panels/robustness.py): a sweep's rows land in the cell of their two values, the second
parameter grows upwards, the marks sit where the configuration is, and the colour map never
draws the current-configuration white."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import nrotor_core as nc
from app.panels.robustness import grid_values, value_at, value_labels
from app.robustness_map import CRASH, GREY, NEVER, NO, WHITE, YES, cell_of, colours, metric_grid, render

P1, P2 = "controller.pid.position.x.kp", "controller.pid.position.x.kd"


@pytest.fixture(scope="module")
def swept(crazyflie_preset):
    g1, g2 = [4.0, 10.0, 40.0], [2.0, 5.0]
    table = nc.sweep(crazyflie_preset, {P1: g1, P2: g2}, test="step-x", duration=1.5, processes=False)
    return g1, g2, table


@pytest.fixture(scope="module")
def crazyflie_preset():
    return nc.load_preset(Path(__file__).resolve().parent.parent / "presets" / "crazyflie2.yaml")


def test_each_row_lands_in_the_cell_of_its_two_values(swept):
    g1, g2, table = swept
    across, _ = metric_grid(table.columns, P1, len(g1), len(g2))
    up, _ = metric_grid(table.columns, P2, len(g1), len(g2))
    assert across.shape == up.shape == (2, 3)  # rows: the second parameter, columns: the first
    for i1, v1 in enumerate(g1):
        for i2, v2 in enumerate(g2):
            assert across[i2, i1] == v1 and up[i2, i1] == v2


def test_yes_no_metrics_and_the_cells_crashed_flights_refused_and_never_settled():
    columns = {"flight": [0, 1, 2, 3], "stable": [True, True, False, True], "settling_time": [1.2, math.inf, 0.5, 1.0],
               "overshoot_percent": [3.0, 50.0, 9.0, 1.0], "error": ["", "", "", "too heavy"]}  # fmt: skip
    settles, crashed = metric_grid(columns, "settles", 2, 2)
    # flight k = i1 * n2 + i2: flight 1 is (i1 0, i2 1), flight 2 is (i1 1, i2 0)
    assert settles[0, 0] == 1.0 and settles[1, 0] == 0.0 and settles[0, 1] == 0.0 and math.isnan(settles[1, 1])
    assert crashed.tolist() == [[False, True], [False, False]]
    img = render(settles, crashed, yes_no=True, cell_px=10)
    # row 0 of the grid is at the bottom of the picture
    assert tuple(img[15, 5]) == YES  # (i1 0, i2 0): bottom left
    assert tuple(img[5, 5]) == NO  # (i1 0, i2 1): top left
    assert tuple(img[15, 15]) == CRASH and tuple(img[5, 15]) == GREY
    times, crashed = metric_grid(columns, "settling_time", 2, 2)
    img = render(times, crashed, yes_no=False, cell_px=10)
    assert tuple(img[5, 5]) == NEVER


def test_the_colour_map_runs_from_dark_to_bright_and_is_never_white():
    c = colours(np.linspace(0.0, 1.0, 101)).astype(int)
    brightness = c.sum(axis=1)
    assert brightness[0] < brightness[50] < brightness[100]
    assert (c.min(axis=1) < 200).all()  # white (255, 255, 255) is the current configuration's mark


def test_the_current_configuration_is_a_white_disc_at_its_place_and_the_chosen_cell_framed():
    values = np.zeros((4, 5))
    img = render(values, np.zeros((4, 5), bool), yes_no=False, current=(1.5, 2.0), selected=(4, 0), cell_px=20)
    assert img.shape == (80, 100, 3)
    # between columns 1 and 2 (x = 40 px), in row 2 from the bottom (y = 80 - 50 = 30 px)
    assert tuple(img[30, 40]) == WHITE
    whites = np.argwhere((img == 255).all(axis=2))
    ring = whites[(whites[:, 0] < 60) & (whites[:, 1] < 80)]  # the disc, not the frame at the bottom right
    assert abs(ring[:, 0].mean() - 30) < 1 and abs(ring[:, 1].mean() - 40) < 1
    # the chosen cell (i1 4, i2 0): the bottom right, framed in white
    assert tuple(img[60, 80]) == WHITE and tuple(img[79, 99]) == WHITE and tuple(img[70, 90]) != WHITE
    # outside the grid: no disc at all
    img = render(values, np.zeros((4, 5), bool), yes_no=False, current=(7.0, 1.0), cell_px=20)
    assert not (img == 255).all(axis=2).any()


def test_cells_of_values_on_an_even_grid():
    g = grid_values(2.0, 20.0, 10)
    assert g[0] == 2.0 and g[-1] == 20.0 and g[4] == pytest.approx(10.0)
    assert cell_of(10.0, g) == pytest.approx(4.0) and cell_of(3.0, g) == pytest.approx(0.5)
    assert cell_of(None, g) is None and cell_of("pid", g) is None
    assert cell_of(5.0, [5.0]) == 0.0 and cell_of(6.0, [5.0]) is None


def test_values_at_field_paths_and_distinct_labels(crazyflie_preset):
    data = crazyflie_preset.to_dict()
    assert value_at(data, P1) == crazyflie_preset.controller.pid.position["x"].kp
    assert value_at(data, "vehicle.rotors[2].thrust_max") == crazyflie_preset.vehicle.rotors[2].thrust_max
    assert value_at(data, "vehicle.cog_offset[0]") == crazyflie_preset.vehicle.cog_offset[0]
    assert value_at(data, "vehicle.nope") is None and value_at(data, "vehicle.rotors[99].c") is None
    labels = value_labels([1.0, 1.00001, 1.00002])
    assert len(set(labels)) == 3
    assert value_labels([0.0, 22.2222222, 44.4444444]) == ["0", "22.22", "44.44"]
