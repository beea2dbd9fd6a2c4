"""Named state and command records exchanged between plants, sensors and controllers."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True, slots=True)
class VehicleState:
    """Planar vehicle state at the CoG: world pose and body-frame velocities (ISO 8855)."""

    x_m: float
    y_m: float
    yaw_rad: float
    vx_mps: float
    vy_mps: float = 0.0
    yaw_rate_radps: float = 0.0


@dataclasses.dataclass(frozen=True, slots=True)
class Command:
    """What a controller asks of the vehicle for one control period.

    ax_mps2 is the thesis's control input: propulsive force over mass. Steering angles follow
    the convention that positive turns the wheel left, front and rear alike.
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
