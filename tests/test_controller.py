"""The MPC controllers (mpc.controller) end to end.

* Unconstrained: the first move equals a brute-force dense solve of the same QP (prediction by
  stepping unit inputs through the linearised model, no mpc.condensed code).
* Constrained, closed loop on the bicycle plant: every command respects |ax|, |d ax|, |delta|
  and |d delta| — including steps where the QP failed and the controller fell back.
* A failing solver never yields NaN or an out-of-bound command.
"""

from __future__ import annotations

import numpy as np
import pytest

import mpc.controller as controller_module
from mpc.controller import ConfigError, MpcConfig, MpcController
from mpc.reference import ReferencePath
from mpc.solvers import QpSolution, QpStatus
from mpc.types import VehicleState
from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import simulate

TUNINGS = {  # the thesis's u-turn tunings (docs/design.md table)
    "kinematic-2ws": ((1, 2000, 100, 100), (1, 1)),
    "dynamic-2ws": ((1, 2000, 100, 100, 10, 0.1), (1, 1)),
    "kinematic-4ws": ((1, 500, 100, 100), (1, 1, 10000)),
    "dynamic-4ws": ((1, 2000, 100, 100, 10, 0.1), (1, 1, 10000)),
}
SPEED_MPS = 13.89


def _straight_path(length_m: float = 200.0, spacing_m: float = 0.01) -> ReferencePath:
    x = np.arange(0.0, length_m + spacing_m / 2, spacing_m)
    return ReferencePath.from_points(np.stack([x, np.zeros_like(x)], axis=-1), spacing_m=spacing_m)


def _controller(name, params, *, hp=24, hc=24, solver="daqp", p=None, limits="wide"):
    q, r = TUNINGS[name]
    model, steering = name.split("-")
    wide = dict(ax_max_mps2=1e3, ax_rate_max_mps3=1e3, steer_rate_max_radps=1e3) if limits == "wide" else {}
    config = MpcConfig(q=q, r=r, p=p, hp=hp, hc=hc, solver=solver, **wide)
    return MpcController(model=model, steering=steering, params=params, config=config,
                         path=_straight_path(), speed_mps=SPEED_MPS)


def _dense_unconstrained(ctrl: MpcController, step, z0_error):
    """argmin of the MPC cost by brute force: Gamma column by column from unit inputs."""
    cfg = ctrl.config
    model = ctrl.model
    a, b = model.jacobians(step.reference_states[:-1], step.reference_inputs, ts_s=cfg.ts_s)
    hp, nz, nu = b.shape
    q = np.asarray(cfg.q, float)
    p = np.asarray(cfg.q if cfg.p is None else cfg.p, float)
    r = np.asarray(cfg.r, float)

    def predict(z0, u_flat):
        u = u_flat.reshape(cfg.hc, nu)
        z, out = z0, []
        for i in range(hp):
            z = a[i] @ z + b[i] @ u[min(i, cfg.hc - 1)]
            out.append(z)
        return np.concatenate(out)

    n = cfg.hc * nu
    free = predict(z0_error, np.zeros(n))
    gamma = np.stack([predict(np.zeros(nz), e) for e in np.eye(n)], axis=-1)
    weights = np.concatenate([np.tile(q, hp - 1), p])
    hessian = gamma.T @ (weights[:, None] * gamma) + np.diag(np.tile(r, cfg.hc))
    x = np.linalg.solve(hessian, -gamma.T @ (weights * free))
    return x, (free + gamma @ x).reshape(hp, nz)


def _measured(name: str) -> VehicleState:
    """Slightly off a straight path at 50 m: 5 cm left, 0.01 rad, 0.1 m/s fast, a little slip."""
    dynamic = name.startswith("dynamic")
    return VehicleState(x_m=50.003, y_m=0.05, yaw_rad=0.01, vx_mps=SPEED_MPS + 0.1,
                        vy_mps=0.02 if dynamic else 0.0, yaw_rate_radps=-0.01 if dynamic else 0.0)


