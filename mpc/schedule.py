"""Weights scheduled by speed: an MPC's q, p and r as functions of the car's speed.

One set of weights cannot serve 2 and 25 m/s: a kinematic MPC tuned loose enough for the
MuJoCo car's yaw and tyre lags at 10 m/s lets the car wander 0.3 m on a 2 m/s hairpin, and
falls into a growing steering cycle above ~17 m/s, where the heading must be weighted ten
times more (assets/rcv/tuning.yaml says why each breakpoint is where it is).

A schedule is a tuple of breakpoints at increasing speeds; each gives any of q, p, r (a
breakpoint that gives none of a weight uses the tuning's own). Between breakpoints each weight
is interpolated linearly in the speed; below the first and above the last it is held. The
controller evaluates the schedule at the measured |vx| every control period.

In a tuning (YAML):

    schedule:
      - {speed_mps: 2, q: [1, 30, 40, 40]}
      - {speed_mps: 8}                      # the tuning's q, r from here ...
      - {speed_mps: 12}                     # ... to here
      - {speed_mps: 18, q: [1, 300, 10, 10]}
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mpc.errors import MpcInputError

# A breakpoint beyond this speed is no road car's (and no track's of this testbed).
SCHEDULE_SPEED_MAX_MPS = 60.0


class ScheduleError(MpcInputError):
    """A schedule is malformed; the message names the breakpoint and the field."""


def _weights(values, *, where: str) -> tuple[float, ...] | None:
    if values is None:
        return None
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__") or len(values) == 0:
        raise ScheduleError(f"{where}: expected a list of positive numbers, got {values!r}")
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ScheduleError(f"{where}: weights must be positive numbers, got {list(values)}")
    return tuple(float(v) for v in values)


@dataclasses.dataclass(frozen=True)
class Breakpoint:
    """The weights at one speed [m/s]; None: the tuning's own q, p or r."""

    speed_mps: float
    q: tuple[float, ...] | None = None
    p: tuple[float, ...] | None = None
    r: tuple[float, ...] | None = None


@dataclasses.dataclass(frozen=True)
class WeightSchedule:
    """Breakpoints at strictly increasing speeds in [0, SCHEDULE_SPEED_MAX_MPS] m/s."""

    breakpoints: tuple[Breakpoint, ...]
    # Not a field: what the errors call the schedule (`<where>[i].speed_mps: ...`), e.g. the
    # scenario's `controllers.kinematic-2ws.schedule`, so no caller rewrites their text.
    where: dataclasses.InitVar[str] = "schedule"

    def __post_init__(self, where: str) -> None:
        if not isinstance(self.breakpoints, tuple) or not self.breakpoints:
            raise ScheduleError(f"{where}: expected a list of at least one breakpoint")
        previous = -math.inf
        checked = []
        for i, bp in enumerate(self.breakpoints):
            at = f"{where}[{i}]"
            if not isinstance(bp, Breakpoint):
                raise ScheduleError(f"{at}: expected a breakpoint, got {bp!r}")
            v = bp.speed_mps
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or not 0.0 <= v <= SCHEDULE_SPEED_MAX_MPS:
                raise ScheduleError(f"{at}.speed_mps: must be a number in [0, {SCHEDULE_SPEED_MAX_MPS:g}] m/s, "
                                    f"got {v!r}")
            if v <= previous:
                raise ScheduleError(f"{at}.speed_mps: must be above the previous breakpoint's "
                                    f"({previous:g} m/s), got {v:g}")
            previous = float(v)
            checked.append(Breakpoint(speed_mps=float(v), q=_weights(bp.q, where=f"{at}.q"),
                                      p=_weights(bp.p, where=f"{at}.p"), r=_weights(bp.r, where=f"{at}.r")))
        object.__setattr__(self, "breakpoints", tuple(checked))

    def check_sizes(self, *, q: int, r: int, where: str = "schedule") -> None:
        """ScheduleError naming the first breakpoint whose q, p or r has not q / q / r weights
        (as `<where>[i].q`)."""
        for i, bp in enumerate(self.breakpoints):
            for label, values, size in (("q", bp.q, q), ("p", bp.p, q), ("r", bp.r, r)):
                if values is not None and len(values) != size:
                    raise ScheduleError(f"{where}[{i}].{label}: expected {size} weights, got {len(values)}")

    def tables(self, *, q: tuple[float, ...], p: tuple[float, ...] | None,
               r: tuple[float, ...]) -> ScheduleTables:
        """The breakpoints as arrays, the tuning's q, p (None: q, also where scheduled) and r
        filling what a breakpoint does not give."""
        speeds = np.array([bp.speed_mps for bp in self.breakpoints])
        q_rows = np.array([bp.q or q for bp in self.breakpoints], dtype=float)
        p_rows = np.array([bp.p or (p if p is not None else bp.q or q) for bp in self.breakpoints], dtype=float)
        r_rows = np.array([bp.r or r for bp in self.breakpoints], dtype=float)
        return ScheduleTables(speeds_mps=speeds, q=q_rows, p=p_rows, r=r_rows)


@dataclasses.dataclass(frozen=True)
class ScheduleTables:
    """speeds_mps (n,) and the weights at them, q, p (n, nz) and r (n, nu)."""

    speeds_mps: np.ndarray
    q: np.ndarray
    p: np.ndarray
    r: np.ndarray

    def at(self, speed_mps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q (nz,), p (nz,), r (nu,)) at |speed_mps|: linear between breakpoints, held beyond."""
        v = abs(float(speed_mps))
        s = self.speeds_mps
        if not math.isfinite(v) or v <= s[0]:
            return self.q[0], self.p[0], self.r[0]
        if v >= s[-1]:
            return self.q[-1], self.p[-1], self.r[-1]
        j = int(np.searchsorted(s, v, side="right"))   # s[j - 1] <= v < s[j]
        w = (v - s[j - 1]) / (s[j] - s[j - 1])
        return tuple((1.0 - w) * rows[j - 1] + w * rows[j] for rows in (self.q, self.p, self.r))


def schedule_from_mapping(entries, *, where: str) -> WeightSchedule:
    """A WeightSchedule from a YAML list of {speed_mps, q?, p?, r?}; errors name `where`."""
    if not isinstance(entries, (list, tuple)) or not entries:
        raise ScheduleError(f"{where}: expected a list of breakpoints {{speed_mps, q, p, r}}, got {entries!r}")
    points = []
    for i, entry in enumerate(entries):
        at = f"{where}[{i}]"
        if not isinstance(entry, dict):
            raise ScheduleError(f"{at}: expected a mapping {{speed_mps, q, p, r}}, got {entry!r}")
        unknown = sorted(set(entry) - {"speed_mps", "q", "p", "r"})
        if unknown:
            raise ScheduleError(f"{at}.{unknown[0]}: unknown key; accepted: speed_mps, q, p, r")
        if "speed_mps" not in entry:
            raise ScheduleError(f"{at}.speed_mps: missing")
        points.append(Breakpoint(speed_mps=entry["speed_mps"], q=entry.get("q"), p=entry.get("p"), r=entry.get("r")))
    return WeightSchedule(breakpoints=tuple(points), where=where)


__all__ = ["Breakpoint", "ScheduleError", "ScheduleTables", "WeightSchedule", "SCHEDULE_SPEED_MAX_MPS",
           "schedule_from_mapping"]
