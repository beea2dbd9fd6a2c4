"""The reference generator's per-step arithmetic (mpc.reference), compiled.

The windowed closest-point search, the selected points and their chords, the chord headings'
unwrap check and curvature, and the state and input references: each is the numpy expression
it replaced, operation for operation, and numpy still takes the atan2 and atan (see
mpc.compiled for why that keeps the results to the bit).
"""

from __future__ import annotations

import math

import numpy as np

from mpc.compiled import kernel


@kernel
def _argmin_squared_distance(points, lo, hi, x_m, y_m):
    """lo + np.argmin of the squared distances of points[lo:hi] to (x, y): the first minimum,
    or the first NaN if there is one (as np.argmin)."""
    best_index, best = lo, np.inf
    for k in range(lo, hi):
        d2 = (points[k, 0] - x_m) ** 2 + (points[k, 1] - y_m) ** 2
        if np.isnan(d2):
            return k
        if d2 < best or k == lo:
            best_index, best = k, d2
    return best_index


@kernel
def closest_index(points, x_m, y_m, last_index, window_points):
    """Index of the point of points (N, 2) closest to (x, y): all of them if last_index < 0,
    else a window around last_index (a quarter behind, the rest ahead) that slides on while the
    closest point sits at its far edge (mpc.reference.PathCursor)."""
    count = points.shape[0]
    if last_index < 0:
        return _argmin_squared_distance(points, 0, count, x_m, y_m)
    index = last_index
    while True:
        lo = max(index - window_points // 4, 0)
        hi = min(index + window_points, count)
        found = _argmin_squared_distance(points, lo, hi, x_m, y_m)
        if found == hi - 1 and hi < count:
            index = found
            continue
        return found


@kernel
def chords(points_xy, first, step, last, indices, points, chord_xy):
    """Selected points first + step * k (k < len(indices), clamped to last) into indices and
    points (len, 2), and their chords, x then y, into chord_xy (2, len - 1)."""
    for k in range(indices.shape[0]):
        index = min(first + step * k, last)
        indices[k] = index
        points[k, 0] = points_xy[index, 0]
        points[k, 1] = points_xy[index, 1]
    for k in range(indices.shape[0] - 1):
        chord_xy[0, k] = points[k + 1, 0] - points[k, 0]
        chord_xy[1, k] = points[k + 1, 1] - points[k, 1]


@kernel
def unwrapped_in_place(heading):
    """If no step of heading reaches pi (or is NaN): make heading what np.unwrap gives, 0.0
    added to all but the first, which turns -0.0 into 0.0, and return True; else leave it as it
    is and return False (np.unwrap's corrections are needed)."""
    for k in range(heading.shape[0] - 1):
        if not abs(heading[k + 1] - heading[k]) < math.pi:
            return False
    for k in range(1, heading.shape[0]):
        heading[k] += 0.0
    return True


@kernel
def unwrapped_curvature(heading, length_m, rows, curvature):
    """unwrapped_in_place(heading), and if it did, curvature[:rows] = its steps over length_m;
    returns whether it did."""
    if not unwrapped_in_place(heading):
        return False
    for k in range(rows):
        curvature[k] = (heading[k + 1] - heading[k]) / length_m
    return True


@kernel
def fill_references(heading, offset_rad, speed_mps, speed_profile, accel_profile, indices, points,
                    curvature, wheelbase_m, counter_phase, states, inputs):
    """The state references states (rows, 4 or 6) and the inputs' acceleration and pre-atan
    steering (L kappa, or L kappa / 2 counter-phase) in inputs[:, :2] (hp, nu).

    speed_profile / accel_profile: the path's profile (empty: the constant speed_mps, 0 m/s^2).
    """
    rows, horizon = states.shape[0], inputs.shape[0]
    profiled = speed_profile.shape[0] > 0
    for k in range(rows):
        states[k, 1] = heading[k] + offset_rad
        states[k, 0] = speed_profile[indices[k]] if profiled else speed_mps
        states[k, 2] = points[k, 0]
        states[k, 3] = points[k, 1]
        if states.shape[1] == 6:
            states[k, 4] = 0.0
            states[k, 5] = curvature[k] * states[k, 0]
    for k in range(horizon):
        inputs[k, 0] = accel_profile[indices[k]] if profiled else 0.0
        steering = wheelbase_m * curvature[k]
        inputs[k, 1] = steering / 2.0 if counter_phase else steering
