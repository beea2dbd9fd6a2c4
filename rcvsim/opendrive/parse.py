"""Reading an OpenDRIVE (.xodr) file into rcvsim.opendrive.records.

Read: road (id, length, link), planView/geometry (line, arc, spiral, poly3, paramPoly3),
elevationProfile/elevation, lateralProfile/superelevation, lanes/laneOffset and
lanes/laneSection/{left,right}/lane/width. Everything else (junctions, controllers, objects,
signals, road types, lateral shapes, road marks, borders ...) is counted in
OpenDriveFile.ignored so the caller can say once what was not read. A malformed element is an
OpenDriveError whose one-line message names the file, the road id, the element and the
attribute.
"""

from __future__ import annotations

import collections
import math
import pathlib
import xml.etree.ElementTree as ET

from rcvsim.opendrive.records import (
    Arc,
    Cubic,
    Geometry,
    Lane,
    LaneSection,
    Line,
    Link,
    OpenDriveFile,
    ParamPoly3,
    Poly3,
    RoadRecord,
    Spiral,
)
from rcvsim.opendrive.value_bounds import check_road_profiles
from rcvsim.util.errors import InputError
from rcvsim.util.numbers import cut, shown
from rcvsim.util.text import unshown_value

# A 5 km road with lanes and profiles is ~0.1 MB; CARLA's largest town maps are ~30 MB.
XODR_BYTES_MAX = 256 << 20
P_RANGES = ("arcLength", "normalized")
_READ_ROAD_CHILDREN = ("link", "planView", "elevationProfile", "lateralProfile", "lanes")


class OpenDriveError(InputError):
    """An OpenDRIVE file cannot be used; str(error) is one line naming file, road and element."""


class _Where:
    """Builds messages 'FILE: road ID: ELEMENT: problem'."""

    def __init__(self, file_name: str, road_id: str | None = None, element: str = "") -> None:
        self.file_name, self.road_id, self.element = file_name, road_id, element

    def at(self, element: str) -> _Where:
        return _Where(self.file_name, self.road_id, f"{self.element}/{element}" if self.element else element)

    def error(self, problem: str) -> OpenDriveError:
        parts = [self.file_name]
        if self.road_id is not None:
            parts.append(f"road {self.road_id}")
        if self.element:
            parts.append(self.element)
        return OpenDriveError(": ".join(parts + [problem]))


# Every number of a file: positions, lengths and coefficients beyond 1e6 are no road (the
# scenario's own path.start is bounded by +-1e6 m, where float32 resolves 0.06 m), and they
# overflowed or allocated without bound (a spiral's curvEnd of 1e300).
NUMBER_ABS_MAX = 1e6
# A curvature beyond 10 1/m (a 0.1 m radius) is no road either: the car turns no tighter than 4 m.
CURVATURE_ABS_MAX_1PM = 10.0


def _number(node: ET.Element, name: str, where: _Where, default: float | None = None,
            abs_max: float = NUMBER_ABS_MAX) -> float:
    text = node.get(name)
    if text is None:
        if default is not None:
            return default
        raise where.error(f"missing attribute '{name}'")
    try:
        value = float(text)
    except ValueError:
        raise where.error(f"attribute '{name}' is not a number ({unshown_value(text)})") from None
    if not math.isfinite(value):
        raise where.error(f"attribute '{name}' must be finite, got {shown(text)}")
    if abs(value) > abs_max:
        raise where.error(f"attribute '{name}' must be within +-{abs_max:g}, got {shown(text)}")
    return value


def _text(node: ET.Element, name: str, where: _Where, default: str | None = None) -> str:
    text = node.get(name, default)
    if text is None:
        raise where.error(f"missing attribute '{name}'")
    return text


def _cubic(node: ET.Element, where: _Where, *, s_name: str = "s", s_base: float = 0.0) -> Cubic:
    start = _number(node, s_name, where)
    if start < 0.0:   # the standard's s and sOffset count from the road's or lane section's start
        raise where.error(f"attribute '{s_name}' must be >= 0, got {start:g}")
    return Cubic(s_m=s_base + start, a=_number(node, "a", where),
                 b=_number(node, "b", where), c=_number(node, "c", where), d=_number(node, "d", where))


def _sorted_records(records: list[Cubic], where: _Where) -> tuple[Cubic, ...]:
    """Records in file order, which must be by increasing s (the standard's rule)."""
    for i in range(1, len(records)):
        if records[i].s_m < records[i - 1].s_m:
            raise where.error(f"records must be in increasing s, record {i} starts at s {records[i].s_m:g} "
                              f"before record {i - 1} at s {records[i - 1].s_m:g}")
    return tuple(records)


