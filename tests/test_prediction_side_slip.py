"""The kinematic lag model's point moving at the linear bicycle's side slip
(mpc.kinematic_lag.LaggedKinematicBicycle.side_slip, MpcConfig.prediction_side_slip): its lateral
speed against the linear bicycle's steady state and its transient, what it adds to a step, today's
model without it, and the option's checks and its path from a model file written by `rcvsim identify`."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import reference_models as ref
import scipy.linalg

from mpc.controller import MpcConfig, MpcController
from mpc.kinematic_lag import LaggedKinematicBicycle
from mpc.reference import ReferencePath
from mpc.types import VehicleState
from rcvsim.inputs.scenario import load_scenario

TS_S = 0.03


@pytest.mark.parametrize("speed_mps", (2.0, 10.0, 25.0))
@pytest.mark.parametrize("point_behind_cog_m", (0.0, 0.9))
@pytest.mark.parametrize("rear_rad", (0.0, -0.03, 0.02))
def test_the_points_lateral_speed_is_the_linear_bicycles_steady_state(params, lag, speed_mps, point_behind_cog_m,
                                                                      rear_rad):
    """Steady (vy, r) = -A^-1 B delta of the linear bicycle's state space (tests/reference_models,
    independent of mpc.side_slip's closed form): the model's w_r r + w_d vx delta_r is vy - b r.
    Both are the same linear algebra, so they agree to rounding (rtol 1e-9 for ~10 operations on
    numbers of order 1e5). A tyre term linear in vx (k vx r) instead of k vx^2 r misses by
    ~(1 - 1/vx) of it and fails at 10 and 25 m/s; without vx delta_r the rear steering cases fail."""
    a, b = ref.linear_lateral_state_space(params, speed_mps=speed_mps)
    vy, r = -np.linalg.solve(a, b @ np.array([0.04, rear_rad]))
    model = LaggedKinematicBicycle(params=params, lag=lag, four_wheel_steering=True, side_slip=True,
                                   point_behind_cog_m=point_behind_cog_m)
    w_r, _, w_d = model.lateral_speed_coefficients(np.array(speed_mps))
    np.testing.assert_allclose(w_r * r + w_d * speed_mps * rear_rad, vy - point_behind_cog_m * r, rtol=1e-9,
                               atol=1e-12)


@pytest.mark.parametrize("four_ws", (False, True))
def test_in_steady_cornering_a_step_moves_the_rear_axle_sideways_by_its_steady_slip(params, lag, four_ws):
    """At the steady state of the command (servo at it, yaw rate and lateral speed lag at
    reference_states' values) the step keeps the yaw rate and the lag and adds Ts (vx delta_r -
    m lf vx^2 r / (Cr L)) across the heading to the plain model's X, Y at the rear axle, every
    state they share as it is (the linear bicycle's steady state is the closed form's, so to
    rounding: 1e-12 on numbers of order 1 to 10). The tyre term falls with vx^2: at 0.01 m/s a
    2WS step is the plain one to 1e-8 m (8e-3 m at 10 m/s)."""
    plain = LaggedKinematicBicycle(params=params, lag=lag, four_wheel_steering=four_ws, point_behind_cog_m=params.lr_m)
    slipping = dataclasses.replace(plain, side_slip=True)
    nz = len(plain.state_names)
    assert slipping.state_names == plain.state_names + ("lateral_speed_lag_mps",)
    term = params.mass_kg * params.lf_m / (params.cornering_stiffness_rear_npr * params.wheelbase_m)
    u = np.array([0.3, 0.06, -0.03] if four_ws else [0.3, 0.06])
    for vx in (10.0, 0.01):
        states = np.array([[vx, 0.7, 3.0, -2.0]] * 2)
        z = slipping.reference_states(states, u[None, :])[0]
        assert np.allclose(z[:nz], plain.reference_states(states, u[None, :])[0], rtol=0.0, atol=0.0)
        delta_r = u[2] if four_ws else 0.0
        w = vx * math.tan(delta_r) - term * vx * vx * z[nz - 1]
        stepped = slipping.step(z, u, ts_s=TS_S)
        np.testing.assert_allclose(stepped[nz - 1:], z[nz - 1:], rtol=1e-12, atol=1e-14)
        moved = stepped[:nz] - plain.step(z[:nz], u, ts_s=TS_S)
        np.testing.assert_allclose(moved[2:4], TS_S * w * np.array([-math.sin(0.7), math.cos(0.7)]), atol=1e-12)
        np.testing.assert_allclose(moved[[0, 1] + list(range(4, nz))], 0.0, atol=1e-14)
        if not four_ws:
            assert (np.abs(moved).max() < 1e-8) == (vx < 1.0)


def _linear_bicycle_step_response(params, *, speed_mps, steer_rad, dt_s, n):
    """(vy, r) (n,) of the linear bicycle (tests/reference_models) after a step of the steering
    (front, rear) at t = 0 from straight running, exact at the instants k dt (matrix exponential
    of the state space with the held input)."""
    a, b = ref.linear_lateral_state_space(params, speed_mps=speed_mps)
    augmented = np.zeros((3, 3))
    augmented[:2, :2], augmented[:2, 2] = a * dt_s, b @ np.asarray(steer_rad) * dt_s
    transition = scipy.linalg.expm(augmented)
    x = np.array([0.0, 0.0, 1.0])
    out = np.empty((n, 2))
    for k in range(n):
        out[k] = x[:2]
        x = transition @ x
    return out[:, 0], out[:, 1]


def _model_step_response(model, *, speed_mps, steer_rad, dt_s, n):
    """(w, r) (n,) of the model under the same step, its servo already at the command (so the
    linear bicycle's input is the command), in steps of dt_s."""
    z = np.zeros(len(model.state_names))
    z[0] = speed_mps
    u = np.array([0.0, *steer_rad])
    z[4:6] = steer_rad
    i_r = model.state_names.index("yaw_rate_radps")
    w, r = np.empty(n), np.empty(n)
    for k in range(n):
        r[k] = z[i_r]
        w[k] = model.transient_lateral_coefficient_m * z[i_r] + z[-1] if model.side_slip else 0.0
        z = model.step(z, u, ts_s=dt_s)
        z[0] = speed_mps
    return w, r


@pytest.mark.parametrize("speed_mps", (5.0, 13.89, 25.0))
@pytest.mark.parametrize("point_behind_cog_m", (0.0, 0.9))
@pytest.mark.parametrize("steer_rad", ((0.02, 0.0), (0.02, -0.01), (0.0, 0.01)))
def test_yaw_rate_and_lateral_speed_follow_the_linear_bicycles_transient(params, lag, speed_mps, point_behind_cog_m,
                                                                         steer_rad):
    """After a steering step the slipping model's yaw rate and its point's lateral speed w = c r +
    q are the linear bicycle's r and vy - b r over the whole transient, not only in the steady
    state (mpc.lateral_bicycle): what is left is backward Euler's first-order error over dt =
    1e-4 s, ~dt / tau of the range for the fastest mode tau >= 0.006 s here, against which 2 % of
    max |w| and |r| is ample (tan of 0.02 rad differs from it by 1.3e-4 of it).

    This is the mechanism of issue 22: the steady slip of a first-order yaw rate at once (the
    model before) misses a large part of both, and above 11.7 m/s the CoG's vy starts with the
    opposite sign to its steady value (front steering: into the turn at once, outward later)."""
    dt_s, n = 1e-4, 6000
    vy, r = _linear_bicycle_step_response(params, speed_mps=speed_mps, steer_rad=steer_rad, dt_s=dt_s, n=n)
    true_w = vy - point_behind_cog_m * r
    model = LaggedKinematicBicycle(params=params, lag=lag, four_wheel_steering=True, side_slip=True,
                                   point_behind_cog_m=point_behind_cog_m)
    w_model, r_model = _model_step_response(model, speed_mps=speed_mps, steer_rad=steer_rad, dt_s=dt_s, n=n)
    np.testing.assert_allclose(w_model, true_w, atol=0.02 * np.abs(true_w).max())
    np.testing.assert_allclose(r_model, r, atol=0.02 * np.abs(r).max())
    first_order = dataclasses.replace(model, side_slip=False)
    _, r_first_order = _model_step_response(first_order, speed_mps=speed_mps, steer_rad=steer_rad, dt_s=dt_s, n=n)
    w_r, _, w_d = model.lateral_speed_coefficients(np.array(speed_mps))
    at_once = w_r * r_first_order + w_d * speed_mps * steer_rad[1]
    assert np.abs(at_once - true_w).max() > 0.2 * np.abs(true_w).max()
    if speed_mps > 11.7 and point_behind_cog_m == 0.0 and steer_rad == (0.02, 0.0):
        assert vy[300] > 0.0 > vy[-1] and at_once[300] < 0.0


def _straight_path() -> ReferencePath:
    x = np.arange(0.0, 200.0, 0.05)
    return ReferencePath.from_points(np.stack([x, np.zeros_like(x)], axis=-1), spacing_m=0.05)


def test_without_the_option_the_controller_is_todays_and_with_it_the_model_slips(params):
    """prediction_side_slip none (the default) is today's controller to the bit; steady gives the
    kinematic lag model the side slip (and plans differently), the references unchanged but for
    the slip's own lag state."""
    def controller(**slip):
        config = MpcConfig(q=(1, 30, 10, 10), r=(1, 20, 1000), actuator_model="lag", kinematic_point="rear_axle",
                           rear_steer_reference="counter_phase", **slip)
        return MpcController(model="kinematic", steering="4ws", params=params, config=config,
                             path=_straight_path(), speed_mps=10.0)

    default, none, steady = controller(), controller(prediction_side_slip="none"), controller(
        prediction_side_slip="steady")
    assert not default.model.side_slip and steady.model.side_slip
    for k in range(4):
        state = VehicleState(x_m=20.0 + 0.3 * k, y_m=0.3, yaw_rad=0.03, vx_mps=10.0)
        steps = [c.step(state, time_s=k * TS_S) for c in (default, none, steady)]
        assert steps[0].command == steps[1].command
        np.testing.assert_array_equal(steps[0].predicted_states, steps[1].predicted_states)
        # The slipping model's one more state (its lateral speed lag) has its steady reference last.
        np.testing.assert_array_equal(steps[0].reference_states, steps[2].reference_states[:, :-1])
        assert steps[2].solver_status == "solved"
        assert np.abs(steps[2].predicted_states[:, :-1] - steps[1].predicted_states).max() > 1e-6


def test_a_model_file_turns_it_on_unless_the_scenario_says(tmp_path, write_small_model_file):
    path = write_small_model_file(tmp_path / "model.yaml", prediction_substeps=1)
    loaded = load_scenario("sturn", overrides=[f"mpc.model={path}"])
    assert {c.prediction_side_slip for c in loaded.controllers.values()} == {"steady"}
    stated = load_scenario("sturn", overrides=[f"mpc.model={path}", "mpc.prediction_side_slip=none"])
    assert {c.prediction_side_slip for c in stated.controllers.values()} == {"none"}
    assert {c.prediction_side_slip for c in load_scenario("sturn").controllers.values()} == {"none"}
