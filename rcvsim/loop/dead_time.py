"""Actuation dead time: a command reaches the plant delay_s after the controller issued it.

Exact, by sub-stepping: with delay_s = (n + f) Ts (n whole, 0 <= f < 1) the plant holds, over
the control period starting at t_k, the command issued at t_(k-n-1) for f Ts and then the one
issued at t_(k-n) for (1 - f) Ts. A whole number of periods (f = 0) is one hold per period, as
without delay. Before the first command arrives the plant holds the zero command (coasting,
wheels straight, which is what a plant reports as applied after reset).
"""

from __future__ import annotations

import collections
import math

from mpc.delay import whole_rounded_periods
from mpc.types import Command


class DeadTime:
    """The actuation delay: a command issued at t_k takes effect delay_s later.

    Each period `segments(command)` issues a command and returns what the plant holds over the
    coming period ts_s: one (command, duration_s) for a delay of whole periods, else the older
    command for the fraction of the period and then the newer one. Commands before the first
    are zero.
    """

    def __init__(self, *, delay_s: float, ts_s: float) -> None:
        # Whole-rounded: float rounding of delay_s / ts_s must not split a period into a 1e-16 s piece.
        periods = whole_rounded_periods(delay_s=delay_s, ts_s=ts_s)
        self._whole = int(math.floor(periods))
        self._fraction = periods - self._whole
        self._ts_s = ts_s
        # Oldest first: the commands issued at t_(k-n-1) .. t_k once the current one is pushed;
        # zero ones stand for those before the first.
        self._queue = collections.deque([Command(0.0, 0.0, 0.0)] * (self._whole + 1), maxlen=self._whole + 2)

    def segments(self, command: Command) -> list[tuple[Command, float]]:
        """Issue `command` now; the (command, duration_s) holds of the coming period, in order."""
        self._queue.append(command)
        current, previous = self._queue[-1 - self._whole], self._queue[-2 - self._whole]
        if self._fraction == 0.0:
            return [(current, self._ts_s)]
        return [(previous, self._fraction * self._ts_s), (current, (1.0 - self._fraction) * self._ts_s)]
