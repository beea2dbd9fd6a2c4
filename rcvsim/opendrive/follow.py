"""How closely a run's felt grade and bank follow the road file's.

The file's grade and bank at a trace row: the OpenDRIVE surface's gradient at the CoG's plan
position, taken along the car's yaw (rcvsim.road.surface sign conventions). The run's: the
trace's grade_rad and bank_rad columns, which the MuJoCo plant measures as the plane of its
four wheels' contact normals on the road it drives (ray casts onto the wheel-surface mesh
built from the file) and the bicycle plant takes from the surface itself. Differences are in
percent of grade (100 * |tan(run) - tan(file)|, percentage points), over the rows where the
car moves at least MOVING_MPS (at rest on its suspension it settles first).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from rcvsim.road.surface import slopes_along

MOVING_MPS = 1.0


@dataclasses.dataclass(frozen=True)
class FeelFollow:
    rows: int
    max_grade_error_pct: float
    max_bank_error_pct: float
    max_abs_grade_pct: float     # the file's, over the same rows
    max_abs_bank_pct: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def feel_follow(*, trace: dict[str, np.ndarray], surface) -> FeelFollow:
    """trace: columns x_m, y_m, yaw_rad, vx_mps, grade_rad, bank_rad (each (T,)); surface: the
    road's RoadSurface (gradient(x, y) vectorised)."""
    moving = np.asarray(trace["vx_mps"]) >= MOVING_MPS
    x, y = np.asarray(trace["x_m"])[moving], np.asarray(trace["y_m"])[moving]
    yaw = np.asarray(trace["yaw_rad"])[moving]
    gx, gy = surface.gradient(x, y)
    file_grade, file_bank = slopes_along(gx, gy, yaw)   # tan(grade), tan(bank)
    run_grade = np.tan(np.asarray(trace["grade_rad"])[moving])
    run_bank = np.tan(np.asarray(trace["bank_rad"])[moving])
    if not np.any(moving):
        return FeelFollow(rows=0, max_grade_error_pct=float("nan"), max_bank_error_pct=float("nan"),
                          max_abs_grade_pct=float("nan"), max_abs_bank_pct=float("nan"))
    return FeelFollow(rows=int(np.count_nonzero(moving)),
                      max_grade_error_pct=100.0 * float(np.max(np.abs(run_grade - file_grade))),
                      max_bank_error_pct=100.0 * float(np.max(np.abs(run_bank - file_bank))),
                      max_abs_grade_pct=100.0 * float(np.max(np.abs(file_grade))),
                      max_abs_bank_pct=100.0 * float(np.max(np.abs(file_bank))))
