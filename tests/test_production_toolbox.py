"""The production toolbox of the MPCs (issue 22 item 5, docs/production_toolbox.md): each an
MpcConfig / scenario `mpc:` option, off by default, and what it does."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.controller import ConfigError, MpcConfig, MpcController
from mpc.reference import ReferencePath
from mpc.types import VehicleState
from rcvsim.api import load_scenario as load_scenario_mapping
from rcvsim.inputs.scenario import ScenarioError, load_scenario
from rcvsim.pipeline.session import simulate

Q_DYN, R_2WS = (1, 100, 100, 100, 10, 0.1), (1, 1)


def _straight(length_m: float = 100.0, spacing_m: float = 0.05) -> ReferencePath:
    x = np.arange(0.0, length_m + spacing_m / 2, spacing_m)
    return ReferencePath.from_points(np.stack([x, np.zeros_like(x)], axis=-1), spacing_m=spacing_m)


def _controller(params, **options) -> MpcController:
    config = MpcConfig(q=Q_DYN, r=R_2WS, solver="daqp", **options)
    return MpcController(model="dynamic", steering="2ws", params=params, config=config, path=_straight(),
                         speed_mps=5.0)


def test_every_option_is_off_by_default():
    config = MpcConfig(q=Q_DYN, r=R_2WS)
    assert (config.command_filter_hz, config.stop_hold_speed_mps, config.safety_cutoff_m, config.steer_rate_by_speed,
            config.steer_rate_by_curvature, config.steer_offset_time_constant_s) == (None,) * 6
    scenario = load_scenario("sturn")
    assert all(getattr(scenario.controller_config(n), key) is None
               for n in scenario.controllers for key in ("command_filter_hz", "stop_hold_speed_mps", "safety_cutoff_m"))


@pytest.mark.parametrize("field,value,message", [
    ("command_filter_hz", 0.0, "controller.command_filter_hz: must be a positive number or null (off), got 0.0"),
    ("stop_hold_speed_mps", -1.0, "controller.stop_hold_speed_mps: must be a positive number or null (off), got -1.0"),
    ("safety_cutoff_m", math.inf, "controller.safety_cutoff_m: must be a positive number or null (off), got inf"),
    ("command_filter_hz", 20.0, "controller.command_filter_hz: must be at most the Nyquist rate 1 / (2 ts_s) = "
                                "16.6667 Hz, got 20.0"),
])
def test_bad_options_fail_with_exact_message(field, value, message):
    with pytest.raises(ConfigError) as info:
        MpcConfig(q=Q_DYN, r=R_2WS, **{field: value})
    assert str(info.value) == message


@pytest.mark.parametrize("override,message", [
    ("mpc.safety_cutoff_m=-1", "--set mpc.safety_cutoff_m=-1: mpc.safety_cutoff_m: must be > 0, got -1"),
    ("mpc.steer_offset_time_constant_s=0",
     "--set mpc.steer_offset_time_constant_s=0: mpc.steer_offset_time_constant_s: must be > 0, got 0"),
    ("mpc.command_filter_hz=40", "--set mpc.command_filter_hz=40: mpc.command_filter_hz: must be at most the "
                                 "Nyquist rate 1 / (2 ts_s) = 16.6667 Hz, got 40"),
])
def test_bad_scenario_options_fail_with_exact_message(override, message):
    with pytest.raises(ScenarioError) as info:
        load_scenario("sturn", overrides=[override])
    assert str(info.value) == message


def test_the_bicycle_plants_steering_offset_is_validated():
    from rcvsim.plants.options import plant_kwargs

    with pytest.raises(ScenarioError) as info:
        plant_kwargs("bicycle", {"steer_offset_rad": 0.1}, where="plant.bicycle")
    assert str(info.value) == "plant.bicycle.steer_offset_rad: must be <= 0.05, got 0.1"


def test_stop_state_holds_the_steering_while_the_car_is_at_rest(params):
    """At rest 0.5 m left of the path: the plain MPC steers at once (at its rate limit); with
    stop_hold_speed_mps the steering stays where it was until the car moves, ax is the QP's."""
    at_rest = VehicleState(x_m=5.0, y_m=0.5, yaw_rad=0.0, vx_mps=0.0)
    rolling = VehicleState(x_m=5.0, y_m=0.5, yaw_rad=0.0, vx_mps=1.0)
    plain, held = _controller(params), _controller(params, stop_hold_speed_mps=0.5)
    plain_steps = [plain.step(at_rest, time_s=0.03 * k) for k in range(10)]
    held_steps = [held.step(at_rest, time_s=0.03 * k) for k in range(10)]
    assert max(abs(s.command.steer_front_rad) for s in plain_steps) > 0.05
    assert all(s.command.steer_front_rad == 0.0 for s in held_steps)
    assert held_steps[-1].command.ax_mps2 > 0.0          # it still drives off
    assert abs(held.step(rolling, time_s=0.3).command.steer_front_rad) > 0.0


