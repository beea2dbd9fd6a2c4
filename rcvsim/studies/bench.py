"""`python -m rcvsim bench`: how fast the controllers and plants are on this machine.

Everything is measured in one invocation, so ratios between its figures hold on a noisy
machine where absolute times do not:

* closed loop: each case runs a whole scenario, three times in turn with the other cases (once
  with --quick), and reports the medians of the controller step time (median, p95) and of the
  real-time factor (simulated seconds per wall-clock second, one core), and that factor's range. The
  baseline is the first case, `downhill_uturn` · dynamic-4ws · bicycle with OSQP. The lag-aware
  cases (mpc.actuator_model lag) report `step_vs_plain`, lag over plain step medians.
* step parts: the states of one closed-loop run replayed through each MPC at Hp 24 / Hc 19 with each
  backend (three rounds in turn, medians reported; one with --quick), the step split into reference,
  linearise, condense (Phi, Gamma), build (H, f, bounds), solve (the backend's update and solve) and
  the rest.
* horizon: the dynamic-4ws step from Hp 5 to 60 with Hc = Hp - 5 (at least 1) and the fitted
  exponent of the median over Hp 12-60.
* backends: the QPs of one replay solved by every backend, their answers compared, and the
  same QPs through cvxpy (compiled once with Parameters, and rebuilt every step as tutorials
  do) when cvxpy is installed (`pip install -e '.[bench]'`), in rounds in turn with rcvsim's
  whole step replayed over the states those QPs came from (the speedups: medians of the rounds'
  ratios).
* the Gymnasium env (when the gym extra is installed): steps/s of `rcvsim/PathFollowing-v0` on
  each plant with a proportional policy (rcvsim.gym.measure_env_speed, handed in by the CLI).
* a whole `python -m rcvsim run sturn --plant bicycle` split into start-up, loop and output.
* an 18-row sweep of short runs as `python -m rcvsim sweep` with 1 and 2 local workers in turn.
* with the MuJoCo plant: a 5 km OpenDRIVE road read, its lane path, surface and speed profile
  built, and its MuJoCo road compiled (opendrive_import).

Last, the goals (rcvsim/studies/bench_goals.py): each target read from the figures above, with
its limit beside it and met / missed / not measured (a section --quick or --plant skipped).

BLAS is held to one thread throughout (rcvsim.util.blas_threads), as in the closed loop.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path as FilePath

import numpy as np

from mpc.condensed import constraint_matrix
from mpc.solvers import DEFAULT_SOLVER, SOLVERS, DaqpBackend, ProxqpBackend, installed_solvers, make_backend
from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import build_world, simulate
from rcvsim.studies.bench_goals import evaluate, goal_lines
from rcvsim.studies.bench_report import render_markdown
from rcvsim.studies.sweep_scaling import measure_sweep_scaling
from rcvsim.util.blas_threads import single_threaded_blas
from rcvsim.util.files import write_json_atomic, write_text_atomic
from rcvsim.util.provenance import machine, package_versions, provenance

CASES = (   # scenario, controller, plant, QP solver, actuator model
    ("downhill_uturn", "dynamic-4ws", "bicycle", "osqp", "none"),
    ("downhill_uturn", "dynamic-4ws", "bicycle", "daqp", "none"),
    ("downhill_uturn", "dynamic-4ws", "mujoco", "osqp", "none"),
    ("downhill_uturn", "dynamic-4ws", "mujoco", "osqp", "lag"),     # each lag case right after its plain one
    ("downhill_uturn", "dynamic-4ws", "mujoco", "daqp", "none"),
    ("downhill_uturn", "dynamic-4ws", "mujoco", "daqp", "lag"),
)
MPC_NAMES = ("kinematic-2ws", "kinematic-4ws", "dynamic-2ws", "dynamic-4ws")
PARTS = ("reference", "linearise", "condense", "build", "solve")
HORIZONS = (5, 8, 12, 16, 24, 32, 40, 48, 60)
HORIZONS_QUICK = (5, 12, 24, 48, 60)
FIT_HP_MIN = 12
SCENARIO = "downhill_uturn"
QUICK_STATES = 300
# Whole closed-loop runs per case (the median is reported): one run of this shared 2-core
# machine can be slowed by a third by a burst of load elsewhere.
CLOSED_LOOP_REPEATS = 3
ENV_REPEATS = 3          # env measurements per plant, plants in turn
ENV_STEPS = 1000
SWEEP_ROWS = 18
SWEEP_REPEATS = 3
STEP_REPEATS = 3         # replays of the step-parts section, likewise
PACKAGES = ("numpy", "scipy", "osqp", "daqp", "quadprog", "proxsuite", "mujoco", "threadpoolctl", "cvxpy", "clarabel")


def machine_description() -> str:
    return f"{machine()}, Python {platform.python_version()}, {platform.system()}"


def _ms(values) -> dict[str, float]:
    """median, p95, p99 and max of times in seconds, in ms."""
    a = 1e3 * np.asarray(values, dtype=float)
    return {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(np.max(a))}


# ---- closed loop ---------------------------------------------------------------------------


def _closed_loop_once(scenario_name: str, controller: str, plant: str, solver: str, actuator_model: str) -> dict:
    scenario = load_scenario(scenario_name, overrides=[f"mpc.solver={solver}", f"mpc.actuator_model={actuator_model}"])
    m = simulate(scenario=scenario, controller=controller, plant=plant).metrics
    return {"status": m["status"], "simulated_time_s": m["simulated_time_s"], "wall_time_s": m["wall_time_s"],
            "realtime_factor": m["realtime_factor"], "step_median_ms": m["solve_time_ms"]["median"],
            "step_p95_ms": m["solve_time_ms"]["p95"], "qp_median_ms": m["qp_solve_time_ms"]["median"]}


def closed_loop_rows(*, plants: tuple[str, ...], quick: bool, repeats: int | None = None) -> list[dict]:
    """Each case's whole run, `repeats` times (default CLOSED_LOOP_REPEATS, 1 with quick), the
    cases taken in turn so that a burst of load on this shared machine slows one repeat of
    several cases, not every repeat of one. Each figure is the median over the repeats; the
    real-time factor also has its range (realtime_factor_min / _max); a lag case's
    step_vs_plain is the median of its per-repeat ratios to the plain case run just before."""
    repeats = repeats or (1 if quick else CLOSED_LOOP_REPEATS)
    cases = [case for case in CASES if case[2] in plants and not (quick and case[4] != "none")]
    runs = {case: [] for case in cases}
    for _ in range(repeats):
        for case in cases:
            runs[case].append(_closed_loop_once(*case))
    rows = []
    baseline = None
    print(f"closed loop, each case a whole run ({'once' if repeats == 1 else f'medians of {repeats} runs'}): "
          f"scenario · controller · plant · QP solver · actuator model (none: the plain prediction model, "
          f"lag: mpc.actuator_model lag); speed as the real-time factor (simulated s per wall-clock s) and as "
          f"a multiple of the first case's (\"x baseline\")")
    plain: dict[tuple[str, str, str, str], dict] = {}
    plain_runs: dict[tuple[str, str, str, str], list[dict]] = {}
    for case in cases:
        scenario_name, controller, plant, solver, actuator_model = case
        repeated = runs[case]
        factors = [run["realtime_factor"] for run in repeated]
        row = {"scenario": scenario_name, "controller": controller, "plant": plant, "solver": solver,
               "actuator_model": actuator_model, "status": repeated[0]["status"], "repeats": repeats}
        for key in ("simulated_time_s", "wall_time_s", "realtime_factor", "step_median_ms", "step_p95_ms",
                    "qp_median_ms"):
            row[key] = float(np.median([run[key] for run in repeated]))
        row["realtime_factor_min"], row["realtime_factor_max"] = min(factors), max(factors)
        if any(run["status"] != row["status"] for run in repeated):
            row["status"] = "/".join(run["status"] for run in repeated)   # a benchmark run must not hide it
        baseline = baseline or row
        row["speed_vs_baseline"] = row["realtime_factor"] / baseline["realtime_factor"]
        key = (scenario_name, controller, plant, solver)
        if actuator_model == "none":
            plain[key] = row
            plain_runs[key] = repeated
        elif key in plain:
            # Per repeat (the two runs back to back), then the median: load that slows one run
            # and not the other moves one ratio, not the figure.
            row["step_vs_plain"] = float(np.median([run["step_median_ms"] / other["step_median_ms"]
                                                    for run, other in zip(repeated, plain_runs[key])]))
        rows.append(row)
        versus = f", step {row['step_vs_plain']:.2f}x plain" if "step_vs_plain" in row else ""
        spread = (f" ({row['realtime_factor_min']:.1f}-{row['realtime_factor_max']:.1f}x over {repeats})"
                  if repeats > 1 else "")
        print(f"  {scenario_name} · {controller} · {plant} · {solver} · {actuator_model}: "
              f"{row['realtime_factor']:.1f}x real time{spread}, "
              f"step median {row['step_median_ms']:.2f} ms (QP {row['qp_median_ms']:.2f} ms), "
              f"p95 {row['step_p95_ms']:.2f} ms, {row['speed_vs_baseline']:.2f}x baseline{versus}, "
              f"run {row['status']}")
    return rows


# ---- the step replayed, in parts -----------------------------------------------------------


class _StateRecorder:
    def __init__(self) -> None:
        self.states = []

    def on_step(self, *, index, observation, step, plant) -> None:
        self.states.append(observation.state)


def recorded_states(*, duration_s: float | None = None):
    """The true states of the bicycle downhill_uturn run with dynamic-4ws (DAQP), one a period;
    duration_s: the scenario's (the whole run) unless given."""
    recorder = _StateRecorder()
    overrides = ["mpc.solver=daqp"] + ([] if duration_s is None else [f"duration_s={duration_s:g}"])
    simulate(scenario=load_scenario(SCENARIO, overrides=overrides), controller="dynamic-4ws",
             plant="bicycle", observers=(recorder,))
    return recorder.states


