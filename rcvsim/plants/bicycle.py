"""The thesis's own simulator (§4.6) as a plant.

Below `switch_speed_mps` (5 m/s) the vehicle follows a kinematic model (eq 4.1, with the side slip
of the CoG, see below), above it the dynamic model with bank and slope forces (eq 4.2, 4.8-4.11,
corrected as in docs/design.md), both forward Euler at `step_s`, held for each control period.
step_s defaults to the control period: the thesis simulated its discrete models at Ts (its v̇y
values are reproduced only that way). Mass is m + mj as printed in eq 4.2.

steer_offset_rad: the front wheels stand this much left of what is commanded (a misaligned
steering, for the MPCs' steering-offset estimation, mpc.steer_offset_time_constant_s); 0 by
default.

printed_heading=True integrates heading with eq 4.2b as printed (kinematic relation) instead
of from the yaw-rate state; the thesis's tables come from that version, so `reproduce` uses it.

Low-speed regime and hand-over: below the switch speed the lateral modes of the dynamic model
are faster than the step (time constant ~m vx / (Cf + Cr), 0.03 s at 5 m/s), which is why
forward Euler at Ts diverges there. The plant then keeps them at their equilibrium (a
quasi-steady, singular-perturbation reduction): vy and the yaw rate r are the values at which
the dynamic model's v̇y and ṙ vanish for the current vx, steering and bank (the linear
steady-state bicycle, refined by Newton steps on the nonlinear model). vx follows eq 4.1
(v̇x = ax, no resistance), heading the dynamic model's heading rate at that equilibrium (r, or
the kinematic relation with printed_heading), and X, Y the CoG velocity including the side slip.
As vx -> 0 this tends to the kinematic bicycle at the CoG: r = vx (tan df - tan dr) / L and
vy = vx (lr tan df + lf tan dr) / L.
Switching up, the dynamic model therefore starts at its own equilibrium (v̇y = ṙ = 0 for a
held command), so vy, r and ay = v̇y + r vx are continuous; switching down, vy and r are set to
the equilibrium, which the dynamic state has converged to within its ~0.03 s time constant.
(Starting the dynamic model from vy = 0 and the kinematic r, as before, made vy jump by its
whole side slip in one step: rcv_track_15kph at 5 m/s had max |v̇y| 13.8 m/s² and left the
road; now 1.9 m/s², completed.)
"""

from __future__ import annotations

import math

import numpy as np

from mpc.models import DynamicBicycle
from mpc.params import VehicleParams
from mpc.types import Command, RoadFeel, VehicleState
from rcvsim.plants.base import PlantObservation, PlantStatus

VX, YAW, X, Y, VY, YAW_RATE = range(6)   # dynamic state layout of mpc.models, private here
# vy and r as a slice (they are neighbours): a view where a fancy index copied, ~3 us a Newton step.
_LATERAL = slice(VY, YAW_RATE + 1)
NEWTON_STEPS = 3                # from the linear solution: quadratic convergence, residual ~1e-12
NEWTON_MIN_SPEED_MPS = 0.1


