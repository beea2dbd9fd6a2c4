"""Road surfaces (height, normal, felt grade/bank), their config, and the Road extent."""

import math

import numpy as np
import pytest

from mpc.types import RoadFeel
from rcvsim.paths.path import Arc, Straight, build_path
from rcvsim.road import (
    FlatSurface,
    InclinedPlane,
    PathProfileSurface,
    Road,
    RoadError,
    RoadSurface,
    SurfaceConfigError,
    surface_from_config,
)

ATAN01 = math.atan(0.1)


@pytest.fixture(scope="module")
def straight():
    return build_path([Straight(20.0)], spacing_m=0.01)


def _feel_tuple(feel: RoadFeel):
    return (feel.grade_rad, feel.bank_rad)


def test_flat_surface():
    s = FlatSurface()
    x = np.zeros((3, 4))
    assert s.height_m(x, x).shape == (3, 4) and not np.any(s.height_m(x, x))
    assert s.normal(x, x).shape == (3, 4, 3)
    assert np.all(s.normal(x, x) == [0.0, 0.0, 1.0])
    assert _feel_tuple(s.feel(x_m=1.0, y_m=2.0, yaw_rad=0.3)) == (0.0, 0.0)
    assert s.is_planar and isinstance(s, RoadSurface)


@pytest.mark.parametrize("yaw, grade, bank", [
    (0.0, -ATAN01, 0.0),             # heading downhill
    (math.pi / 2, 0.0, -ATAN01),     # after a 90 deg left turn the downhill side is on the right
    (math.pi, ATAN01, 0.0),          # heading uphill
    (-math.pi / 2, 0.0, ATAN01),     # right turn: road falls to the left
    (math.pi / 4, -math.atan(0.1 / math.sqrt(2)), -math.atan(0.1 / math.sqrt(2))),
])
def test_inclined_plane_feel(yaw, grade, bank):
    plane = InclinedPlane(grade=0.1, downhill_heading_rad=0.0)
    feel = plane.feel(x_m=3.0, y_m=-4.0, yaw_rad=yaw)
    assert feel.grade_rad == pytest.approx(grade, abs=1e-12)
    assert feel.bank_rad == pytest.approx(bank, abs=1e-12)


def test_inclined_plane_height_and_normal():
    plane = InclinedPlane(grade=0.1, downhill_heading_rad=0.7, origin_xy_m=(1.0, 2.0))
    d = np.array([math.cos(0.7), math.sin(0.7)])
    p = np.array([1.0, 2.0]) + 10.0 * d + 3.0 * np.array([-d[1], d[0]])
    assert plane.height_m(p[0], p[1]) == pytest.approx(-1.0, abs=1e-12)
    n = plane.normal(np.array([0.0, 5.0]), np.array([0.0, 1.0]))
    assert n.shape == (2, 3)
    assert n[0] == pytest.approx([0.1 * d[0] / math.sqrt(1.01), 0.1 * d[1] / math.sqrt(1.01),
                                  1.0 / math.sqrt(1.01)], abs=1e-12)
    # The normal is perpendicular to the surface: tangent (d, -0.1) along the fall line.
    assert np.dot(n[1], [d[0], d[1], -0.1]) == pytest.approx(0.0, abs=1e-12)


def test_profile_surface_hand_values(straight):
    surf = PathProfileSurface(path=straight, grade_profile=[(0.0, 0.0), (10.0, 0.1)],
                              cross_slope_profile=[(0.0, 0.02)])
    # h_c = 0.005 s^2 up to s = 10 (0.5 m), then + 0.1 (s - 10).
    assert surf.centre_height_m(np.array([5.0, 10.0, 15.0])) == pytest.approx([0.125, 0.5, 1.0])
    x = np.array([[5.0, 15.0], [10.0, 0.0]])
    y = np.array([[2.0, -1.0], [0.0, 0.0]])
    h = surf.height_m(x, y)
    assert h.shape == (2, 2)
    assert h == pytest.approx(np.array([[0.125 - 0.04, 1.0 + 0.02], [0.5, 0.0]]), abs=1e-12)
    along = surf.feel(x_m=15.0, y_m=0.5, yaw_rad=0.0)
    assert _feel_tuple(along) == pytest.approx((math.atan(0.1), math.atan(0.02)), abs=1e-9)
    back = surf.feel(x_m=15.0, y_m=0.5, yaw_rad=math.pi)
    assert _feel_tuple(back) == pytest.approx((-math.atan(0.1), -math.atan(0.02)), abs=1e-9)
    assert not surf.is_planar
    n = surf.normal(np.array([15.0]), np.array([0.0]))
    assert n[0] == pytest.approx(np.array([-0.1, 0.02, 1.0]) / math.sqrt(1.0104), abs=1e-9)


