"""Benchmark MujocoPlant: simulated seconds per wall-clock second on one core.

Usage: python tools/bench_mujoco_plant.py [--seconds 20] [--ts 0.03]
Drives a simple curvature-feed-forward path follower (not an MPC; its cost is included, ~5 %)
along each road's centre line at 10 m/s: a flat plane, a 10 % inclined plane and a banked,
sloped s-curve on a prism chain; prints the real-time factor and the outcome of each. The closed
loop budget is 10x real time including the MPC (~2 ms per 0.03 s step), i.e. physics must stay
under ~35 ms per simulated second (real-time factor > ~29).
"""

from __future__ import annotations

import argparse
import math
import time

from mpc.params import load_vehicle_params
from mpc.types import Command, VehicleState
from rcvsim.paths.path import Arc, Clothoid, Straight, build_path
from rcvsim.plants.mujoco.plant import MujocoPlant
from rcvsim.road.road import Road
from rcvsim.road.surface import FlatSurface, InclinedPlane, PathProfileSurface


def roads() -> dict[str, Road]:
    straight = build_path([Straight(2000.0)], start_xy_m=(-100.0, 0.0), spacing_m=1.0)
    s_curve = build_path(
        [
            Straight(20.0),
            Clothoid(40.0, 1 / 40.0),
            Arc(40.0, 0.8),
            Clothoid(40.0, -1 / 40.0),
            Arc(40.0, -0.8),
            Clothoid(40.0, 0.0),
            Straight(300.0),
        ],
        spacing_m=0.1,
    )
    banked = PathProfileSurface(
        path=s_curve,
        grade_profile=[(0.0, 0.0), (100.0, 0.04), (300.0, 0.0)],
        cross_slope_profile=[(0.0, 0.0), (60.0, 0.05), (140.0, -0.05), (220.0, 0.0)],
    )
    return {
        "flat plane": Road(centreline=straight, surface=FlatSurface(), width_m=400.0),
        "10 % inclined plane": Road(
            centreline=straight, surface=InclinedPlane(grade=0.1, downhill_heading_rad=0.0), width_m=400.0
        ),
        "banked s-curve (prism chain)": Road(centreline=s_curve, surface=banked, width_m=20.0),
    }


def bench(road: Road, *, seconds: float, ts: float) -> tuple[float, int, str]:
    params = load_vehicle_params()
    plant = MujocoPlant(road=road, params=params, visual_road=False)
    path = road.centreline
    start_xy = path.point_at(5.0)
    obs = plant.reset(
        initial_state=VehicleState(float(start_xy[0]), float(start_xy[1]), float(path.heading_at(5.0)), 10.0)
    )
    steps = int(round(seconds / ts))
    hint = None
    start = time.perf_counter()
    for _ in range(steps):
        s = obs.state
        proj = path.project(s.x_m, s.y_m, hint_index=hint)
        hint = proj.index
        heading_error = math.remainder(float(path.heading_at(proj.s_m)) - s.yaw_rad, 2.0 * math.pi)
        delta = (
            params.wheelbase_m * float(path.curvature_at(proj.s_m)) + 0.5 * heading_error - 0.1 * proj.lateral_offset_m
        )
        obs = plant.advance(Command(0.5 * (10.0 - s.vx_mps), delta), duration_s=ts)
        if obs.status.value != "ok" or proj.s_m > path.length_m - 10.0:
            break
    wall = time.perf_counter() - start
    outcome = obs.status.value + (f" ({obs.status_reason})" if obs.status_reason else "")
    return obs.time_s / wall, plant.model.ngeom, f"{outcome}, {obs.time_s:.1f} s simulated"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per road")
    parser.add_argument("--ts", type=float, default=0.03, help="control period (advance duration), s")
    args = parser.parse_args()
    for name, road in roads().items():
        factor, ngeom, outcome = bench(road, seconds=args.seconds, ts=args.ts)
        print(
            f"{name:30s} {factor:6.1f} sim-s per wall-s ({1000.0 / factor:5.1f} ms per sim-s, {ngeom} geoms): {outcome}"
        )


if __name__ == "__main__":
    main()
