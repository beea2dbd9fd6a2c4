"""Parameters of the MuJoCo model (`mujoco:` section of assets/rcv/params.yaml).

Vehicle-level numbers (mass, CoG, Jz, track, wheel radius, ...) stay in `mpc.params.VehicleParams`;
this module holds only what the MuJoCo model adds: suspension, steering servo, motors, contact
and tyre-model constants.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mpc.params import DEFAULT_PARAMS_PATH, ParameterError, load_params_file

# Fields that may be zero or negative; every other numeric field must be positive.
_SIGNED_FIELDS = frozenset({"friction_load_sensitivity"})
# Fields that may be zero (but not negative).
_NON_NEGATIVE_FIELDS = frozenset({"anti_roll_front_npm", "anti_roll_rear_npm"})


def _check_numbers(obj: Any, *, where: str) -> None:
    for field in dataclasses.fields(obj):
        value = getattr(obj, field.name)
        if dataclasses.is_dataclass(value):
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{where}.{field.name}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ParameterError(f"{where}.{field.name}: must be finite, got {value!r}")
        if field.name in _NON_NEGATIVE_FIELDS:
            if value < 0.0:
                raise ParameterError(f"{where}.{field.name}: must be >= 0, got {value!r}")
        elif field.name not in _SIGNED_FIELDS and value <= 0.0:
            raise ParameterError(f"{where}.{field.name}: must be a positive number, got {value!r}")
        object.__setattr__(obj, field.name, float(value))


def _strict_kwargs(cls: type, data: Mapping[str, Any], *, where: str) -> dict[str, Any]:
    if not isinstance(data, Mapping):
        raise ParameterError(f"{where}: expected a mapping of parameter names to values")
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ParameterError(f"{where}.{unknown[0]}: unknown parameter; accepted: {', '.join(names)}")
    missing = [n for n in names if n not in data]
    if missing:
        raise ParameterError(f"{where}.{missing[0]}: missing parameter")
    return {n: data[n] for n in names}


@dataclasses.dataclass(frozen=True)
class TyreParams:
    """Constants of the combined-slip Magic Formula tyre (see tyre.py)."""

    shape_factor: float
    longitudinal_stiffness_per_load: float
    cornering_load_sensitivity: float
    friction_load_sensitivity: float
    lateral_relaxation_length_m: float
    longitudinal_relaxation_length_m: float
    low_speed_damping_ratio: float
    low_speed_mps: float
    max_normalised_slip: float
    rolling_resistance_blend_mps: float
    vertical_stiffness_npm: float
    vertical_damping_nspm: float

    def __post_init__(self) -> None:
        _check_numbers(self, where="mujoco.tyre")
        if not 1.0 < self.shape_factor < 2.0:
            raise ParameterError(
                f"mujoco.tyre.shape_factor: must be in (1, 2) for a force curve with a peak, got {self.shape_factor!r}")
        if not -1.0 < self.friction_load_sensitivity <= 0.0:
            raise ParameterError(
                f"mujoco.tyre.friction_load_sensitivity: must be in (-1, 0], got {self.friction_load_sensitivity!r}")
        if self.max_normalised_slip <= 1.0:
            raise ParameterError(
                f"mujoco.tyre.max_normalised_slip: must exceed 1 (the force peak), got {self.max_normalised_slip!r}")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, where: str = "mujoco.tyre") -> TyreParams:
        return cls(**_strict_kwargs(cls, data, where=where))


@dataclasses.dataclass(frozen=True)
class MujocoParams:
    """Everything the MuJoCo model needs beyond VehicleParams (SI units, radians)."""

    timestep_s: float
    chassis_roll_inertia_kgm2: float
    chassis_pitch_inertia_kgm2: float
    chassis_length_m: float
    chassis_height_m: float
    knuckle_mass_kg: float
    wheel_mass_kg: float
    wheel_spin_inertia_kgm2: float
    wheel_width_m: float
    suspension_frequency_hz: float
    suspension_damping_ratio: float
    suspension_travel_m: float
    anti_roll_front_npm: float
    anti_roll_rear_npm: float
    steer_servo_time_constant_s: float
    steer_servo_damping_nmsprad: float
    steer_joint_limit_rad: float
    motor_torque_max_nm: float
    contact_timeconst_s: float
    contact_dampratio: float
    settle_time_s: float
    wheel_lift_timeout_s: float
    rollover_angle_rad: float
    tyre: TyreParams

    def __post_init__(self) -> None:
        if not isinstance(self.tyre, TyreParams):
            raise ParameterError(f"mujoco.tyre: expected TyreParams, got {type(self.tyre).__name__}")
        _check_numbers(self, where="mujoco")
        # The tyre's vertical spring acts explicitly (one force per sub-step) on the unsprung
        # mass; omega * dt must stay well inside the explicit stability limit of 2.
        unsprung_kg = self.knuckle_mass_kg + self.wheel_mass_kg
        hop_omega_dt = math.sqrt(self.tyre.vertical_stiffness_npm / unsprung_kg) * self.timestep_s
        if hop_omega_dt > 1.0:
            raise ParameterError(
                f"mujoco.tyre.vertical_stiffness_npm: wheel-hop mode too stiff for timestep_s "
                f"(omega dt = {hop_omega_dt:.2f} > 1), got {self.tyre.vertical_stiffness_npm!r}")
        if self.contact_timeconst_s < 2.0 * self.timestep_s:
            raise ParameterError(
                f"mujoco.contact_timeconst_s: must be >= 2 * timestep_s ({2.0 * self.timestep_s}), "
                f"got {self.contact_timeconst_s!r}")

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, where: str = "mujoco") -> MujocoParams:
        kwargs = _strict_kwargs(cls, data, where=where)
        kwargs["tyre"] = TyreParams.from_mapping(kwargs["tyre"], where=f"{where}.tyre")
        return cls(**kwargs)

    def replace(self, **changes: Any) -> MujocoParams:
        return dataclasses.replace(self, **changes)


def load_mujoco_params(path: Path | str = DEFAULT_PARAMS_PATH) -> MujocoParams:
    """Load the `mujoco:` section of a parameter file."""
    data = load_params_file(path)
    if "mujoco" not in data:
        raise ParameterError(f"{path}: missing section 'mujoco'")
    return MujocoParams.from_mapping(data["mujoco"])