def _timed(function, times: dict, part: str):
    def timed(*args, **kwargs):
        start = time.perf_counter()
        result = function(*args, **kwargs)
        times[part] += time.perf_counter() - start
        return result
    return timed


class _TimedModel:
    """A prediction model whose jacobians are timed; everything else is the model's."""

    def __init__(self, model, times: dict) -> None:
        self._model = model
        self.jacobians = _timed(model.jacobians, times, "linearise")

    def __getattr__(self, name):
        return getattr(self._model, name)


def replay(*, controller: str, solver: str, states, hp: int = 24, hc: int = 19,
           capture: list | None = None) -> dict:
    """The states through one MPC, its step split into PARTS and `rest`; times in ms.

    capture: if given, each step's QP (H, f, lower, upper) is appended as copies.
    """
    ctrl = _replay_controller(controller=controller, solver=solver, hp=hp, hc=hc)
    times = dict.fromkeys(PARTS, 0.0)
    # The step's parts are timed by wrapping the objects it calls (private to the controller:
    # this is a measurement, not an interface).
    ctrl._reference.generate = _timed(ctrl._reference.generate, times, "reference")
    ctrl._model = _TimedModel(ctrl._model, times)
    ctrl._qp_builder.propagate = _timed(ctrl._qp_builder.propagate, times, "condense")
    ctrl._qp_builder.assemble = _timed(ctrl._qp_builder.assemble, times, "build")
    # A least-distance backend (DAQP) is handed G and G' f made by stages, and neither Phi,
    # Gamma, H nor f is formed: that build is "build", and "condense" is then zero.
    least_distance = ctrl._qp_builder.least_distance
    if capture is not None:
        def least_distance(*, _least_distance=least_distance, _build=ctrl._qp_builder.build, **arguments):
            # The same QP with H and f for the other backends and cvxpy (not timed: only
            # the QPs of this replay are used).
            before = dict(times)
            qp = _build(**arguments)
            times.update(before)     # its propagate and assemble are timed too: not counted twice
            capture.append((qp.hessian.copy(), qp.gradient.copy(), qp.lower.copy(), qp.upper.copy()))
            return _least_distance(**arguments)
    ctrl._qp_builder.least_distance = _timed(least_distance, times, "build")
    least_distance_backend = getattr(ctrl._backend, "solves_least_distance", False)
    if least_distance_backend:
        ctrl._backend.solve_least_distance = _timed(ctrl._backend.solve_least_distance, times, "solve")
    solve = ctrl._backend.solve
    if capture is not None and not least_distance_backend:
        def solve(hessian, gradient, lower, upper, _solve=solve):
            capture.append((hessian.copy(), gradient.copy(), lower.copy(), upper.copy()))
            return _solve(hessian, gradient, lower, upper)
    ctrl._backend.solve = _timed(solve, times, "solve")
    per_part = {part: [] for part in PARTS}
    whole, rest = [], []
    ts_s = ctrl.config.ts_s
    for k, state in enumerate(states):
        for part in PARTS:
            times[part] = 0.0
        step = ctrl.step(state, time_s=k * ts_s)
        whole.append(step.step_time_s)
        for part in PARTS:
            per_part[part].append(times[part])
        rest.append(step.step_time_s - sum(times.values()))
    result = {f"{part}_median_ms": 1e3 * float(np.median(per_part[part])) for part in PARTS}
    result["rest_median_ms"] = 1e3 * float(np.median(rest))
    result.update({f"step_{key}": value for key, value in _ms(whole).items()})
    result["steps"] = len(states)
    result["fallbacks"] = ctrl.fallback_count
    return result


