"""The controller registry: names users type, mapped to configured controllers."""

from __future__ import annotations

from collections.abc import Callable

from mpc.baselines import BASELINE_NAMES, GeometricController
from mpc.controller import ConfigError, Controller, MpcController
from mpc.params import VehicleParams
from rcvsim.inputs.scenario import ALL_CONTROLLER_NAMES, Scenario
from rcvsim.loop.plugin_load import is_plugin_spec
from rcvsim.loop.plugins import make_plugin
from rcvsim.loop.world import reference_path, start_state
from rcvsim.paths.path import Path
from rcvsim.paths.speed_profile import SpeedProfile
from rcvsim.util.config import ScenarioError

DESCRIPTIONS = {
    "kinematic-2ws": "LTV MPC, kinematic bicycle prediction model, front-wheel steering",
    "dynamic-2ws": "LTV MPC, dynamic bicycle prediction model, front-wheel steering",
    "kinematic-4ws": "LTV MPC, kinematic bicycle prediction model, four-wheel steering",
    "dynamic-4ws": "LTV MPC, dynamic bicycle prediction model, four-wheel steering",
    "pure-pursuit": "baseline: pure pursuit (rear axle aimed at a speed-scaled look-ahead point), 2WS",
    "stanley": "baseline: Stanley (heading error + front-axle cross-track term), 2WS",
}


def is_builtin(controller: object) -> bool:
    """A built-in controller's name (anything else is a plug-in, rcvsim.loop.plugins)."""
    return isinstance(controller, str) and not is_plugin_spec(controller)


def make_controller(name: str | object, *, scenario: Scenario, params: VehicleParams, path: Path,
                    speed_profile: SpeedProfile | None = None,
                    stop_requested: Callable[[], bool] | None = None) -> Controller:
    """The named controller on `path`, following `speed_profile` if it varies (else the
    scenario's constant speed). A plug-in (`module:Name`, `file.py:Name`, a class, factory or
    object; rcvsim.loop.plugins) is constructed, probed at the start pose and wrapped."""
    if not is_builtin(name):
        return make_plugin(name, scenario=scenario, params=params, path=reference_path(path, speed_profile),
                           start=start_state(scenario, path), stop_requested=stop_requested)
    if name not in ALL_CONTROLLER_NAMES:
        raise ScenarioError(f"controller: unknown {name!r}; accepted: {', '.join(ALL_CONTROLLER_NAMES)}")
    if name in BASELINE_NAMES:
        return GeometricController(name=name, params=params, config=scenario.baselines,
                                   path=reference_path(path, speed_profile), speed_mps=scenario.speed_mps)
    model, steering = name.split("-")
    printed = scenario.equations == "printed"
    identified = scenario.vehicle_model
    if identified is not None:   # mpc.model: the MPC predicts with the identified values; the plant keeps params
        params = identified.apply(params)
    try:
        return MpcController(model=model, steering=steering, params=params,
                             lag_params=None if identified is None else identified.lag_params(),
                             config=scenario.controller_config(name), path=reference_path(path, speed_profile),
                             speed_mps=scenario.speed_mps,
                             # The printed equations divide by m + mj; prediction and plant then agree.
                             model_mass_kg=params.thesis_mass_kg if printed else None,
                             printed_heading=printed, where=f"controllers.{name}")
    except ConfigError as exc:
        raise ScenarioError(scenario.blamed(str(exc))) from None
