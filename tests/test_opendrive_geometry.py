"""OpenDRIVE plan view and profiles against closed forms (issue 14).

* Each geometry kind against an independent reference: arcs against their circle, spirals
  (scipy's Fresnel integrals) against scipy.integrate.quad of the heading, poly3 and
  paramPoly3 against their polynomials and a quadrature of their arc length.
* Every record of the example files starts where the previous one ends (1 mm, 1e-6 rad); the
  road's length attribute is the summed record lengths and the reference line's length
  (1e-6 relative); elevation and superelevation are continuous in value and slope at joins.
"""

import math
import pathlib

import numpy as np
import pytest
from scipy.integrate import quad

from rcvsim.opendrive.geometry import PlanView, Record
from rcvsim.opendrive.parse import read_opendrive
from rcvsim.opendrive.profiles import PiecewiseCubic
from rcvsim.opendrive.records import Arc, Geometry, Line, ParamPoly3, Poly3, Spiral

DATA = pathlib.Path(__file__).resolve().parent.parent / "scenarios" / "data"
EXAMPLES = [("opendrive_hill.xodr", "1"), ("opendrive_geometry.xodr", "7")]


def _record(shape, length, *, x=3.0, y=-2.0, hdg=0.7):
    return Record(Geometry(s_m=0.0, x_m=x, y_m=y, hdg_rad=hdg, length_m=length, shape=shape))


def _at(record, u):
    return [float(v[0]) for v in record.evaluate(np.array([u]))]


def test_line_and_arc_against_their_closed_forms():
    x, y, h, k = _at(_record(Line(), 12.0), 12.0)
    assert (x, y, h, k) == pytest.approx((3.0 + 12.0 * math.cos(0.7), -2.0 + 12.0 * math.sin(0.7), 0.7, 0.0), abs=1e-12)
    for curvature in (1.0 / 25.0, -1.0 / 8.0):
        rec = _record(Arc(curvature), 30.0)
        u = np.linspace(0.0, 30.0, 61)
        x, y, h, k = rec.evaluate(u)
        r = 1.0 / curvature
        cx, cy = 3.0 - r * math.sin(0.7), -2.0 + r * math.cos(0.7)
        assert np.max(np.abs(np.hypot(x - cx, y - cy) - abs(r))) < 1e-12
        assert np.allclose(h, 0.7 + curvature * u, atol=1e-14)
        # The tangent is perpendicular to the radius.
        assert np.max(np.abs((x - cx) * np.cos(h) + (y - cy) * np.sin(h))) < 1e-10


@pytest.mark.parametrize("k0,k1,length", [(0.0, 1 / 40, 30.0), (1 / 30, 0.0, 25.0), (0.02, -0.05, 40.0),
                                          (-0.01, -0.03, 60.0), (0.05, 0.05 + 1e-7, 20.0)])
def test_spiral_position_heading_and_curvature(k0, k1, length):
    rec = _record(Spiral(k0, k1), length)
    c = (k1 - k0) / length
    theta = lambda u: 0.7 + k0 * u + 0.5 * c * u * u   # noqa: E731
    for u in (0.0, 0.3 * length, length):
        x, y, h, k = _at(rec, u)
        ref_x = 3.0 + quad(lambda v: math.cos(theta(v)), 0.0, u, epsabs=1e-13, epsrel=1e-13)[0]
        ref_y = -2.0 + quad(lambda v: math.sin(theta(v)), 0.0, u, epsabs=1e-13, epsrel=1e-13)[0]
        assert math.hypot(x - ref_x, y - ref_y) < 1e-9
        assert h == pytest.approx(theta(u), abs=1e-12)
    _, _, h_end, k_end = _at(rec, length)
    assert k_end == pytest.approx(k1, abs=1e-15)
    assert h_end == pytest.approx(0.7 + 0.5 * (k0 + k1) * length, abs=1e-12)


def _poly_arc_length(du, dv, p):
    return quad(lambda q: math.hypot(du(q), dv(q)), 0.0, p, epsabs=1e-13, epsrel=1e-13)[0]


