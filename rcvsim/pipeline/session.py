"""One run from names to files: build the world, run the loop, write the run directory
(rcvsim.pipeline.run.run_and_write puts these steps in their one order)."""

from __future__ import annotations

import dataclasses
import datetime
import re
from collections.abc import Callable, Sequence
from pathlib import Path as FilePath
from typing import TYPE_CHECKING

import numpy as np

from mpc.controller import Controller
from mpc.params import VehicleParams, load_vehicle_params
from rcvsim.inputs.scenario import Scenario
from rcvsim.loop.budgets import check_run_budget
from rcvsim.loop.controllers import is_builtin, make_controller
from rcvsim.loop.metrics import lane_metrics
from rcvsim.loop.runner import RunResult, StepObserver, run_closed_loop
from rcvsim.loop.world import make_path, make_road, make_speed_profile
from rcvsim.paths.path import Path
from rcvsim.paths.speed_profile import SpeedProfile
from rcvsim.plants.base import Plant
from rcvsim.plants.registry import make_plant
from rcvsim.review.run_figures import RoadFacts, RunFigureData, ScenarioFacts, draw_jobs, run_figure_jobs
from rcvsim.road.road import Road
from rcvsim.util.config import ScenarioError
from rcvsim.util.files import OutputError, jsonable, write_json_atomic, write_text_atomic
from rcvsim.util.numbers import PATH_CHARS_MAX, cut

if TYPE_CHECKING:
    import concurrent.futures

RUN_NAME_CHARS_MAX = 64
# A plug-in's traceback when its step raised (RunResult.controller_error).
CONTROLLER_ERROR_FILE = "controller_error.txt"


def run_name_slug(name: str) -> str:
    """A scenario name as one safe directory-name part: letters, digits, '.', '_' and '-' only,
    no leading dot or dash, at most RUN_NAME_CHARS_MAX characters ('scenario' if nothing is
    left). `../../x` becomes `x`, `/etc` becomes `etc`: a name can never leave runs/."""
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._-")[:RUN_NAME_CHARS_MAX].rstrip("._-")
    return slug or "scenario"


def default_run_dir(scenario: Scenario, controller: str, plant: str, *, root: FilePath = FilePath("runs")) -> FilePath:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = root / f"{run_name_slug(scenario.name)}-{run_name_slug(controller)}-{plant}-{stamp}"
    candidate, n = base, 1
    while candidate.exists():
        n += 1
        candidate = base.with_name(f"{base.name}-{n}")
    return candidate


def prepare_run_dir(path: FilePath, *, overwrite: bool) -> FilePath:
    shown = cut(str(path), limit=PATH_CHARS_MAX)
    try:
        is_file = path.exists() and not path.is_dir()
        non_empty = not is_file and path.is_dir() and any(path.iterdir())
        if not is_file and not (non_empty and not overwrite):
            _make_dirs(path)
    except (OSError, ValueError) as exc:   # too long a name, no permission, a NUL byte
        raise ScenarioError(f"--out {shown}: cannot create directory "
                            f"({getattr(exc, 'strerror', None) or exc})") from None
    if is_file:
        raise ScenarioError(f"--out {shown}: exists and is not a directory")
    if non_empty and not overwrite:
        raise ScenarioError(f"--out {shown}: directory exists and is not empty (pass --overwrite to reuse it)")
    return path


