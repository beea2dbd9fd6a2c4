"""The closed loop: the only place where plant, sensors and controller meet.

Every Ts: read the plant's true state, measure it through the sensors (noise, latency), ask the
controller for a command, record a trace row, hold the command on the plant for Ts (after the
scenario's actuation dead time, rcvsim.loop.dead_time). The loop ends when the vehicle reaches the
end of the path (`completed`), the plant reports `off_road` or `diverged`, the scenario's time
limit passes (`timeout`), the car stops making progress along the path for STALL_WINDOW_S while
its reference asks it to move (`stalled`, with where and why), the user interrupts
(`interrupted`) or the controller gives up and has
braked the car to rest (`controller_failed`: its steps say `stopping`; the run goes on, braking,
until |vx| <= STOP_SPEED_MPS or vx changes sign, and a car that reaches the end of the path while
braking is not `completed`). It never raises for what the simulation does; the trace so far is
always returned.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from pathlib import Path as FilePath
from typing import Protocol

import numpy as np

from mpc.controller import STOP_SPEED_MPS, Controller, ControllerStep
from mpc.params import VehicleParams
from mpc.types import VehicleState
from rcvsim.estimation.consistency import estimation_metrics
from rcvsim.estimation.ekf import Estimate
from rcvsim.inputs.scenario import Scenario
from rcvsim.loop.dead_time import DeadTime
from rcvsim.loop.estimation import ESTIMATION_COLUMNS, Estimation
from rcvsim.loop.metrics import compute_metrics
from rcvsim.loop.sensors import Sensors
from rcvsim.loop.stall_window import StallWindow
from rcvsim.loop.trace import Trace
from rcvsim.loop.world import start_state
from rcvsim.paths.path import Path, Projection
from rcvsim.plants.base import Plant, PlantObservation, PlantStatus
from rcvsim.road.road import Road
from rcvsim.util.blas_threads import single_threaded_blas
from rcvsim.util.signals import StepInterrupted

END_TOLERANCE_M = 0.5
# A car that gains less than STALL_PROGRESS_M along the path in STALL_WINDOW_S while its
# reference speed is above STALL_REFERENCE_MPS is stalled: it would only sit out the time limit
# (the issue-21 runs that braked to rest before a kink and waited 120 s as `timeout`).
STALL_WINDOW_S = 10.0
STALL_PROGRESS_M = 0.5
STALL_REFERENCE_MPS = 0.5


class StepObserver(Protocol):
    """Optional per-step hook (recorders, video): called after each trace row is written."""

    def on_step(self, *, index: int, observation: PlantObservation, step: ControllerStep,
                plant: Plant) -> None: ...


class RunRecorder(StepObserver, Protocol):
    """A StepObserver that writes an output of its own (the Rerun recording, the video): the run's
    end finishes it (the trace and metrics in hand; a recorder uses what it needs of them and
    returns the file it wrote, or None) or, when the run or its files fail, aborts it (no
    partial output stays)."""

    def finish(self, *, trace: Trace, metrics: dict) -> FilePath | None: ...

    def abort(self) -> None: ...


@dataclasses.dataclass
class RunResult:
    """What one closed-loop run gives: the trace (one row a control period), the metrics
    (metrics.json's keys, docs/cli.md), the status (one of rcvsim.loop.metrics.STATUSES:
    completed, off_road, diverged, timeout, stalled, interrupted, controller_failed) and a
    sentence saying why the run ended."""

    trace: Trace
    metrics: dict
    status: str
    status_reason: str
    # A plug-in whose step raised: the full traceback ("at t = ... s: Traceback ..."), else "".
    controller_error: str = ""


class ClosedLoop:
    """The loop's state between control periods, one period at a time: `begin()`, then
    `period(controller)` until one returns True. run_closed_loop drives it with the scenario's
    controller, rcvsim.gym with a plug-in wrapper whose step returns the agent's action; both
    call the same two methods, so an episode is a run.

    A period (`period`): the controller's step on the measured state (timed against the
    scenario's controller_deadline), `apply(step)` (trace row, observers, stall and safe-stop
    checks, the command held on the plant through the dead time), then the next period's
    `check_end()` (the plant's status, the end of the path, the user) and `measure()`; after
    max_steps periods the time limit. progress (the fraction of the path, of the period's start)
    is reported after each period whose apply did not end the run; stop_requested is polled
    before each period."""

    def __init__(self, *, scenario: Scenario, plant: Plant, road: Road, params: VehicleParams, ts_s: float,
                 seed: int | None = None, observers: tuple[StepObserver, ...] = (),
                 progress: Callable[[float], None] | None = None,
                 stop_requested: Callable[[], bool] | None = None) -> None:
        self.scenario = scenario
        self.plant = plant
        self.path: Path = road.centreline
        self.params = params
        self.ts_s = ts_s
        self.observers = observers
        self._report_progress = progress
        self._stop_requested = stop_requested
        deadline = scenario.controller_deadline
        self.budget_s = deadline.budget_s(ts_s) if deadline.enabled else math.inf
        # The controller's steps: how many, how many over budget_s, the slowest [s].
        self.steps = self.deadline_misses = 0
        self.worst_step_s = 0.0
        self.last_step: ControllerStep | None = None
        self.max_steps = int(math.ceil(scenario.duration_s / ts_s))
        rng = np.random.default_rng(scenario.seed if seed is None else seed)
        self.sensors = Sensors(scenario.noise, rng=rng, ts_s=ts_s)
        self._dead_time = DeadTime(delay_s=scenario.noise.actuation_delay_s, ts_s=ts_s)
        # estimator: ekf: the car's channels and the EKF replace the thesis's sensors for the
        # controller (self.sensors then draws nothing); `estimate` is the EKF's latest output.
        self.estimation = (Estimation(scenario.noise.channels, rng=rng, ts_s=ts_s, params=params,
                                      surface=road.surface, plant_name=getattr(plant, "name", ""),
                                      integrator_lead_s=getattr(plant, "integrator_lead_s", 0.0))
                           if scenario.estimator == "ekf" else None)
        self.estimate: Estimate | None = None
        self._estimation_row: dict = {}
        self.trace = Trace(extra_columns=ESTIMATION_COLUMNS if self.estimation is not None else ())
        self.k = 0
        self.observation: PlantObservation | None = None
        self.projection: Projection | None = None
        self.measured: VehicleState | None = None     # what the controller gets
        self._raw_measured: VehicleState | None = None
        self.status, self.reason = "timeout", f"time limit {scenario.duration_s:g} s reached"
        self._hint: int | None = None
        self._stop_from_vx_mps: float | None = None   # true vx when the controller started stopping
        self.failure_reason = ""
        # (time, path s, reference speed) of the last STALL_WINDOW_S of steps, for the stall test.
        self._progress = StallWindow()

    @property
    def time_s(self) -> float:
        return self.k * self.ts_s

    def begin(self) -> bool:
        """The plant at the scenario's start pose, projected and measured; True (status and
        reason set) if the run ends before its first period."""
        self.observation = self.plant.reset(initial_state=start_state(self.scenario, self.path))
        if self.check_end():
            return True
        self.measure()
        return False

    def period(self, controller: Controller) -> bool:
        """One control period from the measured state (the class docstring); True when the run
        has ended (status and reason set). The step taken is `last_step`."""
        s_m = self.projection.s_m
        # Wall-clock time of the step as the loop sees it (a plug-in's includes the pipe).
        started = time.perf_counter()
        step = controller.step(self.measured, time_s=self.time_s)
        took_s = time.perf_counter() - started
        self.steps += 1
        self.worst_step_s = max(self.worst_step_s, took_s)
        self.deadline_misses += took_s > self.budget_s
        self.last_step = step
        if self.apply(step):
            return True
        if self._report_progress is not None:
            self._report_progress(min(s_m / self.path.length_m, 1.0))
        if self.k >= self.max_steps:
            self._time_limit_reached()
            return True
        if self.check_end():
            return True
        self.measure()
        return False

    def check_end(self) -> bool:
        """Project the true state on the path; True (status and reason set) if the run ends here."""
        observation = self.observation
        true = observation.state
        self.projection = projection = self.path.project(true.x_m, true.y_m, hint_index=self._hint)
        self._hint = projection.index
        if observation.status is not PlantStatus.OK:
            self.status, self.reason = observation.status.value, observation.status_reason
            if self.failure_reason:
                self.reason += f" (while braking to a stop: {self.failure_reason})"
            return True
        if self._stop_from_vx_mps is None and projection.s_m >= self.path.length_m - END_TOLERANCE_M:
            self.status, self.reason = "completed", "reached the end of the path"
            return True
        if self._stop_requested is not None and self._stop_requested():
            self.status, self.reason = "interrupted", "interrupted by the user"
            return True
        return False

    def measure(self) -> VehicleState:
        """The state the controller gets: the sensors' measurement, or the EKF's estimate."""
        if self.estimation is not None:
            self.estimate, self._raw_measured, self._estimation_row = self.estimation.measure(self.observation)
            self.measured = self.estimate.state
            return self.measured
        self.measured = self._raw_measured = self.sensors.measure(self.observation.state)
        return self.measured

    def apply(self, step: ControllerStep) -> bool:
        """Record step k, hold its command on the plant for Ts; True if the run ends at once
        (a stopping controller has braked the car to rest)."""
        # The trace's meas_ columns are the sensors' readings (the estimate has its own columns).
        observation, true, measured, projection = self.observation, self.observation.state, self._raw_measured, \
            self.projection
        params, trace, t = self.params, self.trace, self.time_s
        ref_states = step.reference_states
        names = step.state_names
        ref0 = dict(zip(names, ref_states[0])) if len(ref_states) else {}
        ref_u = step.reference_inputs[0] if len(step.reference_inputs) else np.zeros(3)
        wheels = observation.wheels
        row = {
            "time_s": t,
            "x_m": true.x_m, "y_m": true.y_m, "yaw_rad": true.yaw_rad, "vx_mps": true.vx_mps,
            "vy_mps": true.vy_mps, "yaw_rate_radps": true.yaw_rate_radps,
            "meas_x_m": measured.x_m, "meas_y_m": measured.y_m, "meas_yaw_rad": measured.yaw_rad,
            "meas_vx_mps": measured.vx_mps, "meas_vy_mps": measured.vy_mps,
            "meas_yaw_rate_radps": measured.yaw_rate_radps,
            "cmd_ax_mps2": step.command.ax_mps2, "cmd_steer_front_rad": step.command.steer_front_rad,
            "cmd_steer_rear_rad": step.command.steer_rear_rad,
            "applied_steer_front_rad": observation.applied.steer_front_rad,
            "applied_steer_rear_rad": observation.applied.steer_rear_rad,
            "ref_x_m": ref0.get("x_m", math.nan), "ref_y_m": ref0.get("y_m", math.nan),
            "ref_yaw_rad": ref0.get("yaw_rad", math.nan), "ref_vx_mps": ref0.get("vx_mps", math.nan),
            "ref_vy_mps": ref0.get("vy_mps", 0.0),
            "ref_ax_mps2": float(ref_u[0]) if len(ref_u) else math.nan,
            "ref_yaw_rate_radps": ref0.get("yaw_rate_radps", _kinematic_yaw_rate(ref0, ref_u, params)),
            "ref_steer_front_rad": float(ref_u[1]) if len(ref_u) > 1 else math.nan,
            "ref_steer_rear_rad": float(ref_u[2]) if len(ref_u) > 2 else 0.0,
            "deviation_m": projection.distance_m, "path_s_m": projection.s_m,
            "ay_mps2": observation.ay_mps2, "vy_dot_mps2": observation.vy_dot_mps2,
            "grade_rad": observation.grade_rad, "bank_rad": observation.bank_rad,
            "solve_time_ms": 1e3 * step.solve_time_s, "step_time_ms": 1e3 * step.step_time_s,
            "qp_iterations": step.qp_iterations, "solver_status": step.solver_status,
            "fallback": step.fallback,
            "saturated_wheels": sum(w.saturated for w in wheels),
        }
        row.update(self._estimation_row)
        if wheels and not trace.wheel_names:
            trace.wheel_names = tuple(w.name for w in wheels)
        wheel_array = (np.array([[w.slip_angle_rad, w.slip_ratio, w.normal_load_n, float(w.saturated)]
                                 for w in wheels]) if wheels else None)
        trace.append(row, prediction_xy=_xy(step.predicted_states, names),
                     reference_xy=_xy(ref_states, names), wheels=wheel_array)
        for observer in self.observers:
            observer.on_step(index=self.k, observation=observation, step=step, plant=self.plant)
        if not step.stopping and self._stalled(t, projection.s_m, row["ref_vx_mps"], true.vx_mps):
            return True
        if step.stopping:
            self.failure_reason = step.failure_reason
            if self._stop_from_vx_mps is None:
                self._stop_from_vx_mps = true.vx_mps
            if abs(true.vx_mps) <= STOP_SPEED_MPS or true.vx_mps * self._stop_from_vx_mps <= 0.0:
                self.status = "controller_failed"
                self.reason = f"{self.failure_reason}; braked to a stop at t = {t:.2f} s"
                return True
        for command, duration_s in self._dead_time.segments(step.command):
            observation = self.plant.advance(command, duration_s=duration_s)
            if observation.status is not PlantStatus.OK:
                break
        self.observation = observation
        self.k += 1
        return False

    def _stalled(self, t: float, s_m: float, ref_vx_mps: float, vx_mps: float) -> bool:
        """True (status stalled, reason set) when the last STALL_WINDOW_S gained less than
        STALL_PROGRESS_M of path while the reference asked for more than STALL_REFERENCE_MPS
        throughout. A controller without a speed reference (NaN) is asked for the top speed."""
        ref = self.scenario.speed_mps if math.isnan(ref_vx_mps) else ref_vx_mps
        window = self._progress
        window.push(t_s=t, s_m=s_m, ref_mps=ref)
        if t - window.time_s(0) < STALL_WINDOW_S:
            return False
        while len(window) > 1 and t - window.time_s(1) >= STALL_WINDOW_S:
            window.drop_oldest()
        gained = s_m - window.min_s_m
        lowest_ref = window.min_ref_mps
        if gained >= STALL_PROGRESS_M or lowest_ref <= STALL_REFERENCE_MPS:
            return False
        back = window.max_s_m - s_m
        motion = (f"rolled back {back:.1f} m" if back > STALL_PROGRESS_M else f"stood at {vx_mps:+.2f} m/s")
        self.status = "stalled"
        self.reason = (f"no progress for {STALL_WINDOW_S:g} s at s = {s_m:.1f} m of {self.path.length_m:.1f} m "
                       f"(t = {t:.1f} s): the reference asks at least {lowest_ref:.1f} m/s, the car {motion}")
        return True

    def _time_limit_reached(self) -> None:
        """The loop ran max_steps periods: status timeout (with the safe stop's reason, if any)."""
        if self.failure_reason:
            self.reason += f" while braking to a stop ({self.failure_reason})"

    def metrics(self, *, wall_time_s: float) -> dict:
        metrics = compute_metrics(self.trace, status=self.status, status_reason=self.reason, ts_s=self.ts_s,
                                  wall_time_s=wall_time_s)
        if self.estimation is not None:
            metrics["estimator"] = "ekf"
            metrics.update(estimation_metrics(self.trace.arrays(), ts_s=self.ts_s))
            metrics["gnss_fixes_dropped"] = self.estimation.ekf.stale_fixes
        return metrics


def run_closed_loop(*, scenario: Scenario, controller: Controller, plant: Plant, road: Road,
                    params: VehicleParams, seed: int | None = None,
                    observers: tuple[StepObserver, ...] = (),
                    progress: Callable[[float], None] | None = None,
                    stop_requested: Callable[[], bool] | None = None) -> RunResult:
    """Drive `plant` with `controller` along the scenario's road; see the module docstring.

    stop_requested: polled before every step; True ends the run `interrupted` (the CLI's
    signal handlers set it instead of raising, so no interrupt can land outside the loop).
    """
    loop = ClosedLoop(scenario=scenario, plant=plant, road=road, params=params, ts_s=controller.config.ts_s,
                      seed=seed, observers=observers, progress=progress, stop_requested=stop_requested)
    blas = single_threaded_blas()   # restored when the loop ends, however it ends
    wall_start = time.perf_counter()
    try:
        controller.reset()
        ended = loop.begin()
        while not ended:
            ended = loop.period(controller)
    except (KeyboardInterrupt, StepInterrupted):
        loop.status, loop.reason = "interrupted", "interrupted by the user"
    finally:
        blas.restore_original_limits()
    metrics = loop.metrics(wall_time_s=time.perf_counter() - wall_start)
    metrics.update(deadline_metrics(enabled=scenario.controller_deadline.enabled, budget_s=loop.budget_s,
                                    misses=loop.deadline_misses, worst_s=loop.worst_step_s if loop.steps else None,
                                    hard_limit_s=getattr(getattr(controller, "inner", None), "hard_limit_s", None)))
    return RunResult(trace=loop.trace, metrics=metrics, status=loop.status, status_reason=loop.reason,
                     controller_error=getattr(controller, "failure_traceback", ""))


def deadline_metrics(*, enabled: bool, budget_s: float, misses: int, worst_s: float | None,
                     hard_limit_s: float | None) -> dict:
    """metrics.json's deadline keys (rcvsim.inputs.deadline): the budget [s] and the steps over it
    (None when the deadline is disabled), the slowest step's wall-clock time [s] (None without a
    step) and the hard limit [s] of a plug-in in its own process (None in-process)."""
    return {"deadline_budget_s": budget_s if enabled else None, "deadline_misses": misses if enabled else None,
            "worst_step_time_s": worst_s, "deadline_hard_limit_s": hard_limit_s}


def _xy(states: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    if states.size == 0 or "x_m" not in names:
        return np.empty((0, 2))
    return states[:, [names.index("x_m"), names.index("y_m")]].copy()


def _kinematic_yaw_rate(ref: dict, ref_u: np.ndarray, params: VehicleParams) -> float:
    """Yaw-rate reference for kinematic controllers (they have no yaw-rate state): eq 4.4."""
    if "vx_mps" not in ref or len(ref_u) < 2:
        return math.nan
    rear = ref_u[2] if len(ref_u) > 2 else 0.0
    return float(ref["vx_mps"] * (math.tan(ref_u[1]) - math.tan(rear)) / params.wheelbase_m)
