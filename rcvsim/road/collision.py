"""Collision representation of a road for MuJoCo.

MuJoCo collides with the convex hull of a mesh, so one non-convex road mesh cannot be used.
`build_collision` returns one of

* `PlaneCollision` — for a planar surface (`surface.is_planar`): one infinite tilted plane,
  exact and the cheapest geom MuJoCo has;
* `PrismChainCollision` — otherwise: a chain of convex prisms. At every station interval
  [s_i, s_{i+1}] the cross-section (paved width + shoulders, widened by `max_sagitta_m` each
  side so chords on curves still cover the shoulders) is cut into `lateral_strips` strips;
  one prism per strip has as vertices the strip's `lateral_samples` surface points at both
  stations plus the same points pushed down by `thickness_m` along -Z (MuJoCo hulls them).
  Neighbouring prisms share their points exactly, so the chain has no cracks in plan view.

Stations are adaptive: candidate stations are `station_m` apart (refined where one step is
already too coarse) and a station interval is extended over as many candidates as keep the
estimated surface error below `max_error_m` (the hull top vs the true surface), the chord
sagitta in plan below `max_sagitta_m` and the length below `max_station_m`. Straight,
constant-grade stretches become long prisms; curves and changes of grade or cross slope get
short ones. This keeps the number of geoms (MuJoCo's per-step cost grows with it) small.

Seams: where a sphere crosses from one prism to the next it briefly touches both (and the
next one's edge); measured with a 150 kg sphere wheel at 8 m/s that is a normal-force spike
of up to ~4.6x static for a few 2 ms steps and about one step without any contact per seam.
Strips make prisms longer where the twist limits them (on a ramp of 0 -> 5 % cross slope in
20 m: 1 strip 0.31 m, 2 strips 0.57 m, 4 strips 1 m). The RCV plant therefore does not roll
its wheels on the prisms: it ray-casts them onto a continuous surface mesh
(`mjcf.add_road_to_spec(wheel_surface=True)`); the prisms carry the body shell only.

The error estimate, per prism, adds three terms (all vertical, metres); the first two shrink
with the prism length and drive the station choice, the third does not and is only reported:
* the ruled-surface error: the true surface at intermediate candidate cross-sections minus the
  straight interpolation between the prism's end cross-sections (a first-order correction
  moves the comparison to the same plan position);
* the twist term: a quarter of the vertical distance of one corner of a cross-section quad
  from the plane of the other three (largest over sample pairs within a strip; the full strip
  width dominates, so the error scales with prism length x strip width).
  The hull top is the upper of the two triangulations of a non-planar quad, which deviates
  that much from the ruled surface near the quad centre. A varying cross slope twists the
  surface, and so does grade on a curve (radial sections are not parallel);
* the cross-section term: how far the upper hull of a cross-section lies above its samples
  (non-zero only for sections that sag, e.g. a valley-shaped profile; one convex prism cannot
  follow those, more strips reduce it, more samples do not). A crowned (arched) section is
  followed at the samples but its facets dip below the surface between them by about
  k w^2 / 8 (curvature k, sample spacing w), which is not estimated; PathProfileSurface
  sections are straight.
`mjcf.measure_collision_error` ray-casts the compiled model to check it (on the test roads
the estimate and the ray-cast maximum agree within ~10 %; the default 2 mm target gives a
measured 1.9 mm).

Why prisms and not a MuJoCo height field (measured on this machine, 2 ms step, a 4-wheel
body at 14 m/s, frictionless contacts so only edge effects slow it):
* speed loss over 240 m of flat road: 1 m prisms 0.07 m/s, 5 m prisms 0.01 m/s, 0.5 m-cell
  hfield 0.4 (sphere wheels) to 0.9 m/s (cylinders) with 2-10 mm height ripple (each cell
  edge is an internal edge); a plane 0;
* stepping a 4-sphere body at rest on a 1 km banked, graded s-curve: 1 strip (410 prisms)
  ~97k steps/s, 2 strips (608) ~80k, 4 strips (864) ~64k (cylinder wheels 66k/53k/48k); a
  plane ~210k; a 0.5 m hfield of a 900 m road ~124k, but it must cover the path's bounding
  box and sampling the surface on that grid took ~20 s, against ~0.2-0.9 s here.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from rcvsim.road.budget import MAX_COLLISION_CANDIDATES, MAX_PRISMS, check_budget
from rcvsim.road.mesh import (
    check_offsets_fit_path,
    road_half_width_m,
    road_stations,
    run_off_m,
    sample_road_points_and_normals,
)
from rcvsim.util.errors import InputError
from rcvsim.util.numbers import real_number

# Finest subdivision of one candidate step when refining (station_m / 32), and how much finer
# than the error requires the refined candidates are.
_MAX_STEP_SPLIT = 32
_REFINE_OVERSAMPLING = 4.0
# Samples per fixed-length prism used only for its error estimate.
_FIXED_ESTIMATE_SPLIT = 4


class RoadCollisionError(InputError):
    """Bad argument for building a road collision representation."""


@dataclasses.dataclass(frozen=True)
class PlaneCollision:
    """An infinite plane through point_m with unit upward normal (both shape (3,))."""

    point_m: np.ndarray
    normal: np.ndarray


@dataclasses.dataclass(frozen=True)
class PrismChainCollision:
    """Convex prisms along the road.

    vertices_m: (P, 4L, 3) per prism: top section at s_i (L points, right to left), top section
        at s_{i+1}, then the same 2L points pushed down by thickness_m. Prisms are ordered by
        station, then by strip from right to left: prism k spans stations k // n_strips and
        k // n_strips + 1, strip k % n_strips.
    station_s_m: (S+1,) arc length of the station boundaries, shared by all strips.
    n_strips: prisms side by side across the road at every station interval.
    max_error_estimate_m: largest estimated vertical distance between hull top and surface.
    """

    vertices_m: np.ndarray
    station_s_m: np.ndarray
    n_strips: int
    thickness_m: float
    max_error_estimate_m: float

    @property
    def n_prisms(self) -> int:
        return int(self.vertices_m.shape[0])


RoadCollision = PlaneCollision | PrismChainCollision


def _check_positive(name: str, value: float) -> float:
    return real_number(value, name=name, error=RoadCollisionError, positive=True)


def build_collision(
    road,
    *,
    station_m: float = 1.0,
    thickness_m: float = 0.3,
    lateral_samples: int = 3,
    lateral_strips: int = 2,
    max_error_m: float = 0.002,
    max_station_m: float = 25.0,
    max_sagitta_m: float = 0.05,
    adaptive: bool = True,
) -> RoadCollision:
    """Collision geometry for road: a plane if the surface is planar, else a prism chain.

    station_m: spacing of candidate stations (with adaptive=False: the prism length; chords
        are then not limited by max_sagitta_m, so long prisms on tight curves leave the outer
        shoulder edge uncovered by up to L^2 / (8 R)).
    thickness_m: depth of each prism below the surface (along -Z).
    lateral_strips: prisms side by side across paved width + shoulders (>= 1). The twist
        error grows with prism length times width, so k strips allow k times longer prisms
        where the cross slope changes or the road climbs through a curve: fewer seams for a
        wheel to cross (each seam gives a brief double contact), at k geoms per station.
    lateral_samples: cross-section points across each strip, its edges included (>= 2).
    max_error_m, max_station_m, max_sagitta_m: adaptive limits, see the module docstring.
    """
    station_m = _check_positive("station_m", station_m)
    thickness_m = _check_positive("thickness_m", thickness_m)
    max_error_m = _check_positive("max_error_m", max_error_m)
    max_station_m = _check_positive("max_station_m", max_station_m)
    max_sagitta_m = _check_positive("max_sagitta_m", max_sagitta_m)
    if (
        isinstance(lateral_samples, bool)
        or not isinstance(lateral_samples, (int, np.integer))
        or lateral_samples < 2
    ):
        raise RoadCollisionError(f"lateral_samples: must be an integer >= 2, got {lateral_samples!r}")
    if (
        isinstance(lateral_strips, bool)
        or not isinstance(lateral_strips, (int, np.integer))
        or lateral_strips < 1
    ):
        raise RoadCollisionError(f"lateral_strips: must be an integer >= 1, got {lateral_strips!r}")
    if max_station_m < station_m:
        raise RoadCollisionError(
            f"max_station_m: must be >= station_m ({station_m} m), got {max_station_m!r}"
        )

    if road.surface.is_planar:
        return _plane_collision(road)
    return _prism_chain_collision(
        road,
        station_m=station_m,
        thickness_m=thickness_m,
        lateral_samples=lateral_samples,
        lateral_strips=lateral_strips,
        max_error_m=max_error_m,
        max_station_m=max_station_m,
        max_sagitta_m=max_sagitta_m,
        adaptive=adaptive,
    )


def _prism_chain_collision(
    road,
    *,
    station_m: float,
    thickness_m: float,
    lateral_samples: int,
    lateral_strips: int,
    max_error_m: float,
    max_station_m: float,
    max_sagitta_m: float,
    adaptive: bool,
) -> PrismChainCollision:
    """The prism chain of a non-planar road; the arguments are build_collision's, checked."""
    offsets, strip_columns = _cross_section(road, lateral_samples=lateral_samples,
                                            lateral_strips=lateral_strips, max_sagitta_m=max_sagitta_m)
    length = road.centreline.length_m + 2.0 * run_off_m(road)
    check_budget(what="prism-chain candidate sections",
                 needed=int(np.ceil(length / station_m)) * (1 if adaptive else _FIXED_ESTIMATE_SPLIT) + 1,
                 budget=MAX_COLLISION_CANDIDATES, detail=f"{length / 1e3:.1f} km at {station_m:g} m")
    if adaptive:
        samples, boundaries, errors = _adaptive_sections(
            road, station_m=station_m, offsets_m=offsets, strip_columns=strip_columns,
            max_error_m=max_error_m, max_station_m=max_station_m, max_sagitta_m=max_sagitta_m,
        )
    else:
        samples, boundaries, errors = _fixed_sections(
            road, station_m=station_m, offsets_m=offsets, strip_columns=strip_columns
        )

    # The cross-section term does not shrink with the prism length, nor with more samples (a
    # sagging section's upper hull is the chord of its end points): it is reported, not fixed.
    # More strips reduce it; PathProfileSurface sections are straight, so it is zero there.
    errors = [
        error + float(np.max(samples.section_error[i : j + 1]))
        for error, i, j in zip(errors, boundaries[:-1], boundaries[1:])
    ]
    check_budget(what="collision prisms", needed=(len(boundaries) - 1) * int(lateral_strips), budget=MAX_PRISMS,
                 detail=f"{len(boundaries) - 1:,} sections x {lateral_strips} strips")
    vertices = _prism_vertices(
        samples.points[boundaries], strip_columns=strip_columns, thickness_m=thickness_m
    )
    stations = samples.s_m[boundaries].copy()
    stations.setflags(write=False)
    return PrismChainCollision(
        vertices_m=vertices,
        station_s_m=stations,
        n_strips=int(lateral_strips),
        thickness_m=thickness_m,
        max_error_estimate_m=float(np.max(errors, initial=0.0)),
    )


