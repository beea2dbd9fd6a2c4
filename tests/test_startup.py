"""What a command imports: heavy modules only where they are needed (start-up time, issue 11)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
# Needed by some commands only: the MuJoCo plant and its meshes, recording, the gym
# adapter, Ray sweeps, recorded-path fitting (scipy.interpolate), speed profiles
# (scipy.ndimage) and pyplot (the run figures draw on bare matplotlib Figures).
HEAVY = ("mujoco", "trimesh", "rerun", "gymnasium", "ray", "scipy.interpolate", "scipy.ndimage",
         "matplotlib.pyplot")


def _imported(code: str) -> list[str]:
    done = subprocess.run([sys.executable, "-c", code + "\nimport sys\n"
                           f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))"],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-800:]
    lines = done.stdout.strip().splitlines() or [""]
    return [name for name in lines[-1].split(",") if name]


def test_list_imports_no_heavy_module():
    assert _imported("import contextlib, io, rcvsim.cli\n"
                     "with contextlib.redirect_stdout(io.StringIO()):\n"
                     "    assert rcvsim.cli.main(['list']) == 0") == []


def test_a_bicycle_run_with_its_files_imports_no_heavy_module(tmp_path):
    code = (
        "from pathlib import Path\n"
        "from rcvsim.inputs.scenario import load_scenario\n"
        "from rcvsim.pipeline.session import build_world, write_run\n"
        "scenario = load_scenario('sturn', overrides=['duration_s=0.3'])\n"
        "world = build_world(scenario=scenario, controller='dynamic-4ws', plant='bicycle')\n"
        "result = world.run()\n"
        f"written, _ = write_run(result, Path({str(tmp_path)!r}), scenario=scenario, controller='dynamic-4ws',"
        " plant='bicycle', seed=None, path_xy=world.road.centreline.points_xy)\n"
        "assert 'fig4_*.png' in written and 'summary.png' in written, written\n"
    )
    assert _imported(code) == []


def test_an_ekf_run_draws_its_estimation_figure_without_pyplot(tmp_path):
    # The estimator's NEES band needs scipy.stats, which brings scipy.interpolate and
    # scipy.ndimage along; the estimation figure, like the others, is a bare Figure.
    code = (
        "from pathlib import Path\n"
        "from rcvsim.inputs.scenario import load_scenario\n"
        "from rcvsim.pipeline.session import build_world, write_run\n"
        "scenario = load_scenario('sturn_noisy', overrides=['duration_s=0.3', 'estimator=ekf'])\n"
        "world = build_world(scenario=scenario, controller='dynamic-4ws', plant='bicycle')\n"
        "result = world.run()\n"
        f"written, _ = write_run(result, Path({str(tmp_path)!r}), scenario=scenario, controller='dynamic-4ws',"
        " plant='bicycle', seed=None, path_xy=world.road.centreline.points_xy)\n"
        "assert 'estimation.png' in written, written\n"
    )
    assert "matplotlib.pyplot" not in _imported(code)


def test_a_daqp_run_and_a_sweep_spec_import_no_scipy_sparse():
    # OSQP alone takes its constraint matrix sparse (mpc.solvers.rows): the sweep's own process,
    # which reads the spec, and a row on the default backend (DAQP) do without scipy.sparse.
    code = (
        "import sys\n"
        "from rcvsim.inputs.scenario import load_scenario\n"
        "from rcvsim.pipeline.session import build_world\n"
        "from rcvsim.studies.sweep.spec import load_sweep_spec\n"
        "scenario = load_scenario('sturn', overrides=['duration_s=0.3', 'mpc.solver=daqp'])\n"
        "build_world(scenario=scenario, controller='dynamic-4ws', plant='bicycle').run()\n"
        "print('scipy.sparse' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-800:]
    assert done.stdout.strip().splitlines()[-1] == "False"
