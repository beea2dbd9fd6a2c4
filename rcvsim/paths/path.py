"""Reference path geometry: analytic segment chains, resampled polylines, projection.

A Path is a dense polyline uniformly spaced in arc length, with the tangent heading (unwrapped,
so a u-turn ends at +pi, not -pi) and the signed curvature (left positive) at every point.
Paths come from `build_path` (straights, arcs and clothoids integrated analytically or by
Gauss-Legendre quadrature) or from `path_from_points` (a recorded polyline resampled).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from rcvsim.paths.path_projection import project_in_window
from rcvsim.util.errors import InputError
from rcvsim.util.numbers import real_number

_SPACING_MAX_M = 10.0
# A global projection of M points on a path of N segments looks at all M x N point-segment pairs
# up to this many (a few MB of temporaries); beyond, a KD-tree of the vertices narrows them down.
_DIRECT_PAIRS_MAX = 1 << 18
# Gauss-Legendre nodes per quadrature sub-interval; with sub-intervals of at most 0.25 m and
# 0.05 rad of heading change the clothoid position error is far below 1e-12 m per step.
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)
_QUAD_SUB_LEN_MAX_M = 0.25
_QUAD_SUB_TURN_MAX_RAD = 0.05
# Budgets, checked before anything is allocated (docs/opendrive_roads.md, "Input rules and
# budgets"). A path point costs ~100 bytes across the path, its k-d tree and the road built on it:
# 5e6 points (50 km at 1 cm) is ~0.5 GB. Clothoid quadrature nodes are 8-byte floats in a few arrays
# of that many.
PATH_POINTS_MAX = 5_000_000
QUAD_NODES_MAX = 20_000_000


class PathError(InputError):
    """A path or segment definition is invalid; the message names the field."""


@dataclasses.dataclass(frozen=True)
class Straight:
    """A straight line of length_m; it resets the curvature to 0."""

    length_m: float


@dataclasses.dataclass(frozen=True)
class Arc:
    """A circular arc; angle_rad > 0 turns left (CCW). Its length is radius_m * |angle_rad|."""

    radius_m: float
    angle_rad: float


@dataclasses.dataclass(frozen=True)
class Clothoid:
    """A clothoid: curvature changes linearly over length_m from the current curvature
    (the end curvature of the previous segment, or start_curvature_1pm) to curvature_end_1pm."""

    length_m: float
    curvature_end_1pm: float


Segment = Straight | Arc | Clothoid


@dataclasses.dataclass(frozen=True)
class Projection:
    """The foot of a point on a path polyline.

    Past either end the foot is the end point (s_m exactly 0 or length_m) and distance_m the
    euclidean distance to it; the sign then comes from the end segment's side.
    """

    index: int               # index of the path vertex closest to the foot point
    s_m: float               # arc length of the foot point
    lateral_offset_m: float  # signed, > 0 when the point is left of the path
    distance_m: float        # |lateral_offset_m|, euclidean distance to the polyline


@dataclasses.dataclass(frozen=True, eq=False)
class Path:
    """A reference path, uniformly spaced in arc length.

    points_xy: (N, 2) world X, Y [m]; s_m: (N,) arc length, s_m[0] == 0;
    heading_rad: (N,) tangent heading, unwrapped; curvature_1pm: (N,) signed curvature
    (left positive); spacing_m: s_m[i+1] - s_m[i] for all i. Arrays are made read-only.

    Arc length is that of the generating geometry (build_path) or of the input polyline
    (path_from_points); the chords between points are shorter by ~spacing^3 kappa^2 / 24,
    which is negligible at the spacings used.

    fit: for a recorded path, how it was conditioned (rcvsim.paths.path_fit.FitReport); else None.
    """

    points_xy: np.ndarray
    s_m: np.ndarray
    heading_rad: np.ndarray
    curvature_1pm: np.ndarray
    spacing_m: float
    fit: Any = None

    def __post_init__(self) -> None:
        points = np.array(self.points_xy, dtype=float)
        s = np.array(self.s_m, dtype=float)
        heading = np.array(self.heading_rad, dtype=float)
        curvature = np.array(self.curvature_1pm, dtype=float)
        if points.ndim != 2 or points.shape[1] != 2 or points.shape[0] < 2:
            raise PathError(f"points_xy: expected shape (N, 2) with N >= 2, got {points.shape}")
        n = points.shape[0]
        for name, arr in (("s_m", s), ("heading_rad", heading), ("curvature_1pm", curvature)):
            if arr.shape != (n,):
                raise PathError(f"{name}: expected shape ({n},), got {arr.shape}")
        for name, arr in (("points_xy", points), ("s_m", s), ("heading_rad", heading),
                          ("curvature_1pm", curvature)):
            if not np.all(np.isfinite(arr)):
                raise PathError(f"{name}: contains non-finite values")
        spacing = _check_spacing(self.spacing_m)
        steps = np.diff(s)
        if s[0] != 0.0 or np.max(np.abs(steps - spacing)) > 1e-6 * spacing:
            raise PathError(f"s_m: must start at 0 and step uniformly by spacing_m = {spacing}")
        for arr in (points, s, heading, curvature):
            arr.setflags(write=False)
        object.__setattr__(self, "points_xy", points)
        object.__setattr__(self, "s_m", s)
        object.__setattr__(self, "heading_rad", heading)
        object.__setattr__(self, "curvature_1pm", curvature)
        object.__setattr__(self, "spacing_m", spacing)

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])

    @property
    def num_points(self) -> int:
        return int(self.s_m.shape[0])

    @functools.cached_property
    def _kdtree(self):
        # scipy.spatial costs ~0.1 s to import (qhull, distance, special, linalg): only a global
        # projection far from the last one builds the tree, and a run that never does skips it.
        from scipy.spatial import cKDTree  # noqa: PLC0415

        return cKDTree(self.points_xy)

    @functools.cached_property
    def _x_m(self) -> np.ndarray:
        """Contiguous copy of the X column (a strided column costs the hinted projection more)."""
        return np.ascontiguousarray(self.points_xy[:, 0])

    @functools.cached_property
    def _y_m(self) -> np.ndarray:
        return np.ascontiguousarray(self.points_xy[:, 1])

    @functools.cached_property
    def _segment_lengths_m(self) -> np.ndarray:
        return chord_lengths_m(self.points_xy)

    # ---- interpolation -------------------------------------------------------------------

    def point_at(self, s_m: float | np.ndarray) -> np.ndarray:
        """Position at arc length s_m (clamped to [0, length_m]): (2,) or (M, 2)."""
        i, w = self._locate(s_m)
        p = self.points_xy
        return p[i] + w[..., np.newaxis] * (p[i + 1] - p[i])

    def heading_at(self, s_m: float | np.ndarray) -> float | np.ndarray:
        """Unwrapped heading at arc length s_m (clamped), linearly interpolated."""
        return self._interp(s_m, self.heading_rad)

    def curvature_at(self, s_m: float | np.ndarray) -> float | np.ndarray:
        """Curvature at arc length s_m (clamped), linearly interpolated."""
        return self._interp(s_m, self.curvature_1pm)

    def _locate(self, s_m) -> tuple[np.ndarray, np.ndarray]:
        """Chord index and weight for arc lengths, O(1) each thanks to the uniform grid
        (np.interp would cost O(N) per call on these long arrays)."""
        s = np.asarray(s_m, dtype=float)
        if not np.all(np.isfinite(s)):
            raise PathError("s_m: must be finite")
        s = np.clip(s, 0.0, self.length_m)
        i = np.minimum((s / self.spacing_m).astype(int), self.num_points - 2)
        w = (s - self.s_m[i]) / (self.s_m[i + 1] - self.s_m[i])
        return i, w

    def _interp(self, s_m, values: np.ndarray):
        i, w = self._locate(s_m)
        out = values[i] + w * (values[i + 1] - values[i])
        return float(out) if np.ndim(out) == 0 else out

    # ---- projection ----------------------------------------------------------------------

    def project(self, x_m: float, y_m: float, *, hint_index: int | None = None,
                window_m: float = 20.0) -> Projection:
        """Nearest point on the polyline to (x_m, y_m).

        With hint_index only the segments within +-window_m of arc length around the hint are
        searched (cost O(window), for tracking a moving vehicle); otherwise the global nearest.

        The last call's answer is kept: a plant and the runner project the same state with the
        same hint every period (the plant to check the road, the runner for the deviation), and
        the second call then costs nothing. The answer is a function of the arguments alone.
        """
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            raise PathError(f"x_m, y_m: must be finite, got ({x_m!r}, {y_m!r})")
        key = (x_m, y_m, hint_index, window_m)
        last = self.__dict__.get("_last_projection")
        if last is not None and last[0] == key:
            return last[1]
        projection = self._project_one(x_m, y_m, hint_index=hint_index, window_m=window_m)
        self.__dict__["_last_projection"] = (key, projection)   # frozen: cached like _kdtree
        return projection

    def _project_one(self, x_m: float, y_m: float, *, hint_index: int | None, window_m: float) -> Projection:
        if hint_index is None:
            s, lat, dist, idx = self._project_global(np.array([[x_m, y_m]], dtype=float))
            return Projection(index=int(idx[0]), s_m=float(s[0]),
                              lateral_offset_m=float(lat[0]), distance_m=float(dist[0]))
        if not math.isfinite(window_m) or window_m <= 0.0:
            raise PathError(f"window_m: must be a positive finite number, got {window_m!r}")
        n_seg = self.num_points - 1
        hint = min(max(int(hint_index), 0), n_seg)
        half = int(math.ceil(window_m / self.spacing_m))
        lo, hi = max(hint - half, 0), min(hint + half, n_seg)
        hi = max(hi, lo + 1)
        # Only segments with an endpoint within sqrt(d_min^2 + (h/2)^2) of the point can hold
        # the foot (see _project_global), so just those are refined (rcvsim.paths.path_projection).
        seg, t, dist, cross, s = project_in_window(self.points_xy, self.s_m, self._segment_lengths_m,
                                                   float(x_m), float(y_m), lo, hi)
        return Projection(index=seg + (t >= 0.5), s_m=s, lateral_offset_m=-dist if cross < 0.0 else dist,
                          distance_m=dist)

    def project_many(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Global nearest polyline points for (M, 2) positions.

        Returns (s_m (M,), lateral_offset_m (M,), distance_m (M,)); lateral offset > 0 left.
        """
        pts = np.asarray(xy, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise PathError(f"xy: expected shape (M, 2), got {pts.shape}")
        s, lat, dist, _ = self._project_global(pts)
        return s, lat, dist

    def frenet_many(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Smooth curvilinear coordinates of (M, 2) positions: (s_m (M,), lateral_m (M,)).

        Unlike the polyline projection, whose foot jumps by ~n*kappa*spacing between chords on
        the inside of a curve, s here is where the point lies on the normal of the
        interpolated heading (heading_at), so s and lateral vary smoothly off the centre
        line: found from the polyline foot by two Newton steps. Past either end s continues
        along the end tangent (s < 0 or s > length_m) and lateral is perpendicular to it.
        For surfaces and meshes; metrics use the polyline distance of project_many.
        """
        pts = np.asarray(xy, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise PathError(f"xy: expected shape (M, 2), got {pts.shape}")
        s, lat, _, _ = self._project_global(pts)
        s, lat = s.copy(), lat.copy()
        length = self.length_m
        inside = np.ones(len(pts), dtype=bool)
        for at_end, index, sign in ((s <= 0.0, 0, -1.0), (s >= length, -1, 1.0)):
            if not np.any(at_end):
                continue
            heading = float(self.heading_rad[index])
            tangent = np.array([math.cos(heading), math.sin(heading)])
            rel = pts[at_end] - self.points_xy[index]
            along = rel @ tangent
            beyond = sign * along > 0.0
            s_end = 0.0 if sign < 0.0 else length
            s[at_end] = np.where(beyond, s_end + along, s[at_end])
            lat[at_end] = np.where(beyond, tangent[0] * rel[:, 1] - tangent[1] * rel[:, 0],
                                   lat[at_end])
            inside[np.flatnonzero(at_end)[beyond]] = False
        sel = np.flatnonzero(inside)
        p = pts[sel]
        si = s[sel]
        h = self.spacing_m
        n_seg = self.num_points - 1
        for _ in range(2):
            # f(s) = (p - c(s)) . t(s) = 0 with c linear and heading linear on each chord.
            i = np.clip((si / h).astype(int), 0, n_seg - 1)
            c = self.point_at(si)
            th = self.heading_at(si)
            t = np.stack([np.cos(th), np.sin(th)], axis=1)
            nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
            chord = (self.points_xy[i + 1] - self.points_xy[i]) / h
            dth = (self.heading_rad[i + 1] - self.heading_rad[i]) / h
            rel = p - c
            f = np.sum(rel * t, axis=1)
            df = -np.sum(chord * t, axis=1) + np.sum(rel * nrm, axis=1) * dth
            ok = df < -0.1    # well inside the radius of curvature; else keep the foot
            si = np.clip(np.where(ok, si - f / np.where(ok, df, -1.0), si), 0.0, length)
        th = self.heading_at(si)
        rel = p - self.point_at(si)
        s[sel] = si
        lat[sel] = np.cos(th) * rel[:, 1] - np.sin(th) * rel[:, 0]
        return s, lat

    def _project_global(self, pts: np.ndarray):
        if not np.all(np.isfinite(pts)):
            raise PathError("xy: contains non-finite values")
        if len(pts) == 0:
            return np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, dtype=int)
        return self._project_finite(pts)

    def _project_finite(self, pts: np.ndarray):
        """Exact global nearest: every segment for a few points on a short path; otherwise a
        KD-tree on vertices, refinement on their adjacent segments.

        Certificate: a segment at distance d from p has an endpoint within
        sqrt(d^2 + (h/2)^2) of p (h = the longest segment), so once every vertex inside
        that radius of the best distance found has been examined the answer is exact;
        otherwise the search widens (more neighbours, finally a ball query).
        """
        n = self.num_points
        if len(pts) * (n - 1) <= _DIRECT_PAIRS_MAX:
            # Every segment looked at: exact without a tree, and a run's one global projection
            # (its start) imports no scipy.spatial (~0.1 s).
            return self._best_on_segments(pts, np.broadcast_to(np.arange(n - 1), (len(pts), n - 1)))
        half_seg = 0.5 * float(np.max(self._segment_lengths_m)) * (1.0 + 1e-9) + 1e-12
        s = np.empty(len(pts))
        lat, dist, idx = np.empty_like(s), np.empty_like(s), np.empty(len(pts), dtype=int)
        unsure = np.arange(len(pts))
        # Far from the path many vertices are nearly equidistant: widen k until certified.
        for k in (4, 32, 256):
            if unsure.size == 0:
                break
            k = min(n, k)
            chunk = max(1, (1 << 18) // k)
            still = []
            for c0 in range(0, unsure.size, chunk):
                sel = unsure[c0:c0 + chunk]
                vdist, vidx = self._kdtree.query(pts[sel], k=k)
                vdist = vdist.reshape(len(sel), k)
                segs = _adjacent_segments(vidx.reshape(len(sel), k), n)
                s[sel], lat[sel], dist[sel], idx[sel] = self._best_on_segments(pts[sel], segs)
                if k < n:
                    still.append(sel[vdist[:, -1] ** 2 <= dist[sel] ** 2 + half_seg ** 2])
            unsure = np.concatenate(still) if still else np.zeros(0, dtype=int)
        for m in unsure:
            near = self._kdtree.query_ball_point(pts[m], r=math.hypot(dist[m], half_seg))
            if not near:
                continue
            segs_m = _adjacent_segments(np.asarray(near)[np.newaxis, :], n)
            sm, lm, dm, im = self._best_on_segments(pts[m:m + 1], segs_m)
            if dm[0] < dist[m]:
                s[m], lat[m], dist[m], idx[m] = sm[0], lm[0], dm[0], im[0]
        return s, lat, dist, idx

    def _best_on_segments(self, pts: np.ndarray, segs: np.ndarray):
        """Nearest foot among candidate segments. pts (M, 2), segs (M, K) segment indices."""
        a = self.points_xy[segs]                       # (M, K, 2)
        d = self.points_xy[segs + 1] - a               # (M, K, 2)
        rel = pts[:, np.newaxis, :] - a
        len2 = np.einsum("mki,mki->mk", d, d)
        t = np.clip(np.einsum("mki,mki->mk", rel, d) / np.where(len2 > 0.0, len2, 1.0), 0.0, 1.0)
        foot = a + t[..., np.newaxis] * d
        diff = pts[:, np.newaxis, :] - foot
        dist2 = np.einsum("mki,mki->mk", diff, diff)
        best = np.argmin(dist2, axis=1)
        rows = np.arange(len(pts))
        seg = segs[rows, best]
        tb = t[rows, best]
        dist = np.sqrt(dist2[rows, best])
        cross = d[rows, best, 0] * diff[rows, best, 1] - d[rows, best, 1] * diff[rows, best, 0]
        lat = np.where(cross < 0.0, -dist, dist)
        s_next = self.s_m[seg + 1]
        # Exact end values when the foot is clamped, so callers can test s == length_m.
        s = np.where(tb >= 1.0, s_next, self.s_m[seg] + tb * (s_next - self.s_m[seg]))
        idx = seg + (tb >= 0.5)
        return s, lat, dist, idx


def _adjacent_segments(vidx: np.ndarray, n_points: int) -> np.ndarray:
    """(M, K) vertex indices -> (M, 2K) indices of the segments touching those vertices."""
    return np.concatenate([np.clip(vidx - 1, 0, n_points - 2),
                           np.clip(vidx, 0, n_points - 2)], axis=1)


def _check_spacing(spacing_m) -> float:
    if isinstance(spacing_m, bool) or not isinstance(spacing_m, (int, float, np.floating)):
        raise PathError(f"spacing_m: expected a number, got {spacing_m!r}")
    spacing = float(spacing_m)
    if not math.isfinite(spacing) or not 0.0 < spacing <= _SPACING_MAX_M:
        raise PathError(f"spacing_m: must be in (0, {_SPACING_MAX_M:g}] m, got {spacing_m!r}")
    return spacing


def _check_number(value, *, name: str, positive: bool = False) -> float:
    return real_number(value, name=name, error=PathError, positive=positive)


def check_point_budget(*, length_m: float, spacing_m: float) -> None:
    """Refuse a path of more than PATH_POINTS_MAX points before any of them is allocated."""
    points = length_m / spacing_m   # inf for an overflowing length: refused too
    if not points <= PATH_POINTS_MAX:
        raise PathError(f"spacing_m: {length_m:.4g} m of path at {spacing_m:g} m spacing is {points:.3g} "
                        f"points, over the budget of {PATH_POINTS_MAX:.3g}; raise spacing_m or shorten the path")


def uniform_grid(length_m: float, spacing_m: float) -> tuple[np.ndarray, float]:
    """Arc-length grid from 0 to length_m inclusive, step <= spacing_m, uniform.

    The step is shrunk (by less than spacing/length relative) so the end lies on the grid.
    """
    check_point_budget(length_m=length_m, spacing_m=spacing_m)
    n_steps = max(1, int(math.ceil(length_m / spacing_m - 1e-9)))
    step = length_m / n_steps
    s = np.arange(n_steps + 1, dtype=float) * step
    s[-1] = length_m
    return s, step


# ---- analytic path construction -----------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Piece:
    """A validated segment with its start state."""

    s0_m: float
    length_m: float
    x0_m: float
    y0_m: float
    heading0_rad: float
    curvature0_1pm: float
    curvature1_1pm: float   # curvature at the end (== curvature0 except for clothoids)
    kind: str               # "line", "arc", "clothoid"
    where: str              # its place in error messages, segments[i]

    def heading(self, u: np.ndarray) -> np.ndarray:
        dk = (self.curvature1_1pm - self.curvature0_1pm) / self.length_m
        return self.heading0_rad + self.curvature0_1pm * u + 0.5 * dk * u * u

    def curvature(self, u: np.ndarray) -> np.ndarray:
        dk = (self.curvature1_1pm - self.curvature0_1pm) / self.length_m
        return self.curvature0_1pm + dk * u

    def position(self, u: np.ndarray) -> np.ndarray:
        """(len(u), 2) positions at sorted local arc lengths u in [0, length]."""
        th0, k = self.heading0_rad, self.curvature0_1pm
        if self.kind == "line":
            x = self.x0_m + u * math.cos(th0)
            y = self.y0_m + u * math.sin(th0)
        elif self.kind == "arc":
            th = th0 + k * u
            x = self.x0_m + (np.sin(th) - math.sin(th0)) / k
            y = self.y0_m - (np.cos(th) - math.cos(th0)) / k
        else:
            return self._clothoid_position(u)
        return np.stack([x, y], axis=1)

    def _clothoid_position(self, u: np.ndarray) -> np.ndarray:
        # Quadrature of (cos, sin)(heading) between successive u values, accumulated.
        edges = np.concatenate([[0.0], u])
        gaps = np.diff(edges)
        k_max = max(abs(self.curvature0_1pm), abs(self.curvature1_1pm), 1e-12)
        sub_max = min(_QUAD_SUB_LEN_MAX_M, _QUAD_SUB_TURN_MAX_RAD / k_max)
        sub_intervals = float(np.max(gaps, initial=0.0)) / sub_max
        if sub_intervals * len(gaps) * len(_GAUSS_NODES) > QUAD_NODES_MAX:
            raise PathError(f"{self.where}.clothoid: {self.length_m:.4g} m turning to curvature "
                            f"{self.curvature1_1pm:.4g} 1/m "
                            f"needs {sub_intervals * len(gaps) * len(_GAUSS_NODES):.3g} quadrature nodes, over "
                            f"the budget of {QUAD_NODES_MAX:.3g}; shorten it or lower |curvature_end_1pm|")
        n_sub = max(1, int(math.ceil(sub_intervals)))
        frac = (np.arange(n_sub)[:, np.newaxis] + 0.5 * (_GAUSS_NODES[np.newaxis, :] + 1.0)) / n_sub
        nodes = edges[:-1, np.newaxis, np.newaxis] + gaps[:, np.newaxis, np.newaxis] * frac
        weights = (0.5 * _GAUSS_WEIGHTS / n_sub)[np.newaxis, np.newaxis, :] * gaps[:, None, None]
        th = self.heading(nodes)
        dx = np.sum(weights * np.cos(th), axis=(1, 2))
        dy = np.sum(weights * np.sin(th), axis=(1, 2))
        return np.stack([self.x0_m + np.cumsum(dx), self.y0_m + np.cumsum(dy)], axis=1)


def build_path(segments: Sequence[Segment], *, start_xy_m: Sequence[float] = (0.0, 0.0),
               start_heading_rad: float = 0.0, start_curvature_1pm: float = 0.0,
               spacing_m: float = 0.01) -> Path:
    """Chain segments into a Path sampled every spacing_m (shrunk slightly so the end point
    lies on the grid; see Path.spacing_m for the value used).

    Headings are analytic (linear in s on arcs, quadratic on clothoids) and continuous at the
    joins; arc positions are closed-form, clothoid positions 8-point Gauss-Legendre quadrature.
    A point exactly at a join takes the curvature of the following segment.
    """
    spacing = _check_spacing(spacing_m)
    if len(segments) == 0:
        raise PathError("segments: need at least one segment")
    try:
        x0, y0 = (float(v) for v in start_xy_m)
    except (TypeError, ValueError):
        raise PathError(f"start_xy_m: expected two numbers, got {start_xy_m!r}") from None
    if not (math.isfinite(x0) and math.isfinite(y0)):
        raise PathError(f"start_xy_m: must be finite, got {start_xy_m!r}")
    heading = _check_number(start_heading_rad, name="start_heading_rad")
    curvature = _check_number(start_curvature_1pm, name="start_curvature_1pm")

    pieces: list[_Piece] = []
    s0 = 0.0
    for i, seg in enumerate(segments):
        where = f"segments[{i}]"
        if isinstance(seg, Straight):
            length = _check_number(seg.length_m, name=f"{where}.length_m", positive=True)
            piece = _Piece(s0, length, x0, y0, heading, 0.0, 0.0, "line", where)
        elif isinstance(seg, Arc):
            radius = _check_number(seg.radius_m, name=f"{where}.radius_m", positive=True)
            angle = _check_number(seg.angle_rad, name=f"{where}.angle_rad")
            if angle == 0.0:
                raise PathError(f"{where}.angle_rad: must be non-zero, got {seg.angle_rad!r}")
            k = math.copysign(1.0 / radius, angle)
            piece = _Piece(s0, radius * abs(angle), x0, y0, heading, k, k, "arc", where)
        elif isinstance(seg, Clothoid):
            length = _check_number(seg.length_m, name=f"{where}.length_m", positive=True)
            k1 = _check_number(seg.curvature_end_1pm, name=f"{where}.curvature_end_1pm")
            piece = _Piece(s0, length, x0, y0, heading, curvature, k1, "clothoid", where)
        else:
            raise PathError(f"{where}: expected Straight, Arc or Clothoid, got "
                            f"{type(seg).__name__}")
        check_point_budget(length_m=s0 + piece.length_m, spacing_m=spacing)
        pieces.append(piece)
        end_xy = piece.position(np.array([piece.length_m]))[0]
        x0, y0 = float(end_xy[0]), float(end_xy[1])
        heading = float(piece.heading(np.array(piece.length_m)))
        curvature = piece.curvature1_1pm
        s0 += piece.length_m

    s, step = uniform_grid(s0, spacing)
    starts = np.array([p.s0_m for p in pieces])
    owner = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(pieces) - 1)
    points = np.empty((len(s), 2))
    headings = np.empty(len(s))
    curvatures = np.empty(len(s))
    for j, piece in enumerate(pieces):
        sel = np.flatnonzero(owner == j)
        if sel.size == 0:
            continue
        u = np.clip(s[sel] - piece.s0_m, 0.0, piece.length_m)
        points[sel] = piece.position(u)
        headings[sel] = piece.heading(u)
        curvatures[sel] = piece.curvature(u)
    # The last point is the analytic end state (avoids round-off in s[-1] - s0).
    last = pieces[-1]
    points[-1] = (x0, y0)
    headings[-1] = heading
    curvatures[-1] = last.curvature1_1pm
    return Path(points_xy=points, s_m=s, heading_rad=headings, curvature_1pm=curvatures,
                spacing_m=step)


# ---- paths from recorded points -----------------------------------------------------------


def chord_lengths_m(points_xy: np.ndarray) -> np.ndarray:
    """(N - 1,) lengths of the chords of an (N, 2) polyline."""
    return np.hypot(*np.diff(points_xy, axis=0).T)


def dedupe_points(points_xy: np.ndarray, *, tol_m: float = 1e-9) -> np.ndarray:
    """Indices of the points kept after dropping those within tol_m of their predecessor."""
    steps = chord_lengths_m(points_xy)
    return np.concatenate([[0], np.flatnonzero(steps > tol_m) + 1])


def vertex_headings_rad(points_xy: np.ndarray) -> np.ndarray:
    """(N,) heading at each vertex of an (N, 2) polyline without repeated points.

    Each chord's heading is atan2 of successive points, unwrapped along the polyline; a
    vertex gets the mean of its two chords (the bisector, which is the exact tangent for
    points equally spaced on a circle), the end vertices their single chord.
    """
    d = np.diff(points_xy, axis=0)
    chord = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    inner = 0.5 * (chord[:-1] + chord[1:])
    return np.concatenate([[chord[0]], inner, [chord[-1]]])


def path_from_points(points_xy: np.ndarray, *, spacing_m: float,
                     heading_rad: np.ndarray | None = None) -> Path:
    """Resample an (N, 2) polyline to uniform arc-length spacing.

    Positions: linear interpolation in chord arc length (consecutive repeats dropped).
    Heading: given (N,) headings (np.unwrap'ed) or `vertex_headings_rad`, linearly
    interpolated in arc length. Curvature: the derivative of those vertex headings with
    respect to arc length by np.gradient (second-order central differences on the input
    vertices, which is the light smoothing), linearly interpolated to the new points.
    """
    spacing = _check_spacing(spacing_m)
    pts = np.asarray(points_xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise PathError(f"points_xy: expected shape (N, 2), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise PathError("points_xy: contains non-finite values")
    if heading_rad is not None:
        given = np.asarray(heading_rad, dtype=float)
        if given.shape != (pts.shape[0],):
            raise PathError(f"heading_rad: expected shape ({pts.shape[0]},), got {given.shape}")
        if not np.all(np.isfinite(given)):
            raise PathError("heading_rad: contains non-finite values")
    if pts.shape[0] < 2:
        raise PathError("points_xy: need at least 2 distinct points")
    keep = dedupe_points(pts)
    if keep.size < 2:
        raise PathError("points_xy: need at least 2 distinct points")
    pts = pts[keep]
    s_raw = np.concatenate([[0.0], np.cumsum(chord_lengths_m(pts))])
    if heading_rad is None:
        h_raw = vertex_headings_rad(pts)
    else:
        h_raw = np.unwrap(given[keep])
    k_raw = np.gradient(h_raw, s_raw)
    s, step = uniform_grid(float(s_raw[-1]), spacing)
    points = np.stack([np.interp(s, s_raw, pts[:, 0]), np.interp(s, s_raw, pts[:, 1])], axis=1)
    points[-1] = pts[-1]
    return Path(points_xy=points, s_m=s, heading_rad=np.interp(s, s_raw, h_raw),
                curvature_1pm=np.interp(s, s_raw, k_raw), spacing_m=step)


# ---- u-turns ------------------------------------------------------------------------------


def uturn_radius_m(*, steer_fraction: float, wheelbase_m: float,
                   steer_max_rad: float = 0.24) -> float:
    """Kinematic turn radius R = wheelbase / tan(p * steer_max) for steering fraction p."""
    p = _check_number(steer_fraction, name="steer_fraction")
    if not 0.0 < p <= 1.0:
        raise PathError(f"steer_fraction: must be in (0, 1], got {steer_fraction!r}")
    wheelbase = _check_number(wheelbase_m, name="wheelbase_m", positive=True)
    steer_max = _check_number(steer_max_rad, name="steer_max_rad", positive=True)
    if steer_max >= 0.5 * math.pi:
        raise PathError(f"steer_max_rad: must be < pi/2, got {steer_max_rad!r}")
    return wheelbase / math.tan(p * steer_max)


def uturn_segments(*, radius_m: float, lead_in_m: float, lead_out_m: float,
                   transition_m: float = 0.0, turn: str = "left") -> list[Segment]:
    """Straight, [clothoid to 1/R], arc, [clothoid back to 0], straight: heading change pi.

    With transition_m > 0 each clothoid turns transition_m / (2 R), so the arc turns
    pi - transition_m / R (which must stay > 0).
    """
    radius = _check_number(radius_m, name="radius_m", positive=True)
    lead_in = _check_number(lead_in_m, name="lead_in_m", positive=True)
    lead_out = _check_number(lead_out_m, name="lead_out_m", positive=True)
    transition = _check_number(transition_m, name="transition_m")
    if transition < 0.0:
        raise PathError(f"transition_m: must be >= 0, got {transition_m!r}")
    if turn not in ("left", "right"):
        raise PathError(f"turn: must be 'left' or 'right', got {turn!r}")
    arc_angle = math.pi - transition / radius
    if arc_angle <= 0.0:
        raise PathError(f"transition_m: must be < pi * radius_m = {math.pi * radius:.6g} m, "
                        f"got {transition_m!r}")
    sign = 1.0 if turn == "left" else -1.0
    segments: list[Segment] = [Straight(lead_in)]
    if transition > 0.0:
        segments.append(Clothoid(transition, sign / radius))
    segments.append(Arc(radius, sign * arc_angle))
    if transition > 0.0:
        segments.append(Clothoid(transition, 0.0))
    segments.append(Straight(lead_out))
    return segments