def _cross_section(road, *, lateral_samples: int, lateral_strips: int,
                   max_sagitta_m: float) -> tuple[np.ndarray, list]:
    """The cross-section's lateral offsets (C,) [m] and each strip's columns into them."""
    # Chords on curves cut inside the outer edge by up to max_sagitta_m; widening the section
    # by as much keeps the full paved width and shoulders covered.
    half_width = road_half_width_m(road) + max_sagitta_m
    check_offsets_fit_path(road, half_width_m=half_width)
    n = lateral_samples
    offsets = np.linspace(-half_width, half_width, lateral_strips * (n - 1) + 1)
    strip_columns = [j * (n - 1) + np.arange(n) for j in range(lateral_strips)]
    return offsets, strip_columns


def _adaptive_sections(
    road,
    *,
    station_m: float,
    offsets_m: np.ndarray,
    strip_columns: list,
    max_error_m: float,
    max_station_m: float,
    max_sagitta_m: float,
) -> tuple[_Samples, np.ndarray, list[float]]:
    """Adaptive station boundaries: candidates station_m apart, refined, merged greedily.

    Returns the samples at the candidates, the candidate indices of the boundaries (S+1,) and
    each section's ruled-surface plus twist error estimate (S,), metres.
    """
    s_m = road_stations(road, station_m=station_m)
    samples = _sample(road, s_m=s_m, offsets_m=offsets_m, strip_columns=strip_columns)
    refined_s_m = _refined_stations(samples, max_error_m=max_error_m)
    if refined_s_m is not None:
        samples = _sample(road, s_m=refined_s_m, offsets_m=offsets_m, strip_columns=strip_columns)
    boundaries, errors = _adaptive_boundaries(
        samples,
        max_error_m=max_error_m,
        max_length_m=max_station_m,
        max_sagitta_m=max_sagitta_m,
    )
    return samples, boundaries, errors


