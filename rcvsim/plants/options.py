"""The `plant:` options of a scenario, validated for every plant whichever one runs.

A misspelt `plant.mujoco.*` key must be an error on a bicycle run too, so options are parsed
here, without importing MuJoCo, and the plants receive keyword arguments.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rcvsim.util.config import Fields

BICYCLE_OPTIONS = ("step_s", "switch_speed_mps", "steer_offset_rad")
# A front wheel misaligned by more than this is a broken car, not an offset to estimate.
STEER_OFFSET_MAX_RAD = 0.05
MUJOCO_OPTIONS = ("timestep_s", "friction", "visual_road")
# A physics step below 0.1 ms buys no accuracy for a car and multiplies the work: 1e-9 s would be
# 3e7 sub-steps per control period (docs/opendrive_roads.md, "Input rules and budgets"). The upper
# bound is the plant's own.
PHYSICS_STEP_MIN_S = 1e-4


def plant_kwargs(name: str, options: Mapping[str, Any], *, where: str) -> dict[str, Any]:
    """Keyword arguments for plant `name` from its option mapping; ScenarioError names where.key."""
    if name == "bicycle":
        f = Fields(options, where, accepted=BICYCLE_OPTIONS)
        return {"step_s": f.number("step_s", minimum=PHYSICS_STEP_MIN_S, maximum=1.0) if f.has("step_s") else None,
                "switch_speed_mps": f.number("switch_speed_mps", 5.0, minimum=0.0),
                "steer_offset_rad": f.number("steer_offset_rad", 0.0, minimum=-STEER_OFFSET_MAX_RAD,
                                             maximum=STEER_OFFSET_MAX_RAD)}
    f = Fields(options, where, accepted=MUJOCO_OPTIONS)
    return {"timestep_s": f.number("timestep_s", minimum=PHYSICS_STEP_MIN_S, maximum=0.01)
            if f.has("timestep_s") else None,
            "friction": f.number("friction", positive=True, maximum=2.0) if f.has("friction") else None,
            "visual_road": f.boolean("visual_road", True)}


def physics_step_s(kwargs: Mapping[str, Any]) -> float | None:
    """The physics step a scenario asks for (None: the plant's default)."""
    return kwargs.get("step_s", kwargs.get("timestep_s"))
