"""The plant registry: `bicycle` (the thesis's simulator) and `mujoco` (the RCV model)."""

from __future__ import annotations

from typing import Any, Callable, Mapping

from mpc.params import VehicleParams
from rcvsim.config import Fields, ScenarioError
from rcvsim.plants.base import Plant
from rcvsim.road.road import Road
from rcvsim.scenario import PLANT_NAMES, Scenario

DESCRIPTIONS = {
    "bicycle": "the thesis's simulator: kinematic below 5 m/s (side slip at the dynamic model's equilibrium), dynamic bicycle with road forces above",
    "mujoco": "MuJoCo RCV: sprung chassis, suspension, steering servos, in-wheel motors, friction-limited tyres",
}


def make_plant(name: str, *, scenario: Scenario, road: Road, params: VehicleParams,
               progress: Callable[[float], None] | None = None) -> Plant:
    """The named plant on road; progress: called with the fraction of a long set-up done (MuJoCo)."""
    if name not in PLANT_NAMES:
        raise ScenarioError(f"plant: unknown {name!r}; accepted: {', '.join(PLANT_NAMES)}")
    options: Mapping[str, Any] = scenario.plant_options.get(name, {})
    where = f"{scenario.source.name}: plant.{name}"
    if name == "bicycle":
        f = Fields(options, where, accepted=("step_s", "switch_speed_mps"))
        from rcvsim.plants.bicycle import BicyclePlant

        return BicyclePlant(params=params, road=road, step_s=f.number("step_s", positive=True, maximum=1.0) if f.has("step_s") else None,
                            switch_speed_mps=f.number("switch_speed_mps", 5.0, minimum=0.0),
                            printed_heading=scenario.equations == "printed")
    from rcvsim.plants.mujoco.plant import make_mujoco_plant
    from rcvsim.road.budget import RoadBudgetError
    from rcvsim.road.collision import RoadCollisionError
    from rcvsim.road.mesh import RoadMeshError

    try:
        return make_mujoco_plant(road=road, params=params, options=options, where=where, progress=progress)
    except RoadBudgetError as exc:
        raise ScenarioError(f"{scenario.source.name}: road: {exc}") from None
    except (RoadMeshError, RoadCollisionError) as exc:
        # The road's geometry cannot be meshed (e.g. wider than its tightest turn).
        raise ScenarioError(f"{scenario.source.name}: road.width_m: {exc}; narrow the road or widen the turns") from None