@pytest.mark.parametrize("hc", [24, 19])
@pytest.mark.parametrize("name", list(TUNINGS))
def test_unconstrained_first_move_equals_dense_solve(name, hc, params):
    """daqp: first move and whole predicted trajectory equal the dense numpy optimum (rtol 1e-6)."""
    ctrl = _controller(name, params, hc=hc, p=tuple(3.0 * v for v in TUNINGS[name][0]))
    measured = _measured(name)
    step = ctrl.step(measured, time_s=0.0)
    assert step.solver_status == "solved" and not step.fallback
    z_now = ctrl.model.state_vector(measured)
    ref0 = step.reference_states[0]
    # The reference is the closest path point: on the path, at the vehicle's X, heading 0.
    assert ref0[2] == pytest.approx(50.0, abs=0.01) and ref0[3] == 0.0 and ref0[1] == 0.0
    x, predicted = _dense_unconstrained(ctrl, step, z_now - ref0)
    nu = len(ctrl.model.input_names)
    u = np.array([step.command.ax_mps2, step.command.steer_front_rad, step.command.steer_rear_rad])[:nu]
    np.testing.assert_allclose(u, step.reference_inputs[0] + x[:nu], rtol=1e-6, atol=1e-12)
    # The move is a real correction: it steers right (back toward the path) and brakes.
    assert step.command.steer_front_rad < -1e-3 and step.command.ax_mps2 < 0.0
    np.testing.assert_allclose(step.predicted_states[0], z_now, rtol=0, atol=0)
    np.testing.assert_allclose(step.predicted_states[1:], step.reference_states[1:] + predicted,
                               rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("name", list(TUNINGS))
def test_unconstrained_first_move_osqp_agrees(name, params):
    """OSQP at its default tolerances (eps 1e-5): first move within 1e-4 |u| + 1e-6 of the
    dense optimum (measured <= 2.3e-7 relative)."""
    ctrl = _controller(name, params, hc=19, solver="osqp")
    measured = _measured(name)
    step = ctrl.step(measured, time_s=0.0)
    assert step.solver_status == "solved"
    x, _ = _dense_unconstrained(ctrl, step, ctrl.model.state_vector(measured) - step.reference_states[0])
    nu = len(ctrl.model.input_names)
    u = np.array([step.command.ax_mps2, step.command.steer_front_rad, step.command.steer_rear_rad])[:nu]
    np.testing.assert_allclose(u, x[:nu], rtol=0, atol=1e-4 * np.abs(x[:nu]).max() + 1e-6)


# --- constraints in closed loop --------------------------------------------------------------

# The thesis u-turn, shortened and sharpened: 25 m lead-in, R 8.2 m (steering fraction 1),
# 8 m/s. Starting from rest this saturates ax and its rate, and the turn saturates the steering
# angle and rate, so every bound is active somewhere in the run.
SHORT_UTURN = ("path.uturn.lead_in_m=25", "path.uturn.lead_out_m=15", "path.uturn.steer_fraction=1.0",
               "speed_mps=8", "duration_s=14")
EPS = 1e-12


@pytest.fixture(scope="module")
def short_uturn():
    return load_scenario("uturn", overrides=SHORT_UTURN)


def _rate(values: np.ndarray) -> np.ndarray:
    """u(k) - u(k-1), with u(-1) = 0: the controller starts from rest."""
    return np.diff(np.concatenate([[0.0], values]))


def _check_bounds(trace, cfg) -> dict[str, float]:
    """Assert every command is within its bound; return the largest |value| / bound of each."""
    ts = cfg.ts_s
    rear_rate = cfg.rear_steer_rate_max_radps or cfg.steer_rate_max_radps
    columns = {"ax": (trace.column("cmd_ax_mps2"), cfg.ax_max_mps2, cfg.ax_rate_max_mps3),
               "front": (trace.column("cmd_steer_front_rad"), cfg.steer_max_rad, cfg.steer_rate_max_radps),
               "rear": (trace.column("cmd_steer_rear_rad"), cfg.steer_max_rad, rear_rate)}
    reached = {}
    for label, (values, bound, rate) in columns.items():
        assert np.all(np.isfinite(values)), label
        assert np.max(np.abs(values)) <= bound + EPS, label
        assert np.max(np.abs(_rate(values))) <= rate * ts + EPS, label
        reached[label] = np.max(np.abs(values)) / bound
        reached[label + "_rate"] = np.max(np.abs(_rate(values))) / (rate * ts)
    # The bicycle plant applies exactly what was commanded (one step later in the trace).
    np.testing.assert_array_equal(trace.column("applied_steer_front_rad")[1:], columns["front"][0][:-1])
    return reached


@pytest.mark.parametrize("name", list(TUNINGS))
def test_closed_loop_commands_respect_bounds(name, short_uturn):
    """|ax| <= 2.45, |d ax| <= 0.9 Ts, |delta| <= 0.24, |d delta| <= rate Ts (+1e-12), on the
    sharpened u-turn. (When written, dynamic-2ws left the road there after 17 OSQP
    max-iteration failures, so fallback commands were checked too.)"""
    result = simulate(scenario=short_uturn, controller=name, plant="bicycle")
    cfg = short_uturn.controller_config(name)
    assert (cfg.ax_max_mps2, cfg.ax_rate_max_mps3, cfg.steer_max_rad) == (2.45, 0.9, 0.24)
    assert len(result.trace) > 300
    reached = _check_bounds(result.trace, cfg)
    if name.endswith("2ws"):
        assert np.all(result.trace.column("cmd_steer_rear_rad") == 0.0)
    # The bounds were reached, so the checks were not idle.
    for label in ("ax", "ax_rate", "front", "front_rate"):
        assert reached[label] == pytest.approx(1.0, abs=1e-6), label


def test_closed_loop_bounds_at_real_vehicle_settings():
    """Section 4.7 settings (Ts 0.05 s, Hp 5, Hc 4, rate 0.48 rad/s), starting 3 m off the path:
    steering angle and rate saturate and stay within bounds."""
    scenario = load_scenario("rcv_track_15kph", overrides=["duration_s=15"])
    cfg = scenario.controller_config("kinematic-2ws")
    assert cfg.ts_s == 0.05
    result = simulate(scenario=scenario, controller="kinematic-2ws", plant="bicycle")
    reached = _check_bounds(result.trace, cfg)
    assert reached["front"] == pytest.approx(1.0, abs=1e-6)
    assert reached["front_rate"] == pytest.approx(1.0, abs=1e-6)


# --- failure handling ------------------------------------------------------------------------

class _FailingBackend:
    """A solver that solves the first `good` calls with a real backend, then fails."""

    def __init__(self, real, good: int):
        self._real, self._good, self.calls = real, good, 0

    def solve(self, hessian, gradient, lower, upper):
        self.calls += 1
        if self.calls <= self._good:
            return self._real.solve(hessian, gradient, lower, upper)
        return QpSolution(x=np.full(len(gradient), np.nan), status=QpStatus.INFEASIBLE, iterations=0,
                          solve_time_s=0.0)


@pytest.mark.parametrize("good", [0, 3])
def test_failed_qp_falls_back_within_bounds(good, params, monkeypatch):
    real_make = controller_module.make_backend
    monkeypatch.setattr(controller_module, "make_backend",
                        lambda name, rows, **settings: _FailingBackend(real_make(name, rows, **settings), good))
    ctrl = _controller("dynamic-4ws", params, hc=19, limits="thesis")
    cfg = ctrl.config
    state = VehicleState(x_m=20.0, y_m=1.0, yaw_rad=0.2, vx_mps=10.0)
    previous = np.zeros(3)
    for k in range(10):
        step = ctrl.step(state, time_s=k * cfg.ts_s)
        u = np.array([step.command.ax_mps2, step.command.steer_front_rad, step.command.steer_rear_rad])
        assert np.all(np.isfinite(u))
        assert np.all(np.abs(u) <= [cfg.ax_max_mps2 + EPS, 0.24 + EPS, 0.24 + EPS])
        limits = np.array([cfg.ax_rate_max_mps3, cfg.steer_rate_max_radps, cfg.steer_rate_max_radps]) * cfg.ts_s
        assert np.all(np.abs(u - previous) <= limits + EPS)
        assert step.fallback == (k >= good)
        assert step.solver_status == ("solved" if k < good else "infeasible")
        previous = u
    assert ctrl.fallback_count == 10 - good


class _ScriptedBackend:
    """Solves, fails (infeasible) or raises as `script` says, call by call ("ok", "fail", "raise")."""

    def __init__(self, real, script: list[str]) -> None:
        self._real, self._script = real, script

    def solve(self, hessian, gradient, lower, upper):
        what = self._script.pop(0)
        if what == "raise":
            raise RuntimeError("scripted fault")
        if what == "fail":
            return QpSolution(x=None, status=QpStatus.INFEASIBLE, iterations=0, solve_time_s=0.0)
        return self._real.solve(hessian, gradient, lower, upper)


@pytest.mark.parametrize(("script", "last_status"), [
    (["ok", "fail", "raise", "fail", "raise"], "backend_error, RuntimeError: scripted fault"),
    (["ok", "raise", "fail", "raise", "fail"], "infeasible"),
])
def test_failure_reason_names_the_streak_start_and_its_last_status(script, last_status, params, monkeypatch):
    real_make = controller_module.make_backend
    monkeypatch.setattr(controller_module, "make_backend",
                        lambda name, rows, **settings: _ScriptedBackend(real_make(name, rows, **settings), script))
    q, r = TUNINGS["dynamic-4ws"]
    ctrl = MpcController(model="dynamic", steering="4ws", params=params, path=_straight_path(),
                         speed_mps=SPEED_MPS, config=MpcConfig(q=q, r=r, solver="daqp", failure_streak_max=4))
    states = [VehicleState(x_m=20.0 + 0.4 * k, y_m=0.5, yaw_rad=0.0, vx_mps=SPEED_MPS) for k in range(6)]
    reasons = [ctrl.step(state, time_s=0.03 * k).failure_reason for k, state in enumerate(states)]
    assert reasons[:4] == [""] * 4
    assert reasons[4] == reasons[5] == f"4 failed QP steps in a row from t = 0.03 s (last solver status {last_status})"


def test_weight_count_mismatch_is_a_config_error(params):
    config = MpcConfig(q=(1, 2000, 100, 100), r=(1, 1))
    with pytest.raises(ConfigError, match=r"^controller\.q: dynamic-2ws needs 6 weights "
                                          r"\(vx_mps, yaw_rad, x_m, y_m, vy_mps, yaw_rate_radps\), got 4$"):
        MpcController(model="dynamic", steering="2ws", params=params, config=config,
                      path=_straight_path(20.0), speed_mps=5.0)


def test_bad_config_values_are_rejected():
    with pytest.raises(ConfigError, match=r"^controller\.hc: must be an integer with 1 <= hc <= hp \(24\), got 25$"):
        MpcConfig(q=(1, 1, 1, 1), r=(1, 1), hc=25)
    with pytest.raises(ConfigError, match=r"^controller\.ts_s: must be a positive number, got -0\.03$"):
        MpcConfig(q=(1, 1, 1, 1), r=(1, 1), ts_s=-0.03)
    with pytest.raises(ConfigError, match=r"^controller\.r: weights must be positive numbers, got \[1, 0\]$"):
        MpcConfig(q=(1, 1, 1, 1), r=(1, 0))


@pytest.mark.parametrize("option,value,accepted", [("kinematic_point", "front", "cog, rear_axle"),
                                                    ("prediction_side_slip", "tyres", "none, steady"),
                                                    ("reference_residual", "all", "none, across_path")])
def test_an_unknown_choice_is_one_line(option, value, accepted):
    with pytest.raises(ConfigError) as caught:
        MpcConfig(q=(1, 1, 1, 1), r=(1, 1), **{option: value})
    assert str(caught.value) == f"controller.{option}: unknown '{value}'; accepted: {accepted}"


@pytest.mark.parametrize("point,behind_m", [("cog", 0.0), ("rear_axle", 0.9)])
def test_kinematic_point_moves_state_and_references_but_reports_the_cog(point, behind_m, params):
    # On the path, heading along it at the reference speed: whichever body point the model
    # describes, its error is zero, so the MPC does not steer; the model state is that point,
    # while references and predictions come back for the CoG.
    q, r = TUNINGS["kinematic-2ws"]
    ctrl = MpcController(model="kinematic", steering="2ws", params=params,
                         config=MpcConfig(q=q, r=r, solver="daqp", kinematic_point=point),
                         path=_straight_path(), speed_mps=SPEED_MPS)
    state = VehicleState(x_m=50.0, y_m=0.0, yaw_rad=0.0, vx_mps=SPEED_MPS)
    assert behind_m == pytest.approx(params.lr_m if point == "rear_axle" else 0.0)
    np.testing.assert_allclose(ctrl.model.state_vector(state), [SPEED_MPS, 0.0, 50.0 - behind_m, 0.0])
    turned = VehicleState(x_m=50.0, y_m=0.0, yaw_rad=0.5, vx_mps=SPEED_MPS)
    np.testing.assert_allclose(ctrl.model.state_vector(turned)[2:],
                               [50.0 - behind_m * np.cos(0.5), -behind_m * np.sin(0.5)], atol=1e-12)
    step = ctrl.step(state, time_s=0.0)
    assert abs(step.command.steer_front_rad) < 1e-9
    np.testing.assert_allclose(step.predicted_states[0, 2:4], [50.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(step.predicted_states[1:, 3], 0.0, atol=1e-9)
    assert step.reference_states[0, 2] == pytest.approx(50.0, abs=0.01)


def test_a_lag_aware_rear_axle_mpc_reports_the_cogs_references(params):
    """kinematic-2ws with actuator_model lag and kinematic_point rear_axle (the scenarios'
    tuning) reports its references for the CoG, as the plain model and the CoG point do: the
    same rows as a lag-aware CoG-point MPC's, whose X, Y are the plain MPC's (the point shift
    moves only the QP's references). On an arc, so both X and Y would show a shift."""
    radius_m, spacing_m = 60.0, 0.01
    angle = np.arange(0.0, 150.0 / radius_m, spacing_m / radius_m)
    arc = ReferencePath.from_points(np.stack([radius_m * np.sin(angle), radius_m * (1.0 - np.cos(angle))], axis=-1),
                                    spacing_m=spacing_m)
    q, r = TUNINGS["kinematic-2ws"]

    def controller(point, actuator_model):
        config = MpcConfig(q=q, r=r, solver="daqp", kinematic_point=point, actuator_model=actuator_model)
        return MpcController(model="kinematic", steering="2ws", params=params, config=config, path=arc,
                             speed_mps=SPEED_MPS)

    lag_rear, lag_cog = controller("rear_axle", "lag"), controller("cog", "lag")
    plain_rear = controller("rear_axle", "none")
    heading = 20.0 / radius_m
    state = VehicleState(x_m=radius_m * np.sin(heading), y_m=radius_m * (1.0 - np.cos(heading)) + 0.3,
                         yaw_rad=heading, vx_mps=SPEED_MPS)
    step = lag_rear.step(state, time_s=0.0)
    np.testing.assert_array_equal(step.reference_states, lag_cog.step(state, time_s=0.0).reference_states)
    np.testing.assert_array_equal(step.reference_states[:, :4], plain_rear.step(state, time_s=0.0).reference_states)
    # The CoG on the arc, not lr behind it (as the rear-axle references would be).
    np.testing.assert_allclose(np.hypot(step.reference_states[:, 2], step.reference_states[:, 3] - radius_m),
                               radius_m, atol=1e-3)


def test_rear_axle_point_stops_the_kinematic_limit_cycle_on_the_corrected_bicycle():
    # The kinematic 2WS MPC on a plant whose CoG slips sideways: taking its X, Y for the CoG it
    # ends the s-turn in a steering limit cycle (max deviation ~1.5 m); for the rear axle,
    # which moves along the heading as the model says, it follows within centimetres.
    deviation = {}
    for point in ("cog", "rear_axle"):
        scenario = load_scenario("sturn", overrides=[f"mpc.kinematic_point={point}"])
        run = simulate(scenario=scenario, controller="kinematic-2ws", plant="bicycle")
        deviation[point] = run.metrics["max_deviation_m"]
    assert deviation["cog"] > 0.5 and deviation["rear_axle"] < 0.05


def test_lag_model_of_a_kinematic_mpc_is_the_lagged_kinematic_bicycle(params):
    """A kinematic MPC with actuator_model lag predicts with mpc.kinematic_lag; its tuning still
    weighs the four kinematic states."""
    config = MpcConfig(q=TUNINGS["kinematic-2ws"][0], r=TUNINGS["kinematic-2ws"][1], actuator_model="lag")
    ctrl = MpcController(model="kinematic", steering="2ws", params=params, config=config,
                         path=_straight_path(), speed_mps=SPEED_MPS)
    assert ctrl.model.state_names == ("vx_mps", "yaw_rad", "x_m", "y_m", "steer_front_actual_rad",
                                      "yaw_rate_radps")
    with pytest.raises(ConfigError, match=r"^controller\.q: kinematic-2ws needs 4 weights "
                                          r"\(vx_mps, yaw_rad, x_m, y_m\), got 6$"):
        MpcController(model="kinematic", steering="2ws", params=params, path=_straight_path(),
                      speed_mps=SPEED_MPS, config=MpcConfig(q=(1,) * 6, r=(1, 1), actuator_model="lag"))
    with pytest.raises(ConfigError, match=r"^controller\.actuator_model: unknown 'servo'; accepted: none, lag$"):
        MpcConfig(q=(1,) * 6, r=(1, 1), actuator_model="servo")


def test_lag_aware_mpc_predicts_its_servo_from_the_commands_it_issued(params):
    """Started 0.5 m left of a straight path the lag-aware dynamic-4ws MPC steers right; its
    prediction carries the lag states, row 0 the servo angles the issued commands give through
    the first-order lag exp(-Ts / tau) of assets/rcv/params.yaml."""
    from mpc.params import load_lag_params

    q, r = TUNINGS["dynamic-4ws"]
    config = MpcConfig(q=q, r=r, hp=24, hc=19, solver="daqp", actuator_model="lag")
    ctrl = MpcController(model="dynamic", steering="4ws", params=params, config=config,
                         path=_straight_path(), speed_mps=SPEED_MPS)
    names = ctrl.model.state_names
    assert names[6:] == ("steer_front_actual_rad", "steer_rear_actual_rad", "slip_front_rad", "slip_rear_rad")
    a = np.exp(-config.ts_s / load_lag_params().steer_servo_time_constant_s)
    servo = np.zeros(2)
    for k in range(5):
        step = ctrl.step(VehicleState(x_m=1.0 + SPEED_MPS * 0.03 * k, y_m=0.5, yaw_rad=0.0, vx_mps=SPEED_MPS),
                         time_s=0.03 * k)
        assert step.predicted_states.shape == (25, 10) and step.reference_states.shape == (25, 10)
        np.testing.assert_allclose(step.predicted_states[0, 6:8], servo, rtol=1e-12, atol=1e-15)
        command = np.array([step.command.steer_front_rad, step.command.steer_rear_rad])
        servo = a * servo + (1.0 - a) * command
    assert step.command.steer_front_rad < 0.0
    ctrl.reset()
    first = ctrl.step(VehicleState(x_m=1.0, y_m=0.5, yaw_rad=0.0, vx_mps=SPEED_MPS), time_s=0.0)
    np.testing.assert_array_equal(first.predicted_states[0, 6:], np.zeros(4))
