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
from typing import Any, Callable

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
        except PLUGIN_RAISES as exc:  # noqa: BLE001 - the user's module may raise anything on import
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
    except PLUGIN_RAISES as exc:  # noqa: BLE001 - a plug-in's sys.exit() is its failure, not the CLI's
        del sys.modules[name]
        raise PluginError(f"controller {_spec(spec)}: importing {_spec(str(file))} raised "
                          f"{_one_line(exc, located=True)}") from None
    return module


def make_plugin(controller: Any, *, scenario: Scenario, params: VehicleParams, path: ReferencePath,
                start: VehicleState, label: str | None = None,
                stop_requested: Callable[[], bool] | None = None) -> "PluginController":
    """A plug-in (a spec string, a class/factory, or an object with reset/step) constructed,
    probed and wrapped; PluginError names what is wrong.

    A spec string runs in a child process under the scenario's controller_deadline (rcvsim.deadline,
    rcvsim.plugin_process) unless the deadline is disabled; a class, factory or object (the Python
    API) runs in this process. stop_requested: polled while waiting for the child (the CLI's
    signal handlers set it); True abandons the call with rcvsim.signals.StepInterrupted."""
    ts_s = scenario.baselines.ts_s
    deadline = scenario.controller_deadline
    config = PluginConfig(ts_s=ts_s, ax_max_mps2=scenario.baselines.ax_max_mps2,
                          steer_max_rad=params.steer_max_rad, steer_rate_max_radps=params.steer_rate_max_radps)
    if isinstance(controller, str) and deadline.enabled:
        from rcvsim.plugin_process import RemotePlugin

        label = label or controller
        remote = RemotePlugin(controller, scenario=scenario, params=params, path=path,
                              hard_limit_s=deadline.hard_limit_s, stop_requested=stop_requested)
        wrapped = PluginController(remote, name=remote.name[:_NAME_CHARS_MAX], config=config)
        try:
            wrapped.probe(start, where=f"controller {_spec(label)}")
        except BaseException:
            wrapped.close()
            raise
        return wrapped
    controller, name = construct(controller, scenario=scenario, params=params, path=path, label=label)
    wrapped = PluginController(controller, name=name[:_NAME_CHARS_MAX], config=config)
    wrapped.probe(start, where=f"controller {_spec(label or name)}")
    return wrapped


# What a plug-in's own code may raise that is its failure, not the process's: sys.exit() and a
# KeyboardInterrupt it raises itself (the CLI's signals never raise inside a run, rcvsim.signals).
PLUGIN_RAISES = (Exception, SystemExit, KeyboardInterrupt)


def construct(controller: Any, *, scenario: Scenario, params: VehicleParams, path: ReferencePath,
              label: str | None = None) -> tuple[Any, str]:
    """(the object with reset/step, its name) for a spec, class, factory or object; PluginError
    (one line) when it cannot be loaded or constructed or lacks reset/step."""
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
        except PLUGIN_RAISES as exc:  # noqa: BLE001
            raise PluginError(f"controller {shown}: constructing it raised {_one_line(exc, located=True)}") from None
    for method in ("reset", "step"):
        if not callable(getattr(controller, method, None)):
            raise PluginError(f"controller {shown}: does not satisfy the Controller protocol "
                              f"(no {method}() method)")
    name = getattr(controller, "name", None)
    if not isinstance(name, str) or not name.strip():
        name = label.rpartition(SEPARATOR)[2] or label
    return controller, name