def whole_step(*, controller: str, solver: str, states, hp: int = 24, hc: int = 19) -> dict:
    """The states through one MPC as replay does, each step timed whole (its own step_time_s)
    with nothing wrapped around the calls inside it: replay's part timers add ~5 % to the step
    (0.0592 against 0.0564 ms, BENCHMARKS.md), so this is the step as the loop runs it; ms."""
    ctrl = _replay_controller(controller=controller, solver=solver, hp=hp, hc=hc)
    ts_s = ctrl.config.ts_s
    whole = [ctrl.step(state, time_s=k * ts_s).step_time_s for k, state in enumerate(states)]
    return {**{f"step_{key}": value for key, value in _ms(whole).items()}, "steps": len(states),
            "fallbacks": ctrl.fallback_count}


def _replay_controller(*, controller: str, solver: str, hp: int, hc: int):
    """The MPC of the bench's scenario on the bicycle plant, reset (its real backend made)."""
    scenario = load_scenario(SCENARIO, overrides=[f"mpc.solver={solver}", f"mpc.hp={hp}", f"mpc.hc={hc}"])
    ctrl = build_world(scenario=scenario, controller=controller, plant="bicycle").controller
    ctrl.reset()
    return ctrl


def step_parts(*, states, repeats: int = 1) -> dict[str, dict]:
    """Each MPC with each backend replayed over the states, `repeats` rounds in turn; each
    figure is its median over the rounds (a round slowed by load elsewhere moves one of them)."""
    rounds = [{f"{controller}/{solver}": replay(controller=controller, solver=solver, states=states)
               for controller in MPC_NAMES for solver in SOLVERS} for _ in range(repeats)]
    print("step parts, the states of one run replayed through each MPC: median ms of the whole step = "
          "reference (the tracked points), linearise (Jacobians), condense (Φ, Γ), build (H, f, bounds; "
          "DAQP's: G, G' f, bounds by stages, no Φ, Γ, H, f), solve (the QP backend), "
          "rest (the rest of the step: the predicted states the recording draws, the "
          "command's limits, bookkeeping)")
    out = {}
    for name, first in rounds[0].items():
        r = {key: float(np.median([round_[name][key] for round_ in rounds])) if isinstance(value, float) else value
             for key, value in first.items()}
        r["repeats"] = repeats
        out[name] = r
        controller, solver = name.split("/")
        print(f"  Hp 24 / Hc 19, {controller} · {solver}: median {r['step_median_ms']:.3f} ms, "
              f"p95 {r['step_p95_ms']:.3f}, p99 {r['step_p99_ms']:.3f} = "
              + ", ".join(f"{part} {r[f'{part}_median_ms']:.3f}" for part in (*PARTS, "rest"))
              + (f" (medians of {repeats} replays)" if repeats > 1 else ""))
    return out


