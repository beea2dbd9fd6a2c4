"""The speed profile starts where the car does (rcvsim.paths.speed_profile.limit_profile's
start_speed_mps; a run's car starts at rest): the closed-form ramp from the start, the run's
profile starting at MIN_SPEED_MPS, and a car that no longer overshoots the profile's top speed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rcvsim.inputs.scenario import load_scenario
from rcvsim.paths.path import Arc, Clothoid, Straight, build_path
from rcvsim.paths.speed_profile import MIN_SPEED_MPS, SpeedProfileError, limit_profile
from rcvsim.pipeline.session import build_world

LIMITS = {"lateral_accel_max_mps2": 4.0, "accel_max_mps2": 1.5, "decel_max_mps2": 2.0, "gravity_mps2": 9.81}


def _straight_then_arc():
    # 80 m of straight, then an R 20 m arc (its speed sqrt(4 * 20) = 8.94 m/s).
    return build_path([Straight(80.0), Arc(20.0, math.pi / 2), Straight(30.0)], spacing_m=0.1)


def test_without_a_jerk_limit_the_start_is_the_closed_form_ramp():
    # v^2 = v0^2 + 2 a s from v0 = MIN_SPEED_MPS (a start at rest), until the braking curve into
    # the arc; the forward pass integrates v^2 exactly, so to rounding.
    path = _straight_then_arc()
    profile = limit_profile(path, top_speed_mps=15.0, jerk_max_mps3=math.inf, start_speed_mps=0.0, **LIMITS)
    ramp = np.sqrt(MIN_SPEED_MPS ** 2 + 2.0 * LIMITS["accel_max_mps2"] * path.s_m)
    early = path.s_m <= 20.0
    np.testing.assert_allclose(profile.speed_mps[early], ramp[early], rtol=1e-12)
    assert np.all(profile.speed_mps <= ramp + 1e-9)
    # Far from the start the start does not matter: the same as a profile without one.
    free = limit_profile(path, top_speed_mps=15.0, jerk_max_mps3=math.inf, **LIMITS)
    late = path.s_m >= 80.0
    np.testing.assert_allclose(profile.speed_mps[late], free.speed_mps[late], rtol=1e-12)


def test_with_a_jerk_limit_the_start_stays_under_the_ramp():
    path = _straight_then_arc()
    held = limit_profile(path, top_speed_mps=15.0, jerk_max_mps3=1.5, start_speed_mps=0.0, **LIMITS)
    ramp = np.sqrt(MIN_SPEED_MPS ** 2 + 2.0 * LIMITS["accel_max_mps2"] * path.s_m)
    assert held.speed_mps[0] == pytest.approx(MIN_SPEED_MPS)
    assert np.all(held.speed_mps <= ramp + 1e-9)
    # Its slowest speed is the arc's, sqrt(4 m/s^2 x 20 m), not the start's.
    assert held.min_speed_mps == pytest.approx(math.sqrt(4.0 * 20.0), rel=1e-9)
    # The start moving: a car at 6 m/s starts the profile there.
    moving = limit_profile(path, top_speed_mps=15.0, jerk_max_mps3=1.5, start_speed_mps=6.0, **LIMITS)
    assert moving.speed_mps[0] == pytest.approx(6.0)


def test_the_slowest_speed_is_the_profiles_own_past_its_start():
    # A hairpin's V of clothoids under a low jerk; the summary's "slowest" is the profile's own
    # lowest speed (where the jerk limit dips below the cap it is that dip), the start aside.
    path = build_path([Straight(80.0), Clothoid(10.0, 1 / 12.0), Clothoid(10.0, 0.0), Straight(60.0)],
                      spacing_m=0.1)
    free = limit_profile(path, top_speed_mps=15.0, jerk_max_mps3=0.5, **LIMITS)
    held = limit_profile(path, top_speed_mps=15.0, jerk_max_mps3=0.5, start_speed_mps=0.0, **LIMITS)
    assert free.min_speed_mps == float(np.min(free.speed_mps))
    assert held.min_speed_mps == float(np.min(held.speed_mps[path.s_m > 40.0]))
    assert held.min_speed_mps == pytest.approx(free.min_speed_mps, rel=1e-6)


def test_a_start_speed_that_is_not_a_speed_is_refused():
    with pytest.raises(SpeedProfileError, match=r"^speed_profile: the start speed must be a number >= 0, got -1.0$"):
        limit_profile(_straight_then_arc(), top_speed_mps=15.0, jerk_max_mps3=1.5, start_speed_mps=-1.0, **LIMITS)


def test_a_run_starts_its_profile_at_rest_and_the_car_keeps_below_its_top():
    # The downhill u-turn at 16 m/s with the profile, on the bicycle plant: with the profile at
    # the top speed from the start, dynamic-4ws accelerated at its full |ax| (2.45 m/s^2) and, its
    # |dax/dt| held to 0.9 m/s^3, reached 17.9 m/s before the turn (stop 38's friction map).
    scenario = load_scenario("downhill_uturn", overrides=["speed_profile.kind=limit", "speed_mps=16"])
    world = build_world(scenario=scenario, controller="dynamic-4ws", plant="bicycle")
    profile = world.speed_profile
    assert profile.speed_mps[0] == pytest.approx(MIN_SPEED_MPS)
    assert profile.min_speed_mps > 5.0        # the turn's speed, not the start's
    metrics = world.run(seed=None).metrics
    assert metrics["status"] == "completed"
    # The car keeps to within 0.3 m/s of the profile's highest speed (14.0 m/s here).
    assert metrics["max_vx_mps"] <= float(np.max(profile.speed_mps)) + 0.3
