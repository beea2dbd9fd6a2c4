"""docs/bench.md: the figures of one `python -m rcvsim bench` invocation as tables.

Written beside bench.json by `bench --out`, with the provenance line that names the command, the
commit, the machine and the versions; BENCHMARKS.md discusses them. Every figure here is read
from the results of the same invocation, so ratios are to a baseline measured in that run.
"""

from __future__ import annotations

from rcvsim.util.provenance import provenance_line


def render_markdown(results: dict, *, command: str) -> str:
    """The report of one bench invocation (run_bench's results) as Markdown."""
    lines = ["# Benchmark: one invocation", "", provenance_line(command), "",
             "Times in ms unless marked; each closed-loop case runs "
             f"{_repeats(results)} times in turn with the others and reports the median and range; "
             "the baseline is the first case, measured in the same invocation. 'Step' is the whole "
             "controller step (reference, linearise, condense, build, solve); 'rest' is the step "
             "minus those parts (state conversion, clipping, bookkeeping).", ""]
    lines += _goals(results.get("goals"))
    lines += _closed_loop(results.get("closed_loop", []))
    lines += _step_parts(results.get("step_parts_hp24_hc19", {}))
    lines += _horizons(results.get("horizon_sweep"))
    lines += _backends(results.get("backends_same_problems"))
    lines += _env(results.get("env_speed"))
    lines += _whole_run(results.get("whole_run"), results.get("opendrive_import"), results.get("sweep_scaling"))
    lines.append(f"The whole invocation took {results.get('bench_wall_s', float('nan')):.0f} s.")
    return "\n".join(lines) + "\n"


def _goals(rows: list[dict] | None) -> list[str]:
    if not rows:
        return []
    out = ["## Goals", "", "Each read from the sections below (rcvsim/studies/bench_goals.py names where).", "",
           "| what | measured | goal | verdict |", "|" + " --- |" * 4]
    for row in rows:
        if row["measured"] is None:
            out.append(f"| {row['name']} | not measured: {row['note']} | {row['goal']} | - |")
        else:
            measured = f"{row['measured']:.3g} {row['unit']}".rstrip()
            out.append(f"| {row['name']} | {measured} | {row['goal']} | {'met' if row['met'] else '**missed**'} |")
    return out + [""]


def _repeats(results: dict) -> int:
    rows = results.get("closed_loop") or [{}]
    return int(rows[0].get("repeats", 1))


def _closed_loop(rows: list[dict]) -> list[str]:
    if not rows:
        return []
    out = ["## Closed loop (downhill_uturn, dynamic-4ws, Hp 24 / Hc 19)", "",
           "| plant | QP solver | actuator model | real time (median [min, max]) | vs baseline | "
           "step median | step p95 | QP median | outcome |", "|" + " --- |" * 9]
    for r in rows:
        out.append(f"| {r['plant']} | {r['solver']} | {r['actuator_model']} | {r['realtime_factor']:.1f}x "
                   f"[{r.get('realtime_factor_min', r['realtime_factor']):.1f}, "
                   f"{r.get('realtime_factor_max', r['realtime_factor']):.1f}] | {r['speed_vs_baseline']:.2f} | "
                   f"{r['step_median_ms']:.3f} | {r['step_p95_ms']:.3f} | {r['qp_median_ms']:.3f} | {r['status']} |")
    return out + [""]


_PARTS = ("reference", "linearise", "condense", "build", "solve", "rest")


def _step_parts(parts: dict) -> list[str]:
    if not parts:
        return []
    out = ["## The step in parts (replayed states, Hp 24 / Hc 19)", "",
           "| controller / solver | " + " | ".join(_PARTS) + " | step median | p99 | max |",
           "|" + " --- |" * (len(_PARTS) + 4)]
    for name, p in parts.items():
        cells = [f"{p[f'{part}_median_ms']:.3f}" for part in _PARTS]
        out.append(f"| {name} | " + " | ".join(cells) +
                   f" | {p['step_median_ms']:.3f} | {p['step_p99_ms']:.3f} | {p['step_max_ms']:.3f} |")
    return out + [""]


def _horizons(sweep: dict | None) -> list[str]:
    if not sweep:
        return []
    # A solver's rows are dicts; its "_out_of_order" list holds [shorter Hp, longer Hp] pairs.
    solvers = [key for key, value in sweep.items() if isinstance(value, list) and value and isinstance(value[0], dict)]
    out = [f"## The step against the horizon ({sweep.get('controller', '')})", "",
           "| solver | " + " | ".join(f"Hp {r['hp']} / Hc {r['hc']}" for r in sweep[solvers[0]]) + " |",
           "|" + " --- |" * (1 + len(sweep[solvers[0]]))]
    for solver in solvers:
        out.append(f"| {solver} | " + " | ".join(f"{r['step_median_ms']:.3f}" for r in sweep[solver]) + " |")
    notes = [f"{solver}: {sweep[f'{solver}_out_of_order_note']}" for solver in solvers
             if sweep.get(f"{solver}_out_of_order_note")]
    return out + ["", "Step medians; each horizon replays the same states, in increasing order.",
                  *(["", *notes] if notes else []), ""]


