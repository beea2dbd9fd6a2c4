"""What a road's profiles may hold: lane widths, lane offsets, elevation and its grade,
superelevation, each checked on the exact extremes of its cubic records over the stretch each
one holds (a cubic's extremes are at the stretch's ends or where its derivative vanishes).

The file's numbers are already within ±1e6 (rcvsim.opendrive.parse); these bounds are about
what is a road: a coefficient can be small while the cubic it makes leaves any road's range
within a few hundred metres (d = 1e-3 is 1e3 m of height after 100 m).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

from rcvsim.opendrive.records import Cubic, RoadRecord


@dataclasses.dataclass(frozen=True)
class ProfileBound:
    what: str              # as messages name it
    low: float
    high: float
    why: str


# A wide lane is ~5 m; 20 m is a paved area, not a lane. Widths reach 0 where a lane ends
# (a rounding of -1 mm is tolerated).
LANE_WIDTH = ProfileBound("lane width", -1e-3, 20.0, "a 5 m lane is wide; 20 m is no lane")
LANE_OFFSET = ProfileBound("laneOffset", -100.0, 100.0, "the lanes' shift from the reference line")
# The Dead Sea shore (-430 m) to above any road (5 800 m): 1e4 m keeps float32 meshes exact to mm.
ELEVATION = ProfileBound("elevation", -1e4, 1e4, "height above the map's datum")
# The steepest public roads are ~35-40 %.
GRADE = ProfileBound("elevation slope (grade)", -0.5, 0.5, "the steepest public roads are ~40 %")
# Banked race tracks reach 31-33 deg (0.58 rad).
SUPERELEVATION = ProfileBound("superelevation", -0.6, 0.6, "banked race tracks reach 0.58 rad (33 deg)")
PROFILE_BOUNDS = (LANE_WIDTH, LANE_OFFSET, ELEVATION, GRADE, SUPERELEVATION)


def cubic_range(record: Cubic, *, length_m: float, derivative: bool = False) -> tuple[float, float]:
    """(min, max) of record's value (or of its slope d/ds) over ds in [0, length_m]."""
    a, b, c, d = record.a, record.b, record.c, record.d
    if derivative:   # the slope b + 2c ds + 3d ds^2 is a quadratic: a cubic with d = 0
        a, b, c, d = b, 2.0 * c, 3.0 * d, 0.0
    candidates = [0.0, max(length_m, 0.0)]
    # roots of b + 2c t + 3d t^2 (or of b + 2c t when d = 0) inside the stretch
    if d != 0.0:
        disc = 4.0 * c * c - 12.0 * d * b
        if disc >= 0.0:
            root = math.sqrt(disc)
            candidates += [(-2.0 * c + root) / (6.0 * d), (-2.0 * c - root) / (6.0 * d)]
    elif c != 0.0:
        candidates.append(-b / (2.0 * c))
    values = [a + t * (b + t * (c + t * d)) for t in candidates if 0.0 <= t <= max(length_m, 0.0)]
    return min(values), max(values)


def check_road_profiles(road: RoadRecord, *, error: Callable[[str, str], Exception]) -> None:
    """Raise error(element, problem) for the first profile record that leaves its bound;
    element is the record's place as the reader names it (e.g. 'elevationProfile/elevation[3]')."""
    _check_records(road.elevation, end_m=road.length_m, element="elevationProfile/elevation", bound=ELEVATION,
                   error=error)
    _check_records(road.elevation, end_m=road.length_m, element="elevationProfile/elevation", bound=GRADE,
                   error=error, derivative=True)
    _check_records(road.superelevation, end_m=road.length_m, element="lateralProfile/superelevation",
                   bound=SUPERELEVATION, error=error)
    _check_records(road.lane_offsets, end_m=road.length_m, element="lanes/laneOffset", bound=LANE_OFFSET,
                   error=error)
    sections = road.lane_sections
    for i, section in enumerate(sections):
        end_m = sections[i + 1].s_m if i + 1 < len(sections) else road.length_m
        for lane in section.lanes:
            _check_records(lane.widths, end_m=end_m, bound=LANE_WIDTH, error=error,
                           element=f"lanes/laneSection[{i}]/lane[id={lane.id}]/width")


def _check_records(records: Sequence[Cubic], *, end_m: float, element: str, bound: ProfileBound,
                   error: Callable[[str, str], Exception], derivative: bool = False) -> None:
    for k, record in enumerate(records):
        stop = records[k + 1].s_m if k + 1 < len(records) else end_m
        low, high = cubic_range(record, length_m=stop - record.s_m, derivative=derivative)
        if low < bound.low or high > bound.high:
            worst = low if low < bound.low else high
            raise error(f"{element}[{k}]", f"{bound.what} reaches {worst:.6g} over s {record.s_m:g} to {stop:g}; "
                                           f"allowed {bound.low:g} to {bound.high:g} ({bound.why})")
