"""The controller deadline (rcvsim.inputs.deadline, rcvsim.loop.plugin_process): a plug-in in its own process
held to a hard limit, SIGTERM ending a run whatever the plug-in does, a plug-in's SystemExit /
KeyboardInterrupt / bad ControllerStep fields as its own one-line failure, deadline misses in
metrics.json, and no process left behind."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mpc.controller import ControllerStep
from mpc.types import Command
from rcvsim.cli import main
from rcvsim.inputs.scenario import load_scenario
from rcvsim.loop.plugin_load import normalized_step
from rcvsim.pipeline.session import build_world
from rcvsim.util.config import ScenarioError

REPO = Path(__file__).resolve().parent.parent
SHORT = ("--plant", "bicycle", "--quiet", "--set", "duration_s=2")

PLUGIN = """\
import sys
import time

import numpy as np

from mpc.controller import ControllerStep
from mpc.types import Command


class Base:
    def __init__(self, **kwargs):
        pass

    def reset(self):
        pass

    def step(self, measured, *, time_s):
        if time_s > 0.25:
            return self.late(time_s)
        return Command(ax_mps2=0.5, steer_front_rad=0.0)

    def late(self, time_s):
        return Command(ax_mps2=0.5, steer_front_rad=0.0)


class Sleeps(Base):
    def late(self, time_s):
        time.sleep(1e9)


class SleepsAtOnce(Base):
    def step(self, measured, *, time_s):
        time.sleep(1e9)


class Spins(Base):
    def late(self, time_s):
        while True:
            pass


class Exits(Base):
    def late(self, time_s):
        sys.exit(3)


class Interrupts(Base):
    def late(self, time_s):
        raise KeyboardInterrupt


class RaisesBase(Base):
    def late(self, time_s):
        raise BaseException("bare")


class RaisesGeneratorExit(Base):
    def late(self, time_s):
        raise GeneratorExit


class Dies(Base):
    def late(self, time_s):
        import os
        os._exit(7)


class ExitsInInit(Base):
    def __init__(self, **kwargs):
        raise SystemExit(4)


class InterruptsInReset(Base):
    def reset(self):
        raise KeyboardInterrupt


def _late_step(**fields):
    return ControllerStep(**{"command": Command(ax_mps2=0.5, steer_front_rad=0.0), "solver_status": "ok",
                             "solve_time_s": 0.0, "step_time_s": 0.0, **fields})


class BadStepTime(Base):
    def late(self, time_s):
        return _late_step(step_time_s="x")


class BadSolveTime(Base):
    def late(self, time_s):
        return _late_step(solve_time_s=None)


class BadPrediction(Base):
    def late(self, time_s):
        return _late_step(state_names=("x_m", "y_m"), predicted_states=np.zeros((5, 3)))


class BadReference(Base):
    def late(self, time_s):
        return _late_step(state_names=("x_m", "y_m"), reference_states=np.zeros(4))


class BadInputs(Base):
    def late(self, time_s):
        return _late_step(reference_inputs="abc")


class QpIterationsHuge(Base):
    def late(self, time_s):
        return _late_step(qp_iterations=10**400)


class Full(Base):
    def late(self, time_s):
        return _late_step(state_names=("x_m", "y_m"), predicted_states=np.ones((4, 2)),
                          reference_states=np.ones((4, 2)), reference_inputs=np.zeros((3, 3)), qp_iterations=2)
"""


@pytest.fixture(scope="module")
def plugin(tmp_path_factory) -> Path:
    file = tmp_path_factory.mktemp("plugins") / "plug.py"
    file.write_text(PLUGIN)
    return file


def _plugin_processes() -> list[int]:
    """Live children of this process running rcvsim.loop.plugin_process."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            command = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        state, ppid = stat[stat.rindex(")") + 2:].split()[:2]
        if state != "Z" and int(ppid) == os.getpid() and b"rcvsim.loop.plugin_process" in command:
            found.append(int(entry.name))
    return found


def _simulate(plugin: Path, name: str, *overrides: str):
    """The run through the Python API with the plug-in's spec (its own process, as on the command
    line; no figures written, which take most of a CLI run's time)."""
    scenario = load_scenario("sturn", overrides=["duration_s=2", *overrides])
    result = build_world(scenario=scenario, controller=f"{plugin}:{name}", plant="bicycle").run()
    assert _plugin_processes() == []
    return result


def _run(plugin: Path, name: str, tmp_path: Path, *extra: str) -> tuple[int, dict, str]:
    out = tmp_path / name
    code = main(["run", "sturn", "--controller", f"{plugin}:{name}", *SHORT, "--out", str(out), *extra])
    metrics = json.loads((out / "metrics.json").read_text()) if (out / "metrics.json").exists() else {}
    assert _plugin_processes() == []                 # the plug-in's process ended with the run
    return code, metrics, str(out)


