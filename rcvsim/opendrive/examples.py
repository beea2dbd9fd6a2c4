"""The example OpenDRIVE roads of scenarios/data/ and the long benchmark road, as records.

* hill_road (road 1): a two-lane road over a crest (0 -> +6 % -> -6 % -> 0 through parabolic
  vertical curves) into a left curve (spiral, R 60 m arc, spiral) superelevated 0.06 rad toward
  its centre (ramped in and out over the spirals by smooth cubics).
* geometry_road (road 7): every plan-view kind in one road: line, spiral, arc, spiral, poly3,
  paramPoly3 (pRange arcLength), paramPoly3 (normalized), line; a laneOffset, a shoulder whose
  width varies, a gentle grade and a superelevated arc. geometry_road_xml adds objects, a
  signal, road marks and a controller that rcvsim does not read (so the import warns of them).
* long_road(length_km): superelevated curves left and right between straights, rolling grades,
  for the import benchmark (`python -m rcvsim bench`, section opendrive_import).

Every geometry record starts at the closed-form end of the previous one
(rcvsim.opendrive.write.plan_view), printed with 17 significant digits.
"""

from __future__ import annotations

import math

from rcvsim.opendrive.geometry import _Cubic2D
from rcvsim.opendrive.records import Arc, Cubic, Lane, LaneSection, Line, ParamPoly3, Poly3, RoadRecord, Spiral
from rcvsim.opendrive.write import constant, opendrive_xml, plan_view, smooth_step, vertical_curves

EXAMPLE_NOTE = "written by tools/make_opendrive_examples.py; do not edit by hand"

LANE_WIDTH_M = 3.5


def _lanes(*, shoulder: tuple[Cubic, ...] | None = None) -> tuple[LaneSection, ...]:
    shoulder = shoulder or (constant(0.0, 1.0),)
    return (LaneSection(s_m=0.0, lanes=(
        Lane(id=-2, type="shoulder", widths=shoulder),
        Lane(id=-1, type="driving", widths=(constant(0.0, LANE_WIDTH_M),)),
        Lane(id=1, type="driving", widths=(constant(0.0, LANE_WIDTH_M),)),
        Lane(id=2, type="shoulder", widths=(constant(0.0, 1.0),)))),)


def hermite_cubic(*, end_xy: tuple[float, float], end_hdg_rad: float, tangent_m: float):
    """(u, v) cubic coefficients on p in [0, 1] from (0, 0) heading 0 to end_xy heading
    end_hdg_rad, both tangents of length tangent_m."""
    x1, y1 = end_xy
    t1 = (tangent_m * math.cos(end_hdg_rad), tangent_m * math.sin(end_hdg_rad))
    t0 = (tangent_m, 0.0)
    coeff = []
    for p1, m0, m1 in ((x1, t0[0], t1[0]), (y1, t0[1], t1[1])):
        coeff.append((0.0, m0, 3.0 * p1 - 2.0 * m0 - m1, -2.0 * p1 + m0 + m1))
    return tuple(coeff)


def _true_length(u, v) -> float:
    return _Cubic2D(u, v, p_end=1.0, length_m=1.0).true_length_m


def hill_road() -> RoadRecord:
    r = 60.0
    pieces = [(Line(), 150.0), (Spiral(0.0, 1.0 / r), 40.0), (Arc(1.0 / r), 50.0), (Spiral(1.0 / r, 0.0), 40.0),
              (Line(), 60.0)]
    geometries = plan_view(pieces)
    length = sum(p[1] for p in pieces)
    # Crest on the first straight; level again before the curve.
    elevation = vertical_curves([(20.0, 0.0, 0.0), (25.0, 0.0, 0.06), (15.0, 0.06, 0.06), (50.0, 0.06, -0.06),
                                 (15.0, -0.06, -0.06), (25.0, -0.06, 0.0), (length - 150.0, 0.0, 0.0)])
    # A left curve: the road falls toward its centre, to the left: negative superelevation.
    sup = -0.06
    superelevation = (constant(0.0, 0.0), smooth_step(150.0, 40.0, 0.0, sup), constant(190.0, sup),
                      smooth_step(240.0, 40.0, sup, 0.0), constant(280.0, 0.0))
    return RoadRecord(id="1", length_m=length, geometries=geometries, elevation=elevation,
                      superelevation=superelevation, lane_offsets=(), lane_sections=_lanes())


