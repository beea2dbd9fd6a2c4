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
    or the first NaN if there is one (as np.argmin); hi > lo.

    The NaN test comes after the comparison, which a NaN fails: one well-predicted branch a
    point where testing first took two (the search runs over ~1000 points a step)."""
    dx, dy = points[lo, 0] - x_m, points[lo, 1] - y_m
    best_index, best = lo, dx * dx + dy * dy
    if np.isnan(best):
        return lo
    for k in range(lo + 1, hi):
        dx, dy = points[k, 0] - x_m, points[k, 1] - y_m
        d2 = dx * dx + dy * dy
        if d2 < best:
            best_index, best = k, d2
        elif np.isnan(d2):
            return k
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
    steering (L kappa, or L kappa / 2 counter-phase) in inputs[:, :2] (hp, nu); a rear column
    (nu = 3) is zeroed (the zero-rear reference; a counter-phase one is written after the atan).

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
        if inputs.shape[1] == 3:
            inputs[k, 2] = 0.0


# The interpolated reference (mpc.reference, reference_step "interpolated"): positions, values
# and headings at fractional positions along the path. A fractional position s counts points:
# s = 2.25 lies a quarter of the way from point 2 to point 3.


@kernel
def fractional_position(points, index, x_m, y_m):
    """Where (x, y) projects onto the path next to its closest point `index`: index + t on
    the segment ahead if the projection falls there (t in [0, 1]), else index - 1 + t on the
    one behind (t in [0, 1]), else index. points (N, 2)."""
    count = points.shape[0]
    if index + 1 < count:
        dx, dy = points[index + 1, 0] - points[index, 0], points[index + 1, 1] - points[index, 1]
        length2 = dx * dx + dy * dy
        if length2 > 0.0:
            t = ((x_m - points[index, 0]) * dx + (y_m - points[index, 1]) * dy) / length2
            if t >= 0.0:
                return index + min(t, 1.0)
    if index >= 1:
        dx, dy = points[index, 0] - points[index - 1, 0], points[index, 1] - points[index - 1, 1]
        length2 = dx * dx + dy * dy
        if length2 > 0.0:
            t = ((x_m - points[index - 1, 0]) * dx + (y_m - points[index - 1, 1]) * dy) / length2
            return index - 1 + min(max(t, 0.0), 1.0)
    return float(index)


@kernel
def sample_positions(points, start_dir, end_dir, spacing_m, s0, step, offsets, out):
    """Path positions at s0 + k step + offsets[j] into out[j, k] (len(offsets), rows, 2): linear
    between neighbouring points; before the first point and past the last the path goes on
    straight along start_dir / end_dir (unit vectors (2,)), spacing_m per point."""
    last = points.shape[0] - 1
    for j in range(offsets.shape[0]):
        for k in range(out.shape[1]):
            s = s0 + k * step + offsets[j]
            if s >= last:
                beyond_m = (s - last) * spacing_m
                out[j, k, 0] = points[last, 0] + beyond_m * end_dir[0]
                out[j, k, 1] = points[last, 1] + beyond_m * end_dir[1]
            elif s <= 0.0:
                out[j, k, 0] = points[0, 0] + s * spacing_m * start_dir[0]
                out[j, k, 1] = points[0, 1] + s * spacing_m * start_dir[1]
            else:
                i = int(s)
                t = s - i
                out[j, k, 0] = points[i, 0] + t * (points[i + 1, 0] - points[i, 0])
                out[j, k, 1] = points[i, 1] + t * (points[i + 1, 1] - points[i, 1])


@kernel
def sample_values(values, s0, step, offset, out):
    """values (N,) at s0 + k step + offset into out (rows,): linear between neighbouring
    points, held at the first / last value outside the path."""
    last = values.shape[0] - 1
    for k in range(out.shape[0]):
        s = s0 + k * step + offset
        if s >= last:
            out[k] = values[last]
        elif s <= 0.0:
            out[k] = values[0]
        else:
            i = int(s)
            out[k] = values[i] + (s - i) * (values[i + 1] - values[i])


# 2^63: from here on numpy's float -> int64 cast overflows (to INT64_MIN on x86-64, which the
# clip makes 0; positions that far are 1e12 times the longest path allowed).
_INT64_END = 9.223372036854775808e18


@kernel
def sample_indices(s0, step, last, out):
    """np.clip((s0 + step * np.arange(len(out))).astype(np.int64), 0, last) into out (rows,):
    the path points at or behind the sampled positions. The cast truncates toward zero as
    astype does; a NaN, a negative or an overflowing position gives 0, as astype's INT64_MIN
    (x86-64) then the clip do. One call in place of numpy's four (np.clip alone costs ~3 us)."""
    for k in range(out.shape[0]):
        s = s0 + step * k
        out[k] = min(np.int64(s), last) if 0.0 < s < _INT64_END else 0


@kernel
def unwrapped_headings_curvature(heading, heading_ahead, length_m, curvature):
    """Unwrap heading (rows,) in place, each within pi of the one before, and heading_ahead
    (rows,) onto heading row by row; curvature (rows,) = (heading_ahead - heading) / length_m."""
    two_pi = 2.0 * math.pi
    for k in range(heading.shape[0]):
        if k > 0:
            while heading[k] - heading[k - 1] > math.pi:
                heading[k] -= two_pi
            while heading[k] - heading[k - 1] < -math.pi:
                heading[k] += two_pi
        while heading_ahead[k] - heading[k] > math.pi:
            heading_ahead[k] -= two_pi
        while heading_ahead[k] - heading[k] < -math.pi:
            heading_ahead[k] += two_pi
        curvature[k] = (heading_ahead[k] - heading[k]) / length_m


@kernel
def _heading_integral_at(knot_integral, segment_heading, s):
    """The integral over [0, s] (in points x rad) of the path's tangent heading: linear between
    the segment headings segment_heading (M,), each at its segment's middle (i + 0.5), constant
    before the first middle and past the last; knot_integral (M,) holds the integral at the
    middles."""
    last = segment_heading.shape[0] - 1
    if s <= 0.5:
        return s * segment_heading[0]
    if s >= last + 0.5:
        return knot_integral[last] + (s - (last + 0.5)) * segment_heading[last]
    i = int(s - 0.5)
    t = s - 0.5 - i
    return knot_integral[i] + t * segment_heading[i] + 0.5 * t * t * (segment_heading[i + 1] - segment_heading[i])


@kernel
def sample_mean_headings(knot_integral, segment_heading, s0, step, offset, width, out):
    """The mean tangent heading over [s, s + width] (width > 0 points), s = s0 + k step + offset,
    into out (rows,). The tangent is linear between the segments' middles, so on an arc the
    mean is the chord heading of the arc and moves continuously with s (the chord between
    points interpolated on the polygon would turn by up to spacing / R within a spacing)."""
    for k in range(out.shape[0]):
        s = s0 + k * step + offset
        out[k] = (_heading_integral_at(knot_integral, segment_heading, s + width)
                  - _heading_integral_at(knot_integral, segment_heading, s)) / width