def test_poly3_follows_its_polynomial_by_arc_length():
    a, b, c, d = 0.0, 0.0, 0.004, -2e-5
    v = np.polynomial.Polynomial((a, b, c, d))
    dv, ddv = v.deriv(), v.deriv(2)
    length = 50.0
    rec = _record(Poly3(a, b, c, d), length, x=0.0, y=0.0, hdg=0.0)
    for sigma in (10.0, 33.3, length):
        x, y, h, k = _at(rec, sigma)
        # Local frame = world frame here: the point lies on v(u), at arc length sigma from u = 0.
        assert y == pytest.approx(v(x), abs=1e-10)
        assert _poly_arc_length(lambda q: 1.0, dv, x) == pytest.approx(sigma, abs=1e-9)
        assert h == pytest.approx(math.atan(dv(x)), abs=1e-12)
        assert k == pytest.approx(ddv(x) / (1.0 + dv(x) ** 2) ** 1.5, abs=1e-12)


def test_param_poly3_both_p_ranges_give_the_same_curve():
    u_n, v_n = (0.0, 30.0, -1.0, -0.5), (0.0, 0.0, 6.0, -1.0)
    uu, vv = np.polynomial.Polynomial(u_n), np.polynomial.Polynomial(v_n)
    length = _poly_arc_length(uu.deriv(), vv.deriv(), 1.0)
    u_a = tuple(cf / length ** i for i, cf in enumerate(u_n))
    v_a = tuple(cf / length ** i for i, cf in enumerate(v_n))
    normalized = _record(ParamPoly3(u=u_n, v=v_n, p_range="normalized"), length)
    arc_length = _record(ParamPoly3(u=u_a, v=v_a, p_range="arcLength"), length)
    sig = np.linspace(0.0, length, 41)
    for a, b in zip(normalized.evaluate(sig), arc_length.evaluate(sig)):
        assert np.max(np.abs(a - b)) < 1e-9
    # The end is the polynomials' end point, rotated and shifted into place.
    x, y, h, _ = _at(normalized, length)
    c, s = math.cos(0.7), math.sin(0.7)
    assert (x, y) == pytest.approx((3.0 + c * uu(1.0) - s * vv(1.0), -2.0 + s * uu(1.0) + c * vv(1.0)), abs=1e-10)
    assert h == pytest.approx(0.7 + math.atan2(vv.deriv()(1.0), uu.deriv()(1.0)), abs=1e-12)
    # Points lie at their arc length: a fine chord sum matches.
    fine = np.linspace(0.0, length, 20001)
    fx, fy, _, _ = normalized.evaluate(fine)
    assert np.sum(np.hypot(np.diff(fx), np.diff(fy))) == pytest.approx(length, rel=1e-8)


@pytest.mark.parametrize("name,road_id", EXAMPLES)
def test_example_records_start_where_the_previous_ends(name, road_id):
    road = read_opendrive(DATA / name).roads[road_id]
    plan = PlanView(road.geometries, length_m=road.length_m)
    for prev, cur in zip(plan.records, plan.records[1:]):
        ex, ey, eh, _ = _at(prev, prev.g.length_m)
        assert math.hypot(ex - cur.g.x_m, ey - cur.g.y_m) < 1e-3
        assert abs(math.remainder(eh - cur.g.hdg_rad, 2.0 * math.pi)) < 1e-6
        assert cur.g.s_m == pytest.approx(prev.g.s_m + prev.g.length_m, abs=1e-9)
    total = sum(g.length_m for g in road.geometries)
    assert total == pytest.approx(road.length_m, rel=1e-6)


def test_the_geometry_example_uses_every_kind():
    road = read_opendrive(DATA / "opendrive_geometry.xodr").roads["7"]
    kinds = [g.kind for g in road.geometries]
    assert set(kinds) == {"line", "arc", "spiral", "poly3", "paramPoly3"}
    assert {g.shape.p_range for g in road.geometries if g.kind == "paramPoly3"} == {"arcLength", "normalized"}


@pytest.mark.parametrize("name,road_id", EXAMPLES)
def test_example_profiles_are_continuous_at_their_joins(name, road_id):
    road = read_opendrive(DATA / name).roads[road_id]
    for records in (road.elevation, road.superelevation):
        profile = PiecewiseCubic(records)
        assert len(records) >= 4
        for s, end, start in profile.joins():
            assert end == pytest.approx(start, abs=1e-12), s


