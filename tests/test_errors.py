"""One error contract in types (issue 25): every input error of rcvsim is an InputError, every
one of the mpc package an MpcInputError, no class shadows a builtin exception, and the command
line turns each into one line and exit 2.

The classes are found by importing every module of both packages, so a new sibling
`class FooError(ValueError)` fails the test without anyone listing it here.
"""

from __future__ import annotations

import builtins
import importlib
import inspect
import pkgutil
import types

import pytest

import mpc
import rcvsim
from mpc.errors import MpcInputError
from rcvsim import cli
from rcvsim.util.errors import INPUT_ERRORS, InputError

BUILTIN_EXCEPTIONS = frozenset(name for name, value in vars(builtins).items()
                               if isinstance(value, type) and issubclass(value, BaseException))


def _modules(package: types.ModuleType) -> list[types.ModuleType]:
    # __main__ runs the command line when imported; it defines no class.
    names = [m.name for m in pkgutil.walk_packages(package.__path__, package.__name__ + ".")
             if not m.name.endswith(".__main__")]
    return [package, *(importlib.import_module(name) for name in names)]


def _exceptions(modules) -> list[type[BaseException]]:
    """The exception classes the modules define (not those they import)."""
    return [value for module in modules for value in vars(module).values()
            if inspect.isclass(value) and issubclass(value, BaseException) and value.__module__ == module.__name__]


def _off_contract(classes, base: type) -> list[str]:
    """Each ValueError subclass that is not a `base`, by qualified name."""
    return sorted(f"{c.__module__}.{c.__qualname__}" for c in classes
                  if issubclass(c, ValueError) and not issubclass(c, base))


@pytest.fixture(scope="module")
def rcvsim_modules():
    return _modules(rcvsim)


@pytest.fixture(scope="module")
def mpc_modules():
    return _modules(mpc)


def test_the_walk_finds_the_packages_errors(rcvsim_modules, mpc_modules):
    found = {c.__name__ for c in _exceptions(rcvsim_modules) + _exceptions(mpc_modules)}
    assert {"ScenarioError", "PathError", "OpenDriveError", "RoadMeshError", "PluginError", "OutputError",
            "ConfigError", "ParameterError", "ReferencePathError", "YamlError"} <= found


def test_every_rcvsim_value_error_is_an_input_error(rcvsim_modules):
    assert _off_contract(_exceptions(rcvsim_modules), InputError) == []


def test_every_mpc_value_error_is_an_mpc_input_error(mpc_modules):
    assert _off_contract(_exceptions(mpc_modules), MpcInputError) == []


def test_a_new_sibling_class_would_fail_the_contract():
    module = types.ModuleType("rcvsim.fake")
    exec("class SiblingError(ValueError):\n    pass\n", vars(module))   # noqa: S102 - a module made for the test
    assert _off_contract(_exceptions([module]), InputError) == ["rcvsim.fake.SiblingError"]


def test_the_bases_keep_value_error_and_stay_apart():
    # Code that catches ValueError (or the old class names) keeps catching every input error.
    assert issubclass(InputError, ValueError) and issubclass(MpcInputError, ValueError)
    # mpc imports nothing of rcvsim; neither base is the other's.
    assert not issubclass(InputError, MpcInputError) and not issubclass(MpcInputError, InputError)
    assert INPUT_ERRORS == (InputError, MpcInputError)
    # The public API names both (docs/api.md).
    assert rcvsim.InputError is InputError and rcvsim.MpcInputError is MpcInputError


def test_output_and_engine_errors_are_not_input_errors():
    from rcvsim.studies.sweep.engines import EngineError
    from rcvsim.util.files import OutputError

    for cls in (OutputError, EngineError):
        assert not issubclass(cls, ValueError), cls


def test_no_name_shadows_a_builtin_exception(rcvsim_modules, mpc_modules):
    # A module-level name (a class, an alias, an import) that hides a builtin exception:
    # `except ReferenceError` in that module would mean something else than everywhere else.
    shadowing = sorted(f"{module.__name__}.{name}" for module in rcvsim_modules + mpc_modules
                       for name, value in vars(module).items()
                       if name in BUILTIN_EXCEPTIONS and value is not getattr(builtins, name))
    assert shadowing == []
    # And no exception class of either package is named like one.
    assert sorted(c.__qualname__ for c in _exceptions(rcvsim_modules + mpc_modules)
                  if c.__name__ in BUILTIN_EXCEPTIONS) == []


def _raiser(error: BaseException):
    def command() -> int:
        raise error
    return command


def _instance(cls: type[BaseException], line: str) -> BaseException:
    if cls.__name__ == "YamlError":      # built from where and problem
        where, _, problem = line.partition(": ")
        return cls(where, problem)
    return cls(line)


def _input_error_classes():
    modules = _modules(rcvsim) + _modules(mpc)
    return sorted((c for c in _exceptions(modules) if issubclass(c, INPUT_ERRORS)),
                  key=lambda c: f"{c.__module__}.{c.__qualname__}")


