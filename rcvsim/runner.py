"""The closed loop: the only place where plant, sensors and controller meet.

Every Ts: read the plant's true state, measure it through the sensors (noise, latency), ask the
controller for a command, record a trace row, hold the command on the plant for Ts (after the
scenario's actuation dead time, rcvsim.dead_time). The loop ends when the vehicle reaches the
end of the path (`completed`), the plant reports `off_road` or `diverged`, the scenario's time
limit passes (`timeout`), the user interrupts (`interrupted`) or the controller gives up and has
braked the car to rest (`controller_failed`: its steps say `stopping`; the run goes on, braking,
until |vx| <= STOP_SPEED_MPS or vx changes sign, and a car that reaches the end of the path while
braking is not `completed`). It never raises for what the simulation does; the trace so far is
always returned.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable, Protocol

import numpy as np

from mpc.controller import STOP_SPEED_MPS, Controller, ControllerStep
from mpc.params import VehicleParams
from rcvsim.blas_threads import single_threaded_blas
from rcvsim.dead_time import DeadTime
from rcvsim.metrics import compute_metrics
from rcvsim.path import Path
from rcvsim.plants.base import Plant, PlantObservation, PlantStatus
from rcvsim.road.road import Road
from rcvsim.scenario import Scenario
from rcvsim.sensors import Sensors
from rcvsim.trace import Trace
from rcvsim.world import start_state

END_TOLERANCE_M = 0.5


class StepObserver(Protocol):
    """Optional per-step hook (recorders, video): called after each trace row is written."""

    def on_step(self, *, index: int, observation: PlantObservation, step: ControllerStep,
                plant: Plant) -> None: ...


@dataclasses.dataclass
class RunResult:
    trace: Trace
    metrics: dict
    status: str
    status_reason: str


def run_closed_loop(*, scenario: Scenario, controller: Controller, plant: Plant, road: Road,
                    params: VehicleParams, seed: int | None = None,
                    observers: tuple[StepObserver, ...] = (),
                    progress: Callable[[float], None] | None = None,
                    stop_requested: Callable[[], bool] | None = None) -> RunResult:
    """Drive `plant` with `controller` along the scenario's road; see the module docstring.

    stop_requested: polled before every step; True ends the run `interrupted` (the CLI's
    signal handlers set it instead of raising, so no interrupt can land outside the loop).
    """
    path: Path = road.centreline
    ts_s = controller.config.ts_s
    rng = np.random.default_rng(scenario.seed if seed is None else seed)
    sensors = Sensors(scenario.noise, rng=rng, ts_s=ts_s)
    dead_time = DeadTime(delay_s=scenario.noise.actuation_delay_s, ts_s=ts_s)
    trace = Trace()
    controller.reset()
    observation = plant.reset(initial_state=start_state(scenario, path))
    status, reason = "timeout", f"time limit {scenario.duration_s:g} s reached"
    hint: int | None = None
    stop_from_vx_mps: float | None = None   # true vx when the controller started stopping
    failure_reason = ""
    max_steps = int(math.ceil(scenario.duration_s / ts_s))
    blas = single_threaded_blas()   # restored when the loop ends, however it ends
    wall_start = time.perf_counter()
    try:
        for k in range(max_steps):
            t = k * ts_s
            true = observation.state
            projection = path.project(true.x_m, true.y_m, hint_index=hint)
            hint = projection.index
            if observation.status is not PlantStatus.OK:
                status, reason = observation.status.value, observation.status_reason
                if failure_reason:
                    reason += f" (while braking to a stop: {failure_reason})"
                break
            if stop_from_vx_mps is None and projection.s_m >= path.length_m - END_TOLERANCE_M:
                status, reason = "completed", "reached the end of the path"
                break
            if stop_requested is not None and stop_requested():
                status, reason = "interrupted", "interrupted by the user"
                break
            measured = sensors.measure(true)
            step = controller.step(measured, time_s=t)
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
            if wheels and not trace.wheel_names:
                trace.wheel_names = tuple(w.name for w in wheels)
            wheel_array = (np.array([[w.slip_angle_rad, w.slip_ratio, w.normal_load_n, float(w.saturated)]
                                     for w in wheels]) if wheels else None)
            trace.append(row, prediction_xy=_xy(step.predicted_states, names),
                         reference_xy=_xy(ref_states, names), wheels=wheel_array)
            for observer in observers:
                observer.on_step(index=k, observation=observation, step=step, plant=plant)
            if step.stopping:
                failure_reason = step.failure_reason
                if stop_from_vx_mps is None:
                    stop_from_vx_mps = true.vx_mps
                if abs(true.vx_mps) <= STOP_SPEED_MPS or true.vx_mps * stop_from_vx_mps <= 0.0:
                    status, reason = "controller_failed", f"{failure_reason}; braked to a stop at t = {t:.2f} s"
                    break
            for command, duration_s in dead_time.segments(step.command):
                observation = plant.advance(command, duration_s=duration_s)
                if observation.status is not PlantStatus.OK:
                    break
            if progress is not None:
                progress(min(projection.s_m / path.length_m, 1.0))
        else:
            if failure_reason:
                reason += f" while braking to a stop ({failure_reason})"
    except KeyboardInterrupt:
        status, reason = "interrupted", "interrupted by the user"
    finally:
        blas.restore_original_limits()
    wall = time.perf_counter() - wall_start
    metrics = compute_metrics(trace, status=status, status_reason=reason, ts_s=ts_s, wall_time_s=wall)
    return RunResult(trace=trace, metrics=metrics, status=status, status_reason=reason)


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
