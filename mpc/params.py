"""Vehicle parameters as a frozen dataclass, loaded strictly from YAML."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from mpc.errors import MpcInputError
from mpc.strict_yaml import YamlError, read_yaml_file


class ParameterError(MpcInputError):
    """A parameter file or mapping is malformed; the message names the field."""


@dataclasses.dataclass(frozen=True)
class VehicleParams:
    """Physical parameters shared by every prediction model and plant (SI units), read from
    assets/rcv/params.yaml `vehicle:` (the values in brackets; each is explained there).

    mass_kg                       total mass with two passengers, m [600]
    unsprung_mass_kg              mj [25]: per corner in MuJoCo; added once only by the printed eq 4.2
    yaw_inertia_kgm2              Jz about the CoG [1181]
    cornering_stiffness_front_npr Cf, per axle, N/rad [50000]
    cornering_stiffness_rear_npr  Cr, per axle, N/rad [50000]
    lf_m, lr_m                    CoG to the front / rear axle [1.1, 0.9]
    rolling_resistance_coeff      fr [0.0175]
    frontal_area_m2               Af [2.25]
    drag_coefficient              Cd [1.3]
    steer_max_rad                 |δf|, |δr| limit [0.24]; a plug-in's commands are clipped to it
    steer_rate_max_radps          |dδ/dt| limit [0.8]; likewise
    air_density_kgpm3             ρ [1.225]
    gravity_mps2                  g [9.81]
    track_width_m                 wheel centre to wheel centre across an axle [1.5]
    cog_height_m                  CoG above the road [0.45]
    wheel_radius_m                [0.3]
    width_m                       outside of the tyres [1.7]; the lane check uses it

    Derived (properties): wheelbase_m = lf_m + lr_m [2.0]; thesis_mass_kg = mass_kg +
    unsprung_mass_kg [625], used only by the bicycle plant's printed equations.
    """

    mass_kg: float
    unsprung_mass_kg: float
    yaw_inertia_kgm2: float
    cornering_stiffness_front_npr: float
    cornering_stiffness_rear_npr: float
    lf_m: float
    lr_m: float
    rolling_resistance_coeff: float
    frontal_area_m2: float
    drag_coefficient: float
    steer_max_rad: float
    steer_rate_max_radps: float
    air_density_kgpm3: float
    gravity_mps2: float
    track_width_m: float
    cog_height_m: float
    wheel_radius_m: float
    width_m: float

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"vehicle.{field.name}: expected a number, got {value!r}")
            if not math.isfinite(value) or value <= 0.0:
                raise ParameterError(f"vehicle.{field.name}: must be a positive finite number, got {value!r}")
            object.__setattr__(self, field.name, float(value))

    @property
    def wheelbase_m(self) -> float:
        """lf_m + lr_m: the axles' distance (a property, not a field of params.yaml)."""
        return self.lf_m + self.lr_m

    @property
    def thesis_mass_kg(self) -> float:
        """m + mj as printed in eq 4.2; used only by the reproduction bicycle plant."""
        return self.mass_kg + self.unsprung_mass_kg

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, where: str = "vehicle") -> VehicleParams:
        if not isinstance(data, Mapping):
            raise ParameterError(f"{where}: expected a mapping of parameter names to numbers")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ParameterError(
                f"{where}.{unknown[0]}: unknown parameter; accepted: {', '.join(names)}")
        missing = [n for n in names if n not in data]
        if missing:
            raise ParameterError(f"{where}.{missing[0]}: missing parameter")
        return cls(**{n: data[n] for n in names})

    def replace(self, **changes: float) -> VehicleParams:
        return dataclasses.replace(self, **changes)


DEFAULT_PARAMS_PATH = Path(__file__).resolve().parent.parent / "assets" / "rcv" / "params.yaml"


def load_params_file(path: Path | str = DEFAULT_PARAMS_PATH) -> dict[str, Any]:
    """Read a parameter YAML file into a mapping; raise ParameterError on unreadable files."""
    path = Path(path)
    try:
        data = read_yaml_file(path, kind="parameter file")
    except YamlError as exc:
        raise ParameterError(str(exc)) from None
    if not isinstance(data, dict):
        raise ParameterError(f"{path}: expected a mapping at the top level")
    return data


