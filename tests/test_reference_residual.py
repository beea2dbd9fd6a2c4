"""The reference's residual under the prediction model in the QP's error model
(mpc.residual, MpcConfig.reference_residual): the residual of a reference that is the model's
trajectory, what is left out along the path, the free response, the QP's gradient and
prediction with it, the controller's plan against its model, the option's default (the thesis's
error model) and its path from a model file."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.condensed import QpBuilder, condense_prediction
from mpc.controller import MpcConfig, MpcController
from mpc.lag_model import LaggedDynamicBicycle
from mpc.models import DynamicBicycle, SubStepped
from mpc.reference import ReferencePath
from mpc.residual import across_path_residual, free_response
from mpc.types import VehicleState
from rcvsim.inputs.scenario import load_scenario
from rcvsim.paths.track_generator import CHECK_TRACKS, scenario_text, write_track

TS_S = 0.03
HP = 24


def _trajectory(model, *, z0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    rows = [z0]
    for u in inputs:
        rows.append(model.step(rows[-1], u, ts_s=TS_S))
    return np.array(rows)


def _turning_inputs(nu: int) -> np.ndarray:
    """A steering ramp into a turn at constant ax: (HP, nu)."""
    inputs = np.zeros((HP, nu))
    inputs[:, 0] = 0.5
    inputs[:, 1] = np.linspace(0.0, 0.15, HP)
    return inputs


def test_a_reference_the_model_drives_has_no_residual(params):
    """Rows made by stepping the thesis's model (one forward-Euler step a period above ~5 m/s)
    under the rows' inputs: the residual is the model's step less itself (the rows' chord speed
    along their heading is their vx exactly, for Euler), 0 to rounding (values of order 10 m:
    atol 1e-12)."""
    model = DynamicBicycle(params=params, four_wheel_steering=False)
    inputs = _turning_inputs(2)
    states = _trajectory(model, z0=np.array([8.0, 0.4, 3.0, -1.0, 0.0, 0.0]), inputs=inputs)
    np.testing.assert_allclose(across_path_residual(model, states, inputs, ts_s=TS_S), 0.0, atol=1e-12)


@pytest.mark.parametrize("lagged", (False, True))
def test_a_reference_the_sub_stepped_model_drives_has_a_residual_of_its_turn_within_the_period(params, lag, lagged):
    """The same with the model in 10 sub-steps (and the lag model): the chord's speed along the
    row's heading is its mean speed along the heading the period turns through (r Ts up to
    0.02 rad here), a little short of vx, and the slip and yaw rate answer that speed: the
    residual stays below 3e-4 in every state (measured at most 4e-6 m, 1.3e-6 rad, 3.5e-5 m/s
    of vy and 9.3e-5 rad/s of r; a row stepped at its speed column instead is 0 in these)."""
    inner = (LaggedDynamicBicycle(params=params, lag=lag, four_wheel_steering=False) if lagged
             else DynamicBicycle(params=params, four_wheel_steering=False))
    model = SubStepped(model=inner, prediction_substeps=10)
    inputs = _turning_inputs(2)
    z0 = np.zeros(len(model.state_names))
    z0[[0, 1, 2, 3]] = [8.0, 0.4, 3.0, -1.0]
    states = _trajectory(model, z0=z0, inputs=inputs)
    assert np.abs(across_path_residual(model, states, inputs, ts_s=TS_S)).max() < 3e-4


def test_the_residual_keeps_what_is_across_the_path_and_drops_the_speed_and_the_progress(params):
    """Rows off the model's trajectory (perturbed by up to 5 cm, 0.02 rad, 0.5 m/s and 0.05 m/s
    of vy, r): the residual is the model's step (at the row's chord speed along its heading) less
    the next row, with its speed and its position along the chord (row i to i + 1) taken out:
    no part along the chord (rounding of 1e-13 m), the across part and every other state the raw
    residual's (to rounding); at rest (rows on one point) the row's heading stands for the chord."""
    model = DynamicBicycle(params=params, four_wheel_steering=False)
    inputs = _turning_inputs(2)
    generator = np.random.default_rng(7)
    states = _trajectory(model, z0=np.array([8.0, 0.4, 3.0, -1.0, 0.0, 0.0]), inputs=inputs)
    states += generator.uniform(-1.0, 1.0, states.shape) * np.array([0.5, 0.02, 0.05, 0.05, 0.05, 0.05])
    chord = np.diff(states[:, 2:4], axis=0)
    # The model stepped from each row at its chord's speed along its heading (module docstring).
    from_rows = states[:-1].copy()
    from_rows[:, 0] = (chord[:, 0] * np.cos(states[:-1, 1]) + chord[:, 1] * np.sin(states[:-1, 1])) / TS_S
    raw = np.array([model.step(from_rows[i], inputs[i], ts_s=TS_S) for i in range(HP)]) - states[1:]
    unit = chord / np.hypot(chord[:, :1], chord[:, 1:])
    normal = np.stack([-unit[:, 1], unit[:, 0]], axis=-1)
    residual = across_path_residual(model, states, inputs, ts_s=TS_S)
    np.testing.assert_allclose(np.sum(residual[:, 2:4] * unit, axis=1), 0.0, atol=1e-13)
    np.testing.assert_allclose(np.sum(residual[:, 2:4] * normal, axis=1), np.sum(raw[:, 2:4] * normal, axis=1),
                               rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(residual[:, [1, 4, 5]], raw[:, [1, 4, 5]], rtol=1e-12, atol=1e-13)
    assert np.all(residual[:, 0] == 0.0) and np.all(raw[:, 0] != 0.0)
    at_rest = np.tile(np.array([0.0, 0.3, 3.0, -1.0, 0.0, 0.0]), (HP + 1, 1))
    residual = across_path_residual(model, at_rest, np.zeros((HP, 2)), ts_s=TS_S)
    assert np.all(np.isfinite(residual))
    np.testing.assert_allclose(residual[:, 2] * math.cos(0.3) + residual[:, 3] * math.sin(0.3), 0.0, atol=1e-15)


def test_the_free_response_steps_the_residual_through_the_error_model():
    """D_i = A_i D_(i-1) + d_i against its sum form D_i = sum_j A_i ... A_(j+1) d_j (products of
    ~24 6x6 matrices of order 1: rtol 1e-12)."""
    generator = np.random.default_rng(3)
    a = np.eye(6) + 0.05 * generator.standard_normal((HP, 6, 6))
    d = generator.standard_normal((HP, 6))
    expected = np.zeros((HP, 6))
    for i in range(HP):
        for j in range(i + 1):
            product = np.eye(6)
            for t in range(j + 1, i + 1):
                product = a[t] @ product
            expected[i] += product @ d[j]
    np.testing.assert_allclose(free_response(a, d), expected, rtol=1e-12, atol=1e-12)


def test_the_qp_with_a_drift_is_the_dense_qp_of_the_affine_error_model():
    """f = 2 Gamma' W (Phi z0 + D) with H unchanged, and the prediction Phi z0 + Gamma x + D,
    against dense numpy (rtol 1e-10: sums of ~150 products of order 1e2)."""
    generator = np.random.default_rng(5)
    hc, nz, nu = 19, 6, 2
    a = np.eye(nz) + 0.03 * generator.standard_normal((HP, nz, nz))
    b = 0.1 * generator.standard_normal((HP, nz, nu))
    q = np.array([1.0, 100.0, 100.0, 100.0, 10.0, 0.1])
    builder = QpBuilder(hp=HP, hc=hc, q_diag=q, p_diag=q, r_diag=np.ones(nu), u_min=-np.ones(nu),
                        u_max=np.ones(nu), rate_min_per_step=-np.ones(nu), rate_max_per_step=np.ones(nu))
    z0 = generator.standard_normal(nz)
    drift = 0.01 * generator.standard_normal((HP, nz))
    u_ref, u_prev = np.zeros((HP, nu)), np.zeros(nu)
    plain = builder.build(a=a, b=b, z0_error=z0, u_ref=u_ref, u_prev=u_prev)
    hessian, gradient = plain.hessian.copy(), plain.gradient.copy()
    drifting = builder.build(a=a, b=b, z0_error=z0, u_ref=u_ref, u_prev=u_prev, drift=drift)
    phi, gamma = condense_prediction(a, b, hc=hc)
    weights = np.tile(q, HP)
    np.testing.assert_array_equal(drifting.hessian, hessian)
    np.testing.assert_allclose(gradient, 2.0 * gamma.T @ (weights * (phi @ z0)), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(drifting.gradient, 2.0 * gamma.T @ (weights * (phi @ z0 + drift.reshape(-1))),
                               rtol=1e-10, atol=1e-10)
    x = generator.standard_normal(hc * nu)
    reference = generator.standard_normal((HP + 1, nz))
    out = np.zeros((HP + 1, nz))
    builder.predict(z0_error=z0, x=x, reference_states=reference, out=out)      # the last build's drift
    np.testing.assert_allclose(out[1:], reference[1:] + (phi @ z0 + gamma @ x).reshape(HP, nz) + drift,
                               rtol=1e-10, atol=1e-10)
    builder.build(a=a, b=b, z0_error=z0, u_ref=u_ref, u_prev=u_prev)
    builder.predict(z0_error=z0, x=x, reference_states=reference, out=out)      # a build without one
    np.testing.assert_allclose(out[1:], reference[1:] + (phi @ z0 + gamma @ x).reshape(HP, nz),
                               rtol=1e-10, atol=1e-10)


def _hairpin_path() -> ReferencePath:
    """A straight of 30 m into an R 10 m left turn, 0.05 m apart."""
    straight = np.stack([np.arange(0.0, 30.0, 0.05), np.zeros(600)], axis=-1)
    angle = np.arange(0.0, math.pi, 0.005)
    turn = np.stack([30.0 + 10.0 * np.sin(angle), 10.0 - 10.0 * np.cos(angle)], axis=-1)
    return ReferencePath.from_points(np.concatenate([straight, turn[1:]]), spacing_m=0.05)


def _across_hairpin_m(xy: np.ndarray) -> np.ndarray:
    """Signed distance to _hairpin_path's line, + to the left (inside the turn)."""
    from_centre = np.hypot(xy[:, 0] - 30.0, xy[:, 1] - 10.0)
    return np.where(xy[:, 0] < 30.0, xy[:, 1], 10.0 - from_centre)


