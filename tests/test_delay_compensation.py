"""Delay compensation (mpc.delay, MpcConfig.delay_compensation): prediction and closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from mpc.controller import ConfigError, MpcConfig, MpcController
from mpc.delay import CommandHistory, periods_spanned, predict_through_delay, whole_rounded_periods
from mpc.models import DynamicBicycle, KinematicBicycle
from mpc.reference import ReferencePath
from mpc.types import VehicleState
from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import simulate

TS_S = 0.05


def test_periods_spanned_rounds_float_noise_and_counts_a_partial_period():
    assert periods_spanned(delay_s=0.0, ts_s=TS_S) == 0
    assert periods_spanned(delay_s=0.15, ts_s=TS_S) == 3        # 0.15 / 0.05 = 2.9999999999999996
    assert periods_spanned(delay_s=0.12, ts_s=TS_S) == 3


def test_whole_rounded_periods_keeps_a_fraction_and_rounds_float_noise():
    assert whole_rounded_periods(delay_s=0.15, ts_s=TS_S) == 3.0   # not 2.9999999999999996
    assert whole_rounded_periods(delay_s=0.12, ts_s=TS_S) == 0.12 / TS_S


def test_command_history_is_oldest_first_with_zeros_before_the_first():
    history = CommandHistory(nu=2, length=3)
    history.push(np.array([1.0, 0.1]))
    history.push(np.array([2.0, 0.2]))
    np.testing.assert_array_equal(history.recent(), [[0.0, 0.0], [1.0, 0.1], [2.0, 0.2]])
    history.push(np.array([3.0, 0.3]))
    history.push(np.array([4.0, 0.4]))
    np.testing.assert_array_equal(history.recent(), [[2.0, 0.2], [3.0, 0.3], [4.0, 0.4]])
    history.reset()
    np.testing.assert_array_equal(history.recent(), np.zeros((3, 2)))


@pytest.mark.parametrize("model_kind", ["kinematic", "dynamic"])
@pytest.mark.parametrize("delay_s", [0.15, 0.12])
def test_forward_prediction_steps_the_model_with_the_queued_commands(model_kind, delay_s, params):
    """0.15 s = three whole periods; 0.12 s = the oldest command for 0.02 s, then two periods."""
    model = (KinematicBicycle(params=params, four_wheel_steering=True) if model_kind == "kinematic"
             else DynamicBicycle(params=params, four_wheel_steering=True))
    z0 = model.state_vector(VehicleState(x_m=1.0, y_m=2.0, yaw_rad=0.3, vx_mps=8.0, vy_mps=0.1, yaw_rate_radps=0.2))
    inputs = np.array([[0.5, 0.05, -0.01], [0.2, 0.06, 0.0], [-0.3, 0.04, 0.02]])
    first = 0.05 if delay_s == 0.15 else 0.02
    expected = model.step(model.step(model.step(z0, inputs[0], ts_s=first), inputs[1], ts_s=TS_S),
                          inputs[2], ts_s=TS_S)
    got = predict_through_delay(model, z0, inputs=inputs, delay_s=delay_s, ts_s=TS_S)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    assert not np.allclose(got, z0)


def test_forward_prediction_rejects_a_wrong_number_of_commands(params):
    model = KinematicBicycle(params=params)
    with pytest.raises(ValueError, match=r"^inputs: 3 commands span a delay of 0.15 s at ts 0.05 s, got 2$"):
        predict_through_delay(model, np.zeros(4), inputs=np.zeros((2, 2)), delay_s=0.15, ts_s=TS_S)


def _straight(length_m: float = 200.0, spacing_m: float = 0.05) -> ReferencePath:
    x = np.arange(0.0, length_m + spacing_m / 2, spacing_m)
    return ReferencePath.from_points(np.stack([x, np.zeros_like(x)], axis=-1), spacing_m=spacing_m)


@pytest.mark.parametrize("name,q,r", [("dynamic-4ws", (1, 100, 100, 100, 10, 0.1), (1, 1, 1)),
                                      ("kinematic-2ws", (1, 1, 5, 5), (1, 1))])
def test_controller_plans_from_the_measured_state_stepped_through_its_sent_commands(name, q, r, params):
    """Each step's prediction starts (row 0) at the measured state stepped with the model through
    the last three commands the controller sent (zeros before its first)."""
    config = MpcConfig(q=q, r=r, ts_s=TS_S, hp=10, hc=8, solver="daqp", steer_rate_max_radps=0.5,
                       delay_compensation="predict", compensated_delay_s=0.15)
    model, steering = name.split("-")
    ctrl = MpcController(model=model, steering=steering, params=params, config=config, path=_straight(),
                         speed_mps=8.0)
    nu = len(ctrl.model.input_names)
    sent = [np.zeros(nu)] * 3
    for k in range(6):
        measured = VehicleState(x_m=2.0 * k, y_m=0.5 - 0.05 * k, yaw_rad=-0.02 * k, vx_mps=8.0,
                                vy_mps=0.01, yaw_rate_radps=0.0)
        step = ctrl.step(measured, time_s=k * TS_S)
        assert step.solver_status == "solved"
        z = ctrl.model.state_vector(measured)
        for u in sent[-3:]:
            z = ctrl.model.step(z, u, ts_s=TS_S)
        np.testing.assert_allclose(step.predicted_states[0], z, rtol=0, atol=1e-12)
        c = step.command
        sent.append(np.array([c.ax_mps2, c.steer_front_rad, c.steer_rear_rad][:nu]))
    assert np.max(np.abs(np.array(sent)[:, 1])) > 1e-3       # it steered: the commands mattered


def test_bad_compensation_settings_fail_with_exact_message():
    with pytest.raises(ConfigError,
                       match=r"^controller\.delay_compensation: unknown 'smith'; accepted: none, predict$"):
        MpcConfig(q=(1,) * 4, r=(1, 1), delay_compensation="smith")
    with pytest.raises(ConfigError,
                       match=r"^controller\.compensated_delay_s: must be a number in \[0, 2\] s, got -0\.1$"):
        MpcConfig(q=(1,) * 4, r=(1, 1), compensated_delay_s=-0.1)


def _sturn(*extra):
    scenario = load_scenario("sturn", overrides=["equations=corrected", *extra])
    result = simulate(scenario=scenario, controller="dynamic-4ws", plant="bicycle")
    steer = result.trace.column("cmd_steer_front_rad")
    rms_rate = float(np.sqrt(np.mean((np.diff(steer) / scenario.controller_config("dynamic-4ws").ts_s) ** 2)))
    return result.metrics, rms_rate


def test_compensating_a_known_dead_time_restores_the_tracking():
    """s-turn, dynamic 4WS, bicycle plant, 0.09 s (3 Ts) dead time. Measured: without
    compensation ε 0.167 m and rms δf rate 0.083 rad/s (no delay: 0.003 m, 0.015 rad/s); with it
    ε 0.004 m and 0.041 rad/s. Bounds: compensation cuts ε at least 10x and the steering rate
    at least 1.5x, and ε stays within 0.01 m."""
    plain, plain_rate = _sturn("noise.actuation_delay_s=0.09")
    compensated, compensated_rate = _sturn("noise.actuation_delay_s=0.09", "mpc.delay_compensation=predict")
    assert plain["status"] == compensated["status"] == "completed"
    assert compensated["max_deviation_m"] < 0.1 * plain["max_deviation_m"]
    assert compensated["max_deviation_m"] < 0.01
    assert compensated_rate < plain_rate / 1.5
