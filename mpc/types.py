"""Named state and command records exchanged between plants, sensors and controllers."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True, slots=True)
class VehicleState:
    """Planar vehicle state at the CoG: world pose and body-frame velocities (ISO 8855).

    x_m, y_m        CoG position in the world frame (X east, Y north on a recorded road) [m]
    yaw_rad         heading of the body's x axis, counter-clockwise from world X [rad]
    vx_mps, vy_mps  CoG velocity along the body's x (forward) and y (left) axes [m/s]
    yaw_rate_radps  dψ/dt, positive turning left [rad/s]
    """

    x_m: float
    y_m: float
    yaw_rad: float
    vx_mps: float
    vy_mps: float = 0.0
    yaw_rate_radps: float = 0.0


@dataclasses.dataclass(frozen=True, slots=True)
class Command:
    """What a controller asks of the vehicle for one control period.

    ax_mps2 is the thesis's control input: propulsive force over mass [m/s²] (negative brakes).
    steer_front_rad, steer_rear_rad: road-wheel angles [rad]; positive turns the wheel left,
    front and rear alike; a front-steered (2WS) controller leaves the rear at 0.
    """

    ax_mps2: float
    steer_front_rad: float
    steer_rear_rad: float = 0.0


@dataclasses.dataclass(frozen=True, slots=True)
class RoadFeel:
    """Road inclination as felt by the vehicle at its heading.

    grade_rad > 0 when the road rises ahead (gravity decelerates); bank_rad > 0 when the road
    falls to the vehicle's left (gravity pushes toward +y). Matches Fs and Fb of eq 4.9/4.11.
    """

    grade_rad: float = 0.0
    bank_rad: float = 0.0