def test_profile_beyond_path_ends_continues_straight(straight):
    surf = PathProfileSurface(path=straight, grade_profile=[(0.0, 0.1)],
                              cross_slope_profile=[(0.0, 0.03)])
    assert surf.height_m(25.0, 0.0) == pytest.approx(2.5, abs=1e-12)
    assert surf.height_m(-5.0, 1.0) == pytest.approx(-0.5 - 0.03, abs=1e-12)
    assert surf.height_m(22.0, -2.0) == pytest.approx(2.2 + 0.06, abs=1e-12)


def test_superelevation_sign_in_left_curve():
    # Left-hand curve, cross slope +0.05: road falls toward the centre (left) and the car
    # driving along the path feels bank_rad = atan(0.05) > 0 (gravity pushes it inward).
    path = build_path([Arc(30.0, 1.0)], spacing_m=0.01)
    surf = PathProfileSurface(path=path, grade_profile=[(0.0, 0.0)],
                              cross_slope_profile=[(0.0, 0.05)])
    p = path.point_at(15.0)
    yaw = path.heading_at(15.0)
    left = np.array([-math.sin(yaw), math.cos(yaw)])
    inner, outer = p + 2.0 * left, p - 2.0 * left
    # Polyline chords sit 0.01^2 / (8 R) ~ 4e-7 m inside the arc, hence 1e-7.
    assert surf.height_m(inner[0], inner[1]) == pytest.approx(-0.1, abs=1e-7)
    assert surf.height_m(outer[0], outer[1]) == pytest.approx(0.1, abs=1e-7)
    feel = surf.feel(x_m=p[0], y_m=p[1], yaw_rad=yaw)
    assert feel.bank_rad == pytest.approx(math.atan(0.05), abs=1e-6)
    assert feel.grade_rad == pytest.approx(0.0, abs=1e-6)


def test_profile_height_smooth_inside_tight_curve():
    # Exact reference on a circle: h = g * R * phi - c * n. The polyline foot would jump by
    # ~n * kappa * spacing between chords (~2e-4 m of height here); frenet_many does not.
    radius, g, c = 12.33, 0.1, 0.03
    path = build_path([Arc(radius, 2.5)], spacing_m=0.01)
    surf = PathProfileSurface(path=path, grade_profile=[(0.0, g)], cross_slope_profile=[(0.0, c)])
    rng = np.random.default_rng(2)
    phi = rng.uniform(0.05, 2.45, 3000)
    n = rng.uniform(-5.0, 5.0, 3000)
    r = radius - n
    h = surf.height_m(r * np.sin(phi), radius - r * np.cos(phi))
    assert np.max(np.abs(h - (g * radius * phi - c * n))) < 1e-6
    # On the centre line the car feels the profile values; 4 m inside the curve the grade
    # along the same heading is steeper by 1 / (1 - kappa n) (the helicoid's inner side).
    for offset in (0.0, 4.0):
        p = path.point_at(10.0) + offset * np.array([-math.sin(10.0 / radius), math.cos(10.0 / radius)])
        feel = surf.feel(x_m=p[0], y_m=p[1], yaw_rad=10.0 / radius)
        assert feel.grade_rad == pytest.approx(math.atan(g / (1.0 - offset / radius)), abs=1e-5)
        assert feel.bank_rad == pytest.approx(math.atan(c), abs=1e-5)


def test_zero_profile_is_planar(straight):
    surf = PathProfileSurface(path=straight, grade_profile=[(0.0, 0.0)],
                              cross_slope_profile=[(0.0, 0.0), (5.0, 0.0)])
    assert surf.is_planar and surf.height_m(3.0, 4.0) == 0.0


def test_surface_from_config(straight):
    assert isinstance(surface_from_config({"type": "flat"}, path=straight), FlatSurface)
    plane = surface_from_config({"type": "inclined_plane", "grade": 0.1,
                                 "downhill_heading_rad": 0.0}, path=straight)
    assert isinstance(plane, InclinedPlane) and plane.height_m(10.0, 0.0) == pytest.approx(-1.0)
    prof = surface_from_config({"type": "profile", "grade": [[0, 0.1]],
                                "cross_slope": [[0, 0.0], [20, 0.04]]}, path=straight)
    assert prof.height_m(10.0, 1.0) == pytest.approx(1.0 - 0.02, abs=1e-12)


