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
    roll_model:                    # optional; written when the traces had the body's roll
      mpc_values: physical         #   which of the two below vehicle's Cf, Cr, Jz and actuator hold
      physical:                    #   the yaw-roll fit (rcvsim.studies.identify.yaw_roll): the car's
        cornering_stiffness_front_npr: ...   # own Cf, Cr (with stage 1, both sets' are its),
        cornering_stiffness_rear_npr: ...    # Jz, servo lags, dead times, relaxation
        yaw_inertia_kgm2: ...      #   (and steer_lag_front_s, steer_lag_rear_s, dead_time_front_s,
        ...                        #   dead_time_rear_s, relaxation_length_m)
      roll_less_equivalent: {...}  #   the planar fit's (same keys): they also stand for the roll
      roll:                        #   the yaw-roll fit's roll
        roll_arm_m: ...            #     the CoG's height above the roll axis
        roll_frequency_hz: ...     #     the roll mode's natural frequency
        roll_damping_ratio: ...
        roll_gradient_radpmps2: ...  #   steady roll per lateral acceleration
        roll_stiffness_nmprad: ...   #   optional (from the four above and the mass)
        roll_damping_nmsprad: ...    #   optional
        roll_inertia_kgm2: ...       #   optional; about the CoG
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
fitted as. roll_model is information: the MPC's models have no roll, and it predicts with the
vehicle and actuator values, which are one of roll_model's two sets (mpc_values says which;
docs/identify.md says why).
As with prediction_substeps, `mpc.prediction_side_slip` is "steady" unless the scenario
states it: a kinematic lag model then predicts its point moving at the identified car's steady side slip
(the linear bicycle's with the file's Cf, Cr and mass, mpc.kinematic_lag), as the fitted model
slips; without it a 4WS kinematic model's rear axle moves along the heading, which on the
check tracks left its horizon error at 0.13-0.16 m (docs/identify.md).
`mpc.reference_residual` likewise is "across_path" unless the scenario states it: the QP then
predicts the reference with the identified model (mpc.residual) instead of taking the reference
for the model's trajectory, which it is not where the curvature changes; without it the
identified model, 85 % better at predicting the horizon, left the plans only 12 % better and cut
a check hairpin's entry further than the thesis's model. Chosen on the tuning tracks (10 m/s,
MuJoCo, docs/identify.md): first for the dynamic MPCs only, since with the kinematic lag model's
steady slip put in at once it cost kinematic-4ws 0.023 -> 0.061 m; with that slip built up as
the linear bicycle's (stop 35) it lowers every kinematic row's max ε too (kinematic-4ws
0.032 / 0.036 / 0.037 -> 0.020 / 0.022 / 0.021 m, kinematic-2ws 0.115 / 0.064 / 0.109 ->
0.058 / 0.028 / 0.058 m), so the file sets it for every MPC.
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
# roll_model: its two sets of the values a roll changes (physical, roll_less_equivalent), and
# the roll's keys with each one's upper bound (same units; every value >= 0; the last three optional).
ROLL_VALUE_SETS = ("physical", "roll_less_equivalent")
ROLL_SET_KEYS = ("cornering_stiffness_front_npr", "cornering_stiffness_rear_npr", "yaw_inertia_kgm2") + ACTUATOR_KEYS
# Upper bounds of a set's vehicle values (far above any car's).
ROLL_SET_VEHICLE_MAX = {"cornering_stiffness_front_npr": 1e7, "cornering_stiffness_rear_npr": 1e7,
                        "yaw_inertia_kgm2": 1e5}
ROLL_BOUNDS = {"roll_arm_m": 5.0, "roll_frequency_hz": 50.0, "roll_damping_ratio": 10.0,
               "roll_gradient_radpmps2": 1.0, "roll_stiffness_nmprad": 1e8, "roll_damping_nmsprad": 1e7,
               "roll_inertia_kgm2": 1e5}
ROLL_OPTIONAL = ("roll_stiffness_nmprad", "roll_damping_nmsprad", "roll_inertia_kgm2")


@dataclasses.dataclass(frozen=True)
class RollModel:
    """model.yaml's roll_model (module docstring): which set the MPC predicts with, the two sets
    (ROLL_SET_KEYS each) and the roll (ROLL_BOUNDS' keys)."""

    mpc_values: str
    physical: Mapping[str, float]
    roll_less_equivalent: Mapping[str, float]
    roll: Mapping[str, float]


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
    # The file's roll_model section, None if it has none.
    roll_model: RollModel | None = None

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
        top = Fields(data, "", accepted=("kind", "version", "vehicle", "actuator", "discretisation", "roll_model",
                                         "uncertainty", "fit"))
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
        roll_model = _roll_model(top) if top.has("roll_model") else None
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {shown}: {exc}") from None
    return VehicleModel(source=path, vehicle=vehicle, prediction_substeps=substeps, roll_model=roll_model,
                        **actuator)


def _roll_model(top: Fields) -> RollModel:
    r = top.section("roll_model", accepted=("mpc_values",) + ROLL_VALUE_SETS + ("roll",))
    sets = {}
    for name in ROLL_VALUE_SETS:
        values = r.section(name, accepted=ROLL_SET_KEYS)
        sets[name] = {key: values.number(key, minimum=0.0, maximum=ROLL_SET_VEHICLE_MAX.get(
                          key, ACTUATOR_MAX_S if key.endswith("_s") else RELAXATION_MAX_M)) for key in ROLL_SET_KEYS}
    roll = r.section("roll", accepted=tuple(ROLL_BOUNDS))
    return RollModel(mpc_values=r.string("mpc_values", choices=ROLL_VALUE_SETS), **sets,
                     roll={key: roll.number(key, minimum=0.0, maximum=high) for key, high in ROLL_BOUNDS.items()
                           if key not in ROLL_OPTIONAL or roll.has(key)})


def write_vehicle_model(path: FilePath, *, vehicle: Mapping[str, float], actuator: Mapping[str, float],
                        prediction_substeps: int, uncertainty: Mapping[str, float], fit: Mapping[str, Any],
                        roll_model: Mapping[str, Any] | None = None) -> None:
    """Write a model file (the form of the module docstring); prediction_substeps: the steps a
    control period the fit simulated the model in; roll_model: the yaw-roll fit's section, if any."""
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
            **({"roll_model": plain(roll_model)} if roll_model is not None else {}),
            "uncertainty": plain(uncertainty), "fit": plain(fit)}
    header = ("# Vehicle model identified by `rcvsim identify` (docs/identify.md). Load it into an MPC with\n"
              "# `mpc.model: FILE` in a scenario or `--set mpc.model=FILE`.\n")
    write_text_atomic(path, header + yaml.safe_dump(data, sort_keys=False))
