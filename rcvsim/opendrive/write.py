"""Writing OpenDRIVE files: records -> .xodr text, with plan views integrated exactly.

`plan_view` places a list of (shape, length) one after the other, each starting at the
closed-form end of the previous one (rcvsim.opendrive.geometry), so a written file's records
join within rounding of the printed digits (repr: 17 significant digits). Used by
tools/make_opendrive_examples.py for the example roads and by the tests for files with
deliberate faults.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from xml.sax.saxutils import quoteattr

import numpy as np

from rcvsim.opendrive.geometry import Record
from rcvsim.opendrive.records import Arc, Cubic, Geometry, Line, Link, Poly3, RoadRecord, Shape, Spiral


def plan_view(pieces: Sequence[tuple[Shape, float]], *, x_m: float = 0.0, y_m: float = 0.0,
              hdg_rad: float = 0.0, s_m: float = 0.0) -> tuple[Geometry, ...]:
    """Geometry records for (shape, length_m) pieces laid end to end from (x, y, hdg)."""
    out = []
    for shape, length in pieces:
        g = Geometry(s_m=s_m, x_m=x_m, y_m=y_m, hdg_rad=hdg_rad, length_m=float(length), shape=shape)
        out.append(g)
        ex, ey, eh, _ = (float(v[0]) for v in Record(g).evaluate(np.array([float(length)])))
        x_m, y_m, hdg_rad, s_m = ex, ey, math.remainder(eh, 2.0 * math.pi), s_m + float(length)
    return tuple(out)


def _num(value: float) -> str:
    return repr(float(value))


def _attrs(**values) -> str:
    return " ".join(f"{k}={quoteattr(v if isinstance(v, str) else _num(v))}" for k, v in values.items())


def _shape_xml(shape: Shape) -> str:
    if isinstance(shape, Line):
        return "<line/>"
    if isinstance(shape, Arc):
        return f"<arc {_attrs(curvature=shape.curvature_1pm)}/>"
    if isinstance(shape, Spiral):
        return f"<spiral {_attrs(curvStart=shape.curv_start_1pm, curvEnd=shape.curv_end_1pm)}/>"
    if isinstance(shape, Poly3):
        return f"<poly3 {_attrs(a=shape.a, b=shape.b, c=shape.c, d=shape.d)}/>"
    coeffs = {f"{c}U": v for c, v in zip("abcd", shape.u)} | {f"{c}V": v for c, v in zip("abcd", shape.v)}
    return f"<paramPoly3 {_attrs(**coeffs, pRange=shape.p_range)}/>"


def _cubic_xml(tag: str, c: Cubic, *, s_name: str = "s", s_base: float = 0.0) -> str:
    return f"<{tag} {_attrs(**{s_name: c.s_m - s_base}, a=c.a, b=c.b, c=c.c, d=c.d)}/>"


def _link_xml(tag: str, link: Link | None) -> str:
    if link is None:
        return ""
    extra = {"contactPoint": link.contact_point} if link.contact_point else {}
    return f"<{tag} {_attrs(elementType=link.element_type, elementId=link.element_id, **extra)}/>"


def road_xml(road: RoadRecord, *, extra: str = "") -> str:
    """One <road> element; extra: raw XML appended inside it (e.g. objects a reader ignores)."""
    lines = [f'  <road {_attrs(name="", length=road.length_m, id=road.id, junction="-1")}>']
    if road.predecessor or road.successor:
        links = _link_xml("predecessor", road.predecessor) + _link_xml("successor", road.successor)
        lines.append(f"    <link>{links}</link>")
    lines.append("    <planView>")
    for g in road.geometries:
        lines.append(f"      <geometry {_attrs(s=g.s_m, x=g.x_m, y=g.y_m, hdg=g.hdg_rad, length=g.length_m)}>"
                     f"{_shape_xml(g.shape)}</geometry>")
    lines.append("    </planView>")
    lines.append("    <elevationProfile>" + "".join(_cubic_xml("elevation", c) for c in road.elevation)
                 + "</elevationProfile>")
    lines.append("    <lateralProfile>" + "".join(_cubic_xml("superelevation", c) for c in road.superelevation)
                 + "</lateralProfile>")
    lines.append("    <lanes>")
    lines += [f"      {_cubic_xml('laneOffset', c)}" for c in road.lane_offsets]
    for section in road.lane_sections:
        lines.append(f"      <laneSection {_attrs(s=section.s_m)}>")
        for side, pick in (("left", lambda i: i > 0), ("right", lambda i: i < 0)):
            lanes = sorted((lane for lane in section.lanes if pick(lane.id)), key=lambda lane: -lane.id)
            if lanes:
                lines.append(f"        <{side}>")
                for lane in lanes:
                    widths = "".join(_cubic_xml("width", w, s_name="sOffset", s_base=section.s_m) for w in lane.widths)
                    lines.append(f"          <lane id=\"{lane.id}\" type={quoteattr(lane.type)} level=\"false\">"
                                 f"{widths}</lane>")
                lines.append(f"        </{side}>")
            if side == "left":
                lines.append('        <center><lane id="0" type="none" level="false"/></center>')
        lines.append("      </laneSection>")
    lines.append("    </lanes>")
    if extra:
        lines.append(f"    {extra}")
    lines.append("  </road>")
    return "\n".join(lines)


def opendrive_xml(roads: Sequence[RoadRecord], *, extra_roads: dict[str, str] | None = None,
                  extra_top: str = "", comment: str = "") -> str:
    """A whole file: header, the roads (with extra_roads[id] appended inside), extra_top last."""
    extra_roads = extra_roads or {}
    head = ['<?xml version="1.0" encoding="UTF-8"?>']
    if comment:
        head.append(f"<!-- {comment} -->")
    head.append("<OpenDRIVE>")
    head.append('  <header revMajor="1" revMinor="6" name="rcvsim example" version="1.0"/>')
    body = [road_xml(r, extra=extra_roads.get(r.id, "")) for r in roads]
    tail = ([f"  {extra_top}"] if extra_top else []) + ["</OpenDRIVE>", ""]
    return "\n".join(head + body + tail)


def constant(s_m: float, value: float) -> Cubic:
    return Cubic(s_m=s_m, a=value, b=0.0, c=0.0, d=0.0)


def smooth_step(s_m: float, length_m: float, start: float, end: float) -> Cubic:
    """A cubic from start to end over length_m with zero slope at both ends (3u^2 - 2u^3)."""
    delta = end - start
    return Cubic(s_m=s_m, a=start, b=0.0, c=3.0 * delta / length_m ** 2, d=-2.0 * delta / length_m ** 3)


def vertical_curves(pieces: Sequence[tuple[float, float, float]], *, s_m: float = 0.0, z_m: float = 0.0
                    ) -> tuple[Cubic, ...]:
    """Elevation records for (length, grade_start, grade_end) pieces: the grade changes linearly
    over each (a parabolic vertical curve; constant grade when start == end), height and
    grade continuous at the joins."""
    out = []
    for length, g0, g1 in pieces:
        out.append(Cubic(s_m=s_m, a=z_m, b=g0, c=(g1 - g0) / (2.0 * length), d=0.0))
        z_m += 0.5 * (g0 + g1) * length
        s_m += length
    return tuple(out)


__all__ = ["plan_view", "opendrive_xml", "road_xml", "constant", "smooth_step", "vertical_curves"]
