"""Plug-in controllers: a user's controller behind the testbed's one contract.

A plug-in is named `package.module:Name` (imported from sys.path) or `path/to/file.py:Name`
(loaded from that file). `Name` is a class or a factory function; the testbed calls it with
keyword arguments only, the ones the built-in controllers get:

    Name(scenario=Scenario, params=VehicleParams, path=ReferencePath, speed_mps=float, ts_s=float)

path is the reference path with its speed profile (rcvsim.world.reference_path: points_xy
(N, 2) m, heading_rad (N,), speed_at(i, speed_mps), accel_at(i)); speed_mps is the scenario's
top (constant) speed; ts_s the control period (the scenario's mpc.ts_s, as for the baselines).
It returns an object with `reset()` and `step(measured: VehicleState, *, time_s: float)`;
step returns a ControllerStep (mpc.controller) or a bare Command (mpc.types). An object with
reset/step may also be given directly (the Python API).

Units and frames: SI; the measured state is at the CoG, world pose, body-frame velocities
(ISO 8855); steering angles are positive to the left; ax_mps2 is propulsive force over mass.

What the testbed does with a command (PluginController): every command is clipped to the
vehicle's limits before it reaches the plant, |steer| <= params.steer_max_rad, |steer change|
<= params.steer_rate_max_radps * ts_s per period (front and rear), |ax| <= the scenario's
ax_max_mps2; the trace's cmd_* columns hold the clipped command, `clipped_steps` counts the
steps that needed it and `clip_counts` the steps each limit (ax, steering angle, steering rate)
bound on. A non-finite command, a step that raises, or one that returns neither a
ControllerStep nor a Command ends the plug-in's driving: from then on the testbed brakes the car
to a stop at -ax_max_mps2 with the steering held (the MPC's safe stop) and the run ends
`controller_failed` with the reason; a step that raised keeps its traceback
(`failure_traceback`, with the step's time), which the run prints, writes to
controller_error.txt and puts on RunResult.controller_error. Before any run the plug-in is
probed once (reset, one step at the start pose, reset again), so a spec that cannot work fails
with one line first, which keeps the exception's message whole and says where in the user's
code it was raised.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import importlib.util
import math
import sys
import sysconfig
import time
import traceback
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from mpc.baselines import NO_QP
from mpc.controller import STOPPING_STATUS, ControllerStep
from mpc.params import VehicleParams
from mpc.reference import ReferencePath
from mpc.types import Command, VehicleState
from rcvsim.config import ScenarioError
from rcvsim.numbers import PATH_CHARS_MAX, cut
from rcvsim.scenario import Scenario

SEPARATOR = ":"
# The limits a plug-in's command is clipped to, in the order the run's warning lists them.
CLIP_LIMITS = ("ax", "steering angle", "steering rate")
_NAME_CHARS_MAX = 64


class PluginError(ScenarioError):
    """A plug-in spec or object that cannot be used; str(error) is one line."""


def is_plugin_spec(text: str) -> bool:
    """True for `module:Name` / `file.py:Name` (no built-in controller name has a colon)."""
    return SEPARATOR in text


@dataclasses.dataclass(frozen=True)
class PluginConfig:
    """The limits the testbed holds a plug-in's commands to (see the module docstring)."""

    ts_s: float
    ax_max_mps2: float
    steer_max_rad: float
    steer_rate_max_radps: float


def load_factory(spec: str) -> Any:
    """The class or factory `spec` names; PluginError (one line) when it cannot be found."""
    where, _, attribute = spec.rpartition(SEPARATOR)
    if not where or not attribute.isidentifier():
        raise PluginError(f"controller {_spec(spec)}: expected MODULE:NAME or FILE.py:NAME")
    if where.endswith(".py") or "/" in where or "\\" in where:
        module = _module_from_file(spec, FilePath(where))
    else:
        try:
            module = importlib.import_module(where)
        except ModuleNotFoundError as exc:
            raise PluginError(f"controller {_spec(spec)}: module not found: {exc.name or where}") from None
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - the user's module may raise anything on import
            raise PluginError(f"controller {_spec(spec)}: importing {where} raised "
                              f"{_one_line(exc, located=True)}") from None
    if not hasattr(module, attribute):
        raise PluginError(f"controller {_spec(spec)}: {_spec(where)} has no attribute {attribute!r}")
    factory = getattr(module, attribute)
    if not callable(factory):
        raise PluginError(f"controller {_spec(spec)}: {attribute} is not a class or function")
    return factory


