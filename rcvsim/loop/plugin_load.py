"""Loading a user's plug-in and checking what it gives back, in this process or in its child
(rcvsim.loop.plugin_process): the spec resolved, the object constructed, a step's output checked
field by field, and the user's exceptions told in one line that says where in their code.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import math
import sys
import sysconfig
import traceback
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from mpc.baselines import NO_QP
from mpc.controller import ControllerStep
from mpc.params import VehicleParams
from mpc.reference import ReferencePath
from mpc.types import Command
from rcvsim.inputs.scenario import Scenario
from rcvsim.util.config import ScenarioError
from rcvsim.util.locations import PACKAGE_DIR, PROJECT_DIR
from rcvsim.util.numbers import PATH_CHARS_MAX, cut

SEPARATOR = ":"

class PluginError(ScenarioError):
    """A plug-in spec or object that cannot be used; str(error) is one line."""


def is_plugin_spec(text: str) -> bool:
    """True for `module:Name` / `file.py:Name` (no built-in controller name has a colon)."""
    return SEPARATOR in text


def load_factory(spec: str) -> Any:
    """The class or factory `spec` names; PluginError (one line) when it cannot be found."""
    where, _, attribute = spec.rpartition(SEPARATOR)
    if not where or not attribute.isidentifier():
        raise PluginError(f"controller {spec_shown(spec)}: expected MODULE:NAME or FILE.py:NAME")
    if where.endswith(".py") or "/" in where or "\\" in where:
        module = _module_from_file(spec, FilePath(where))
    else:
        try:
            module = importlib.import_module(where)
        except ModuleNotFoundError as exc:
            raise PluginError(f"controller {spec_shown(spec)}: module not found: {exc.name or where}") from None
        except PLUGIN_RAISES as exc:  # noqa: BLE001 - the user's module may raise anything on import
            raise PluginError(f"controller {spec_shown(spec)}: importing {where} raised "
                              f"{one_line(exc, located=True)}") from None
    if not hasattr(module, attribute):
        raise PluginError(f"controller {spec_shown(spec)}: {spec_shown(where)} has no attribute {attribute!r}")
    factory = getattr(module, attribute)
    if not callable(factory):
        raise PluginError(f"controller {spec_shown(spec)}: {attribute} is not a class or function")
    return factory


def _module_from_file(spec: str, file: FilePath):
    try:
        found = file.is_file()
    except (OSError, ValueError):
        found = False
    if not found:
        raise PluginError(f"controller {spec_shown(spec)}: file not found: {spec_shown(str(file))}")
    if file.suffix != ".py":
        raise PluginError(f"controller {spec_shown(spec)}: {spec_shown(str(file))} is not a Python file; "
                          "a plug-in is a module (.py) or an importable module name, then :ClassName")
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
        raise PluginError(f"controller {spec_shown(spec)}: importing {spec_shown(str(file))} raised "
                          f"{one_line(exc, located=True)}") from None
    return module


# What a plug-in's own code may raise that is its failure, not the process's: sys.exit(), and a
# KeyboardInterrupt or GeneratorExit it raises itself (the CLI's signals never raise inside a run,
# rcvsim.util.signals; their start-up interrupt is none of these, so it still ends the command; a
# GeneratorExit from step was a traceback in the plug-in's process).
PLUGIN_RAISES = (Exception, SystemExit, KeyboardInterrupt, GeneratorExit)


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
    shown = spec_shown(label)
    if factory is not None:
        try:
            controller = factory(scenario=scenario, params=params, path=path, speed_mps=scenario.speed_mps,
                                 ts_s=ts_s)
        except PLUGIN_RAISES as exc:  # noqa: BLE001
            raise PluginError(f"controller {shown}: constructing it raised {one_line(exc, located=True)}") from None
    for method in ("reset", "step"):
        if not callable(getattr(controller, method, None)):
            raise PluginError(f"controller {shown}: does not satisfy the Controller protocol "
                              f"(no {method}() method)")
    name = getattr(controller, "name", None)
    if not isinstance(name, str) or not name.strip():
        name = label.rpartition(SEPARATOR)[2] or label
    return controller, name


class PluginFailure(Exception):
    """A plug-in call that failed where the testbed can say how (rcvsim.loop.plugin_process): `line`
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


# Rows a plug-in's predicted_states / reference_states / reference_inputs may hold (the trace
# keeps their x, y per step): far beyond any horizon, short of a memory problem.
ARRAY_ROWS_MAX = 10_000
# qp_iterations and reference_index travel as int64 from the plug-in's process (10**400 was a
# struct.error traceback there); no QP iterates, and no path has points, beyond 10**9.
COUNT_MAX = 10**9
_INPUT_COLUMNS_MAX = 3     # ax, steer_front, steer_rear
_TEXT_CHARS_MAX = 200


def normalized_step(out: Any) -> tuple[ControllerStep | None, str]:
    """(the step as a ControllerStep of plain types, '') or (None, what is wrong): a bare Command
    becomes a ControllerStep; every field of a ControllerStep is checked, since the run writes
    each into the trace (see mpc.controller.ControllerStep for the fields)."""
    fields, problem = normalized_fields(out)
    return (None, problem) if fields is None else (ControllerStep(**fields), "")


def normalized_fields(out: Any) -> tuple[dict[str, Any] | None, str]:
    """normalized_step's checked fields, before they become a ControllerStep (a caller that
    changes some, as the plug-in wrapper the command, builds the step once)."""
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
        return {"command": command, "solver_status": NO_QP, "solve_time_s": 0.0, "step_time_s": 0.0}, ""
    fields: dict[str, Any] = {"command": command}
    for field in ("solve_time_s", "step_time_s"):
        value = getattr(out, field)
        if not _is_number(value) or not math.isfinite(value) or value < 0:
            return None, _bad(field, value, "a finite number of seconds >= 0")
        fields[field] = float(value)
    for field in ("qp_iterations", "reference_index"):
        value = getattr(out, field)
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
                or not 0 <= value <= COUNT_MAX:
            return None, _bad(field, value, f"an integer in [0, {COUNT_MAX}]")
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
    return fields, ""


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
    testbed's call into it is left out: the same text in-process and in rcvsim.loop.plugin_process)."""
    tb = exc.__traceback__.tb_next if exc.__traceback__ is not None else None
    return "".join(traceback.format_exception(type(exc), exc, tb))


def spec_shown(text: str) -> str:
    return cut(text, limit=PATH_CHARS_MAX)


# A user's exception text in full up to this (the keyword a TypeError names comes last); the
# whole error line is still held to rcvsim.util.numbers.MESSAGE_CHARS_MAX.
_EXCEPTION_CHARS_MAX = 200
# Frames in these are not the user's: rcvsim, mpc, the standard library and installed packages.
_NOT_USER_CODE = tuple({str(PACKAGE_DIR), str(PROJECT_DIR / "mpc"),
                        *(sysconfig.get_paths()[k] for k in ("stdlib", "platstdlib", "purelib", "platlib"))})


def one_line(exc: BaseException, *, located: bool = False) -> str:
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
