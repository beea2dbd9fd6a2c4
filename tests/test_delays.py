"""Sensor latency (rcvsim.loop.sensors) and actuation dead time (rcvsim.loop.dead_time), alone and in the loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.types import Command, VehicleState
from rcvsim.inputs.scenario import NoiseSpec, load_scenario
from rcvsim.loop.dead_time import DeadTime
from rcvsim.loop.sensors import CHANNELS, Sensors
from rcvsim.loop.world import start_state
from rcvsim.pipeline.session import build_world, simulate
from rcvsim.util.config import ScenarioError

TS_S = 0.03


def _states(n: int) -> list[VehicleState]:
    """A car driving a gentle left curve: every channel changes from sample to sample."""
    t = TS_S * np.arange(n)
    return [VehicleState(x_m=10.0 * s, y_m=0.5 * s * s, yaw_rad=0.1 * s, vx_mps=10.0 + s, vy_mps=0.01 * s,
                         yaw_rate_radps=0.1 + 0.01 * s) for s in t]


def _latency(value) -> dict:
    return dict.fromkeys(CHANNELS, value) if not isinstance(value, dict) else {**dict.fromkeys(CHANNELS, 0.0), **value}


@pytest.mark.parametrize("k", [1, 3, 5])
def test_latency_of_k_periods_shifts_the_noisy_measurements_by_exactly_k_samples(k):
    """Noise is drawn at sampling, so the delayed series is the undelayed one (same seed) k rows
    later, bit for bit; the first k rows repeat the first sample."""
    states = _states(40)
    plain = Sensors(NoiseSpec(enabled=True), rng=np.random.default_rng(7), ts_s=TS_S)
    late = Sensors(NoiseSpec(enabled=True, latency_s=_latency(k * TS_S)), rng=np.random.default_rng(7), ts_s=TS_S)
    undelayed = [plain.measure(s) for s in states]
    delayed = [late.measure(s) for s in states]
    assert delayed[k:] == undelayed[:-k]
    assert delayed[:k] == [undelayed[0]] * k


def test_latency_between_samples_interpolates_and_heading_takes_the_short_arc():
    """Half a period: the mean of two samples (exact for these linear series); heading across
    +-pi stays near pi instead of passing through 0."""
    sensors = Sensors(NoiseSpec(latency_s=_latency(1.5 * TS_S)), rng=np.random.default_rng(0), ts_s=TS_S)
    yaws = [3.10, 3.13, -3.13, -3.10]
    out = [sensors.measure(VehicleState(x_m=float(i), y_m=0.0, yaw_rad=y, vx_mps=1.0)) for i, y in enumerate(yaws)]
    assert out[3].x_m == pytest.approx(1.5, abs=1e-12)
    assert abs(out[3].yaw_rad) == pytest.approx(math.pi, abs=1e-12)     # midway between 3.13 and -3.13


def test_per_channel_latency_delays_only_that_channel():
    states = _states(10)
    sensors = Sensors(NoiseSpec(latency_s=_latency({"x_m": 2 * TS_S, "y_m": 2 * TS_S})),
                      rng=np.random.default_rng(0), ts_s=TS_S)
    out = [sensors.measure(s) for s in states]
    assert [o.x_m for o in out[2:]] == [s.x_m for s in states[:-2]]
    assert [o.y_m for o in out[2:]] == [s.y_m for s in states[:-2]]
    assert [o.yaw_rad for o in out] == [s.yaw_rad for s in states]
    assert [o.yaw_rate_radps for o in out] == [s.yaw_rate_radps for s in states]


def test_dead_time_segments():
    a, b, c = Command(1.0, 0.1), Command(2.0, 0.2), Command(3.0, 0.3)
    zero = Command(0.0, 0.0, 0.0)
    none = DeadTime(delay_s=0.0, ts_s=TS_S)
    assert none.segments(a) == [(a, TS_S)]
    whole = DeadTime(delay_s=0.06, ts_s=TS_S)     # 2 periods (0.06 / 0.03 = 1.9999999999999998)
    assert [whole.segments(u) for u in (a, b, c)] == [[(zero, TS_S)], [(zero, TS_S)], [(a, TS_S)]]
    part = DeadTime(delay_s=0.045, ts_s=TS_S)     # 1.5 periods: half the old, half the new
    got = [part.segments(u) for u in (a, b, c)]
    assert [[cmd for cmd, _ in g] for g in got] == [[zero, zero], [zero, a], [a, b]]
    assert all(d == pytest.approx([0.015, 0.015]) for d in ([d for _, d in g] for g in got))


def _short_run(overrides, *, controller="dynamic-4ws"):
    scenario = load_scenario("sturn", overrides=["duration_s=3", "equations=corrected", *overrides])
    return simulate(scenario=scenario, controller=controller, plant="bicycle")


def test_runner_hands_the_controller_the_state_of_t_minus_latency():
    """Noise off, latency 3 Ts: meas_* row k is the true state of row k - 3 exactly."""
    trace = _short_run(["noise.latency_s=0.09"]).trace
    for name in CHANNELS:
        true, measured = trace.column(name), trace.column(f"meas_{name}")
        np.testing.assert_array_equal(measured[3:], true[:-3])
        assert np.all(measured[:3] == true[0])


@pytest.mark.parametrize("delay_s,periods", [(0.0, 0), (0.03, 1), (0.09, 3)])
def test_runner_applies_each_command_after_the_dead_time(delay_s, periods):
    """A trace row shows the command issued at its time and the steering the plant held over the
    period before; with n periods of dead time that is the command of n + 1 rows earlier."""
    trace = _short_run([f"noise.actuation_delay_s={delay_s}", "start.lateral_offset_m=0.3"]).trace
    cmd, applied = trace.column("cmd_steer_front_rad"), trace.column("applied_steer_front_rad")
    assert np.max(np.abs(cmd)) > 0.01            # the offset makes the MPC steer
    np.testing.assert_array_equal(applied[periods + 1:], cmd[:len(cmd) - periods - 1])
    assert np.all(applied[:periods + 1] == 0.0)


def test_fractional_dead_time_holds_each_command_for_its_share_of_the_period():
    """1.5 periods on the bicycle plant: the plant integrates the old command for Ts/2 then the
    new one (two Euler steps per period), which the same plant driven by hand reproduces."""
    scenario = load_scenario("sturn", overrides=["duration_s=1", "noise.actuation_delay_s=0.045",
                                                 "start.lateral_offset_m=0.3"])
    result = simulate(scenario=scenario, controller="dynamic-4ws", plant="bicycle")
    trace = result.trace
    world = build_world(scenario=scenario, controller="dynamic-4ws", plant="bicycle")
    plant = world.plant
    plant.reset(initial_state=start_state(scenario, world.path))
    commands = [Command(a, f, r) for a, f, r in zip(trace.column("cmd_ax_mps2"), trace.column("cmd_steer_front_rad"),
                                                      trace.column("cmd_steer_rear_rad"))]
    zero = Command(0.0, 0.0, 0.0)
    held = [zero, zero] + commands
    for k in range(len(commands) - 1):
        plant.advance(held[k], duration_s=0.015)
        obs = plant.advance(held[k + 1], duration_s=0.015)
        assert obs.state.x_m == trace.column("x_m")[k + 1] and obs.state.y_m == trace.column("y_m")[k + 1]


def test_latency_and_dead_time_runs_are_deterministic():
    overrides = ["noise.enabled=true", "noise.latency_s=0.05", "noise.actuation_delay_s=0.045"]
    first, second = _short_run(overrides), _short_run(overrides)
    for name in ("x_m", "meas_x_m", "meas_yaw_rad", "cmd_steer_front_rad", "applied_steer_front_rad"):
        np.testing.assert_array_equal(first.trace.column(name), second.trace.column(name))


def test_defaults_are_no_delay():
    noise = load_scenario("sturn").noise
    assert set(noise.latency_s.values()) == {0.0} and noise.actuation_delay_s == 0.0


def test_latency_figure_and_per_channel_mapping_load():
    one = load_scenario("sturn", overrides=["noise.latency_s=0.1"]).noise
    assert dict(one.latency_s) == dict.fromkeys(CHANNELS, 0.1) and one.uniform_latency_s() == 0.1
    per = load_scenario("sturn", overrides=["noise.latency_s={x_m: 0.1, y_m: 0.1, yaw_rad: 0.02}"]).noise
    assert per.latency_s["x_m"] == 0.1 and per.latency_s["yaw_rad"] == 0.02 and per.latency_s["vx_mps"] == 0.0
    assert per.uniform_latency_s() is None


@pytest.mark.parametrize("override,message", [
    ("noise.latency_s=1.5", "--set noise.latency_s=1.5: noise.latency_s: must be <= 1, got 1.5"),
    ("noise.latency_s=-0.1", "--set noise.latency_s=-0.1: noise.latency_s: must be >= 0, got -0.1"),
    ("noise.latency_s=fast", "--set noise.latency_s=fast: noise.latency_s: expected a number, got 'fast'"),
    ("noise.latency_s={z_m: 0.1}", "--set noise.latency_s={z_m: 0.1}: noise.latency_s.z_m: unknown key; accepted: "
                                   "vx_mps, yaw_rad, x_m, y_m, vy_mps, yaw_rate_radps"),
    ("noise.latency_s={x_m: 2}", "--set noise.latency_s={x_m: 2}: noise.latency_s.x_m: must be <= 1, got 2"),
    ("noise.actuation_delay_s=-0.02", "--set noise.actuation_delay_s=-0.02: noise.actuation_delay_s: must be >= 0, "
                                      "got -0.02"),
    ("noise.actuation_delay_s=3", "--set noise.actuation_delay_s=3: noise.actuation_delay_s: must be <= 1, got 3"),
    ("mpc.delay_compensation=smith", "--set mpc.delay_compensation=smith: mpc.delay_compensation: unknown 'smith'; "
                                     "accepted: none, predict"),
])
def test_bad_delays_fail_with_exact_message(override, message):
    with pytest.raises(ScenarioError) as info:
        load_scenario("sturn", overrides=[override])
    assert str(info.value) == message


def test_compensation_needs_one_latency_for_all_channels():
    with pytest.raises(ScenarioError) as info:
        load_scenario("sturn", overrides=["noise.latency_s={x_m: 0.1}", "mpc.delay_compensation=predict"])
    assert str(info.value) == ("--set mpc.delay_compensation=predict: mpc.delay_compensation: predict needs one "
                               "noise.latency_s for every channel, got vx_mps 0, yaw_rad 0, x_m 0.1, y_m 0, vy_mps 0, "
                               "yaw_rate_radps 0")


def test_compensated_delay_is_latency_plus_dead_time():
    scenario = load_scenario("sturn", overrides=["noise.latency_s=0.05", "noise.actuation_delay_s=0.04",
                                                 "mpc.delay_compensation=predict"])
    config = scenario.controller_config("dynamic-4ws")
    assert config.delay_compensation == "predict" and config.compensated_delay_s == pytest.approx(0.09)
    assert load_scenario("sturn", overrides=["noise.latency_s=0.05"]).controller_config(
        "dynamic-4ws").compensated_delay_s == 0.0