def _make_dirs(path: FilePath) -> None:
    """mkdir -p that leaves nothing behind when it fails (e.g. the last name is too long)."""
    missing = [p for p in (path, *path.parents) if not p.exists()]
    try:
        path.mkdir(parents=True, exist_ok=True)
    except BaseException:
        for created in missing:            # deepest first
            try:
                created.rmdir()
            except OSError:
                pass
        raise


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
            progress: Callable[[float], None] | None = None,
            stop_requested: Callable[[], bool] | None = None) -> RunResult:
        try:
            result = run_closed_loop(scenario=self.scenario, controller=self.controller, plant=self.plant,
                                     road=self.road, params=self.params, seed=seed,
                                     observers=tuple(observers), progress=progress,
                                     stop_requested=stop_requested)
        finally:
            self.close()
        result.metrics.update(friction_budget(path=self.path, road=self.road, speed_mps=self.scenario.speed_mps,
                                              gravity_mps2=self.params.gravity_mps2, profile=self.speed_profile))
        if self.path.fit is not None:
            result.metrics.update(self.path.fit.as_metrics())
        result.metrics.update(lane_metrics(result.trace, road=self.road, params=self.params))
        return result

    def close(self) -> None:
        """Close the plant and end a plug-in's process (rcvsim.loop.plugin_process); idempotent. run()
        calls it; a caller that builds a world and does not run it calls it."""
        try:
            self.plant.close()
        finally:
            _close_controller(self.controller)


def _close_controller(controller) -> None:
    """End a plug-in's process (rcvsim.loop.plugin_process); built-in controllers have nothing to close."""
    close = getattr(controller, "close", None)
    if callable(close):
        close()


def build_world(*, scenario: Scenario, controller: str | object, plant: str,
                params: VehicleParams | None = None,
                progress: Callable[[float], None] | None = None,
                stop_requested: Callable[[], bool] | None = None) -> World:
    """progress: called with the fraction of the set-up done (a long MuJoCo road takes seconds).
    controller: a built-in name or a plug-in (rcvsim.loop.plugins: a spec, class, factory or object).
    stop_requested: polled while a plug-in's process starts (rcvsim.loop.plugin_process); True
    abandons the set-up with rcvsim.util.signals.StepInterrupted."""
    check_run_budget(scenario=scenario, controller=controller, plant=plant,
                     ts_s=None if is_builtin(controller) else scenario.baselines.ts_s)
    params = params or load_vehicle_params()
    # The path and road builders' errors name the file, or the --set that put the field there.
    path = make_path(scenario, params)
    warnings: list[str] = list(path.fit.notes) if path.fit is not None else []
    road = make_road(scenario, path, warnings=warnings, surface_mesh=plant == "mujoco")
    # A plug-in gets the mpc: section's limits, which the baselines share.
    limits = scenario.controller_config(controller) if is_builtin(controller) else scenario.baselines
    profile = make_speed_profile(scenario, path, road, params, ax_rate_max_mps3=limits.ax_rate_max_mps3)
    scenario = _without_absent_lags(scenario, plant=plant)
    if not scenario.duration_stated:
        scenario = dataclasses.replace(scenario, duration_s=default_duration_s(path, profile))
    ctrl = make_controller(controller, scenario=scenario, params=params, path=path, speed_profile=profile,
                           stop_requested=stop_requested)
    warnings += _gnss_rate_warnings(scenario, ts_s=ctrl.config.ts_s)
    warnings += model_validity_warnings(controller=controller, path=path, profile=profile,
                                        friction=scenario.road.friction, gravity_mps2=params.gravity_mps2)
    try:
        plant_obj = make_plant(plant, scenario=scenario, road=road, params=params, progress=progress)
    except BaseException:
        _close_controller(ctrl)    # a plug-in's process must not outlive the set-up
        raise
    return World(scenario=scenario, params=params, path=path, road=road, controller=ctrl, plant=plant_obj,
                 speed_profile=profile, warnings=tuple(warnings))


