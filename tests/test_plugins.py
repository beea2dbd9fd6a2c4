"""Plug-in controllers (rcvsim.loop.plugins): loading from `module:Name` / `file.py:Name`, one-line
errors with exit 2, the command contract (clipping to the vehicle's limits, a non-finite
command ends the run `controller_failed`), and the example in examples/ on the command line
with figures, Rerun and video."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mpc.controller import ControllerStep
from mpc.params import load_vehicle_params
from mpc.types import Command, VehicleState
from rcvsim.cli import main
from rcvsim.inputs.scenario import load_scenario
from rcvsim.loop.plugin_load import PluginError, load_factory
from rcvsim.loop.plugins import PluginConfig, PluginController, make_plugin
from rcvsim.loop.world import make_path, reference_path, start_state
from rcvsim.pipeline.session import build_world

REPO = Path(__file__).resolve().parent.parent
EXAMPLE = REPO / "examples" / "my_controller.py"


def _write(tmp_path: Path, body: str, name: str = "plug.py") -> Path:
    file = tmp_path / name
    file.write_text(textwrap.dedent(body))
    return file


def test_example_completes_the_sturn_with_figures_rerun_and_video(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "sturn", "--controller", f"{EXAMPLE}:Controller", "--plant", "bicycle", "--quiet",
                 "--out", str(out), "--rerun", "--video", "--video-size", "32x24", "--video-fps", "1"])
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "completed"
    assert metrics["controller"] == "p-lateral"
    # The thesis's MPCs stay within ~0.1 m here; a proportional law with feed-forward within 0.3 m.
    assert metrics["max_deviation_m"] < 0.3
    assert metrics["qp_failures"] == 0
    for name in ("trace.csv", "summary.png", "fig4_07_deviation.png", "run.rrd", "run.mp4"):
        assert (out / name).stat().st_size > 0, name
    assert "p-lateral · bicycle: completed" in capsys.readouterr().out


BAD_PLUGINS = {
    "module-not-found": ("no_such_pkg.ctrl:Controller", None,
                         "error: controller no_such_pkg.ctrl:Controller: module not found: no_such_pkg"),
    "file-not-found": ("missing.py:Controller", None,
                       "error: controller missing.py:Controller: file not found: missing.py"),
    "attribute-missing": ("plug.py:Nope", "class Controller: pass\n",
                          "error: controller plug.py:Nope: plug.py has no attribute 'Nope'"),
    "not-callable": ("plug.py:X", "X = 3\n", "error: controller plug.py:X: X is not a class or function"),
    "no-step": ("plug.py:C", """
        class C:
            def __init__(self, **kwargs): pass
            def reset(self): pass
        """, "error: controller plug.py:C: does not satisfy the Controller protocol (no step() method)"),
    "wrong-return": ("plug.py:C", """
        class C:
            def __init__(self, **kwargs): pass
            def reset(self): pass
            def step(self, measured, *, time_s): return (1.0, 0.0)
        """, "error: controller plug.py:C: step returned tuple, expected a ControllerStep or a Command"),
    "non-finite-at-probe": ("plug.py:C", """
        from mpc.types import Command
        class C:
            def __init__(self, **kwargs): pass
            def reset(self): pass
            def step(self, measured, *, time_s): return Command(float("nan"), 0.0)
        """, "error: controller plug.py:C: step returned a command with ax_mps2 = nan, expected a finite number"),
    "constructor-raises": ("plug.py:C", """
        class C:
            def __init__(self, *, scenario, params, path, speed_mps, ts_s):
                raise ValueError("gain must be positive")
        """, "error: controller plug.py:C: constructing it raised ValueError: gain must be positive "
             "(plug.py line 4 in __init__)"),
    "wrong-keywords": ("plug.py:C", """
        class C:
            def __init__(self, *, road): pass
        """, "error: controller plug.py:C: constructing it raised TypeError: "
             "C.__init__() got an unexpected keyword argument 'scenario'"),
    # The argument's name comes last in a TypeError's text: it is kept, not cut short.
    "positional-constructor": ("plug.py:PositionalCtor", """
        class PositionalCtor:
            def __init__(self, scenario_file, gains): pass
        """, "error: controller plug.py:PositionalCtor: constructing it raised TypeError: "
             "PositionalCtor.__init__() got an unexpected keyword argument 'scenario'"),
    "step-raises-at-probe": ("plug.py:C", """
        class C:
            def __init__(self, **kwargs): pass
            def reset(self): pass
            def step(self, measured, *, time_s):
                return {}["ax"]
        """, "error: controller plug.py:C: probing it at the start pose raised KeyError: 'ax' "
             "(plug.py line 6 in step)"),
    "import-raises": ("plug.py:C", "raise RuntimeError('broken')\n",
                      "error: controller plug.py:C: importing plug.py raised RuntimeError: broken "
                      "(plug.py line 1 in <module>)"),
    "no-name": ("plug.py:", "", "error: controller plug.py:: expected MODULE:NAME or FILE.py:NAME"),
    # A plug-in's sys.exit() is its failure, not the CLI's exit code (issue 24).
    "import-exits": ("plug.py:C", "import sys\nsys.exit(3)\n",
                     "error: controller plug.py:C: importing plug.py raised SystemExit: 3 "
                     "(plug.py line 2 in <module>)"),
}


@pytest.mark.parametrize("case", BAD_PLUGINS, ids=list(BAD_PLUGINS))
def test_a_broken_plugin_exits_2_with_one_line_before_any_output(case, tmp_path, capsys, monkeypatch):
    spec, body, expected = BAD_PLUGINS[case]
    monkeypatch.chdir(tmp_path)
    if body is not None:
        _write(tmp_path, body)
    code = main(["run", "sturn", "--plant", "bicycle", "--controller", spec, "--quiet", "--out", "run"])
    assert code == 2
    assert capsys.readouterr().err == expected + "\n"
    assert not (tmp_path / "run").exists()


def test_a_file_that_is_not_python_is_refused_by_name(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("class C: pass\n")
    assert main(["run", "sturn", "--plant", "bicycle", "--controller", "./notes.txt:C", "--quiet"]) == 2
    assert capsys.readouterr().err == ("error: controller ./notes.txt:C: notes.txt is not a Python file; a plug-in "
                                       "is a module (.py) or an importable module name, then :ClassName\n")


def test_the_real_entry_point_prints_one_line_for_a_broken_plugin(tmp_path):
    plugin = _write(tmp_path, "class Controller:\n    def __init__(self, **kwargs):\n        1 / 0\n")
    done = subprocess.run([sys.executable, "-m", "rcvsim", "run", "sturn", "--plant", "bicycle", "--controller",
                           f"{plugin}:Controller", "--out", str(tmp_path / "run")],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr == (f"error: controller {plugin}:Controller: constructing it raised "
                           f"ZeroDivisionError: division by zero ({plugin.name} line 3 in __init__)\n")
    assert not (tmp_path / "run").exists()


def test_a_module_plugin_loads_from_sys_path(tmp_path, monkeypatch):
    (tmp_path / "my_pkg").mkdir()
    (tmp_path / "my_pkg" / "__init__.py").write_text("")
    (tmp_path / "my_pkg" / "ctrl.py").write_text(EXAMPLE.read_text())
    monkeypatch.syspath_prepend(str(tmp_path))
    factory = load_factory("my_pkg.ctrl:Controller")
    assert factory.__name__ == "Controller" and factory.__module__ == "my_pkg.ctrl"


CONFIG = PluginConfig(ts_s=0.1, ax_max_mps2=2.0, steer_max_rad=0.24, steer_rate_max_radps=0.8)


class _Scripted:
    """Returns the given commands in turn (the test's stand-in for a user's controller)."""

    name = "scripted"

    def __init__(self, commands):
        self._commands = list(commands)
        self.k = 0

    def reset(self):
        self.k = 0

    def step(self, measured, *, time_s):
        command = self._commands[min(self.k, len(self._commands) - 1)]
        self.k += 1
        if isinstance(command, Exception):
            raise command
        return command


STATE = VehicleState(x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=5.0)


def test_commands_are_clipped_to_angle_rate_and_ax_limits():
    wrapped = PluginController(_Scripted([Command(9.0, 1.0, -1.0), Command(-9.0, 0.3, -0.05),
                                          Command(1.0, 0.1, -0.05)]), name="s", config=CONFIG)
    wrapped.reset()
    rate_step = 0.8 * 0.1
    first = wrapped.step(STATE, time_s=0.0).command
    assert (first.ax_mps2, first.steer_front_rad, first.steer_rear_rad) == pytest.approx((2.0, rate_step, -rate_step))
    second = wrapped.step(STATE, time_s=0.1).command
    assert (second.ax_mps2, second.steer_front_rad) == pytest.approx((-2.0, 2 * rate_step))
    third = wrapped.step(STATE, time_s=0.2).command        # within every limit: passed on exactly
    assert (third.ax_mps2, third.steer_front_rad, third.steer_rear_rad) == (1.0, 0.1, -0.05)
    assert wrapped.clipped_steps == 2
    # Which limit bound: ax, the angle (1.0 and 0.3 rad are beyond 0.24) and the rate on both.
    assert wrapped.clip_counts == {"ax": 2, "steering angle": 2, "steering rate": 2}
    assert wrapped.clipping_summary(3) == (
        "2 of 3 commands clipped to the vehicle's limits: ax 2 (|ax| <= 2 m/s²), steering angle 2 "
        "(|δ| <= 0.24 rad), steering rate 2 (|δ̇| <= 0.8 rad/s)")


def test_the_clipping_line_names_only_the_limits_met(tmp_path, capsys):
    plugin = _write(tmp_path, """
        from mpc.types import Command
        class FullThrottle:
            def __init__(self, **kwargs): pass
            def reset(self): pass
            def step(self, measured, *, time_s): return Command(9.0, 0.0)
        """)
    code = main(["run", "sturn", "--plant", "bicycle", "--controller", f"{plugin}:FullThrottle", "--quiet",
                 "--set", "duration_s=1.5", "--out", str(tmp_path / "run")])
    assert code == 0
    assert ("warning: controller FullThrottle: 50 of 50 commands clipped to the vehicle's limits: "
            "ax 50 (|ax| <= 2.45 m/s²)\n") in capsys.readouterr().err


def test_a_step_that_raises_leaves_its_traceback_on_stderr_in_the_run_dir_and_on_the_result(tmp_path, capsys):
    plugin = _write(tmp_path, """
        from mpc.types import Command
        class Fragile:
            def __init__(self, **kwargs): pass
            def reset(self): pass
            def step(self, measured, *, time_s):
                if time_s > 0.5:
                    return self.gain(time_s)
                return Command(1.0, 0.0)
            def gain(self, time_s):
                return 1 / 0
        """)
    out = tmp_path / "run"
    code = main(["run", "sturn", "--plant", "bicycle", "--controller", f"{plugin}:Fragile", "--quiet",
                 "--set", "duration_s=3", "--out", str(out)])
    assert code == 0
    err = capsys.readouterr().err
    saved = (out / "controller_error.txt").read_text()
    assert saved.startswith("at t = 0.51 s: Traceback (most recent call last):\n")
    assert f'File "{plugin}", line 8, in step' in saved and f'File "{plugin}", line 11, in gain' in saved
    assert saved.endswith("ZeroDivisionError: division by zero\n")
    assert err.startswith(f"warning: controller Fragile: its step raised ZeroDivisionError: division by zero; the car "
                          f"was braked to a stop; its traceback is in {out}/controller_error.txt\n")
    assert "Traceback" not in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status_reason"].startswith("plug-in step raised ZeroDivisionError: division by zero;")
    # The API: the same traceback on the result.
    factory = load_factory(f"{plugin}:Fragile")
    result = build_world(scenario=load_scenario("sturn", overrides=["duration_s=3"]), controller=factory,
                         plant="bicycle").run()
    assert result.controller_error == saved


@pytest.mark.parametrize("bad,reason", [
    (Command(0.0, math.inf), "plug-in step returned a command with steer_front_rad = inf, expected a finite number"),
    (ZeroDivisionError("division by zero"), "plug-in step raised ZeroDivisionError: division by zero"),
    ("full ahead", "plug-in step returned str, expected a ControllerStep or a Command"),
])
def test_a_bad_step_brakes_to_a_stop_with_the_reason(bad, reason):
    wrapped = PluginController(_Scripted([Command(1.0, 0.05), bad, Command(1.0, 0.0)]), name="s", config=CONFIG)
    wrapped.reset()
    wrapped.step(STATE, time_s=0.0)
    for k in (1, 2):      # latched: the plug-in is not asked again
        step = wrapped.step(STATE, time_s=0.1 * k)
        assert isinstance(step, ControllerStep)
        assert step.stopping and step.failure_reason == reason
        assert (step.command.ax_mps2, step.command.steer_front_rad) == (-2.0, 0.05)
    wrapped.reset()
    assert not wrapped.step(STATE, time_s=0.0).stopping


def test_a_non_finite_command_mid_run_ends_it_controller_failed():
    class NanAfterOneSecond:
        def __init__(self, **kwargs):
            pass

        def reset(self):
            pass

        def step(self, measured, *, time_s):
            return Command(1.0, math.nan if time_s > 1.0 else 0.0)

    scenario = load_scenario("sturn", overrides=["duration_s=5"])
    result = build_world(scenario=scenario, controller=NanAfterOneSecond, plant="bicycle").run()
    assert result.status == "controller_failed"
    assert result.status_reason.startswith("plug-in step returned a command with steer_front_rad = nan")
    vx = result.trace.column("vx_mps")
    assert np.all(np.isfinite(result.trace.column("cmd_steer_front_rad")))
    assert abs(vx[-1]) <= 0.1 + 2.45 * scenario.baselines.ts_s


def test_the_plugin_gets_what_the_builtins_get():
    seen = {}

    def factory(**kwargs):
        seen.update(kwargs)
        return _Scripted([Command(0.0, 0.0)])

    scenario = load_scenario("sturn", overrides=["speed_profile.kind=limit"])
    params = load_vehicle_params()
    path = make_path(scenario, params)
    wrapped = make_plugin(factory, scenario=scenario, params=params, path=reference_path(path),
                          start=start_state(scenario, path))
    assert sorted(seen) == ["params", "path", "scenario", "speed_mps", "ts_s"]
    assert seen["scenario"] is scenario and seen["params"] is params
    assert seen["ts_s"] == scenario.baselines.ts_s == wrapped.config.ts_s
    assert seen["speed_mps"] == scenario.speed_mps
    assert seen["path"].points_xy.shape == path.points_xy.shape
    assert wrapped.name == "scripted"


def test_an_object_without_reset_is_refused():
    class StepOnly:
        def step(self, measured, *, time_s):
            return Command(0.0, 0.0)

    scenario = load_scenario("sturn")
    with pytest.raises(PluginError, match=r"^controller StepOnly: does not satisfy the Controller protocol "
                                          r"\(no reset\(\) method\)$"):
        build_world(scenario=scenario, controller=StepOnly(), plant="bicycle")
