"""Geometric path-following baselines: pure pursuit and Stanley.

They implement the same Controller protocol as the MPCs, so any scenario and plant can run
them for comparison. Both steer the front wheels only and hold the speed reference with a
proportional longitudinal controller; every command respects the same angle and rate limits
as the MPCs.

* Pure pursuit (Coulter 1992): aim the rear axle at the path point one look-ahead distance
  ahead, delta = atan(2 L sin(alpha) / l_d), with l_d = max(l_min, t_la * vx).
* Stanley (Hoffmann et al. 2007): delta = heading error + atan(k e / (v_soft + vx)), with the
  cross-track error e measured at the front axle.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from mpc.controller import ConfigError, ControllerStep, MpcConfig, check_positive_fields, clip_to_limits
from mpc.params import VehicleParams
from mpc.reference import PathCursor, ReferencePath
from mpc.types import Command, VehicleState

BASELINE_NAMES = ("pure-pursuit", "stanley")
NO_QP = "no_qp"   # solver status of a controller that solves no QP
_STATE_NAMES = ("vx_mps", "yaw_rad", "x_m", "y_m")


@dataclasses.dataclass(frozen=True)
class BaselineConfig:
    """Tuning and limits of a baseline; rates per second.

    lookahead_time_s, lookahead_min_m: pure pursuit's look-ahead; stanley_gain,
    stanley_softening_mps: Stanley's cross-track gain and low-speed softening; speed_gain_1ps:
    ax = speed_gain (v_ref - vx). The period and the limits default to the MPC's (MpcConfig's
    fields' defaults).
    """

    ts_s: float = MpcConfig.ts_s
    lookahead_time_s: float = 0.8
    lookahead_min_m: float = 4.0
    stanley_gain: float = 1.0
    stanley_softening_mps: float = 1.0
    speed_gain_1ps: float = 1.0
    ax_max_mps2: float = MpcConfig.ax_max_mps2
    ax_rate_max_mps3: float = MpcConfig.ax_rate_max_mps3
    steer_max_rad: float = MpcConfig.steer_max_rad
    steer_rate_max_radps: float = MpcConfig.steer_rate_max_radps
    # Not a field: what the errors call this configuration (`<where>.ts_s: ...`; the scenario's
    # `baselines`), so no caller rewrites their text.
    where: dataclasses.InitVar[str] = "controller"

    def __post_init__(self, where: str) -> None:
        check_positive_fields(self, [field.name for field in dataclasses.fields(self)], where=where)


class GeometricController:
    """Pure pursuit or Stanley (by `name`) on a reference path."""

    def __init__(self, *, name: str, params: VehicleParams, config: BaselineConfig,
                 path: ReferencePath, speed_mps: float) -> None:
        if name not in BASELINE_NAMES:
            raise ConfigError(f"baseline: unknown {name!r}; accepted: {', '.join(BASELINE_NAMES)}")
        self.name = name
        self._params = params
        self._config = config
        self._path = path
        self._speed_mps = speed_mps
        self._cursor = PathCursor(path)
        steer_max = min(config.steer_max_rad, params.steer_max_rad)
        self._u_max = np.array([config.ax_max_mps2, steer_max])
        self._rate_max_step = np.array([config.ax_rate_max_mps3, config.steer_rate_max_radps]) * config.ts_s
        self.reset()

    @property
    def config(self) -> BaselineConfig:
        return self._config

    def reset(self) -> None:
        self._cursor.reset()
        self._u_prev = np.zeros(2)

    def _point(self, index: int) -> np.ndarray:
        return self._path.points_xy[min(max(index, 0), len(self._path) - 1)]

    def _steer_pure_pursuit(self, s: VehicleState, closest: int) -> tuple[float, int]:
        p = self._params
        cfg = self._config
        heading = np.array([math.cos(s.yaw_rad), math.sin(s.yaw_rad)])
        rear = np.array([s.x_m, s.y_m]) - p.lr_m * heading
        lookahead_m = max(cfg.lookahead_min_m, cfg.lookahead_time_s * s.vx_mps)
        target = closest + int(round(lookahead_m / self._path.spacing_m))
        to_target = self._point(target) - rear
        alpha = math.atan2(to_target[1], to_target[0]) - s.yaw_rad
        distance = max(float(np.hypot(*to_target)), 1e-6)
        return math.atan2(2.0 * p.wheelbase_m * math.sin(alpha), distance), target

    def _steer_stanley(self, s: VehicleState) -> tuple[float, int]:
        p = self._params
        cfg = self._config
        front = np.array([s.x_m + p.lf_m * math.cos(s.yaw_rad), s.y_m + p.lf_m * math.sin(s.yaw_rad)])
        # The front axle's own closest point (the cursor tracks the CoG; the front axle is
        # lf ahead of it).
        index = self._cursor.closest_index(*front)
        path_heading = float(self._path.heading_rad[index])
        offset = front - self._point(index)
        # > 0 when the front axle is left of the path.
        cross_track = -math.sin(path_heading) * offset[0] + math.cos(path_heading) * offset[1]
        heading_error = math.atan2(math.sin(path_heading - s.yaw_rad), math.cos(path_heading - s.yaw_rad))
        steer = heading_error + math.atan2(-cfg.stanley_gain * cross_track,
                                           cfg.stanley_softening_mps + max(s.vx_mps, 0.0))
        return steer, index

    def step(self, measured: VehicleState, *, time_s: float) -> ControllerStep:
        start = time.perf_counter()
        if self.name == "pure-pursuit":
            closest = self._cursor.closest_index(measured.x_m, measured.y_m)
            steer, target = self._steer_pure_pursuit(measured, closest)
        else:
            steer, target = self._steer_stanley(measured)
            closest = target
        # The path's speed profile when it has one (plus its rate as a feed-forward), else the
        # constant reference.
        speed_ref = self._path.speed_at(closest, self._speed_mps)
        ax = self._path.accel_at(closest) + self._config.speed_gain_1ps * (speed_ref - measured.vx_mps)
        u = clip_to_limits(np.array([ax, steer]), u_prev=self._u_prev, u_max=self._u_max,
                           rate_max_per_step=self._rate_max_step)
        self._u_prev = u
        heading = float(self._path.heading_rad[closest])
        offset = 2.0 * math.pi * round((measured.yaw_rad - heading) / (2.0 * math.pi))
        curvature = float(self._path.heading_step_rad[closest]) / self._path.spacing_m
        here, aim = self._point(closest), self._point(target)
        reference_states = np.array([[speed_ref, heading + offset, here[0], here[1]],
                                     [self._path.speed_at(min(target, len(self._path) - 1), self._speed_mps),
                                      heading + offset,
                                      aim[0], aim[1]]])
        reference_inputs = np.array([[self._path.accel_at(closest),
                                      math.atan(self._params.wheelbase_m * curvature)]])
        return ControllerStep(
            command=Command(ax_mps2=float(u[0]), steer_front_rad=float(u[1]), steer_rear_rad=0.0),
            solver_status=NO_QP, solve_time_s=0.0, step_time_s=time.perf_counter() - start,
            reference_index=closest, state_names=_STATE_NAMES, reference_states=reference_states,
            reference_inputs=reference_inputs)
