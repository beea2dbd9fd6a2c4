"""rcvsim.loop.stall_window: the monotonic queues give exactly what min() and max() over the
window's rows give (the rows' own floats, so equality is exact), whatever the rows."""

from __future__ import annotations

import numpy as np

from rcvsim.loop.stall_window import StallWindow


def test_the_window_extremes_equal_min_and_max_over_the_rows():
    rng = np.random.default_rng(0)
    window, rows = StallWindow(), []
    # Ties (rounded values), rises, falls and plateaus; drops of one or several rows.
    values = np.round(np.cumsum(rng.normal(0.0, 1.0, size=(2000, 2)), axis=0), 1)
    for k, (s_m, ref_mps) in enumerate(values):
        window.push(t_s=0.03 * k, s_m=float(s_m), ref_mps=float(ref_mps))
        rows.append((0.03 * k, float(s_m), float(ref_mps)))
        for _ in range(int(rng.integers(0, 3)) if len(rows) > 50 else 0):
            window.drop_oldest()
            rows.pop(0)
        assert len(window) == len(rows) and window.time_s(0) == rows[0][0]
        assert window.min_s_m == min(r[1] for r in rows)
        assert window.max_s_m == max(r[1] for r in rows)
        assert window.min_ref_mps == min(r[2] for r in rows)
