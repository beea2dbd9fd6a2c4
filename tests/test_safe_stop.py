"""Solver faults never give a bad command, and a streak of them stops the car (issue 10).

A seeded fault injector sits between the MPC and its real backend (mpc.controller.make_backend
is patched, so the backend the controller rebuilds after an exception is wrapped too). It
injects the three faults a backend can produce: a failure status, a "solved" status with a NaN
solution, and an exception. Runs are closed loop on the bicycle plant (s-turn, 13.89 m/s).
"""

from __future__ import annotations

import numpy as np
import pytest

import mpc.controller as controller_module
from mpc.controller import STOP_SPEED_MPS, MpcConfig, MpcController
from mpc.solvers import QpSolution, QpStatus
from rcvsim.inputs.scenario import load_scenario
from rcvsim.loop.world import reference_path
from rcvsim.pipeline.session import build_world, simulate

CONTROLLER = "dynamic-4ws"
FAULTS = ("status", "nan", "exception")
EPS = 1e-12


class _Injector:
    """Decides, call by call, whether the wrapped backend fails and how (shared by every
    backend the controller builds). Fails with probability `rate`, or every call from
    `from_call` on; counts what it injected."""

    def __init__(self, *, rate: float = 0.0, from_call: int | None = None, seed: int = 10) -> None:
        self._rng = np.random.default_rng(seed)
        self._rate = rate
        self._from_call = from_call
        self.calls = 0
        self.injected = {kind: 0 for kind in FAULTS}

    def fault(self) -> str | None:
        self.calls += 1
        draw_fail, draw_kind = self._rng.random(), self._rng.integers(len(FAULTS))
        fails = draw_fail < self._rate or (self._from_call is not None and self.calls >= self._from_call)
        if not fails:
            return None
        kind = FAULTS[draw_kind]
        self.injected[kind] += 1
        return kind