def _controller(params, lag, **residual):
    config = MpcConfig(q=(1, 100, 100, 100, 10, 0.1), r=(1, 1), actuator_model="lag", reference_side_slip="steady",
                       prediction_substeps=10, **residual)
    return MpcController(model="dynamic", steering="2ws", params=params, config=config, path=_hairpin_path(),
                         speed_mps=6.0, lag_params=lag)


def test_the_plan_predicts_the_model_across_the_path_at_a_corners_entry(params, lag):
    """At a corner's entry (the car on the path, heading along it, 1.5 m before an R 10 m turn at
    6 m/s) the QP's predicted positions across the path against the model's stepped under the
    plan's inputs: the thesis's error model predicts the reference's steady turn from its first
    row and misses the model by 0.062 m over the horizon; with the residual 0.014 m, the rest
    being the progress along the path, which the residual leaves out (the model loses ~0.3 m/s
    to its resistance over the horizon, the plan none, so it turns in ~0.1 m later). Bounds
    with ~30 % margin: DAQP solves exactly, what differs is rounding."""
    state = VehicleState(x_m=28.5, y_m=0.0, yaw_rad=0.0, vx_mps=6.0)
    misses = {}
    for residual in ("none", "across_path"):
        controller = _controller(params, lag, reference_residual=residual)
        step = controller.step(state, time_s=0.0)
        assert step.solver_status == "solved"
        plan = controller._plan   # noqa: SLF001 - the inputs the prediction was made with
        model = controller.model
        z = step.predicted_states[0]
        stepped = [z]
        for i in range(HP):
            z = model.step(z, plan[min(i, len(plan) - 1)], ts_s=TS_S)
            stepped.append(z)
        misses[residual] = float(np.abs(_across_hairpin_m(step.predicted_states[:, 2:4])
                                        - _across_hairpin_m(np.array(stepped)[:, 2:4])).max())
    assert misses["across_path"] < 0.02
    assert misses["none"] > 3.0 * misses["across_path"]