def horizon_sweep(*, states, horizons, repeats: int = 1) -> dict:
    """The dynamic-4ws step over the same states at each Hp (Hc = Hp - 5), `repeats` rounds in
    turn (medians reported, and their range). A shorter horizon measured slower than a longer
    one is said so with what it means (out_of_order): at short horizons the step's fixed costs
    dominate and the difference is within the machine's run-to-run spread."""
    out: dict = {"controller": "dynamic-4ws", "repeats": repeats}
    print(f"horizon sweep, dynamic-4ws over the same {len(states)} states at each Hp (Hc = Hp - 5, at least 1), "
          f"median step ({'one replay each' if repeats == 1 else f'medians of {repeats} replays in turn'}):")
    for solver in SOLVERS:
        # The first replay of a series times slower (caches and allocator still cold); it would
        # land on the shortest horizon and make it look slower than the next. Run and discard one.
        replay(controller="dynamic-4ws", solver=solver, states=states, hp=horizons[0], hc=max(horizons[0] - 5, 1))
        rounds = [[replay(controller="dynamic-4ws", solver=solver, states=states, hp=hp, hc=max(hp - 5, 1))
                   for hp in horizons] for _ in range(repeats)]
        rows = []
        for k, hp in enumerate(horizons):
            medians = [round_[k]["step_median_ms"] for round_ in rounds]
            rows.append({"hp": hp, "hc": max(hp - 5, 1), "step_median_ms": float(np.median(medians)),
                         "step_median_min_ms": min(medians), "step_median_max_ms": max(medians),
                         "step_p95_ms": float(np.median([round_[k]["step_p95_ms"] for round_ in rounds])),
                         "solve_median_ms": float(np.median([round_[k]["solve_median_ms"] for round_ in rounds]))})
        fit = [row for row in rows if row["hp"] >= FIT_HP_MIN]
        exponent = float(np.polyfit(np.log([row["hp"] for row in fit]),
                                    np.log([row["step_median_ms"] for row in fit]), 1)[0])
        out[solver] = rows
        out[f"{solver}_exponent_hp{FIT_HP_MIN}_{max(horizons)}"] = exponent
        disorder = out_of_order(rows)
        out[f"{solver}_out_of_order"] = disorder
        print(f"  {solver}: "
              + ", ".join(f"Hp {row['hp']} {row['step_median_ms']:.3f} ms" for row in rows)
              + f"; step ~ Hp^{exponent:.2f} over Hp {FIT_HP_MIN}-{max(horizons)}")
        if disorder:
            out[f"{solver}_out_of_order_note"] = out_of_order_note(rows, disorder, repeats=repeats)
            print(f"    {out[f'{solver}_out_of_order_note']}")
    return out


def out_of_order(rows: list[dict]) -> list[list[int]]:
    """[shorter Hp, longer Hp] pairs whose shorter horizon was measured slower."""
    return [[a["hp"], b["hp"]] for i, a in enumerate(rows) for b in rows[i + 1:]
            if a["step_median_ms"] > b["step_median_ms"]]


def out_of_order_note(rows: list[dict], disorder: list[list[int]], *, repeats: int) -> str:
    """Why a shorter horizon can time slower: what the sweep measures, and how much a median
    moves on this machine (the spread of the repeated medians; none with one replay)."""
    by_hp = {row["hp"]: row for row in rows}
    short, long_ = disorder[0]
    a, b = by_hp[short], by_hp[long_]
    if repeats > 1:
        spread = (f"its medians over {repeats} replays ranged {a['step_median_min_ms']:.3f}-"
                  f"{a['step_median_max_ms']:.3f} ms")
    else:
        spread = "each measured once (--quick), so a load burst elsewhere moves it"
    more = f" ({len(disorder)} such pairs)" if len(disorder) > 1 else ""
    if repeats > 1 and a["step_median_min_ms"] > b["step_median_max_ms"]:
        # Repeated medians that do not overlap: not noise; say it as measured, without a cause.
        return (f"Hp {short} timed slower than Hp {long_} ({a['step_median_ms']:.3f} > {b['step_median_ms']:.3f} ms)"
                f"{more} in every replay (Hp {short} {a['step_median_min_ms']:.3f}-{a['step_median_max_ms']:.3f} ms, "
                f"Hp {long_} {b['step_median_min_ms']:.3f}-{b['step_median_max_ms']:.3f} ms): on these states the "
                f"shorter horizon costs more; the fit starts at Hp {FIT_HP_MIN}")
    return (f"Hp {short} timed slower than Hp {long_} ({a['step_median_ms']:.3f} > {b['step_median_ms']:.3f} ms)"
            f"{more}: the sweep measures wall-clock step time on the same states, and at short horizons the "
            f"step's fixed costs (reference, bookkeeping) outweigh what Hp adds, so the difference is within "
            f"the run-to-run spread ({spread}); the fit starts at Hp {FIT_HP_MIN} for this reason")


