"""Dynamic bicycle with steering-servo lag and tyre relaxation as augmented states.

The plain dynamic bicycle (mpc.models.DynamicBicycle) turns a steering command into tyre force
at once. A real corner module does not: its servo follows the command with a first-order lag
(time constant tau), and the tyre builds its side force over a relaxation length sigma, so the
force-producing slip angle lags the kinematic one with the time constant sigma / vx (Pacejka,
*Tire and Vehicle Dynamics*, ch. 7). At 13.89 m/s with tau 0.03 s and sigma 0.4 m the two lags
add ~60 ms, which at 1-3 Hz is 20-60 degrees of phase the plain model does not see.

State (``state_names``): the six of the dynamic bicycle [vx, psi, X, Y, vy, r], then the
actual steering angle of each steered axle (delta_f, and delta_r for 4WS), then the relaxed
slip angles alpha_f, alpha_r (same sign convention as DynamicBicycle: alpha = atan2(vy + l r,
vx) - delta, axle force F = -C alpha). Inputs are the commanded steering angles, as before.

One step of Ts (all functions take batches, z (..., nz), u (..., nu)):

* vehicle rows: forward Euler of eq 4.2 (heading from r, docs/design.md), with the axle forces from
  the slip angles' mean over the step (below) and the force directions from the actual
  steering angles at its start;
* servo rows, exact for a command held over the step: delta+ = a delta + (1 - a) delta_cmd,
  a = exp(-Ts / tau);
* slip rows, exponential in sigma / |vx| (stable at any speed, unlike Euler once
  Ts |vx| / sigma > 2): alpha+ = k + E (alpha - k), E = exp(-Ts |vx| / sigma), driven by the
  kinematic slip k = atan2(vy + lf r, vx) - delta_mean with the vehicle's motion held over the
  step and delta_mean the servo angle's mean over the step, c delta + (1 - c) delta_cmd with
  c = (tau / Ts)(1 - a). The slip's mean over the step is k + g (alpha - k), g = (1 - E) / x,
  x = Ts |vx| / sigma. Taking the forces from the mean, not from alpha at the step's start,
  matters: the start value makes each step's force one step's worth of relaxation late, an extra
  ~Ts/2 of delay, and on the MuJoCo car the dynamic-2WS MPC then chatters at ~10 Hz on the
  straight after the s-turn (rms steering rate over its last 3 s 0.086 rad/s, against 0.018
  with the mean).

The MPC cannot measure the augmented states; LagStateEstimator says how it knows them.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from mpc.lag_kernels import CONSTANT_NAMES as LAG_CONSTANT_NAMES
from mpc.lag_kernels import lag_jacobians, mean_factors
from mpc.models import DYNAMIC_STATES, DynamicPoint, SteeredBicycle
from mpc.params import LagParams, VehicleParams
from mpc.types import RoadFeel

ACTUATOR_MODELS = ("none", "lag")


def servo_state_names(*, four_wheel_steering: bool) -> tuple[str, ...]:
    """Names of a lag model's servo states: the actual angle of each steered axle."""
    return ("steer_front_actual_rad",) + (("steer_rear_actual_rad",) if four_wheel_steering else ())


def servo_coefficients(lag: LagParams, *, ts_s: float) -> tuple[float, float]:
    """(a, c): the servo's step factor exp(-Ts/tau) and its mean-angle weight (tau/Ts)(1 - a)."""
    a = math.exp(-ts_s / lag.steer_servo_time_constant_s)
    return a, lag.steer_servo_time_constant_s / ts_s * (1.0 - a)


def exponential_factors(x: np.ndarray, *, dx_dvx: np.ndarray):
    """(E, dE/dvx, g, dg/dvx): a first-order lag's step factor E = exp(-x) and the mean factor
    g = (1 - E) / x of its state over the step (x: the step over the time constant; a series
    where (1 - e^-x) / x would lose its digits, mpc.lag_kernels.mean_factor), and their
    derivatives through dx/dvx."""
    x = np.asarray(x, dtype=float)
    decay = np.exp(-x)
    mean, d_mean = np.empty_like(decay), np.empty_like(decay)
    mean_factors(x.reshape(-1), np.expm1(-x).reshape(-1), decay.reshape(-1), mean.reshape(-1), d_mean.reshape(-1))
    return decay, -dx_dvx * decay, mean, d_mean * dx_dvx


