"""Summary figure of a run (matplotlib, headless Agg backend).

A bare matplotlib Figure (no pyplot: nothing registered globally, nothing to close) with fixed
margins: constrained layout measured every text twice and cost ~40 % of the drawing.
"""

from __future__ import annotations

from pathlib import Path as FilePath

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402

from rcvsim.files import save_figure_atomic  # noqa: E402
from rcvsim.trace import Trace  # noqa: E402

# Margins and gaps (figure fractions) with room for the tick labels, axis labels, the twin
# axis's label on the right and the one-line suptitle at 12 x 8 in.
_MARGINS = {"left": 0.06, "right": 0.94, "bottom": 0.07, "top": 0.93, "wspace": 0.22, "hspace": 0.2}


def write_summary_plot(trace: Trace, path: FilePath, *, scenario, controller: str, plant: str,
                       metrics: dict) -> None:
    t = trace.column("time_s")
    fig = Figure(figsize=(12, 8))
    axes = fig.subplots(2, 2, gridspec_kw=_MARGINS)
    ax = axes[0, 0]
    ax.plot(trace.column("ref_x_m"), trace.column("ref_y_m"), "k--", lw=1, label="[Xr, Yr]")
    ax.plot(trace.column("x_m"), trace.column("y_m"), "C0", lw=1.5, label="[X, Y]")
    ax.set_xlabel("X [m]"); ax.set_ylabel("Y [m]"); ax.axis("equal"); ax.legend(); ax.grid(alpha=0.3)
    ax = axes[0, 1]
    ax.plot(t, trace.column("deviation_m"), "C3")
    ax.set_xlabel("t [s]"); ax.set_ylabel("ε [m]"); ax.grid(alpha=0.3)
    ax = axes[1, 0]
    ax.plot(t, trace.column("ay_mps2"), "C0", label="true ay")
    ax.plot(t, trace.column("vy_dot_mps2"), "C1", label="v̇y (thesis 'ay')")
    ax.axhline(1.47, color="k", ls=":", lw=1); ax.axhline(-1.47, color="k", ls=":", lw=1)
    ax.set_xlabel("t [s]"); ax.set_ylabel("[m/s²]"); ax.legend(); ax.grid(alpha=0.3)
    ax = axes[1, 1]
    ax.plot(t, trace.column("applied_steer_front_rad"), "C0", label="δf")
    ax.plot(t, trace.column("ref_steer_front_rad"), "C0--", lw=1, label="δf ref")
    ax.plot(t, trace.column("applied_steer_rear_rad"), "C2", label="δr")
    ax2 = ax.twinx()
    ax2.plot(t, trace.column("cmd_ax_mps2"), "C4", lw=1, label="ax")
    ax2.set_ylabel("ax [m/s²]")
    ax.set_xlabel("t [s]"); ax.set_ylabel("[rad]"); ax.legend(loc="upper left"); ax.grid(alpha=0.3)
    fig.suptitle(f"{scenario.name} · {controller} · {plant} — status {metrics['status']}, "
                 f"max ε {metrics['max_deviation_m']:.3f} m, max |ay| {metrics['max_abs_ay_mps2']:.2f}, "
                 f"max |v̇y| {metrics['max_abs_vy_dot_mps2']:.2f} m/s²")
    save_figure_atomic(fig, path, dpi=90)
