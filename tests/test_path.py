"""Path geometry: analytic segments, joins, projection, resampling, u-turn helpers."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.special import fresnel

from rcvsim.paths.path import (
    Arc,
    Clothoid,
    Path,
    PathError,
    Straight,
    build_path,
    path_from_points,
    uturn_radius_m,
    uturn_segments,
)


def _brute_force(path: Path, xy: np.ndarray):
    """Nearest point over every polyline segment, one point at a time."""
    a = path.points_xy[:-1]
    d = np.diff(path.points_xy, axis=0)
    len2 = np.sum(d * d, axis=1)
    out = []
    for p in xy:
        t = np.clip(np.sum((p - a) * d, axis=1) / len2, 0.0, 1.0)
        foot = a + t[:, None] * d
        dist = np.hypot(*(p - foot).T)
        j = int(np.argmin(dist))
        cross = d[j, 0] * (p[1] - foot[j, 1]) - d[j, 1] * (p[0] - foot[j, 0])
        out.append((path.s_m[j] + t[j] * path.spacing_m, math.copysign(dist[j], cross), dist[j]))
    return np.array(out)


@pytest.fixture(scope="module")
def uturn_path() -> Path:
    return build_path(uturn_segments(radius_m=18.45, lead_in_m=30.0, lead_out_m=30.0,
                                     transition_m=8.0), spacing_m=0.01)


def test_arc_points_lie_on_circle_to_1e9():
    radius = 18.45
    for angle in (math.pi, -2.0):
        path = build_path([Arc(radius, angle)], start_xy_m=(3.0, -2.0),
                          start_heading_rad=0.3, spacing_m=0.01)
        # Centre is on the left of the start heading for a left turn, on the right otherwise.
        side = math.copysign(1.0, angle)
        centre = np.array([3.0 - side * radius * math.sin(0.3), -2.0 + side * radius * math.cos(0.3)])
        r = np.hypot(*(path.points_xy - centre).T)
        assert np.max(np.abs(r - radius)) < 1e-9
        assert path.length_m == pytest.approx(radius * abs(angle), abs=1e-12)
        assert np.allclose(path.curvature_1pm, side / radius, atol=1e-15)
        assert path.heading_rad[-1] == pytest.approx(0.3 + angle, abs=1e-12)


def test_uturn_heading_continuous_and_total_exactly_pi(uturn_path):
    path = uturn_path
    steps = np.diff(path.heading_rad)
    # Continuity: no heading step larger than max curvature times spacing.
    assert np.max(np.abs(steps)) <= (1.0 / 18.45) * path.spacing_m * (1 + 1e-9)
    assert np.all(steps >= -1e-15)   # a left u-turn never turns right
    assert abs(path.heading_rad[-1] - math.pi) < 1e-12
    assert path.heading_rad[0] == 0.0
    # Symmetric geometry: end is straight above the start by 2 * offset of the turn.
    assert abs(path.points_xy[-1, 0]) < 1e-9
    # Heading from positions (chord directions) agrees with the analytic heading.
    d = np.diff(path.points_xy, axis=0)
    chord = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    mid = 0.5 * (path.heading_rad[:-1] + path.heading_rad[1:])
    assert np.max(np.abs(chord - mid)) < 1e-6


def test_uturn_without_transition_ends_two_radii_over():
    path = build_path(uturn_segments(radius_m=12.33, lead_in_m=20.0, lead_out_m=5.0,
                                     turn="right"), spacing_m=0.05)
    assert path.points_xy[-1] == pytest.approx([15.0, -2 * 12.33], abs=1e-9)
    assert path.heading_rad[-1] == pytest.approx(-math.pi, abs=1e-12)
    assert path.length_m == pytest.approx(25.0 + math.pi * 12.33, abs=1e-9)


def test_clothoid_curvature_linear_and_position_matches_fresnel():
    length, k_end = 20.0, 1.0 / 15.0
    path = build_path([Clothoid(length, k_end)], spacing_m=0.01)
    assert np.max(np.abs(path.curvature_1pm - k_end * path.s_m / length)) < 1e-12
    assert np.max(np.abs(path.heading_rad - 0.5 * k_end * path.s_m ** 2 / length)) < 1e-12
    # theta = u^2 / (2 A^2) with A^2 = L / k_end; x = A sqrt(pi) C(u / (A sqrt(pi))).
    scale = math.sqrt(length / k_end) * math.sqrt(math.pi)
    S, C = fresnel(path.s_m / scale)
    assert np.max(np.abs(path.points_xy[:, 0] - scale * C)) < 1e-9
    assert np.max(np.abs(path.points_xy[:, 1] - scale * S)) < 1e-9


def test_clothoid_from_curved_start_is_continuous_after_arc():
    path = build_path([Straight(5.0), Arc(10.0, 0.5), Clothoid(6.0, -0.1), Straight(3.0)],
                      spacing_m=0.02)
    heading_steps = np.abs(np.diff(path.heading_rad))
    assert np.max(heading_steps) <= 0.1 * path.spacing_m * (1 + 1e-9)
    total = 0.5 + 0.5 * (0.1 + -0.1) * 6.0
    assert path.heading_rad[-1] == pytest.approx(total, abs=1e-12)
    i = np.searchsorted(path.s_m, 5.0 + 5.0 + 3.0)   # middle of the clothoid
    assert path.curvature_1pm[i] == pytest.approx(0.0, abs=0.1 * 0.02 / 6.0 * 2)


@pytest.mark.parametrize("fraction, radius", [(0.45, 18.45), (0.47, 17.66), (0.55, 15.07),
                                              (0.67, 12.33)])
def test_uturn_radius_formula_matches_thesis(fraction, radius):
    assert uturn_radius_m(steer_fraction=fraction, wheelbase_m=2.0) == pytest.approx(radius,
                                                                                     abs=0.01)


def test_uturn_segments_with_transition_turn_exactly_pi():
    segs = uturn_segments(radius_m=10.0, lead_in_m=1.0, lead_out_m=2.0, transition_m=4.0)
    assert [type(s) for s in segs] == [Straight, Clothoid, Arc, Clothoid, Straight]
    assert segs[2].angle_rad == pytest.approx(math.pi - 0.4, abs=1e-15)
    assert segs[1].curvature_end_1pm == 0.1 and segs[3].curvature_end_1pm == 0.0


def test_spacing_is_uniform_and_end_on_grid(uturn_path):
    assert uturn_path.spacing_m <= 0.01
    assert uturn_path.spacing_m == pytest.approx(0.01, rel=1e-3)
    assert np.allclose(np.diff(uturn_path.s_m), uturn_path.spacing_m, rtol=1e-9, atol=0)
    assert not uturn_path.points_xy.flags.writeable


def test_project_matches_brute_force_on_random_points(uturn_path):
    rng = np.random.default_rng(7)
    base = uturn_path.point_at(rng.uniform(0, uturn_path.length_m, 300))
    xy = np.concatenate([base + rng.normal(0.0, 3.0, base.shape),
                         rng.uniform([-5, -5], [50, 45], (200, 2))])
    ref = _brute_force(uturn_path, xy)
    s, lat, dist = uturn_path.project_many(xy)
    assert np.max(np.abs(dist - ref[:, 2])) < 1e-9
    assert np.max(np.abs(lat - ref[:, 1])) < 1e-9
    # s is unique except where two branches are equidistant; compare where distance matches.
    assert np.mean(np.abs(s - ref[:, 0]) < 1e-6) > 0.99
    for p, r in zip(xy[:50], ref[:50]):
        proj = uturn_path.project(*p)
        assert proj.distance_m == pytest.approx(r[2], abs=1e-9)
        assert proj.lateral_offset_m == pytest.approx(r[1], abs=1e-9)
        assert abs(uturn_path.s_m[proj.index] - proj.s_m) <= 0.5 * uturn_path.spacing_m + 1e-12


def test_the_direct_global_search_gives_the_kd_tree_search_s_numbers(uturn_path, monkeypatch):
    """Few points on a short path look at every segment (no scipy.spatial import for a run's one
    global projection); both searches end in the same per-segment arithmetic on a candidate set
    holding the nearest segment, so their answers are the same to the bit (random points: no
    exact tie between two segments)."""
    import rcvsim.paths.path as path_module

    rng = np.random.default_rng(11)
    xy = np.concatenate([uturn_path.point_at(rng.uniform(0, uturn_path.length_m, 20)) + rng.normal(0.0, 2.0, (20, 2)),
                         rng.uniform([-5, -5], [50, 45], (10, 2))])
    direct = [uturn_path._project_finite(p[np.newaxis, :]) for p in xy]
    monkeypatch.setattr(path_module, "_DIRECT_PAIRS_MAX", 0)
    tree = [uturn_path._project_finite(p[np.newaxis, :]) for p in xy]
    assert [[a.tolist() for a in d] for d in direct] == [[a.tolist() for a in t] for t in tree]


def test_windowed_projection_equals_global_near_hint(uturn_path):
    rng = np.random.default_rng(3)
    for s0 in rng.uniform(0.0, uturn_path.length_m, 100):
        p = uturn_path.point_at(s0) + rng.normal(0.0, 1.0, 2)
        hint = int(round(s0 / uturn_path.spacing_m)) + int(rng.integers(-500, 500))
        local = uturn_path.project(*p, hint_index=hint, window_m=20.0)
        full = uturn_path.project(*p)
        assert local.s_m == pytest.approx(full.s_m, abs=1e-9)
        assert local.lateral_offset_m == pytest.approx(full.lateral_offset_m, abs=1e-12)
        assert local.index == full.index


def test_hinted_projection_returns_the_numbers_of_the_vectorised_search(uturn_path):
    """The hinted projection's compiled refinement does numpy's operations in the same order:
    the same numbers to the last bit, on the curve, near vertices, off both ends and on the path."""
    rng = np.random.default_rng(11)
    s0 = np.concatenate([rng.uniform(0.0, uturn_path.length_m, 200), [0.0, uturn_path.length_m]])
    points = [uturn_path.point_at(s) + rng.normal(0.0, 0.5, 2) for s in s0]
    points += [uturn_path.points_xy[k] for k in (0, 1, 1234, uturn_path.num_points - 1)]
    points += [uturn_path.points_xy[-1] + np.array([3.0, -0.1]), uturn_path.points_xy[0] - np.array([2.0, 0.4])]
    for p in points:
        hint = int(np.argmin(np.hypot(*(uturn_path.points_xy - p).T)))
        local = uturn_path.project(*p, hint_index=hint)
        segs = np.arange(max(hint - 3, 0), min(hint + 3, uturn_path.num_points - 1))
        s, lat, dist, idx = uturn_path._best_on_segments(np.asarray([p], dtype=float), segs[np.newaxis, :])
        # The compiled hinted search (rcvsim.paths.path_projection) finds the same foot to the bit.
        assert (local.s_m, local.lateral_offset_m, local.distance_m, local.index) == (s[0], lat[0], dist[0], idx[0])
        assert type(local.index) is int


def test_windowed_projection_only_searches_the_window(uturn_path):
    # A point on the return leg, hinted at the start: the window keeps it on the first leg.
    p = uturn_path.point_at(uturn_path.length_m - 1.0)
    local = uturn_path.project(*p, hint_index=0, window_m=5.0)
    assert local.s_m <= 5.0 + 1e-9
    assert uturn_path.project(*p).s_m == pytest.approx(uturn_path.length_m - 1.0, abs=1e-6)


def test_projection_past_ends_is_exactly_at_the_ends(uturn_path):
    end, start = uturn_path.points_xy[-1], uturn_path.points_xy[0]
    t_end = np.array([math.cos(uturn_path.heading_rad[-1]), math.sin(uturn_path.heading_rad[-1])])
    beyond = end + 2.0 * t_end + np.array([0.0, 0.3])
    proj = uturn_path.project(*beyond)
    assert proj.s_m == uturn_path.length_m
    assert proj.distance_m == pytest.approx(np.hypot(*(beyond - end)), abs=1e-12)
    s, _, _ = uturn_path.project_many(np.array([beyond, start - np.array([1.0, 0.2])]))
    assert s[0] == uturn_path.length_m and s[1] == 0.0
    assert uturn_path.project(*beyond, hint_index=uturn_path.num_points - 5).s_m == s[0]


def test_frenet_many_matches_exact_circle_coordinates():
    radius = 12.33
    path = build_path([Arc(radius, 2.5)], spacing_m=0.01)   # centre (0, R)
    rng = np.random.default_rng(11)
    phi = rng.uniform(0.05, 2.45, 2000)
    n = rng.uniform(-5.0, 5.0, 2000)                         # left (toward centre) positive
    r = radius - n
    xy = np.stack([r * np.sin(phi), radius - r * np.cos(phi)], axis=1)
    s, lat = path.frenet_many(xy)
    assert np.max(np.abs(s - radius * phi)) < 1e-6
    assert np.max(np.abs(lat - n)) < 2e-6      # chord sagitta 0.01^2 / (8 R) = 1e-6
    # The polyline foot, by contrast, is off by up to n * kappa * spacing / 2 inside the curve.
    s_poly, _, _ = path.project_many(xy)
    assert np.max(np.abs(s_poly - radius * phi)) > 1e-3


def test_frenet_many_extends_past_ends():
    path = build_path([Straight(10.0)], start_xy_m=(1.0, 1.0), spacing_m=0.1)
    s, lat = path.frenet_many(np.array([[13.0, 0.5], [-1.0, 2.0], [5.0, -3.0]]))
    assert s == pytest.approx([12.0, -2.0, 4.0], abs=1e-12)
    assert lat == pytest.approx([-0.5, 1.0, -4.0], abs=1e-12)


def test_lateral_offset_sign_left_positive():
    path = build_path([Straight(10.0)], spacing_m=0.5)
    left = path.project(4.2, 1.5)
    right = path.project(4.2, -0.5)
    assert (left.s_m, left.lateral_offset_m, left.distance_m) == pytest.approx((4.2, 1.5, 1.5))
    assert (right.lateral_offset_m, right.index) == (pytest.approx(-0.5), 8)
    s, lat, dist = path.project_many(np.array([[4.2, 1.5], [-3.0, 4.0]]))
    assert s == pytest.approx([4.2, 0.0]) and dist == pytest.approx([1.5, 5.0])


def test_interpolation_helpers():
    path = build_path([Straight(10.0), Arc(5.0, math.pi / 2)], start_heading_rad=0.5,
                      spacing_m=0.1)
    assert path.point_at(3.05) == pytest.approx([3.05 * math.cos(0.5), 3.05 * math.sin(0.5)])
    assert path.point_at(np.array([-1.0, 1e6])) == pytest.approx(path.points_xy[[0, -1]])
    assert path.heading_at(12.0) == pytest.approx(0.5 + 2.0 / 5.0, abs=1e-12)
    assert path.curvature_at(np.array([5.0, 11.0])) == pytest.approx([0.0, 0.2])


def test_path_from_points_circle_headings_and_curvature():
    radius = 20.0
    ang = np.arange(0.0, 1.5 * math.pi, 0.5 / radius)   # points 0.5 m apart, 270 deg
    pts = radius * np.stack([np.sin(ang), 1.0 - np.cos(ang)], axis=1)
    pts = np.concatenate([pts, pts[-1:]])                # a repeated sample is dropped
    path = path_from_points(pts, spacing_m=0.05)
    assert path.length_m == pytest.approx(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
    true_heading = np.interp(path.s_m, np.linspace(0, path.length_m, len(ang)), ang)
    interior = (path.s_m > 1.0) & (path.s_m < path.length_m - 1.0)
    assert np.max(np.abs(path.heading_rad - true_heading)[interior]) < 1e-9
    # End vertices take their single chord: off by half the chord's turn, 0.25 / 20 rad.
    assert np.max(np.abs(path.heading_rad - true_heading)) <= 0.0125 + 1e-9
    assert np.max(np.abs(path.curvature_1pm[interior] - 1.0 / radius)) < 1e-4
    assert path.heading_rad[-1] > math.pi   # unwrapped past pi
    r = np.hypot(path.points_xy[:, 0], path.points_xy[:, 1] - radius)
    assert np.max(np.abs(r - radius)) < 0.5 ** 2 / (8 * radius) + 1e-9   # chord sagitta


def test_path_from_points_uses_given_heading():
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    path = path_from_points(pts, spacing_m=0.5, heading_rad=np.array([0.0, 2 * math.pi, 0.2]))
    # The given headings are unwrapped (2 pi -> 0) and interpolated.
    assert path.heading_rad == pytest.approx([0.0, 0.0, 0.0, 0.1, 0.2])
    assert path.curvature_1pm == pytest.approx([0.0, 0.05, 0.1, 0.15, 0.2])


@pytest.mark.parametrize("call, message", [
    (lambda: build_path([Straight(5.0)], spacing_m=0.0), "spacing_m: must be in (0, 10] m, got 0.0"),
    (lambda: build_path([Straight(5.0)], spacing_m=11), "spacing_m: must be in (0, 10] m, got 11"),
    (lambda: build_path([], spacing_m=0.1), "segments: need at least one segment"),
    (lambda: build_path([Straight(5.0), Straight(-1.0)]), "segments[1].length_m: must be > 0, got -1.0"),
    (lambda: build_path([Arc(0.0, 1.0)]), "segments[0].radius_m: must be > 0, got 0.0"),
    (lambda: build_path([Arc(5.0, 0.0)]), "segments[0].angle_rad: must be non-zero, got 0.0"),
    (lambda: build_path([Clothoid(5.0, math.inf)]), "segments[0].curvature_end_1pm: must be finite, got inf"),
    (lambda: build_path([Straight("5")]), "segments[0].length_m: expected a number, got '5'"),
    (lambda: build_path([(1.0, 2.0)]), "segments[0]: expected Straight, Arc or Clothoid, got tuple"),
    (lambda: build_path([Straight(1.0)], start_xy_m=(0.0,)), "start_xy_m: expected two numbers, got (0.0,)"),
    (lambda: uturn_radius_m(steer_fraction=1.2, wheelbase_m=2.0), "steer_fraction: must be in (0, 1], got 1.2"),
    (lambda: uturn_segments(radius_m=5.0, lead_in_m=1.0, lead_out_m=1.0, transition_m=20.0),
     "transition_m: must be < pi * radius_m = 15.708 m, got 20.0"),
    (lambda: uturn_segments(radius_m=5.0, lead_in_m=1.0, lead_out_m=1.0, turn="up"),
     "turn: must be 'left' or 'right', got 'up'"),
    (lambda: path_from_points(np.zeros((3, 2)), spacing_m=0.1), "points_xy: need at least 2 distinct points"),
    (lambda: path_from_points(np.zeros((3, 3)), spacing_m=0.1), "points_xy: expected shape (N, 2), got (3, 3)"),
    (lambda: build_path([Straight(1.0)]).point_at(np.array([0.5, np.nan])), "s_m: must be finite"),
    (lambda: build_path([Straight(1.0)]).project(math.nan, 0.0), "x_m, y_m: must be finite, got (nan, 0.0)"),
    (lambda: build_path([Straight(1.0)]).project_many(np.array([[0.0, math.inf]])),
     "xy: contains non-finite values"),
    (lambda: build_path([Straight(1.0)]).project(0.0, 0.0, hint_index=0, window_m=0.0),
     "window_m: must be a positive finite number, got 0.0"),
])
def test_error_messages(call, message):
    with pytest.raises(PathError) as info:
        call()
    assert str(info.value) == message


def test_projection_keeps_only_an_answer_for_the_same_arguments(uturn_path):
    """project() keeps its last answer (a plant and the runner project the same state each
    period): repeated calls return it, any other argument is projected afresh, and every answer
    equals the uncached projection of a path that has answered nothing yet."""
    fresh = dataclasses.replace(uturn_path)
    rng = np.random.default_rng(5)
    calls = []
    for s in rng.uniform(0.0, uturn_path.length_m, 30):
        x, y = (uturn_path.point_at(s) + rng.normal(0.0, 0.5, 2)).tolist()
        hint = int(s / uturn_path.spacing_m)
        calls += [(x, y, hint, 20.0), (x, y, hint, 20.0), (x, y, hint + 40, 20.0), (x, y, hint, 0.5),
                  (x, y, None, 20.0), (x, y, None, 20.0), (x + 1e-9, y, hint, 20.0)]
    previous = None
    for x, y, hint, window in calls:
        got = uturn_path.project(x, y, hint_index=hint, window_m=window)
        assert got == fresh._project_one(x, y, hint_index=hint, window_m=window)
        if previous is not None and previous[0] == (x, y, hint, window):
            assert got is previous[1]
        previous = ((x, y, hint, window), got)