class _FaultyBackend:
    def __init__(self, real, injector: _Injector) -> None:
        self._real, self._injector = real, injector

    solves_least_distance = False     # every QP through solve, where the faults are injected

    def solve(self, hessian, gradient, lower, upper):
        kind = self._injector.fault()
        if kind == "exception":
            raise RuntimeError("injected backend fault")
        solution = self._real.solve(hessian, gradient, lower, upper)
        if kind == "status":
            return QpSolution(x=solution.x, status=QpStatus.MAX_ITERATIONS, iterations=solution.iterations,
                              solve_time_s=solution.solve_time_s)
        if kind == "nan":
            x = solution.x.copy()
            x[len(x) // 2] = np.nan
            return QpSolution(x=x, status=QpStatus.SOLVED, iterations=solution.iterations,
                              solve_time_s=solution.solve_time_s)
        return solution


@pytest.fixture
def inject(monkeypatch):
    """inject(**injector_kwargs) -> the injector now wrapping every backend the MPC makes."""
    real_make = controller_module.make_backend

    def install(**kwargs) -> _Injector:
        injector = _Injector(**kwargs)
        monkeypatch.setattr(controller_module, "make_backend",
                            lambda name, rows, **settings: _FaultyBackend(real_make(name, rows, **settings), injector))
        return injector

    return install


@pytest.fixture(scope="module")
def sturn():
    return load_scenario("sturn", overrides=["duration_s=30"])


def _assert_commands_within_bounds(trace, cfg) -> None:
    """Every command finite, within its bound and its rate bound (from rest)."""
    ts = cfg.ts_s
    rear_rate = cfg.rear_steer_rate_max_radps or cfg.steer_rate_max_radps
    for column, bound, rate in (("cmd_ax_mps2", cfg.ax_max_mps2, cfg.ax_rate_max_mps3),
                                ("cmd_steer_front_rad", cfg.steer_max_rad, cfg.steer_rate_max_radps),
                                ("cmd_steer_rear_rad", cfg.steer_max_rad, rear_rate)):
        values = trace.column(column)
        assert np.all(np.isfinite(values)), column
        assert np.max(np.abs(values)) <= bound + EPS, column
        assert np.max(np.abs(np.diff(np.concatenate([[0.0], values])))) <= rate * ts + EPS, column


@pytest.mark.parametrize("rate", [0.05, 0.5, 1.0])
def test_random_faults_give_bounded_commands_and_are_all_counted(rate, sturn, inject):
    injector = inject(rate=rate)
    result = simulate(scenario=sturn, controller=CONTROLLER, plant="bicycle")
    cfg = sturn.controller_config(CONTROLLER)
    _assert_commands_within_bounds(result.trace, cfg)
    injected = sum(injector.injected.values())
    assert injected > 0 and all(injector.injected.values())
    # Every injected fault is a failed step, whatever its kind, and nothing else failed.
    assert result.metrics["qp_failures"] == injected
    statuses = result.trace.column("solver_status")
    assert set(statuses) <= {"solved", "max_iterations", "non_finite", "backend_error", "stopping"}
    assert np.sum(statuses == "non_finite") == injector.injected["nan"]
    assert np.sum(statuses == "backend_error") == injector.injected["exception"]
    if rate == 0.05:
        # Isolated faults are bridged by the last plan: the run completes.
        assert result.status == "completed"
    if rate == 1.0:
        # Nothing is ever solved: hc (19) failures, then the car (at rest) is stopped.
        assert result.status == "controller_failed"
        assert injected == cfg.hc
        assert result.status_reason.startswith("19 failed QP steps in a row from t = 0.00 s (last solver status ")


@pytest.mark.parametrize("from_s", [5.0, 12.0, 15.0, 18.0])
def test_a_streak_of_faults_brakes_the_car_to_a_stop_on_the_road(from_s, sturn, inject):
    """Faults on every call from t = from_s (the campaign of issue 10, from 5 s, drove on at
    ax 2.45 for 8.4 s, reached 21.4 m/s and left the road; 12-18 s is in the curves at
    ~13.6 m/s): after hc failed steps the controller brakes at -ax_max within the jerk limit,
    steering along the plan and then the reference, and the run ends controller_failed at
    rest, on the road (holding the steering angle instead left it from 12 s on)."""
    cfg = sturn.controller_config(CONTROLLER)
    first = int(round(from_s / cfg.ts_s))
    injector = inject(from_call=first + 1)
    result = simulate(scenario=sturn, controller=CONTROLLER, plant="bicycle")
    trace = result.trace
    _assert_commands_within_bounds(trace, cfg)
    assert result.status == "controller_failed"
    assert result.status_reason.startswith(f"19 failed QP steps in a row from t = {first * cfg.ts_s:.2f} s "
                                           f"(last solver status ")
    assert result.status_reason.endswith(f"braked to a stop at t = {trace.column('time_s')[-1]:.2f} s")
    assert result.metrics["qp_failures"] == sum(injector.injected.values()) == cfg.hc
    vx = trace.column("vx_mps")
    assert abs(vx[-1]) <= STOP_SPEED_MPS
    statuses = trace.column("solver_status")
    stopping = np.flatnonzero(statuses == "stopping")
    assert stopping[0] == first + cfg.hc
    assert np.all(statuses[first:first + cfg.hc] != "solved")
    # Braking: ax ramps down at the jerk limit to -ax_max and the speed falls to rest; it
    # rises at most by what the ramp allows (ax_max^2 / (2 jerk) = 3.3 m/s).
    ax = trace.column("cmd_ax_mps2")
    assert np.min(ax[stopping]) == pytest.approx(-cfg.ax_max_mps2)
    assert np.max(vx[first:]) <= vx[first] + cfg.ax_max_mps2 ** 2 / (2 * cfg.ax_rate_max_mps3) + 0.1
    # Past the plan the steering goes (at its rate limit) to the reference's steering.
    front, ref_front = trace.column("cmd_steer_front_rad"), trace.column("ref_steer_front_rad")
    rate_step = cfg.steer_rate_max_radps * cfg.ts_s
    for k in stopping[1:]:
        expected = np.clip(ref_front[k], front[k - 1] - rate_step, front[k - 1] + rate_step)
        assert front[k] == pytest.approx(expected, abs=1e-12)
    assert np.max(trace.column("deviation_m")) < 0.5 * sturn.road.width_m + sturn.road.shoulder_m


def test_a_configured_streak_length_stops_sooner(inject):
    scenario = load_scenario("sturn", overrides=["duration_s=30", "mpc.failure_streak_max=5"])
    inject(from_call=101)
    result = simulate(scenario=scenario, controller=CONTROLLER, plant="bicycle")
    statuses = result.trace.column("solver_status")
    assert result.status == "controller_failed"
    assert np.flatnonzero(statuses == "stopping")[0] == 100 + 5
    assert result.metrics["qp_failures"] == 5


def test_huge_weights_fail_every_qp_and_end_controller_failed(sturn, params):
    """q = 1e308 (which scenarios reject, see docs/bounds.md) overflows H, so every QP fails;
    built directly, the controller stops the car instead of replaying an input until the
    timeout. (At q = 1e300 H is finite and DAQP, on the least-distance form, solves about half
    of the steps and reports the others infeasible: failures the fallback covers.)"""
    cfg = sturn.controller_config(CONTROLLER)
    huge = MpcConfig(**{**{f: getattr(cfg, f) for f in cfg.__dataclass_fields__}, "q": (1e308,) * 6})
    world = build_world(scenario=sturn, controller=CONTROLLER, plant="bicycle")
    world.controller = MpcController(model="dynamic", steering="4ws", params=params, config=huge,
                                     path=reference_path(world.path), speed_mps=sturn.speed_mps)
    result = world.run()
    assert result.status == "controller_failed"
    assert result.metrics["qp_failures"] == cfg.hc
    assert np.all(np.isfinite(result.trace.column("cmd_ax_mps2")))


def test_failure_streak_max_is_validated():
    with pytest.raises(controller_module.ConfigError,
                       match=r"^controller\.failure_streak_max: must be an integer with "
                             r"1 <= failure_streak_max <= hp \(24\), got 25$"):
        MpcConfig(q=(1, 1, 1, 1), r=(1, 1), failure_streak_max=25)
