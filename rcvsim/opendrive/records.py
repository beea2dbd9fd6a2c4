"""What an OpenDRIVE file holds that rcvsim reads, as frozen dataclasses (no XML here).

Units and names as in ASAM OpenDRIVE 1.6/1.7: s along a road's reference line, t to its left,
heading counter-clockwise from the x axis, angles in radians. Every polynomial record is the
standard's cubic a + b ds + c ds^2 + d ds^3 with ds measured from its own start.
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class Cubic:
    """One polynomial record starting at s_m (absolute on the road, or a laneSection's
    sOffset made absolute)."""

    s_m: float
    a: float
    b: float
    c: float
    d: float


@dataclasses.dataclass(frozen=True)
class Line:
    pass


@dataclasses.dataclass(frozen=True)
class Arc:
    curvature_1pm: float


@dataclasses.dataclass(frozen=True)
class Spiral:
    """An Euler spiral: curvature linear in arc length from curv_start to curv_end."""

    curv_start_1pm: float
    curv_end_1pm: float


@dataclasses.dataclass(frozen=True)
class Poly3:
    """v(u) = a + b u + c u^2 + d u^3 in the record's local frame (u along hdg)."""

    a: float
    b: float
    c: float
    d: float


@dataclasses.dataclass(frozen=True)
class ParamPoly3:
    """u(p), v(p) cubics in the local frame; p in [0, length] (arcLength) or [0, 1] (normalized)."""

    u: tuple[float, float, float, float]
    v: tuple[float, float, float, float]
    p_range: str   # "arcLength" or "normalized"


Shape = Line | Arc | Spiral | Poly3 | ParamPoly3


@dataclasses.dataclass(frozen=True)
class Geometry:
    """A planView/geometry record: where it starts (s, x, y, hdg), how long, which shape."""

    s_m: float
    x_m: float
    y_m: float
    hdg_rad: float
    length_m: float
    shape: Shape

    @property
    def kind(self) -> str:
        return {Line: "line", Arc: "arc", Spiral: "spiral", Poly3: "poly3",
                ParamPoly3: "paramPoly3"}[type(self.shape)]


@dataclasses.dataclass(frozen=True)
class Lane:
    id: int
    type: str
    widths: tuple[Cubic, ...]     # s_m absolute on the road


@dataclasses.dataclass(frozen=True)
class LaneSection:
    s_m: float
    lanes: tuple[Lane, ...]       # left (id > 0) and right (id < 0) lanes; the centre lane has no width

    def lane(self, lane_id: int) -> Lane | None:
        return next((lane for lane in self.lanes if lane.id == lane_id), None)


@dataclasses.dataclass(frozen=True)
class Link:
    """A road's predecessor or successor."""

    element_type: str             # "road" or "junction"
    element_id: str
    contact_point: str | None     # "start", "end" (None for a junction)


@dataclasses.dataclass(frozen=True)
class RoadRecord:
    id: str
    length_m: float
    geometries: tuple[Geometry, ...]
    elevation: tuple[Cubic, ...]
    superelevation: tuple[Cubic, ...]
    lane_offsets: tuple[Cubic, ...]
    lane_sections: tuple[LaneSection, ...]
    predecessor: Link | None = None
    successor: Link | None = None


@dataclasses.dataclass(frozen=True)
class OpenDriveFile:
    """name: the file name for messages; ignored: '<element> (count)' for each element kind the
    reader skips (junctions, objects, signals, lane road marks, ...), in file order."""

    name: str
    roads: dict[str, RoadRecord]
    ignored: tuple[str, ...] = ()
