"""Adaptive cross-section stations for road surface meshes: spacing set by how the surface
bends and twists, not by the road's length.

A surface mesh of cross-sections (every vertex on the surface, quads split in two triangles)
departs from the surface between its sections in two ways, both estimated from a coarse
sampling (COARSE_STEP_M apart, at the right edge, centre and left edge):

* chord error, ~ C h^2 for sections h apart: the height of the true surface under the chord's
  midpoint (its plan position moves by the sagitta on a curve) minus the chord's. From the
  second difference of the coarse points, C = error(2 step) / (2 step)^2.
* twist error, ~ T h w / 4 for quads h by w: a quad whose corners are not coplanar (a cross
  slope that changes, grade on a curve) is covered by two flat triangles that miss its centre
  by a quarter of the corners' non-planarity, which scales with the quad's area: T is the
  non-planarity of a coarse quad over its area.

A profile knot (surface.breakpoints_s_m, if the surface has them) is a kink of the height
away from the centre line, which neither term describes: every knot is a coarse node and a
station, and the chord term is not evaluated across it.

Each coarse interval gets the largest h with C h^2 + T w h / 4 <= max_error_m (clipped to
[min_station_m, max_station_m], and to the smallest of its neighbours so a kink in a profile
between two coarse samples is covered); intervals that allow less than their length are
subdivided, runs that allow more are merged. Straight, constant-slope stretches therefore
take one section every max_station_m, cross-slope ramps a section every ~0.1 m.
"""

from __future__ import annotations

import math

import numpy as np

from rcvsim.road.budget import MAX_ROAD_SAMPLES, check_budget
from rcvsim.road.mesh import road_stations, run_off_m, sample_road_points

COARSE_STEP_M = 1.0


def adaptive_stations(road, *, half_width_m: float, lateral_step_m: float, max_error_m: float,
                      min_station_m: float, max_station_m: float,
                      max_plan_error_m: float | None = None) -> np.ndarray:
    """Station arc lengths (S,), from -run_off to length + run_off, increasing.

    half_width_m: half of the meshed width; lateral_step_m: the largest gap between the mesh's
    columns (w above). The estimate of both error terms stays within max_error_m between
    stations, except where min_station_m is reached. max_plan_error_m: also keep the chords'
    sagitta in plan within it (a visual mesh: its edges must follow the curves; heights alone
    are what a wheel surface needs).
    """
    length = road.centreline.length_m + 2.0 * run_off_m(road)
    check_budget(what="coarse surface samples", needed=int(math.ceil(length / COARSE_STEP_M)) + 1,
                 budget=MAX_ROAD_SAMPLES, detail=f"{length / 1e3:.1f} km at {COARSE_STEP_M:g} m")
    coarse, is_break = _coarse_nodes(road)                                 # (N + 1,) each
    offsets = np.array([-half_width_m, 0.0, half_width_m])
    points = sample_road_points(road, s_m=coarse, lateral_offsets_m=offsets)  # (N + 1, 3, 3)
    step = np.diff(coarse)                                                 # (N,)
    chord = _chord_coefficient(points, half_width_m=half_width_m, is_break=is_break)  # (N,)
    twist = _twist_per_area(points, step=step, half_width_m=half_width_m)  # (N,)
    b = twist * lateral_step_m / 4.0
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(chord > 0.0, (-b + np.sqrt(b * b + 4.0 * chord * max_error_m)) / (2.0 * chord),
                     np.where(b > 0.0, max_error_m / b, np.inf))
    if max_plan_error_m is not None:
        # Sagitta of a chord of length h on curvature kappa: kappa h^2 / 8.
        kappa = _plan_curvature(points)
        with np.errstate(divide="ignore"):
            h = np.minimum(h, np.where(kappa > 0.0, np.sqrt(8.0 * max_plan_error_m / kappa), np.inf))
    h = np.clip(h, min_station_m, max_station_m)
    h = np.minimum(h, np.minimum(np.concatenate([h[:1], h[:-1]]), np.concatenate([h[1:], h[-1:]])))
    return _place(coarse, h, is_break=is_break, max_station_m=max_station_m)


def _coarse_nodes(road) -> tuple[np.ndarray, np.ndarray]:
    """Coarse sample arc lengths (N + 1,): COARSE_STEP_M apart plus the surface's knots
    (grid nodes closer than a hundredth of a step to a knot give way to it), and which are
    knots (N + 1,) bool."""
    grid = road_stations(road, station_m=COARSE_STEP_M)
    breaks_of = getattr(road.surface, "breakpoints_s_m", None)
    breaks = np.zeros(0) if breaks_of is None else np.asarray(breaks_of(), dtype=float)
    breaks = breaks[(breaks > grid[0]) & (breaks < grid[-1])]
    if breaks.size == 0:
        return grid, np.zeros(grid.shape, dtype=bool)
    nearest = _distance_to_sorted(grid, breaks)
    keep = (nearest > 0.01 * COARSE_STEP_M) | (np.arange(grid.size) == 0) | (np.arange(grid.size) == grid.size - 1)
    nodes = np.concatenate([grid[keep], breaks])
    order = np.argsort(nodes, kind="stable")
    is_break = np.concatenate([np.zeros(int(np.sum(keep)), dtype=bool), np.ones(breaks.size, dtype=bool)])
    return nodes[order], is_break[order]