@pytest.mark.parametrize("cls", _input_error_classes(), ids=lambda c: c.__name__)
def test_the_cli_gives_every_input_error_one_line_and_exit_2(cls, monkeypatch, capsys):
    line = "road.width_m: must be > 0, got -1"
    monkeypatch.setattr(cli, "_cmd_list", _raiser(_instance(cls, line)))
    assert cli.main(["list"]) == 2
    assert capsys.readouterr().err == f"error: {line}\n"


def test_the_cli_gives_a_bad_argument_one_line_and_exit_2(monkeypatch, capsys):
    monkeypatch.setattr(cli, "_cmd_list", _raiser(cli.BadInput("--out x.stl: the suffix must be one of .obj")))
    assert cli.main(["list"]) == 2
    assert capsys.readouterr().err == "error: --out x.stl: the suffix must be one of .obj\n"


def test_the_cli_gives_an_output_error_one_line_and_exit_1(monkeypatch, capsys):
    from rcvsim.util.files import OutputError

    monkeypatch.setattr(cli, "_cmd_list", _raiser(OutputError("runs/x/trace.csv: cannot write (No space left)")))
    assert cli.main(["list"]) == 1
    assert capsys.readouterr().err == "error: runs/x/trace.csv: cannot write (No space left)\n"


def test_a_multi_line_message_still_prints_as_one_line(monkeypatch, capsys):
    from rcvsim.paths.path import PathError

    monkeypatch.setattr(cli, "_cmd_list", _raiser(PathError("segments[0]: bad\nsecond line")))
    assert cli.main(["list"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: segments[0]: bad") and err.count("\n") == 1


# The raising site names the place (where=), so no caller rewrites a message.

def test_mpc_config_errors_name_the_given_place():
    from mpc.controller import ConfigError, MpcConfig

    with pytest.raises(ConfigError, match=r"^controller\.hp: must be an integer >= 1, got 0$"):
        MpcConfig(q=(1, 1, 1, 1), r=(1, 1), hp=0)
    with pytest.raises(ConfigError, match=r"^controllers\.kinematic-2ws\.hp: must be an integer >= 1, got 0$"):
        MpcConfig(q=(1, 1, 1, 1), r=(1, 1), hp=0, where="controllers.kinematic-2ws")
    with pytest.raises(ConfigError, match=r"^controllers\.kinematic-2ws\.ts_s: must be a positive number, got 0$"):
        MpcConfig(q=(1, 1, 1, 1), r=(1, 1), ts_s=0, where="controllers.kinematic-2ws")
    with pytest.raises(ConfigError, match=r"^x\.steer_rate_by_speed: expected a list of \[speed_mps, rate_radps\]"):
        MpcConfig(q=(1, 1, 1, 1), r=(1, 1), steer_rate_by_speed=((1.0, -1.0),), where="x")


def test_where_is_not_a_field_of_the_config():
    import dataclasses

    from mpc.controller import MpcConfig

    a = MpcConfig(q=(1, 1, 1, 1), r=(1, 1), where="controllers.kinematic-2ws")
    assert a == MpcConfig(q=(1, 1, 1, 1), r=(1, 1))
    assert "where" not in {f.name for f in dataclasses.fields(MpcConfig)}
    assert dataclasses.replace(a, hp=30).hp == 30


def test_a_schedule_inside_a_config_is_named_under_it():
    from mpc.controller import ConfigError, MpcConfig
    from mpc.schedule import Breakpoint, ScheduleError, WeightSchedule, schedule_from_mapping

    schedule = WeightSchedule(breakpoints=(Breakpoint(speed_mps=1.0, q=(1.0,)),))
    with pytest.raises(ConfigError, match=r"^controllers\.dynamic-2ws\.schedule\[0\]\.q: expected 6 weights, got 1$"):
        MpcConfig(q=(1,) * 6, r=(1, 1), schedule=schedule, where="controllers.dynamic-2ws")
    with pytest.raises(ScheduleError, match=r"^schedule\[1\]\.speed_mps: must be above the previous"):
        WeightSchedule(breakpoints=(Breakpoint(speed_mps=2.0), Breakpoint(speed_mps=1.0)))
    with pytest.raises(ScheduleError, match=r"^tuning\.schedule\[1\]\.speed_mps: must be above the previous"):
        schedule_from_mapping([{"speed_mps": 2.0}, {"speed_mps": 1.0}], where="tuning.schedule")


def test_baseline_and_controller_errors_name_the_given_place():
    from mpc.baselines import BaselineConfig
    from mpc.controller import ConfigError, MpcConfig, MpcController
    from mpc.params import load_vehicle_params
    from mpc.reference import ReferencePath

    with pytest.raises(ConfigError, match=r"^baselines\.stanley_gain: must be a positive number, got -1$"):
        BaselineConfig(stanley_gain=-1, where="baselines")
    x = [0.0, 1.0, 2.0]
    path = ReferencePath.from_points(list(zip(x, [0.0] * 3)), spacing_m=1.0)
    with pytest.raises(ConfigError, match=r"^controllers\.dynamic-2ws\.q: dynamic-2ws needs 6 weights"):
        MpcController(model="dynamic", steering="2ws", params=load_vehicle_params(),
                      config=MpcConfig(q=(1, 1, 1, 1), r=(1, 1)), path=path, speed_mps=5.0,
                      where="controllers.dynamic-2ws")