def _module_from_file(spec: str, file: FilePath):
    try:
        found = file.is_file()
    except (OSError, ValueError):
        found = False
    if not found:
        raise PluginError(f"controller {_spec(spec)}: file not found: {_spec(str(file))}")
    if file.suffix != ".py":
        raise PluginError(f"controller {_spec(spec)}: {_spec(str(file))} is not a Python file; a plug-in is a "
                          f"module (.py) or an importable module name, then :ClassName")
    # A name of its own per file, so two plug-ins called controller.py never share a module.
    digest = hashlib.sha1(str(file.resolve()).encode()).hexdigest()[:12]
    name = f"rcvsim_plugin_{digest}"
    loader_spec = importlib.util.spec_from_file_location(name, file)
    module = importlib.util.module_from_spec(loader_spec)
    sys.modules[name] = module       # dataclasses and pickling look the module up by name
    try:
        loader_spec.loader.exec_module(module)
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - a plug-in's sys.exit() is its failure, not the CLI's
        del sys.modules[name]
        raise PluginError(f"controller {_spec(spec)}: importing {_spec(str(file))} raised "
                          f"{_one_line(exc, located=True)}") from None
    return module


def make_plugin(controller: Any, *, scenario: Scenario, params: VehicleParams, path: ReferencePath,
                start: VehicleState, label: str | None = None) -> "PluginController":
    """A plug-in (a spec string, a class/factory, or an object with reset/step) constructed,
    probed and wrapped; PluginError names what is wrong."""
    ts_s = scenario.baselines.ts_s
    if isinstance(controller, str):
        label = label or controller
        factory = load_factory(controller)
    elif isinstance(controller, type) or (callable(controller) and not hasattr(controller, "step")):
        factory = controller
        label = label or getattr(controller, "__name__", type(controller).__name__)
    else:
        factory = None
        label = label or type(controller).__name__
    shown = _spec(label)
    if factory is not None:
        try:
            controller = factory(scenario=scenario, params=params, path=path, speed_mps=scenario.speed_mps,
                                 ts_s=ts_s)
        except Exception as exc:  # noqa: BLE001
            raise PluginError(f"controller {shown}: constructing it raised {_one_line(exc, located=True)}") from None
    for method in ("reset", "step"):
        if not callable(getattr(controller, method, None)):
            raise PluginError(f"controller {shown}: does not satisfy the Controller protocol "
                              f"(no {method}() method)")
    config = PluginConfig(ts_s=ts_s, ax_max_mps2=scenario.baselines.ax_max_mps2,
                          steer_max_rad=params.steer_max_rad, steer_rate_max_radps=params.steer_rate_max_radps)
    name = getattr(controller, "name", None)
    if not isinstance(name, str) or not name.strip():
        name = label.rpartition(SEPARATOR)[2] or label
    wrapped = PluginController(controller, name=name[:_NAME_CHARS_MAX], config=config)
    wrapped.probe(start, where=f"controller {shown}")
    return wrapped