def test_a_plugin_asleep_in_step_ends_the_command_controller_failed_within_the_hard_limit(plugin, tmp_path,
                                                                                          capsys):
    started = time.monotonic()
    code, metrics, _ = _run(plugin, "Sleeps", tmp_path, "--set", "controller_deadline.hard_limit_s=1")
    assert code == 0, capsys.readouterr().err
    assert metrics["status"] == "controller_failed"
    assert metrics["status_reason"].startswith("plug-in step did not return within the hard limit of 1 s")
    assert 1.0 <= metrics["worst_step_time_s"] < 1.0 + 1.0
    assert time.monotonic() - started < 60       # set-up, the limit, braking, figures: not for ever


@pytest.mark.parametrize("name", ["Sleeps", pytest.param("Spins", marks=pytest.mark.slow)])
def test_a_plugin_stuck_in_step_ends_controller_failed_within_the_hard_limit(plugin, name):
    metrics = _simulate(plugin, name, "controller_deadline.hard_limit_s=1").metrics
    assert metrics["status"] == "controller_failed"
    assert metrics["status_reason"].startswith(
        "plug-in step did not return within the hard limit of 1 s (controller_deadline.hard_limit_s); "
        "its process was stopped; braked to a stop at t = ")
    # The stuck step is the slowest: the hard limit plus at most the wait's slice and the kill.
    assert 1.0 <= metrics["worst_step_time_s"] < 1.0 + 1.0
    assert metrics["deadline_misses"] >= 1 and metrics["deadline_hard_limit_s"] == 1.0


def test_a_plugin_stuck_in_its_first_step_fails_the_run_not_the_start_up(plugin):
    metrics = _simulate(plugin, "SleepsAtOnce", "controller_deadline.hard_limit_s=0.5").metrics
    assert metrics["status"] == "controller_failed"
    assert metrics["status_reason"].startswith("plug-in step did not return within the hard limit of 0.5 s "
                                               "(controller_deadline.hard_limit_s); its process was stopped "
                                               "(probing it at the start pose); braked to a stop at t = 0.00 s")


@pytest.mark.parametrize(("name", "reason"), [
    ("Exits", "plug-in step raised SystemExit: 3; braked"),
    # Each was a traceback of the plug-in's process (issue 24 campaign).
    ("RaisesBase", "plug-in step raised BaseException: bare; braked"),
    pytest.param("RaisesGeneratorExit", "plug-in step raised GeneratorExit; braked", marks=pytest.mark.slow),
    ("QpIterationsHuge", "plug-in step returned qp_iterations = 1000000000000"),
    pytest.param("Interrupts", "plug-in step raised KeyboardInterrupt; braked", marks=pytest.mark.slow),
    pytest.param("Dies", "plug-in step: the plug-in's process ended (exit code 7); braked", marks=pytest.mark.slow),
    ("BadStepTime", "plug-in step returned step_time_s = 'x' (str), expected a finite number of seconds >= 0; "),
    pytest.param("BadSolveTime", "plug-in step returned solve_time_s = None (NoneType), expected a finite number "
                 "of seconds", marks=pytest.mark.slow),
    pytest.param("BadPrediction", "plug-in step returned predicted_states of shape (5, 3), expected an empty array "
                 "or a 2-D array of numbers with at most 10000 rows and 2 columns (one per state_names entry); ",
                 marks=pytest.mark.slow),
    pytest.param("BadReference", "plug-in step returned reference_states = array([0., 0., 0., 0.]) (ndarray), "
                 "expected an empty array or a 2-D array", marks=pytest.mark.slow),
    ("BadInputs", "plug-in step returned reference_inputs = 'abc' (str), expected an empty array or a 2-D array "
                  "of numbers with at most 10000 rows and at most 3 columns (ax, steer_front, steer_rear); "),
])
def test_a_plugins_exit_interrupt_or_bad_step_is_its_one_line_failure(plugin, name, reason):
    metrics = _simulate(plugin, name).metrics
    assert metrics["status"] == "controller_failed"
    assert metrics["status_reason"].startswith(reason)
    assert "\n" not in metrics["status_reason"]