def _without_absent_lags(scenario: Scenario, *, plant: str) -> Scenario:
    """The default tunings predict the MuJoCo car's steering servo and tyre relaxation
    (assets/rcv/tuning.yaml: actuator_model lag). The bicycle plant has neither, and a model of a
    lag the plant does not have drove dynamic-2ws into a rate-limit steering cycle there (24 mrad
    steps from 3.7 to 7.5 m/s on an R 20 m arc); so on the bicycle plant a default-tuned dynamic
    MPC predicts no lag, unless the scenario states mpc.actuator_model. The kinematic MPCs keep
    it: their model has no lateral dynamics, and the lag stands in for the bicycle's too (without
    it kinematic-2ws leaves the lane at 25 m/s)."""
    mpc_section = scenario.raw.get("mpc") if isinstance(scenario.raw, dict) else None
    if plant != "bicycle" or (isinstance(mpc_section, dict) and "actuator_model" in mpc_section):
        return scenario
    controllers = {name: (dataclasses.replace(config, actuator_model="none")
                          if name in scenario.default_tuned and name.startswith("dynamic")
                          and config.actuator_model == "lag" else config)
                   for name, config in scenario.controllers.items()}
    return dataclasses.replace(scenario, controllers=controllers)


# The default time limit: this many times the profile's travel time, plus a start allowance.
DURATION_MARGIN = 1.5
DURATION_START_S = 30.0


def default_duration_s(path, profile) -> float:
    """Time limit of a scenario that states none: DURATION_MARGIN x the time the speed profile
    takes over the path (at least 1 m/s anywhere) plus DURATION_START_S. A fixed 120 s ended a
    1464 m road at 10 m/s as `timeout` while the car was driving it well."""
    speed = np.maximum(np.asarray(profile.speed_mps, dtype=float), 1.0)
    ds = np.diff(path.s_m)
    travel = float(np.sum(ds / (0.5 * (speed[1:] + speed[:-1])))) if len(ds) else 0.0
    return DURATION_MARGIN * travel + DURATION_START_S


# A kinematic bicycle assumes the tyres roll where they point (no slip angle); that holds while
# the lateral acceleration is a small share of what friction gives, the tyres in their linear
# range with slip angles of a degree or two (the usual bound for kinematic path-tracking models
# is ~0.5 mu g; beyond it the yaw response lags the steering, which the kinematic model ignores).
KINEMATIC_VALID_FRICTION_SHARE = 0.5


def model_validity_warnings(*, controller, path, profile, friction: float, gravity_mps2: float) -> list[str]:
    """One line for a kinematic MPC whose reference (profile speed^2 x path curvature) asks more
    lateral acceleration than the kinematic model holds to (KINEMATIC_VALID_FRICTION_SHARE of
    mu g), naming the speed it holds to at the tightest turn; [] otherwise."""
    if not (isinstance(controller, str) and controller.startswith("kinematic-")):
        return []
    kappa = np.abs(np.asarray(path.curvature_1pm, dtype=float))
    speed = np.asarray(profile.speed_mps, dtype=float)
    asked = speed ** 2 * kappa
    valid_mps2 = KINEMATIC_VALID_FRICTION_SHARE * friction * gravity_mps2
    worst = int(np.argmax(asked))
    if not asked[worst] > valid_mps2:
        return []
    valid_speed = float(np.sqrt(valid_mps2 / kappa[worst]))
    return [f"controller {controller}: the kinematic model holds to ay {valid_mps2:.2g} m/s² "
            f"({KINEMATIC_VALID_FRICTION_SHARE:g} μg), i.e. to {valid_speed:.1f} m/s in this path's tightest turn "
            f"(R {1.0 / kappa[worst]:.1f} m at s = {float(path.s_m[worst]):.0f} m), where the reference asks "
            f"{asked[worst]:.2g} m/s² at {speed[worst]:.1f} m/s; a dynamic MPC models the tyres there"]


