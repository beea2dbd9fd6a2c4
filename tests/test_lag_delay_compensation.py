"""Lag model and delay compensation together (MpcConfig actuator_model lag + delay_compensation
predict, issue 22 item 4): the lag-augmented state is predicted through the delay.

The exact check: with the lag-augmented prediction model as the plant, a measurement
`latency` periods old and commands acting `dead time` periods after they are issued, every
step's plan starts (row 0) at the plant's true augmented state at the moment the new command
will act, servo and slip (or yaw-rate) states included. Then the real car's delays (0.10 s +
0.05 s) on both plants.
"""

from __future__ import annotations

import collections

import numpy as np
import pytest

from mpc.controller import MpcConfig, MpcController
from mpc.delay import vehicle_state
from mpc.reference import ReferencePath
from mpc.types import VehicleState
from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import simulate

TS_S = 0.05
TUNINGS = {"kinematic-2ws": ((1, 10, 10, 10), (1, 5)), "kinematic-4ws": ((1, 10, 10, 10), (1, 5, 50)),
           "dynamic-2ws": ((1, 100, 100, 100, 10, 0.1), (1, 1)),
           "dynamic-4ws": ((1, 100, 100, 100, 10, 0.1), (1, 1, 100))}


def _bend(spacing_m: float = 0.05) -> ReferencePath:
    """20 m straight, then a left arc of R 30 m."""
    straight = np.arange(0.0, 20.0, spacing_m)
    theta = np.arange(0.0, 1.5, spacing_m / 30.0)
    arc = np.stack([20.0 + 30.0 * np.sin(theta), 30.0 * (1.0 - np.cos(theta))], axis=-1)
    return ReferencePath.from_points(np.vstack([np.stack([straight, 0 * straight], axis=-1), arc]),
                                     spacing_m=spacing_m)


@pytest.mark.parametrize("latency_periods,dead_periods", [(2, 1), (0, 3), (3, 0)])
@pytest.mark.parametrize("name", list(TUNINGS))
def test_the_plan_starts_at_the_true_augmented_state_the_new_command_meets(name, latency_periods, dead_periods,
                                                                           params):
    q, r = TUNINGS[name]
    delay_periods = latency_periods + dead_periods
    config = MpcConfig(q=q, r=r, ts_s=TS_S, hp=10, hc=8, solver="daqp", steer_rate_max_radps=0.5,
                       actuator_model="lag", delay_compensation="predict",
                       compensated_delay_s=delay_periods * TS_S)
    model_kind, steering = name.split("-")
    ctrl = MpcController(model=model_kind, steering=steering, params=params, config=config, path=_bend(),
                         speed_mps=8.0)
    model = ctrl.model
    nu, n_physical = len(model.input_names), model.n_physical
    # The plant: the controller's own lag-augmented model from 1 m off the path at 8 m/s,
    # servo and slip at rest; it coasts (zero commands) for the latency before the first
    # measurement reaches the controller, then each command acts dead_periods after it is issued.
    start = VehicleState(x_m=0.0, y_m=1.0, yaw_rad=0.05, vx_mps=8.0, vy_mps=0.0, yaw_rate_radps=0.0)
    truth = [np.concatenate([model.state_vector(start), np.zeros(len(model.state_names) - n_physical)])]
    for _ in range(latency_periods):
        truth.append(model.step(truth[-1], np.zeros(nu), ts_s=TS_S))
    issued = collections.deque([np.zeros(nu)] * dead_periods)
    plans = []
    for k in range(60):
        # Step k runs at plant time k + latency and sees the state of time k.
        step = ctrl.step(vehicle_state(model, truth[k][:n_physical], like=start), time_s=k * TS_S)
        assert step.solver_status == "solved"
        plans.append(step.predicted_states[0])
        c = step.command
        issued.append(np.array([c.ax_mps2, c.steer_front_rad, c.steer_rear_rad][:nu]))
        truth.append(model.step(truth[-1], issued.popleft(), ts_s=TS_S))
    # The plan's row 0 is the true augmented state when the new command acts, at plant time
    # k + latency + dead, to rounding.
    for k in range(60 - dead_periods - latency_periods):
        np.testing.assert_allclose(plans[k], truth[k + delay_periods], rtol=0.0, atol=1e-9)
    steer = np.array([p[-1] for p in plans])
    assert np.max(np.abs(steer)) > 1e-3          # the lag states moved: the check had work to do