def test_a_plugins_sys_exit_and_interrupt_on_the_python_api_in_process(plugin, tmp_path):
    """With the deadline off the plug-in runs in this process: its SystemExit is still its failure."""
    from rcvsim.loop.plugin_load import load_factory

    scenario = load_scenario("sturn", overrides=["duration_s=2", "controller_deadline.enabled=false"])
    for name, said in (("Exits", "SystemExit: 3"), ("Interrupts", "KeyboardInterrupt")):
        result = build_world(scenario=scenario, controller=load_factory(f"{plugin}:{name}"), plant="bicycle").run()
        assert result.status == "controller_failed"
        assert result.status_reason.startswith(f"plug-in step raised {said}; braked")
        assert result.metrics["deadline_misses"] is None and result.metrics["deadline_hard_limit_s"] is None


def test_a_full_controllerstep_from_the_plugins_process_reaches_the_trace(plugin):
    result = _simulate(plugin, "Full")
    assert result.status == "timeout"
    trace = result.trace.arrays()
    late = trace["time_s"] > 0.25 + 1e-9
    assert set(trace["qp_iterations"][late]) == {2} and set(trace["qp_iterations"][~late]) == {0}


@pytest.mark.parametrize(("name", "expected"), [
    ("ExitsInInit", "error: controller {p}:ExitsInInit: constructing it raised SystemExit: 4 (plug.py line {line} "
                    "in __init__)"),
    ("InterruptsInReset", "error: controller {p}:InterruptsInReset: probing it at the start pose raised "
                          "KeyboardInterrupt (plug.py line {line} in reset)"),
])
def test_a_plugins_exit_before_the_run_is_one_line_and_exit_2(plugin, tmp_path, capsys, name, expected):
    code, metrics, out = _run(plugin, name, tmp_path)
    assert code == 2
    lines = PLUGIN.splitlines()
    line = 1 + lines.index(f"class {name}(Base):") + 2        # the raise in the class's only method
    assert capsys.readouterr().err == expected.format(p=plugin, line=line) + "\n"
    assert not Path(out).exists()


def test_a_system_file_as_plugin_is_one_line(tmp_path, capsys):
    assert main(["run", "sturn", "--controller", "/etc/passwd:Ctl", *SHORT, "--out", str(tmp_path / "r")]) == 2
    assert capsys.readouterr().err == ("error: controller /etc/passwd:Ctl: /etc/passwd is not a Python file; a "
                                       "plug-in is a module (.py) or an importable module name, then :ClassName\n")


def test_normalized_step_checks_every_field():
    base = {"command": Command(ax_mps2=1.0, steer_front_rad=0.0), "solver_status": "ok", "solve_time_s": 0.0,
            "step_time_s": 0.0}
    step, problem = normalized_step(ControllerStep(**base, state_names=["x_m", "y_m"],
                                                   predicted_states=[[1, 2], [3, 4]], qp_iterations=np.int64(3)))
    assert problem == "" and step.predicted_states.dtype == float and step.state_names == ("x_m", "y_m")
    assert step.qp_iterations == 3 and type(step.qp_iterations) is int
    for field, value, said in [
        ("step_time_s", -1.0, "step_time_s = -1.0 (float), expected a finite number of seconds >= 0"),
        ("step_time_s", True, "step_time_s = True (bool)"),
        ("qp_iterations", 1.5, "qp_iterations = 1.5 (float), expected an integer in [0, 1000000000]"),
        # Beyond int64 it was a struct.error traceback in the plug-in's process (issue 24 campaign).
        ("qp_iterations", 10**400, "qp_iterations = 1000000000000000000000000000000"),
        ("reference_index", 10**12, "reference_index = 1000000000000 (int), expected an integer in [0, 1000000000]"),
        ("reference_index", -5, "reference_index = -5 (int), expected an integer in [0, 1000000000]"),
        ("fallback", "no", "fallback = 'no' (str), expected true or false"),
        ("solver_status", 3, "solver_status = 3 (int), expected a string"),
        ("state_names", "x_m", "state_names = 'x_m' (str), expected a tuple of state names (strings)"),
        ("reference_inputs", [[1, 2, 3, 4]], "reference_inputs of shape (1, 4)"),
        ("reference_inputs", [[1], [2, 3]], "reference_inputs = [[1], [2, 3]] (list)"),
        ("predicted_states", np.zeros((2, 2, 2)), "predicted_states = array("),
    ]:
        step, problem = normalized_step(ControllerStep(**{**base, field: value}))
        assert step is None and problem.startswith(f"step returned {said}"), (field, problem)