def _distance_to_sorted(values: np.ndarray, sorted_points: np.ndarray) -> np.ndarray:
    """Distance from each of values (M,) to the nearest of sorted_points (K,), (M,)."""
    if sorted_points.size == 1:
        return np.abs(values - sorted_points[0])
    j = np.clip(np.searchsorted(sorted_points, values), 1, sorted_points.size - 1)
    return np.minimum(np.abs(values - sorted_points[j - 1]), np.abs(values - sorted_points[j]))


def _chord_coefficient(points: np.ndarray, *, half_width_m: float, is_break: np.ndarray) -> np.ndarray:
    """C per coarse interval (N,): max over the three columns and the interval's two nodes
    (a knot node contributes nothing: its stencil straddles the kink)."""
    before, node, after = points[:-2], points[1:-1], points[2:]            # (N - 1, 3, 3)
    mid = 0.5 * (before + after)
    # The chord midpoint's plan position, relative to the node, in the node's section frame.
    sagitta = mid[..., :2] - node[..., :2]
    left = node[:, 2, :2] - node[:, 0, :2]
    left = left / np.linalg.norm(left, axis=-1, keepdims=True)
    along = after[:, 1, :2] - before[:, 1, :2]
    along_length = np.linalg.norm(along, axis=-1)
    along = along / along_length[:, None]
    lateral_slope = (node[:, 2, 2] - node[:, 0, 2]) / (2.0 * half_width_m)           # (N - 1,)
    along_slope = (after[..., 2] - before[..., 2]) / along_length[:, None]           # (N - 1, 3)
    surface_under_mid = (node[..., 2] + lateral_slope[:, None] * np.einsum("kci,ki->kc", sagitta, left)
                         + along_slope * np.einsum("kci,ki->kc", sagitta, along))
    error = np.max(np.abs(surface_under_mid - mid[..., 2]), axis=1)                  # (N - 1,)
    node_c = np.where(is_break[1:-1], 0.0, error / along_length ** 2)
    node_c = np.concatenate([node_c[:1], node_c, node_c[-1:]])                       # (N + 1,)
    return np.maximum(node_c[:-1], node_c[1:])


def _plan_curvature(points: np.ndarray) -> np.ndarray:
    """Largest plan curvature of the three columns per coarse interval (N,), from the
    turn of the chord directions at each node."""
    chords = np.diff(points[..., :2], axis=0)                                       # (N, 3, 2)
    heading = np.arctan2(chords[..., 1], chords[..., 0])
    turn = np.abs(np.angle(np.exp(1j * np.diff(heading, axis=0))))                # (N - 1, 3)
    length = np.linalg.norm(chords, axis=-1)
    node_k = np.max(turn / (0.5 * (length[:-1] + length[1:])), axis=1)             # (N - 1,)
    node_k = np.concatenate([node_k[:1], node_k, node_k[-1:]])
    return np.maximum(node_k[:-1], node_k[1:])


def _twist_per_area(points: np.ndarray, *, step: np.ndarray, half_width_m: float) -> np.ndarray:
    """T per coarse interval (N,): non-planarity of its right and left half quads per m^2."""
    worst = np.zeros(step.shape[0])
    for a, b in ((0, 1), (1, 2)):
        p00, p01 = points[:-1, a], points[:-1, b]
        p10, p11 = points[1:, a], points[1:, b]
        normal = np.cross(p01 - p00, p10 - p00)
        off_plane = np.einsum("ki,ki->k", normal, p11 - p00) / normal[:, 2]
        worst = np.maximum(worst, np.abs(off_plane) / (step * half_width_m))
    return worst


def _place(coarse: np.ndarray, h: np.ndarray, *, is_break: np.ndarray, max_station_m: float) -> np.ndarray:
    """Stations over the coarse intervals: interval i split into ceil(len / h_i) equal parts
    where h_i < len, else merged with its successors while every merged h allows the span
    (never across a knot)."""
    out = [coarse[:1]]
    n = h.shape[0]
    i = 0
    while i < n:
        length = coarse[i + 1] - coarse[i]
        if h[i] < length:
            parts = int(math.ceil(length / h[i] - 1e-9))
            out.append(np.linspace(coarse[i], coarse[i + 1], parts + 1)[1:])
            i += 1
            continue
        allowed = h[i]
        j = i + 1
        while j < n and not is_break[j] and coarse[j + 1] - coarse[i] <= min(allowed, h[j], max_station_m) + 1e-9:
            allowed = min(allowed, h[j])
            j += 1
        out.append(coarse[j:j + 1])
        i = j
    return np.concatenate(out)
