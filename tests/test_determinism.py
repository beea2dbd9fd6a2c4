"""The one bit-for-bit promise: the same run twice on one machine gives the same trace, on both
plants, in one process or in a sweep's workers (the local pool and Ray). Comparisons with
numbers recorded on other machines use tolerances instead (tests/conftest.py)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import simulate
from rcvsim.studies.sweep.run import run_sweep
from rcvsim.studies.sweep.spec import load_sweep_spec

# Wall-clock columns differ between any two runs; everything else must not.
TIMING_COLUMNS = {"solve_time_ms", "step_time_ms"}


def _trace(plant: str) -> dict[str, np.ndarray]:
    scenario = load_scenario("sturn_noisy", overrides=["duration_s=1.5", "seed=5"])
    trace = simulate(scenario=scenario, controller="dynamic-4ws", plant=plant).trace
    return {name: trace.column(name) for name in trace.columns if name not in TIMING_COLUMNS}


@pytest.mark.parametrize("plant", ["bicycle", "mujoco"])
def test_a_run_repeats_to_the_bit_in_one_process(plant):
    first, second = _trace(plant), _trace(plant)
    assert first.keys() == second.keys()
    for name, values in first.items():
        assert values.dtype == second[name].dtype and values.tobytes() == second[name].tobytes(), name


MUJOCO_SPEC = """\
scenario: sturn_noisy
plant: mujoco
set: {duration_s: 1.0}
axes:
  controller: [kinematic-2ws, dynamic-4ws]
metrics: [max_deviation_m, max_abs_ay_mps2, rms_deviation_m]
"""


def _table(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        row.pop("wall_time_s")
    return rows


@pytest.fixture(scope="module")
def mujoco_table(tmp_path_factory):
    root = tmp_path_factory.mktemp("determinism")
    (root / "spec.yaml").write_text(MUJOCO_SPEC)
    spec = load_sweep_spec(root / "spec.yaml")
    run_sweep(spec, out_dir=root / "one", workers=1)
    return spec, _table(root / "one")


def test_mujoco_rows_in_two_workers_equal_one_worker_s(mujoco_table, tmp_path):
    spec, table = mujoco_table
    assert {row["status"] for row in table} <= {"completed", "timeout"} and len(table) == 2
    run_sweep(spec, out_dir=tmp_path / "two", workers=2)
    assert _table(tmp_path / "two") == table


def test_mujoco_rows_on_ray_equal_the_pool_s(mujoco_table, tmp_path):
    pytest.importorskip("ray", reason="Ray is not installed (pip install -e '.[ray]')")
    spec, table = mujoco_table
    run_sweep(spec, out_dir=tmp_path / "ray", workers=2, engine="ray")
    assert _table(tmp_path / "ray") == table