class BicyclePlant:
    """The thesis's simulator (the module docstring): the dynamic bicycle of eq 4.2 above
    switch_speed_mps [m/s], its quasi-steady equilibrium below, forward Euler at step_s [s]
    (default: one step per advance, i.e. the control period). State z (6,): vx [m/s], yaw
    [rad], X, Y [m], vy [m/s], yaw rate [rad/s]; mass_kg: the model mass (default the thesis's
    m + mj). Steering (plus steer_offset_rad in front) and ax act as commanded, with no
    actuator lag; the road gives bank and slope forces and the off-road check. Implements
    rcvsim.plants.base.Plant.
    """

    name = "bicycle"

    def __init__(self, *, params: VehicleParams, road, step_s: float | None = None,
                 switch_speed_mps: float = 5.0, mass_kg: float | None = None,
                 printed_heading: bool = False, steer_offset_rad: float = 0.0) -> None:
        if step_s is not None and not (step_s > 0 and math.isfinite(step_s)):
            raise ValueError(f"plant.step_s: must be a positive number, got {step_s!r}")
        self._params = params
        self._road = road
        self._step_s = step_s
        self._switch_speed_mps = switch_speed_mps
        self._steer_offset_rad = steer_offset_rad
        mass = params.thesis_mass_kg if mass_kg is None else mass_kg
        self._dynamic = DynamicBicycle(params=params, four_wheel_steering=True, mass_kg=mass,
                                       printed_heading=printed_heading)
        self._z = np.zeros(6)
        self._time_s = 0.0
        self._road_hint: int | None = None  # centre-line index of the last projection

    @property
    def mass_kg(self) -> float:
        return self._dynamic.model_mass_kg

    def reset(self, *, initial_state: VehicleState) -> PlantObservation:
        s = initial_state
        self._z = np.array([s.vx_mps, s.yaw_rad, s.x_m, s.y_m, s.vy_mps, s.yaw_rate_radps], dtype=float)
        self._time_s = 0.0
        self._road_hint = None
        return self._observe(Command(0.0, 0.0, 0.0), vy_dot=0.0, ay=0.0,
                             feel=self._feel())

    def _feel(self) -> RoadFeel:
        z = self._z
        return self._road.surface.feel(x_m=float(z[X]), y_m=float(z[Y]), yaw_rad=float(z[YAW]))

    def advance(self, command: Command, *, duration_s: float) -> PlantObservation:
        step_s = duration_s if self._step_s is None else self._step_s
        n_steps = max(int(round(duration_s / step_s)), 1)
        dt = duration_s / n_steps
        u = np.array([command.ax_mps2, command.steer_front_rad + self._steer_offset_rad, command.steer_rear_rad])
        vy_dot = ay = 0.0
        feel = RoadFeel()
        for _ in range(n_steps):
            z = self._z
            feel = self._feel()
            if z[VX] < self._switch_speed_mps:
                z_eq = self._with_lateral_equilibrium(z, u, feel)
                derivative = self._dynamic.derivatives(z_eq, u, feel=feel)
                derivative[VX] = u[0]          # eq 4.1: no resistance below the switch speed
                self._z = self._with_lateral_equilibrium(z_eq + dt * derivative, u, feel)
                vy_dot = float((self._z[VY] - z[VY]) / dt)
                ay = vy_dot + z_eq[YAW_RATE] * z_eq[VX]
            else:
                derivative = self._dynamic.derivatives(z, u, feel=feel)
                self._z = z + dt * derivative
                vy_dot = float(derivative[VY])
                ay = vy_dot + z[YAW_RATE] * z[VX]
            self._time_s += dt
            if not np.isfinite(self._z).all():
                break
        return self._observe(command, vy_dot=vy_dot, ay=ay, feel=feel)

    def _with_lateral_equilibrium(self, z: np.ndarray, u: np.ndarray, feel: RoadFeel) -> np.ndarray:
        """Copy of z (6,) with vy, r at the dynamic model's equilibrium for z's vx, inputs u (3,)
        and the road feel: v̇y = ṙ = 0, to ~1e-9 m/s² after the Newton steps."""
        p = self._params
        m = self._dynamic.model_mass_kg
        vx = float(z[VX])
        delta_f, delta_r = float(u[1]), float(u[2])
        cf, cr, lf, lr, wheelbase = (p.cornering_stiffness_front_npr, p.cornering_stiffness_rear_npr,
                                     p.lf_m, p.lr_m, p.wheelbase_m)
        # Linear bicycle in steady state: yaw balance lf Ff = lr Fr, lateral balance
        # Ff + Fr + Fb = m vx r, slip angles (vy + lf r) / vx - df and (vy - lr r) / vx - dr.
        bank_n = m * p.gravity_mps2 * math.sin(feel.bank_rad)
        understeer = m / wheelbase * (lr / cf - lf / cr)
        yaw_rate = vx * (delta_f - delta_r + understeer * bank_n / m) / (wheelbase + understeer * vx * vx)
        rear_force = lf * (m * vx * yaw_rate - bank_n) / wheelbase
        vy = vx * (delta_r - rear_force / cr) + lr * yaw_rate
        out = np.array(z, dtype=float)
        out[VY], out[YAW_RATE] = vy, yaw_rate
        if vx < NEWTON_MIN_SPEED_MPS:     # slip angles are 0/0 at rest; the linear values are ~0 there
            return out
        for _ in range(NEWTON_STEPS):     # the nonlinear model: atan slip angles, cos(delta) projections
            residual = self._dynamic.derivatives(out, u, feel=feel)[_LATERAL]
            a, _ = self._dynamic.continuous_jacobians(out, u)
            out[_LATERAL] -= np.linalg.solve(a[_LATERAL, _LATERAL], residual)
        return out

    def _observe(self, applied: Command, *, vy_dot: float, ay: float, feel: RoadFeel) -> PlantObservation:
        z = self._z.tolist()
        status, reason = PlantStatus.OK, ""
        if not all(map(math.isfinite, z)):
            status, reason = PlantStatus.DIVERGED, "non-finite state"
        else:
            on_road, projection = self._road.locate(z[X], z[Y], hint_index=self._road_hint)
            self._road_hint = projection.index
            if not on_road:
                status, reason = PlantStatus.OFF_ROAD, "CoG left the road"
        state = VehicleState(x_m=z[X], y_m=z[Y], yaw_rad=z[YAW], vx_mps=z[VX], vy_mps=z[VY],
                             yaw_rate_radps=z[YAW_RATE])
        return PlantObservation(time_s=self._time_s, state=state, ay_mps2=float(ay),
                                vy_dot_mps2=float(vy_dot), grade_rad=feel.grade_rad,
                                bank_rad=feel.bank_rad, applied=applied, status=status,
                                status_reason=reason)

    def close(self) -> None:
        pass
