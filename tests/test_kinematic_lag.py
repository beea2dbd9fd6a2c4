"""The lagged kinematic bicycle (mpc.kinematic_lag): Jacobians, its time constant against the
linear dynamic bicycle's transfer function, steady states and the servo estimate."""

from __future__ import annotations

import math

import numpy as np
import pytest
import reference_models as ref

from mpc.kinematic_lag import (
    SPEED_CAP_FRACTION,
    KinematicLagStateEstimator,
    LaggedKinematicBicycle,
    steady_yaw_gain,
    yaw_time_constant_s,
)

TS_S = 0.03


def _finite_difference(model, z, u, *, eps=1e-6):
    nz, nu = z.shape[-1], u.shape[-1]
    a = np.empty(z.shape[:-1] + (nz, nz))
    b = np.empty(z.shape[:-1] + (nz, nu))
    for i in range(nz):
        d = np.zeros(nz)
        d[i] = eps
        a[..., :, i] = (model.step(z + d, u, ts_s=TS_S) - model.step(z - d, u, ts_s=TS_S)) / (2 * eps)
    for i in range(nu):
        d = np.zeros(nu)
        d[i] = eps
        b[..., :, i] = (model.step(z, u + d, ts_s=TS_S) - model.step(z, u - d, ts_s=TS_S)) / (2 * eps)
    return a, b


@pytest.mark.parametrize("side_slip,point_behind_cog_m", [(False, 0.0), (True, 0.0), (True, 0.9)])
@pytest.mark.parametrize("four_ws", [False, True])
def test_jacobians_match_finite_differences(params, lag, four_ws, side_slip, point_behind_cog_m):
    """Speeds from creeping (series branch of the mean factor) over 50 kph to above the
    critical-speed cap (held time constant) and in reverse; with the steady side slip
    (mpc.side_slip) at the CoG and at the rear axle."""
    model = LaggedKinematicBicycle(params=params, lag=lag, four_wheel_steering=four_ws, side_slip=side_slip,
                                   point_behind_cog_m=point_behind_cog_m)
    nz, nu = len(model.state_names), len(model.input_names)
    rng = np.random.default_rng(3)
    speeds = np.array([0.004, 0.5, 5.0, 13.89, 39.0, -4.0])
    z = 0.1 * rng.normal(size=(len(speeds), nz))
    z[:, 0] = speeds
    u = 0.1 * rng.normal(size=(len(speeds), nu))
    a, b = model.jacobians(z, u, ts_s=TS_S)
    a_fd, b_fd = _finite_difference(model, z, u)
    np.testing.assert_allclose(a, a_fd, atol=1e-7)
    np.testing.assert_allclose(b, b_fd, atol=1e-7)


def _dynamic_bicycle_transfer_at_zero(params, speed_mps: float) -> tuple[float, float]:
    """(G(0), -G'(0) / G(0)) of the linear dynamic bicycle's steering-to-yaw-rate
    G(s) = C (sI - A)^-1 B, from its state-space matrices (states vy, r), independently of the
    closed forms."""
    a, inputs = ref.linear_lateral_state_space(params, speed_mps=speed_mps)
    b = inputs[:, 0]
    c = np.array([0.0, 1.0])
    inv = np.linalg.inv(a)
    gain = -c @ inv @ b            # G(0)
    slope = -c @ inv @ inv @ b     # G'(0)
    return gain, -slope / gain


@pytest.mark.parametrize("speed_mps", [5.0, 10.0, 13.89, 15.0, 25.0])
def test_gain_and_time_constant_are_the_dynamic_bicycles(params, lag, speed_mps):
    """Steady gain G(0) (per unit steering angle, small angles) and mean delay plus relaxation."""
    gain, mean_delay = _dynamic_bicycle_transfer_at_zero(params, speed_mps)
    assert steady_yaw_gain(params, speed_mps)[0] / params.wheelbase_m == pytest.approx(gain, rel=1e-9)
    t, _ = yaw_time_constant_s(params, lag, speed_mps)
    assert t == pytest.approx(mean_delay + lag.lateral_relaxation_length_m / speed_mps, rel=1e-9)


def test_gain_derivative_and_cap(params):
    speeds = np.array([-12.0, 0.0, 3.0, 13.89, 36.0, 50.0])
    h = 1e-6
    numeric = (steady_yaw_gain(params, speeds + h)[0] - steady_yaw_gain(params, speeds - h)[0]) / (2 * h)
    np.testing.assert_allclose(steady_yaw_gain(params, speeds)[1], numeric, rtol=1e-6)
    # The RCV oversteers: 1.13x the kinematic yaw rate at 50 kph.
    assert steady_yaw_gain(params, 13.89)[0] / 13.89 == pytest.approx(1.131, abs=1e-3)


