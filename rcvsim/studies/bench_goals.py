"""The speed goals `python -m rcvsim bench` measures, each read from one invocation's results.

A goal names what is measured, the figure a user waits on, its limit and which side of it
passes. `evaluate(results)` turns run_bench's results into one row a goal: measured value,
goal, met or not, or why it was not measured (a section skipped by --quick or --plant, an
optional package missing). Nothing here times anything: the figures are the sections' own.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from mpc.solvers import DEFAULT_SOLVER


class NotMeasured(Exception):
    """A goal's figure is absent from the results; the message says why."""


@dataclasses.dataclass(frozen=True)
class Goal:
    """One target: measured by read(results), met when on the allowed side of limit."""

    name: str
    unit: str
    limit: float
    at_most: bool          # True: measured <= limit passes; False: measured >= limit
    read: Callable[[dict], float]

    def met(self, measured: float) -> bool:
        return measured <= self.limit if self.at_most else measured >= self.limit

    @property
    def goal_text(self) -> str:
        return f"{'≤' if self.at_most else '≥'} {self.limit:g} {self.unit}".rstrip()


def _section(results: dict, key: str, why: str):
    value = results.get(key)
    if not value:
        raise NotMeasured(why)
    return value


def _step(field: str) -> Callable[[dict], float]:
    def read(results: dict) -> float:
        parts = _section(results, "step_parts_hp24_hc19", "step parts not run")
        return parts[f"dynamic-4ws/{DEFAULT_SOLVER}"][field]
    return read


def _growth(results: dict) -> float:
    sweep = _section(results, "horizon_sweep", "horizon sweep not run")
    key = next((k for k in sweep if k.startswith(f"{DEFAULT_SOLVER}_exponent_")), None)
    if key is None:
        raise NotMeasured(f"no {DEFAULT_SOLVER} horizon fit")
    return sweep[key]


def _hp60(results: dict) -> float:
    sweep = _section(results, "horizon_sweep", "horizon sweep not run")
    rows = [row for row in sweep.get(DEFAULT_SOLVER, []) if row["hp"] == 60]
    if not rows:
        raise NotMeasured("Hp 60 not in the sweep")
    return rows[0]["step_median_ms"]


def _cvxpy(field: str) -> Callable[[dict], float]:
    def read(results: dict) -> float:
        backends = _section(results, "backends_same_problems", "backends section not run")
        if not backends.get("cvxpy"):
            raise NotMeasured("cvxpy not installed (pip install -e '.[bench]')")
        return backends["cvxpy"][field]
    return read


def _closed_loop(plant: str) -> Callable[[dict], float]:
    def read(results: dict) -> float:
        rows = [row for row in results.get("closed_loop", [])
                if row["plant"] == plant and row["solver"] == DEFAULT_SOLVER and row["actuator_model"] == "none"]
        if not rows:
            raise NotMeasured(f"{plant} plant not benchmarked (--plant)")
        return rows[0]["realtime_factor"]
    return read


def _env(plant: str) -> Callable[[dict], float]:
    def read(results: dict) -> float:
        env = _section(results, "env_speed", "env section not run")
        if env.get("skipped"):
            raise NotMeasured(env["skipped"])
        if plant not in env:
            raise NotMeasured(f"{plant} plant not benchmarked (--plant)")
        return env[plant]["steps_per_s"]
    return read


def _whole_run(results: dict) -> float:
    return _section(results, "whole_run", "whole run not measured")["total_wall_s"]


def _sweep(results: dict) -> float:
    return _section(results, "sweep_scaling", "sweep scaling not measured")["speedup"]


GOALS = (
    Goal("dynamic-4ws step median, Hp 24 / Hc 19", "ms", 0.20, True, _step("step_median_ms")),
    Goal("dynamic-4ws step p99, Hp 24 / Hc 19", "ms", 0.30, True, _step("step_p99_ms")),
    Goal("step growth exponent over Hp 12-60", "", 1.2, True, _growth),
    Goal("step at Hp 60 / Hc 55", "ms", 1.0, True, _hp60),
    Goal("whole step vs cvxpy compiled once", "x", 40.0, False, _cvxpy("speedup_vs_compiled_once")),
    Goal("whole step vs cvxpy rebuilt each step", "x", 100.0, False, _cvxpy("speedup_vs_rebuilt")),
    Goal("MuJoCo closed loop, downhill_uturn, dynamic-4ws", "x real time", 50.0, False, _closed_loop("mujoco")),
    Goal("bicycle closed loop, downhill_uturn, dynamic-4ws", "x real time", 100.0, False, _closed_loop("bicycle")),
    Goal("Gymnasium env, MuJoCo plant", "steps/s", 1000.0, False, _env("mujoco")),
    Goal("Gymnasium env, bicycle plant", "steps/s", 5000.0, False, _env("bicycle")),
    Goal("`python -m rcvsim run sturn --plant bicycle`", "s", 2.0, True, _whole_run),
    Goal("sweep of short runs, 2 workers vs 1", "x", 1.6, False, _sweep),
)


def evaluate(results: dict) -> list[dict]:
    """One row a goal: name, goal (text), limit, unit, measured (None if not), met (None if
    not measured), note (why not measured, else "")."""
    rows = []
    for goal in GOALS:
        row = {"name": goal.name, "goal": goal.goal_text, "limit": goal.limit, "unit": goal.unit}
        try:
            measured = float(goal.read(results))
        except NotMeasured as why:
            row.update(measured=None, met=None, note=str(why))
        else:
            row.update(measured=measured, met=goal.met(measured), note="")
        rows.append(row)
    return rows


def goal_lines(rows: list[dict]) -> list[str]:
    """The rows as printed lines: name: measured (goal) met / MISSED / not measured (why)."""
    lines = []
    for row in rows:
        if row["measured"] is None:
            lines.append(f"  {row['name']}: not measured ({row['note']}); goal {row['goal']}")
            continue
        verdict = "met" if row["met"] else "MISSED"
        lines.append(f"  {row['name']}: {_figure(row['measured'])} {row['unit']}".rstrip()
                     + f" (goal {row['goal']}): {verdict}")
    return lines


def _figure(value: float) -> str:
    return f"{value:.3f}" if abs(value) < 10 else f"{value:.0f}" if abs(value) >= 100 else f"{value:.1f}"
