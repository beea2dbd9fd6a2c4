"""Steering set-point slewing and in-wheel motor torque split.

MuJoCo position actuators have no rate limit, so the plant slews each corner's set-point at
no more than steer_rate_max_radps and clips it at +-steer_max_rad; the servo (a first-order lag
of steer_servo_time_constant_s, see model.py) then follows the set-point. A first-order
(or overdamped) lag of a signal that is bounded in value and rate is bounded by the same limits,
so the actual wheel angle respects both.
"""

from __future__ import annotations

import math

import numpy as np

from mpc.compiled import kernel
from mpc.types import Command
from rcvsim.util.errors import InputError


class ActuationError(InputError):
    """A command that cannot be applied (non-finite values)."""


def check_command(command: Command) -> None:
    for field in ("ax_mps2", "steer_front_rad", "steer_rear_rad"):
        value = getattr(command, field)
        if not math.isfinite(value):
            raise ActuationError(f"command.{field}: must be finite, got {value!r}")


class SteeringSlew:
    """Per-corner steering set-points (FL, FR, RL, RR), rate- and angle-limited.

    advance_into runs every physics sub-step: one compiled call (slew_into) that also writes
    the actuators' controls.
    """

    def __init__(self, *, steer_max_rad: float, steer_rate_max_radps: float) -> None:
        self.steer_max_rad = steer_max_rad
        self.steer_rate_max_radps = steer_rate_max_radps
        self.setpoint_rad = np.zeros(4)
        self._target_rad = np.zeros(4)

    def _clip(self, angle: float) -> float:
        return min(max(angle, -self.steer_max_rad), self.steer_max_rad)

    def reset(self, *, front_rad: float = 0.0, rear_rad: float = 0.0) -> None:
        front, rear = self._clip(front_rad), self._clip(rear_rad)
        self.setpoint_rad[:] = [front, front, rear, rear]
        self._target_rad[:] = [front, front, rear, rear]

    def set_target(self, command: Command) -> None:
        """Parallel steering per axle: both wheels of an axle get the axle's angle."""
        front, rear = self._clip(command.steer_front_rad), self._clip(command.steer_rear_rad)
        self._target_rad[:] = [front, front, rear, rear]

    def advance_into(self, ctrl: np.ndarray, *, dt_s: float, steer_actuators: np.ndarray,
                     motor_actuators: np.ndarray, torque_nm: float) -> None:
        """Move the set-points toward the target by at most rate * dt and write them into
        ctrl[steer_actuators] (int64, FL, FR, RL, RR), torque_nm into ctrl[motor_actuators]."""
        slew_into(self.setpoint_rad, self._target_rad, self.steer_rate_max_radps * dt_s, ctrl, steer_actuators,
                  motor_actuators, torque_nm)


@kernel
def slew_into(setpoint_rad, target_rad, step_rad, ctrl, steer_actuators, motor_actuators, torque_nm):
    """SteeringSlew.advance_into's arithmetic: setpoint += min(max(target - setpoint, -step),
    step) with Python's min and max written as their comparisons, so the same numbers as the
    Python loop it replaced."""
    for i in range(4):
        change = target_rad[i] - setpoint_rad[i]
        lower = -step_rad if -step_rad > change else change      # max(change, -step)
        setpoint_rad[i] += step_rad if step_rad < lower else lower  # min(., step)
        ctrl[steer_actuators[i]] = setpoint_rad[i]
        ctrl[motor_actuators[i]] = torque_nm


def wheel_torque_nm(*, ax_mps2: float, mass_kg: float, wheel_radius_m: float, torque_max_nm: float) -> float:
    """Per-wheel motor torque for a commanded ax (propulsive force / mass), split over four wheels.

    Negative is braking (regenerative, by the same motors). Clipped at +-torque_max_nm.
    """
    torque = mass_kg * ax_mps2 * wheel_radius_m / 4.0
    return min(max(torque, -torque_max_nm), torque_max_nm)
