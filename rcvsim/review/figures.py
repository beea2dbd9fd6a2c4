"""Thesis-style figures of a run (the layout of Belvén 2015, Figures 4.5-4.13) and of `reproduce`.

Every figure is its own PNG, as in the thesis, so a reader can hold them side by side with the
printed ones. matplotlib's Agg backend: no display needed; bare Figures (no pyplot registry, so
nothing to close), the run figures with fixed margins (constrained layout measured every text
twice: ~40 % of the drawing time). The thesis's "ay" is v̇y (see
docs/design.md); the lateral-acceleration figure shows both, labelled so.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Collection, Mapping, Sequence
from pathlib import Path as FilePath
from typing import Any

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from rcvsim.loop.trace import COLUMNS, Trace, TraceColumns  # noqa: E402
from rcvsim.review.figure_files import THESIS_FILES  # noqa: E402
from rcvsim.util.errors import InputError
from rcvsim.util.files import save_figure_atomic  # noqa: E402

COMFORT_LIMIT_MPS2 = 1.47     # thesis §4.6: the passenger-comfort bound drawn on the ay figures
VY_DOT_LABEL = "v̇y (thesis 'ay')"
_DPI = 100
_FIGSIZE_IN = (6.4, 4.0)
# Room (figure fractions at _FIGSIZE_IN) for tick labels of up to ~7 characters, the axis
# labels and the title (offset texts such as "1e-3" sit between the axes and the title).
_MARGINS = {"left": 0.12, "right": 0.97, "bottom": 0.12, "top": 0.91}


class FigureError(InputError):
    """Bad input for a figure writer; the message names the field."""


_STATE_FIGURES = (   # title, trace column, reference column, symbol, unit (fig4_10 to fig4_13)
    ("Longitudinal velocity vx", "vx_mps", "ref_vx_mps", "vx", "m/s"),
    ("Heading ψ", "yaw_rad", "ref_yaw_rad", "ψ", "rad"),
    ("Lateral velocity vy", "vy_mps", "ref_vy_mps", "vy", "m/s"),
    ("Yaw rate ψ̇", "yaw_rate_radps", "ref_yaw_rate_radps", "ψ̇", "rad/s"),
)


def write_thesis_figures(trace: Trace | TraceColumns, out_dir: FilePath, *, scenario_name: str, controller: str,
                         plant: str, path_xy: np.ndarray | None = None,
                         names: Collection[str] | None = None) -> list[FilePath]:
    """Write the nine run figures of thesis Figures 4.5-4.13 into out_dir; return their paths.

    path_xy: optional (N, 2) centre line of the road, drawn under the path figure; [Xr, Yr]
    there are the reference points the MPC tracked at each step (trace ref_x_m, ref_y_m).

    Files (in the thesis's order, THESIS_FIGURES): fig4_05_path.png, fig4_06_lateral_acceleration.png,
    fig4_07_deviation.png, fig4_08_ax.png, fig4_09_steering.png, fig4_10_vx.png,
    fig4_11_heading.png, fig4_12_vy.png, fig4_13_yaw_rate.png. names: only these of them (None:
    all; a figure worker draws some, rcvsim.review.run_figures). An empty trace raises FigureError.
    """
    if len(trace) == 0:
        raise FigureError("trace: has no rows; nothing to plot")
    unknown = sorted(set(names or ()) - set(THESIS_FIGURES))
    if unknown:
        raise FigureError(f"names: {unknown[0]!r} is not a run figure; the figures are {', '.join(THESIS_FIGURES)}")
    centre = None if path_xy is None else np.asarray(path_xy, dtype=float)
    if centre is not None and (centre.ndim != 2 or centre.shape[1] != 2):
        raise FigureError(f"path_xy: expected an (N, 2) array of X, Y, got shape {centre.shape}")
    out_dir = FilePath(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    run = _RunData(col=trace.column, t=trace.column("time_s"), tag=f"{scenario_name} · {controller} · {plant}",
                   centre=centre)
    return [_save(draw(run), out_dir / name) for name, draw in THESIS_FIGURES.items()
            if names is None or name in names]


@dataclasses.dataclass(frozen=True)
class _RunData:
    """What a thesis figure is drawn from: the trace's columns, its time axis, the title's tag
    (scenario · controller · plant) and the road's centre line (or None)."""

    col: Callable[[str], np.ndarray]
    t: np.ndarray
    tag: str
    centre: np.ndarray | None


def _path(run: _RunData) -> Figure:
    fig, ax = _new(f"Driven path [X, Y] over the reference [Xr, Yr] — {run.tag}")
    if run.centre is not None:
        ax.plot(run.centre[:, 0], run.centre[:, 1], color="0.7", lw=3.0, label="centre line")
    ax.plot(run.col("ref_x_m"), run.col("ref_y_m"), "k--", lw=1.0, label="[Xr, Yr]")
    ax.plot(run.col("x_m"), run.col("y_m"), "C0", lw=1.5, label="[X, Y]")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    _finish_axes(ax)
    return fig


def _lateral_acceleration(run: _RunData) -> Figure:
    fig, ax = _new(f"Lateral acceleration — {run.tag}")
    ax.plot(run.t, run.col("ay_mps2"), "C0", label="ay (true)")
    ax.plot(run.t, run.col("vy_dot_mps2"), "C1", label=VY_DOT_LABEL)
    for sign in (1.0, -1.0):
        ax.axhline(sign * COMFORT_LIMIT_MPS2, color="k", ls=":", lw=1.0)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[m/s²]")
    _finish_axes(ax)
    return fig


def _deviation(run: _RunData) -> Figure:
    fig, ax = _new(f"Deviation ε — {run.tag}")
    ax.plot(run.t, run.col("deviation_m"), "C3", label="ε")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("ε [m]")
    _finish_axes(ax)
    return fig


def _longitudinal_acceleration(run: _RunData) -> Figure:
    fig, ax = _new(f"Longitudinal acceleration ax with reference — {run.tag}")
    ax.plot(run.t, run.col("cmd_ax_mps2"), "C0", label="ax (commanded)")
    if "ref_ax_mps2" in COLUMNS:    # the reference input ax_r is recorded only by newer traces
        ax.plot(run.t, run.col("ref_ax_mps2"), "k--", lw=1.0, label="ax_r")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("ax [m/s²]")
    _finish_axes(ax)
    return fig


def _steering(run: _RunData) -> Figure:
    fig, ax = _new(f"Steering angles with references — {run.tag}")
    ax.plot(run.t, run.col("applied_steer_front_rad"), "C0", label="δf")
    ax.plot(run.t, run.col("ref_steer_front_rad"), "C0--", lw=1.0, label="δf_r")
    rear = run.col("applied_steer_rear_rad")
    rear_ref = run.col("ref_steer_rear_rad")
    if np.any(np.abs(np.nan_to_num(rear)) > 1e-9) or np.any(np.abs(np.nan_to_num(rear_ref)) > 1e-9):
        ax.plot(run.t, rear, "C2", label="δr")
        ax.plot(run.t, rear_ref, "C2--", lw=1.0, label="δr_r")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[rad]")
    _finish_axes(ax)
    return fig


def _state(title: str, column: str, ref_column: str, label: str, unit: str) -> Callable[[_RunData], Figure]:
    """Thesis Figures 4.10-4.13: a state against its reference."""
    def draw(run: _RunData) -> Figure:
        fig, ax = _new(f"{title} with reference — {run.tag}")
        unwrap = _unwrap if column == "yaw_rad" else (lambda values: values)
        ax.plot(run.t, unwrap(run.col(column)), "C0", label=label)
        ax.plot(run.t, unwrap(run.col(ref_column)), "k--", lw=1.0, label=f"{label}_r")
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{label} [{unit}]")
        _finish_axes(ax)
        return fig
    return draw


# The run figures by file name, in the thesis's order.
THESIS_FIGURES: dict[str, Callable[[_RunData], Figure]] = dict(zip(THESIS_FILES, (
    _path, _lateral_acceleration, _deviation, _longitudinal_acceleration, _steering,
    *(_state(*figure) for figure in _STATE_FIGURES)), strict=True))


_REQUIRED_ROW_KEYS = ("test", "controller", "plant", "max_deviation_m", "max_abs_vy_dot_mps2",
                      "thesis_deviation_m", "thesis_ay_mps2")
_PLANTS = ("bicycle", "mujoco")


def write_reproduction_figures(rows: Sequence[Mapping[str, Any]], out_dir: FilePath) -> list[FilePath]:
    """Grouped bar charts thesis vs bicycle vs mujoco, one group per (test, controller) cell.

    rows: dicts with keys test, controller, plant ("bicycle" | "mujoco"), max_deviation_m,
    max_abs_vy_dot_mps2, thesis_deviation_m, thesis_ay_mps2 (the thesis's "ay", i.e. v̇y) and,
    for u-turn rows, radius_m and thesis_radius_m. A missing or None/NaN value leaves its bar out.
    Writes reproduction_deviation.png, reproduction_vy_dot.png and, when any row has
    radius_m, reproduction_radius.png; returns their paths.
    """
    if not rows:
        raise FigureError("rows: empty; nothing to plot")
    for i, row in enumerate(rows):
        missing = [k for k in _REQUIRED_ROW_KEYS if k not in row]
        if missing:
            raise FigureError(f"rows[{i}].{missing[0]}: missing; each row needs {', '.join(_REQUIRED_ROW_KEYS)}")
        if row["plant"] not in _PLANTS:
            raise FigureError(f"rows[{i}].plant: must be one of {', '.join(_PLANTS)}, got {row['plant']!r}")
    out_dir = FilePath(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [
        _bar_chart(rows, value_key="max_deviation_m", thesis_key="thesis_deviation_m",
                   ylabel="max ε [m]", title="Maximum deviation ε: thesis vs rcvsim",
                   path=out_dir / "reproduction_deviation.png"),
        _bar_chart(rows, value_key="max_abs_vy_dot_mps2", thesis_key="thesis_ay_mps2",
                   ylabel=f"max |{VY_DOT_LABEL}| [m/s²]",
                   title="Maximum |v̇y| (the thesis's 'ay'): thesis vs rcvsim",
                   path=out_dir / "reproduction_vy_dot.png"),
    ]
    radius_rows = [r for r in rows if _number(r.get("radius_m")) is not None
                   or _number(r.get("thesis_radius_m")) is not None]
    if radius_rows:
        written.append(_bar_chart(radius_rows, value_key="radius_m", thesis_key="thesis_radius_m",
                                  ylabel="smallest u-turn radius [m]",
                                  title="Sharpest u-turn driven: thesis vs rcvsim",
                                  path=out_dir / "reproduction_radius.png"))
    return written


def _bar_chart(rows, *, value_key: str, thesis_key: str, ylabel: str, title: str, path: FilePath) -> FilePath:
    cells: list[tuple[str, str]] = []
    for row in rows:
        cell = (str(row["test"]), str(row["controller"]))
        if cell not in cells:
            cells.append(cell)
    series = {name: [math.nan] * len(cells) for name in ("thesis",) + _PLANTS}
    for row in rows:
        i = cells.index((str(row["test"]), str(row["controller"])))
        value, thesis = _number(row.get(value_key)), _number(row.get(thesis_key))
        if value is not None:
            series[row["plant"]][i] = value
        if thesis is not None:
            series["thesis"][i] = thesis
    width = 0.27
    x = np.arange(len(cells))
    fig = Figure(figsize=(max(6.4, 0.75 * len(cells) + 2.0), 4.5), layout="constrained")
    ax = fig.subplots()
    colours = {"thesis": "0.55", "bicycle": "C0", "mujoco": "C3"}
    for j, (name, values) in enumerate(series.items()):
        heights = np.asarray(values, dtype=float)
        if np.all(np.isnan(heights)):
            continue
        bars = ax.bar(x + (j - 1) * width, np.nan_to_num(heights), width, label=name, color=colours[name])
        for bar, h in zip(bars, heights):
            if np.isnan(h):
                bar.set_visible(False)
    ax.set_xticks(x, [f"{test}\n{ctrl}" for test, ctrl in cells], rotation=45, ha="right", fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _number(value) -> float | None:
    if value is None or isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _unwrap(angle_rad: np.ndarray) -> np.ndarray:
    """Unwrap along time, leaving NaN gaps (steps without a reference) as NaN."""
    out = np.full_like(angle_rad, np.nan)
    finite = np.isfinite(angle_rad)
    out[finite] = np.unwrap(angle_rad[finite])
    return out


def _new(title: str):
    fig = Figure(figsize=_FIGSIZE_IN)
    ax = fig.subplots(gridspec_kw=_MARGINS)
    ax.set_title(title, fontsize=9)
    return fig, ax


def _finish_axes(ax) -> None:
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def _save(fig, path: FilePath) -> FilePath:
    save_figure_atomic(fig, path, dpi=_DPI)
    return path