@dataclasses.dataclass(frozen=True)
class LaggedDynamicBicycle(DynamicPoint, SteeredBicycle):
    """DynamicBicycle plus servo and tyre-relaxation states; see the module docstring. Its
    measured states (state_vector) are the dynamic bicycle's six; the augmented ones come from
    LagStateEstimator."""

    params: VehicleParams
    lag: LagParams
    four_wheel_steering: bool = False
    mass_kg: float | None = None

    kind = "dynamic"

    @property
    def state_names(self) -> tuple[str, ...]:
        return (DYNAMIC_STATES + servo_state_names(four_wheel_steering=self.four_wheel_steering)
                + ("slip_front_rad", "slip_rear_rad"))

    @property
    def n_physical(self) -> int:
        """Number of leading states that are the dynamic bicycle's own (measured) ones."""
        return len(DYNAMIC_STATES)

    # Column indices of the augmented states.
    @property
    def _i_df(self) -> int:
        return 6

    @property
    def _i_af(self) -> int:
        return 8 if self.four_wheel_steering else 7

    def _relaxation(self, vx: np.ndarray, ts_s: float):
        """(E, dE/dvx, g, dg/dvx): the slip's step factor exp(-x) and mean factor (1 - E) / x
        with x = Ts |vx| / sigma, and their derivatives."""
        dx_dvx = ts_s / self.lag.lateral_relaxation_length_m * np.sign(vx)
        x = ts_s * np.abs(vx) / self.lag.lateral_relaxation_length_m
        return exponential_factors(x, dx_dvx=dx_dvx)

    def _unpack(self, z: np.ndarray, u: np.ndarray):
        vx, yaw, vy, r = z[..., 0], z[..., 1], z[..., 4], z[..., 5]
        delta_f = z[..., self._i_df]
        alpha_f, alpha_r = z[..., self._i_af], z[..., self._i_af + 1]
        cmd_f = u[..., 1]
        if self.four_wheel_steering:
            delta_r, cmd_r = z[..., 7], u[..., 2]
        else:
            delta_r = cmd_r = np.zeros_like(delta_f)
        return vx, yaw, vy, r, delta_f, delta_r, alpha_f, alpha_r, cmd_f, cmd_r

    def step(self, z: np.ndarray, u: np.ndarray, *, ts_s: float, feel: RoadFeel | None = None) -> np.ndarray:
        """z(k+1) from z(k) (..., nz) and u(k) (..., nu), road forces included."""
        p = self.params
        m = self.model_mass_kg
        vx, yaw, vy, r, delta_f, delta_r, alpha_f, alpha_r, cmd_f, cmd_r = self._unpack(z, u)
        _, c = servo_coefficients(self.lag, ts_s=ts_s)
        _, _, mean, _ = self._relaxation(vx, ts_s)
        kin_f = np.arctan2(vy + p.lf_m * r, vx) - (c * delta_f + (1.0 - c) * cmd_f)
        kin_r = np.arctan2(vy - p.lr_m * r, vx) - (c * delta_r + (1.0 - c) * cmd_r)
        force_f = -p.cornering_stiffness_front_npr * (kin_f + mean * (alpha_f - kin_f))
        force_r = -p.cornering_stiffness_rear_npr * (kin_r + mean * (alpha_r - kin_r))
        slope_n = m * p.gravity_mps2 * np.sin(feel.grade_rad) if feel else 0.0
        bank_n = m * p.gravity_mps2 * np.sin(feel.bank_rad) if feel else 0.0
        drag = 0.5 * p.air_density_kgpm3 * p.drag_coefficient * p.frontal_area_m2 * vx * np.abs(vx)
        resistance = drag + m * p.gravity_mps2 * p.rolling_resistance_coeff * np.sign(vx)
        vx_dot = u[..., 0] + (-force_f * np.sin(delta_f) - force_r * np.sin(delta_r)
                              - resistance - slope_n) / m + r * vy
        vy_dot = (force_f * np.cos(delta_f) + force_r * np.cos(delta_r) + bank_n) / m - r * vx
        yaw_acc = (p.lf_m * force_f * np.cos(delta_f) - p.lr_m * force_r * np.cos(delta_r)) / p.yaw_inertia_kgm2
        x_dot = vx * np.cos(yaw) - vy * np.sin(yaw)
        y_dot = vx * np.sin(yaw) + vy * np.cos(yaw)
        physical = z[..., :6] + ts_s * np.stack([vx_dot, r, x_dot, y_dot, vy_dot, yaw_acc], axis=-1)
        return np.concatenate([physical, self.lag_step(z, u, ts_s=ts_s)], axis=-1)

    def lag_step(self, z: np.ndarray, u: np.ndarray, *, ts_s: float) -> np.ndarray:
        """The augmented part of step(z, u) alone (..., nz - 6): servo and slip rows."""
        p = self.params
        vx, _, vy, r, delta_f, delta_r, alpha_f, alpha_r, cmd_f, cmd_r = self._unpack(z, u)
        a, c = servo_coefficients(self.lag, ts_s=ts_s)
        decay = np.exp(-ts_s * np.abs(vx) / self.lag.lateral_relaxation_length_m)
        kin_f = np.arctan2(vy + p.lf_m * r, vx) - (c * delta_f + (1.0 - c) * cmd_f)
        kin_r = np.arctan2(vy - p.lr_m * r, vx) - (c * delta_r + (1.0 - c) * cmd_r)
        columns = [a * delta_f + (1.0 - a) * cmd_f]
        if self.four_wheel_steering:
            columns.append(a * delta_r + (1.0 - a) * cmd_r)
        columns += [kin_f + decay * (alpha_f - kin_f), kin_r + decay * (alpha_r - kin_r)]
        return np.stack(columns, axis=-1)

    def jacobians(self, z: np.ndarray, u: np.ndarray, *, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
        """A = d step / dz, shape (..., nz, nz); B = d step / du, shape (..., nz, nu)
        (mpc.lag_kernels). Road forces are constant in z and u, so they drop out."""
        return lag_jacobians(z, u, constants=self._jacobian_constants(ts_s), i_df=self._i_df, i_af=self._i_af,
                             four_wheel_steering=self.four_wheel_steering, ts_s=ts_s)

    def _jacobian_constants(self, ts_s: float) -> np.ndarray:
        """mpc.lag_kernels.CONSTANT_NAMES' values for this model and period (kept: the MPC
        asks every step)."""
        known = self._constants_by_period.get(ts_s)
        if known is not None:
            return known
        p = self.params
        servo, c = servo_coefficients(self.lag, ts_s=ts_s)
        values = {"mass_kg": self.model_mass_kg, "cornering_stiffness_front_npr": p.cornering_stiffness_front_npr,
                  "cornering_stiffness_rear_npr": p.cornering_stiffness_rear_npr, "lf_m": p.lf_m, "lr_m": p.lr_m,
                  "yaw_inertia_kgm2": p.yaw_inertia_kgm2,
                  # multiplied left to right, as the expression it replaced did
                  "drag_slope_nspm": p.air_density_kgpm3 * p.drag_coefficient * p.frontal_area_m2,
                  "servo_factor": servo, "servo_mean_weight": c,
                  "relaxation_length_m": self.lag.lateral_relaxation_length_m}
        self._constants_by_period[ts_s] = np.array([values[name] for name in LAG_CONSTANT_NAMES])
        return self._constants_by_period[ts_s]

    @functools.cached_property
    def _constants_by_period(self) -> dict[float, np.ndarray]:
        return {}

    def reference_states(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """Augmented references (hp + 1, nz) from the dynamic references (hp + 1, 6), (hp, nu).

        Each row's lag states are their steady state under that row's inputs: the servo at the
        steering reference, the slip at the kinematic slip of the reference motion (the last
        row takes the last inputs).
        """
        p = self.params
        n, n_steer = len(states), inputs.shape[1] - 1
        out = np.empty((n, 6 + n_steer + 2))
        out[:, :6] = states
        out[:-1, 6:6 + n_steer] = inputs[:, 1:]
        out[-1, 6:6 + n_steer] = inputs[-1, 1:]
        vx, vy, r = states[:, 0], states[:, 4], states[:, 5]
        out[:, -2] = np.arctan2(vy + p.lf_m * r, vx) - out[:, 6]
        out[:, -1] = np.arctan2(vy - p.lr_m * r, vx) - (out[:, 7] if self.four_wheel_steering else 0.0)
        return out


class LagStates:
    """The lag states a lag-aware MPC cannot measure, kept beside the measured ones: zero at
    reset (the car at rest, straight ahead), moved on by the subclass's `advance(measured,
    command)` after each control step."""

    def __init__(self, model, *, ts_s: float) -> None:
        self._model = model
        self._ts_s = ts_s
        self.reset()

    def reset(self) -> None:
        self._lag_states = np.zeros(len(self._model.state_names) - self._model.n_physical)

    @property
    def lag_states(self) -> np.ndarray:
        """Current estimate of the lag states, in state_names order after the measured ones."""
        return self._lag_states.copy()

    def set_lag_states(self, lag_states: np.ndarray) -> None:
        """Replace the estimate (a delay-compensating MPC's prediction through its delay)."""
        self._lag_states = np.array(lag_states, dtype=float)

    def augmented(self, measured: np.ndarray) -> np.ndarray:
        """The full model state (nz,) from the measured states (n_physical,) of state_vector."""
        return np.concatenate([measured, self._lag_states])


class LagStateEstimator(LagStates):
    """What the MPC knows of the lag states it cannot measure.

    Servo angles: exactly, by running the servo's first-order lag on the commands the
    controller itself issued (the servo starts at rest, straight ahead, like the car at reset).
    Slip angles: propagated by the model's slip rows from the measured vehicle state of the
    previous step and the estimated servo angle, starting from zero (a car at rest has no slip).
    So after each step, `advance` moves the estimate one control period on.
    """

    def advance(self, measured: np.ndarray, command: np.ndarray) -> None:
        """Move the estimate on by one control period in which `command` (nu,) was applied:
        LaggedDynamicBicycle.lag_step on plain floats (on one-element arrays numpy's per-call
        overhead cost ~60 us a control step, a tenth of the plain MPC's whole step). A model
        predicted in sub-steps (mpc.models.SubStepped) moves the vehicle within the period, so
        there its own step from the augmented state gives the lag states."""
        model = self._model
        if model.prediction_substeps > 1:
            z = model.step(self.augmented(measured), np.asarray(command, dtype=float), ts_s=self._ts_s)
            self._lag_states = z[model.n_physical:]
            return
        p, ts_s = model.params, self._ts_s
        vx, _, _, _, vy, r = measured.tolist()
        a, c = servo_coefficients(model.lag, ts_s=ts_s)
        decay = math.exp(-ts_s * abs(vx) / model.lag.lateral_relaxation_length_m)
        lag_states = self._lag_states.tolist()
        n_steer = len(command) - 1
        steer, slip = lag_states[:n_steer], lag_states[n_steer:]
        commands = command.tolist()[1:]
        mean_steer = [c * s + (1.0 - c) * u for s, u in zip(steer, commands)] + [0.0]
        kin_f = math.atan2(vy + p.lf_m * r, vx) - mean_steer[0]
        kin_r = math.atan2(vy - p.lr_m * r, vx) - mean_steer[1]
        self._lag_states = np.array([a * s + (1.0 - a) * u for s, u in zip(steer, commands)]
                                    + [kin_f + decay * (slip[0] - kin_f), kin_r + decay * (slip[1] - kin_r)])


__all__ = ["ACTUATOR_MODELS", "LaggedDynamicBicycle", "LagStateEstimator", "LagStates", "exponential_factors",
           "servo_coefficients", "servo_state_names"]
