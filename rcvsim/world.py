"""From a validated Scenario to the things a run needs: the path, the road, the start pose."""

from __future__ import annotations

import math

from mpc.params import VehicleParams
from mpc.reference import ReferencePath
from mpc.types import VehicleState
from rcvsim.config import ScenarioError
from rcvsim.path import Arc, Clothoid, Path, PathError, Straight, build_path, uturn_radius_m, uturn_segments
from rcvsim.path_csv import CsvPathError, load_path_csv
from rcvsim.road.road import Road, RoadError
from rcvsim.road.surface import SurfaceConfigError, surface_from_config
from rcvsim.scenario import Scenario

_SEGMENT_TYPES = {"straight": Straight, "arc": Arc, "clothoid": Clothoid}


def make_path(scenario: Scenario, params: VehicleParams) -> Path:
    spec = scenario.path
    try:
        if spec.kind == "csv":
            return load_path_csv(spec.csv_file, columns=spec.csv_columns, spacing_m=spec.spacing_m,
                                 heading_window=spec.heading_window)
        if spec.kind == "uturn":
            u = spec.uturn
            radius = uturn_radius_m(steer_fraction=u["steer_fraction"], wheelbase_m=params.wheelbase_m,
                                    steer_max_rad=params.steer_max_rad)
            segments = uturn_segments(radius_m=radius, lead_in_m=u["lead_in_m"], lead_out_m=u["lead_out_m"],
                                      transition_m=u["transition_m"], turn=u["turn"])
        else:
            segments = [_SEGMENT_TYPES[s["type"]](**{k: v for k, v in s.items() if k != "type"})
                        for s in spec.segments]
        return build_path(segments, start_xy_m=spec.start_xy_m, start_heading_rad=spec.start_heading_rad,
                          spacing_m=spec.spacing_m)
    except (PathError, CsvPathError) as exc:
        raise ScenarioError(f"{scenario.source.name}: path: {exc}") from None


def make_road(scenario: Scenario, path: Path) -> Road:
    try:
        surface = surface_from_config(scenario.surface, path=path)
        return Road(centreline=path, surface=surface, width_m=scenario.road.width_m,
                    shoulder_m=scenario.road.shoulder_m, friction=scenario.road.friction)
    except (SurfaceConfigError, RoadError) as exc:
        text = str(exc)
        raise ScenarioError(f"{scenario.source.name}: {text if text.startswith('surface') else 'road.' + text}") from None


def reference_path(path: Path) -> ReferencePath:
    return ReferencePath.from_points(path.points_xy, spacing_m=path.spacing_m, heading_rad=path.heading_rad)


def start_state(scenario: Scenario, path: Path) -> VehicleState:
    """At rest at the path's start, shifted sideways and turned as the scenario says."""
    x0, y0 = path.points_xy[0]
    heading = float(path.heading_rad[0])
    offset = scenario.start_lateral_offset_m
    return VehicleState(x_m=float(x0 - offset * math.sin(heading)), y_m=float(y0 + offset * math.cos(heading)),
                        yaw_rad=heading + scenario.start_heading_offset_rad, vx_mps=0.0)