class PluginFailure(Exception):
    """A plug-in call that failed where the testbed can say how (rcvsim.plugin_process): `line`
    is the one-line reason, `details` a traceback or '' and `fatal` True when the plug-in can
    never be called again (its process was stopped or died)."""

    def __init__(self, line: str, *, details: str = "", fatal: bool = False, raised: bool = False,
                 located: str = "") -> None:
        super().__init__(line)
        self.line = line
        self.located = located   # line with where in the user's code it was raised
        self.details = details
        self.fatal = fatal
        self.raised = raised     # the plug-in's code raised (as opposed to: returned a bad value)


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
        # A failure no reset clears (the plug-in's process is gone): set by probe or a call.
        self._fatal = ""
        self.failure_traceback = ""
        self.clipped_steps = 0
        self.clip_counts = dict.fromkeys(CLIP_LIMITS, 0)

    @property
    def config(self) -> PluginConfig:
        return self._config

    def probe(self, start: VehicleState, *, where: str) -> None:
        """reset, one step at `start`, reset: a plug-in that cannot step fails here, with one line.
        A plug-in past its hard limit (or whose process died) does not: the run then starts with
        its driving ended and ends `controller_failed` with the reason, as it would later."""
        try:
            self.inner.reset()
            out = self.inner.step(start, time_s=0.0)
        except PluginFailure as exc:
            if exc.fatal:
                self._fatal = f"plug-in {exc.line} (probing it at the start pose)"
                return
            if exc.raised:
                raise PluginError(f"{where}: probing it at the start pose raised {exc.located or exc.line}") from None
            raise PluginError(f"{where}: {exc.line}") from None
        except PLUGIN_RAISES as exc:  # noqa: BLE001
            raise PluginError(f"{where}: probing it at the start pose raised "
                              f"{_one_line(exc, located=True)}") from None
        _, problem = normalized_step(out)
        if problem:
            raise PluginError(f"{where}: {problem}")
        self.reset()

    def reset(self) -> None:
        self._u_prev = (0.0, 0.0, 0.0)
        self._failure = self._fatal
        self.failure_traceback = ""
        self.clipped_steps = 0
        self.clip_counts = dict.fromkeys(CLIP_LIMITS, 0)
        if self._fatal:
            return
        try:
            self.inner.reset()
        except PluginFailure as exc:
            self._fail(f"plug-in reset raised {exc.line}" if exc.raised else f"plug-in {exc.line}",
                       details=exc.details, fatal=exc.fatal, time_s=0.0)
        except PLUGIN_RAISES as exc:  # noqa: BLE001 - the run records it instead of dying with it
            self._fail(f"plug-in reset raised {_one_line(exc)}", details=user_traceback(exc), time_s=0.0)

    def close(self) -> None:
        """End the plug-in's process, if it has one (idempotent)."""
        close = getattr(self.inner, "close", None)
        if callable(close) and hasattr(self.inner, "hard_limit_s"):
            close()

    def _fail(self, reason: str, *, details: str, time_s: float, fatal: bool = False) -> None:
        self._failure = reason
        if fatal:
            self._fatal = reason
        # The whole traceback, for the user to debug with: the run prints it, writes it to
        # controller_error.txt and puts it on RunResult.controller_error.
        if details:
            self.failure_traceback = f"at t = {time_s:.2f} s: {details}"

    def step(self, measured: VehicleState, *, time_s: float) -> ControllerStep:
        start = time.perf_counter()
        if self._failure:
            return self._braking(start)
        try:
            out = self.inner.step(measured, time_s=time_s)
        except PluginFailure as exc:
            self._fail(f"plug-in {exc.line}" if not exc.raised else f"plug-in step raised {exc.line}",
                       details=exc.details, fatal=exc.fatal, time_s=time_s)
            return self._braking(start)
        except PLUGIN_RAISES as exc:  # noqa: BLE001 - the run records it instead of dying with it
            self._fail(f"plug-in step raised {_one_line(exc)}", details=user_traceback(exc), time_s=time_s)
            return self._braking(start)
        step, problem = normalized_step(out)
        if problem:
            self._failure = f"plug-in {problem}"
            return self._braking(start)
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


# Rows a plug-in's predicted_states / reference_states / reference_inputs may hold (the trace
# keeps their x, y per step): far beyond any horizon, short of a memory problem.
ARRAY_ROWS_MAX = 10_000
_INPUT_COLUMNS_MAX = 3     # ax, steer_front, steer_rear
_TEXT_CHARS_MAX = 200