def test_safety_cutoff_stops_the_car_on_a_large_error():
    """Started 1.5 m off the s-turn: with safety_cutoff_m 1.0 the MPC gives up at once and the run
    ends controller_failed at rest, saying why; without it the MPC captures the path."""
    def run(*extra):
        scenario = load_scenario("sturn", overrides=["start.lateral_offset_m=1.5", "duration_s=8", *extra])
        return simulate(scenario=scenario, controller="dynamic-2ws", plant="bicycle").metrics

    cut = run("mpc.safety_cutoff_m=1.0")
    assert cut["status"] == "controller_failed"
    assert "1.50 m from the reference at t = 0.00 s, over safety_cutoff_m 1 m" in cut["status_reason"]
    assert run()["status"] == "timeout"          # still driving, captured, when the 8 s are up


def test_command_filter_smooths_the_steering_on_noisy_measurements():
    """sturn_noisy (Table 4.1 noise, seed of the file) on the bicycle plant, dynamic-4ws: an 8 Hz
    low-pass on the steering commands. Measured rms δ̇f 0.117 -> 0.092 rad/s, max ε 0.277 ->
    0.304 m. (3 or 5 Hz leave the road: the filter's lag is not in the prediction.)"""
    def run(*extra):
        scenario = load_scenario("sturn_noisy", overrides=list(extra))
        result = simulate(scenario=scenario, controller="dynamic-4ws", plant="bicycle")
        steer = result.trace.column("cmd_steer_front_rad")
        return result.metrics, float(np.sqrt(np.mean((np.diff(steer) / 0.03) ** 2)))

    (plain, plain_rate), (filtered, filtered_rate) = run(), run("mpc.command_filter_hz=8")
    assert plain["status"] == filtered["status"] == "completed"
    assert filtered_rate < 0.85 * plain_rate
    assert filtered["max_deviation_m"] < 1.3 * plain["max_deviation_m"]


def _first_steer_rate_radps(ctrl: MpcController, state: VehicleState) -> float:
    return abs(ctrl.step(state, time_s=0.0).command.steer_front_rad) / ctrl.config.ts_s


def test_steer_rate_limit_scheduled_by_speed(params):
    """1 m left of a straight the MPC steers at its rate limit at once: 0.8 rad/s unscheduled;
    with [[0, 0.8], [10, 0.1]] 0.45 rad/s at 5 m/s and 0.1 rad/s from 10 m/s on (held)."""
    table = ((0.0, 0.8), (10.0, 0.1))
    for vx, expected in ((5.0, 0.45), (10.0, 0.1), (20.0, 0.1)):
        state = VehicleState(x_m=5.0, y_m=1.0, yaw_rad=0.0, vx_mps=vx)
        assert _first_steer_rate_radps(_controller(params), state) == pytest.approx(0.8, rel=1e-9)
        scheduled = _controller(params, steer_rate_by_speed=table)
        assert _first_steer_rate_radps(scheduled, state) == pytest.approx(expected, rel=1e-9)


