"""The plant registry: `bicycle` (the thesis's simulator) and `mujoco` (the RCV model)."""

from __future__ import annotations

from collections.abc import Callable

from mpc.params import VehicleParams
from rcvsim.inputs.scenario import PLANT_NAMES, Scenario
from rcvsim.plants.base import Plant
from rcvsim.plants.options import plant_kwargs
from rcvsim.road.road import Road
from rcvsim.util.config import ScenarioError

DESCRIPTIONS = {
    "bicycle": ("the thesis's simulator: kinematic below 5 m/s (side slip at the dynamic model's equilibrium), "
                "dynamic bicycle with road forces above"),
    "mujoco": "MuJoCo RCV: sprung chassis, suspension, steering servos, in-wheel motors, friction-limited tyres",
}


def make_plant(name: str, *, scenario: Scenario, road: Road, params: VehicleParams,
               progress: Callable[[float], None] | None = None) -> Plant:
    """The named plant on road; progress: called with the fraction of a long set-up done (MuJoCo)."""
    if name not in PLANT_NAMES:
        raise ScenarioError(f"plant: unknown {name!r}; accepted: {', '.join(PLANT_NAMES)}")
    # Every plant's options are checked, not only those of the plant that runs.
    try:
        kwargs = {plant: plant_kwargs(plant, scenario.plant_options.get(plant, {}), where=f"plant.{plant}")
                  for plant in PLANT_NAMES}
    except ScenarioError as exc:
        raise ScenarioError(scenario.blamed(str(exc))) from None
    if name == "bicycle":
        from rcvsim.plants.bicycle import BicyclePlant

        return BicyclePlant(params=params, road=road, printed_heading=scenario.equations == "printed",
                            **kwargs["bicycle"])
    from rcvsim.plants.mujoco.plant import MujocoPlant
    from rcvsim.road.budget import RoadBudgetError
    from rcvsim.road.collision import RoadCollisionError
    from rcvsim.road.mesh import RoadMeshError

    try:
        # The options parsed above, not again (make_mujoco_plant is for a bare options mapping).
        return MujocoPlant(road=road, params=params, progress=progress, **kwargs["mujoco"])
    except RoadBudgetError as exc:
        raise ScenarioError(f"{scenario.source.name}: road: {exc}") from None
    except (RoadMeshError, RoadCollisionError) as exc:
        # The road's geometry cannot be meshed (e.g. wider than its tightest turn).
        raise ScenarioError(scenario.blamed(f"road.width_m: {exc}; narrow the road or widen the turns")) from None
