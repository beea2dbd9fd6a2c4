"""From a validated Scenario to the things a run needs: the path, the road, the start pose."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from mpc.params import VehicleParams, load_vehicle_params
from mpc.reference import ReferencePath
from mpc.types import VehicleState
from rcvsim.inputs.scenario import Scenario
from rcvsim.paths.path import Arc, Clothoid, Path, Straight, build_path, uturn_radius_m, uturn_segments
from rcvsim.paths.path_csv import load_path_csv
from rcvsim.paths.path_fit import PathFitError, check_drivable, min_turn_radius_m
from rcvsim.paths.speed_profile import SpeedProfile, SpeedProfileError
from rcvsim.paths.speed_profile import make_speed_profile as make_profile
from rcvsim.road.road import Road
from rcvsim.road.surface import PathProfileSurface, surface_from_config
from rcvsim.util.config import ScenarioError
from rcvsim.util.errors import InputError

_SEGMENT_TYPES = {"straight": Straight, "arc": Arc, "clothoid": Clothoid}


def make_path(scenario: Scenario, params: VehicleParams) -> Path:
    spec = scenario.path
    if spec.kind == "opendrive":
        return _opendrive_path(scenario)
    try:
        if spec.kind == "csv":
            path = load_path_csv(spec.csv_file, columns=spec.csv_columns, spacing_m=spec.spacing_m,
                                 conditioning=spec.csv_conditioning, noise_m=spec.csv_noise_m,
                                 closed=spec.csv_closed, heading_window=spec.heading_window,
                                 refine=spec.csv_refine)
            # Nothing drives on a fit the car cannot turn through, or one made of noise.
            check_drivable(path, min_radius_m=car_min_turn_radius_m(params), what="the RCV")
            return path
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
    except PathFitError as exc:   # the recording's fit: the file is named (a CsvPathError names it itself)
        raise ScenarioError(scenario.blamed(f"path.csv: {spec.csv_file.name}: {exc}")) from None
    except InputError as exc:     # the path builders' and the recording reader's (PathError, CsvPathError)
        raise ScenarioError(scenario.blamed(f"path: {exc}")) from None


def car_min_turn_radius_m(params: VehicleParams) -> float:
    """The RCV's tightest turn at full lock, rear wheels steering against the front (it has
    four-wheel steering; a two-wheel-steering controller cannot reach it)."""
    return min_turn_radius_m(wheelbase_m=params.wheelbase_m, steer_max_rad=params.steer_max_rad,
                             rear_steer_max_rad=params.steer_max_rad)


def _opendrive_path(scenario: Scenario) -> Path:
    # Imported here: the reader (and the mesh helpers its surface uses) only for OpenDRIVE roads.
    from rcvsim.opendrive import load_opendrive_path

    spec = scenario.path
    try:
        return load_opendrive_path(spec.opendrive_file, road_ids=spec.opendrive_roads, lane=spec.opendrive_lane,
                                   spacing_m=spec.spacing_m)
    except InputError as exc:   # the reader's (OpenDriveError, ChainError) and the path's (PathError)
        raise ScenarioError(scenario.blamed(f"path.opendrive: {exc}")) from None


# A cross-section must end this far inside the tightest turn's centre of curvature.
_CURVE_CLEARANCE_M = 0.5


def fitting_shoulder_m(scenario: Scenario, path: Path) -> tuple[float, str | None]:
    """The shoulder width the path's tightest turn leaves room for, and a warning if it had
    to be narrowed. A road's cross-section cannot reach past the centre of curvature of its
    centre line (the surface would fold over itself); the paved width must fit, or the scenario
    is an error."""
    max_curvature = float(np.max(np.abs(path.curvature_1pm), initial=0.0))
    if max_curvature <= 0.0:
        return scenario.road.shoulder_m, None
    radius = 1.0 / max_curvature
    half_paved = 0.5 * scenario.road.width_m
    room = radius - _CURVE_CLEARANCE_M - half_paved
    if room <= 0.0:
        hint = (" (the thesis's heading averaging keeps the recording's noise in the curvature; "
                "path.csv.conditioning: spline removes it)"
                if path.fit is not None and path.fit.method == "thesis" else "")
        car_radius = car_min_turn_radius_m(load_vehicle_params())
        if radius < car_radius:
            # No width fits a turn the car cannot drive: it is the path that is wrong there.
            peak = int(np.argmax(np.abs(path.curvature_1pm)))
            fitted = path.fit is not None and hasattr(path.fit, "row_at")
            row = path.fit.row_at(float(path.s_m[peak])) if fitted else None
            hint += (f"; the path's radius, not the width, is the cause: R {radius:.2f} m at s "
                     f"{path.s_m[peak]:.1f} m{f' (near recorded row {row})' if row is not None else ''} is tighter "
                     f"than the RCV turns (R {car_radius:.2f} m)")
        else:
            hint += f"; a paved width below {2.0 * (radius - _CURVE_CLEARANCE_M):.2f} m fits"
        raise ScenarioError(scenario.blamed(f"road.width_m: half the paved width ({half_paved:g} m) "
                                            f"must be less than the tightest turn radius of the path "
                                            f"({radius:.2f} m) minus {_CURVE_CLEARANCE_M:g} m{hint}"))
    if scenario.road.shoulder_m <= room:
        return scenario.road.shoulder_m, None
    return room, (f"road.shoulder_m: narrowed from {scenario.road.shoulder_m:g} m to {room:.2f} m, "
                  f"the room the path's tightest turn (R {radius:.2f} m) leaves")


def make_road(scenario: Scenario, path: Path, *, warnings: list[str] | None = None,
              surface_mesh: bool = True) -> Road:
    """The scenario's road on `path`. surface_mesh: the road will be built as a surface (the
    MuJoCo plant, the road export): a shoulder too wide for the tightest turn is then narrowed
    and the reason appended to `warnings`. Without it (the bicycle plant needs only the centre
    line and the widths) the shoulder stays as given. An OpenDRIVE road's paved width is the
    file's (OpenDriveImport.paved_width_m) unless the scenario gives road.width_m."""
    scenario = _with_file_width(scenario, path)
    shoulder = scenario.road.shoulder_m
    if surface_mesh:
        shoulder, warning = fitting_shoulder_m(scenario, path)
        if warning is not None and warnings is not None:
            warnings.append(warning)
    try:
        surface = _recorded_surface(scenario, path) or _configured_surface(scenario.surface, path=path)
        return Road(centreline=path, surface=surface, width_m=scenario.road.width_m,
                    shoulder_m=shoulder, friction=scenario.road.friction)
    except InputError as exc:   # the surface's (SurfaceConfigError) and the road's (RoadError)
        text = str(exc)
        raise ScenarioError(scenario.blamed(text if text.startswith("surface") else f"road.{text}")) from None


