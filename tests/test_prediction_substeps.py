"""The prediction model in sub-steps (mpc.models.SubStepped, mpc.prediction_substeps): its
Jacobians against central differences of its own step, n = 1 as the thesis's model to the bit,
the sub-steps converging to the continuous model, and the option's checks and its path from a
model file written by `rcvsim identify`."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from mpc.controller import ConfigError, MpcConfig, MpcController
from mpc.kinematic_lag import LaggedKinematicBicycle
from mpc.lag_model import LaggedDynamicBicycle, LagStateEstimator
from mpc.models import SubStepped, chained, make_model
from mpc.params import load_lag_params
from mpc.reference import ReferencePath
from mpc.types import VehicleState
from rcvsim.inputs.bounds import PREDICTION_SUBSTEPS_MAX
from rcvsim.inputs.model_file import load_vehicle_model
from rcvsim.inputs.scenario import load_scenario
from rcvsim.util.config import ScenarioError

TS_S = 0.03
SUBSTEPS = 10
# Central differences with steps h = 1e-6 max(1, |x|) (conftest): truncation ~h^2 |f'''| ~ 1e-12;
# round-off: the sub-stepped step rounds n times, ~n 2^-53 |z| <= 10 * 1.1e-16 * 30 = 3.3e-14 for
# states up to 30 (vx), over 2h = 2e-6: ~1.7e-8. So ATOL 5e-8 (measured ~2.5e-9) and RTOL 1e-6 as
# in test_models.py; a Jacobian with the linearisation point held over the sub-steps, not moved
# along them, misses by 3e-3 (kinematic) to 0.26 (lag model) and fails.
RTOL = 1e-6
ATOL = 5e-8


def _models(params, lag):
    return {"kinematic-2ws": make_model("kinematic", params=params, four_wheel_steering=False),
            "kinematic-4ws-rear-axle": make_model("kinematic", params=params, four_wheel_steering=True,
                                                  point_behind_cog_m=params.lr_m),
            "dynamic-2ws": make_model("dynamic", params=params, four_wheel_steering=False),
            "dynamic-4ws": make_model("dynamic", params=params, four_wheel_steering=True),
            "lag-dynamic-2ws": LaggedDynamicBicycle(params=params, lag=lag),
            "lag-dynamic-4ws": LaggedDynamicBicycle(params=params, lag=lag, four_wheel_steering=True),
            "lag-kinematic-4ws": LaggedKinematicBicycle(params=params, lag=lag, four_wheel_steering=True)}


MODEL_NAMES = ("kinematic-2ws", "kinematic-4ws-rear-axle", "dynamic-2ws", "dynamic-4ws", "lag-dynamic-2ws",
               "lag-dynamic-4ws", "lag-kinematic-4ws")


def _random_point(rng, model) -> tuple[np.ndarray, np.ndarray]:
    """At the MPC's speeds (5-30 m/s, where the dynamic model takes one sub-step of its own), X, Y
    near the origin (nothing depends on them; see test_lag_model.py), slipping and steering."""
    nz, nu = len(model.state_names), len(model.input_names)
    z = np.concatenate([[rng.uniform(5.0, 30.0), rng.uniform(-math.pi, math.pi)], rng.uniform(-1.0, 1.0, 2),
                        rng.uniform(-0.1, 0.1, nz - 4)])
    u = np.concatenate([[rng.uniform(-2.0, 2.0)], rng.uniform(-0.2, 0.2, nu - 1)])
    return z, u


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_substepped_jacobians_match_central_differences(name, params, rng, central_difference):
    model = SubStepped(model=_models(params, load_lag_params())[name], prediction_substeps=SUBSTEPS)
    nz = len(model.state_names)
    for _ in range(5):
        z, u = _random_point(rng, model)
        a, b = model.jacobians(z, u, ts_s=TS_S)
        a_fd = central_difference(lambda zz, u=u: model.step(zz, u, ts_s=TS_S) - zz, z)
        b_fd = central_difference(lambda uu, z=z: model.step(z, uu, ts_s=TS_S), u)
        np.testing.assert_allclose(a - np.eye(nz), a_fd, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(b, b_fd, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("name", ("dynamic-4ws", "lag-dynamic-4ws", "lag-kinematic-4ws"))
def test_a_batch_is_its_points_one_by_one(name, params, rng):
    """The MPC asks for its horizon at once; each stage's sub-steps are its own. Bit for bit:
    the same operations on the same numbers (the model's kernels are batch-exact,
    test_compiled.py), the chain's products batched over stages."""
    model = SubStepped(model=_models(params, load_lag_params())[name], prediction_substeps=SUBSTEPS)
    points = [_random_point(rng, model) for _ in range(4)]
    z, u = np.stack([p[0] for p in points]), np.stack([p[1] for p in points])
    a, b = model.jacobians(z, u, ts_s=TS_S)
    for k in range(len(points)):
        a_k, b_k = model.jacobians(z[k], u[k], ts_s=TS_S)
        np.testing.assert_allclose(a[k], a_k, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(b[k], b_k, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_one_substep_is_the_model_itself_to_the_bit(name, params, rng):
    inner = _models(params, load_lag_params())[name]
    model = SubStepped(model=inner, prediction_substeps=1)
    z, u = _random_point(rng, inner)
    np.testing.assert_array_equal(model.step(z, u, ts_s=TS_S), inner.step(z, u, ts_s=TS_S))
    for got, want in zip(model.jacobians(z, u, ts_s=TS_S), inner.jacobians(z, u, ts_s=TS_S)):
        np.testing.assert_array_equal(got, want)
    assert model.state_names == inner.state_names and model.params is inner.params


def test_chained_is_the_product_and_the_power_sum():
    """chained((A_i, B_i) latest first) = (A_2 A_1 A_0, A_2 A_1 B_0 + A_2 B_1 + B_2), against
    numpy's products in the textbook order (rounding apart: 1e-14 of entries ~1)."""
    rng = np.random.default_rng(7)
    a = [np.eye(3) + 0.1 * rng.standard_normal((3, 3)) for _ in range(3)]
    b = [0.1 * rng.standard_normal((3, 2)) for _ in range(3)]
    got_a, got_b = chained(zip(a[::-1], b[::-1]))
    np.testing.assert_allclose(got_a, a[2] @ a[1] @ a[0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(got_b, a[2] @ a[1] @ b[0] + a[2] @ b[1] + b[2], rtol=0, atol=1e-14)


def test_substeps_converge_to_the_continuous_model(params, rng):
    """Forward Euler's error falls as C / n, so against 100 sub-steps one step misses by
    C (1 - 1/100) and 10 sub-steps by C (1/10 - 1/100): 11x closer (6-14: the 1/n^2 terms)."""
    inner = _models(params, load_lag_params())["lag-dynamic-2ws"]
    z, u = _random_point(rng, inner)
    fine = SubStepped(model=inner, prediction_substeps=PREDICTION_SUBSTEPS_MAX).step(z, u, ts_s=TS_S)
    one = np.abs(inner.step(z, u, ts_s=TS_S) - fine).max()
    ten = np.abs(SubStepped(model=inner, prediction_substeps=10).step(z, u, ts_s=TS_S) - fine).max()
    assert 6.0 < one / ten < 14.0


def test_estimator_of_a_substepped_lag_model_follows_its_step(params, rng):
    model = SubStepped(model=_models(params, load_lag_params())["lag-dynamic-4ws"], prediction_substeps=SUBSTEPS)
    estimator = LagStateEstimator(model, ts_s=TS_S)
    for _ in range(5):
        z, u = _random_point(rng, model)
        z[6:] = estimator.lag_states
        estimator.advance(z[:6], u)
        np.testing.assert_array_equal(estimator.lag_states, model.step(z, u, ts_s=TS_S)[6:])


def _straight_path() -> ReferencePath:
    x = np.arange(0.0, 200.0, 0.05)
    return ReferencePath.from_points(np.stack([x, np.zeros_like(x)], axis=-1), spacing_m=0.05)


@pytest.mark.parametrize("actuator_model", ("none", "lag"))
def test_the_mpc_plans_with_the_substepped_model(actuator_model, params):
    """prediction_substeps 1 is today's controller to the bit; 10 predicts with SubStepped (its
    QP's A, B are the sub-stepped model's) and plans differently, within the limits."""
    def controller(substeps):
        config = MpcConfig(q=(1, 2000, 100, 100, 10, 0.1), r=(1, 1), actuator_model=actuator_model,
                           prediction_substeps=substeps)
        return MpcController(model="dynamic", steering="2ws", params=params, config=config, path=_straight_path(),
                             speed_mps=12.0)

    default, one, ten = controller(MpcConfig.prediction_substeps), controller(1), controller(10)
    assert isinstance(ten.model, SubStepped) and not isinstance(one.model, SubStepped)
    for k in range(5):
        state = VehicleState(x_m=20.0 + 0.36 * k, y_m=0.3, yaw_rad=0.02, vx_mps=12.0, vy_mps=0.01)
        steps = [c.step(state, time_s=k * TS_S) for c in (default, one, ten)]
        assert steps[0].command == steps[1].command
        np.testing.assert_array_equal(steps[0].predicted_states, steps[1].predicted_states)
        assert steps[2].solver_status == "solved" and abs(steps[2].command.steer_front_rad) <= 0.24
        assert np.abs(steps[2].predicted_states - steps[1].predicted_states).max() > 1e-6


@pytest.mark.parametrize("value", (0, -3, 2.5, True))
def test_a_bad_substep_count_is_one_line(value):
    with pytest.raises(ConfigError, match=rf"^controller\.prediction_substeps: must be an integer >= 1, "
                                          rf"got {value!r}$"):
        MpcConfig(q=(1, 1, 1, 1), r=(1, 1), prediction_substeps=value)


@pytest.mark.parametrize(("text", "problem"), (("0", "must be >= 1, got 0"),
                                               (str(PREDICTION_SUBSTEPS_MAX + 1),
                                                f"must be <= {PREDICTION_SUBSTEPS_MAX} (0.3 ms each"),
                                               ("ten", "expected an integer, got 'ten'")))
def test_a_bad_scenario_substep_count_is_one_line(text, problem):
    with pytest.raises(ScenarioError) as caught:
        load_scenario("sturn", overrides=[f"mpc.prediction_substeps={text}"])
    message = str(caught.value)
    assert "mpc.prediction_substeps: " + problem in message and "\n" not in message


def test_a_model_file_carries_its_fits_substeps_to_the_mpc(tmp_path, write_small_model_file):
    path = write_small_model_file(tmp_path / "model.yaml", prediction_substeps=10)
    assert yaml.safe_load(path.read_text())["discretisation"] == {"prediction_substeps": 10}
    assert load_vehicle_model(path).prediction_substeps == 10
    scenario = load_scenario("sturn", overrides=[f"mpc.model={path}"])
    assert {c.prediction_substeps for c in scenario.controllers.values()} == {10}
    stated = load_scenario("sturn", overrides=[f"mpc.model={path}", "mpc.prediction_substeps=1"])
    assert {c.prediction_substeps for c in stated.controllers.values()} == {1}
    assert {c.prediction_substeps for c in load_scenario("sturn").controllers.values()} == {1}


def test_a_model_file_without_a_discretisation_is_the_thesis_step(tmp_path, write_small_model_file):
    path = write_small_model_file(tmp_path / "model.yaml", prediction_substeps=3)
    data = yaml.safe_load(path.read_text())
    del data["discretisation"]
    path.write_text(yaml.safe_dump(data))
    assert load_vehicle_model(path).prediction_substeps == 1
    data["discretisation"] = {"prediction_substeps": 0}
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ScenarioError, match=r"discretisation\.prediction_substeps: must be >= 1, got 0$"):
        load_vehicle_model(path)
