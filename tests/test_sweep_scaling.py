"""rcvsim.studies.sweep_scaling: the sweep-scaling measurement runs the real command and says
what it measured (no timing is asserted: that depends on the machine and its load)."""

from __future__ import annotations

import os

import pytest

from rcvsim.studies import sweep_scaling
from rcvsim.studies.sweep.spec import load_sweep_spec
from rcvsim.studies.sweep_scaling import measure_sweep_scaling, scaling_spec
from rcvsim.util.config import ScenarioError


def test_the_spec_has_one_row_a_run(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text(scaling_spec(runs=5, duration_s=0.5))
    combinations = load_sweep_spec(spec).combinations()
    assert [c.seed for c in combinations] == [0, 1, 2, 3, 4]
    assert {c.plant for c in combinations} == {"bicycle"}
    assert all("duration_s=0.5" in c.overrides for c in combinations)


def test_a_tiny_measurement_has_each_worker_count_and_a_ratio():
    result = measure_sweep_scaling(runs=2, repeats=1, duration_s=0.2)
    assert set(result) == {"runs", "repeats", "workers", "spec", "wall_s", "median_s", "speedup", "machine_wall_s",
                           "machine_speedup", "load_average"}
    assert result["workers"] == [1, 2] and set(result["wall_s"]) == {1, 2}
    assert all(len(times) == 1 and times[0] > 0 for times in result["wall_s"].values())
    assert result["speedup"] == pytest.approx(result["median_s"][1] / result["median_s"][2])
    one, two = result["machine_wall_s"][1], result["machine_wall_s"][2]
    assert len(one) == len(two) == 1 and result["machine_speedup"] == pytest.approx(2.0 * one[0] / two[0])
    assert len(result["load_average"]) == 2


@pytest.mark.parametrize("kwargs,message", [({"runs": 0}, "runs: must be >= 1, got 0"),
                                            ({"repeats": 0}, "repeats: must be >= 1, got 0")])
def test_bad_counts_are_one_line(kwargs, message):
    with pytest.raises(ScenarioError, match=f"^{message}$"):
        measure_sweep_scaling(**kwargs)


def test_a_failing_machine_loop_is_an_error_not_a_ratio(monkeypatch):
    monkeypatch.setattr(sweep_scaling, "MACHINE_LOOP", "raise SystemExit(3)")
    with pytest.raises(RuntimeError, match=r"^the machine's scaling loop failed \(3\)$"):
        sweep_scaling._loops_wall_s(copies=2, env=dict(os.environ), timeout_s=60.0)
