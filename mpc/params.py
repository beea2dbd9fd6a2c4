"""Vehicle parameters as a frozen dataclass, loaded strictly from YAML."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Mapping

from mpc.strict_yaml import YamlError, read_yaml_file


class ParameterError(ValueError):
    """A parameter file or mapping is malformed; the message names the field."""


@dataclasses.dataclass(frozen=True)
class VehicleParams:
    """Physical parameters shared by every prediction model and plant (SI units)."""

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
        return self.lf_m + self.lr_m

    @property
    def thesis_mass_kg(self) -> float:
        """m + mj as printed in eq 4.2; used only by the reproduction bicycle plant."""
        return self.mass_kg + self.unsprung_mass_kg

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, where: str = "vehicle") -> "VehicleParams":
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

    def replace(self, **changes: float) -> "VehicleParams":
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
    data = load_params_file(path)
    if "vehicle" not in data:
        raise ParameterError(f"{path}: missing section 'vehicle'")
    return VehicleParams.from_mapping(data["vehicle"])
