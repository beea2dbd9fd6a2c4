"""The plant interface every simulated vehicle implements.

The runner only sees this interface: it resets a plant, holds a Command for one control
period with `advance`, and reads back a PlantObservation. A plant never imports a controller.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Protocol

from mpc.types import Command, VehicleState


class PlantStatus(enum.Enum):
    """How the plant stands: OK, OFF_ROAD (left the road, lost a wheel's contact too long or
    rolled over) or DIVERGED (the physics failed); a plant stops stepping after either."""

    OK = "ok"
    OFF_ROAD = "off_road"
    DIVERGED = "diverged"


@dataclasses.dataclass(frozen=True, slots=True)
class WheelObservation:
    """One corner's tyre state. Order of a plant's wheels: FL, FR, RL, RR."""

    name: str
    slip_angle_rad: float
    slip_ratio: float
    normal_load_n: float
    in_contact: bool
    saturated: bool
    spin_radps: float = math.nan   # wheel spin rate (the wheel-speed sensor); NaN if not simulated


@dataclasses.dataclass(frozen=True, slots=True)
class PlantObservation:
    """Ground truth after a reset or an advance.

    ay_mps2 is the true lateral acceleration of the CoG in the vehicle frame (kinematic,
    gravity excluded); vy_dot_mps2 is d(vy)/dt, the thesis's "ay". `applied` is the steering
    and ax the actuators actually achieved (a plant may lag or saturate). up_body is the world's
    up axis in body axes (x forward, y left, z up), i.e. the body's roll and pitch on the road
    included; None for a plant whose body lies in the road plane (then grade and bank give it).
    """

    time_s: float
    state: VehicleState
    ay_mps2: float
    vy_dot_mps2: float
    grade_rad: float
    bank_rad: float
    applied: Command
    status: PlantStatus = PlantStatus.OK
    status_reason: str = ""
    wheels: tuple[WheelObservation, ...] = ()
    up_body: tuple[float, float, float] | None = None


class Plant(Protocol):
    """A simulated vehicle on a road.

    The loop calls reset once, then advance once (or, with a fractional actuation delay, twice)
    per control period. Observations are PlantObservations (ground truth: pose in world X, Y
    [m] and yaw [rad], body-frame velocities [m/s], yaw rate [rad/s], accelerations [m/s^2],
    the applied command, wheels FL, FR, RL, RR, the road's grade and bank, the status).
    Implementations: rcvsim.plants.bicycle.BicyclePlant and
    rcvsim.plants.mujoco.plant.MujocoPlant; rcvsim.plants.registry makes them by name.
    """

    name: str

    def reset(self, *, initial_state: VehicleState) -> PlantObservation:
        """Place the vehicle at initial_state (at rest if vx is 0) and return the observation."""

    def advance(self, command: Command, *, duration_s: float) -> PlantObservation:
        """Hold `command` (zero-order hold) for duration_s of simulated time."""

    def close(self) -> None:
        """Release resources (renderers, files)."""