# ---- backends and cvxpy on identical problems ----------------------------------------------


def _solve_all(backend, problems) -> tuple[list[np.ndarray | None], list[float], list[int]]:
    xs, times, iterations = [], [], []
    for h, f, lo, hi in problems:
        start = time.perf_counter()
        solution = backend.solve(h, f, lo, hi)
        times.append(time.perf_counter() - start)
        xs.append(solution.x if solution.ok else None)
        iterations.append(solution.iterations)
    return xs, times, iterations


def _max_difference(xs, ys, *, nu: int) -> tuple[float, float, int]:
    """max |x - y| over the first input and over all of U, and how many pairs were both solved."""
    first, whole, pairs = 0.0, 0.0, 0
    for x, y in zip(xs, ys):
        if x is None or y is None:
            continue
        pairs += 1
        first = max(first, float(np.max(np.abs(x[:nu] - y[:nu]))))
        whole = max(whole, float(np.max(np.abs(x - y))))
    return first, whole, pairs


def _backends_to_compare(a) -> dict:
    """name -> a function making a fresh backend: every installed one, DAQP without its warm
    start (daqp_cold: each QP from the empty active set), to show what the warm start saves,
    and ProxQP with its warm start (proxqp_warm, not its default: mpc.solvers.ProxqpBackend)."""
    installed = installed_solvers()
    makers = {name: (lambda name=name: make_backend(name, a)) for name in installed}
    makers["daqp_cold"] = lambda: DaqpBackend(a, warm_start=False)
    if "proxqp" in installed:
        makers["proxqp_warm"] = lambda: ProxqpBackend(a, warm_start=True)
    return makers


def compare_backends(*, problems, states, hc: int, nu: int, cvxpy_steps: int, repeats: int = 3) -> dict:
    """Every installed backend on the same QPs, in their order (each backend warm-starts from
    its previous QP, as in the loop); `repeats` rounds with the backends in turn, a fresh
    backend each round, so that a burst of load slows one round of several backends. Solve
    median and p95 are medians over the rounds; the answers (the same every round) are
    compared with DAQP's (max_abs_du0_<name>_vs_daqp, max_abs_dU_<name>_vs_daqp). load_average_1min:
    the machine's load when the section started. states: the replayed states whose QPs
    `problems` are (replay's capture), for rcvsim's own step against cvxpy's (_cvxpy_section)."""
    a = constraint_matrix(hc=hc, nu=nu)
    makers = _backends_to_compare(a)
    out: dict = {"problems": len(problems), "controller": "dynamic-4ws", "hp": 24, "hc": hc,
                 "backends": list(makers), "repeats": repeats, "load_average_1min": os.getloadavg()[0]}
    rounds = [{name: _solve_all(make(), problems) for name, make in makers.items()} for _ in range(repeats)]
    answers = {name: rounds[0][name][0] for name in makers}
    for name in makers:
        times = [round_[name][1] for round_ in rounds]
        out[f"{name}_solve_median_ms"] = 1e3 * float(np.median([np.median(t) for t in times]))
        out[f"{name}_solve_p95_ms"] = 1e3 * float(np.median([np.percentile(t, 95) for t in times]))
        out[f"{name}_unsolved"] = sum(x is None for x in answers[name])
        out[f"{name}_iterations_median"] = float(np.median(rounds[0][name][2]))
        if name != "daqp":
            du0, dx, pairs = _max_difference(answers[name], answers["daqp"], nu=nu)
            out.update({f"max_abs_du0_{name}_vs_daqp": du0, f"max_abs_dU_{name}_vs_daqp": dx,
                        f"{name}_pairs_vs_daqp": pairs})
    out["pairs_compared"] = out["osqp_pairs_vs_daqp"]
    print(f"backends on the same {len(problems)} QPs (dynamic-4ws, Hp 24 / Hc {hc}; medians of {repeats} rounds, "
          f"load {out['load_average_1min']:.1f}):")
    for name in makers:
        versus = ("" if name == "daqp" else f", max |du(0)| vs DAQP {out[f'max_abs_du0_{name}_vs_daqp']:.1e}, "
                  f"max |dU| {out[f'max_abs_dU_{name}_vs_daqp']:.1e}")
        print(f"  {name}: solve median {out[f'{name}_solve_median_ms']:.3f} ms, p95 {out[f'{name}_solve_p95_ms']:.3f}"
              f", {out[f'{name}_unsolved']} unsolved, median {out[f'{name}_iterations_median']:.0f} iterations"
              + versus)
    out.update(_cvxpy_section(problems=problems[:cvxpy_steps], states=states[:cvxpy_steps], a=a,
                              daqp=answers["daqp"], nu=nu, repeats=repeats))
    return out