def _gnss_rate_warnings(scenario: Scenario, *, ts_s: float) -> list[str]:
    """The EKF takes at most one GNSS fix a control period (rcvsim.estimation.channels): a
    faster receiver is said so, not silently slowed."""
    rate_hz = scenario.noise.channels.gnss.rate_hz
    if scenario.estimator != "ekf" or rate_hz * ts_s <= 1.0 + 1e-9:
        return []
    return [f"noise.gnss.rate_hz: {rate_hz:g} Hz is above the control rate ({1.0 / ts_s:.4g} Hz); "
            f"the EKF fuses one fix a control period"]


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
              seed: int | None, path_xy: np.ndarray | None = None,
              before_metrics: Sequence[Callable[[], str | None]] = (),
              figure_executor: concurrent.futures.Executor | None = None) -> tuple[list[str], list[str]]:
    """Write a finished run into run_dir; return (names written, warnings).

    Order: trace.csv, summary.png, fig4_*.png, estimation.png (with an estimator),
    controller_error.txt (a plug-in whose step raised), then each `before_metrics` writer (recordings;
    each returns the name it wrote or None), then metrics.json LAST, so a metrics.json on disk
    means every other file is complete. Each file is atomic (rcvsim.util.files). A figure that
    cannot be drawn (e.g. coordinates that overflow the plot) is a warning, never a lost run;
    a file that cannot be written is an OutputError naming it. figure_executor: the figures are
    drawn in its workers, side by side (rcvsim.review.run_figures; `rcvsim run`), in any order,
    all ended before the next file; a file that cannot be written may then leave other figures
    beside it.
    """
    if not run_dir.is_dir():
        raise OutputError(f"{cut(str(run_dir), limit=PATH_CHARS_MAX)}: the run directory vanished during the "
                          f"run; trace.csv and metrics.json were not written")
    metrics = run_metrics(result, scenario=scenario, controller=controller, plant=plant, seed=seed)
    try:
        # A reused (--overwrite) directory loses its old metrics.json first: metrics.json on disk
        # always describes the files beside it.
        (run_dir / "metrics.json").unlink(missing_ok=True)
    except OSError as exc:
        raise OutputError(f"{cut(str(run_dir / 'metrics.json'), limit=PATH_CHARS_MAX)}: cannot replace "
                          f"({exc.strerror})") from None
    try:
        return _write_files(result, run_dir, metrics=metrics, scenario=scenario, controller=controller,
                            plant=plant, path_xy=path_xy, before_metrics=before_metrics,
                            figure_executor=figure_executor)
    except OutputError as exc:
        raise OutputError(f"{exc}; metrics.json not written: the run directory is incomplete") from None


def run_metrics(result: RunResult, *, scenario: Scenario, controller: str, plant: str,
                seed: int | None) -> dict:
    """What metrics.json holds (before jsonable): the run's metrics, then what ran (the
    scenario's name, controller, plant and the noise seed used)."""
    metrics = dict(result.metrics)
    metrics.update({"scenario": scenario.name, "controller": controller, "plant": plant,
                    "seed": scenario.seed if seed is None else seed})
    return metrics


def _write_files(result: RunResult, run_dir: FilePath, *, metrics: dict, scenario: Scenario, controller: str,
                 plant: str, path_xy, before_metrics, figure_executor) -> tuple[list[str], list[str]]:
    written, notes = ["trace.csv"], []
    result.trace.write_csv(run_dir / "trace.csv")
    facts = ScenarioFacts(name=scenario.name, speed_mps=scenario.speed_mps,
                          road=RoadFacts(width_m=scenario.road.width_m))
    data = RunFigureData(trace=result.trace.finished(), run_dir=run_dir, scenario=facts, controller=controller,
                         plant=plant, metrics=metrics, path_xy=path_xy)
    drawn, notes = draw_jobs(run_figure_jobs(data), executor=figure_executor)
    written += drawn
    if not len(result.trace):   # the plant ended the run at reset (e.g. a start pose it cannot settle in)
        notes.append(f"no figures: the run ended before its first step ({result.status}: "
                     f"{result.status_reason})")
    if result.controller_error:
        write_text_atomic(run_dir / CONTROLLER_ERROR_FILE, result.controller_error)
        written.append(CONTROLLER_ERROR_FILE)
    for writer in before_metrics:
        name = writer()
        if name is not None:
            written.append(name)
    write_json_atomic(run_dir / "metrics.json", jsonable(metrics))
    written.insert(0, "metrics.json")
    return written, notes
