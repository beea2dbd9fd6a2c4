"""The vehicle-model file (`model.yaml`) that `identify` writes and an MPC loads (`mpc.model: FILE`).

Form (docs/identify.md):

    kind: rcvsim-vehicle-model
    version: 1
    vehicle:                       # replaces these fields of assets/rcv/params.yaml `vehicle:`
      mass_kg: 600.0               #   the mass the stiffnesses go with (not identified)
      cornering_stiffness_front_npr: ...
      cornering_stiffness_rear_npr: ...
      yaw_inertia_kgm2: ...
      rolling_resistance_coeff: ...   # optional (only when the resistance was fitted)
      drag_coefficient: ...           # optional
    actuator:                      # per axle: first-order steering lag and dead time [s]
      steer_lag_front_s: ...
      steer_lag_rear_s: ...
      dead_time_front_s: ...
      dead_time_rear_s: ...
      relaxation_length_m: ...     # the tyres' lateral relaxation length [m], both axles
    discretisation:                # optional; how the fit simulated the model
      prediction_substeps: 10      #   steps a control period (1 if absent: the thesis's one Euler step)
    uncertainty: {...}             # one standard deviation per identified value (information)
    fit: {...}                     # traces, held-out errors, provenance (information)

How an MPC uses it: the `vehicle:` values replace the parameter file's in the MPC's prediction
model (the plant keeps its own). The actuator values are used only where the scenario asks for
them: with `mpc.actuator_model: lag` the lag model (mpc.lag_model) takes the front axle's
steer_lag as its servo time constant and relaxation_length_m as its relaxation length (the fit
models both as the lag model does); with `mpc.delay_compensation:
predict` the compensated delay adds the front axle's dead time to the scenario's latency and
actuation delay. discretisation.prediction_substeps is the MPC's `mpc.prediction_substeps` unless
the scenario states one: the model is predicted in the sub-steps its fit simulated (10, the
continuous model, for `identify --refine 10`), not by one Euler step a period, which it was not
fitted as. Likewise `mpc.prediction_side_slip` is "steady" unless the scenario states it: a
kinematic lag model then predicts its point moving at the identified car's steady side slip
(the linear bicycle's with the file's Cf, Cr and mass, mpc.kinematic_lag), as the fitted model
slips; without it a 4WS kinematic model's rear axle moves along the heading, which on the
check tracks left its horizon error at 0.13-0.16 m (docs/identify.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path as FilePath
from typing import Any

import yaml

from mpc.params import LagParams, VehicleParams
from mpc.strict_yaml import YamlError, read_yaml_file
from rcvsim.inputs.bounds import PREDICTION_SUBSTEPS_MAX
from rcvsim.util.config import Fields, ScenarioError
from rcvsim.util.files import write_text_atomic
from rcvsim.util.numbers import cut

KIND = "rcvsim-vehicle-model"
VERSION = 1
VEHICLE_KEYS = ("mass_kg", "cornering_stiffness_front_npr", "cornering_stiffness_rear_npr", "yaw_inertia_kgm2",
                "rolling_resistance_coeff", "drag_coefficient")
REQUIRED_VEHICLE_KEYS = VEHICLE_KEYS[:4]
ACTUATOR_KEYS = ("steer_lag_front_s", "steer_lag_rear_s", "dead_time_front_s", "dead_time_rear_s",
                 "relaxation_length_m")
# A fitted relaxation of 0 is this in the lag model (which needs a positive one): the slip then
# follows the kinematic one within a step at any speed the MPC drives (Ts vx / sigma >= 30 at 1 m/s).
RELAXATION_SHORTEST_M = 1e-3
ACTUATOR_MAX_S = 1.0
RELAXATION_MAX_M = 3.0


@dataclasses.dataclass(frozen=True)
class VehicleModel:
    """A read model file: vehicle overrides (VEHICLE_KEYS subset) and the actuator's lag and
    dead time per axle [s]."""

    source: FilePath
    vehicle: Mapping[str, float]
    steer_lag_front_s: float
    steer_lag_rear_s: float
    dead_time_front_s: float
    dead_time_rear_s: float
    relaxation_length_m: float
    # The steps a control period the fit simulated the model in (mpc.MpcConfig.prediction_substeps).
    prediction_substeps: int = 1

    def apply(self, params: VehicleParams) -> VehicleParams:
        """params with the file's vehicle values."""
        return params.replace(**dict(self.vehicle))

    def lag_params(self) -> LagParams:
        """The lag model's parameters (module docstring); a lag of 0 is the shortest positive one."""
        return LagParams(steer_servo_time_constant_s=max(self.steer_lag_front_s, 1e-4),
                         lateral_relaxation_length_m=max(self.relaxation_length_m, RELAXATION_SHORTEST_M))


def load_vehicle_model(path: FilePath, *, where: str = "mpc.model") -> VehicleModel:
    """Read and check a model file; ScenarioError `where: FILE: field: what is allowed`."""
    path = FilePath(path)
    shown = cut(str(path))
    if not path.is_file():
        raise ScenarioError(f"{where}: {shown} not found (a model.yaml written by `rcvsim identify`)")
    try:
        data = read_yaml_file(path, kind="vehicle-model file")
    except YamlError as exc:
        raise ScenarioError(f"{where}: {exc}") from None
    try:
        top = Fields(data, "", accepted=("kind", "version", "vehicle", "actuator", "discretisation", "uncertainty",
                                         "fit"))
        top.string("kind", choices=(KIND,))
        version = top.integer("version", minimum=1)
        if version != VERSION:
            raise ScenarioError(f"version: unknown {version}; accepted: {VERSION}")
        v = top.section("vehicle", accepted=VEHICLE_KEYS)
        vehicle = {}
        for key in VEHICLE_KEYS:
            if key in REQUIRED_VEHICLE_KEYS or v.has(key):
                vehicle[key] = v.number(key, positive=True)
        a = top.section("actuator", accepted=ACTUATOR_KEYS)
        actuator = {key: a.number(key, minimum=0.0, maximum=ACTUATOR_MAX_S if key.endswith("_s") else RELAXATION_MAX_M)
                    for key in ACTUATOR_KEYS}
        d = top.section("discretisation", accepted=("prediction_substeps",), default={})
        substeps = d.integer("prediction_substeps", 1, minimum=1, maximum=PREDICTION_SUBSTEPS_MAX)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {shown}: {exc}") from None
    return VehicleModel(source=path, vehicle=vehicle, prediction_substeps=substeps, **actuator)


def write_vehicle_model(path: FilePath, *, vehicle: Mapping[str, float], actuator: Mapping[str, float],
                        prediction_substeps: int, uncertainty: Mapping[str, float], fit: Mapping[str, Any]) -> None:
    """Write a model file (the form of the module docstring); prediction_substeps: the steps a
    control period the fit simulated the model in."""
    def plain(value):
        if isinstance(value, Mapping):
            return {str(k): plain(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [plain(v) for v in value]
        if isinstance(value, float):
            return float(f"{value:.6g}") if math.isfinite(value) else str(value)
        return value

    data = {"kind": KIND, "version": VERSION, "vehicle": plain(vehicle), "actuator": plain(actuator),
            "discretisation": {"prediction_substeps": int(prediction_substeps)},
            "uncertainty": plain(uncertainty), "fit": plain(fit)}
    header = ("# Vehicle model identified by `rcvsim identify` (docs/identify.md). Load it into an MPC with\n"
              "# `mpc.model: FILE` in a scenario or `--set mpc.model=FILE`.\n")
    write_text_atomic(path, header + yaml.safe_dump(data, sort_keys=False))
