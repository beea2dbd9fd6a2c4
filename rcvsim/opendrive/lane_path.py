"""The driven path: the centre of one lane along a chain of roads, as a rcvsim Path.

The lane centre is P(s) = R(s) + t(s) N(s) on the reference line R (heading hdg, curvature k,
left normal N). With A = 1 - k t and B = dt/ds its arc length grows by sqrt(A^2 + B^2) per
unit s, its heading is hdg + atan2(B, A) and its curvature
(k + (A B' - B A') / (A^2 + B^2)) / sqrt(A^2 + B^2), A' = -(k' t + k t'), B' = t''.
The path's uniform arc-length grid is mapped back to reference s through the cumulative arc
length (trapezoids at the path spacing; exact when the lane is at a constant offset on lines,
and to ~1e-9 relative elsewhere); every point is then evaluated in closed form.
"""

from __future__ import annotations

import dataclasses
import pathlib

import numpy as np

from rcvsim.opendrive.chain import Chain, ChainError
from rcvsim.opendrive.parse import OpenDriveError, read_opendrive
from rcvsim.paths.path import Path, check_point_budget, uniform_grid

# The lane centre must stay this far inside the reference line's centre of curvature.
_FOLD_MARGIN = 0.05


@dataclasses.dataclass(frozen=True, eq=False)
class OpenDriveImport:
    """How a path was read from an OpenDRIVE file (Path.fit of an imported path).

    s_ref_m: (N,) chain s of the reference line at each path point. paved_width_m: twice the
    smallest distance from the lane centre to the nearer outer edge of the road. notes: one
    line on what the reader did not read (empty if it read everything).
    """

    file_name: str
    road_ids: tuple[str, ...]
    lane_id: int
    chain: Chain
    s_ref_m: np.ndarray
    paved_width_m: float
    length_m: float
    notes: tuple[str, ...] = ()
    method: str = "opendrive"

    def as_metrics(self) -> dict:
        return {"path_source": "opendrive", "opendrive_file": self.file_name,
                "opendrive_roads": ",".join(self.road_ids), "opendrive_lane": self.lane_id,
                "path_length_m": self.length_m}


def _lane_geometry(chain: Chain, s: np.ndarray):
    x, y, hdg, k = chain.pose(s)
    t, dt, ddt = chain.lane_t(s)
    a, b = 1.0 - k * t, dt
    return x, y, hdg, k, t, a, b, ddt


def load_opendrive_path(file: pathlib.Path, *, road_ids: tuple[str, ...], lane: int | None,
                        spacing_m: float) -> Path:
    """The centre of `lane` (None: the first right-hand driving lane) along the roads, every
    spacing_m; OpenDriveError / ChainError (one line) for a file that cannot be used."""
    odr = read_opendrive(file)
    chain = Chain(odr, road_ids, lane=lane)
    check_point_budget(length_m=chain.length_m, spacing_m=spacing_m)
    n = max(2, int(np.ceil(chain.length_m / spacing_m)) + 1)
    # Nodes just before and after every record start: the lane's speed jumps where the
    # curvature does, and a trapezoid across the jump would be off by ~jump * t * spacing / 2.
    knots = chain.breakpoints_s_m()
    knots = knots[(knots > 1e-6) & (knots < chain.length_m - 1e-6)]
    s_fine = np.union1d(np.linspace(0.0, chain.length_m, n), np.concatenate([knots - 1e-9, knots + 1e-9]))
    x, y, hdg, k, t, a, b, _ = _lane_geometry(chain, s_fine)
    if np.any(a < _FOLD_MARGIN):
        i = int(np.argmin(a))
        raise ChainError(f"{odr.name}: lane {chain.lane_id} lies {abs(t[i]):.2f} m from the reference line at "
                         f"s {s_fine[i]:.1f}, beyond the centre of its curvature (radius {1 / abs(k[i]):.2f} m)")
    speed = np.hypot(a, b)
    sigma = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(s_fine))])
    left, right = chain.edges_t(s_fine)
    paved = 2.0 * float(min(np.min(left - t), np.min(t - right)))
    grid, step = uniform_grid(float(sigma[-1]), spacing_m)
    s_ref = np.interp(grid, sigma, s_fine)
    s_ref[-1] = chain.length_m
    x, y, hdg, k, t, a, b, ddt = _lane_geometry(chain, s_ref)
    dk = chain.curvature_slope(s_ref)
    left_x, left_y = -np.sin(hdg), np.cos(hdg)
    points = np.stack([x + t * left_x, y + t * left_y], axis=1)
    heading = hdg + np.arctan2(b, a)
    da = -(dk * t + k * b)   # b = dt/ds
    speed = np.hypot(a, b)
    curvature = (k + (a * ddt - b * da) / speed ** 2) / speed
    notes = (f"{odr.name}: not read: {', '.join(odr.ignored)}",) if odr.ignored else ()
    report = OpenDriveImport(file_name=odr.name, road_ids=chain.road_ids, lane_id=chain.lane_id, chain=chain,
                             s_ref_m=s_ref, paved_width_m=paved, length_m=float(grid[-1]), notes=notes)
    return Path(points_xy=points, s_m=grid, heading_rad=heading, curvature_1pm=curvature, spacing_m=step, fit=report)


__all__ = ["OpenDriveImport", "load_opendrive_path", "OpenDriveError", "ChainError"]
