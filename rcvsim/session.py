"""One run from names to files: build the world, run the loop, write the run directory."""

from __future__ import annotations

import dataclasses
import datetime
from pathlib import Path as FilePath
from typing import Callable, Sequence

import numpy as np

from mpc.controller import Controller
from mpc.params import VehicleParams, load_vehicle_params
from rcvsim.config import ScenarioError
from rcvsim.controllers import make_controller
from rcvsim.files import write_json_atomic
from rcvsim.path import Path
from rcvsim.plants.base import Plant
from rcvsim.plants.registry import make_plant
from rcvsim.road.road import Road
from rcvsim.runner import RunResult, StepObserver, run_closed_loop
from rcvsim.scenario import Scenario
from rcvsim.metrics import lane_metrics
from rcvsim.speed_profile import SpeedProfile
from rcvsim.world import make_path, make_road, make_speed_profile


def default_run_dir(scenario: Scenario, controller: str, plant: str, *, root: FilePath = FilePath("runs")) -> FilePath:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = root / f"{scenario.name}-{controller}-{plant}-{stamp}"
    candidate, n = base, 1
    while candidate.exists():
        n += 1
        candidate = base.with_name(f"{base.name}-{n}")
    return candidate


def prepare_run_dir(path: FilePath, *, overwrite: bool) -> FilePath:
    if path.exists() and not path.is_dir():
        raise ScenarioError(f"--out {path}: exists and is not a directory")
    if path.is_dir() and any(path.iterdir()) and not overwrite:
        raise ScenarioError(f"--out {path}: directory exists and is not empty (pass --overwrite to reuse it)")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError(f"--out {path}: cannot create directory ({exc.strerror})") from None
    return path


@dataclasses.dataclass
class World:
    """Everything one run needs, built (and validated) before anything is simulated."""

    scenario: Scenario
    params: VehicleParams
    path: Path
    road: Road
    controller: Controller
    plant: Plant
    speed_profile: SpeedProfile | None = None
    # One line each, for the user: what was changed or ignored while building (e.g. a shoulder
    # narrowed to fit the tightest turn, an unused heading column).
    warnings: tuple[str, ...] = ()

    def run(self, *, seed: int | None = None, observers: Sequence[StepObserver] = (),
            progress: Callable[[float], None] | None = None) -> RunResult:
        try:
            result = run_closed_loop(scenario=self.scenario, controller=self.controller, plant=self.plant,
                                     road=self.road, params=self.params, seed=seed,
                                     observers=tuple(observers), progress=progress)
        finally:
            self.plant.close()
        result.metrics.update(friction_budget(path=self.path, road=self.road, speed_mps=self.scenario.speed_mps,
                                              gravity_mps2=self.params.gravity_mps2, profile=self.speed_profile))
        if self.path.fit is not None:
            result.metrics.update(self.path.fit.as_metrics())
        result.metrics.update(lane_metrics(result.trace, road=self.road, params=self.params,
                                           ts_s=self.controller.config.ts_s))
        return result


def build_world(*, scenario: Scenario, controller: str, plant: str,
                params: VehicleParams | None = None,
                progress: Callable[[float], None] | None = None) -> World:
    """progress: called with the fraction of the set-up done (a long MuJoCo road takes seconds)."""
    params = params or load_vehicle_params()
    path = make_path(scenario, params)
    warnings: list[str] = list(path.fit.notes) if path.fit is not None else []
    road = make_road(scenario, path, warnings=warnings, surface_mesh=plant == "mujoco")
    profile = make_speed_profile(scenario, path, road, params)
    ctrl = make_controller(controller, scenario=scenario, params=params, path=path, speed_profile=profile)
    plant_obj = make_plant(plant, scenario=scenario, road=road, params=params, progress=progress)
    return World(scenario=scenario, params=params, path=path, road=road, controller=ctrl, plant=plant_obj,
                 speed_profile=profile, warnings=tuple(warnings))


def simulate(*, scenario: Scenario, controller: str, plant: str, params: VehicleParams | None = None,
             seed: int | None = None, observers: Sequence[StepObserver] = (),
             progress: Callable[[float], None] | None = None) -> RunResult:
    world = build_world(scenario=scenario, controller=controller, plant=plant, params=params)
    return world.run(seed=seed, observers=observers, progress=progress)


def friction_budget(*, path, road, speed_mps: float, gravity_mps2: float,
                    profile: SpeedProfile | None = None) -> dict:
    """What the path asks of the tyres against what friction allows.

    required: v_ref^2 * max|curvature| at the constant top speed (steady cornering on the
    level); available: mu * g. With a speed profile, also what the profile asks
    (max v(s)^2 |curvature(s)|) and whether that is beyond the limit.
    """
    required = speed_mps ** 2 * float(np.max(np.abs(path.curvature_1pm)))
    available = road.friction * gravity_mps2
    budget = {"required_lateral_accel_mps2": required, "friction_limit_mps2": available,
              "beyond_friction_limit": bool(required > available)}
    if profile is not None:
        budget.update(profile.as_metrics(path))
        budget["profile_beyond_friction_limit"] = bool(budget["profile_required_lateral_accel_mps2"] > available)
    return budget


def write_run(result: RunResult, run_dir: FilePath, *, scenario: Scenario, controller: str, plant: str,
              seed: int | None) -> None:
    metrics = dict(result.metrics)
    metrics.update({"scenario": scenario.name, "controller": controller, "plant": plant,
                    "seed": scenario.seed if seed is None else seed})
    result.trace.write_csv(run_dir / "trace.csv")
    write_json_atomic(run_dir / "metrics.json", _jsonable(metrics))
    from rcvsim.plots import write_summary_plot  # matplotlib is imported only when writing

    write_summary_plot(result.trace, run_dir / "summary.png", scenario=scenario, controller=controller,
                       plant=plant, metrics=metrics)


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, float) and value != value:
        return None
    return value
