"""The thesis's own simulator (§4.6) as a plant.

Below `switch_speed_mps` (5 m/s) the vehicle follows the kinematic model (eq 4.1), above it the
dynamic model with bank and slope forces (eq 4.2, 4.8-4.11, corrected as in DESIGN.md), both
forward Euler at `step_s`, held for each control period. step_s defaults to the control period:
the thesis simulated its discrete models at Ts (its v̇y values are reproduced only that way). Mass is m + mj as printed in eq 4.2.

printed_heading=True integrates heading with eq 4.2b as printed (kinematic relation) instead
of from the yaw-rate state; the thesis's tables come from that version, so `reproduce` uses it.

Hand-over: the kinematic model has no side slip, so while it drives, vy = 0 and the yaw rate
is the kinematic one, vx (tan df - tan dr) / L. On switching to the dynamic model these are
its initial vy and yaw rate; switching back simply drops the side slip.
"""

from __future__ import annotations

import math

import numpy as np

from mpc.models import DynamicBicycle, KinematicBicycle
from mpc.params import VehicleParams
from mpc.types import Command, RoadFeel, VehicleState
from rcvsim.plants.base import PlantObservation, PlantStatus

VX, YAW, X, Y, VY, YAW_RATE = range(6)   # dynamic state layout of mpc.models, private here


class BicyclePlant:
    name = "bicycle"

    def __init__(self, *, params: VehicleParams, road, step_s: float | None = None,
                 switch_speed_mps: float = 5.0, mass_kg: float | None = None,
                 printed_heading: bool = False) -> None:
        if step_s is not None and not (step_s > 0 and math.isfinite(step_s)):
            raise ValueError(f"plant.step_s: must be a positive number, got {step_s!r}")
        self._params = params
        self._road = road
        self._step_s = step_s
        self._switch_speed_mps = switch_speed_mps
        mass = params.thesis_mass_kg if mass_kg is None else mass_kg
        self._dynamic = DynamicBicycle(params=params, four_wheel_steering=True, mass_kg=mass,
                                       printed_heading=printed_heading)
        self._kinematic = KinematicBicycle(params=params, four_wheel_steering=True)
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
        u = np.array([command.ax_mps2, command.steer_front_rad, command.steer_rear_rad])
        wheelbase = self._params.wheelbase_m
        vy_dot = ay = 0.0
        feel = RoadFeel()
        for _ in range(n_steps):
            z = self._z
            feel = self._feel()
            if z[VX] < self._switch_speed_mps:
                kin = self._kinematic.step(z[:4], u, ts_s=dt)
                yaw_rate = kin[VX] * (math.tan(u[1]) - math.tan(u[2])) / wheelbase
                self._z = np.concatenate([kin, [0.0, yaw_rate]])
                vy_dot = 0.0
                ay = yaw_rate * kin[VX]
            else:
                derivative = self._dynamic.derivatives(z, u, feel=feel)
                self._z = z + dt * derivative
                vy_dot = float(derivative[VY])
                ay = vy_dot + z[YAW_RATE] * z[VX]
            self._time_s += dt
            if not np.all(np.isfinite(self._z)):
                break
        return self._observe(command, vy_dot=vy_dot, ay=ay, feel=feel)

    def _observe(self, applied: Command, *, vy_dot: float, ay: float, feel: RoadFeel) -> PlantObservation:
        z = self._z
        status, reason = PlantStatus.OK, ""
        if not np.all(np.isfinite(z)):
            status, reason = PlantStatus.DIVERGED, "non-finite state"
        else:
            on_road, projection = self._road.locate(float(z[X]), float(z[Y]), hint_index=self._road_hint)
            self._road_hint = projection.index
            if not on_road:
                status, reason = PlantStatus.OFF_ROAD, "CoG left the road"
        state = VehicleState(x_m=float(z[X]), y_m=float(z[Y]), yaw_rad=float(z[YAW]),
                             vx_mps=float(z[VX]), vy_mps=float(z[VY]), yaw_rate_radps=float(z[YAW_RATE]))
        return PlantObservation(time_s=self._time_s, state=state, ay_mps2=float(ay),
                                vy_dot_mps2=float(vy_dot), grade_rad=feel.grade_rad,
                                bank_rad=feel.bank_rad, applied=applied, status=status,
                                status_reason=reason)

    def close(self) -> None:
        pass
