"""The example OpenDRIVE roads driven by every MPC on both plants: deviation and felt road.

`opendrive_runs()` is what tools/opendrive_runs.py tabulates (docs/opendrive.md) and the slow
test checks: each of scenarios/opendrive_*.yaml, each MPC (default tuning), each plant, one
run; the max deviation and how closely the grade and bank the car felt follow the file's
(rcvsim.opendrive.follow).
"""

from __future__ import annotations

import dataclasses

from rcvsim.inputs.scenario import CONTROLLER_NAMES, PLANT_NAMES, load_scenario
from rcvsim.opendrive.follow import FeelFollow, feel_follow
from rcvsim.pipeline.session import build_world

EXAMPLE_SCENARIOS = ("opendrive_hill", "opendrive_geometry")
# The acceptance: deviation at most this, felt grade and bank within this many percent.
DEVIATION_LIMIT_M = 0.3
FEEL_LIMIT_PCT = 0.5


@dataclasses.dataclass(frozen=True)
class OpenDriveRun:
    scenario: str
    controller: str
    plant: str
    status: str
    max_deviation_m: float
    rms_deviation_m: float
    feel: FeelFollow


def drive(scenario_name: str, *, controller: str, plant: str) -> OpenDriveRun:
    scenario = load_scenario(scenario_name)
    world = build_world(scenario=scenario, controller=controller, plant=plant)
    result = world.run()
    trace = {name: result.trace.column(name) for name in
             ("x_m", "y_m", "yaw_rad", "vx_mps", "grade_rad", "bank_rad")}
    return OpenDriveRun(scenario=scenario_name, controller=controller, plant=plant, status=result.status,
                        max_deviation_m=float(result.metrics["max_deviation_m"]),
                        rms_deviation_m=float(result.metrics["rms_deviation_m"]),
                        feel=feel_follow(trace=trace, surface=world.road.surface))


def opendrive_runs(*, scenarios=EXAMPLE_SCENARIOS, controllers=CONTROLLER_NAMES, plants=PLANT_NAMES,
                   progress=None) -> list[OpenDriveRun]:
    out = []
    for name in scenarios:
        for plant in plants:
            for controller in controllers:
                out.append(drive(name, controller=controller, plant=plant))
                if progress is not None:
                    progress(out[-1])
    return out
