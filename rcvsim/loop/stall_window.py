"""The stall test's sliding window (rcvsim.loop.runner): the last rows of (time, path s,
reference speed) with the window's smallest and largest s and smallest reference at O(1) a row.

min() and max() over the window's rows cost O(window) a period: at Ts = 0.03 s a 10 s window
holds 333 rows, and the three scans were a fifth of a bicycle env step. Monotonic queues
(each keeps the rows that can still become the extreme, in arrival order) give the same
values, the rows' own floats, for O(1) amortised work a row.
"""

from __future__ import annotations

from collections import deque


class StallWindow:
    """Rows pushed at the back, dropped from the front; min_s_m, max_s_m, min_ref_mps over the
    rows held."""

    def __init__(self) -> None:
        self._times: deque[tuple[int, float]] = deque()      # (row number, time [s])
        self._pushed = 0
        # (row number, value), values increasing (min) or decreasing (max) from the front.
        self._min_s: deque[tuple[int, float]] = deque()
        self._max_s: deque[tuple[int, float]] = deque()
        self._min_ref: deque[tuple[int, float]] = deque()

    def __len__(self) -> int:
        return len(self._times)

    def time_s(self, position: int) -> float:
        """Time of the row at `position` from the front (0 the oldest)."""
        return self._times[position][1]

    def push(self, *, t_s: float, s_m: float, ref_mps: float) -> None:
        row = self._pushed
        self._pushed += 1
        self._times.append((row, t_s))
        # A row no longer than the new one can never again be the window's minimum (and
        # conversely for the maximum): the sign turns the maximum's test into the minimum's.
        for queue, value, sign in ((self._min_s, s_m, 1.0), (self._max_s, s_m, -1.0),
                                   (self._min_ref, ref_mps, 1.0)):
            while queue and sign * queue[-1][1] >= sign * value:
                queue.pop()
            queue.append((row, value))

    def drop_oldest(self) -> None:
        row, _ = self._times.popleft()
        for queue in (self._min_s, self._max_s, self._min_ref):
            if queue[0][0] == row:
                queue.popleft()

    @property
    def min_s_m(self) -> float:
        return self._min_s[0][1]

    @property
    def max_s_m(self) -> float:
        return self._max_s[0][1]

    @property
    def min_ref_mps(self) -> float:
        return self._min_ref[0][1]