def _cvxpy_section(*, problems, states, a, daqp, nu: int, repeats: int) -> dict:
    """cvxpy on the QPs, compiled once and rebuilt each step (in turn, QP by QP), against rcvsim's
    whole step (dynamic-4ws, DEFAULT_SOLVER) replayed over the states those QPs came from:
    `repeats` rounds of [rcvsim's replay, cvxpy on every QP], each speedup the median of the
    rounds' ratios. Measured in turn, so a change of the machine's load falls on both sides of
    a ratio (rcvsim's step was the step-parts section's, timed a minute before cvxpy, over all
    the states), and on the same QPs. rcvsim's step is timed bare (whole_step), as cvxpy's
    solve is: replay's part timers, which the step-parts section keeps for its breakdown, would
    add ~5 % to the step. That is a correction of the measurement, not a faster step."""
    try:
        import cvxpy as cp  # noqa: PLC0415 - a benchmark extra, not a dependency
    except ImportError:
        print("cvxpy: not installed, section skipped (pip install -e '.[bench]')")
        return {"cvxpy": None}
    qps = _CvxpyQps(cp, np.asarray(a))
    rounds: dict[str, list] = {"rcvsim": [], "compiled": [], "rebuilt": []}
    inaccurate = 0
    for _ in range(repeats):
        rounds["rcvsim"].append(whole_step(controller="dynamic-4ws", solver=DEFAULT_SOLVER,
                                           states=states)["step_median_ms"])
        compiled_t, rebuilt_t, compiled_x, rebuilt_x, not_optimal = qps.round(problems)
        rounds["compiled"].append(1e3 * float(np.median(compiled_t)))
        rounds["rebuilt"].append(1e3 * float(np.median(rebuilt_t)))
        inaccurate += not_optimal
    step_ms, compiled_ms, rebuilt_ms = (float(np.median(rounds[key])) for key in ("rcvsim", "compiled", "rebuilt"))
    du0_c, dx_c, _ = _max_difference(compiled_x, daqp, nu=nu)
    du0_r, dx_r, _ = _max_difference(rebuilt_x, daqp, nu=nu)
    c = {"solver": qps.solver_name, "steps": len(problems), "repeats": repeats, "not_optimal": inaccurate,
         "compiled_once_step_median_ms": compiled_ms, "rebuilt_step_median_ms": rebuilt_ms,
         "max_abs_du0_compiled_vs_daqp": du0_c, "max_abs_du0_rebuilt_vs_daqp": du0_r,
         "max_abs_dU_compiled_vs_daqp": dx_c, "max_abs_dU_rebuilt_vs_daqp": dx_r,
         "rcvsim_step_median_ms": step_ms, "rounds_ms": rounds,
         "speedup_vs_compiled_once": _median_ratio(rounds["compiled"], rounds["rcvsim"]),
         "speedup_vs_rebuilt": _median_ratio(rounds["rebuilt"], rounds["rcvsim"])}
    print(f"cvxpy ({c['solver']}) on {len(problems)} of the same QPs, {repeats} rounds in turn with rcvsim's whole "
          f"step (dynamic-4ws, {DEFAULT_SOLVER}) over the states they came from: compiled once {compiled_ms:.2f} ms a "
          f"step, rebuilt {rebuilt_ms:.2f} ms, rcvsim {step_ms:.3f} ms: {c['speedup_vs_compiled_once']:.0f}x and "
          f"{c['speedup_vs_rebuilt']:.0f}x faster (medians of the rounds' ratios); "
          f"max |du(0)| vs DAQP {du0_c:.1e} / {du0_r:.1e}")
    return {"cvxpy": c}


class _CvxpyQps:
    """The QPs min 1/2 x'Hx + f'x s.t. lower <= A x <= upper through cvxpy, both ways a user writes
    them: compiled once (1/2 x'Hx = 1/2 |C x|^2 with C the Cholesky factor a Parameter, DPP) and
    rebuilt every step (a new Problem, as tutorials do). The same solver both ways, cvxpy's own
    pick for a QP (OSQP); its "may be inaccurate" warnings are counted instead of printed."""

    def __init__(self, cp, a: np.ndarray) -> None:
        self._cp, self._a = cp, a
        m, n = a.shape
        self._x = cp.Variable(n)
        self._factor, self._gradient = cp.Parameter((n, n)), cp.Parameter(n)
        self._lower, self._upper = cp.Parameter(m), cp.Parameter(m)
        cost = 0.5 * cp.sum_squares(self._factor @ self._x) + self._gradient @ self._x
        self._compiled = cp.Problem(cp.Minimize(cost), [a @ self._x >= self._lower, a @ self._x <= self._upper])
        self._solver = cp.OSQP if cp.OSQP in cp.installed_solvers() else None

    @property
    def solver_name(self) -> str:
        return self._compiled.solver_stats.solver_name

    def round(self, problems):
        """(compiled times, rebuilt times, compiled x, rebuilt x, how many not optimal), each QP
        solved compiled, then rebuilt; times in s, x None where cvxpy gave none."""
        cp, a = self._cp, self._a
        compiled_t, rebuilt_t, compiled_x, rebuilt_x, not_optimal = [], [], [], [], 0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for h, f, lo, hi in problems:
                start = time.perf_counter()
                self._factor.value = np.linalg.cholesky(h).T
                self._gradient.value, self._lower.value, self._upper.value = f, lo, hi
                self._compiled.solve(solver=self._solver)
                compiled_t.append(time.perf_counter() - start)
                compiled_x.append(None if self._x.value is None else np.array(self._x.value))
                start = time.perf_counter()
                xr = cp.Variable(a.shape[1])
                rebuilt = cp.Problem(cp.Minimize(0.5 * cp.quad_form(xr, cp.psd_wrap(h)) + f @ xr),
                                     [a @ xr >= lo, a @ xr <= hi])
                rebuilt.solve(solver=self._solver)
                rebuilt_t.append(time.perf_counter() - start)
                rebuilt_x.append(None if xr.value is None else np.array(xr.value))
                not_optimal += (self._compiled.status != cp.OPTIMAL) + (rebuilt.status != cp.OPTIMAL)
        return compiled_t, rebuilt_t, compiled_x, rebuilt_x, not_optimal


