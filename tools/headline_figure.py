"""The headline run both ways, as the README's front picture: docs/headline.png.

    .venv/bin/python tools/headline_figure.py [--out docs/headline.png]

`python -m rcvsim run downhill_uturn` (the MuJoCo car at the thesis's constant 50 km/h) and the
same with `--set speed_profile.kind=limit`, drawn on one figure: the paths through the u-turn and
the true lateral acceleration against what the tyres give (μg). ~1 min. The figure's footer is
the provenance line of docs/README.md (command, commit, machine, versions).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402

import rcvsim  # noqa: E402
from rcvsim.review.plots import road_edges  # noqa: E402
from rcvsim.util.files import save_figure_atomic  # noqa: E402
from rcvsim.util.provenance import provenance_line  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
COMMAND = "python tools/headline_figure.py"
RUNS = (
    ("thesis: constant 13.89 m/s", (), "C3"),
    ("--set speed_profile.kind=limit", ("speed_profile.kind=limit",), "C2"),
)
# The u-turn and its exit: the 200 m straight before it carries no information.
_WINDOW_X_M = (170.0, 250.0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "headline.png")
    args = parser.parse_args()
    fig = Figure(figsize=(12, 5.2))
    path_ax, accel_ax = fig.subplots(
        1,
        2,
        gridspec_kw={"left": 0.06, "right": 0.98, "bottom": 0.2, "top": 0.86, "wspace": 0.18, "width_ratios": [1, 1.3]},
    )
    friction = None
    for k, (label, overrides, colour) in enumerate(RUNS):
        scenario = rcvsim.load_scenario("downhill_uturn", overrides=list(overrides))
        world = rcvsim.build_world(scenario, plant="mujoco")
        result = world.run()
        m = result.metrics
        friction = m["friction_limit_mps2"]
        trace = result.trace.arrays()
        if k == 0:
            centre = world.road.centreline.points_xy
            path_ax.plot(centre[:, 0], centre[:, 1], "k--", lw=0.8, label="path (centre line)")
            for left, right in road_edges(centre, 0.5 * scenario.road.width_m):
                path_ax.plot(left[:, 0], left[:, 1], color="0.6", lw=0.8, label="paved edge")
                path_ax.plot(right[:, 0], right[:, 1], color="0.6", lw=0.8)
        outcome = f"{m['status']}, max ε {m['max_deviation_m']:.2f} m, max ay {m['max_abs_ay_mps2']:.1f} m/s²"
        path_ax.plot(trace["x_m"], trace["y_m"], colour, lw=1.6, label=f"{label}: {outcome}")
        if m["status"] == "off_road":
            path_ax.plot([trace["x_m"][-1]], [trace["y_m"][-1]], "X", color=colour, ms=10, label="left the road")
        accel_ax.plot(trace["time_s"], trace["ay_mps2"], colour, lw=1.2, label=f"true ay, {label}")
    for sign in (1, -1):
        accel_ax.axhline(
            sign * friction,
            color="k",
            ls="--",
            lw=1,
            label=f"±μg {friction:.2f} m/s²: what the tyres give" if sign > 0 else None,
        )
    path_ax.set_xlim(*_WINDOW_X_M)
    path_ax.set_ylim(-8.0, 48.0)
    path_ax.set_aspect("equal", adjustable="box")
    path_ax.set_xlabel("X [m]")
    path_ax.set_ylabel("Y [m]")
    path_ax.grid(alpha=0.3)
    path_ax.legend(loc="upper left", fontsize=7)
    accel_ax.set_xlabel("t [s]")
    accel_ax.set_ylabel("true lateral acceleration ay [m/s²]")
    accel_ax.grid(alpha=0.3)
    accel_ax.legend(loc="lower left", fontsize=7)
    required = 13.89**2 / 18.45
    fig.suptitle(
        "python -m rcvsim run downhill_uturn: the thesis's 50 km/h u-turn (R 18.45 m) asks "
        f"~{required:.1f} m/s² of lateral acceleration, beyond μg {friction:.2f};\nthe bicycle-model MPC "
        "cannot know it and the MuJoCo car slides off the road. The speed profile slows the car "
        "and completes the run.",
        fontsize=10,
    )
    fig.text(0.01, 0.01, _wrapped(provenance_line(COMMAND)), fontsize=6, va="bottom", color="0.35")
    save_figure_atomic(fig, args.out, dpi=100)
    print(f"wrote {args.out}")
    return 0


def _wrapped(text: str, width: int = 230) -> str:
    """The provenance line on as few figure lines as fit its width."""
    words, lines, line = text.split(), [], ""
    for word in words:
        if len(line) + len(word) + 1 > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return "\n".join([*lines, line])


if __name__ == "__main__":
    raise SystemExit(main())
