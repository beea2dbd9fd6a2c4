"""Discrete bicycle models of the thesis (eq 4.1, 4.2, 4.8-4.11) with analytic Jacobians.

Both models are forward-Euler discretisations z(k+1) = z(k) + Ts * f(z(k), u(k)) of the
continuous equations, with the corrections listed in docs/design.md:

* rear steering is measured like the front (positive turns the wheel left), so yaw rate is
  vx (tan df - tan dr) / L and the rear lateral force enters the longitudinal balance as
  -Fr sin(dr);
* the dynamic model integrates heading from its yaw-rate state, psi(k+1) = psi(k) + r Ts;
* rolling resistance carries sign(vx) and drag uses vx|vx| (still air).

State vectors are ordered as the thesis orders them (``state_names``); inputs are
[ax, delta_f] for 2WS and [ax, delta_f, delta_r] for 4WS (``input_names``). All functions take
batches: z has shape (..., nz) and u shape (..., nu).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from typing import Any

import numpy as np

from mpc.dynamic_kernels import CONSTANT_NAMES, dynamic_derivatives, dynamic_jacobians
from mpc.errors import MpcInputError
from mpc.params import VehicleParams
from mpc.types import RoadFeel, VehicleState

KINEMATIC_STATES = ("vx_mps", "yaw_rad", "x_m", "y_m")
DYNAMIC_STATES = ("vx_mps", "yaw_rad", "x_m", "y_m", "vy_mps", "yaw_rate_radps")
INPUTS_2WS = ("ax_mps2", "steer_front_rad")
INPUTS_4WS = ("ax_mps2", "steer_front_rad", "steer_rear_rad")


def _inputs(u: np.ndarray, four_wheel_steering: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ax = u[..., 0]
    delta_f = u[..., 1]
    delta_r = u[..., 2] if four_wheel_steering else np.zeros_like(delta_f)
    return ax, delta_f, delta_r


class SteeredBicycle:
    """What every bicycle prediction model derives from its fields: its inputs from
    `four_wheel_steering` and, for those with a `mass_kg` override, the mass it divides by."""

    # One step a period, the thesis's discretisation (SubStepped predicts in more).
    prediction_substeps = 1

    @property
    def input_names(self) -> tuple[str, ...]:
        return INPUTS_4WS if self.four_wheel_steering else INPUTS_2WS

    @property
    def model_mass_kg(self) -> float:
        return self.params.mass_kg if getattr(self, "mass_kg", None) is None else self.mass_kg


class KinematicPoint:
    """The measured states of a kinematic bicycle whose X, Y are the body point
    `point_behind_cog_m` behind the CoG, and the move of a state's X, Y along its heading."""

    def state_vector(self, state: VehicleState) -> np.ndarray:
        """(4,): vx, yaw, and X, Y of the model's point."""
        back = self.point_behind_cog_m
        return np.array([state.vx_mps, state.yaw_rad, state.x_m - back * math.cos(state.yaw_rad),
                         state.y_m - back * math.sin(state.yaw_rad)])

    def moved_along_heading(self, states: np.ndarray, *, distance_m: float) -> np.ndarray:
        """Copy of states (..., nz) with X, Y moved distance_m along each row's heading."""
        out = np.array(states, dtype=float)
        out[..., 2] += distance_m * np.cos(out[..., 1])
        out[..., 3] += distance_m * np.sin(out[..., 1])
        return out


class DynamicPoint:
    """The measured states of a dynamic bicycle, whose X, Y are the CoG's."""

    def state_vector(self, state: VehicleState) -> np.ndarray:
        """(6,): vx, yaw, X, Y, vy, yaw rate."""
        return np.array([state.vx_mps, state.yaw_rad, state.x_m, state.y_m,
                         state.vy_mps, state.yaw_rate_radps])


