"""The bench's goals read the figures run_bench writes and judge them on the right side of
each limit; a figure a section did not produce is reported as not measured, with why."""

from __future__ import annotations

from mpc.solvers import DEFAULT_SOLVER
from rcvsim.studies.bench_goals import GOALS, evaluate, goal_lines
from rcvsim.studies.bench_report import render_markdown


def _results(*, step_ms: float, mujoco_factor: float) -> dict:
    rows = [{"plant": plant, "solver": DEFAULT_SOLVER, "actuator_model": "none", "realtime_factor": factor}
            for plant, factor in (("bicycle", 150.0), ("mujoco", mujoco_factor))]
    return {
        "closed_loop": rows,
        "step_parts_hp24_hc19": {f"dynamic-4ws/{DEFAULT_SOLVER}": {"step_median_ms": step_ms, "step_p99_ms": 0.25}},
        "horizon_sweep": {DEFAULT_SOLVER: [{"hp": 12, "step_median_ms": 0.1}, {"hp": 60, "step_median_ms": 0.9}],
                          f"{DEFAULT_SOLVER}_exponent_hp12_60": 1.3},
        "backends_same_problems": {"cvxpy": None},
        "whole_run": {"total_wall_s": 1.5},
        "env_speed": {"bicycle": {"steps_per_s": 6000.0}, "mujoco": {"steps_per_s": 900.0}},
        "sweep_scaling": {"speedup": 1.7},
    }


def _by_name(rows):
    return {row["name"]: row for row in rows}


def test_each_goal_is_judged_on_its_own_side_of_the_limit():
    rows = _by_name(evaluate(_results(step_ms=0.15, mujoco_factor=49.9)))
    assert len(rows) == len(GOALS)
    assert rows["dynamic-4ws step median, Hp 24 / Hc 19"]["met"] is True        # at most 0.20 ms
    assert rows["step growth exponent over Hp 12-60"]["met"] is False           # 1.3 > 1.2
    assert rows["step at Hp 60 / Hc 55"]["measured"] == 0.9
    assert rows["MuJoCo closed loop, downhill_uturn, dynamic-4ws"]["met"] is False   # at least 50x
    assert rows["Gymnasium env, bicycle plant"]["met"] is True
    assert rows["Gymnasium env, MuJoCo plant"]["met"] is False
    assert rows["sweep of short runs, 2 workers vs 1"]["met"] is True
    assert rows["dynamic-4ws step median, Hp 24 / Hc 19"]["goal"] == "≤ 0.2 ms"


def test_a_missing_section_is_not_measured_with_the_reason():
    results = _results(step_ms=0.25, mujoco_factor=60.0)
    del results["sweep_scaling"]
    results["closed_loop"] = results["closed_loop"][:1]
    rows = _by_name(evaluate(results))
    cvxpy = rows["whole step vs cvxpy compiled once"]
    assert cvxpy["measured"] is None and cvxpy["met"] is None and "cvxpy not installed" in cvxpy["note"]
    assert "sweep scaling not measured" in rows["sweep of short runs, 2 workers vs 1"]["note"]
    assert "mujoco plant not benchmarked" in rows["MuJoCo closed loop, downhill_uturn, dynamic-4ws"]["note"]
    lines = goal_lines(list(rows.values()))
    assert any(line.endswith("MISSED") and "step median" in line for line in lines)
    assert any("not measured (cvxpy not installed" in line for line in lines)


def test_the_markdown_report_carries_the_goal_table():
    results = _results(step_ms=0.15, mujoco_factor=60.0)
    text = render_markdown({"goals": evaluate(results)}, command="python -m rcvsim bench --out x.json")
    assert "## Goals" in text and "| step growth exponent over Hp 12-60 | 1.3 | ≤ 1.2 | **missed** |" in text
    assert "| Gymnasium env, MuJoCo plant | 900 steps/s | ≥ 1000 steps/s | **missed** |" in text


def test_the_env_section_takes_medians_over_rounds_and_says_why_it_was_skipped():
    from rcvsim.studies.bench import env_speed_section

    rates = iter([100.0, 10.0, 300.0, 30.0, 200.0, 20.0])     # bicycle, mujoco, bicycle, ...

    def measure(*, plant, steps, seed):
        return {"scenario": "sturn", "steps_per_s": next(rates), "cpu_steps_per_s": 1.0, "episodes": 1,
                "statuses": {"completed": 1}, "split_share": {"physics": 0.8, "observation": 0.2}}

    out = env_speed_section(measure=measure, plants=("bicycle", "mujoco"), repeats=3, steps=5)
    assert out["bicycle"]["steps_per_s"] == 200.0 and out["mujoco"]["steps_per_s"] == 20.0
    assert (out["mujoco"]["steps_per_s_min"], out["mujoco"]["steps_per_s_max"]) == (10.0, 30.0)
    assert "| mujoco | 20 [10, 30] | 1 | 80% | 20% |" in render_markdown({"env_speed": out}, command="bench")
    skipped = env_speed_section(measure=None, plants=("bicycle",), repeats=1)
    assert "gymnasium not installed" in skipped["skipped"]
    rows = _by_name(evaluate({"env_speed": skipped}))
    assert "gymnasium not installed" in rows["Gymnasium env, bicycle plant"]["note"]


def test_the_sweep_line_names_both_worker_counts_and_the_load():
    sweep = {"runs": 18, "median_s": {"1": 5.0, "2": 3.0}, "speedup": 5.0 / 3.0, "machine_speedup": 1.9,
             "load_average": [0.5, 1.5]}
    run = {"command": "python -m rcvsim run sturn --plant bicycle", "total_wall_s": 1.5, "imports_s": 0.5,
           "loop_s": 0.5, "setup_and_output_s": 0.5}
    text = render_markdown({"whole_run": run, "sweep_scaling": sweep}, command="bench")
    assert ("--workers 1 5.00 s, --workers 2 3.00 s: 1.67x; the machine's own, a loop of Python in 2 processes "
            "against 1 beside each pair, 1.90x (load average 0.5 before, 1.5 after)") in text