def _backends(backends: dict | None) -> list[str]:
    if not backends:
        return []
    # Results written before the backends were listed compared OSQP and DAQP once, without the load.
    names = backends.get("backends", ["osqp", "daqp"])
    how = (f" (medians of {backends['repeats']} rounds in turn, machine load {backends['load_average_1min']:.1f})"
           if "repeats" in backends else "")
    out = [f"## The backends on the same {backends['problems']} QPs", "",
           "Each backend solves the QPs in order, warm-started from the previous one where it can (daqp_cold: "
           f"DAQP from the empty active set every time); differences are to DAQP's answers{how}.", "",
           "| backend | solve median | solve p95 | unsolved | iterations (median) | max abs du(0) vs DAQP | "
           "max abs dU vs DAQP |", "|" + " --- |" * 7]
    for name in names:
        versus = ("- | -" if name == "daqp" else
                  f"{backends[f'max_abs_du0_{name}_vs_daqp']:.1e} | {backends[f'max_abs_dU_{name}_vs_daqp']:.1e}")
        iterations = backends.get(f"{name}_iterations_median")
        out.append(f"| {name} | {backends[f'{name}_solve_median_ms']:.3f} | {backends[f'{name}_solve_p95_ms']:.3f} | "
                   f"{backends[f'{name}_unsolved']} | {'-' if iterations is None else f'{iterations:.0f}'} | "
                   f"{versus} |")
    out.append("")
    cvxpy = backends.get("cvxpy")
    if cvxpy:
        out.append(f"cvxpy ({cvxpy['solver']}, {cvxpy['steps']} QPs): compiled once "
                   f"{cvxpy['compiled_once_step_median_ms']:.2f}, rebuilt {cvxpy['rebuilt_step_median_ms']:.2f} a "
                   f"step; rcvsim's whole step over the states those QPs came from "
                   f"{cvxpy['rcvsim_step_median_ms']:.3f}, in turn with cvxpy ({cvxpy['repeats']} rounds): "
                   f"{cvxpy['speedup_vs_compiled_once']:.0f}x and {cvxpy['speedup_vs_rebuilt']:.0f}x faster "
                   f"(medians of the rounds' ratios).")
    return out + [""]


def _env(env: dict | None) -> list[str]:
    plants = [key for key, value in (env or {}).items() if isinstance(value, dict) and "steps_per_s" in value]
    if not plants:
        return []
    parts = list(env[plants[0]]["split_share"])
    out = [f"## The Gymnasium env ({env['scenario']}, {env['steps']} steps with a proportional policy, resets "
           f"included; median of {env['repeats']})", "",
           "| plant | steps/s [min, max] | CPU steps/s | " + " | ".join(parts) + " |",
           "|" + " --- |" * (3 + len(parts))]
    for plant in plants:
        e = env[plant]
        out.append(f"| {plant} | {e['steps_per_s']:.0f} [{e['steps_per_s_min']:.0f}, {e['steps_per_s_max']:.0f}] | "
                   f"{e['cpu_steps_per_s']:.0f} | " + " | ".join(f"{e['split_share'][p]:.0%}" for p in parts) + " |")
    return out + ["", "The parts are shares of an env step (rcvsim.gym.measure_env_speed names them).", ""]


def _whole_run(run: dict | None, opendrive: dict | None, sweep: dict | None = None) -> list[str]:
    out = []
    if run:
        out += ["## Whole commands", "",
                f"`{run['command']}`: {run['total_wall_s']:.2f} s = imports {run['imports_s']:.2f} + loop "
                f"{run['loop_s']:.2f} + set-up and output {run['setup_and_output_s']:.2f}."]
    if sweep:
        out.append(f"An {sweep['runs']}-row sweep of short runs (`python -m rcvsim sweep`, whole command): "
                   f"--workers 1 {sweep['median_s']['1']:.2f} s, --workers 2 {sweep['median_s']['2']:.2f} s: "
                   f"{sweep['speedup']:.2f}x; the machine's own, a loop of Python in 2 processes against 1 "
                   f"beside each pair, {sweep['machine_speedup']:.2f}x (load average "
                   f"{sweep['load_average'][0]:.1f} before, {sweep['load_average'][1]:.1f} after).")
    if opendrive:
        out.append(f"A {opendrive['length_km']:g} km OpenDRIVE road ({opendrive['path_points']} path points): "
                   f"read and lane path {opendrive['read_and_lane_path_s']:.2f} s, surface and speed profile "
                   f"{opendrive['surface_and_speed_profile_s']:.2f} s, MuJoCo road {opendrive['mujoco_road_s']:.2f} s, "
                   f"total {opendrive['total_s']:.2f} s.")
    return out + [""] if out else []
