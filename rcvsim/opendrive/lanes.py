"""Lanes of one road: where a lane's centre and the road's outer edges lie across s.

t (to the left of the reference line) of lane k at s, in the lane section holding s:
laneOffset(s) + sum of the widths of the lanes between the centre lane and k + half of k's
width (with the sign of k's side). Lane 0 is the centre lane: the reference line shifted by
laneOffset (the reference line itself where the file has no laneOffset).
"""

from __future__ import annotations

import numpy as np

from rcvsim.opendrive.profiles import PiecewiseCubic, record_groups
from rcvsim.opendrive.records import RoadRecord
from rcvsim.util.errors import InputError


class LaneError(InputError):
    """A lane cannot be used; the message names the lane section (the caller adds file/road)."""


class RoadLanes:
    def __init__(self, road: RoadRecord) -> None:
        self.road_id = road.id
        self.offset = PiecewiseCubic(road.lane_offsets)
        self.sections = road.lane_sections
        self._starts = np.array([sec.s_m for sec in self.sections])
        self._widths = [{lane.id: PiecewiseCubic(lane.widths) for lane in sec.lanes} for sec in self.sections]

    def lane_ids(self, section: int = 0) -> list[int]:
        return sorted([0, *self._widths[section]])

    def lane_type(self, lane_id: int, section: int = 0) -> str:
        lane = self.sections[section].lane(lane_id)
        return "none" if lane is None else lane.type

    def first_driving_lane(self, *, side: int) -> int | None:
        """Id of the driving lane nearest the centre on side -1 (right) or +1 (left) of the
        first lane section, None if there is none."""
        ids = sorted((i for i in self._widths[0] if i * side > 0 and self.lane_type(i) == "driving"), key=abs)
        return ids[0] if ids else None

    def check_lane(self, lane_id: int) -> None:
        if lane_id == 0:
            return
        for k in range(len(self.sections)):
            if lane_id not in self._widths[k]:
                ids = ", ".join(str(i) for i in self.lane_ids(k))
                raise LaneError(f"lanes/laneSection[{k}] (s {self.sections[k].s_m:g}): no lane {lane_id}; "
                                f"lanes: {ids}")

    def centre_t(self, lane_id: int, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, dt/ds, d2t/ds2) of lane lane_id's centre at s_m (1-D)."""
        s = np.asarray(s_m, dtype=float)
        out = np.stack(self.offset.evaluate(s))
        side = int(np.sign(lane_id))
        for k, idx in record_groups(self._starts, s):
            widths = self._widths[k]
            for other in range(side, lane_id + side, side) if side else ():
                weight = 0.5 if other == lane_id else 1.0
                out[:, idx] += side * weight * np.stack(widths[other].evaluate(s[idx]))
        return out[0], out[1], out[2]

    def edges_t(self, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(left edge t, right edge t) of the outermost lanes at s_m (1-D)."""
        s = np.asarray(s_m, dtype=float)
        base = self.offset.value(s)
        left, right = base.copy(), base.copy()
        for k, idx in record_groups(self._starts, s):
            for lane_id, width in self._widths[k].items():
                (left if lane_id > 0 else right)[idx] += np.sign(lane_id) * width.value(s[idx])
        return left, right

    def breakpoints_s_m(self) -> np.ndarray:
        parts = [self._starts, self.offset.starts_s_m()]
        parts += [w.starts_s_m() for sec in self._widths for w in sec.values()]
        return np.unique(np.concatenate(parts))