def test_steer_rate_limit_scheduled_by_curvature(params):
    """[[0, 0.1], [0.05, 0.8]]: on a straight 0.1 rad/s; where the horizon reaches an R 20 m arc
    (0.05 1/m) the full 0.8 rad/s."""
    straight = np.arange(0.0, 30.0, 0.05)
    theta = np.arange(0.0, 1.5, 0.05 / 20.0)
    arc = np.stack([30.0 + 20.0 * np.sin(theta), 20.0 * (1.0 - np.cos(theta))], axis=-1)
    path = ReferencePath.from_points(np.vstack([np.stack([straight, 0 * straight], axis=-1), arc]), spacing_m=0.05)
    config = MpcConfig(q=Q_DYN, r=R_2WS, solver="daqp", steer_rate_by_curvature=((0.0, 0.1), (0.05, 0.8)))

    def rate(x_m: float) -> float:
        ctrl = MpcController(model="dynamic", steering="2ws", params=params, config=config, path=path, speed_mps=5.0)
        return _first_steer_rate_radps(ctrl, VehicleState(x_m=x_m, y_m=1.0, yaw_rad=0.0, vx_mps=5.0))

    assert rate(5.0) == pytest.approx(0.1, rel=1e-9)        # the horizon (3.6 m) sees no curve
    assert rate(28.0) == pytest.approx(0.8, rel=1e-6)       # it reaches into the arc


@pytest.mark.parametrize("table,message", [
    ([[0, 0.8], [0, 0.5]], "controller.steer_rate_by_speed: expected a list of [speed_mps, rate_radps] pairs, "
                           "speed_mps >= 0 increasing, rates > 0, got [[0, 0.8], [0, 0.5]]"),
    ([[0, -0.8]], "controller.steer_rate_by_speed: expected a list of [speed_mps, rate_radps] pairs, "
                  "speed_mps >= 0 increasing, rates > 0, got [[0, -0.8]]"),
])
def test_bad_rate_tables_fail_with_exact_message(table, message):
    with pytest.raises(ConfigError) as info:
        MpcConfig(q=Q_DYN, r=R_2WS, steer_rate_by_speed=table)
    assert str(info.value) == message


def test_a_bad_rate_table_in_a_scenario_names_its_key():
    with pytest.raises(ScenarioError) as info:
        load_scenario("sturn", overrides=["mpc.steer_rate_by_curvature=[[0.1, 0.5], [0.05, 0.8]]"])
    assert str(info.value) == ("--set mpc.steer_rate_by_curvature=[[0.1, 0.5], [0.05, 0.8]]: "
                               "mpc.steer_rate_by_curvature: expected a list of [curvature_1pm, rate_radps] pairs, "
                               "curvature_1pm >= 0 increasing, rates > 0, got [[0.1, 0.5], [0.05, 0.8]]")
    config = load_scenario("sturn", overrides=["mpc.steer_rate_by_speed=[[0, 0.8], [10, 0.1]]"]).controller_config(
        "dynamic-2ws")
    assert config.steer_rate_by_speed == ((0.0, 0.8), (10.0, 0.1))


@pytest.mark.parametrize("controller", ["kinematic-2ws", "dynamic-2ws"])
def test_steering_offset_estimation_removes_the_steady_error_of_a_misaligned_wheel(controller):
    """A 400 m straight at 10 m/s on the bicycle plant whose front wheels stand 0.01 rad left of
    the command. Without estimation the MPC (no integral action) holds a steady offset (measured
    16.7 mm kinematic-2ws, 9.5 mm dynamic-2ws over the last 5 s); with a 1 s time constant it
    goes (< 0.1 mm) and the command sent settles at -0.01 rad, the wheels straight."""
    def run(*extra):
        scenario = load_scenario_mapping({
            "name": "misaligned", "description": "400 m straight, front wheels 0.01 rad off",
            "path": {"spacing_m": 0.05, "segments": [{"type": "straight", "length_m": 400.0}]},
            "speed_mps": 10.0, "duration_s": 30.0,
            "plant": {"default": "bicycle", "bicycle": {"steer_offset_rad": 0.01}}},
            source_name="misaligned", overrides=list(extra))
        trace = simulate(scenario=scenario, controller=controller, plant="bicycle").trace
        last = trace.column("time_s") > 25.0
        return np.max(trace.column("deviation_m")[last]), np.mean(trace.column("cmd_steer_front_rad")[last])

    plain_m, _ = run()
    estimated_m, sent_rad = run("mpc.steer_offset_time_constant_s=1.0")
    assert plain_m > 0.005
    assert estimated_m < 1e-4
    assert sent_rad == pytest.approx(-0.01, abs=5e-4)