def test_piecewise_cubic_values_and_derivatives():
    from rcvsim.opendrive.records import Cubic
    p = PiecewiseCubic((Cubic(0.0, 1.0, 0.1, 0.0, 0.0), Cubic(10.0, 2.0, 0.1, -0.01, 0.001)))
    v, d, dd = p.evaluate(np.array([-1.0, 5.0, 12.0]))
    assert v == pytest.approx([1.0, 1.5, 2.0 + 0.2 - 0.04 + 0.008])
    assert d == pytest.approx([0.0, 0.1, 0.1 - 0.04 + 0.012])
    assert dd == pytest.approx([0.0, 0.0, -0.02 + 0.012])


def test_a_plan_view_evaluates_every_record_as_the_record_itself_does():
    """The batched line/arc evaluation (a road of 100 000 records built in minutes with a call
    per record) against Record.evaluate per record, on a mixed plan view with heading offsets
    (headings crossing ±pi). Tolerance 1e-9 m / rad: the two differ only in numpy's vector
    sin/cos against the scalar ones (a few ulps of a ~1 rad argument, times 1/k up to 1e3 m)."""
    from rcvsim.opendrive.write import plan_view

    pieces = [(Line(), 7.0), (Arc(0.05), 40.0), (Spiral(0.05, -0.02), 15.0), (Arc(-0.02), 90.0),
              (Arc(0.0), 5.0), (Poly3(0.0, 0.0, 0.002, -0.00001), 20.0), (Arc(0.1), 70.0), (Line(), 3.0)]
    geometries = plan_view(pieces, x_m=10.0, y_m=-4.0, hdg_rad=3.0)
    view = PlanView(geometries, length_m=sum(length for _, length in pieces))
    s = np.linspace(-1.0, view.length_m + 1.0, 4001)
    batched = np.stack(view.evaluate(s))
    starts = view.record_starts_s_m()
    j = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(starts) - 1)
    each = np.empty_like(batched)
    for i, value in enumerate(s):
        record = view.records[j[i]]
        u = np.clip(value - record.g.s_m, 0.0, record.g.length_m)
        each[:, i] = [float(v[0]) for v in record.evaluate(np.array([u]))]
    assert np.max(np.abs(batched - each)) < 1e-9
    assert np.allclose(view.curvature_slope(s)[j == 2], (-0.02 - 0.05) / 15.0)
    assert np.all(view.curvature_slope(s)[np.isin(j, [0, 1, 3, 4, 6, 7])] == 0.0)


def test_record_groups_match_a_mask_per_record():
    from rcvsim.opendrive.profiles import record_groups

    rng = np.random.default_rng(3)
    starts = np.cumsum(rng.uniform(0.1, 3.0, 200))
    s = rng.uniform(-5.0, starts[-1] + 5.0, 3000)
    j = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(starts) - 1)
    expected = [(int(k), np.nonzero(j == k)[0]) for k in np.unique(j)]
    got = record_groups(starts, s)
    assert [k for k, _ in got] == [k for k, _ in expected]
    assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(got, expected))


@pytest.mark.parametrize("seed", range(20))
def test_cubic_range_is_the_dense_sampling_extremes(seed):
    """The exact extremes of a cubic (and of its slope) over a stretch against 20 001 samples
    (which can only be inside the exact range, by at most the sampling's error ~ slope x 1e-4 L)."""
    from rcvsim.opendrive.records import Cubic
    from rcvsim.opendrive.value_bounds import cubic_range

    rng = np.random.default_rng(seed)
    record = Cubic(s_m=5.0, a=rng.normal(), b=rng.normal(), c=rng.normal() * 0.1, d=rng.normal() * 0.01)
    length = float(rng.uniform(1.0, 30.0))
    t = np.linspace(0.0, length, 20001)
    value = record.a + t * (record.b + t * (record.c + t * record.d))
    slope = record.b + t * (2.0 * record.c + 3.0 * t * record.d)
    for derivative, sampled in ((False, value), (True, slope)):
        low, high = cubic_range(record, length_m=length, derivative=derivative)
        step = np.max(np.abs(np.diff(sampled)))
        assert low <= sampled.min() + 1e-12 and high >= sampled.max() - 1e-12
        assert sampled.min() - low <= step and high - sampled.max() <= step
