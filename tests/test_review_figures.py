"""Thesis-style figures: every file is written, decodes as a PNG and shows plotted data."""

from __future__ import annotations

import math

import matplotlib.image as mpimg
import numpy as np
import pytest

from rcvsim.inputs.scenario import load_scenario
from rcvsim.loop.trace import Trace
from rcvsim.pipeline.session import simulate
from rcvsim.review.figures import FigureError, write_reproduction_figures, write_thesis_figures

THESIS_FILES = [
    "fig4_05_path.png", "fig4_06_lateral_acceleration.png", "fig4_07_deviation.png",
    "fig4_08_ax.png", "fig4_09_steering.png", "fig4_10_vx.png", "fig4_11_heading.png",
    "fig4_12_vy.png", "fig4_13_yaw_rate.png",
]
C0_RGB = np.array([0x1F, 0x77, 0xB4]) / 255.0     # matplotlib's first colour: the driven/state line
DATA_RGB = [C0_RGB, np.array([0xFF, 0x7F, 0x0E]) / 255.0, np.array([0xD6, 0x27, 0x28]) / 255.0]  # C0, C1, C3


@pytest.fixture(scope="module")
def trace() -> Trace:
    scenario = load_scenario("uturn", overrides=["duration_s=3"])
    return simulate(scenario=scenario, controller="dynamic-4ws", plant="bicycle").trace


def _image(path) -> np.ndarray:
    return mpimg.imread(path)[..., :3]


def _colour_fraction(image: np.ndarray, rgb: np.ndarray, *, tol: float = 0.08) -> float:
    return float(np.mean(np.all(np.abs(image - rgb) < tol, axis=-1)))


def test_thesis_figures_written_in_thesis_order_and_not_blank(trace, tmp_path):
    paths = write_thesis_figures(trace, tmp_path, scenario_name="uturn", controller="dynamic-4ws",
                                 plant="bicycle")
    assert [p.name for p in paths] == THESIS_FILES
    for path in paths:
        image = _image(path)
        assert image.shape == (400, 640, 3), path.name
        assert image.std() > 0.1, path.name          # a blank canvas has std 0
        # Axes and text are black/grey: the run's curve must be there in a data colour.
        drawn = sum(_colour_fraction(image, rgb) for rgb in DATA_RGB)
        assert drawn > 1e-3, f"{path.name}: no data curve drawn"
    assert not list(tmp_path.glob(".*tmp*")), "temporary files left behind"


def test_path_figure_draws_the_centre_line(trace, tmp_path):
    centre = np.column_stack([np.linspace(0.0, 50.0, 200), np.zeros(200)])
    (path,) = [p for p in write_thesis_figures(trace, tmp_path, scenario_name="uturn", controller="d",
                                               plant="b", path_xy=centre) if p.name == "fig4_05_path.png"]
    assert _colour_fraction(_image(path), np.full(3, 0.7), tol=0.03) > 1e-3
    with pytest.raises(FigureError, match=r"^path_xy: expected an \(N, 2\) array of X, Y, got shape \(3,\)$"):
        write_thesis_figures(trace, tmp_path, scenario_name="u", controller="d", plant="b", path_xy=[1, 2, 3])


def test_empty_trace_is_an_error(tmp_path):
    with pytest.raises(FigureError, match=r"^trace: has no rows; nothing to plot$"):
        write_thesis_figures(Trace(), tmp_path, scenario_name="x", controller="y", plant="z")


def _row(test, controller, plant, dev, vy_dot, **extra):
    return {"test": test, "controller": controller, "plant": plant, "max_deviation_m": dev,
            "max_abs_vy_dot_mps2": vy_dot, "thesis_deviation_m": 0.25, "thesis_ay_mps2": 1.46, **extra}


def test_reproduction_figures_bars(tmp_path):
    rows = [
        _row("uturn", "kinematic-2ws", "bicycle", 0.26, 1.40, radius_m=18.45, thesis_radius_m=18.45),
        _row("uturn", "kinematic-2ws", "mujoco", 0.40, 1.90, radius_m=20.0, thesis_radius_m=18.45),
        _row("sturn", "dynamic-2ws", "bicycle", 0.03, 0.50),
        _row("sturn", "dynamic-2ws", "mujoco", None, math.nan),   # a failed cell: bars left out
    ]
    paths = write_reproduction_figures(rows, tmp_path)
    assert [p.name for p in paths] == ["reproduction_deviation.png", "reproduction_vy_dot.png",
                                       "reproduction_radius.png"]
    for path in paths:
        image = _image(path)
        assert image.std() > 0.1
        assert _colour_fraction(image, C0_RGB) > 2e-3       # bicycle bars
        assert _colour_fraction(image, np.array([0xD6, 0x27, 0x28]) / 255.0) > 2e-3   # mujoco (C3)


def test_reproduction_without_radius_rows_writes_two(tmp_path):
    paths = write_reproduction_figures([_row("sturn", "kinematic-2ws", "bicycle", 0.04, 0.8)], tmp_path)
    assert [p.name for p in paths] == ["reproduction_deviation.png", "reproduction_vy_dot.png"]


def test_reproduction_bad_rows(tmp_path):
    with pytest.raises(FigureError, match=r"^rows: empty; nothing to plot$"):
        write_reproduction_figures([], tmp_path)
    row = _row("sturn", "kinematic-2ws", "bicycle", 0.04, 0.8)
    del row["thesis_ay_mps2"]
    with pytest.raises(FigureError, match=r"^rows\[0\]\.thesis_ay_mps2: missing; each row needs test, "):
        write_reproduction_figures([row], tmp_path)
    with pytest.raises(FigureError, match=r"^rows\[0\]\.plant: must be one of bicycle, mujoco, got 'car'$"):
        write_reproduction_figures([_row("sturn", "k", "car", 0.1, 0.1)], tmp_path)