@pytest.mark.parametrize("config, message", [
    ({"type": "hill"}, "surface.type: unknown surface type 'hill'; accepted: flat, "
                       "inclined_plane, profile"),
    ({}, "surface.type: unknown surface type None; accepted: flat, inclined_plane, profile"),
    ([1], "surface: expected a mapping with a 'type', got [1]"),
    ({"type": "flat", "grade": 0.1}, "surface.grade: unknown key for type flat; accepted: type"),
    ({"type": "inclined_plane", "grade": 0.1, "heading": 0.0},
     "surface.heading: unknown key for type inclined_plane; accepted: type, grade, "
     "downhill_heading_rad, origin_xy_m"),
    ({"type": "inclined_plane", "grade": 0.1},
     "surface.downhill_heading_rad: missing (required for type inclined_plane)"),
    ({"type": "inclined_plane", "grade": 1.5, "downhill_heading_rad": 0.0},
     "surface.grade: must be in [0, 1] (rise/run), got 1.5"),
    ({"type": "inclined_plane", "grade": "10%", "downhill_heading_rad": 0.0},
     "surface.grade: expected a number, got '10%'"),
    ({"type": "profile", "grade": [[0, 0.1], [0, 0.2]]},
     "surface.grade: knot s_m values must be strictly increasing"),
    ({"type": "profile", "cross_slope": [[0, 0.1, 3]]},
     "surface.cross_slope[0]: expected a pair [s_m, value], got [0, 0.1, 3]"),
    ({"type": "profile", "cross_slope": []},
     "surface.cross_slope: expected at least one [s_m, value] pair"),
    ({"type": "profile", "grade": [[0, float("nan")]]},
     "surface.grade[0]: must be finite, got nan"),
    ({"type": "profile", "grade": 0.1},
     "surface.grade: expected a list of [s_m, value] pairs, got 0.1"),
])
def test_surface_config_errors(straight, config, message):
    with pytest.raises(SurfaceConfigError) as info:
        surface_from_config(config, path=straight)
    assert str(info.value) == message


def test_road_extent(straight):
    road = Road(centreline=straight, surface=FlatSurface())   # limit 3.5 + 1.5 = 5 m
    assert road.is_on_road(10.0, 4.9) and road.is_on_road(10.0, -4.9)
    assert not road.is_on_road(10.0, 5.1)
    assert road.is_on_road(21.4, 0.0) and not road.is_on_road(21.6, 0.0)
    assert road.is_on_road(21.0, 4.9) and not road.is_on_road(21.0, 5.1)
    assert road.is_on_road(-1.0, -4.0) and not road.is_on_road(-1.6, 0.0)
    assert road.is_on_road(10.0, 4.9, hint_index=1000)
    proj = road.lateral_offset_m(7.0, -1.25, hint_index=700)
    assert (proj.s_m, proj.lateral_offset_m) == pytest.approx((7.0, -1.25))


def test_road_run_off_past_end_of_curved_path():
    path = build_path([Straight(10.0), Arc(15.0, 2.0)], spacing_m=0.01)
    road = Road(centreline=path, surface=FlatSurface(), width_m=6.0, shoulder_m=1.0)
    yaw = path.heading_rad[-1]
    t = np.array([math.cos(yaw), math.sin(yaw)])
    n = np.array([-t[1], t[0]])
    end = path.points_xy[-1]
    assert road.is_on_road(*(end + 0.9 * t + 3.9 * n))
    assert not road.is_on_road(*(end + 1.1 * t))
    assert not road.is_on_road(*(end + 0.5 * t - 4.1 * n))


@pytest.mark.parametrize("kwargs, message", [
    ({"width_m": 0.0}, "width_m: must be > 0, got 0.0"),
    ({"shoulder_m": -1.0}, "shoulder_m: must be >= 0, got -1.0"),
    ({"friction": "dry"}, "friction: expected a number, got 'dry'"),
    ({"centreline": None}, "centreline: expected a rcvsim.paths.path.Path, got NoneType"),
])
def test_road_errors(straight, kwargs, message):
    args = {"centreline": straight, "surface": FlatSurface(), **kwargs}
    with pytest.raises(RoadError) as info:
        Road(**args)
    assert str(info.value) == message


def test_locate_with_hint_agrees_with_global_search_along_a_uturn():
    # The bicycle plant passes the last projection's index as a hint every step; on a u-turn
    # whose straights are 2R apart the windowed answer must equal the global one.
    path = build_path([Straight(40.0), Arc(radius_m=10.0, angle_rad=math.pi), Straight(40.0)], spacing_m=0.01)
    road = Road(centreline=path, surface=FlatSurface(), width_m=7.0, shoulder_m=1.5)
    hint = None
    for s in np.linspace(0.0, path.length_m, 400):
        x, y = path.point_at(s)
        x, y = x + 0.3, y - 4.0
        on_road, proj = road.locate(x, y, hint_index=hint)
        assert (on_road, proj.index) == (road.is_on_road(x, y), road.locate(x, y)[1].index)
        hint = proj.index
