"""Add a road (collision geoms + visual mesh) to the world body of a `mujoco.MjSpec`.

Contact conventions (what the vehicle model can rely on):

* Collision geoms use the default class `ROAD_CLASS` ("road"): contype = conaffinity = 1 (the
  MuJoCo defaults), so any geom left at MuJoCo's default contype/conaffinity — e.g. the wheels
  — touches the road with nothing else to set. To keep a geom off the road give it
  contype = conaffinity = 0, or put it on other bits (e.g. 2/2) that do not overlap bit 0.
  The collision geoms are in geom group `ROAD_COLLISION_GROUP` (4), hidden by the default
  renderer/viewer options; the visual mesh is in group `ROAD_VISUAL_GROUP` (0) with
  contype = conaffinity = 0, so it never collides and ray casts can tell the two apart.
* Friction: geom friction is (sliding, torsional, rolling); by default
  (road.friction, 0.005, 0.0001). MuJoCo combines two geoms' friction by the element-wise
  maximum (unless `priority` differs), and condim by the maximum. When tyre forces come from a
  custom tyre model (applied with `xfrc_applied`/`mj_applyFT`), MuJoCo's contact should supply
  only normal force: pass `condim=1` here *and* use condim=1 on the wheels (otherwise the
  maximum wins and MuJoCo adds its own Coulomb friction), or pass a small `friction`.
* Sizes, solref/solimp and margin are MuJoCo defaults; set them on `spec.find_default("road")`
  after the call if the plant needs different contact softness.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
import trimesh

from rcvsim.road.budget import MAX_MESH_VERTICES, check_budget
from rcvsim.road.collision import (
    PlaneCollision,
    PrismChainCollision,
    RoadCollision,
    build_collision,
)
from rcvsim.road.mesh import build_road_mesh, build_surface_grid, lateral_step_m, road_half_width_m, road_mesh_columns
from rcvsim.road.stations import adaptive_stations
from rcvsim.util.errors import InputError

ROAD_CLASS = "road"
ROAD_CONTYPE = 1
ROAD_CONAFFINITY = 1
ROAD_COLLISION_GROUP = 4  # alone in its group: the car's collision geoms are in 3, and ray casts must see only the road
ROAD_VISUAL_GROUP = 0
ROAD_WHEEL_SURFACE_GROUP = 5
# Cross-sections of the wheel-surface mesh. Its facets are chords of the surface: 0.5 m apart
# (the visual mesh) they ripple by ~0.2-0.4 mm on a 3D road, which a tyre at 14 m/s feels as a
# 28 Hz washboard (+-0.15 m/s^2 of ay); 0.1 m apart the ripple is 25x smaller. The stations are
# adaptive (rcvsim.road.stations): as close as an estimated 0.03 mm error needs (ray casts
# measure <= 0.05 mm), from WHEEL_SURFACE_MIN_STATION_M on cross-slope ramps to
# WHEEL_SURFACE_MAX_STATION_M on straight constant-slope stretches, so the mesh grows with
# how much the surface bends and twists, not with the road's length.
WHEEL_SURFACE_MAX_ERROR_M = 3e-5
WHEEL_SURFACE_MIN_STATION_M = 0.02
WHEEL_SURFACE_MAX_STATION_M = 5.0
# Columns: the sections of rcvsim's surfaces are straight, so the lateral step only scales the
# twist error (a quad's non-planarity grows with its area); 0.875 m is the 7 m road's paved step
# in the visual mesh, which the wheel surface used before it was a plain grid.
WHEEL_SURFACE_LATERAL_STEP_M = 0.875
# The visual mesh: adaptive too, looser (no eye sees 1 mm or a 2 cm chord on a curve), never
# finer than the 0.5 m it had when it was uniform.
VISUAL_MAX_ERROR_M = 1e-3
VISUAL_MAX_PLAN_ERROR_M = 0.02
VISUAL_MIN_STATION_M = 0.5
VISUAL_MAX_STATION_M = 10.0
_TORSIONAL_FRICTION = 0.005
_ROLLING_FRICTION = 0.0001


class RoadSpecError(InputError):
    """Bad argument for adding a road to a MuJoCo spec."""


def _friction_triple(road, friction) -> list[float]:
    if friction is None:
        return [float(road.friction), _TORSIONAL_FRICTION, _ROLLING_FRICTION]
    values = np.asarray(friction, dtype=float)
    if values.shape != (3,) or not np.all(np.isfinite(values)) or np.any(values < 0.0):
        raise RoadSpecError(
            f"friction: must be three finite non-negative numbers (sliding, torsional, rolling), "
            f"got {friction!r}"
        )
    return values.tolist()


def _rgba(rgba) -> list[float]:
    values = np.asarray(rgba, dtype=float)
    if values.shape != (4,) or not np.all((values >= 0.0) & (values <= 1.0)):
        raise RoadSpecError(f"rgba: must be four numbers in [0, 1], got {rgba!r}")
    return values.tolist()


def _road_default(spec: mujoco.MjSpec, *, friction: list[float], condim: int) -> mujoco.MjsDefault:
    default = spec.find_default(ROAD_CLASS)
    if default is not None:
        raise RoadSpecError(
            f"spec already has a default class {ROAD_CLASS!r}; add one road per spec"
        )
    default = spec.add_default(ROAD_CLASS, spec.default)
    default.geom.contype = ROAD_CONTYPE
    default.geom.conaffinity = ROAD_CONAFFINITY
    default.geom.group = ROAD_COLLISION_GROUP
    default.geom.friction = friction
    default.geom.condim = condim
    return default


def add_road_to_spec(
    spec: mujoco.MjSpec,
    road,
    *,
    collision: RoadCollision | None = None,
    visual: bool = True,
    visual_mesh: trimesh.Trimesh | None = None,
    rgba: tuple[float, float, float, float] | None = None,
    friction: tuple[float, float, float] | None = None,
    condim: int = 3,
    name_prefix: str = "road",
    wheel_surface: bool = False,
    progress: Callable[[float], None] | None = None,
) -> None:
    """Add road collision geoms (and, if visual, its visual mesh) to spec.worldbody.

    collision: prebuilt `build_collision(road)` result; built with defaults when None.
    visual_mesh: prebuilt `build_road_mesh(road)`; built on visual_stations when None and visual.
    rgba: None draws the mesh in its own colours: MuJoCo meshes carry no vertex colours, so
        the faces are split by colour (asphalt, paint, shoulders) into one mesh geom each,
        named f"{name_prefix}_visual_{k}". Given rgba, one geom f"{name_prefix}_visual" in
        that colour.
    friction: geom friction (sliding, torsional, rolling); None uses road.friction (see module
        docstring on how MuJoCo combines it with the wheels').
    condim: contact dimensionality of road geoms, one of 1, 3, 4, 6.
    wheel_surface: also add f"{name_prefix}_wheel_surface", the surface a plant ray-casts its
        wheels onto (group ROAD_WHEEL_SURFACE_GROUP, never colliding): the exact plane for a
        planar road, else a triangulated surface grid (build_surface_grid) at
        wheel_surface_stations and wheel_surface_offsets (every vertex on the surface, shared between neighbouring
        sections, so heights are continuous, unlike the hull tops of a prism chain, which step
        by up to ~1 mm at seams).
    progress: called with the fraction (0-1) of the work done after each part (a long road
        takes seconds: rcvsim.util.progress.ProgressBar.update).
    Geom and asset names start with name_prefix. One road per spec (one "road" class).
    """
    report = progress or (lambda fraction: None)
    report(0.0)
    if condim not in (1, 3, 4, 6):
        raise RoadSpecError(f"condim: must be one of 1, 3, 4, 6, got {condim!r}")
    if not name_prefix or not isinstance(name_prefix, str):
        raise RoadSpecError(f"name_prefix: must be a non-empty string, got {name_prefix!r}")
    friction_values = _friction_triple(road, friction)
    rgba_values = None if rgba is None else _rgba(rgba)
    if collision is None:
        collision = build_collision(road)
    report(0.4)
    if not isinstance(collision, (PlaneCollision, PrismChainCollision)):
        raise RoadSpecError(
            f"collision: must be a PlaneCollision or PrismChainCollision, "
            f"got {type(collision).__name__}"
        )
    default = _road_default(spec, friction=friction_values, condim=condim)

    if isinstance(collision, PlaneCollision):
        _add_plane(spec, collision, default=default, name=f"{name_prefix}_plane")
    else:
        _add_prisms(spec, collision, default=default, name_prefix=name_prefix)
    report(0.5)

    if visual:
        if visual_mesh is None:
            stations = visual_stations(road)
            columns = road_mesh_columns(road)
            check_budget(what="visual mesh vertices", needed=len(stations) * columns, budget=MAX_MESH_VERTICES,
                         detail=f"{len(stations):,} sections x {columns} columns; or set plant.mujoco.visual_road: "
                                f"false when not rendering")
            visual_mesh = build_road_mesh(road, stations_s_m=stations)
        mesh = visual_mesh
        _add_visual_mesh(spec, mesh, rgba=rgba_values, name=f"{name_prefix}_visual")
    report(0.6)
    if wheel_surface:
        surface_mesh = None
        if isinstance(collision, PrismChainCollision):
            offsets = wheel_surface_offsets(road)
            stations = wheel_surface_stations(road)
            check_budget(what="wheel-surface mesh vertices", needed=len(stations) * len(offsets),
                         budget=MAX_MESH_VERTICES, detail=f"{len(stations):,} sections x {len(offsets)} columns")
            surface_mesh = build_surface_grid(road, stations_s_m=stations, lateral_offsets_m=offsets)
        _add_wheel_surface(spec, collision, surface_mesh, name=f"{name_prefix}_wheel_surface")
    report(1.0)


def wheel_surface_offsets(road) -> np.ndarray:
    """Lateral offsets (C,) of the wheel-surface mesh's columns: even, across paved width and
    shoulders, at most WHEEL_SURFACE_LATERAL_STEP_M apart."""
    half = road_half_width_m(road)
    n = int(np.ceil(2.0 * half / WHEEL_SURFACE_LATERAL_STEP_M - 1e-9)) + 1
    return np.linspace(-half, half, max(n, 2))


def wheel_surface_stations(road) -> np.ndarray:
    """Cross-section arc lengths (S,) of the wheel-surface mesh; see WHEEL_SURFACE_MAX_ERROR_M."""
    offsets = wheel_surface_offsets(road)
    return adaptive_stations(road, half_width_m=road_half_width_m(road), lateral_step_m=float(offsets[1] - offsets[0]),
                             max_error_m=WHEEL_SURFACE_MAX_ERROR_M, min_station_m=WHEEL_SURFACE_MIN_STATION_M,
                             max_station_m=WHEEL_SURFACE_MAX_STATION_M)


def visual_stations(road) -> np.ndarray:
    """Cross-section arc lengths (S,) of the visual mesh add_road_to_spec builds."""
    return adaptive_stations(road, half_width_m=road_half_width_m(road), lateral_step_m=lateral_step_m(road),
                             max_error_m=VISUAL_MAX_ERROR_M, max_plan_error_m=VISUAL_MAX_PLAN_ERROR_M,
                             min_station_m=VISUAL_MIN_STATION_M, max_station_m=VISUAL_MAX_STATION_M)


# Not fully transparent: mj_ray skips geoms with alpha 0. Group 5 is hidden by default.
_WHEEL_SURFACE_RGBA = [0.3, 0.6, 0.9, 0.3]


def _add_wheel_surface(spec: mujoco.MjSpec, collision: RoadCollision,
                       mesh: tuple[np.ndarray, np.ndarray] | None, *, name: str) -> None:
    if isinstance(collision, PlaneCollision):
        _add_plane(spec, collision, name=name, contype=0, conaffinity=0,
                   group=ROAD_WHEEL_SURFACE_GROUP, rgba=_WHEEL_SURFACE_RGBA)
        return
    vertices, faces = mesh
    _add_surface_part(spec, vertices, faces, rgba=_WHEEL_SURFACE_RGBA, name=name, group=ROAD_WHEEL_SURFACE_GROUP)


def _add_plane(spec: mujoco.MjSpec, plane: PlaneCollision, *, name: str, **geom_attributes) -> None:
    """An infinite plane geom through plane.point_m; geom_attributes: default, contype, ... ."""
    quat = np.zeros(4)
    mujoco.mju_quatZ2Vec(quat, np.asarray(plane.normal, dtype=float))
    # size (0, 0, spacing): an infinite plane; the spacing only affects how it is drawn.
    spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 1.0],
        pos=np.asarray(plane.point_m, dtype=float).tolist(),
        quat=quat.tolist(),
        **geom_attributes,
    )


def _add_prisms(spec: mujoco.MjSpec, chain: PrismChainCollision, *, default, name_prefix: str) -> None:
    for index, vertices in enumerate(chain.vertices_m):
        mesh_name = f"{name_prefix}_prism_{index:05d}"
        # Vertices only: MuJoCo builds the convex hull, which is exactly the prism we want.
        spec.add_mesh(name=mesh_name, uservert=vertices.ravel().tolist())
        spec.worldbody.add_geom(
            default=default,
            name=mesh_name,
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh_name,
        )


def _add_visual_mesh(
    spec: mujoco.MjSpec, mesh: trimesh.Trimesh, *, rgba: list[float] | None, name: str
) -> None:
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if rgba is not None:
        _add_surface_part(spec, vertices, faces, rgba=rgba, name=name)
        return
    face_rgba = np.asarray(mesh.visual.vertex_colors, dtype=np.uint8)[faces[:, 0]]
    colours, face_colour = np.unique(face_rgba, axis=0, return_inverse=True)
    for k, colour in enumerate(colours):
        part = faces[face_colour.reshape(-1) == k]
        used, local = np.unique(part, return_inverse=True)
        _add_surface_part(
            spec,
            vertices[used],
            local.reshape(part.shape),
            rgba=(colour / 255.0).tolist(),
            name=f"{name}_{k}",
        )


def _add_surface_part(
    spec: mujoco.MjSpec, vertices: np.ndarray, faces: np.ndarray, *, rgba: list[float], name: str,
    group: int = ROAD_VISUAL_GROUP,
) -> None:
    """One mesh geom that never collides: vertices (V, 3), faces (F, 3)."""
    asset = spec.add_mesh(name=name, uservert=vertices.ravel().tolist(), userface=faces.ravel().tolist())
    # An open ribbon has no volume; shell inertia keeps the compiler from rejecting it.
    asset.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
    spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=name,
        contype=0,
        conaffinity=0,
        group=group,
        rgba=rgba,
    )


def _geomgroup(group: int) -> np.ndarray:
    mask = np.zeros(6, dtype=np.uint8)
    mask[group] = 1
    return mask


def wheel_surface_geomgroup() -> np.ndarray:
    """mj_ray geomgroup mask (6,) uint8 that sees only the wheel-surface geom's group."""
    return _geomgroup(ROAD_WHEEL_SURFACE_GROUP)


def collision_geomgroup() -> np.ndarray:
    """mj_ray geomgroup mask (6,) uint8 that sees only the road collision geoms' group."""
    return _geomgroup(ROAD_COLLISION_GROUP)


def measure_collision_error(
    model: mujoco.MjModel,
    road,
    *,
    rng: np.random.Generator,
    n_points: int = 2000,
    include_shoulders: bool = False,
) -> np.ndarray:
    """Ray-cast the compiled road collision from above at random road points.

    Points are uniform in arc length and in lateral offset across the paved width (plus
    shoulders if include_shoulders). Returns (n_points,) hit height minus
    road.surface.height_m at the same (x, y); NaN where the ray misses.
    """
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    path = road.centreline
    half = road_half_width_m(road, include_shoulders=include_shoulders)
    s = rng.uniform(0.0, path.length_m, n_points)
    offset = rng.uniform(-half, half, n_points)
    centre = np.asarray(path.point_at(s), dtype=float).reshape(n_points, 2)
    heading = np.asarray(path.heading_at(s), dtype=float).reshape(n_points)
    xy = centre + offset[:, None] * np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
    z_true = np.asarray(road.surface.height_m(xy[:, 0], xy[:, 1]), dtype=float).reshape(n_points)
    start_z = z_true + 1.0
    down = np.array([0.0, 0.0, -1.0])
    groups = collision_geomgroup()
    geom_id = np.zeros(1, dtype=np.int32)
    errors = np.full(n_points, np.nan)
    for k in range(n_points):
        distance = mujoco.mj_ray(
            model, data, np.array([xy[k, 0], xy[k, 1], start_z[k]]), down, groups, 1, -1, geom_id
        )
        if distance >= 0.0:
            errors[k] = start_z[k] - distance - z_true[k]
    return errors
