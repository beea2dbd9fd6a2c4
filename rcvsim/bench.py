"""`python -m rcvsim bench`: closed-loop speed of the controllers and plants on this machine.

Each case runs a whole scenario and reports the controller step time (median, p95) and the
real-time factor (simulated seconds per wall-clock second, one core). The baseline is the
first case, `downhill_uturn` · dynamic-4ws · bicycle with OSQP, measured in the same
invocation, so ratios are comparable across noisy machines. The lag-aware cases
(mpc.actuator_model lag, mpc.lag_model) repeat a plain case with the lag model; their
`step_vs_plain` is the ratio of the controller step medians, lag over plain, same invocation.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path as FilePath

from rcvsim.files import write_json_atomic
from rcvsim.scenario import load_scenario
from rcvsim.session import simulate

CASES = (   # scenario, controller, plant, QP solver, actuator model
    ("downhill_uturn", "dynamic-4ws", "bicycle", "osqp", "none"),
    ("downhill_uturn", "dynamic-4ws", "bicycle", "daqp", "none"),
    ("downhill_uturn", "dynamic-4ws", "mujoco", "osqp", "none"),
    ("downhill_uturn", "dynamic-4ws", "mujoco", "daqp", "none"),
    ("downhill_uturn", "dynamic-4ws", "mujoco", "osqp", "lag"),
    ("downhill_uturn", "dynamic-4ws", "mujoco", "daqp", "lag"),
)


def machine_description() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in FilePath("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {platform.system()}"


def run_bench(*, out: FilePath | None, plants: tuple[str, ...] = ("bicycle", "mujoco")) -> list[dict]:
    rows = []
    baseline = None
    plain: dict[tuple[str, str, str, str], dict] = {}
    print(f"machine: {machine_description()}")
    for scenario_name, controller, plant, solver, actuator_model in CASES:
        if plant not in plants:
            continue
        scenario = load_scenario(scenario_name, overrides=[f"mpc.solver={solver}",
                                                           f"mpc.actuator_model={actuator_model}"])
        m = simulate(scenario=scenario, controller=controller, plant=plant).metrics
        row = {"scenario": scenario_name, "controller": controller, "plant": plant, "solver": solver,
               "actuator_model": actuator_model, "status": m["status"], "simulated_time_s": m["simulated_time_s"],
               "wall_time_s": m["wall_time_s"], "realtime_factor": m["realtime_factor"],
               "step_median_ms": m["solve_time_ms"]["median"], "step_p95_ms": m["solve_time_ms"]["p95"],
               "qp_median_ms": m["qp_solve_time_ms"]["median"]}
        baseline = baseline or row
        row["speed_vs_baseline"] = row["realtime_factor"] / baseline["realtime_factor"]
        key = (scenario_name, controller, plant, solver)
        if actuator_model == "none":
            plain[key] = row
        elif key in plain:
            row["step_vs_plain"] = row["step_median_ms"] / plain[key]["step_median_ms"]
        rows.append(row)
        versus = f", step {row['step_vs_plain']:.2f}x plain" if "step_vs_plain" in row else ""
        print(f"{scenario_name} · {controller} · {plant} · {solver} · {actuator_model}: "
              f"{row['realtime_factor']:.1f}x real time, "
              f"step median {row['step_median_ms']:.2f} ms (QP {row['qp_median_ms']:.2f} ms), "
              f"p95 {row['step_p95_ms']:.2f} ms, {row['speed_vs_baseline']:.2f}x baseline{versus}, {row['status']}")
    if out is not None:
        write_json_atomic(out, {"machine": machine_description(), "rows": rows})
    return rows