def _refined_stations(samples: _Samples, *, max_error_m: float) -> np.ndarray | None:
    """The candidate stations with each too coarse step subdivided; None if no step is."""
    # Where even one candidate step is too coarse (fast change of cross slope, grade on a
    # tight curve), subdivide it; the twist error is proportional to the step length. The
    # pieces are 4x finer than needed so the greedy merge can land close to the limit.
    s_m = samples.s_m
    step_error = _step_twists(samples)
    split = np.where(
        step_error > max_error_m,
        np.clip(np.ceil(_REFINE_OVERSAMPLING * step_error / max_error_m), 1, _MAX_STEP_SPLIT),
        1,
    ).astype(int)
    if not np.any(split > 1):
        return None
    check_budget(what="prism-chain candidate sections", needed=int(np.sum(split)) + 1,
                 budget=MAX_COLLISION_CANDIDATES, detail="after refining steep changes of the surface")
    pieces = [
        np.linspace(s_m[k], s_m[k + 1], split[k] + 1)[:-1] for k in range(split.shape[0])
    ]
    return np.concatenate(pieces + [s_m[-1:]])


def _fixed_sections(
    road, *, station_m: float, offsets_m: np.ndarray, strip_columns: list
) -> tuple[_Samples, np.ndarray, list[float]]:
    """Fixed prisms of station_m: the samples, boundary indices (S+1,) and errors (S,), metres."""
    # Samples in between (every quarter) only feed the estimate.
    stations = road_stations(road, station_m=station_m)
    s_m = np.linspace(stations[0], stations[-1], _FIXED_ESTIMATE_SPLIT * (stations.shape[0] - 1) + 1)
    samples = _sample(road, s_m=s_m, offsets_m=offsets_m, strip_columns=strip_columns)
    boundaries = np.arange(0, s_m.shape[0], _FIXED_ESTIMATE_SPLIT)
    errors = [_span_error(samples, i, j)[0] for i, j in zip(boundaries[:-1], boundaries[1:])]
    return samples, boundaries, errors