def _median_ratio(numerators, denominators) -> float:
    return float(np.median([a / b for a, b in zip(numerators, denominators)]))


# ---- the Gymnasium env ---------------------------------------------------------------------


def env_speed_section(*, measure: Callable[..., dict] | None, plants: tuple[str, ...], repeats: int,
                      steps: int = ENV_STEPS) -> dict:
    """Env steps/s on each plant (measure: rcvsim.gym.measure_env_speed), `repeats` rounds with
    the plants in turn; each plant's figures are the medians over the rounds, with the range."""
    if measure is None:
        print("env: gymnasium not installed, section skipped (pip install -e '.[gym]')")
        return {"skipped": "gymnasium not installed (pip install -e '.[gym]')"}
    rounds = [{plant: measure(plant=plant, steps=steps, seed=0) for plant in plants} for _ in range(repeats)]
    out: dict = {"scenario": rounds[0][plants[0]]["scenario"], "steps": steps, "repeats": repeats}
    for plant in plants:
        runs = [round_[plant] for round_ in rounds]
        rates = [run["steps_per_s"] for run in runs]
        out[plant] = {"steps_per_s": float(np.median(rates)), "steps_per_s_min": min(rates),
                      "steps_per_s_max": max(rates),
                      "cpu_steps_per_s": float(np.median([run["cpu_steps_per_s"] for run in runs])),
                      "episodes": runs[0]["episodes"], "statuses": runs[0]["statuses"],
                      "split_share": {part: float(np.median([run["split_share"][part] for run in runs]))
                                      for part in runs[0]["split_share"]}}
        shares = sorted(out[plant]["split_share"].items(), key=lambda item: -item[1])[:3]
        print(f"Gymnasium env, {out['scenario']} on {plant} ({steps} steps with a proportional policy, resets "
              f"included, median of {repeats}): {out[plant]['steps_per_s']:.0f} steps/s "
              f"[{min(rates):.0f}, {max(rates):.0f}]; largest parts "
              + ", ".join(f"{part} {share:.0%}" for part, share in shares))
    return out


# ---- a whole run from the command line -----------------------------------------------------


def whole_run() -> dict:
    """Wall time of `python -m rcvsim run sturn --plant bicycle` and of its imports alone."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import rcvsim.cli, rcvsim.pipeline.session, rcvsim.review.plots"],
                   check=True, env=env)
    import_s = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = FilePath(tmp) / "run"
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "rcvsim", "run", "sturn", "--plant", "bicycle", "--out",
                        str(run_dir), "--quiet"], check=True, env=env, stdout=subprocess.DEVNULL)
        total_s = time.perf_counter() - start
        loop_s = float(json.loads((run_dir / "metrics.json").read_text())["wall_time_s"])
    out = {"command": "python -m rcvsim run sturn --plant bicycle", "total_wall_s": total_s,
           "imports_s": import_s, "loop_s": loop_s, "setup_and_output_s": total_s - import_s - loop_s}
    print(f"{out['command']}: {total_s:.2f} s wall = imports {import_s:.2f} s + loop {loop_s:.2f} s "
          f"+ set-up and output {out['setup_and_output_s']:.2f} s")
    return out


def sweep_scaling(*, repeats: int) -> dict:
    """An 18-row sweep of whole s-turn runs on the bicycle plant as `python -m rcvsim sweep`,
    --workers 1 and 2 in turn `repeats` times (rcvsim.studies.sweep_scaling): the speed-up of
    the medians, with the machine's load before and after."""
    out = measure_sweep_scaling(runs=SWEEP_ROWS, repeats=repeats)
    for key in ("wall_s", "median_s", "machine_wall_s"):
        out[key] = {str(n): value for n, value in out[key].items()}     # JSON keys
    print(f"sweep of {SWEEP_ROWS} s-turn runs (bicycle), the whole command: --workers 1 {out['median_s']['1']:.2f} s, "
          f"--workers 2 {out['median_s']['2']:.2f} s ({'median of ' + str(repeats) if repeats > 1 else 'once'}): "
          f"{out['speedup']:.2f}x; the machine's own 2 processes vs 1 beside them {out['machine_speedup']:.2f}x; "
          f"load average {out['load_average'][0]:.1f} before, {out['load_average'][1]:.1f} after")
    return out


