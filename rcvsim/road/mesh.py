"""Visual road mesh: a coloured triangle ribbon lying on the road surface.

The ribbon follows the centre line of a `Road` and spans the paved width plus both shoulders.
Every vertex sits exactly on `road.surface.height_m(x, y)`, so the mesh is the surface sampled
at stations along the path and at lateral offsets across it. Paint (edge lines and a centre
line) and shoulders are separate vertex bands with their own colours, so colour boundaries stay
sharp instead of being blended across a triangle. The mesh is for viewing (Rerun, MuJoCo
rendering, export); MuJoCo collisions use `rcvsim.road.collision` instead.

Lateral offsets are measured along the left normal of the centre line (ISO 8855: positive to
the left of the direction of travel).
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

import numpy as np
import trimesh

from rcvsim.road.surface import normal_from_gradient
from rcvsim.util.errors import InputError
from rcvsim.util.files import write_bytes_atomic
from rcvsim.util.numbers import real_number

EXPORT_SUFFIXES = (".obj", ".ply", ".stl", ".glb")

ASPHALT_RGBA = (72, 72, 76, 255)
SHOULDER_RGBA = (150, 146, 134, 255)
PAINT_RGBA = (236, 236, 230, 255)

EDGE_LINE_WIDTH_M = 0.15
CENTRE_LINE_WIDTH_M = 0.12
# Beyond the shoulder-long run-off Road.is_on_road allows past each end: the car overhang.
RUN_OFF_EXTRA_M = 3.0


class RoadMeshError(InputError):
    """Bad argument for building or exporting a road mesh."""


@dataclasses.dataclass(frozen=True)
class _Band:
    """A strip of the cross-section between two lateral offsets, drawn in one colour."""

    left_m: float
    right_m: float
    rgba: tuple[int, int, int, int]
    evenly_sampled: bool = False  # True: own even spacing; False: take the paved samples inside


def road_half_width_m(road, *, include_shoulders: bool = True) -> float:
    """Half of the modelled road width: paved half width plus one shoulder if included."""
    return 0.5 * road.width_m + (road.shoulder_m if include_shoulders else 0.0)


def station_grid(length_m: float, *, station_m: float) -> np.ndarray:
    """Evenly spaced stations covering [0, length_m] with spacing at most station_m, shape (S,)."""
    station_m = real_number(station_m, name="station_m", error=RoadMeshError, positive=True)
    n_intervals = max(1, int(np.ceil(length_m / station_m - 1e-9)))
    return np.linspace(0.0, length_m, n_intervals + 1)


def check_offsets_fit_path(road, *, half_width_m: float) -> None:
    """Raise if the cross-section reaches past the centre of curvature somewhere on the path.

    Beyond that point consecutive cross-sections cross each other and the ribbon folds over.
    """
    max_curvature_1pm = float(np.max(np.abs(road.centreline.curvature_1pm), initial=0.0))
    if max_curvature_1pm * half_width_m >= 1.0:
        raise RoadMeshError(
            f"road half width {half_width_m:.3f} m (paved + shoulder) must be smaller than the "
            f"tightest turn radius {1.0 / max_curvature_1pm:.3f} m of the centre line"
        )


def run_off_m(road) -> float:
    """How far the road surface continues past either end of its centre line: the shoulder
    (what Road.is_on_road allows past an end) plus room for the car's overhang, so a car that
    starts at the path's first point has all four wheels on the road."""
    return road.shoulder_m + RUN_OFF_EXTRA_M


def road_stations(road, *, station_m: float) -> np.ndarray:
    """Stations from -run_off_m to length_m + run_off_m, spacing at most station_m, shape (S,)."""
    extra = run_off_m(road)
    return station_grid(road.centreline.length_m + 2.0 * extra, station_m=station_m) - extra