def load_vehicle_params(path: Path | str = DEFAULT_PARAMS_PATH) -> VehicleParams:
    """Load the `vehicle:` section of a parameter file."""
    return _vehicle_params(load_params_file(path), path=path)


def _vehicle_params(data: Mapping[str, Any], *, path: Path | str) -> VehicleParams:
    """The `vehicle:` section of the parameter file `path` read into `data`."""
    if "vehicle" not in data:
        raise ParameterError(f"{path}: missing section 'vehicle'")
    return VehicleParams.from_mapping(data["vehicle"])


def _positive_finite(value: Any, *, key: str) -> float:
    """value as a float; ParameterError naming `key` unless it is a positive finite number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value <= 0.0:
        raise ParameterError(f"{key}: must be a positive finite number, got {value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class LagParams:
    """The two lags between a steering command and the tyre force (SI units).

    steer_servo_time_constant_s: first-order lag of each corner's steering servo;
    lateral_relaxation_length_m: the tyre's relaxation length sigma, so the force-producing slip
    angle lags the kinematic one with the time constant sigma / vx. Both are read from the
    `mujoco:` section of the parameter file the MJCF is generated from, so the lag-aware
    prediction models (mpc.lag_model) and the MuJoCo car cannot disagree.
    """

    steer_servo_time_constant_s: float
    lateral_relaxation_length_m: float

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            object.__setattr__(self, field.name,
                               _positive_finite(getattr(self, field.name), key=LAG_PARAM_KEYS[field.name]))


# Where each LagParams field lives in the parameter file.
LAG_PARAM_KEYS = {"steer_servo_time_constant_s": "mujoco.steer_servo_time_constant_s",
                  "lateral_relaxation_length_m": "mujoco.tyre.lateral_relaxation_length_m"}


def load_lag_params(path: Path | str = DEFAULT_PARAMS_PATH) -> LagParams:
    """Load LagParams from a parameter file (keys: LAG_PARAM_KEYS)."""
    data = load_params_file(path)
    values = {}
    for name, key in LAG_PARAM_KEYS.items():
        node: Any = data
        for part in key.split("."):
            if not isinstance(node, Mapping) or part not in node:
                raise ParameterError(f"{path}: {key}: missing parameter")
            node = node[part]
        values[name] = node
    return LagParams(**values)


@dataclasses.dataclass(frozen=True)
class VehicleLimits:
    """What the vehicle can do, for bounding what a scenario may ask (rcvsim.inputs.bounds).

    motor_ax_max_mps2: all four in-wheel motors at full torque over the wheel radius and the
    mass; physics_timestep_s: the MuJoCo model's physics step.
    """

    steer_max_rad: float
    steer_rate_max_radps: float
    motor_torque_max_nm: float
    wheel_radius_m: float
    mass_kg: float
    gravity_mps2: float
    physics_timestep_s: float

    @property
    def motor_ax_max_mps2(self) -> float:
        return 4.0 * self.motor_torque_max_nm / self.wheel_radius_m / self.mass_kg


def load_vehicle_limits(path: Path | str = DEFAULT_PARAMS_PATH) -> VehicleLimits:
    """The limits of the `vehicle:` and `mujoco:` sections of a parameter file."""
    data = load_params_file(path)
    vehicle = _vehicle_params(data, path=path)
    mujoco = data.get("mujoco")
    if not isinstance(mujoco, dict):
        raise ParameterError(f"{path}: missing section 'mujoco'")
    values = {key: _positive_finite(mujoco.get(key), key=f"mujoco.{key}")
              for key in ("motor_torque_max_nm", "timestep_s")}
    return VehicleLimits(steer_max_rad=vehicle.steer_max_rad, steer_rate_max_radps=vehicle.steer_rate_max_radps,
                         motor_torque_max_nm=values["motor_torque_max_nm"], wheel_radius_m=vehicle.wheel_radius_m,
                         mass_kg=vehicle.mass_kg, gravity_mps2=vehicle.gravity_mps2,
                         physics_timestep_s=values["timestep_s"])