def _prism_vertices(tops: np.ndarray, *, strip_columns: list, thickness_m: float) -> np.ndarray:
    """PrismChainCollision.vertices_m (P, 4n, 3), read-only, from the boundary sections (S+1, C, 3)."""
    n = strip_columns[0].shape[0]
    prisms = []
    for columns in strip_columns:
        strip_tops = tops[:, columns]  # (S+1, n, 3)
        top_pairs = np.concatenate([strip_tops[:-1], strip_tops[1:]], axis=1)  # (S, 2n, 3)
        bottoms = top_pairs - np.array([0.0, 0.0, thickness_m])
        prisms.append(np.concatenate([top_pairs, bottoms], axis=1))  # (S, 4n, 3)
    vertices = np.stack(prisms, axis=1).reshape(-1, 4 * n, 3)
    vertices.setflags(write=False)
    return vertices


@dataclasses.dataclass(frozen=True)
class _Samples:
    """Surface samples at candidate stations, shared by the error estimates.

    s_m (S,), points (S, C, 3), gradient_xy (S, C, 2) = (dz/dx, dz/dy), section_error (S,)
    (largest over strips), pair_a / pair_b (K,) column pairs within one strip.
    """

    s_m: np.ndarray
    points: np.ndarray
    gradient_xy: np.ndarray
    section_error: np.ndarray
    pair_a: np.ndarray
    pair_b: np.ndarray


def _sample(road, *, s_m: np.ndarray, offsets_m: np.ndarray, strip_columns: list) -> _Samples:
    """Sample the surface at stations s_m (S,) and lateral offsets_m (C,)."""
    points, normals = sample_road_points_and_normals(road, s_m=s_m, lateral_offsets_m=offsets_m)
    gradient_xy = -normals[..., :2] / normals[..., 2:3]
    section_error = np.max(
        [_section_hull_error(offsets_m[c], points[:, c, 2]) for c in strip_columns], axis=0
    )
    pairs = [np.triu_indices(c.shape[0], k=1) for c in strip_columns]
    pair_a = np.concatenate([c[a] for c, (a, _) in zip(strip_columns, pairs)])
    pair_b = np.concatenate([c[b] for c, (_, b) in zip(strip_columns, pairs)])
    return _Samples(s_m, points, gradient_xy, section_error, pair_a, pair_b)


