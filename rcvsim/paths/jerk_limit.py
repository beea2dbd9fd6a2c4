"""The fastest speed profile under a cap whose acceleration changes within a jerk limit.

The forward-backward pass of rcvsim.paths.speed_profile switches from full acceleration to full
braking at a point: at a speed peak between two curves it asks the car to go from +a to -d at
once. A controller whose |dax/dt| is limited (the MPCs' ax_rate_max_mps3) cannot follow that;
the car arrives too fast and brakes late, and the lateral error peaks where the reference does
(an S-bend's inflection at 10 m/s: max ε 0.044 m against 0.005 m at a constant speed).

So the profile is re-solved as a linear programme in b = v^2 over a grid of at most GRID_STEP_M:
maximise a weighted sum of b (the travel time linearised at the cap, the curves' own speeds
first: _weights) subject to

* b <= the forward-backward profile's v^2 (the curvature cap and the acceleration ramps),
  b >= MIN_SPEED^2;
* the acceleration a = (b[k+1] - b[k]) / (2 h) within [-decel, accel] on each cell;
* the change of a between neighbouring cells within jerk_max * dt, with dt = h / v taken at the
  forward-backward speed: an upper bound of v, so dt is a lower bound and the jerk limit holds
  whatever speed the solution takes there.

The grid is coarser than the path where the path is dense (a 5 km OpenDRIVE road at 0.01 m
would be 500 000 unknowns); each grid node's cap is the smallest over the cells either side,
and each cell's limits the tightest within it, so the profile interpolated back onto the path
keeps every bound. HiGHS's dual simplex (scipy) solves 10 000 nodes in ~0.2 s.
"""

from __future__ import annotations

import math

import numpy as np

from rcvsim.util.errors import InputError

GRID_STEP_M = 0.5
# The curves' speeds outweigh the rest: with 100 the LP still gave up 0.1 % of an arc's exit
# speed to start the next acceleration earlier.
VALLEY_PRIORITY = 1e4


class JerkLimitError(InputError):
    """The jerk-limited profile could not be solved; the message says which profile."""


def _grid(s_m: np.ndarray) -> np.ndarray:
    """Indices of the path points that are the grid's nodes (both ends included)."""
    spacing = float(np.median(np.diff(s_m)))
    step = max(int(math.floor(GRID_STEP_M / spacing + 1e-9)), 1)
    nodes = np.arange(0, len(s_m), step)
    return nodes if nodes[-1] == len(s_m) - 1 else np.append(nodes, len(s_m) - 1)


def _tightest(values: np.ndarray, nodes: np.ndarray, *, around_nodes: bool) -> np.ndarray:
    """The smallest of `values` (N,) over each node's neighbouring cells (around_nodes, (K,)),
    or over each cell between two nodes ((K-1,))."""
    lows = np.minimum.reduceat(values, nodes[:-1])               # cell k: points nodes[k]..nodes[k+1]-1
    cells = np.minimum(lows, values[nodes[1:]])                  # ... and its far end
    if not around_nodes:
        return cells
    return np.minimum(np.append(cells, np.inf), np.insert(cells, 0, np.inf))


def _valleys(cap_b: np.ndarray) -> np.ndarray:
    """Mask (K,) of the nodes on a stretch of equal cap whose neighbouring stretches (or the
    path's ends) are both higher: the curves' speeds, each the bottom of a braking curve."""
    starts = np.flatnonzero(np.append(True, np.abs(np.diff(cap_b)) > 1e-9 * cap_b[1:]))
    level = cap_b[starts]
    higher_before = np.append(True, level[:-1] > level[1:])
    higher_after = np.append(level[1:] > level[:-1], True)
    lengths = np.diff(np.append(starts, len(cap_b)))
    return np.repeat(higher_before & higher_after, lengths)


def _weights(cap_b: np.ndarray) -> np.ndarray:
    """The LP's gain per unit of b (K,). The time over the path, sum(h / sqrt(b)), linearised
    at the cap, gains most where the car is slow; the curves' own speeds come first
    (VALLEY_PRIORITY): with time alone the optimum brakes later and dips below a curve's speed
    (15 to 8.9 m/s at 2 m/s^2, j 1.5: 8.6 m/s at the arc's entry)."""
    weight = cap_b ** -1.5
    weight = weight / np.max(weight)
    return np.where(_valleys(cap_b), VALLEY_PRIORITY, 1.0) * weight


def jerk_limited_speed(*, s_m: np.ndarray, speed_cap_mps: np.ndarray, accel_max_mps2: np.ndarray,
                       decel_max_mps2: np.ndarray, jerk_max_mps3: float, min_speed_mps: float) -> np.ndarray:
    """Speed (N,) at the path's arc lengths s_m (N,), at most speed_cap_mps (N,: a profile that
    already keeps accel_max_mps2 / decel_max_mps2, (N,) each, both positive), changing its
    acceleration by at most jerk_max_mps3 per second. An infinite jerk returns the cap."""
    cap = np.asarray(speed_cap_mps, dtype=float)
    if not math.isfinite(jerk_max_mps3) or len(cap) < 4:
        return cap.copy()
    # scipy.optimize costs ~0.1 s to import: only profiles of kind limit need it.
    import scipy.sparse as sparse  # noqa: PLC0415
    from scipy.optimize import linprog  # noqa: PLC0415

    nodes = _grid(s_m)
    h = np.diff(s_m[nodes])
    cap_b = _tightest(cap, nodes, around_nodes=True) ** 2
    accel = _tightest(np.asarray(accel_max_mps2, dtype=float), nodes, around_nodes=False)
    decel = _tightest(np.asarray(decel_max_mps2, dtype=float), nodes, around_nodes=False)
    k = len(nodes)
    slope = sparse.diags([-0.5 / h, 0.5 / h], [0, 1], shape=(k - 1, k), format="csr")    # a per cell
    change = slope[1:] - slope[:-1]                                                        # a[c+1] - a[c]
    dt_s = 0.5 * (h[1:] + h[:-1]) / np.sqrt(cap_b[1:-1])
    a_ub = sparse.vstack([slope, -slope, change, -change], format="csc")
    b_ub = np.concatenate([accel, decel, jerk_max_mps3 * dt_s, jerk_max_mps3 * dt_s])
    lower = min(min_speed_mps ** 2, float(np.min(cap_b)))
    result = linprog(-_weights(cap_b), A_ub=a_ub, b_ub=b_ub, bounds=np.column_stack([np.full(k, lower), cap_b]),
                     method="highs-ds")
    if result.status != 0:
        raise JerkLimitError(f"speed_profile.jerk_max_mps3: the jerk-limited speed profile (derived from "
                             f"the path's curvature) could not be solved: {result.message}")
    b_nodes = np.minimum(result.x, cap_b)
    return np.minimum(np.sqrt(np.maximum(np.interp(s_m, s_m[nodes], b_nodes), 0.0)), cap)
