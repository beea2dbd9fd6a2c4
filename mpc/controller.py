"""The controller interface and the thesis's LTV MPC path-following controllers."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Protocol

import numpy as np

from mpc.condensed import QP_BYTES_MAX, build_qp, condensed_qp_bytes, constraint_matrix
from mpc.models import make_model
from mpc.params import VehicleParams
from mpc.reference import ReferenceGenerator, ReferencePath
from mpc.solvers import QpStatus, make_backend
from mpc.types import Command, VehicleState


def clip_to_limits(u: np.ndarray, *, u_prev: np.ndarray, u_max: np.ndarray,
                   rate_max_per_step: np.ndarray) -> np.ndarray:
    """Clip u to |u| <= u_max and |u - u_prev| <= rate_max_per_step, elementwise."""
    lo = np.maximum(-u_max, u_prev - rate_max_per_step)
    hi = np.minimum(u_max, u_prev + rate_max_per_step)
    return np.clip(u, lo, hi)


class ConfigError(ValueError):
    """A controller configuration value is invalid; the message names the field."""


def check_positive_fields(config, names) -> None:
    """Raise ConfigError naming the first field of `names` that is not a positive finite number."""
    for name in names:
        value = getattr(config, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or value <= 0:
            raise ConfigError(f"controller.{name}: must be a positive number, got {value!r}")


@dataclasses.dataclass(frozen=True)
class ControllerStep:
    """What a controller returns each control period.

    predicted_states / reference_states: (hp + 1, nz) absolute states in `state_names` order
    (row 0 is the current one); empty for controllers without a prediction.
    """

    command: Command
    solver_status: str
    solve_time_s: float
    step_time_s: float
    fallback: bool = False
    qp_iterations: int = 0
    reference_index: int = 0
    state_names: tuple[str, ...] = ()
    predicted_states: np.ndarray = dataclasses.field(default_factory=lambda: np.empty((0, 0)))
    reference_states: np.ndarray = dataclasses.field(default_factory=lambda: np.empty((0, 0)))
    reference_inputs: np.ndarray = dataclasses.field(default_factory=lambda: np.empty((0, 0)))


class Controller(Protocol):
    name: str

    def reset(self) -> None:
        """Forget everything from a previous run."""

    def step(self, measured: VehicleState, *, time_s: float) -> ControllerStep:
        """Compute the command for the coming control period from the measured state."""


KINEMATIC_POINTS = ("cog", "rear_axle")


@dataclasses.dataclass(frozen=True)
class MpcConfig:
    """Tuning and limits of one MPC. Rates are per second; q, p, r are diagonals.

    p = None uses p = q (the thesis's Q = P). reference_differences: where eq 4.3-4.6 take
    their differences, "horizon" (between the selected points) or "path" (between neighbouring
    path points; keeps a recorded path's averaged headings), see mpc.reference.
    kinematic_point: the body point a kinematic model's X, Y describe, see MpcController.
    """

    q: tuple[float, ...]
    r: tuple[float, ...]
    p: tuple[float, ...] | None = None
    ts_s: float = 0.03
    hp: int = 24
    hc: int = 19
    ax_max_mps2: float = 2.45
    ax_rate_max_mps3: float = 0.9
    steer_max_rad: float = 0.24
    steer_rate_max_radps: float = 0.8
    rear_steer_rate_max_radps: float | None = None
    rear_steer_reference: str = "zero"
    reference_differences: str = "horizon"
    kinematic_point: str = "cog"
    solver: str = "osqp"

    def __post_init__(self) -> None:
        check_positive_fields(self, ("ts_s", "ax_max_mps2", "ax_rate_max_mps3", "steer_max_rad",
                                     "steer_rate_max_radps"))
        if self.rear_steer_rate_max_radps is not None and not self.rear_steer_rate_max_radps > 0:
            raise ConfigError(f"controller.rear_steer_rate_max_radps: must be a positive number, "
                              f"got {self.rear_steer_rate_max_radps!r}")
        if self.kinematic_point not in KINEMATIC_POINTS:
            raise ConfigError(f"controller.kinematic_point: unknown {self.kinematic_point!r}; "
                              f"accepted: {', '.join(KINEMATIC_POINTS)}")
        if not (isinstance(self.hp, int) and self.hp >= 1):
            raise ConfigError(f"controller.hp: must be an integer >= 1, got {self.hp!r}")
        if not (isinstance(self.hc, int) and 1 <= self.hc <= self.hp):
            raise ConfigError(f"controller.hc: must be an integer with 1 <= hc <= hp ({self.hp}), got {self.hc!r}")
        for name in ("q", "r", "p"):
            values = getattr(self, name)
            if values is None:
                continue
            if not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in values):
                raise ConfigError(f"controller.{name}: weights must be positive numbers, got {list(values)}")


MODEL_KINDS = ("kinematic", "dynamic")
STEERING_KINDS = ("2ws", "4ws")


class MpcController:
    """LTV MPC of thesis §4.1: linearise along the references, solve the condensed QP.

    The first input of the optimal sequence is applied. If the QP is not solved, the
    controller applies the shifted remainder of its last good plan (clipped to the limits) and
    counts the event in `fallback_count`; it never returns NaN or an out-of-bound command.

    config.kinematic_point: the body point a kinematic model's X, Y describe, "cog" (the thesis)
    or "rear_axle" (DESIGN.md: of a 2WS car only the rear axle moves along the heading).
    With "rear_axle" the measured CoG state is converted to the rear axle and the reference
    positions are put lr behind the path points along the reference heading, so the CoG is
    still what follows the path; predictions are reported for the CoG. The closest reference
    point is found from the CoG either way.
    """

    def __init__(self, *, model: str, steering: str, params: VehicleParams, config: MpcConfig,
                 path: ReferencePath, speed_mps: float, model_mass_kg: float | None = None,
                 printed_heading: bool = False) -> None:
        if model not in MODEL_KINDS:
            raise ConfigError(f"controller model: unknown {model!r}; accepted: {', '.join(MODEL_KINDS)}")
        if steering not in STEERING_KINDS:
            raise ConfigError(f"controller steering: unknown {steering!r}; accepted: {', '.join(STEERING_KINDS)}")
        self.name = f"{model}-{steering}"
        four_ws = steering == "4ws"
        # Body point of the model's X, Y, metres behind the CoG (0 for dynamic models).
        self._point_behind_cog_m = (params.lr_m if model == "kinematic" and config.kinematic_point == "rear_axle"
                                    else 0.0)
        self._model = make_model(model, params=params, four_wheel_steering=four_ws,
                                 mass_kg=model_mass_kg, printed_heading=printed_heading,
                                 point_behind_cog_m=self._point_behind_cog_m)
        self._config = config
        nz, nu = len(self._model.state_names), len(self._model.input_names)
        qp_bytes = condensed_qp_bytes(hp=config.hp, hc=config.hc, nz=nz, nu=nu)
        if qp_bytes > QP_BYTES_MAX:   # refuse before anything of that size is allocated
            raise ConfigError(f"controller.hp: the condensed QP of hp {config.hp}, hc {config.hc} needs "
                              f"~{qp_bytes / 2**20:.4g} MiB, over the budget of {QP_BYTES_MAX / 2**20:.4g} MiB; "
                              f"lower hp or hc")
        p = config.q if config.p is None else config.p
        for label, values, size in (("q", config.q, nz), ("p", p, nz), ("r", config.r, nu)):
            if len(values) != size:
                raise ConfigError(f"controller.{label}: {self.name} needs {size} weights "
                                  f"({', '.join(self._model.input_names if label == 'r' else self._model.state_names)}), "
                                  f"got {len(values)}")
        self._q = np.asarray(config.q, dtype=float)
        self._p = np.asarray(p, dtype=float)
        self._r = np.asarray(config.r, dtype=float)
        steer_max = min(config.steer_max_rad, params.steer_max_rad)
        rear_rate = config.rear_steer_rate_max_radps or config.steer_rate_max_radps
        u_max = [config.ax_max_mps2, steer_max] + ([steer_max] if four_ws else [])
        rate_max = [config.ax_rate_max_mps3, config.steer_rate_max_radps] + ([rear_rate] if four_ws else [])
        self._u_max = np.asarray(u_max)
        self._rate_max_step = np.asarray(rate_max) * config.ts_s
        self._reference = ReferenceGenerator(
            path, wheelbase_m=params.wheelbase_m, ts_s=config.ts_s, horizon=config.hp,
            speed_mps=speed_mps, dynamic=model == "dynamic", four_wheel_steering=four_ws,
            rear_steer_reference=config.rear_steer_reference,
            differences=config.reference_differences)
        self._backend_name = config.solver
        self._a_constraints = constraint_matrix(hc=config.hc, nu=nu)
        self._backend = make_backend(config.solver, self._a_constraints)
        self.reset()

    @property
    def model(self):
        return self._model

    @property
    def config(self) -> MpcConfig:
        return self._config

    def reset(self) -> None:
        nu = len(self._model.input_names)
        self._u_prev = np.zeros(nu)
        self._plan: np.ndarray | None = None     # (hc, nu) absolute inputs of the last good plan
        self._plan_age = 0
        self.fallback_count = 0
        self._reference.reset()
        self._backend = make_backend(self._backend_name, self._a_constraints)

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return clip_to_limits(u, u_prev=self._u_prev, u_max=self._u_max, rate_max_per_step=self._rate_max_step)

    def step(self, measured: VehicleState, *, time_s: float) -> ControllerStep:
        start = time.perf_counter()
        cfg = self._config
        ref = self._reference.generate(measured)
        cog_reference_states = ref.states
        if self._point_behind_cog_m:
            ref = dataclasses.replace(ref, states=self._model.moved_along_heading(
                ref.states, distance_m=-self._point_behind_cog_m))
        z_now = self._model.state_vector(measured)
        z_error = z_now - ref.states[0]
        a, b = self._model.jacobians(ref.states[:-1], ref.inputs, ts_s=cfg.ts_s)
        qp = build_qp(a=a, b=b, z0_error=z_error, hc=cfg.hc, q_diag=self._q, p_diag=self._p,
                      r_diag=self._r, u_ref=ref.inputs, u_prev=self._u_prev,
                      u_min=-self._u_max, u_max=self._u_max,
                      rate_min_per_step=-self._rate_max_step, rate_max_per_step=self._rate_max_step)
        solution = self._backend.solve(qp.hessian, qp.gradient, qp.lower, qp.upper)
        nu = len(self._model.input_names)
        if solution.ok:
            u_error = solution.x.reshape(cfg.hc, nu)
            self._plan = u_error + ref.inputs[: cfg.hc]
            self._plan_age = 0
            u = self._plan[0]
            predicted = np.vstack([z_now, ref.states[1:] + (qp.phi @ z_error + qp.gamma @ solution.x
                                                             ).reshape(cfg.hp, -1)])
            if self._point_behind_cog_m:
                predicted = self._model.moved_along_heading(predicted, distance_m=self._point_behind_cog_m)
            fallback = False
        else:
            self.fallback_count += 1
            self._plan_age += 1
            if self._plan is None:
                u = self._u_prev.copy()
            else:
                u = self._plan[min(self._plan_age, cfg.hc - 1)]
            predicted = np.empty((0, len(z_now)))
            fallback = True
        u = self._clip(u)
        self._u_prev = u
        command = Command(ax_mps2=float(u[0]), steer_front_rad=float(u[1]),
                          steer_rear_rad=float(u[2]) if nu == 3 else 0.0)
        return ControllerStep(
            command=command, solver_status=solution.status.value, solve_time_s=solution.solve_time_s,
            step_time_s=time.perf_counter() - start, fallback=fallback,
            qp_iterations=solution.iterations, reference_index=ref.closest_index,
            state_names=self._model.state_names, predicted_states=predicted,
            reference_states=cog_reference_states, reference_inputs=ref.inputs)


__all__ = ["Controller", "ControllerStep", "MpcConfig", "MpcController", "ConfigError", "QpStatus"]
