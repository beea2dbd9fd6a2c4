"""The speed profile's jerk limit (rcvsim.paths.jerk_limit): bounds held, the analytic braking
distance, the unlimited profile as the limit of a large jerk, and the default from the
driving controller's |dax/dt| limit."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rcvsim.cli import main
from rcvsim.inputs.scenario import load_scenario
from rcvsim.paths.jerk_limit import GRID_STEP_M, _grid
from rcvsim.paths.path import Arc, Straight, build_path
from rcvsim.paths.path_csv import load_path_csv
from rcvsim.paths.speed_profile import JERK_SHARE, SpeedProfileError, limit_profile
from rcvsim.paths.track_generator import TrackSpec, write_track
from rcvsim.pipeline.session import build_world
from rcvsim.util.config import ScenarioError

LIMITS = {"lateral_accel_max_mps2": 4.0, "accel_max_mps2": 1.5, "decel_max_mps2": 2.0, "gravity_mps2": 9.81}


def _sbend(spacing_m: float):
    # Two R 20 m arcs turning opposite ways, 12 m apart: the unlimited profile speeds up between
    # them and brakes at once, the swing a rate-limited controller cannot follow.
    return build_path([Straight(60.0), Arc(20.0, math.pi / 2), Straight(12.0), Arc(20.0, -math.pi / 2),
                       Straight(60.0)], spacing_m=spacing_m)


def _rates_on_grid(path, speed_mps):
    """(a per cell, |da/dt| per inner node) on the solver's nodes: a = (v[k+1]^2 - v[k]^2) / (2 h),
    dt = the mean of the two cells' h / v at the node between them."""
    nodes = _grid(path.s_m)
    h = np.diff(path.s_m[nodes])
    v = speed_mps[nodes]
    accel = np.diff(v ** 2) / (2.0 * h)
    return accel, np.abs(np.diff(accel)) / (0.5 * (h[1:] + h[:-1]) / v[1:-1])


def test_jerk_limit_holds_every_bound_of_the_unlimited_profile_and_its_own():
    path = _sbend(0.5)
    free = limit_profile(path, top_speed_mps=15.0, jerk_max_mps3=math.inf, **LIMITS)
    held = limit_profile(path, top_speed_mps=15.0, jerk_max_mps3=1.5, **LIMITS)
    assert np.all(held.speed_mps <= free.speed_mps + 1e-9)
    # The unlimited profile's swing between the bends is far above the limit; the new one holds
    # it to the LP's feasibility tolerance (HiGHS: 1e-7 on b, over cells of h = 0.5 m).
    assert np.max(_rates_on_grid(path, free.speed_mps)[1]) > 10.0
    accel, jerk = _rates_on_grid(path, held.speed_mps)
    assert np.max(jerk) <= 1.5 + 1e-5
    assert np.min(accel) >= -2.0 - 1e-6 and np.max(accel) <= 1.5 + 1e-6
    # Mid-arc the tyre limit still sets the speed: sqrt(4 * 20) m/s.
    mid_arc = np.argmin(np.abs(path.s_m - (60.0 + 10.0 * math.pi)))
    assert held.speed_mps[mid_arc] == pytest.approx(math.sqrt(80.0), rel=1e-6)
    assert held.jerk_max_mps3 == 1.5 and free.jerk_max_mps3 == math.inf


def test_braking_into_an_arc_starts_where_the_jerk_limited_stop_needs():
    # From 15 m/s to the arc's sqrt(80) m/s at 2 m/s² with the decel ramped on and off at
    # j = 1.5 m/s³ (ramps of tau = d / j): the braking distance in closed form.
    v0, v1, d, j = 15.0, math.sqrt(80.0), 2.0, 1.5
    tau = d / j
    hold = (v0 - v1) / d - tau
    va, vb = v0 - d * tau / 2.0, v1 + d * tau / 2.0
    distance = (v0 * tau - j * tau ** 3 / 6.0) + (va * hold - d * hold ** 2 / 2.0) + (vb * tau - d * tau ** 2 / 2.0
                                                                                      + j * tau ** 3 / 6.0)
    path = build_path([Straight(120.0), Arc(20.0, math.pi), Straight(60.0)], spacing_m=0.1)
    held = limit_profile(path, top_speed_mps=v0, jerk_max_mps3=j, **LIMITS)
    start = path.s_m[np.argmax(held.speed_mps < v0 - 1e-6)]
    reached = path.s_m[np.argmax(held.speed_mps < v1 + 1e-3)]
    # The arc's curvature is felt 2 m early (CURVATURE_WINDOW_M). The solver's nodes are
    # GRID_STEP_M apart, which places either end within a step; it takes dt at the unlimited
    # profile's speed, an upper bound of its own, so its ramps can only be longer (5 % allowed).
    assert reached == pytest.approx(120.0 - 2.0, abs=GRID_STEP_M)
    assert distance - 2.0 * GRID_STEP_M <= reached - start <= 1.05 * distance
    # ... and it reaches the arc's speed without braking below it.
    assert np.min(held.speed_mps) == pytest.approx(v1, rel=1e-9)