def test_time_constant_of_the_rcv_and_its_cap(params, lag):
    # The numbers the module docstring states for assets/rcv/params.yaml.
    assert yaw_time_constant_s(params, lag, 13.89)[0] == pytest.approx(0.218, abs=5e-4)
    assert yaw_time_constant_s(params, lag, 10.0)[0] == pytest.approx(0.164, abs=5e-4)
    p = params
    critical = math.sqrt(p.cornering_stiffness_front_npr * p.cornering_stiffness_rear_npr * p.wheelbase_m ** 2
                         / ((p.cornering_stiffness_front_npr * p.lf_m - p.cornering_stiffness_rear_npr * p.lr_m)
                            * p.mass_kg))
    assert critical == pytest.approx(40.8, abs=0.05)
    cap = SPEED_CAP_FRACTION * critical
    sigma = lag.lateral_relaxation_length_m
    # Above the cap only the relaxation term still changes.
    t_cap = yaw_time_constant_s(params, lag, cap)[0] - sigma / cap
    t_above = yaw_time_constant_s(params, lag, 1.5 * critical)[0] - sigma / (1.5 * critical)
    assert t_above == pytest.approx(t_cap, rel=1e-12)
    assert math.isinf(yaw_time_constant_s(params, lag, 0.0)[0])


@pytest.mark.parametrize("four_ws", [False, True])
def test_reference_states_are_steady_states(params, lag, four_ws):
    """From its steady state under held inputs a step changes only vx, psi, X, Y."""
    model = LaggedKinematicBicycle(params=params, lag=lag, four_wheel_steering=four_ws)
    inputs = np.array([[0.0, 0.03] + ([-0.01] if four_ws else [])] * 2)
    states = np.array([[12.0, 0.2, 5.0, -3.0]] * 3)
    ref = model.reference_states(states, inputs)
    gain = steady_yaw_gain(params, 12.0)[0]
    expected_rate = gain * (math.tan(0.03) - (math.tan(-0.01) if four_ws else 0.0)) / params.wheelbase_m
    assert ref[0, -1] == pytest.approx(expected_rate, rel=1e-12)
    nxt = model.step(ref[0], inputs[0], ts_s=TS_S)
    np.testing.assert_allclose(nxt[4:], ref[0, 4:], rtol=0, atol=1e-15)
    assert nxt[1] == pytest.approx(0.2 + TS_S * expected_rate, rel=1e-12)


def test_step_response_of_the_yaw_rate_is_first_order_with_the_time_constant(params, lag):
    """A steering step at 13.89 m/s with the servo already there: r reaches 1 - 1/e of its
    steady value after T (to the step's resolution) and settles at G(vx) tan(delta) / L."""
    model = LaggedKinematicBicycle(params=params, lag=lag)
    vx, delta = 13.89, 0.02
    t_s, _ = yaw_time_constant_s(params, lag, vx)
    z = np.array([vx, 0.0, 0.0, 0.0, delta, 0.0])
    u = np.array([0.0, delta])
    rates = []
    for _ in range(200):
        z = model.step(z, u, ts_s=TS_S)
        rates.append(z[-1])
    steady = steady_yaw_gain(params, vx)[0] * math.tan(delta) / params.wheelbase_m
    assert rates[-1] == pytest.approx(steady, rel=1e-9)
    k = int(round(t_s / TS_S))
    assert rates[k - 1] / steady == pytest.approx(1.0 - math.exp(-k * TS_S / t_s), rel=1e-12)


def test_estimator_runs_the_models_lag_rows_on_the_issued_commands(params, lag):
    """Servo: first-order lag of the commands from rest. Yaw rate: the model's yaw-rate row on
    the estimated servo and the measured vx, whatever the measured heading and position."""
    model = LaggedKinematicBicycle(params=params, lag=lag, four_wheel_steering=True)
    estimator = KinematicLagStateEstimator(model, ts_s=TS_S)
    a = math.exp(-TS_S / lag.steer_servo_time_constant_s)
    command = np.array([0.5, 0.04, -0.02])
    expected = np.zeros(3)
    for k in range(3):
        measured = np.array([10.0, 0.1 * k, 1.0 + k, 2.0])
        expected = model.step(np.concatenate([[10.0, 0.0, 0.0, 0.0], expected]), command, ts_s=TS_S)[4:]
        estimator.advance(measured, command)
    np.testing.assert_allclose(estimator.lag_states[:2], (1.0 - a ** 3) * command[1:], rtol=1e-12)
    np.testing.assert_allclose(estimator.lag_states, expected, rtol=1e-12)
    assert 0.0 < estimator.lag_states[2] < steady_yaw_gain(params, 10.0)[0] * (math.tan(0.04) + math.tan(0.02)) \
        / params.wheelbase_m
    measured = np.array([10.0, 0.3, 4.0, 2.0])
    np.testing.assert_allclose(estimator.augmented(measured), np.concatenate([measured, expected]), rtol=1e-12)
    estimator.reset()
    np.testing.assert_array_equal(estimator.lag_states, [0.0, 0.0, 0.0])
