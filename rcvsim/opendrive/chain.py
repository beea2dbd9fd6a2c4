"""A chain of roads driven one after the other: one reference line in the direction of travel.

A road is driven forward (s increasing) or, when the link that leads into it names its end
as the contact point, backward. Everything of a backward road is turned to the direction of
travel: heading + pi, curvature, t, superelevation and lane ids change sign, the elevation's
slope too. Past either end of the chain the reference line continues straight along its end
tangent, with the end superelevation and lane position held and the end grade continued.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from rcvsim.opendrive.geometry import GAP_TOLERANCE_M, HEADING_TOLERANCE_RAD, GeometryError, PlanView, join_offset
from rcvsim.opendrive.lanes import LaneError, RoadLanes
from rcvsim.opendrive.profiles import PiecewiseCubic, record_groups
from rcvsim.opendrive.records import OpenDriveFile, RoadRecord
from rcvsim.util.errors import InputError


class ChainError(InputError):
    """The roads or lane cannot be chained; one line naming the file and road."""


@dataclasses.dataclass(frozen=True, eq=False)
class Piece:
    road: RoadRecord
    backward: bool
    start_m: float               # chain s where this road begins
    plan: PlanView
    lanes: RoadLanes
    elevation: PiecewiseCubic
    superelevation: PiecewiseCubic
    lane_id: int                 # the driven lane in this road's own numbering
    hdg_offset_rad: float = 0.0  # 2 pi multiples keeping the chain's heading unwrapped

    @property
    def length_m(self) -> float:
        return self.road.length_m

    def road_s(self, chain_s: np.ndarray) -> np.ndarray:
        u = np.clip(chain_s - self.start_m, 0.0, self.length_m)
        return self.length_m - u if self.backward else u


def _order(odr: OpenDriveFile, road_ids: tuple[str, ...]) -> list[tuple[RoadRecord, bool]]:
    """[(road, backward)] following the links; ChainError if a road does not lead to the next."""
    for rid in road_ids:
        if rid not in odr.roads:
            raise ChainError(f"{odr.name}: no road {rid}; roads in the file: {', '.join(odr.roads)}")
    roads = [odr.roads[rid] for rid in road_ids]
    if len(roads) == 1:
        return [(roads[0], False)]

    def leads_to(link, next_id):
        return link is not None and link.element_type == "road" and link.element_id == next_id

    first, second = roads[0], roads[1]
    if leads_to(first.successor, second.id):
        order = [(first, False)]
    elif leads_to(first.predecessor, second.id):
        order = [(first, True)]
    else:
        raise ChainError(_no_link_message(odr, first, second.id))
    for nxt in roads[1:]:
        cur, backward = order[-1]
        link = cur.predecessor if backward else cur.successor
        if not leads_to(link, nxt.id):
            raise ChainError(_no_link_message(odr, cur, nxt.id))
        order.append((nxt, link.contact_point == "end"))
    return order


def _describe(link) -> str:
    if link is None:
        return "none"
    return f"{link.element_type} {link.element_id}"


def _no_link_message(odr: OpenDriveFile, road: RoadRecord, next_id: str) -> str:
    junction = any(link is not None and link.element_type == "junction" for link in (road.successor, road.predecessor))
    hint = "; junctions are not read: chain roads that link to each other directly" if junction else ""
    return (f"{odr.name}: road {road.id} does not link to road {next_id} (its successor: "
            f"{_describe(road.successor)}, its predecessor: {_describe(road.predecessor)}){hint}")


class Chain:
    """The driven reference line: pose, profiles and lane position along chain s."""

    def __init__(self, odr: OpenDriveFile, road_ids: tuple[str, ...], *, lane: int | None) -> None:
        self.file_name = odr.name
        pieces: list[Piece] = []
        start = 0.0
        travel_lane = None
        for index, (road, backward) in enumerate(_order(odr, road_ids)):
            try:
                plan = PlanView(road.geometries, length_m=road.length_m)
            except GeometryError as exc:
                raise ChainError(f"{odr.name}: road {road.id}: {exc}") from None
            lanes = RoadLanes(road)
            sign = -1 if backward else 1
            if index == 0:
                if lane is None:
                    found = lanes.first_driving_lane(side=-sign)
                    if found is None:
                        raise ChainError(f"{odr.name}: road {road.id}: no driving lane on the right of the "
                                         f"direction of travel; lanes: "
                                         f"{', '.join(str(i) for i in lanes.lane_ids())}; give path.opendrive.lane")
                    lane = found
                travel_lane = sign * lane
            try:
                lanes.check_lane(sign * travel_lane)
            except LaneError as exc:
                raise ChainError(f"{odr.name}: road {road.id}: {exc}") from None
            pieces.append(Piece(road=road, backward=backward, start_m=start, plan=plan, lanes=lanes,
                                elevation=PiecewiseCubic(road.elevation),
                                superelevation=PiecewiseCubic(road.superelevation), lane_id=sign * travel_lane))
            start += road.length_m
        self.lane_id = lane                 # in the first road's numbering
        self.pieces = self._join(pieces)
        self.length_m = start
        self._starts = np.array([p.start_m for p in self.pieces])

    def _join(self, pieces: list[Piece]) -> tuple[Piece, ...]:
        out = [pieces[0]]
        for piece in pieces[1:]:
            prev = out[-1]
            ex, ey, eh, _ = (float(v[0]) for v in self._piece_pose(prev, np.array([prev.start_m + prev.length_m])))
            sx, sy, sh, _ = (float(v[0]) for v in self._piece_pose(piece, np.array([piece.start_m])))
            offset, gap, miss = join_offset(end=(ex, ey, eh), start=(sx, sy, sh))
            if gap > GAP_TOLERANCE_M or miss > HEADING_TOLERANCE_RAD:
                raise ChainError(f"{self.file_name}: road {piece.road.id} starts {gap:.3f} m and "
                                 f"{miss:.2g} rad from where road {prev.road.id} ends; the "
                                 f"tolerance is {GAP_TOLERANCE_M:g} m, {HEADING_TOLERANCE_RAD:g} rad")
            out.append(dataclasses.replace(piece, hdg_offset_rad=offset))
        return tuple(out)

    @property
    def road_ids(self) -> tuple[str, ...]:
        return tuple(p.road.id for p in self.pieces)

    def _groups(self, s: np.ndarray):
        return [(self.pieces[k], idx) for k, idx in record_groups(self._starts, s)]

    @staticmethod
    def _piece_pose(piece: Piece, s: np.ndarray):
        x, y, h, k = piece.plan.evaluate(piece.road_s(s))
        if piece.backward:
            h, k = h + math.pi, -k
        return x, y, h + piece.hdg_offset_rad, k

    def pose(self, s_m) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading, curvature) at chain s (1-D), continued straight past both ends."""
        s = np.asarray(s_m, dtype=float)
        out = np.empty((4, s.size))
        for piece, idx in self._groups(s):
            out[:, idx] = np.stack(self._piece_pose(piece, s[idx]))
        beyond = s - np.clip(s, 0.0, self.length_m)
        out[0] += beyond * np.cos(out[2])
        out[1] += beyond * np.sin(out[2])
        out[3] = np.where(beyond != 0.0, 0.0, out[3])
        return out[0], out[1], out[2], out[3]

    def curvature_slope(self, s_m) -> np.ndarray:
        s = np.asarray(s_m, dtype=float)
        out = np.empty(s.size)
        for piece, idx in self._groups(s):
            out[idx] = piece.plan.curvature_slope(piece.road_s(s[idx]))   # two sign changes if backward
        return np.where((s < 0.0) | (s > self.length_m), 0.0, out)

    def _profile(self, name: str, s_m, *, odd: bool):
        """(value, slope) of a profile in the direction of travel. odd: the value changes sign
        on a backward road (superelevation); the slope always does."""
        s = np.asarray(s_m, dtype=float)
        inside = np.clip(s, 0.0, self.length_m)
        value, slope = np.empty(s.size), np.empty(s.size)
        for piece, idx in self._groups(inside):
            v, d, _ = getattr(piece, name).evaluate(piece.road_s(inside[idx]))
            flip = -1.0 if piece.backward else 1.0
            value[idx] = flip * v if odd else v
            slope[idx] = d if odd else flip * d
        return value, slope

    def elevation(self, s_m) -> tuple[np.ndarray, np.ndarray]:
        """(height, dh/ds) of the reference line; the end grade continues past the ends."""
        s = np.asarray(s_m, dtype=float)
        value, slope = self._profile("elevation", s, odd=False)
        return value + slope * (s - np.clip(s, 0.0, self.length_m)), slope

    def superelevation(self, s_m) -> tuple[np.ndarray, np.ndarray]:
        """(roll angle, d/ds) in the direction of travel: > 0 rolls the road down to the right."""
        s = np.asarray(s_m, dtype=float)
        value, slope = self._profile("superelevation", s, odd=True)
        return value, np.where((s < 0.0) | (s > self.length_m), 0.0, slope)

    def lane_t(self, s_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, dt/ds, d2t/ds2) of the driven lane's centre, t to the left of travel."""
        s = np.asarray(s_m, dtype=float)
        inside = np.clip(s, 0.0, self.length_m)
        out = np.empty((3, s.size))
        for piece, idx in self._groups(inside):
            t, d1, d2 = piece.lanes.centre_t(piece.lane_id, piece.road_s(inside[idx]))
            out[:, idx] = np.stack([-t, d1, -d2]) if piece.backward else np.stack([t, d1, d2])
        outside = (s < 0.0) | (s > self.length_m)
        return out[0], np.where(outside, 0.0, out[1]), np.where(outside, 0.0, out[2])

    def edges_t(self, s_m) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) outer road edges, t to the left of travel."""
        s = np.clip(np.asarray(s_m, dtype=float), 0.0, self.length_m)
        left, right = np.empty(s.size), np.empty(s.size)
        for piece, idx in self._groups(s):
            lft, rgt = piece.lanes.edges_t(piece.road_s(s[idx]))
            left[idx], right[idx] = (-rgt, -lft) if piece.backward else (lft, rgt)
        return left, right

    def breakpoints_s_m(self) -> np.ndarray:
        """Chain s of every record start (geometry, profiles, lanes) and road join."""
        out = [self._starts, [self.length_m]]
        for p in self.pieces:
            local = np.concatenate([p.plan.record_starts_s_m(), p.elevation.starts_s_m(),
                                    p.superelevation.starts_s_m(), p.lanes.breakpoints_s_m()])
            local = local[(local >= 0.0) & (local <= p.length_m)]
            out.append(p.start_m + (p.length_m - local if p.backward else local))
        return np.unique(np.concatenate(out))

    @property
    def is_level(self) -> bool:
        return all(p.elevation.is_zero and p.superelevation.is_zero for p in self.pieces)
