"""How far a fitted path's heading is from the true road's, for the refinement tests
(tests/test_curvature_fit.py, tests/test_knot_fit.py)."""

from __future__ import annotations

import math

import numpy as np


def heading_error_rad(path, truth) -> float:
    """The largest |heading error| [rad] of path's points against the truth at their projections."""
    s_true, _, _ = truth.project_many(path.points_xy)
    error = (path.heading_rad - truth.heading_at(s_true) + math.pi) % (2.0 * math.pi) - math.pi
    return float(np.max(np.abs(error)))
