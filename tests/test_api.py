"""The public API (rcvsim top level, rcvsim.api): docs/api.md's example runs as written, and
each entry point agrees with the command line's code path."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import rcvsim
from rcvsim.inputs.scenario import load_scenario as load_named
from rcvsim.loop.trace import COLUMNS
from rcvsim.pipeline.session import simulate

REPO = Path(__file__).resolve().parent.parent


def _readme_example() -> str:
    text = (REPO / "docs" / "api.md").read_text()
    found = re.search(r"<!-- api-example -->\n```python\n(.*?)\n```", text, flags=re.S)
    assert found, "docs/api.md: no ```python block after <!-- api-example -->"
    return found.group(1)


def test_readme_api_example_runs(capsys):
    """The block is compiled and executed from the text of docs/api.md itself."""
    exec(compile(_readme_example(), str(REPO / "docs" / "api.md"), "exec"), {"__name__": "readme_example"})
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3
    # The first output a reader sees is a completed run (issue 28: it was a timeout): 60 m at
    # 5 m/s within 30 s; the 0.5 m start offset is the max deviation, pure pursuit holds 0.1 m.
    assert lines[0] == "completed max deviation 0.50 m (the start offset), 0.094 m once captured"
    status, _, rest = lines[1].partition(" ")
    assert status == "completed"
    # The proportional law pulls the 0.5 m start offset in: below 5 cm by the end.
    assert float(rest.split()[2]) < 0.05
    written = ast.literal_eval(lines[2])     # the list write_run_dir returned
    assert written[:4] == ["metrics.json", "trace.csv", "summary.png", "fig4_*.png"]
    assert written[4].endswith("run.rrd")


def test_a_mapping_scenario_equals_the_file_it_came_from(tmp_path):
    import yaml

    data = yaml.safe_load((REPO / "scenarios" / "sturn.yaml").read_text())
    from_mapping = rcvsim.load_scenario(data, source_name="sturn.yaml", overrides=["speed_mps=8"])
    from_name = rcvsim.load_scenario("sturn", overrides=["speed_mps=8"])
    assert from_mapping.speed_mps == from_name.speed_mps == 8.0
    assert from_mapping.path == from_name.path and from_mapping.controllers == from_name.controllers


@pytest.mark.parametrize("call,message", [
    (lambda: rcvsim.load_scenario({"speed_mps": 5}), "source_name: required when the scenario is a mapping "
                                                    "(it names the scenario in error messages)"),
    (lambda: rcvsim.load_scenario(
        {"speed_mps": 5, "path": {"segments": [{"type": "straight", "length_m": 9}]}, "seed": -1},
        source_name="mine"), "mine: seed: must be >= 0, got -1"),
    (lambda: rcvsim.load_scenario("sturn", source_name="x"), "source_name: only for a scenario given as a mapping"),
    (lambda: rcvsim.load_scenario(Path("nosuch")), "./nosuch: scenario file not found"),
])
def test_api_input_errors_are_one_line(call, message):
    with pytest.raises(rcvsim.ScenarioError) as caught:
        call()
    assert str(caught.value) == message


def test_run_by_name_is_the_command_lines_run():
    scenario = rcvsim.load_scenario("sturn", overrides=["duration_s=4"])
    ours = rcvsim.run(scenario, controller="stanley", plant="bicycle")
    theirs = simulate(scenario=load_named("sturn", overrides=["duration_s=4"]), controller="stanley",
                      plant="bicycle")
    arrays = ours.trace.arrays()
    assert sorted(arrays) == sorted(COLUMNS) and len(arrays["x_m"]) == len(theirs.trace)
    for name in ("x_m", "y_m", "cmd_steer_front_rad", "deviation_m"):
        np.testing.assert_array_equal(arrays[name], theirs.trace.column(name))
    assert ours.status == theirs.status


def test_the_package_exports_lazily():
    done = subprocess.run([sys.executable, "-c", "import sys, rcvsim; print('mujoco' in sys.modules, "
                           "'rcvsim.api' in sys.modules); rcvsim.run; print('rcvsim.api' in sys.modules)"],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.stdout.split() == ["False", "False", "True"], done.stderr
    with pytest.raises(AttributeError, match="module 'rcvsim' has no attribute 'nope'"):
        _ = rcvsim.nope
