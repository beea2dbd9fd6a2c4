"""The hinted polyline projection of rcvsim.paths.path.Path, compiled.

A plant and the runner project the car on the centre line every period: in numpy and Python
floats that cost ~50 us, for a window of a few hundred points and a handful of candidate
segments. This kernel does the same operations in the same order (the squared vertex
distances, the candidate segments next to the near vertices, the first nearest foot among
them, its exact end values), so the projections are the same to the bit; the only function
it takes is the square root, which IEEE rounds exactly.
"""

from __future__ import annotations

import numpy as np

from mpc.compiled import kernel


@kernel
def project_in_window(points_xy, s_m, segment_lengths_m, x_m, y_m, lo, hi):
    """(segment, t, distance, cross, s) of the nearest foot of (x, y) on the segments lo..hi-1.

    Candidates: the segments touching a vertex whose squared distance is within (h/2)^2 of the
    nearest vertex's (h: the longest segment of the window, widened by 1e-9 relative and 1e-12
    m), as rcvsim.paths.path.Path._project_one explains. t: the foot's fraction along its segment
    (clamped to [0, 1]); cross > 0 when the point lies left of the segment.
    """
    count = hi - lo + 1
    d2 = np.empty(count)
    nearest = np.inf
    # The window's longest segment (lo .. hi - 1) in the same pass: a maximum, whatever the order.
    longest = segment_lengths_m[lo]
    for k in range(count):
        dx = points_xy[lo + k, 0] - x_m
        dy = points_xy[lo + k, 1] - y_m
        d = dx * dx + dy * dy
        d2[k] = d
        if d < nearest:
            nearest = d
        if 0 < k < count - 1 and segment_lengths_m[lo + k] > longest:
            longest = segment_lengths_m[lo + k]
    half_seg = 0.5 * longest * (1.0 + 1e-9) + 1e-12
    limit = nearest + half_seg ** 2
    last = hi - 1
    # The candidates in ascending order, each once: vertex k brings segments k - 1 and k, and
    # these never decrease with k.
    best_d2, best_seg, best_t, best_cross = np.inf, -1, 0.0, 0.0
    done = lo - 1
    for k in range(count):
        if not d2[k] <= limit:
            continue
        for d in (-1, 0):
            seg = min(max(lo + k + d, lo), last)
            if seg <= done:
                continue
            done = seg
            ax, ay = points_xy[seg, 0], points_xy[seg, 1]
            dx, dy = points_xy[seg + 1, 0] - ax, points_xy[seg + 1, 1] - ay
            len2 = dx * dx + dy * dy
            t = ((x_m - ax) * dx + (y_m - ay) * dy) / (len2 if len2 > 0.0 else 1.0)
            if 0.0 > t:             # min(max(t, 0), 1) as Python evaluates it
                t = 0.0
            if 1.0 < t:
                t = 1.0
            diff_x, diff_y = x_m - (ax + t * dx), y_m - (ay + t * dy)
            dist2 = diff_x * diff_x + diff_y * diff_y
            if best_seg < 0 or dist2 < best_d2:      # the first of equals, as argmin picks
                best_d2, best_seg, best_t, best_cross = dist2, seg, t, dx * diff_y - dy * diff_x
    s_here, s_next = s_m[best_seg], s_m[best_seg + 1]
    # Exact end values when the foot is clamped, so callers can test s == length_m.
    s = s_next if best_t >= 1.0 else s_here + best_t * (s_next - s_here)
    return best_seg, best_t, np.sqrt(best_d2), best_cross, s
