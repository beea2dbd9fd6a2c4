"""The lag-aware dynamic bicycle (mpc.lag_model): analytic Jacobians against central finite
differences, its servo and relaxation dynamics against their closed forms, its references and
estimator, its parameters read from assets/rcv/params.yaml."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.lag_model import LaggedDynamicBicycle, LagStateEstimator
from mpc.models import DynamicBicycle
from mpc.params import LagParams, ParameterError, load_lag_params, load_params_file
from mpc.types import RoadFeel

TS_S = 0.03
# As in test_models.py: central differences with relative steps ~1e-6 are good to ~1e-9.
RTOL = 1e-6
ATOL = 1e-9


def _random_state(rng: np.random.Generator, four_ws: bool) -> np.ndarray:
    # X, Y near the origin: nothing depends on them, and step - z at X ~ 50 m loses ~1e-14 m to
    # round-off, which the 1e-6 relative steps would turn into ~1e-9 of Jacobian error.
    vehicle = [rng.uniform(5.0, 30.0), rng.uniform(-math.pi, math.pi), rng.uniform(-1.0, 1.0),
               rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-0.6, 0.6)]
    steer = list(rng.uniform(-0.24, 0.24, size=2 if four_ws else 1))
    slip = list(rng.uniform(-0.1, 0.1, size=2))
    return np.array(vehicle + steer + slip)




def test_lag_values_come_from_the_mjcf_parameter_file(lag):
    mujoco = load_params_file()["mujoco"]
    assert lag.steer_servo_time_constant_s == mujoco["steer_servo_time_constant_s"]
    assert lag.lateral_relaxation_length_m == mujoco["tyre"]["lateral_relaxation_length_m"]


def test_lag_params_reject_bad_files(tmp_path):
    bad = tmp_path / "params.yaml"
    bad.write_text("mujoco: {steer_servo_time_constant_s: 0.03, tyre: {}}\n")
    with pytest.raises(ParameterError, match=r": mujoco\.tyre\.lateral_relaxation_length_m: missing parameter$"):
        load_lag_params(bad)
    with pytest.raises(ParameterError, match=r"^mujoco\.steer_servo_time_constant_s: must be a positive "
                                             r"finite number, got -1\.0$"):
        LagParams(steer_servo_time_constant_s=-1.0, lateral_relaxation_length_m=0.4)


@pytest.mark.parametrize("four_ws", [False, True], ids=["2ws", "4ws"])
def test_jacobians_match_central_differences(four_ws, params, lag, rng, central_difference):
    model = LaggedDynamicBicycle(params=params, lag=lag, four_wheel_steering=four_ws)
    nz, nu = len(model.state_names), len(model.input_names)
    assert nz == (10 if four_ws else 9)
    for _ in range(20):
        z = _random_state(rng, four_ws)
        u = np.array([rng.uniform(-2.45, 2.45), *rng.uniform(-0.24, 0.24, size=nu - 1)])
        a, b = model.jacobians(z, u, ts_s=TS_S)
        assert a.shape == (nz, nz) and b.shape == (nz, nu)
        a_fd = central_difference(lambda zz, u=u: model.step(zz, u, ts_s=TS_S) - zz, z)
        b_fd = central_difference(lambda uu, z=z: model.step(z, uu, ts_s=TS_S), u)
        np.testing.assert_allclose(a - np.eye(nz), a_fd, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(b, b_fd, rtol=RTOL, atol=ATOL)
    # Near standstill the slip's mean factor takes its series branch (Ts |vx| / sigma < 1e-3).
    z = _random_state(rng, four_ws)
    z[0] = 0.004
    u = np.full(nu, 0.01)
    a, b = model.jacobians(z, u, ts_s=TS_S)
    np.testing.assert_allclose(a - np.eye(nz), central_difference(lambda zz: model.step(zz, u, ts_s=TS_S) - zz, z),
                               rtol=1e-5, atol=ATOL)
    np.testing.assert_allclose(b, central_difference(lambda uu: model.step(z, uu, ts_s=TS_S), u),
                               rtol=1e-5, atol=ATOL)
    # Batches give the same Jacobians as one state at a time.
    zs = np.stack([_random_state(rng, four_ws) for _ in range(4)])
    us = rng.uniform(-0.2, 0.2, size=(4, nu))
    a, b = model.jacobians(zs, us, ts_s=TS_S)
    for i in range(4):
        a_i, b_i = model.jacobians(zs[i], us[i], ts_s=TS_S)
        np.testing.assert_array_equal(a[i], a_i)
        np.testing.assert_array_equal(b[i], b_i)


def test_servo_and_relaxation_follow_their_closed_forms(params, lag):
    """Driving straight at 13.89 m/s with the command held: the servo angle is
    cmd (1 - exp(-t / tau)) exactly; the front slip state relaxes towards the kinematic slip
    -delta with time constant sigma / vx, a two-lag cascade whose closed form for tau != sigma/vx
    is -cmd (1 - (T1 e^(-t/T1) - T2 e^(-t/T2)) / (T1 - T2)). The model's mean-angle step is
    within 5 % of the command of it (3.4 % measured, the mean-angle approximation)."""
    model = LaggedDynamicBicycle(params=params, lag=lag)
    vx, cmd = 13.89, 0.01
    tau, t_relax = lag.steer_servo_time_constant_s, lag.lateral_relaxation_length_m / vx
    # Hold the vehicle motion (vy = r = 0) so only the lag rows act.
    z = np.array([vx, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    u = np.array([0.0, cmd])
    worst = 0.0
    for k in range(1, 21):
        z = model.step(z, u, ts_s=TS_S)
        z[:6] = [vx, 0.0, 0.0, 0.0, 0.0, 0.0]
        t = k * TS_S
        assert z[6] == pytest.approx(cmd * (1.0 - math.exp(-t / tau)), rel=1e-12)
        cascade = 1.0 - (tau * math.exp(-t / tau) - t_relax * math.exp(-t / t_relax)) / (tau - t_relax)
        worst = max(worst, abs(z[7] + cmd * cascade))
    assert worst <= 0.05 * cmd
    assert z[7] == pytest.approx(-cmd, rel=1e-6)


def test_steady_state_matches_the_plain_dynamic_model(params, lag):
    """With the lags settled (servo at the command, slips at their kinematic values) the
    vehicle rows are those of DynamicBicycle, road forces included."""
    model = LaggedDynamicBicycle(params=params, lag=lag, four_wheel_steering=True)
    plain = DynamicBicycle(params=params, four_wheel_steering=True)
    vehicle = np.array([12.0, 0.4, 3.0, -2.0, 0.3, 0.2])
    u = np.array([0.5, 0.05, -0.02])
    slip_f = math.atan2(0.3 + params.lf_m * 0.2, 12.0) - 0.05
    slip_r = math.atan2(0.3 - params.lr_m * 0.2, 12.0) + 0.02
    z = np.concatenate([vehicle, [0.05, -0.02, slip_f, slip_r]])
    feel = RoadFeel(grade_rad=-0.0997, bank_rad=0.05)
    np.testing.assert_allclose(model.step(z, u, ts_s=TS_S, feel=feel)[:6],
                               plain.step(vehicle, u, ts_s=TS_S, feel=feel), rtol=1e-12, atol=1e-12)
    # The settled lag states stay settled under a constant motion.
    np.testing.assert_allclose(model.step(z, u, ts_s=TS_S)[6:], z[6:], rtol=1e-12, atol=1e-15)
    # And they are what reference_states puts along a reference.
    refs = model.reference_states(np.array([vehicle, vehicle]), np.array([u]))
    np.testing.assert_allclose(refs[:, 6:], np.array([z[6:], z[6:]]), rtol=1e-12)


def test_estimator_runs_the_servo_on_the_issued_commands(params, lag):
    model = LaggedDynamicBicycle(params=params, lag=lag, four_wheel_steering=True)
    estimator = LagStateEstimator(model, ts_s=TS_S)
    measured = np.array([10.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(estimator.lag_states, np.zeros(4))
    a = math.exp(-TS_S / lag.steer_servo_time_constant_s)
    for k in range(1, 4):
        estimator.advance(measured, np.array([0.0, 0.02, -0.01]))
        np.testing.assert_allclose(estimator.lag_states[:2], np.array([0.02, -0.01]) * (1.0 - a ** k), rtol=1e-12)
    estimator.reset()
    np.testing.assert_array_equal(estimator.lag_states, np.zeros(4))


@pytest.mark.parametrize("four_ws", [False, True], ids=["2ws", "4ws"])
def test_estimator_propagates_the_lag_states_like_the_model(four_ws, params, lag, rng):
    """The estimator's float arithmetic is the model's lag rows: same numbers as step()."""
    model = LaggedDynamicBicycle(params=params, lag=lag, four_wheel_steering=four_ws)
    estimator = LagStateEstimator(model, ts_s=TS_S)
    nu = len(model.input_names)
    for _ in range(10):
        z = _random_state(rng, four_ws)
        z[6:] = estimator.lag_states
        u = np.array([rng.uniform(-2.0, 2.0), *rng.uniform(-0.2, 0.2, size=nu - 1)])
        expected = model.step(z, u, ts_s=TS_S)[6:]
        np.testing.assert_allclose(model.lag_step(z, u, ts_s=TS_S), expected, rtol=1e-13, atol=1e-16)
        estimator.advance(z[:6], u)
        np.testing.assert_allclose(estimator.lag_states, expected, rtol=1e-13, atol=1e-16)


def test_vanishing_lags_give_the_plain_dynamic_model(params, rng):
    """tau -> 0, sigma -> 0: the servo follows at once and the mean slip over the step is the
    kinematic slip, so the vehicle rows are DynamicBicycle's (the mean, not the start-of-step
    slip, is what keeps the discretisation from adding a step of delay). Residual: the mean
    factor (1 - e^-x) / x ~ 1e-4 of the slip at x = Ts vx / sigma ~ 1e4."""
    tiny = LagParams(steer_servo_time_constant_s=1e-6, lateral_relaxation_length_m=1e-4)
    model = LaggedDynamicBicycle(params=params, lag=tiny, four_wheel_steering=True)
    plain = DynamicBicycle(params=params, four_wheel_steering=True)
    for _ in range(10):
        z = _random_state(rng, True)
        u = np.array([rng.uniform(-2.0, 2.0), *rng.uniform(-0.2, 0.2, size=2)])
        z[6:8] = u[1:]           # the servo already at the command (it gets there within the step)
        np.testing.assert_allclose(model.step(z, u, ts_s=TS_S)[:6] - z[:6],
                                   plain.step(z[:6], u, ts_s=TS_S) - z[:6], rtol=1e-3, atol=1e-6)