def _plane_collision(road) -> PlaneCollision:
    """Plane through the road surface at the start of the centre line; checked at the end."""
    path = road.centreline
    xy = np.asarray(path.point_at(np.array([0.0, path.length_m])), dtype=float).reshape(2, 2)
    z = np.asarray(road.surface.height_m(xy[:, 0], xy[:, 1]), dtype=float).reshape(2)
    normal = np.asarray(road.surface.normal(xy[0, 0], xy[0, 1]), dtype=float).reshape(3)
    normal = normal / np.linalg.norm(normal)
    point = np.array([xy[0, 0], xy[0, 1], z[0]])
    # A surface claiming to be planar must contain the end point in the plane of the start.
    end = np.array([xy[1, 0], xy[1, 1], z[1]])
    if abs(float(np.dot(end - point, normal))) > 1e-6:
        raise RoadCollisionError(
            "road.surface.is_planar is True but the surface leaves its tangent plane along the path"
        )
    point.setflags(write=False)
    normal.setflags(write=False)
    return PlaneCollision(point_m=point, normal=normal)


def _section_hull_error(offsets_m: np.ndarray, z_m: np.ndarray) -> np.ndarray:
    """Height of each cross-section's upper hull above its samples, max over samples, (S,).

    offsets_m: (L,) increasing; z_m: (S, L). The upper hull at sample k is the largest
    interpolation of any pair of samples a < k < b.
    """
    n = offsets_m.shape[0]
    worst = np.zeros(z_m.shape[0])
    for k in range(1, n - 1):
        for a in range(k):
            for b in range(k + 1, n):
                t = (offsets_m[k] - offsets_m[a]) / (offsets_m[b] - offsets_m[a])
                above = (1.0 - t) * z_m[:, a] + t * z_m[:, b] - z_m[:, k]
                worst = np.maximum(worst, above)
    return worst


def _twist_m(p_i: np.ndarray, p_j: np.ndarray, pair_a: np.ndarray, pair_b: np.ndarray) -> float:
    """Largest non-planarity of a quad of cross-section samples, a quarter of it, in metres.

    p_i, p_j: (C, 3) sections at both prism ends; pair_a, pair_b: (K,) sample pairs a < b of
    the same strip. For each pair the quad
    (p_ia, p_ib, p_ja, p_jb) is measured by the vertical distance of p_jb from the plane of the
    other three; the hull top deviates from the ruled surface by about a quarter of it. This
    catches a varying cross slope as well as grade on a curve (radial sections are not
    parallel, so a helicoid-like surface twists even with a level cross-section).
    """
    a, b = pair_a, pair_b
    normal = np.cross(p_i[b] - p_i[a], p_j[a] - p_i[a])  # (K, 3)
    offset = np.einsum("ki,ki->k", normal, p_j[b] - p_i[a])
    return float(np.max(np.abs(offset / normal[:, 2]))) / 4.0


def _span_error(samples: _Samples, i: int, j: int) -> tuple[float, float]:
    """(vertical error, plan sagitta) of the prisms from candidate i to candidate j.

    The vertical error is the part that shrinks with the prism length (twist + ruled-surface
    error); the cross-section term is added by the caller.
    """
    points, gradient_xy, s_m = samples.points, samples.gradient_xy, samples.s_m
    p_i, p_j = points[i], points[j]  # (C, 3)
    vertical = _twist_m(p_i, p_j, samples.pair_a, samples.pair_b)
    sagitta = 0.0
    if j > i + 1:
        t = ((s_m[i + 1 : j] - s_m[i]) / (s_m[j] - s_m[i]))[:, None, None]
        interpolated = (1.0 - t) * p_i[None] + t * p_j[None]  # (K, C, 3)
        true = points[i + 1 : j]
        plan_offset = true[..., :2] - interpolated[..., :2]
        # Ruled-surface height at the true plan position, to first order in the offset.
        ruled_z = interpolated[..., 2] + np.sum(gradient_xy[i + 1 : j] * plan_offset, axis=-1)
        vertical += float(np.max(np.abs(true[..., 2] - ruled_z)))
        sagitta = float(np.max(np.linalg.norm(plan_offset, axis=-1)))
    return vertical, sagitta