def _real_delays(name: str, plant: str, controller: str, *extra: str) -> dict:
    overrides = ["noise.latency_s=0.1", "noise.actuation_delay_s=0.05", "mpc.actuator_model=lag",
                 "mpc.delay_compensation=predict", *extra]
    if name == "downhill_uturn":
        overrides.append("speed_profile.kind=limit")
    return simulate(scenario=load_scenario(name, overrides=overrides), controller=controller,
                    plant=plant).metrics


def _real_delays_uncompensated(name: str, plant: str, controller: str) -> dict:
    overrides = ["noise.latency_s=0.1", "noise.actuation_delay_s=0.05", "mpc.actuator_model=lag"]
    return simulate(scenario=load_scenario(name, overrides=overrides), controller=controller, plant=plant).metrics


@pytest.mark.parametrize("controller", list(TUNINGS))
def test_the_real_cars_delays_on_the_bicycle_plant(controller):
    """sturn (50 kph) with 0.10 s latency + 0.05 s dead time on the bicycle plant. Measured max ε
    with lag model + compensation / lag model alone: kinematic-2ws 2.16 m / off the road,
    kinematic-4ws 0.22 m / off the road, dynamic-2ws 0.010 / 0.011 m, dynamic-4ws 0.021 /
    0.216 m. The kinematic MPCs at 50 kph on the linear-tyre plant oscillate with or without
    the delays' compensation (issue 22's second item, another branch); what this checks of them
    is that the compensation keeps them on the road."""
    metrics = _real_delays("sturn", "bicycle", controller)
    assert metrics["status"] == "completed"
    if controller.startswith("dynamic"):
        assert metrics["max_deviation_m"] <= 0.03
    else:
        assert _real_delays_uncompensated("sturn", "bicycle", controller)["status"] == "off_road"


# Measured on MuJoCo (ε max, m; kinematic-2ws, kinematic-4ws, dynamic-2ws, dynamic-4ws), with
# the thesis's references: sturn 0.015 / 0.010 / 0.015 / 0.016, downhill_uturn with the limit
# profile 0.159 / 0.143 / 0.118 / 0.100, each from a start exactly on the path. The downhill
# turn's ε sat in the arc, the car inside it with its heading outward: those references ask
# the CoG to move along the heading (vy = 0, or a kinematic model's point without slip), which a
# cornering car does not, and the prediction through the delay put the car 0.027 m outside where
# it was (kinematic-2ws). Off that exact start (1e-6 to 1e-2 m) kinematic-2ws leaves the road
# on the downhill straight (8 of 8 starts; its CoG model has no lateral velocity at all), and on
# the s-turn its ε grows to 0.029-0.079 m. With the steady side slip (mpc.side_slip), from
# 1e-3 m off (measured after merge s35-slip; kinematic-2ws, kinematic-4ws, dynamic-2ws,
# dynamic-4ws): sturn 0.028 / 0.019 / 0.036 / 0.028, downhill 0.029 / 0.030 / 0.037 / 0.032.
# Issue 22 asks <= 0.15 m. (Between merges 3fac191 and s35-slip, the kinematic lag model's steady
# slip at once, with its tyre term m lf vx^2 r / (Cr L) right, left both roads with kinematic-2ws:
# see the test below.)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sturn", "downhill_uturn"])
@pytest.mark.parametrize("controller", list(TUNINGS))
def test_the_real_cars_delays_on_mujoco(name, controller):
    metrics = _real_delays(name, "mujoco", controller, "mpc.reference_side_slip=steady",
                           "start.lateral_offset_m=0.001")
    assert metrics["status"] == "completed"
    assert metrics["max_deviation_m"] <= 0.15


# Issue 22's case itself: the CoG point with the side slip (mpc.kinematic_lag, Side slip). The
# steady slip of a first-order yaw rate at once (the model before stop 35) left the s-turn with a
# yaw-rate cycle growing to +-0.7 rad/s, and the downhill road; with the lateral speed lag alone
# the s-turn held (0.006 m) but the downhill turn, whose speed falls through 8-12 m/s, did not
# (nor does the CoG point without the slip). With the linear bicycle's yaw rate and lateral
# speed, measured: sturn 0.007 m, downhill 0.097 m, from each of these starts.
@pytest.mark.slow
@pytest.mark.parametrize("offset_m", [0.001, -0.001, 0.01])
@pytest.mark.parametrize("name", ["sturn", "downhill_uturn"])
def test_the_cog_point_with_the_side_slip_keeps_the_road_with_the_real_delays(name, offset_m):
    metrics = _real_delays(name, "mujoco", "kinematic-2ws", "mpc.prediction_side_slip=steady",
                           f"start.lateral_offset_m={offset_m}")
    assert metrics["status"] == "completed"
    assert metrics["max_deviation_m"] <= 0.15