class PluginController:
    """A user's controller with the testbed's command contract (module docstring)."""

    def __init__(self, inner: Any, *, name: str, config: PluginConfig) -> None:
        self.inner = inner
        self.name = name
        self._config = config
        self._u_max = (config.ax_max_mps2, config.steer_max_rad, config.steer_max_rad)
        # ax has no rate limit of the vehicle's; only the steering's slew is physical.
        self._rate_max_step = (math.inf, config.steer_rate_max_radps * config.ts_s,
                               config.steer_rate_max_radps * config.ts_s)
        self._u_prev = (0.0, 0.0, 0.0)
        self._failure = ""
        self.failure_traceback = ""
        self.clipped_steps = 0
        self.clip_counts = dict.fromkeys(CLIP_LIMITS, 0)

    @property
    def config(self) -> PluginConfig:
        return self._config

    def probe(self, start: VehicleState, *, where: str) -> None:
        """reset, one step at `start`, reset: a plug-in that cannot step fails here, with one line."""
        try:
            self.inner.reset()
            out = self.inner.step(start, time_s=0.0)
        except Exception as exc:  # noqa: BLE001
            raise PluginError(f"{where}: probing it at the start pose raised "
                              f"{_one_line(exc, located=True)}") from None
        problem = _problem(out)
        if problem:
            raise PluginError(f"{where}: {problem}")
        self.reset()

    def reset(self) -> None:
        self.inner.reset()
        self._u_prev = (0.0, 0.0, 0.0)
        self._failure = ""
        self.failure_traceback = ""
        self.clipped_steps = 0
        self.clip_counts = dict.fromkeys(CLIP_LIMITS, 0)

    def step(self, measured: VehicleState, *, time_s: float) -> ControllerStep:
        start = time.perf_counter()
        if self._failure:
            return self._braking(start)
        try:
            out = self.inner.step(measured, time_s=time_s)
        except Exception as exc:  # noqa: BLE001 - the run records it instead of dying with it
            self._failure = f"plug-in step raised {_one_line(exc)}"
            # The whole traceback, for the user to debug with: the run prints it, writes it to
            # controller_error.txt and puts it on RunResult.controller_error.
            self.failure_traceback = f"at t = {time_s:.2f} s: {traceback.format_exc()}"
            return self._braking(start)
        problem = _problem(out)
        if problem:
            self._failure = f"plug-in {problem}"
            return self._braking(start)
        step = out if isinstance(out, ControllerStep) else ControllerStep(
            command=out, solver_status=NO_QP, solve_time_s=0.0, step_time_s=0.0)
        command = step.command
        u = (float(command.ax_mps2), float(command.steer_front_rad), float(command.steer_rear_rad))
        clipped = self._clip(u)
        self._u_prev = clipped
        if clipped != u:
            self._count_clipping(u, clipped)
            self.clipped_steps += 1
            command = Command(ax_mps2=clipped[0], steer_front_rad=clipped[1], steer_rear_rad=clipped[2])
        return dataclasses.replace(step, command=command,
                                   step_time_s=max(step.step_time_s, time.perf_counter() - start))

    def _count_clipping(self, u: tuple[float, float, float], clipped: tuple[float, ...]) -> None:
        """Which limits this step's command met (each counted once a step, front and rear
        together): the angle where the command was beyond ±steer_max, the rate where the
        angle-limited command still moved too far from the previous one."""
        met = set()
        if clipped[0] != u[0]:
            met.add("ax")
        for k in (1, 2):
            angle_limited = min(max(u[k], -self._u_max[k]), self._u_max[k])
            if angle_limited != u[k]:
                met.add("steering angle")
            if clipped[k] != angle_limited:
                met.add("steering rate")
        for limit in met:
            self.clip_counts[limit] += 1

    def clipping_summary(self, steps: int) -> str:
        """'172 of 868 commands clipped to the vehicle's limits: ax 172 (|ax| <= 2.45 m/s²)', or ''."""
        if not self.clipped_steps:
            return ""
        c = self._config
        bounds = {"ax": f"|ax| <= {c.ax_max_mps2:g} m/s²", "steering angle": f"|δ| <= {c.steer_max_rad:g} rad",
                  "steering rate": f"|δ̇| <= {c.steer_rate_max_radps:g} rad/s"}
        met = ", ".join(f"{limit} {n} ({bounds[limit]})" for limit, n in self.clip_counts.items() if n)
        return f"{self.clipped_steps} of {steps} commands clipped to the vehicle's limits: {met}"

    def _clip(self, u: tuple[float, float, float]) -> tuple[float, ...]:
        """mpc.controller.clip_to_limits on floats against the previous command: this runs every
        period of every env step (rcvsim.gym)."""
        return tuple(min(max(value, -limit, prev - rate), limit, prev + rate)
                     for value, prev, limit, rate in zip(u, self._u_prev, self._u_max, self._rate_max_step))

    def _braking(self, start: float) -> ControllerStep:
        u = self._clip((-float(self._config.ax_max_mps2), self._u_prev[1], self._u_prev[2]))
        self._u_prev = tuple(float(v) for v in u)
        return ControllerStep(command=Command(ax_mps2=float(u[0]), steer_front_rad=float(u[1]),
                                              steer_rear_rad=float(u[2])),
                              solver_status=STOPPING_STATUS, solve_time_s=0.0,
                              step_time_s=time.perf_counter() - start, stopping=True,
                              failure_reason=self._failure)


def _problem(out: Any) -> str:
    """What is wrong with a step's return value, or ''."""
    command = out.command if isinstance(out, ControllerStep) else out
    if not isinstance(command, Command):
        got = type(command).__name__ if isinstance(out, ControllerStep) else type(out).__name__
        return f"step returned {got}, expected a ControllerStep or a Command"
    for field in ("ax_mps2", "steer_front_rad", "steer_rear_rad"):
        value = getattr(command, field)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
                or not math.isfinite(value):
            return f"step returned a command with {field} = {cut(repr(value))}, expected a finite number"
    return ""


def _spec(text: str) -> str:
    return cut(text, limit=PATH_CHARS_MAX)


# A user's exception text in full up to this (the keyword a TypeError names comes last); the
# whole error line is still held to rcvsim.numbers.MESSAGE_CHARS_MAX.
_EXCEPTION_CHARS_MAX = 200
# Frames in these are not the user's: rcvsim, mpc, the standard library and installed packages.
_HERE = FilePath(__file__).resolve().parent
_NOT_USER_CODE = tuple({str(_HERE), str(_HERE.parent / "mpc"),
                        *(sysconfig.get_paths()[k] for k in ("stdlib", "platstdlib", "purelib", "platlib"))})


def _one_line(exc: BaseException, *, located: bool = False) -> str:
    """`Type: message`, and with `located` where in the user's code it was raised (the exit-2
    errors of construction and probing have no traceback to show it)."""
    text = " ".join(str(exc).split())
    where = _raised_at(exc) if located else ""
    said = f"{type(exc).__name__}: {cut(text, limit=_EXCEPTION_CHARS_MAX)}" if text else type(exc).__name__
    return f"{said} ({where})" if where else said


def _raised_at(exc: BaseException) -> str:
    """'plug.py line 3 in __init__': the innermost frame of the user's code, '' when the
    exception was raised in rcvsim's own (a call with the wrong keywords)."""
    frame = None
    tb = exc.__traceback__
    while tb is not None:
        if not tb.tb_frame.f_code.co_filename.startswith(_NOT_USER_CODE):
            frame = tb
        tb = tb.tb_next
    if frame is None:
        return ""
    code = frame.tb_frame.f_code
    return f"{FilePath(code.co_filename).name} line {frame.tb_lineno} in {code.co_name}"