def geometry_road() -> RoadRecord:
    (u1, v1) = hermite_cubic(end_xy=(34.0, -6.0), end_hdg_rad=-0.35, tangent_m=35.0)
    (u2, v2) = hermite_cubic(end_xy=(34.0, 6.0), end_hdg_rad=0.35, tangent_m=35.0)
    length1, length2 = _true_length(u1, v1), _true_length(u2, v2)
    # arcLength: p runs over [0, length]; the same curve, its coefficients scaled by length^-k.
    u1 = tuple(c / length1 ** k for k, c in enumerate(u1))
    v1 = tuple(c / length1 ** k for k, c in enumerate(v1))
    pieces = [(Line(), 40.0), (Spiral(0.0, 1.0 / 45.0), 30.0), (Arc(1.0 / 45.0), 35.0), (Spiral(1.0 / 45.0, 0.0), 30.0),
              (Poly3(0.0, 0.0, 0.0, -2.0e-5), 40.0),
              (ParamPoly3(u=u1, v=v1, p_range="arcLength"), length1),
              (ParamPoly3(u=u2, v=v2, p_range="normalized"), length2), (Line(), 40.0)]
    geometries = plan_view(pieces)
    length = sum(p[1] for p in pieces)
    elevation = vertical_curves([(30.0, 0.0, 0.0), (30.0, 0.0, 0.03), (60.0, 0.03, 0.03), (30.0, 0.03, 0.0),
                                 (length - 150.0, 0.0, 0.0)])
    sup = -0.04
    superelevation = (constant(0.0, 0.0), smooth_step(40.0, 30.0, 0.0, sup), constant(70.0, sup),
                      smooth_step(105.0, 30.0, sup, 0.0), constant(135.0, 0.0))
    shoulder = (constant(0.0, 1.0), smooth_step(100.0, 50.0, 1.0, 2.0), constant(150.0, 2.0))
    return RoadRecord(id="7", length_m=length, geometries=geometries, elevation=elevation,
                      superelevation=superelevation, lane_offsets=(constant(0.0, 0.25),),
                      lane_sections=_lanes(shoulder=shoulder))


_GEOMETRY_EXTRAS = ('<objects><object id="1" type="pole" s="20.0" t="-6.0" zOffset="0.0" hdg="0.0"/></objects>'
                    '<signals><signal id="1" s="60.0" t="-5.0" dynamic="no" orientation="+" type="274" '
                    'subtype="50" value="50" unit="km/h"/></signals>')


def long_road(length_km: float) -> RoadRecord:
    """Straights, spirals and superelevated R 150 m arcs alternating left and right, rolling grades."""
    pieces, sup = [], [constant(0.0, 0.0)]
    s, side, r = 0.0, 1.0, 150.0
    target = 1000.0 * length_km
    while s < target - 400.0:
        block = [(Line(), 120.0), (Spiral(0.0, side / r), 40.0), (Arc(side / r), 80.0), (Spiral(side / r, 0.0), 40.0)]
        sup += [smooth_step(s + 120.0, 40.0, 0.0, -0.05 * side), constant(s + 160.0, -0.05 * side),
                smooth_step(s + 240.0, 40.0, -0.05 * side, 0.0), constant(s + 280.0, 0.0)]
        pieces += block
        s += 280.0
        side = -side
    pieces.append((Line(), target - s))
    geometries = plan_view(pieces)
    grades, g = [], 0.0
    for k in range(int(target // 200.0)):
        g1 = 0.04 * math.sin(0.7 * (k + 1))
        grades.append((200.0, g, g1))
        g = g1
    rest = target - 200.0 * len(grades)
    if rest > 0.0:
        grades.append((rest, g, g))
    return RoadRecord(id="1", length_m=target, geometries=geometries, elevation=vertical_curves(grades),
                      superelevation=tuple(sup), lane_offsets=(), lane_sections=_lanes())


def hill_road_xml() -> str:
    """scenarios/data/opendrive_hill.xodr, byte for byte."""
    return opendrive_xml([hill_road()], comment=EXAMPLE_NOTE)


def geometry_road_xml() -> str:
    """scenarios/data/opendrive_geometry.xodr, byte for byte: geometry_road plus what rcvsim
    does not read (an object, a signal, road marks on the driving lanes, a controller)."""
    road_marks = '<roadMark sOffset="0.0" type="solid" weight="standard" color="standard" width="0.12"/>'
    text = opendrive_xml([geometry_road()], extra_roads={"7": _GEOMETRY_EXTRAS}, comment=EXAMPLE_NOTE,
                         extra_top='<controller id="1" name="unused"/>')
    return text.replace('type="driving" level="false">', 'type="driving" level="false">' + road_marks)
