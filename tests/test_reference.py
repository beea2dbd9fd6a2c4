"""Reference generation (mpc.reference, thesis §4.1.4 with the atan2/unwrap correction)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.reference import ReferenceGenerator, ReferencePath, ReferencePathError
from mpc.types import VehicleState

TS_S = 0.03
SPACING_M = 0.01
WHEELBASE_M = 2.0


def _circle(radius_m: float, laps: float, *, spacing_m: float = SPACING_M) -> ReferencePath:
    """Counter-clockwise circle centred at the origin, starting at (0, -R) heading +X."""
    n = int(round(laps * 2 * math.pi * radius_m / spacing_m))
    theta = -math.pi / 2 + np.arange(n + 1) * spacing_m / radius_m
    points = radius_m * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    return ReferencePath.from_points(points, spacing_m=spacing_m)


def _wrap(angle: float) -> float:
    """Into (-pi, pi]."""
    wrapped = math.remainder(angle, 2 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


@pytest.mark.parametrize("step", ["thesis", "interpolated"])
@pytest.mark.parametrize("differences", ["horizon", "path"])
@pytest.mark.parametrize("measured_heading", ["wrapped", "unwrapped"])
@pytest.mark.parametrize("dynamic", [False, True])
def test_heading_references_stay_continuous_through_two_laps(measured_heading, dynamic, differences, step):
    radius, speed = 20.0, 10.0
    path = _circle(radius, 2.0)
    gen = ReferenceGenerator(path, wheelbase_m=WHEELBASE_M, ts_s=TS_S, horizon=24, speed_mps=speed,
                             dynamic=dynamic, four_wheel_steering=False, differences=differences, step=step)
    yaw_offset = 0.05      # the vehicle points 0.05 rad left of the tangent
    s_m, lap_length = 0.0, 2 * math.pi * radius
    steps = 0
    while s_m < 2 * lap_length - 10.0:
        theta = -math.pi / 2 + s_m / radius
        tangent = theta + math.pi / 2          # unwrapped: grows past 2 pi on the second lap
        yaw = tangent + yaw_offset
        if measured_heading == "wrapped":
            yaw = _wrap(yaw)
        state = VehicleState(x_m=radius * math.cos(theta), y_m=radius * math.sin(theta), yaw_rad=yaw,
                             vx_mps=speed)
        ref = gen.generate(state)
        heading = ref.states[:, 1]
        # Steps over the horizon are zeta (thesis) or vx Ts / spacing (interpolated) points of
        # spacing / R each: no 2 pi jumps anywhere.
        expected_step = ref.step_points * SPACING_M / radius
        jumps = np.abs(np.diff(heading))
        assert np.max(jumps) <= expected_step + 1e-9, (s_m, np.max(jumps))
        # The heading error the MPC sees is the true small one, never off by 2 pi.
        error = yaw - heading[0]
        assert -math.pi < error <= math.pi
        # "horizon": the chord to the next selected point leads the tangent by half a step.
        lead = expected_step / 2.0 if differences == "horizon" else 0.0
        assert error == pytest.approx(yaw_offset - lead, abs=SPACING_M / radius + 1e-9)
        # The closest point follows the vehicle around both laps.
        assert ref.closest_index == pytest.approx(s_m / SPACING_M, abs=1.0)
        s_m += speed * TS_S
        steps += 1
    assert steps > 800   # two laps at 0.3 m per step


@pytest.mark.parametrize("step", ["thesis", "interpolated"])
@pytest.mark.parametrize("differences", ["horizon", "path"])
def test_yaw_rate_and_steering_references_on_an_arc(differences, step):
    """Eq 4.4 r_ref = v / R, eq 4.5 delta_ref = atan(L / R); counter-phase eq 4.6 atan(L / 2R)."""
    radius, speed = 25.0, 8.0
    path = _circle(radius, 0.5)
    # 1 m into the arc: before the first point the path goes on straight, and the interpolated
    # tangent is the first segment's up to its middle (half a spacing).
    theta = 1.0 / radius
    state = VehicleState(x_m=radius * math.sin(theta), y_m=-radius * math.cos(theta), yaw_rad=theta, vx_mps=speed)
    dyn = ReferenceGenerator(path, wheelbase_m=WHEELBASE_M, ts_s=TS_S, horizon=10, speed_mps=speed,
                             dynamic=True, four_wheel_steering=False, differences=differences, step=step)
    ref = dyn.generate(state)
    assert ref.states.shape == (11, 6) and ref.inputs.shape == (10, 2)
    np.testing.assert_allclose(ref.states[:, 0], speed)                       # vx ref
    np.testing.assert_allclose(ref.states[:, 4], 0.0)                         # vy ref
    np.testing.assert_allclose(ref.states[:, 5], speed / radius, rtol=1e-6)   # eq 4.4
    np.testing.assert_allclose(ref.inputs[:, 0], 0.0)                         # ax ref
    np.testing.assert_allclose(ref.inputs[:, 1], math.atan(WHEELBASE_M / radius), rtol=1e-6)
    counter = ReferenceGenerator(path, wheelbase_m=WHEELBASE_M, ts_s=TS_S, horizon=10, speed_mps=speed,
                                 dynamic=False, four_wheel_steering=True, rear_steer_reference="counter_phase",
                                 differences=differences, step=step)
    cref = counter.generate(state)
    assert cref.states.shape == (11, 4) and cref.inputs.shape == (10, 3)
    np.testing.assert_allclose(cref.inputs[:, 1], math.atan(WHEELBASE_M / (2 * radius)), rtol=1e-6)
    np.testing.assert_allclose(cref.inputs[:, 2], -cref.inputs[:, 1])
    zero = ReferenceGenerator(path, wheelbase_m=WHEELBASE_M, ts_s=TS_S, horizon=10, speed_mps=speed,
                              dynamic=False, four_wheel_steering=True, differences=differences,
                              step=step).generate(state)
    np.testing.assert_allclose(zero.inputs[:, 2], 0.0)


def _step_curvature_path(radius_m: float) -> ReferencePath:
    """A 20 m straight along +X, then a left arc of radius_m (a curvature step at x = 20 m)."""
    straight = np.arange(0.0, 20.0, SPACING_M)
    theta = np.arange(0.0, 0.5 * math.pi, SPACING_M / radius_m)
    arc = np.stack([20.0 + radius_m * np.sin(theta), radius_m * (1.0 - np.cos(theta))], axis=-1)
    points = np.vstack([np.stack([straight, 0.0 * straight], axis=-1), arc])
    return ReferencePath.from_points(points, spacing_m=SPACING_M)


@pytest.mark.parametrize("start_x_m", [16.0, 16.17, 16.35])
def test_horizon_differences_turn_a_curvature_step_into_a_two_sample_ramp(start_x_m):
    """Eq 4.3-4.6 on the selected points: the steering reference ramps over the two samples
    around the step, by how far into each step's chords the arc reaches; "path" steps at the
    first selected point past the curve start."""
    radius, speed = 20.0, 10.0
    path = _step_curvature_path(radius)
    state = VehicleState(x_m=start_x_m, y_m=0.0, yaw_rad=0.0, vx_mps=speed)
    full = math.atan(WHEELBASE_M / radius)
    refs = {}
    for differences in ("horizon", "path"):
        gen = ReferenceGenerator(path, wheelbase_m=WHEELBASE_M, ts_s=TS_S, horizon=24, speed_mps=speed,
                                 dynamic=True, four_wheel_steering=False, differences=differences, step="thesis")
        refs[differences] = gen.generate(state)
    ref = refs["horizon"]
    zeta_m = ref.zeta * SPACING_M
    s_points = ref.indices[:-1] * SPACING_M - 20.0        # along-path distance past the step
    # Chord i spans [s_i, s_i + h] (h = zeta spacing) and points along the mean tangent over it,
    # so the heading change between chords i and i+1 divided by h is the curvature step
    # smoothed by a triangle 2h wide: 0 up to s_i = -2h, x^2/2 and 1 - (2 - x)^2/2 on the way
    # (x = (s_i + 2h) / h), full from s_i = 0 on.
    x = np.clip((s_points + 2.0 * zeta_m) / zeta_m, 0.0, 2.0)
    fraction = np.where(x <= 1.0, x ** 2 / 2.0, 1.0 - (2.0 - x) ** 2 / 2.0)
    assert np.any((fraction > 0.05) & (fraction < 0.95))     # the horizon does sample the ramp
    np.testing.assert_allclose(np.tan(ref.inputs[:, 1]) / math.tan(full), fraction, atol=0.01)
    np.testing.assert_allclose(ref.states[:-1, 5], speed * np.tan(ref.inputs[:, 1]) / WHEELBASE_M, rtol=1e-9)
    step = refs["path"].inputs[:, 1]
    np.testing.assert_allclose(step, np.where(s_points >= 0.0, full, 0.0), atol=1e-6)


def test_unknown_differences_is_rejected():
    path = ReferencePath.from_points(np.array([[0.0, 0.0], [1.0, 0.0]]), spacing_m=1.0)
    with pytest.raises(ReferencePathError, match=r"^differences: unknown 'centre'; accepted: horizon, path$"):
        ReferenceGenerator(path, wheelbase_m=2.0, ts_s=0.03, horizon=5, speed_mps=1.0, dynamic=False,
                           four_wheel_steering=False, differences="centre")


def test_point_skipping_zeta():
    """Eq 4.7: zeta = ceil(vx Ts / spacing), clamped to >= 1 at standstill; indices clamp at the end."""
    x = np.arange(0.0, 10.0 + SPACING_M / 2, SPACING_M)
    path = ReferencePath.from_points(np.stack([x, 0 * x], axis=-1), spacing_m=SPACING_M)
    gen = ReferenceGenerator(path, wheelbase_m=WHEELBASE_M, ts_s=TS_S, horizon=24, speed_mps=5.0,
                             dynamic=False, four_wheel_steering=False, step="thesis")
    still = gen.generate(VehicleState(x_m=1.0, y_m=0.0, yaw_rad=0.0, vx_mps=0.0))
    assert still.zeta == 1
    np.testing.assert_array_equal(np.diff(still.indices), 1)
    gen.reset()
    moving = gen.generate(VehicleState(x_m=1.0, y_m=0.0, yaw_rad=0.0, vx_mps=5.0))
    assert moving.zeta == 15                    # 5 m/s * 0.03 s / 0.01 m
    assert moving.indices[0] == 100
    np.testing.assert_array_equal(np.diff(moving.indices), moving.zeta)
    gen.reset()
    near_end = gen.generate(VehicleState(x_m=9.9, y_m=0.0, yaw_rad=0.0, vx_mps=5.0))
    assert near_end.indices[-1] == len(path) - 1
    assert np.all(np.diff(near_end.indices) >= 0)
    np.testing.assert_allclose(near_end.inputs[:, 1], 0.0)   # straight on beyond the end


def test_windowed_search_matches_brute_force_on_a_long_path(rng):
    """A 100k-point winding path: the windowed closest point equals a full scan at every step."""
    s = np.arange(100_001) * SPACING_M
    points = np.stack([s, 5.0 * np.sin(s / 30.0)], axis=-1)
    path = ReferencePath.from_points(points, spacing_m=SPACING_M)
    gen = ReferenceGenerator(path, wheelbase_m=WHEELBASE_M, ts_s=TS_S, horizon=24, speed_mps=14.0,
                             dynamic=True, four_wheel_steering=True)
    position = 0.0
    while position < s[-1] - 20.0:
        i = int(position / SPACING_M)
        x, y = points[i] + rng.normal(0.0, 0.3, 2)
        found = gen.closest_index(float(x), float(y))
        # The true closest point lies within ~1 m of point i (0.3 m noise, gentle curve), so a
        # +-30 m slice is a full scan for this query at 1/30 of the cost.
        lo, hi = max(i - 3000, 0), i + 3000
        d2 = np.sum((points[lo:hi] - [x, y]) ** 2, axis=1)
        assert lo <= found < hi
        assert np.sum((points[found] - [x, y]) ** 2) == pytest.approx(float(np.min(d2)), abs=1e-12)
        position += rng.uniform(0.0, 2.0)   # up to 2 m per step (67 m/s at Ts 0.03 s)


def test_bad_paths_are_rejected():
    with pytest.raises(ReferencePathError, match=r"^points_xy: expected shape \(N >= 2, 2\), got \(1, 2\)$"):
        ReferencePath.from_points(np.zeros((1, 2)), spacing_m=0.01)
    with pytest.raises(ReferencePathError, match=r"^points_xy: contains NaN or infinite values$"):
        ReferencePath.from_points(np.array([[0.0, 0.0], [np.nan, 1.0]]), spacing_m=0.01)
    with pytest.raises(ReferencePathError, match=r"^spacing_m: must be positive, got 0\.0$"):
        ReferencePath.from_points(np.array([[0.0, 0.0], [1.0, 0.0]]), spacing_m=0.0)
    path = ReferencePath.from_points(np.array([[0.0, 0.0], [1.0, 0.0]]), spacing_m=1.0)
    with pytest.raises(ReferencePathError,
                       match=r"^rear_steer_reference: unknown 'in_phase'; accepted: zero, counter_phase$"):
        ReferenceGenerator(path, wheelbase_m=2.0, ts_s=0.03, horizon=5, speed_mps=1.0, dynamic=False,
                           four_wheel_steering=True, rear_steer_reference="in_phase")