@dataclasses.dataclass(frozen=True)
class KinematicBicycle(KinematicPoint, SteeredBicycle):
    """Kinematic bicycle (eq 4.1): the point (X, Y) moves along the heading, without side slip.

    Of a 2WS car that holds for the rear axle, not the CoG, which slips sideways in a turn
    (docs/design.md). point_behind_cog_m says which body point X, Y are: 0 takes the CoG as the
    thesis does, params.lr_m the rear axle. state_vector converts a CoG state to that point.
    """

    params: VehicleParams
    four_wheel_steering: bool = False
    point_behind_cog_m: float = 0.0

    kind = "kinematic"

    @property
    def state_names(self) -> tuple[str, ...]:
        return KINEMATIC_STATES


    def derivatives(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Continuous-time f(z, u), shape like z."""
        vx, yaw = z[..., 0], z[..., 1]
        ax, delta_f, delta_r = _inputs(u, self.four_wheel_steering)
        yaw_rate = vx * (np.tan(delta_f) - np.tan(delta_r)) / self.params.wheelbase_m
        return np.stack([ax, yaw_rate, vx * np.cos(yaw), vx * np.sin(yaw)], axis=-1)

    def step(self, z: np.ndarray, u: np.ndarray, *, ts_s: float) -> np.ndarray:
        return z + ts_s * self.derivatives(z, u)

    def jacobians(self, z: np.ndarray, u: np.ndarray, *, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
        """A = d step / dz, shape (..., 4, 4); B = d step / du, shape (..., 4, nu)."""
        vx, yaw = z[..., 0], z[..., 1]
        _, delta_f, delta_r = _inputs(u, self.four_wheel_steering)
        wheelbase = self.params.wheelbase_m
        batch = z.shape[:-1]
        a = np.zeros(batch + (4, 4))
        a[..., 1, 0] = (np.tan(delta_f) - np.tan(delta_r)) / wheelbase
        a[..., 2, 0] = np.cos(yaw)
        a[..., 2, 1] = -vx * np.sin(yaw)
        a[..., 3, 0] = np.sin(yaw)
        a[..., 3, 1] = vx * np.cos(yaw)
        b = np.zeros(batch + (4, len(self.input_names)))
        b[..., 0, 0] = 1.0
        b[..., 1, 1] = vx / (wheelbase * np.cos(delta_f) ** 2)
        if self.four_wheel_steering:
            b[..., 1, 2] = -vx / (wheelbase * np.cos(delta_r) ** 2)
        a *= ts_s
        a += np.eye(4)
        b *= ts_s
        return a, b



@dataclasses.dataclass(frozen=True)
class DynamicBicycle(DynamicPoint, SteeredBicycle):
    """Dynamic bicycle with linear tyres (eq 4.2) plus bank and slope forces (eq 4.8-4.11).

    mass_kg defaults to params.mass_kg; the reproduction plant passes params.thesis_mass_kg
    (m + mj, as printed in eq 4.2). printed_heading=True integrates heading with the kinematic
    relation of eq 4.2b as printed, instead of from the yaw-rate state (the correction of
    docs/design.md); it exists only to reproduce the thesis's numbers.
    """

    params: VehicleParams
    four_wheel_steering: bool = False
    mass_kg: float | None = None
    printed_heading: bool = False

    kind = "dynamic"

    @property
    def state_names(self) -> tuple[str, ...]:
        return DYNAMIC_STATES

    def derivatives(self, z: np.ndarray, u: np.ndarray, *, feel: RoadFeel | None = None) -> np.ndarray:
        """Continuous-time f(z, u) including road forces; shape like z (mpc.dynamic_kernels)."""
        p = self.params
        m = self.model_mass_kg
        slope_n = m * p.gravity_mps2 * np.sin(feel.grade_rad) if feel else 0.0
        bank_n = m * p.gravity_mps2 * np.sin(feel.bank_rad) if feel else 0.0
        return dynamic_derivatives(z, u, constants=self._jacobian_constants,
                                   four_wheel_steering=self.four_wheel_steering,
                                   printed_heading=self.printed_heading, slope_n=slope_n, bank_n=bank_n)

    def step(self, z: np.ndarray, u: np.ndarray, *, ts_s: float, feel: RoadFeel | None = None) -> np.ndarray:
        """One period: forward Euler in `substeps` sub-steps (one from ~5 m/s up)."""
        n = int(np.max(self.substeps(z[..., 0], ts_s=ts_s)))
        h = ts_s / n
        for _ in range(n):
            z = z + h * self.derivatives(z, u, feel=feel)
        return z

    def jacobians(self, z: np.ndarray, u: np.ndarray, *, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
        """A = d step / dz, shape (..., 6, 6); B = d step / du, shape (..., 6, nu), of `step`
        with the linearisation point held over its sub-steps (exact for one sub-step)."""
        # The sub-step count falls with speed, so one at the lowest speed is one everywhere.
        a, b, discretised = dynamic_jacobians(
            z, u, constants=self._jacobian_constants, four_wheel_steering=self.four_wheel_steering,
            printed_heading=self.printed_heading, ts_s=ts_s,
            substeps_of=self._substeps_at)
        if discretised:
            return a, b
        return _substepped(a, b, substeps=self.substeps(z[..., 0], ts_s=ts_s), ts_s=ts_s)

    def continuous_jacobians(self, z: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """d f / dz, shape (..., 6, 6), and d f / du, shape (..., 6, nu), of `derivatives`
        (mpc.dynamic_kernels). Road forces are constant in z and u, so they drop out."""
        a, b, _ = dynamic_jacobians(z, u, constants=self._jacobian_constants,
                                    four_wheel_steering=self.four_wheel_steering,
                                    printed_heading=self.printed_heading)
        return a, b

    @functools.cached_property
    def _jacobian_constants(self) -> np.ndarray:
        """mpc.dynamic_kernels.CONSTANT_NAMES' values for this model."""
        p = self.params
        # The drag's slope d(0.5 rho cd A vx|vx|)/dvx = rho cd A |vx|: its factor multiplied
        # left to right, as the expression it replaces did.
        drag_slope = p.air_density_kgpm3 * p.drag_coefficient * p.frontal_area_m2
        values = {"mass_kg": self.model_mass_kg, "cornering_stiffness_front_npr": p.cornering_stiffness_front_npr,
                  "cornering_stiffness_rear_npr": p.cornering_stiffness_rear_npr, "lf_m": p.lf_m, "lr_m": p.lr_m,
                  "yaw_inertia_kgm2": p.yaw_inertia_kgm2, "drag_slope_nspm": drag_slope,
                  "wheelbase_m": p.wheelbase_m,
                  # resistance_n's factors, multiplied left to right as there
                  "drag_force_nps2pm2": 0.5 * p.air_density_kgpm3 * p.drag_coefficient * p.frontal_area_m2,
                  "rolling_force_n": self.model_mass_kg * p.gravity_mps2 * p.rolling_resistance_coeff}
        return np.array([values[name] for name in CONSTANT_NAMES])

    def substeps(self, vx_mps: np.ndarray, *, ts_s: float) -> np.ndarray:
        """Euler sub-steps per period at each linearisation speed, shape like vx_mps.

        The lateral modes decay with time constants ~ m vx / (Cf + Cr) and Jz vx / (Cf lf^2 +
        Cr lr^2); forward Euler over a period longer than twice that is unstable (below ~2.2 m/s
        at Ts = 0.03 s, docs/design.md), and a prediction model that diverges cannot steer. So the
        period is split into sub-steps no longer than the faster time constant; from ~5 m/s up
        (the thesis's speeds) it is one step, the thesis's discretisation.
        """
        p = self.params
        c = p.cornering_stiffness_front_npr + p.cornering_stiffness_rear_npr
        c_yaw = p.cornering_stiffness_front_npr * p.lf_m ** 2 + p.cornering_stiffness_rear_npr * p.lr_m ** 2
        speed = np.maximum(np.abs(np.asarray(vx_mps, dtype=float)), MIN_LINEARISATION_SPEED_MPS)
        tau = np.minimum(self.model_mass_kg * speed / c, p.yaw_inertia_kgm2 * speed / c_yaw)
        return np.maximum(np.ceil(ts_s / tau - 1e-9), 1).astype(int)

    @functools.cached_property
    def _substep_stiffness(self) -> tuple[float, float]:
        """substeps' (Cf + Cr, Cf lf^2 + Cr lr^2), once (_substeps_at runs every MPC step)."""
        p = self.params
        return (p.cornering_stiffness_front_npr + p.cornering_stiffness_rear_npr,
                p.cornering_stiffness_front_npr * p.lf_m ** 2 + p.cornering_stiffness_rear_npr * p.lr_m ** 2)

    def _substeps_at(self, speed_mps: float, *, ts_s: float) -> int:
        """substeps for one speed >= 0 in Python floats (the same operations, the same count)."""
        c, c_yaw = self._substep_stiffness
        speed = max(speed_mps, MIN_LINEARISATION_SPEED_MPS)
        tau = min(self.model_mass_kg * speed / c, self.params.yaw_inertia_kgm2 * speed / c_yaw)
        return max(math.ceil(ts_s / tau - 1e-9), 1)


# Below this speed the sub-step count is held (a car at rest has no lateral dynamics to resolve).
MIN_LINEARISATION_SPEED_MPS = 0.5


def _substepped(a_c: np.ndarray, b_c: np.ndarray, *, substeps: np.ndarray,
                ts_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete A, B of n Euler sub-steps of h = ts / n at a fixed linearisation point:
    A = (I + h Ac)^n, B = sum_{i<n} (I + h Ac)^i h Bc. a_c, b_c: (..., nz, nz), (..., nz, nu).
    Stages with the same n are stepped together, so the cost is one batched matmul per
    sub-step of each distinct n, not a Python loop per stage."""
    nz, nu = a_c.shape[-1], b_c.shape[-1]
    flat_a, flat_b = a_c.reshape(-1, nz, nz), b_c.reshape(-1, nz, nu)
    counts = np.broadcast_to(substeps, a_c.shape[:-2]).reshape(-1)
    out_a, out_b = np.empty_like(flat_a), np.empty_like(flat_b)
    for n in np.unique(counts):
        rows = np.flatnonzero(counts == n)
        h = ts_s / n
        step_a = np.eye(nz) + h * flat_a[rows]
        step_b = h * flat_b[rows]
        out_a[rows], out_b[rows] = chained(itertools.repeat((step_a, step_b), int(n)))
    return out_a.reshape(a_c.shape), out_b.reshape(b_c.shape)


def chained(latest_first) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of sub-steps z_(i+1) = A_i z_i + B_i u applied in turn, from their (A_i, B_i)
    (..., nz, nz), (..., nz, nu) given latest first: A = A_(n-1) ... A_0 and
    B = sum_i A_(n-1) ... A_(i+1) B_i. Right-multiplying from the latest keeps one running
    product and, for a repeated (A_h, B_h), is the power sum (I + h Ac)^i h Bc term by term."""
    steps = iter(latest_first)
    step_a, step_b = next(steps)
    power = np.broadcast_to(np.eye(step_a.shape[-1]), step_a.shape).copy()
    acc = np.zeros_like(step_b)
    while True:
        acc += power @ step_b
        power = power @ step_a
        following = next(steps, None)
        if following is None:
            return power, acc
        step_a, step_b = following


@dataclasses.dataclass(frozen=True)
class SubStepped:
    """A prediction model predicted in `prediction_substeps` equal sub-steps of each period
    (mpc.MpcConfig.prediction_substeps): its own step of Ts / n applied n times with the input
    held, so a model identified as a continuous-time one (rcvsim identify's fit) is predicted
    as one rather than by one forward-Euler step a period, whose X, Y move along the heading
    at the period's start. jacobians are the exact derivatives of that step: the model's
    own one-sub-step Jacobians at the sub-steps' states, chained (`chained`). Every other
    attribute (states, inputs, references, parameters) is the model's."""

    model: Any
    prediction_substeps: int

    def __post_init__(self) -> None:
        n = self.prediction_substeps
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise MpcInputError(f"prediction_substeps: must be an integer >= 1, got {n!r}")

    def __getattr__(self, name: str):
        # Only what the instance lacks comes here; dunders stay unforwarded (copy and pickle
        # probe for them before the fields exist).
        if name.startswith("__") or "model" not in self.__dict__:
            raise AttributeError(name)
        return getattr(self.__dict__["model"], name)

    def step(self, z: np.ndarray, u: np.ndarray, *, ts_s: float, **road) -> np.ndarray:
        """The model's step of ts_s / n, n times (road: its own keywords, e.g. feel)."""
        h = ts_s / self.prediction_substeps
        for _ in range(self.prediction_substeps):
            z = self.model.step(z, u, ts_s=h, **road)
        return z

    def jacobians(self, z: np.ndarray, u: np.ndarray, *, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
        """A = d step / dz (..., nz, nz), B = d step / du (..., nz, nu): one batched call of
        the model's jacobians at the n sub-steps' states. Road forces are constant in z and u,
        so they drop out of each sub-step's Jacobians; the sub-steps' states are taken without
        them, as the MPC linearises (without its road's feel)."""
        n, h = self.prediction_substeps, ts_s / self.prediction_substeps
        if n == 1:
            return self.model.jacobians(z, u, ts_s=ts_s)
        batch = np.broadcast_shapes(z.shape[:-1], u.shape[:-1])
        u_all = np.broadcast_to(u, (n,) + batch + u.shape[-1:])
        states = np.empty((n,) + batch + z.shape[-1:])
        states[0] = z
        for i in range(1, n):
            states[i] = self.model.step(states[i - 1], u_all[i - 1], ts_s=h)
        a, b = self.model.jacobians(states, u_all, ts_s=h)
        return chained(zip(a[::-1], b[::-1]))


PredictionModel = KinematicBicycle | DynamicBicycle


def make_model(kind: str, *, params: VehicleParams, four_wheel_steering: bool,
               mass_kg: float | None = None, printed_heading: bool = False,
               point_behind_cog_m: float = 0.0) -> PredictionModel:
    """Build a prediction model by kind: "kinematic" or "dynamic" (point_behind_cog_m: kinematic only)."""
    if kind == "kinematic":
        return KinematicBicycle(params=params, four_wheel_steering=four_wheel_steering,
                                point_behind_cog_m=point_behind_cog_m)
    if kind == "dynamic":
        return DynamicBicycle(params=params, four_wheel_steering=four_wheel_steering,
                              mass_kg=mass_kg, printed_heading=printed_heading)
    raise ValueError(f"model kind: unknown {kind!r}; accepted: kinematic, dynamic")