def _configured_surface(config, *, path: Path):
    """The scenario's `surface:`: an OpenDRIVE road's own (its one key is checked by the scenario,
    which also requires path.opendrive), else rcvsim.road.surface's."""
    if isinstance(config, Mapping) and config.get("type") == "opendrive":
        from rcvsim.opendrive import OpenDriveSurface  # noqa: PLC0415 - only OpenDRIVE roads need the reader

        return OpenDriveSurface(path=path)
    return surface_from_config(config, path=path)


def _recorded_surface(scenario: Scenario, path: Path):
    """A recording with a height column drives its own grade when the scenario's surface is
    the (default) flat one: a profile surface whose grade follows the smoothed heights."""
    knots = getattr(path.fit, "grade_knots", None)
    if not knots or scenario.surface.get("type") != "flat":
        return None
    return PathProfileSurface(path=path, grade_profile=knots, cross_slope_profile=[(0.0, 0.0)])


def _with_file_width(scenario: Scenario, path: Path) -> Scenario:
    """scenario with road.width_m from the OpenDRIVE file, unless the scenario sets it."""
    road_section = scenario.raw.get("road")
    given = isinstance(road_section, dict) and "width_m" in road_section
    if scenario.path.kind != "opendrive" or given:
        return scenario
    width = path.fit.paved_width_m
    if not width > 0.0:
        raise ScenarioError(scenario.blamed(f"road.width_m: lane {path.fit.lane_id} is at the edge of "
                                            f"the road in {path.fit.file_name}; set road.width_m"))
    return dataclasses.replace(scenario, road=dataclasses.replace(scenario.road, width_m=width))


def make_speed_profile(scenario: Scenario, path: Path, road: Road, params: VehicleParams, *,
                       ax_rate_max_mps3: float) -> SpeedProfile:
    """The scenario's speed profile over the path (constant: the thesis's one speed).

    ax_rate_max_mps3: the driving controller's |dax/dt| limit, which bounds the profile's jerk."""
    try:
        return make_profile(scenario.speed_profile, path=path, top_speed_mps=scenario.speed_mps,
                            friction=scenario.road.friction, gravity_mps2=params.gravity_mps2,
                            # The mpc: section's |ax| limit, which the baselines share.
                            ax_max_mps2=scenario.baselines.ax_max_mps2, ax_rate_max_mps3=ax_rate_max_mps3,
                            start_speed_mps=start_state(scenario, path).vx_mps, surface=road.surface)
    except SpeedProfileError as exc:
        raise ScenarioError(f"{scenario.source.name}: {exc}") from None


def reference_path(path: Path, profile: SpeedProfile | None = None) -> ReferencePath:
    """The controllers' view of the path; a varying speed profile travels with it as data."""
    varying = profile is not None and profile.kind != "constant"
    return ReferencePath.from_points(path.points_xy, spacing_m=path.spacing_m, heading_rad=path.heading_rad,
                                     speed_mps=profile.speed_mps if varying else None,
                                     accel_mps2=profile.accel_mps2 if varying else None)


def start_state(scenario: Scenario, path: Path) -> VehicleState:
    """At rest at the path's start, shifted sideways and turned as the scenario says."""
    x0, y0 = path.points_xy[0]
    heading = float(path.heading_rad[0])
    offset = scenario.start_lateral_offset_m
    return VehicleState(x_m=float(x0 - offset * math.sin(heading)), y_m=float(y0 + offset * math.cos(heading)),
                        yaw_rad=heading + scenario.start_heading_offset_rad, vx_mps=0.0)
