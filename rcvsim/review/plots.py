"""Summary figure of a run (matplotlib, headless Agg backend).

A bare matplotlib Figure (no pyplot: nothing registered globally, nothing to close) with fixed
margins: constrained layout measured every text twice and cost ~40 % of the drawing.

The path panel shows where the car was, not the whole scenario: a run that left its lane or
the road is zoomed on where it did (the first place the eye should go), with the paved edges
and the point marked; an inset shows the whole path and the zoomed window on it.
"""

from __future__ import annotations

import math
from pathlib import Path as FilePath

import matplotlib
import numpy as np

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from rcvsim.loop.trace import Trace  # noqa: E402
from rcvsim.review.figures import COMFORT_LIMIT_MPS2  # noqa: E402
from rcvsim.util.files import save_figure_atomic  # noqa: E402

# Margins and gaps (figure fractions) with room for the tick labels, axis labels, the twin
# axis's label on the right and the two-line suptitle at 12 x 8 in.
_MARGINS = {"left": 0.06, "right": 0.94, "bottom": 0.07, "top": 0.9, "wspace": 0.22, "hspace": 0.22}
# What the zoomed window around an event holds: the driven points within this distance of it (a
# 50 kph u-turn of R 18 m fits, and a 5 m excursion is still clearly visible), plus a margin.
_ZOOM_RADIUS_M = 30.0
_ZOOM_MARGIN_M = 4.0
_ENDED_OFF_ROAD = ("off_road", "diverged")
_PATH_POINTS_DRAWN = 20_000


def write_summary_plot(trace: Trace, path: FilePath, *, scenario, controller: str, plant: str,
                       metrics: dict, path_xy: np.ndarray | None = None) -> None:
    fig = summary_figure(trace, scenario=scenario, controller=controller, plant=plant, metrics=metrics,
                         path_xy=path_xy)
    save_figure_atomic(fig, path, dpi=90)


def summary_figure(trace: Trace, *, scenario, controller: str, plant: str, metrics: dict,
                   path_xy: np.ndarray | None = None) -> Figure:
    """The four panels: path (zoomed where it matters), ε, ay/v̇y against the comfort bound and
    μg, steering and ax. path_xy: the road's centre line (N, 2), for the paved edges."""
    t = trace.column("time_s")
    if path_xy is not None and len(path_xy) > _PATH_POINTS_DRAWN:
        # A 1 cm centre line of kilometres is millions of points; a few thousand draw the same.
        path_xy = path_xy[:: int(math.ceil(len(path_xy) / _PATH_POINTS_DRAWN))]
    fig = Figure(figsize=(12, 8))
    axes = fig.subplots(2, 2, gridspec_kw=_MARGINS)
    _path_panel(axes[0, 0], trace, scenario=scenario, metrics=metrics, path_xy=path_xy)
    ax = axes[0, 1]
    ax.plot(t, trace.column("deviation_m"), "C3", label="ε (distance to the path)")
    lane = metrics.get("lane_limit_m")
    deviation = trace.column("deviation_m")
    peak = float(np.nanmax(deviation)) if len(deviation) and np.any(np.isfinite(deviation)) else 0.0
    # The lane limit only where the run came near it: a 2.65 m line would flatten a 5 cm track.
    if lane is not None and math.isfinite(lane) and peak > 0.5 * lane:
        ax.axhline(lane, color="k", ls="--", lw=1, label=f"lane limit {lane:.2f} m")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("ε [m]")
    ax.legend(loc="upper left")
    ax.grid(alpha=0.3)
    ax = axes[1, 0]
    ax.plot(t, trace.column("ay_mps2"), "C0", label="true ay")
    ax.plot(t, trace.column("vy_dot_mps2"), "C1", label="v̇y (thesis 'ay')")
    for sign in (1, -1):
        ax.axhline(sign * COMFORT_LIMIT_MPS2, color="k", ls=":", lw=1,
                   label=f"±{COMFORT_LIMIT_MPS2} m/s² thesis comfort bound" if sign > 0 else None)
    friction = metrics.get("friction_limit_mps2")
    if friction is not None and math.isfinite(friction):
        for sign in (1, -1):
            ax.axhline(sign * friction, color="C3", ls="--", lw=1,
                       label=f"±μg {friction:.2f} m/s² (tyre grip)" if sign > 0 else None)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[m/s²]")
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[1, 1]
    ax.plot(t, trace.column("applied_steer_front_rad"), "C0", label="δf")
    ax.plot(t, trace.column("ref_steer_front_rad"), "C0--", lw=1, label="δf ref")
    ax.plot(t, trace.column("applied_steer_rear_rad"), "C2", label="δr")
    ax2 = ax.twinx()
    ax2.plot(t, trace.column("cmd_ax_mps2"), "C4", lw=1, label="ax command (right axis)")
    ax2.set_ylabel("ax [m/s²]")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("steering [rad]")
    ax.grid(alpha=0.3)
    # One legend for both axes: the twin axis's line would otherwise be unlabelled.
    handles, labels = ax.get_legend_handles_labels()
    handles2, labels2 = ax2.get_legend_handles_labels()
    ax.legend(handles + handles2, labels + labels2, loc="upper left", fontsize=8)
    fig.suptitle(f"{scenario.name} · {controller} · {plant} — status {metrics['status']}, "
                 f"max ε {metrics['max_deviation_m']:.3f} m, max |ay| {metrics['max_abs_ay_mps2']:.2f}, "
                 f"max |v̇y| {metrics['max_abs_vy_dot_mps2']:.2f} m/s²\n{_finding(metrics, scenario)}")
    return fig


