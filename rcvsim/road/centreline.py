"""The centre line as a table: s, x, y, z, heading, curvature, grade and bank at every path point.

For checking an imported road against the tool that made it (`python -m rcvsim road SCENARIO
--centreline FILE.csv`). z is the surface height at the path point; grade and bank are the
ones a car driving along the path feels there (rcvsim.road.surface sign conventions: grade > 0
rising ahead, bank > 0 falling to the left).
"""

from __future__ import annotations

import io
import pathlib

import numpy as np

from rcvsim.road.mesh import defined_along_centreline
from rcvsim.road.surface import normal_from_gradient, slopes_along
from rcvsim.util.files import write_text_atomic

COLUMNS = ("s_m", "x_m", "y_m", "z_m", "heading_rad", "curvature_1pm", "grade_rad", "bank_rad")


def centreline_table(road) -> dict[str, np.ndarray]:
    """COLUMNS -> (N,) arrays at the points of road.centreline."""
    path, surface = road.centreline, road.surface
    x, y = path.points_xy[:, 0], path.points_xy[:, 1]
    if defined_along_centreline(road):
        zero = np.zeros(path.num_points)
        z, gx, gy = surface.height_and_gradient_on_path(path.s_m, zero)
        z = np.asarray(z, dtype=float)
        normal = normal_from_gradient(np.asarray(gx, dtype=float), np.asarray(gy, dtype=float))
    else:
        z = np.asarray(surface.height_m(x, y), dtype=float)
        normal = np.asarray(surface.normal(x, y), dtype=float)
    gx, gy = -normal[:, 0] / normal[:, 2], -normal[:, 1] / normal[:, 2]
    tan_grade, tan_bank = slopes_along(gx, gy, path.heading_rad)
    return {"s_m": path.s_m, "x_m": x, "y_m": y, "z_m": z, "heading_rad": path.heading_rad,
            "curvature_1pm": path.curvature_1pm, "grade_rad": np.arctan(tan_grade),
            "bank_rad": np.arctan(tan_bank)}


def write_centreline_csv(road, target: pathlib.Path) -> pathlib.Path:
    """Write centreline_table(road) as CSV (header COLUMNS), atomically; returns target."""
    table = centreline_table(road)
    data = np.stack([table[name] for name in COLUMNS], axis=1)
    buffer = io.StringIO()
    buffer.write(",".join(COLUMNS) + "\n")
    np.savetxt(buffer, data, fmt=["%.4f", "%.4f", "%.4f", "%.5f", "%.8f", "%.8f", "%.8f", "%.8f"], delimiter=",")
    write_text_atomic(target, buffer.getvalue())
    return target
