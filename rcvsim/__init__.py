"""rcvsim: a testbed for MPC path following with the KTH Research Concept Vehicle.

The public API (docs/api.md, "Python API") is exported here lazily, so `python -m rcvsim` and the
light modules do not import MuJoCo, Rerun or matplotlib until they are used.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# Public name -> the module that defines it.
_EXPORTS = {
    "load_scenario": "rcvsim.api",
    "build_world": "rcvsim.api",
    "run": "rcvsim.api",
    "write_run_dir": "rcvsim.api",
    "rerun_recorder": "rcvsim.api",
    "video_recorder": "rcvsim.api",
    "controller_name": "rcvsim.api",
    "Scenario": "rcvsim.inputs.scenario",
    "ScenarioError": "rcvsim.util.config",
    "InputError": "rcvsim.util.errors",
    "MpcInputError": "mpc.errors",
    "World": "rcvsim.pipeline.session",
    "RunResult": "rcvsim.loop.runner",
    "Trace": "rcvsim.loop.trace",
    "Controller": "mpc.controller",
    "ControllerStep": "mpc.controller",
    "Command": "mpc.types",
    "VehicleState": "mpc.types",
    "VehicleParams": "mpc.params",
    "ReferencePath": "mpc.reference",
}

__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:
    from mpc.controller import Controller, ControllerStep
    from mpc.errors import MpcInputError
    from mpc.params import VehicleParams
    from mpc.reference import ReferencePath
    from mpc.types import Command, VehicleState
    from rcvsim.api import (
        build_world,
        controller_name,
        load_scenario,
        rerun_recorder,
        run,
        video_recorder,
        write_run_dir,
    )
    from rcvsim.inputs.scenario import Scenario
    from rcvsim.loop.runner import RunResult
    from rcvsim.loop.trace import Trace
    from rcvsim.pipeline.session import World
    from rcvsim.util.config import ScenarioError
    from rcvsim.util.errors import InputError


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'rcvsim' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