# ---- a long OpenDRIVE road: import and MuJoCo road build ------------------------------------


def opendrive_import(*, length_km: float = 5.0) -> dict:
    """Seconds to read a length_km OpenDRIVE road (rcvsim.opendrive.examples.long_road) and
    build its lane path, road surface, speed profile and MuJoCo plant with its road (prism
    chain, wheel-surface and visual meshes, compile): what a run costs before its first step
    (issue 14's target: under 10 s for 5 km). Python's imports excluded."""
    from mpc.params import load_vehicle_params
    from rcvsim.loop.world import make_path, make_road, make_speed_profile
    from rcvsim.opendrive.examples import long_road
    from rcvsim.opendrive.write import opendrive_xml
    from rcvsim.plants.registry import make_plant

    params = load_vehicle_params()
    with tempfile.TemporaryDirectory(prefix="rcvsim-odr-") as tmp:
        folder = FilePath(tmp)
        (folder / "long.xodr").write_text(opendrive_xml([long_road(length_km)]))
        (folder / "long.yaml").write_text("path:\n  spacing_m: 0.01\n  opendrive: {file: long.xodr, road: 1}\n"
                                          "speed_mps: 10.0\nspeed_profile: {kind: limit}\n")
        out: dict = {"length_km": length_km}
        start = time.perf_counter()
        scenario = load_scenario(str(folder / "long.yaml"))
        path = make_path(scenario, params)
        out["read_and_lane_path_s"] = time.perf_counter() - start
        mark = time.perf_counter()
        road = make_road(scenario, path)
        make_speed_profile(scenario, path, road, params,
                           ax_rate_max_mps3=scenario.controllers["dynamic-4ws"].ax_rate_max_mps3)
        out["surface_and_speed_profile_s"] = time.perf_counter() - mark
        mark = time.perf_counter()
        plant = make_plant("mujoco", scenario=scenario, road=road, params=params)
        out["mujoco_road_s"] = time.perf_counter() - mark
        plant.close()
        out["total_s"] = time.perf_counter() - start
        out["path_points"] = path.num_points
    print(f"{length_km:g} km OpenDRIVE road ({out['path_points']:,} points): {out['total_s']:.2f} s = read and lane "
          f"path {out['read_and_lane_path_s']:.2f} + surface and speed profile {out['surface_and_speed_profile_s']:.2f}"
          f" + MuJoCo road {out['mujoco_road_s']:.2f} s")
    return out


def run_bench(*, out: FilePath | None, plants: tuple[str, ...] = ("bicycle", "mujoco"),
              quick: bool = False, env_speed: Callable[..., dict] | None = None) -> dict:
    """Every section in order; the JSON (out) has one key a section, times in ms unless _s.
    env_speed: rcvsim.gym.measure_env_speed (None: the env section says why it was skipped)."""
    machine = machine_description()
    print(f"machine: {machine}")
    versions = package_versions(PACKAGES)
    print("versions: " + ", ".join(f"{k} {v or 'missing'}" for k, v in versions.items()))
    started = time.perf_counter()
    with single_threaded_blas():
        results: dict = {"machine": machine, "versions": versions, "quick": quick,
                         "closed_loop": closed_loop_rows(plants=plants, quick=quick)}
        states = recorded_states()
        if quick:
            # Consecutive states (warm starts as in the loop) from the straight into the turn.
            states = states[len(states) // 3: len(states) // 3 + QUICK_STATES]
        parts = step_parts(states=states, repeats=1 if quick else STEP_REPEATS)
        results["step_parts_hp24_hc19"] = parts
        results["horizon_sweep"] = horizon_sweep(states=states[: QUICK_STATES // 2 if quick else len(states) // 2],
                                                 horizons=HORIZONS_QUICK if quick else HORIZONS,
                                                 repeats=1 if quick else STEP_REPEATS)
        problems: list = []
        replay(controller="dynamic-4ws", solver="daqp", states=states, capture=problems)
        results["backends_same_problems"] = compare_backends(problems=problems, states=states, hc=19, nu=3,
                                                             cvxpy_steps=30 if quick else 150)
        results["env_speed"] = env_speed_section(measure=env_speed, plants=plants, repeats=ENV_REPEATS)
    results["whole_run"] = whole_run()
    results["sweep_scaling"] = sweep_scaling(repeats=1 if quick else SWEEP_REPEATS)
    if "mujoco" in plants:
        results["opendrive_import"] = opendrive_import(length_km=5.0)
    results["bench_wall_s"] = time.perf_counter() - started
    results["goals"] = evaluate(results)
    print("goals, each read from this invocation's figures above:")
    print("\n".join(goal_lines(results["goals"])))
    print(f"bench: {results['bench_wall_s']:.1f} s")
    if out is not None:
        command = (f"python -m rcvsim bench --out {out}" + (f" --plant {plants[0]}" if len(plants) == 1 else "")
                   + (" --quick" if quick else ""))
        write_json_atomic(out, {"provenance": provenance(command), **results})
        write_text_atomic(out.with_suffix(".md"), render_markdown(results, command=command))
    return results