def _step_twists(samples: _Samples) -> np.ndarray:
    """_span_error(samples, i, i + 1)[0] for every candidate step i at once, (S-1,)."""
    a, b = samples.pair_a, samples.pair_b
    p_i, p_j = samples.points[:-1], samples.points[1:]                  # (S-1, C, 3)
    normal = np.cross(p_i[:, b] - p_i[:, a], p_j[:, a] - p_i[:, a])    # (S-1, K, 3)
    offset = np.einsum("ski,ski->sk", normal, p_j[:, b] - p_i[:, a])
    return np.max(np.abs(offset / normal[..., 2]), axis=1) / 4.0


def _span_errors_from(samples: _Samples, i: int, last: int) -> tuple[np.ndarray, np.ndarray]:
    """_span_error(samples, i, j) for j = i+1 .. last at once: (vertical (M,), sagitta (M,))."""
    points, gradient_xy, s_m = samples.points, samples.gradient_xy, samples.s_m
    a, b = samples.pair_a, samples.pair_b
    p_i = points[i]                                                      # (C, 3)
    p_j = points[i + 1:last + 1]                                         # (M, C, 3)
    m = p_j.shape[0]
    normal = np.cross((p_i[b] - p_i[a])[None], p_j[:, a] - p_i[a][None])  # (M, K, 3)
    offset = np.einsum("mki,mki->mk", normal, p_j[:, b] - p_i[a][None])
    vertical = np.max(np.abs(offset / normal[..., 2]), axis=1) / 4.0     # (M,)
    sagitta = np.zeros(m)
    if m > 1:
        # Intermediate candidates k (i < k < j) of every span j: (M, M) with k < j valid.
        inner = points[i + 1:last]                                       # (M-1, C, 3)
        t = (s_m[i + 1:last][None, :] - s_m[i]) / (s_m[i + 1:last + 1][:, None] - s_m[i])  # (M, M-1)
        valid = np.arange(m - 1)[None, :] < np.arange(m)[:, None]        # k index < j index
        interpolated = (1.0 - t)[..., None, None] * p_i[None, None] + t[..., None, None] * p_j[:, None]
        plan_offset = inner[None, ..., :2] - interpolated[..., :2]       # (M, M-1, C, 2)
        ruled_z = interpolated[..., 2] + np.sum(gradient_xy[i + 1:last][None] * plan_offset, axis=-1)
        ruled = np.where(valid, np.max(np.abs(inner[None, ..., 2] - ruled_z), axis=-1), 0.0)
        plan = np.where(valid, np.max(np.linalg.norm(plan_offset, axis=-1), axis=-1), 0.0)
        vertical = vertical + np.max(ruled, axis=1)
        sagitta = np.max(plan, axis=1)
    return vertical, sagitta


def _adaptive_boundaries(
    samples: _Samples,
    *,
    max_error_m: float,
    max_length_m: float,
    max_sagitta_m: float,
) -> tuple[np.ndarray, list[float]]:
    """Greedy: extend each station interval over candidates while it stays within all limits.

    Returns candidate indices of the station boundaries (S+1,) and each interval's error.
    """
    s_m = samples.s_m
    last = s_m.shape[0] - 1
    boundaries = [0]
    errors: list[float] = []
    i = 0
    # Spans are evaluated in blocks (all candidates up to the length limit would cost
    # O(span^2) at once on long refined stretches); the first failing candidate ends the span.
    block = 24
    while i < last:
        reach = int(np.searchsorted(s_m, s_m[i] + max_length_m + 1e-9, side="right")) - 1
        reach = max(min(reach, last), i + 1)
        best_j = i + 1
        best_error = None
        start = i + 1
        while start <= reach:
            stop = min(start + block - 1, reach)
            vertical, sagitta = _span_errors_from(samples, i, stop)
            vertical, sagitta = vertical[start - i - 1:], sagitta[start - i - 1:]
            if best_error is None:
                best_error = float(vertical[0])
            bad = (vertical > max_error_m) | (sagitta > max_sagitta_m)
            if start == i + 1:
                bad[0] = False          # one candidate step is always taken
            fails = np.flatnonzero(bad)
            if fails.size:
                if fails[0] > 0:
                    best_j, best_error = start + int(fails[0]) - 1, float(vertical[fails[0] - 1])
                break
            best_j, best_error = stop, float(vertical[-1])
            start = stop + 1
        boundaries.append(best_j)
        errors.append(best_error)
        i = best_j
    return np.asarray(boundaries), errors