def normalized_step(out: Any) -> tuple[ControllerStep | None, str]:
    """(the step as a ControllerStep of plain types, '') or (None, what is wrong): a bare Command
    becomes a ControllerStep; every field of a ControllerStep is checked, since the run writes
    each into the trace (see mpc.controller.ControllerStep for the fields)."""
    command = out.command if isinstance(out, ControllerStep) else out
    if not isinstance(command, Command):
        got = type(command).__name__ if isinstance(out, ControllerStep) else type(out).__name__
        return None, f"step returned {got}, expected a ControllerStep or a Command"
    values = []
    for field in ("ax_mps2", "steer_front_rad", "steer_rear_rad"):
        value = getattr(command, field)
        if not _is_number(value) or not math.isfinite(value):
            return None, f"step returned a command with {field} = {cut(repr(value))}, expected a finite number"
        values.append(float(value))
    command = Command(ax_mps2=values[0], steer_front_rad=values[1], steer_rear_rad=values[2])
    if not isinstance(out, ControllerStep):
        return ControllerStep(command=command, solver_status=NO_QP, solve_time_s=0.0, step_time_s=0.0), ""
    fields: dict[str, Any] = {"command": command}
    for field in ("solve_time_s", "step_time_s"):
        value = getattr(out, field)
        if not _is_number(value) or not math.isfinite(value) or value < 0:
            return None, _bad(field, value, "a finite number of seconds >= 0")
        fields[field] = float(value)
    for field in ("qp_iterations", "reference_index"):
        value = getattr(out, field)
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 0:
            return None, _bad(field, value, "an integer >= 0")
        fields[field] = int(value)
    for field in ("fallback", "stopping"):
        value = getattr(out, field)
        if not isinstance(value, (bool, np.bool_)):
            return None, _bad(field, value, "true or false")
        fields[field] = bool(value)
    for field in ("solver_status", "failure_reason"):
        value = getattr(out, field)
        if not isinstance(value, str):
            return None, _bad(field, value, "a string")
        fields[field] = cut(" ".join(value.split()), limit=_TEXT_CHARS_MAX)
    names = out.state_names
    if not isinstance(names, (tuple, list)) or not all(isinstance(n, str) for n in names) \
            or len(names) > ARRAY_ROWS_MAX:
        return None, _bad("state_names", names, "a tuple of state names (strings)")
    fields["state_names"] = tuple(names)
    for field in ("predicted_states", "reference_states", "reference_inputs"):
        value = getattr(out, field)
        columns = (f"{len(names)} columns (one per state_names entry)" if field != "reference_inputs"
                   else f"at most {_INPUT_COLUMNS_MAX} columns (ax, steer_front, steer_rear)")
        allowed = f"an empty array or a 2-D array of numbers with at most {ARRAY_ROWS_MAX} rows and {columns}"
        array = _numeric_array(value)
        if array is None:
            return None, _bad(field, value, allowed)
        if array.size == 0:
            fields[field] = np.empty((0, 0))
            continue
        width_ok = (array.shape[1] == len(names) if field != "reference_inputs"
                    else array.shape[1] <= _INPUT_COLUMNS_MAX)
        if array.ndim != 2 or array.shape[0] > ARRAY_ROWS_MAX or not width_ok:
            return None, f"step returned {field} of shape {array.shape}, expected {allowed}"
        fields[field] = array
    return ControllerStep(**fields), ""


def _numeric_array(value: Any) -> np.ndarray | None:
    """value as a float array (any shape), or None when it is not an array of real numbers."""
    if isinstance(value, (str, bytes)):
        return None
    try:
        array = np.asarray(value)
    except (ValueError, TypeError):    # ragged nesting
        return None
    if array.dtype.kind not in "biuf" or array.ndim > 2 or (array.ndim < 2 and array.size):
        return None
    return np.asarray(array, dtype=float).reshape(array.shape if array.ndim == 2 else (0, 0))


def _is_number(value: Any) -> bool:
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, float, np.floating, np.integer))


def _bad(field: str, value: Any, allowed: str) -> str:
    return f"step returned {field} = {cut(repr(value), limit=60)} ({type(value).__name__}), expected {allowed}"


def user_traceback(exc: BaseException) -> str:
    """The traceback of an exception a plug-in's method raised, from the plug-in's frame on (the
    testbed's call into it is left out: the same text in-process and in rcvsim.plugin_process)."""
    tb = exc.__traceback__.tb_next if exc.__traceback__ is not None else None
    return "".join(traceback.format_exception(type(exc), exc, tb))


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