def _finding(metrics: dict, scenario) -> str:
    """The suptitle's second line: what the path asks of the tyres (rcvsim.cli says the same)."""
    required, available = metrics.get("required_lateral_accel_mps2"), metrics.get("friction_limit_mps2")
    if required is None or available is None:
        return ""
    if metrics.get("speed_profile") == "limit":
        return (f"speed profile limit: the path needs {metrics['profile_required_lateral_accel_mps2']:.2f} m/s² "
                f"lateral against μg {available:.2f} m/s²")
    if metrics.get("beyond_friction_limit"):
        return (f"at a constant {scenario.speed_mps:g} m/s the path needs {required:.2f} m/s² lateral, beyond "
                f"μg {available:.2f} m/s² (--set speed_profile.kind=limit slows the car)")
    return (f"at {scenario.speed_mps:g} m/s the path needs {required:.2f} m/s² lateral, "
            f"within μg {available:.2f} m/s²")


def _path_panel(ax, trace: Trace, *, scenario, metrics: dict, path_xy: np.ndarray | None) -> None:
    x, y = trace.column("x_m"), trace.column("y_m")
    if path_xy is not None and len(path_xy) > 1:
        ax.plot(path_xy[:, 0], path_xy[:, 1], "k--", lw=1, label="path (centre line)")
        for k, (left, right) in enumerate(road_edges(path_xy, 0.5 * scenario.road.width_m)):
            ax.plot(left[:, 0], left[:, 1], color="0.55", lw=1,
                    label=f"paved edge (±{0.5 * scenario.road.width_m:g} m)" if k == 0 else None)
            ax.plot(right[:, 0], right[:, 1], color="0.55", lw=1)
    else:
        ax.plot(trace.column("ref_x_m"), trace.column("ref_y_m"), "k--", lw=1, label="[Xr, Yr] reference")
    ax.plot(x, y, "C0", lw=1.5, label="[X, Y] driven")
    events = _events(trace, metrics)
    for (ex, ey), label, marker, colour in events:
        ax.plot([ex], [ey], marker=marker, color=colour, ms=10, ls="none", label=label)
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.grid(alpha=0.3)
    driven = np.column_stack([x, y])
    if events:
        # Zoomed on where the run went wrong: the driven points within _ZOOM_RADIUS_M of the
        # last event (the road left, else the lane), and the events themselves.
        centre = np.array(events[-1][0])
        near = driven[np.hypot(*(driven - centre).T) <= _ZOOM_RADIUS_M]
        window = _bounds(np.vstack([near, [e[0] for e in events]]))
    else:
        window = _bounds(driven)
    if window is None:
        ax.legend(loc="lower right", fontsize=8)
        return
    window = _fit_to_box(ax, window, margin_m=_ZOOM_MARGIN_M)
    ax.set_xlim(window[0], window[1])
    ax.set_ylim(window[2], window[3])
    ax.set_aspect("equal", adjustable="box")
    shown = [driven] + ([path_xy] if path_xy is not None else [])
    corners = _emptiest_corners(np.vstack(shown), window)
    if events:
        # The whole run as an inset, with the zoomed window drawn on it.
        inset = ax.inset_axes(_INSET_AT[corners[0]])
        if path_xy is not None and len(path_xy) > 1:
            inset.plot(path_xy[:, 0], path_xy[:, 1], "k--", lw=0.6)
        inset.plot(x, y, "C0", lw=0.8)
        inset.add_patch(Rectangle((window[0], window[2]), window[1] - window[0], window[3] - window[2],
                                  fill=False, color="C3", lw=1))
        inset.set_aspect("equal", adjustable="datalim")
        inset.set_xticks([])
        inset.set_yticks([])
        inset.set_title("whole run (red: this view)", fontsize=7)
        corners = corners[1:]
    ax.legend(loc=_LEGEND_AT[corners[0]], fontsize=7, framealpha=0.9)