def _geometry(node: ET.Element, where: _Where) -> Geometry:
    start = {name: _number(node, name, where) for name in ("s", "x", "y", "hdg", "length")}
    if start["length"] <= 0.0:
        raise where.error(f"attribute 'length' must be > 0, got {start['length']:g}")
    shapes = [child for child in node]
    if len(shapes) != 1:
        raise where.error(f"expected one of line, arc, spiral, poly3, paramPoly3 inside, got "
                          f"{', '.join(c.tag for c in shapes) or 'nothing'}")
    child = shapes[0]
    at = where.at(child.tag)
    if child.tag == "line":
        shape = Line()
    elif child.tag == "arc":
        shape = Arc(curvature_1pm=_number(child, "curvature", at, abs_max=CURVATURE_ABS_MAX_1PM))
    elif child.tag == "spiral":
        shape = Spiral(curv_start_1pm=_number(child, "curvStart", at, abs_max=CURVATURE_ABS_MAX_1PM),
                       curv_end_1pm=_number(child, "curvEnd", at, abs_max=CURVATURE_ABS_MAX_1PM))
    elif child.tag == "poly3":
        shape = Poly3(*(_number(child, name, at) for name in "abcd"))
    elif child.tag == "paramPoly3":
        p_range = _text(child, "pRange", at, "normalized")
        if p_range not in P_RANGES:
            raise at.error(f"attribute 'pRange': unknown {shown(p_range)}; accepted: {', '.join(P_RANGES)}")
        shape = ParamPoly3(u=tuple(_number(child, f"{c}U", at) for c in "abcd"),
                           v=tuple(_number(child, f"{c}V", at) for c in "abcd"), p_range=p_range)
    else:
        raise at.error("unknown geometry; accepted: line, arc, spiral, poly3, paramPoly3")
    return Geometry(s_m=start["s"], x_m=start["x"], y_m=start["y"], hdg_rad=start["hdg"],
                    length_m=start["length"], shape=shape)


def _link(node: ET.Element | None, where: _Where) -> Link | None:
    if node is None:
        return None
    element_type = _text(node, "elementType", where)
    if element_type not in ("road", "junction"):
        raise where.error(f"attribute 'elementType': unknown {shown(element_type)}; accepted: road, junction")
    contact = node.get("contactPoint")
    if element_type == "road" and contact not in ("start", "end"):
        raise where.error(f"attribute 'contactPoint': expected start or end for a road, got {shown(contact)}")
    return Link(element_type=element_type, element_id=_text(node, "elementId", where),
                contact_point=contact if element_type == "road" else None)


def _lane_section(node: ET.Element, where: _Where, ignored: collections.Counter) -> LaneSection:
    s0 = _number(node, "s", where)
    lanes = []
    for side in node:
        if side.tag not in ("left", "center", "right"):
            ignored[f"laneSection/{side.tag}"] += 1
            continue
        for lane_node in side:
            if lane_node.tag != "lane":
                ignored[f"laneSection/{side.tag}/{lane_node.tag}"] += 1
                continue
            lane_where = where.at(f"{side.tag}/lane")
            lane_id_text = _text(lane_node, "id", lane_where)
            try:
                lane_id = int(lane_id_text)
            except ValueError:
                raise lane_where.error(f"attribute 'id' is not an integer: {shown(lane_id_text)}") from None
            lane_where = where.at(f"{side.tag}/lane[id={lane_id}]")
            expected = {"left": lane_id > 0, "center": lane_id == 0, "right": lane_id < 0}[side.tag]
            if not expected:
                raise lane_where.error(f"a lane in <{side.tag}> must have an id "
                                       f"{ {'left': '> 0', 'center': '0', 'right': '< 0'}[side.tag]}")
            widths, borders = [], 0
            for child in lane_node:
                if child.tag == "width":
                    widths.append(_cubic(child, lane_where.at("width"), s_name="sOffset", s_base=s0))
                elif child.tag == "border":
                    borders += 1
                elif child.tag != "link":
                    ignored[f"lane/{child.tag}"] += 1
            if side.tag != "center":
                if not widths:
                    reason = " (<border> is not read)" if borders else ""
                    raise lane_where.error(f"no <width> record{reason}")
                lanes.append(Lane(id=lane_id, type=lane_node.get("type", "none"),
                                  widths=_sorted_records(widths, lane_where.at("width"))))
    return LaneSection(s_m=s0, lanes=tuple(sorted(lanes, key=lambda lane: lane.id)))


