"""Piecewise cubic profiles along s: elevation, superelevation, laneOffset, lane widths.

Each record a + b ds + c ds^2 + d ds^3 holds from its s to the next record's s. Before the
first record the first one's value at its start is held (the standard leaves it undefined);
with no record at all the profile is zero.
"""

from __future__ import annotations

import numpy as np

from rcvsim.opendrive.records import Cubic


def record_groups(starts_s_m: np.ndarray, s: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """(k, indices of the s in record k) for each record k some s falls in. Record k holds from
    starts_s_m[k] (increasing) to the next start; an s before the first start goes to the first
    record, one past the last start to the last."""
    j = np.clip(np.searchsorted(starts_s_m, s, side="right") - 1, 0, len(starts_s_m) - 1)
    # One stable sort, then split: a mask per record (j == k) cost records x points, minutes
    # for a road of 100 000 records.
    order = np.argsort(j, kind="stable")
    records, first = np.unique(j[order], return_index=True)
    return [(int(k), group) for k, group in zip(records, np.split(order, first[1:]))]


class PiecewiseCubic:
    def __init__(self, records: tuple[Cubic, ...] = ()) -> None:
        self.records = tuple(records)
        self._starts = np.array([r.s_m for r in records]) if records else np.zeros(0)
        self._coeffs = np.array([[r.a, r.b, r.c, r.d] for r in records]) if records else np.zeros((0, 4))

    @property
    def is_zero(self) -> bool:
        return not np.any(self._coeffs)

    def starts_s_m(self) -> np.ndarray:
        return self._starts.copy()

    def evaluate(self, s_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(value, d/ds, d2/ds2), each shaped like s_m."""
        s = np.asarray(s_m, dtype=float)
        if not self.records:
            zero = np.zeros(s.shape)
            return zero, zero.copy(), zero.copy()
        j = np.clip(np.searchsorted(self._starts, s, side="right") - 1, 0, len(self.records) - 1)
        ds = np.maximum(s - self._starts[j], 0.0)
        a, b, c, d = (self._coeffs[j, k] for k in range(4))
        before = s < self._starts[0]
        value = a + ds * (b + ds * (c + ds * d))
        slope = np.where(before, 0.0, b + ds * (2.0 * c + 3.0 * ds * d))
        bend = np.where(before, 0.0, 2.0 * c + 6.0 * ds * d)
        return value, slope, bend

    def value(self, s_m) -> np.ndarray:
        return self.evaluate(s_m)[0]

    def joins(self) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """(s, [value, slope] at the end of record i-1, [value, slope] at the start of record i)
        for each join, to check continuity."""
        out = []
        for i in range(1, len(self.records)):
            prev, cur = self.records[i - 1], self.records[i]
            ds = cur.s_m - prev.s_m
            end = np.array([prev.a + ds * (prev.b + ds * (prev.c + ds * prev.d)),
                            prev.b + ds * (2.0 * prev.c + 3.0 * ds * prev.d)])
            out.append((cur.s_m, end, np.array([cur.a, cur.b])))
        return out