@pytest.mark.parametrize(("setting", "expected"), [
    ("controller_deadline.hard_limit_s=0", "controller_deadline.hard_limit_s: must be > 0, got 0"),
    ("controller_deadline.hard_limit_s=1e9", "controller_deadline.hard_limit_s: must be <= 3600"),
    ("controller_deadline.budget_periods=nan", "controller_deadline.budget_periods: "),
    ("controller_deadline.enabled=1", "controller_deadline.enabled: expected true or false, got 1"),
    ("controller_deadline.budget_s=1", "controller_deadline.budget_s: unknown key; accepted: enabled, "
                                       "budget_periods, hard_limit_s"),
    ("controller_deadline.budget_periods=1000", "controller_deadline.hard_limit_s: must be at least the budget "
                                                "(budget_periods x mpc.ts_s = 30 s), got 10"),
])
def test_bad_deadline_settings_are_one_line(setting, expected):
    with pytest.raises(ScenarioError) as error:
        load_scenario("sturn", overrides=[setting])
    assert expected in str(error.value) and "\n" not in str(error.value)


def test_a_built_in_mpcs_misses_are_counted_not_fatal():
    scenario = load_scenario("sturn", overrides=["duration_s=1", "controller_deadline.budget_periods=1e-6"])
    result = build_world(scenario=scenario, controller="kinematic-2ws", plant="bicycle").run()
    m = result.metrics
    assert m["status"] == "timeout" and m["deadline_misses"] == m["steps"] > 0
    assert m["deadline_budget_s"] == pytest.approx(3e-8) and m["worst_step_time_s"] > 0
    assert m["deadline_hard_limit_s"] is None                   # in-process: no hard limit
    relaxed = build_world(scenario=load_scenario("sturn", overrides=["duration_s=1",
                                                                    "controller_deadline.budget_periods=1000",
                                                                    "controller_deadline.hard_limit_s=60"]),
                          controller="kinematic-2ws", plant="bicycle").run()
    assert relaxed.metrics["deadline_misses"] == 0


def _launch(plugin: Path, name: str, out: Path, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-m", "rcvsim", "run", "sturn", "--controller", f"{plugin}:{name}",
                             "--plant", "bicycle", "--quiet", "--out", str(out), *extra],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_for(condition, *, timeout_s: float, proc: subprocess.Popen) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline and proc.poll() is None, proc.communicate()
        time.sleep(0.05)


def _left_behind(pgid: int, processes_in_group, *, timeout_s: float = 5.0) -> list:
    """The processes of the run's group still alive timeout_s after it ended (polled: on a loaded
    machine its figure server and resource tracker take a moment to exit; one that was left
    behind stays)."""
    deadline = time.monotonic() + timeout_s
    while processes_in_group(pgid) and time.monotonic() < deadline:
        time.sleep(0.05)
    return processes_in_group(pgid)


@pytest.mark.parametrize("sig", [signal.SIGTERM, pytest.param(signal.SIGINT, marks=pytest.mark.slow)])
def test_a_signal_ends_a_run_whose_plugin_sleeps(plugin, tmp_path, processes_in_group, sig):
    out = tmp_path / "run"
    proc = _launch(plugin, "Sleeps", out)
    try:
        # The run directory exists once the set-up is done; the plug-in sleeps from t = 0.25 s.
        _wait_for(out.exists, timeout_s=120, proc=proc)
        time.sleep(1.0)
        sent = time.monotonic()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 0, err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted"
    # The run ends at once (the wait looks at the signal every 50 ms); writing its figures takes
    # the rest, a few seconds on a loaded machine.
    assert took < 30
    assert _left_behind(proc.pid, processes_in_group) == []


def test_sigterm_while_the_plugin_is_probed_is_one_line_and_exit_143(plugin, tmp_path, processes_in_group):
    out = tmp_path / "run"
    proc = _launch(plugin, "SleepsAtOnce", out, "--set", "controller_deadline.hard_limit_s=600")
    try:
        _wait_for(lambda: any("rcvsim.loop.plugin_process" in command for _, command in processes_in_group(proc.pid)),
                  timeout_s=120, proc=proc)   # its process runs (run's figure server may be there before it)
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 143
    assert err == "error: interrupted by SIGTERM during start-up; nothing was written\n"
    assert not out.exists()
    assert _left_behind(proc.pid, processes_in_group) == []


def test_the_plugins_process_dies_with_a_killed_run(plugin, tmp_path, processes_in_group):
    out = tmp_path / "run"
    proc = _launch(plugin, "Sleeps", out, "--set", "controller_deadline.hard_limit_s=600")
    try:
        _wait_for(out.exists, timeout_s=120, proc=proc)
        # The run, its plug-in's process and, below a load of the cores, run's figure server and its
        # resource tracker (rcvsim.review.figure_server): every one of them must go with the run.
        commands = [command for _, command in processes_in_group(proc.pid)]
        assert sum("rcvsim.loop.plugin_process" in command for command in commands) == 1, commands
        proc.kill()
        proc.wait()
        assert _left_behind(proc.pid, processes_in_group) == []
    finally:
        proc.kill()
        proc.wait()
        proc.communicate()