def centre_line_at(path, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre-line points (S, 2) and headings (S,) at s_m, continued straight along the end
    tangents for s_m < 0 and s_m > length_m."""
    s_m = np.asarray(s_m, dtype=float)
    clamped = np.clip(s_m, 0.0, path.length_m)
    xy = np.asarray(path.point_at(clamped), dtype=float).reshape(s_m.shape[0], 2)
    heading = np.asarray(path.heading_at(clamped), dtype=float).reshape(s_m.shape[0])
    beyond = s_m - clamped
    xy = xy + beyond[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    return xy, heading


def sample_road_points(road, *, s_m: np.ndarray, lateral_offsets_m: np.ndarray) -> np.ndarray:
    """Points on the road surface at stations s_m and lateral offsets (positive left).

    s_m: (S,) arc lengths along the centre line; lateral_offsets_m: (L,).
    Returns (S, L, 3) world points [x, y, z] with z = road.surface.height_m(x, y).
    """
    s_m, offsets, xy = _section_xy(road, s_m=s_m, lateral_offsets_m=lateral_offsets_m)
    if defined_along_centreline(road):
        z = np.asarray(road.surface.height_on_path_m(s_m[:, None], offsets[None, :]), dtype=float)
    else:
        z = np.asarray(road.surface.height_m(xy[..., 0], xy[..., 1]), dtype=float)
    return _with_height(xy, z)


def sample_road_points_and_normals(road, *, s_m: np.ndarray, lateral_offsets_m: np.ndarray
                                   ) -> tuple[np.ndarray, np.ndarray]:
    """sample_road_points and the (S, L, 3) unit upward surface normals there; a surface
    given along the centre line yields both from one evaluation (height_and_gradient_on_path)."""
    s_m, offsets, xy = _section_xy(road, s_m=s_m, lateral_offsets_m=lateral_offsets_m)
    if defined_along_centreline(road):
        z, gx, gy = road.surface.height_and_gradient_on_path(s_m[:, None], offsets[None, :])
        points = _with_height(xy, np.asarray(z, dtype=float))
        return points, normal_from_gradient(np.asarray(gx, dtype=float), np.asarray(gy, dtype=float))
    points = _with_height(xy, np.asarray(road.surface.height_m(xy[..., 0], xy[..., 1]), dtype=float))
    return points, np.asarray(road.surface.normal(points[..., 0], points[..., 1]), dtype=float)


def _section_xy(road, *, s_m, lateral_offsets_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s_m (S,), offsets (L,), plan points (S, L, 2)) of the cross-sections."""
    s_m = np.asarray(s_m, dtype=float)
    offsets = np.asarray(lateral_offsets_m, dtype=float)
    centre_xy, heading = centre_line_at(road.centreline, s_m)
    left_xy = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
    return s_m, offsets, centre_xy[:, None, :] + offsets[None, :, None] * left_xy[:, None, :]


def _with_height(xy: np.ndarray, z: np.ndarray) -> np.ndarray:
    return np.concatenate([xy, z.reshape(xy.shape[:2])[..., None]], axis=-1)


def defined_along_centreline(road) -> bool:
    """True when the road's surface is given in the centre line's own (s, n) coordinates
    (PathProfileSurface on road.centreline): sample points then need no projection."""
    return (hasattr(road.surface, "height_on_path_m")
            and getattr(road.surface, "path", None) is road.centreline)


def _bands(road, *, include_shoulders: bool) -> list[_Band]:
    """Cross-section bands from right (negative offset) to left."""
    half = 0.5 * road.width_m
    edge = min(EDGE_LINE_WIDTH_M, 0.25 * half)
    centre = min(0.5 * CENTRE_LINE_WIDTH_M, 0.25 * half)
    bands = [
        _Band(-half, -half + edge, PAINT_RGBA),
        _Band(-half + edge, -centre, ASPHALT_RGBA),
        _Band(-centre, centre, PAINT_RGBA),
        _Band(centre, half - edge, ASPHALT_RGBA),
        _Band(half - edge, half, PAINT_RGBA),
    ]
    if include_shoulders and road.shoulder_m > 0.0:
        bands.insert(0, _Band(-half - road.shoulder_m, -half, SHOULDER_RGBA, evenly_sampled=True))
        bands.append(_Band(half, half + road.shoulder_m, SHOULDER_RGBA, evenly_sampled=True))
    return bands


def _band_offsets(band: _Band, *, paved_offsets_m: np.ndarray, step_m: float) -> np.ndarray:
    """Lateral sample offsets inside one band: its edges plus paved samples or even spacing."""
    inside = paved_offsets_m[(paved_offsets_m > band.left_m) & (paved_offsets_m < band.right_m)]
    if band.evenly_sampled:
        n = max(1, int(np.ceil((band.right_m - band.left_m) / step_m - 1e-9)))
        inside = np.linspace(band.left_m, band.right_m, n + 1)[1:-1]
    return np.concatenate([[band.left_m], inside, [band.right_m]])


def build_surface_grid(road, *, stations_s_m: np.ndarray, lateral_offsets_m: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """An uncoloured surface mesh on a grid: vertices (S*C, 3) at every station and lateral
    offset (increasing, right to left) on the surface, faces (2 (S-1)(C-1), 3) wound
    counter-clockwise seen from above, each quad split along the same diagonal as
    build_road_mesh's."""
    offsets = np.asarray(lateral_offsets_m, dtype=float)
    points = sample_road_points(road, s_m=np.asarray(stations_s_m, dtype=float), lateral_offsets_m=offsets)
    n_stations, n_columns = points.shape[:2]
    return points.reshape(-1, 3), _grid_faces(n_stations=n_stations, n_columns=n_columns,
                                              quad_columns=np.arange(n_columns - 1))


def _grid_faces(*, n_stations: int, n_columns: int, quad_columns: np.ndarray) -> np.ndarray:
    """Faces (2 (S-1) Q, 3) of the quads between neighbouring stations whose right column is
    one of quad_columns (Q,), counter-clockwise seen from above: first every quad's
    (v00, v10, v11) triangle, then every quad's (v00, v11, v01)."""
    v00 = (np.arange(n_stations - 1)[:, None] * n_columns + quad_columns[None, :]).ravel()
    v01 = v00 + 1  # one column to the left
    v10 = v00 + n_columns  # next station
    v11 = v10 + 1
    return np.concatenate([np.stack([v00, v10, v11], axis=-1), np.stack([v00, v11, v01], axis=-1)], axis=0)


def _mesh_offsets(road, *, lateral_samples: int, include_shoulders: bool) -> tuple[list[_Band], list[np.ndarray]]:
    """build_road_mesh's cross-section bands (right to left) and each one's lateral offsets."""
    half = 0.5 * road.width_m
    paved_offsets = np.linspace(-half, half, lateral_samples)
    step = lateral_step_m(road, lateral_samples=lateral_samples)
    bands = _bands(road, include_shoulders=include_shoulders)
    return bands, [_band_offsets(b, paved_offsets_m=paved_offsets, step_m=step) for b in bands]


def road_mesh_columns(road, *, lateral_samples: int = 9, include_shoulders: bool = True) -> int:
    """Vertices per cross-section of build_road_mesh (band edges are duplicated)."""
    _, band_offsets = _mesh_offsets(road, lateral_samples=lateral_samples, include_shoulders=include_shoulders)
    return sum(o.shape[0] for o in band_offsets)


def lateral_step_m(road, *, lateral_samples: int = 9) -> float:
    """Largest gap between neighbouring columns of build_road_mesh (paved samples; the
    shoulders are sampled as finely, the paint bands finer)."""
    return road.width_m / (lateral_samples - 1)


def build_road_mesh(
    road,
    *,
    station_m: float = 0.5,
    lateral_samples: int = 9,
    include_shoulders: bool = True,
    stations_s_m: np.ndarray | None = None,
) -> trimesh.Trimesh:
    """Triangle ribbon of the road surface with per-vertex colours.

    road: a `rcvsim.road.road.Road` (centre line `Path`, `RoadSurface`, width_m, shoulder_m).
    station_m: largest spacing of cross-sections along the centre line.
    stations_s_m: (S,) increasing arc lengths of the cross-sections instead (e.g.
        rcvsim.road.stations.adaptive_stations); station_m is then not used.
    lateral_samples: evenly spaced samples across the paved width (>= 2); paint edges and
        shoulders add their own samples so colour boundaries are exact.
    Returns a `trimesh.Trimesh` (not processed: duplicated band-edge vertices are kept) with
    vertices (S*C, 3) on the surface, faces (F, 3) wound counter-clockwise seen from above
    (normals point up) and `visual.vertex_colors` (S*C, 4) uint8.
    """
    if isinstance(lateral_samples, bool) or not isinstance(lateral_samples, (int, np.integer)):
        raise RoadMeshError(f"lateral_samples: must be an integer >= 2, got {lateral_samples!r}")
    if lateral_samples < 2:
        raise RoadMeshError(f"lateral_samples: must be an integer >= 2, got {lateral_samples!r}")
    half_width = road_half_width_m(road, include_shoulders=include_shoulders)
    check_offsets_fit_path(road, half_width_m=half_width)
    s_m = road_stations(road, station_m=station_m) if stations_s_m is None else np.asarray(stations_s_m, float)

    bands, band_offsets = _mesh_offsets(road, lateral_samples=lateral_samples, include_shoulders=include_shoulders)
    offsets = np.concatenate(band_offsets)
    n_columns = offsets.shape[0]
    n_stations = s_m.shape[0]
    points = sample_road_points(road, s_m=s_m, lateral_offsets_m=offsets)  # (S, C, 3)

    column_rgba = np.concatenate(
        [
            np.tile(np.asarray(b.rgba, dtype=np.uint8), (o.shape[0], 1))
            for b, o in zip(bands, band_offsets)
        ]
    )
    # Quads join neighbouring columns of the same band only; the duplicated column at a band
    # boundary carries the next band's colour.
    band_start = np.cumsum([0] + [o.shape[0] for o in band_offsets])[:-1]
    quad_columns = np.concatenate(
        [start + np.arange(o.shape[0] - 1) for start, o in zip(band_start, band_offsets)]
    )
    faces = _grid_faces(n_stations=n_stations, n_columns=n_columns, quad_columns=quad_columns)
    vertex_rgba = np.tile(column_rgba, (n_stations, 1))
    return trimesh.Trimesh(
        vertices=points.reshape(-1, 3),
        faces=faces,
        vertex_colors=vertex_rgba,
        process=False,
        validate=False,
    )


def export_road_mesh(mesh: trimesh.Trimesh, path: str | os.PathLike) -> pathlib.Path:
    """Write mesh to path (.obj, .ply, .stl or .glb, chosen by suffix), atomically.

    Returns the written path. Colours survive in .ply and .glb (and .obj as vertex colours);
    .stl holds geometry only.
    """
    target = pathlib.Path(path)
    suffix = target.suffix.lower()
    if suffix not in EXPORT_SUFFIXES:
        raise RoadMeshError(
            f"export path suffix must be one of {', '.join(EXPORT_SUFFIXES)}, got {target.name!r}"
        )
    data = mesh.export(file_type=suffix[1:])
    payload = data.encode("utf-8") if isinstance(data, str) else data
    target.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(target, payload)
    return target