# The corners of the path panel, as inset rectangles (axes fractions) and legend locations.
_INSET_AT = {"upper left": [0.02, 0.62, 0.36, 0.36], "upper right": [0.62, 0.62, 0.36, 0.36],
             "lower left": [0.02, 0.02, 0.36, 0.36], "lower right": [0.62, 0.02, 0.36, 0.36]}
_LEGEND_AT = {corner: corner for corner in _INSET_AT}


def _fit_to_box(ax, window, *, margin_m: float):
    """window (x0, x1, y0, y1) with a margin, widened along one axis so that at equal scale it
    fills the panel (a u-turn's 200 m approach would otherwise leave most of it empty)."""
    x0, x1, y0, y1 = window
    x0, x1, y0, y1 = x0 - margin_m, x1 + margin_m, y0 - margin_m, y1 + margin_m
    box = ax.get_position()
    width_in, height_in = ax.figure.get_size_inches()
    panel = (box.width * width_in) / (box.height * height_in)
    dx, dy = x1 - x0, y1 - y0
    if dx / dy < panel:
        grow = 0.5 * (panel * dy - dx)
        x0, x1 = x0 - grow, x1 + grow
    else:
        grow = 0.5 * (dx / panel - dy)
        y0, y1 = y0 - grow, y1 + grow
    return x0, x1, y0, y1


def _emptiest_corners(points: np.ndarray, window) -> list[str]:
    """The panel's corners ordered by how few of the drawn points fall in them (the inset and
    the legend go where they hide the least)."""
    x0, x1, y0, y1 = window
    u = (points[:, 0] - x0) / (x1 - x0)
    v = (points[:, 1] - y0) / (y1 - y0)
    inside = (u >= 0) & (u <= 1) & (v >= 0) & (v <= 1)
    u, v = u[inside], v[inside]
    counts = {"upper left": np.count_nonzero((u < 0.4) & (v > 0.6)),
              "upper right": np.count_nonzero((u > 0.6) & (v > 0.6)),
              "lower left": np.count_nonzero((u < 0.4) & (v < 0.4)),
              "lower right": np.count_nonzero((u > 0.6) & (v < 0.4))}
    return sorted(counts, key=lambda corner: (counts[corner], list(counts).index(corner)))


def _events(trace: Trace, metrics: dict) -> list:
    """((x, y), label, marker, colour) of where the car left its lane and where the run ended
    off the road, in that order."""
    events = []
    if not len(trace):
        return events
    t, x, y = trace.column("time_s"), trace.column("x_m"), trace.column("y_m")
    left_at = metrics.get("left_lane_time_s")
    if metrics.get("left_lane") and left_at is not None:
        k = int(np.searchsorted(t, left_at))
        k = min(k, len(t) - 1)
        events.append(((float(x[k]), float(y[k])), f"left its lane (t = {t[k]:.2f} s)", "o", "C1"))
    if metrics.get("status") in _ENDED_OFF_ROAD and np.isfinite(x[-1]) and np.isfinite(y[-1]):
        what = "left the road" if metrics["status"] == "off_road" else "diverged"
        events.append(((float(x[-1]), float(y[-1])), f"{what} (t = {t[-1]:.2f} s)", "X", "C3"))
    return events


def road_edges(path_xy: np.ndarray, offset_m: float):
    """The paved edges, offset_m either side of the centre line (as one piece each)."""
    d = np.gradient(path_xy, axis=0)
    norm = np.hypot(d[:, 0], d[:, 1])
    norm[norm == 0.0] = 1.0
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / norm[:, None]
    yield path_xy + offset_m * normal, path_xy - offset_m * normal


def _bounds(xy: np.ndarray):
    finite = xy[np.all(np.isfinite(xy), axis=1)]
    if not len(finite):
        return None
    return (float(finite[:, 0].min()), float(finite[:, 0].max()),
            float(finite[:, 1].min()), float(finite[:, 1].max()))
