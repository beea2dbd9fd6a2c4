"""Pure pursuit and Stanley: geometry, limits, and that they drive through the same runner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.baselines import BaselineConfig, GeometricController
from mpc.controller import ConfigError
from mpc.reference import ReferencePath
from mpc.types import VehicleState
from rcvsim.cli import main
from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import simulate
from rcvsim.util.config import ScenarioError


def _straight(length_m: float = 200.0, spacing_m: float = 0.05) -> ReferencePath:
    x = np.arange(0.0, length_m, spacing_m)
    return ReferencePath.from_points(np.c_[x, np.zeros_like(x)], spacing_m=spacing_m)


def _circle(radius_m: float, spacing_m: float = 0.05) -> ReferencePath:
    angle = np.arange(0.0, 2.0 * math.pi, spacing_m / radius_m)
    return ReferencePath.from_points(np.c_[radius_m * np.sin(angle), radius_m * (1.0 - np.cos(angle))],
                                     spacing_m=spacing_m)


@pytest.mark.parametrize("name", ["pure-pursuit", "stanley"])
def test_left_of_the_path_steers_right(params, name):
    config = BaselineConfig(steer_rate_max_radps=1e3)       # no rate limit: the raw law
    ctrl = GeometricController(name=name, params=params, config=config, path=_straight(), speed_mps=10.0)
    step = ctrl.step(VehicleState(x_m=20.0, y_m=1.0, yaw_rad=0.0, vx_mps=10.0), time_s=0.0)
    assert step.command.steer_front_rad < 0.0
    assert step.command.steer_rear_rad == 0.0


def test_pure_pursuit_on_its_circle_steers_the_kinematic_angle(params):
    """A rear axle on a circle of radius R aiming at a point on the same circle needs
    delta = atan(L / R) exactly (the look-ahead chord subtends the arc the bicycle drives)."""
    radius = 40.0
    config = BaselineConfig(steer_rate_max_radps=1e3, lookahead_min_m=6.0, lookahead_time_s=0.1)
    ctrl = GeometricController(name="pure-pursuit", params=params, config=config, path=_circle(radius),
                               speed_mps=5.0)
    # CoG placed so that the rear axle lies on the circle, tangent to it (heading along the path).
    angle = 0.5
    rear = np.array([radius * math.sin(angle), radius * (1.0 - math.cos(angle))])
    cog = rear + params.lr_m * np.array([math.cos(angle), math.sin(angle)])
    # The cursor finds the closest path point to the CoG; aim from the rear axle.
    step = ctrl.step(VehicleState(x_m=cog[0], y_m=cog[1], yaw_rad=angle, vx_mps=5.0), time_s=0.0)
    assert step.command.steer_front_rad == pytest.approx(math.atan(params.wheelbase_m / radius), rel=0.05)


@pytest.mark.parametrize("name", ["pure-pursuit", "stanley"])
def test_commands_respect_the_limits(params, name):
    config = BaselineConfig()
    ctrl = GeometricController(name=name, params=params, config=config, path=_straight(), speed_mps=14.0)
    previous = np.zeros(2)
    for k in range(50):
        step = ctrl.step(VehicleState(x_m=float(k), y_m=5.0 * (-1) ** k, yaw_rad=0.5 * (-1) ** k, vx_mps=1.0),
                         time_s=k * config.ts_s)
        u = np.array([step.command.ax_mps2, step.command.steer_front_rad])
        assert abs(u[0]) <= config.ax_max_mps2 + 1e-12 and abs(u[1]) <= config.steer_max_rad + 1e-12
        assert abs(u[0] - previous[0]) <= config.ax_rate_max_mps3 * config.ts_s + 1e-12
        assert abs(u[1] - previous[1]) <= config.steer_rate_max_radps * config.ts_s + 1e-12
        previous = u


@pytest.mark.parametrize("name", ["pure-pursuit", "stanley"])
def test_baselines_follow_the_s_turn_on_the_bicycle_plant(name):
    scenario = load_scenario("sturn")
    result = simulate(scenario=scenario, controller=name, plant="bicycle")
    assert result.status == "completed"
    assert result.metrics["max_deviation_m"] < 0.5
    assert result.metrics["qp_failures"] == 0


def test_baseline_tuning_comes_from_the_scenario():
    scenario = load_scenario("sturn", overrides=["baselines.lookahead_min_m=7.5"])
    assert scenario.controller_config("pure-pursuit").lookahead_min_m == 7.5
    assert scenario.controller_config("stanley").ts_s == 0.03
    with pytest.raises(ScenarioError) as err:
        load_scenario("sturn", overrides=["baselines.lookahead=3"])
    assert str(err.value) == ("--set baselines.lookahead=3: baselines.lookahead: unknown key; accepted: "
                              "lookahead_time_s, lookahead_min_m, stanley_gain, stanley_softening_mps, speed_gain_1ps, "
                              "steer_rate_max_radps")
    with pytest.raises(ScenarioError) as err:
        load_scenario("sturn", overrides=["baselines.stanley_gain=0"])
    assert str(err.value) == "--set baselines.stanley_gain=0: baselines.stanley_gain: must be > 0, got 0"


def test_bad_baseline_config_names_the_field():
    with pytest.raises(ConfigError) as err:
        BaselineConfig(lookahead_time_s=-1.0)
    assert str(err.value) == "controller.lookahead_time_s: must be a positive number, got -1.0"


def test_cli_runs_a_baseline(tmp_path):
    assert main(["run", "sturn", "--plant", "bicycle", "--controller", "stanley", "--quiet",
                 "--set", "duration_s=2", "--out", str(tmp_path / "run")]) == 0
    assert (tmp_path / "run" / "metrics.json").is_file()