def test_without_the_option_the_controller_is_todays(params, lag):
    """reference_residual none (the default) is today's controller to the bit; across_path plans
    differently at a corner's entry."""
    default, none, residual = (_controller(params, lag), _controller(params, lag, reference_residual="none"),
                               _controller(params, lag, reference_residual="across_path"))
    for k in range(4):
        state = VehicleState(x_m=27.0 + 0.2 * k, y_m=0.02, yaw_rad=0.01, vx_mps=6.0)
        steps = [c.step(state, time_s=k * TS_S) for c in (default, none, residual)]
        assert steps[0].command == steps[1].command
        np.testing.assert_array_equal(steps[0].predicted_states, steps[1].predicted_states)
        assert steps[2].solver_status == "solved"
    assert steps[2].command != steps[1].command


def test_a_model_file_turns_it_on_unless_the_scenario_says(tmp_path, write_small_model_file):
    path = write_small_model_file(tmp_path / "model.yaml", prediction_substeps=1)
    # Every MPC, whether its references take the steady side slip (a generated track's dynamic
    # default tunings) or not (the s-turn's own tunings, the kinematic defaults).
    track = tmp_path / "track.yaml"
    spec = CHECK_TRACKS[0]
    write_track(spec, tmp_path / "track.csv")
    track.write_text(scenario_text(spec, csv_name="track.csv", speed_mps=10.0))
    loaded = load_scenario(str(track), overrides=[f"mpc.model={path}"])
    assert {n: c.reference_residual for n, c in loaded.controllers.items()} == {
        "kinematic-2ws": "across_path", "dynamic-2ws": "across_path", "kinematic-4ws": "across_path",
        "dynamic-4ws": "across_path"}
    sturn = load_scenario("sturn", overrides=[f"mpc.model={path}"])
    assert {c.reference_residual for c in sturn.controllers.values()} == {"across_path"}
    for stated in ("none", "across_path"):
        scenario = load_scenario(str(track), overrides=[f"mpc.model={path}", f"mpc.reference_residual={stated}"])
        assert {c.reference_residual for c in scenario.controllers.values()} == {stated}
    assert {c.reference_residual for c in load_scenario(str(track)).controllers.values()} == {"none"}