def test_a_large_jerk_gives_the_unlimited_profile():
    path = _sbend(0.1)
    free = limit_profile(path, top_speed_mps=15.0, jerk_max_mps3=math.inf, **LIMITS)
    large = limit_profile(path, top_speed_mps=15.0, jerk_max_mps3=1e6, **LIMITS)
    # Each node's cap is the lowest over the cells either side of it, so where the unlimited
    # profile ramps the result may sit one grid step's worth of slope below it.
    slope = np.max(np.abs(np.gradient(free.speed_mps, path.s_m)))
    assert np.max(np.abs(large.speed_mps - free.speed_mps)) <= 1.05 * slope * GRID_STEP_M
    assert np.max(np.abs(large.speed_mps - free.speed_mps)) > 0.0


def test_a_jerk_that_is_not_positive_is_refused():
    with pytest.raises(SpeedProfileError, match=r"^speed_profile.jerk_max_mps3: must be a positive number, got 0.0$"):
        limit_profile(_sbend(0.5), top_speed_mps=15.0, jerk_max_mps3=0.0, **LIMITS)


def _profile(controller, overrides=()):
    """(scenario, the speed profile build_world gives `controller` on sturn with kind limit)."""
    scenario = load_scenario("sturn", overrides=["speed_profile.kind=limit", *overrides])
    world = build_world(scenario=scenario, controller=controller, plant="bicycle")
    world.close()
    return scenario, world.speed_profile


def test_the_default_jerk_is_a_share_of_the_driving_controllers_ax_rate_limit():
    scenario, mpc = _profile("dynamic-4ws", ["controllers.dynamic-4ws.ax_rate_max_mps3=2.0"])
    assert mpc.jerk_max_mps3 == pytest.approx(JERK_SHARE * 2.0)
    # The baselines and plug-ins share the mpc: section's limit.
    scenario, baseline = _profile("pure-pursuit")
    assert baseline.jerk_max_mps3 == pytest.approx(JERK_SHARE * scenario.baselines.ax_rate_max_mps3)
    _, stated = _profile("dynamic-4ws", ["speed_profile.jerk_max_mps3=0.7"])
    assert stated.jerk_max_mps3 == 0.7


def test_a_stated_jerk_is_checked_where_it_is_read():
    with pytest.raises(ScenarioError, match=r"speed_profile.jerk_max_mps3"):
        load_scenario("sturn", overrides=["speed_profile.kind=limit", "speed_profile.jerk_max_mps3=-1"])
    with pytest.raises(ScenarioError, match=r"speed_profile.jerk_max_mps3: only used with kind: limit"):
        load_scenario("sturn", overrides=["speed_profile.jerk_max_mps3=1"])


def test_the_run_summary_and_metrics_name_the_profiles_jerk(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", "sturn", "--plant", "bicycle", "--set", "speed_profile.kind=limit", "--set", "duration_s=2",
                 "--set", "speed_profile.jerk_max_mps3=0.8", "--out", str(out)]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.strip().startswith("speed profile"))
    assert ", jerk ≤ 0.80 m/s³: " in line
    assert json.loads((out / "metrics.json").read_text())["profile_jerk_max_mps3"] == 0.8


def test_the_bounds_hold_on_a_recorded_road_with_its_fitted_curvature(tmp_path):
    # A noisy logger's road (not the clean arcs above): the fitted curvature ripples, so the cap
    # has many small valleys. On the solver's nodes the acceleration and its rate keep the
    # limits (to HiGHS's 1e-7 feasibility on b, over 0.5 m cells), and nothing exceeds the cap.
    spec = TrackSpec(shape="random", seed=7, radius_m=12.0, sample_spacing_m=0.5, noise_m=0.05, fmt="xy",
                     noise_stated=False, jitter=0.2)
    csv_path = write_track(spec, tmp_path / "road.csv")
    path = load_path_csv(csv_path, columns="xy", spacing_m=0.05)
    free = limit_profile(path, top_speed_mps=12.0, jerk_max_mps3=math.inf, **LIMITS)
    held = limit_profile(path, top_speed_mps=12.0, jerk_max_mps3=1.5, **LIMITS)
    assert np.all(held.speed_mps <= free.speed_mps + 1e-9)
    accel, jerk = _rates_on_grid(path, held.speed_mps)
    assert np.min(accel) >= -2.0 - 1e-5 and np.max(accel) <= 1.5 + 1e-5
    assert np.max(jerk) <= 1.5 + 1e-4
    assert np.min(held.speed_mps) >= 1.0 - 1e-9