def _road(node: ET.Element, file_name: str, ignored: collections.Counter) -> RoadRecord:
    road_id = node.get("id")
    where = _Where(file_name, road_id if road_id is not None else "?")
    if road_id is None:
        raise where.error("missing attribute 'id'")
    length = _number(node, "length", where)
    if length <= 0.0:
        raise where.error(f"attribute 'length' must be > 0, got {length:g}")
    for child in node:
        if child.tag not in _READ_ROAD_CHILDREN:
            ignored[child.tag] += 1
    link = node.find("link")
    plan = node.find("planView")
    if plan is None:
        raise where.error("missing element <planView>")
    geometries = tuple(_geometry(g, where.at(f"planView/geometry[{i}]"))
                       for i, g in enumerate(plan.findall("geometry")))
    if not geometries:
        raise where.error("planView: no <geometry> record")
    elevation = [_cubic(e, where.at(f"elevationProfile/elevation[{i}]"))
                 for i, e in enumerate(node.findall("elevationProfile/elevation"))]
    lateral = node.find("lateralProfile")
    superelevation = []
    if lateral is not None:
        for child in lateral:
            if child.tag == "superelevation":
                superelevation.append(_cubic(child, where.at(f"lateralProfile/superelevation[{len(superelevation)}]")))
            else:
                ignored[f"lateralProfile/{child.tag}"] += 1
    lanes = node.find("lanes")
    if lanes is None:
        raise where.error("missing element <lanes>")
    lane_offsets = [_cubic(o, where.at(f"lanes/laneOffset[{i}]")) for i, o in enumerate(lanes.findall("laneOffset"))]
    sections = tuple(_lane_section(sec, where.at(f"lanes/laneSection[{i}]"), ignored)
                     for i, sec in enumerate(lanes.findall("laneSection")))
    if not sections:
        raise where.error("lanes: no <laneSection>")
    for i in range(1, len(sections)):
        if sections[i].s_m < sections[i - 1].s_m:
            raise where.error(f"lanes/laneSection[{i}]: starts at s {sections[i].s_m:g}, before the previous one")
    road = RoadRecord(
        id=road_id, length_m=length, geometries=geometries,
        elevation=_sorted_records(elevation, where.at("elevationProfile")),
        superelevation=_sorted_records(superelevation, where.at("lateralProfile")),
        lane_offsets=_sorted_records(lane_offsets, where.at("lanes/laneOffset")), lane_sections=sections,
        predecessor=_link(link.find("predecessor") if link is not None else None, where.at("link/predecessor")),
        successor=_link(link.find("successor") if link is not None else None, where.at("link/successor")))
    check_road_profiles(road, error=lambda element, problem: where.at(element).error(problem))
    return road


def read_opendrive(path: pathlib.Path) -> OpenDriveFile:
    """Parse the file at path; OpenDriveError (one line) if it cannot be read or is malformed."""
    name = cut(path.name, limit=80)
    try:
        size = path.stat().st_size
        if size > XODR_BYTES_MAX:
            raise OpenDriveError(f"{name}: {size:,} bytes, above the limit of {XODR_BYTES_MAX:,}")
        # One feed of the whole file: expat (2.5) rescans a token that spans its input blocks, so
        # ET.parse's 64 KiB blocks cost O(n^2) in a long comment or text (60 MB: 47 s, here 0.4 s).
        root = ET.fromstring(path.read_bytes())
    except FileNotFoundError:
        raise OpenDriveError(f"{name}: file not found") from None
    except OSError as exc:
        raise OpenDriveError(f"{name}: cannot read ({exc.strerror or exc})") from None
    except ET.ParseError as exc:
        raise OpenDriveError(f"{name}: not well-formed XML ({exc})") from None
    if root.tag != "OpenDRIVE":
        raise OpenDriveError(f"{name}: the root element is <{cut(root.tag)}>, not <OpenDRIVE>")
    ignored: collections.Counter = collections.Counter()
    roads: dict[str, RoadRecord] = {}
    for child in root:
        if child.tag == "road":
            road = _road(child, name, ignored)
            if road.id in roads:
                raise OpenDriveError(f"{name}: road {road.id}: the id appears twice")
            roads[road.id] = road
        elif child.tag != "header":
            ignored[child.tag] += 1
    if not roads:
        raise OpenDriveError(f"{name}: no <road> element")
    return OpenDriveFile(name=name, roads=roads,
                         ignored=tuple(f"{tag} ({count})" for tag, count in ignored.items()))
