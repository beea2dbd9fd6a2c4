"""The public Python API: scenarios, worlds, runs, run directories and recorders.

Thin wrappers over rcvsim.inputs.scenario, rcvsim.pipeline.session and rcvsim.review: the one simulation loop
is rcvsim.loop.runner's, whether a run starts here, on the command line or in rcvsim.gym_env.
Exported at the package's top level (`rcvsim.run`, `rcvsim.load_scenario`, ...); README
"Python API" has a runnable example. Errors in user input are InputError (rcvsim.util.errors;
ScenarioError for the scenario's) or the mpc package's MpcInputError, ValueErrors whose str is
one line.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path as FilePath
from typing import Any

import yaml

from mpc.params import VehicleParams
from rcvsim.inputs.scenario import Scenario, scenario_from_mapping
from rcvsim.inputs.scenario import load_scenario as _load_named
from rcvsim.loop.runner import RunResult, StepObserver
from rcvsim.pipeline.run import write_outputs
from rcvsim.pipeline.session import World, prepare_run_dir
from rcvsim.pipeline.session import build_world as _build_world
from rcvsim.util.config import ScenarioError

# A controller: a built-in name ("dynamic-2ws", see `python -m rcvsim list`), a plug-in spec
# ("pkg.mod:Name", "file.py:Name"), a class or factory taking the plug-in keywords, or an object
# with reset() and step() (rcvsim.loop.plugins says what each gets and must return).
ControllerLike = Any


def load_scenario(source: str | os.PathLike | Mapping[str, Any], *, overrides: Sequence[str] = (),
                  source_name: str | None = None) -> Scenario:
    """A validated scenario from a name (`scenarios/<name>.yaml`), a YAML file path, or a
    mapping with the file's content (then `source_name` is required: it names the scenario in
    error messages). overrides: `KEY=VALUE` strings as for `--set` (e.g. "speed_mps=8")."""
    if isinstance(source, Mapping):
        if source_name is None:
            raise ScenarioError("source_name: required when the scenario is a mapping "
                                "(it names the scenario in error messages)")
        return scenario_from_mapping(source, source_name=source_name, overrides=tuple(overrides))
    if source_name is not None:
        raise ScenarioError("source_name: only for a scenario given as a mapping")
    text = os.fspath(source)
    if isinstance(source, os.PathLike) and "/" not in text and not text.endswith((".yaml", ".yml")):
        text = f"./{text}"     # a Path object always means a file, never a scenario name
    return _load_named(text, overrides=tuple(overrides))


def build_world(scenario: Scenario, *, controller: ControllerLike = None, plant: str | None = None,
                params: VehicleParams | None = None) -> World:
    """The path, road, speed profile, controller and plant of one run, validated; nothing is
    simulated yet. controller: None for the scenario's default; plant: "bicycle" or "mujoco"
    (None: the scenario's). Call `.run()` on the result once (the plant is closed after)."""
    controller = scenario.default_controller if controller is None else controller
    return _build_world(scenario=scenario, controller=controller, plant=plant or scenario.default_plant,
                        params=params)


def run(scenario: Scenario, *, controller: ControllerLike = None, plant: str | None = None,
        seed: int | None = None, observers: Sequence[StepObserver] = ()) -> RunResult:
    """Build a world and run it: result.status / .status_reason, result.metrics (the
    metrics.json values), result.trace (rows; `.arrays()` gives every column as numpy arrays),
    result.controller_error (a plug-in whose step raised: its traceback; else "").
    seed: the sensor-noise seed (None: the scenario's)."""
    world = build_world(scenario, controller=controller, plant=plant)
    return world.run(seed=seed, observers=observers)


def controller_name(world: World) -> str:
    """The name a world's controller goes by in files (a built-in's name, a plug-in's `name`)."""
    return world.controller.name


def write_run_dir(result: RunResult, run_dir: str | os.PathLike, *, world: World, seed: int | None = None,
                  observers: Sequence[StepObserver] = (), overwrite: bool = False) -> list[str]:
    """Write the run directory as `python -m rcvsim run` does (metrics.json, trace.csv,
    figures, and each observer's file, finished here); returns the names written. A non-empty
    directory is refused unless overwrite."""
    directory = prepare_run_dir(FilePath(run_dir), overwrite=overwrite)
    written, _ = write_outputs(result, directory, world=world, seed=seed, observers=observers)
    return written


def rerun_recorder(world: World, *, path: str | os.PathLike | None = None, connect: str | None = None):
    """An observer writing a Rerun recording to `path` (.rrd) and/or streaming to a viewer at
    `connect`; pass it to run()/World.run and then to write_run_dir, which finishes it."""
    from rcvsim.review.recording import RerunRecorder

    source = world.scenario.source
    text = source.read_text() if source.is_file() else yaml.safe_dump(dict(world.scenario.raw), sort_keys=False)
    return RerunRecorder(road=world.road, params=world.params, path=None if path is None else FilePath(path),
                         connect=connect, scenario_text=text, estimation=world.scenario.estimator != "none")


def video_recorder(world: World, *, path: str | os.PathLike, width_px: int = 640, height_px: int = 480,
                   fps: float = 30, top_view: bool = False):
    """An observer rendering an MP4 headless (MuJoCo's renderer, both plants); finished by
    write_run_dir. Raises VideoUnavailable where there is no OpenGL."""
    from rcvsim.review.video import VideoRecorder

    return VideoRecorder(road=world.road, params=world.params, path=FilePath(path),
                         ts_s=world.controller.config.ts_s, width_px=width_px, height_px=height_px,
                         fps=fps, top_view=top_view)
