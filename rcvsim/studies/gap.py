"""`python -m rcvsim gap SCENARIO`: what each change does to the model-plant gap.

One scenario runs with each of its MPC tunings on both plants (the thesis's bicycle model and
the MuJoCo car) and with each prediction variant, every run through rcvsim.pipeline.session.simulate
(the same path as `run`). The report says, per run, the maximum and rms deviation ε, the
maximum true lateral acceleration and its friction verdict, the steering activity (rms rate of
the commanded δf and δr), how much of the path the run covered and the status, and then what
each change does: the plant (bicycle → mujoco) with the same prediction, and each variant
against the plain prediction on the same plant.

What the report claims and what it does not:

* the path's friction verdict: what the path asks of the tyres at the scenario's speed (max
  v² |κ|, and with a speed profile what the profile asks) against μg. A path beyond friction
  cannot be followed by any controller on the MuJoCo car (its tyres saturate) while the
  bicycle plant's linear tyres follow it anyway: there, a bicycle → MuJoCo difference is the
  friction limit, and nothing of it is attributed to the model;
* each run's friction verdict: its max |ay| against μg (within, at the limit from
  AT_LIMIT_SHARE of it, beyond: only tyres without a friction limit give that);
* an effect is a difference only between runs that cover the same path (their covered
  lengths within SAME_PATH_M of each other); other pairs are listed as not comparable, with
  the lengths, and no numbers.

Prediction variants (VARIANTS) are scenario overrides, so a new one is one more entry:

* "plain": the thesis's models (mpc.actuator_model none);
* "lag": mpc.actuator_model lag, the steering servo and tyre relaxation predicted
  (mpc.lag_model for the dynamic MPCs; mpc.kinematic_lag, the servo and a first-order yaw-rate
  response, for the kinematic ones);
* "predict" and "lag+predict": mpc.delay_compensation predict (the measured state predicted
  through the scenario's sensor latency and actuation dead time, mpc.delay), without and with
  the lag model; only run when the scenario has a delay (e.g. --set noise.latency_s=0.1 --set
  noise.actuation_delay_s=0.05), since without one they are "plain" and "lag".

Files in --out: gap.json (rows and effects), gap.md (a reading of the tables, then the two
tables), gap.png (the figure).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path as FilePath

import numpy as np

from rcvsim.inputs.scenario import CONTROLLER_NAMES, PLANT_NAMES, Scenario, load_scenario
from rcvsim.loop.trace import Trace
from rcvsim.pipeline.session import simulate
from rcvsim.util.files import jsonable, write_json_atomic, write_text_atomic


@dataclasses.dataclass(frozen=True)
class Variant:
    """A prediction variant: the scenario overrides that make it (every MPC runs each)."""

    name: str
    overrides: tuple[str, ...]
    description: str
    # Only run where the scenario has a sensor latency or actuation dead time to compensate.
    needs_delay: bool = False


VARIANTS = (
    Variant("plain", ("mpc.actuator_model=none",), "the thesis's prediction models"),
    Variant("lag", ("mpc.actuator_model=lag",), "steering servo lag and tyre relaxation predicted"),
    Variant("predict", ("mpc.actuator_model=none", "mpc.delay_compensation=predict"),
            "the state predicted through the latency and dead time", needs_delay=True),
    Variant("lag+predict", ("mpc.actuator_model=lag", "mpc.delay_compensation=predict"),
            "lag model and the state predicted through the delays", needs_delay=True),
)
# A run whose max |ay| reaches this share of mu g is at the friction limit (the Magic Formula's
# peak is at mu g; a car past ~90 % of it is sliding in the turn).
AT_LIMIT_SHARE = 0.9
# Two runs cover the same path when their covered lengths differ by no more than this [m]
# (the runner ends a completed run within END_TOLERANCE_M of the end, 0.5 m).
SAME_PATH_M = 1.0
_METRICS = ("max_deviation_m", "rms_deviation_m", "max_deviation_after_capture_m", "max_abs_ay_mps2",
            "rms_steer_rate_front_radps", "rms_steer_rate_rear_radps")


def steering_activity(trace: Trace, *, ts_s: float, four_wheel_steering: bool) -> tuple[float, float | None]:
    """rms rate [rad/s] of the commanded front and rear steering (rear None for 2WS); NaN for a
    trace shorter than two steps."""
    rates = []
    for column in ("cmd_steer_front_rad", "cmd_steer_rear_rad"):
        steer = trace.column(column)
        rates.append(float(np.sqrt(np.mean((np.diff(steer) / ts_s) ** 2))) if len(steer) > 1 else math.nan)
    return rates[0], (rates[1] if four_wheel_steering else None)


def _controllers(scenario: Scenario, requested: Sequence[str]) -> list[str]:
    names = list(requested) or [n for n in CONTROLLER_NAMES if n in scenario.controllers]
    for name in names:
        scenario.controller_config(name)    # a ScenarioError naming the missing tuning
    return names


def has_delay(scenario: Scenario) -> bool:
    """Whether the scenario has a sensor latency or actuation dead time (to compensate)."""
    return scenario.noise.actuation_delay_s > 0.0 or any(v > 0.0 for v in scenario.noise.latency_s.values())


def path_verdict(metrics: dict, *, speed_mps: float) -> dict:
    """The path's friction verdict from a run's friction budget (rcvsim.pipeline.session.friction_budget):
    what the path asks at the speed the runs use (the profile's where there is one)."""
    profiled = (metrics.get("speed_profile", "constant") != "constant"
                and "profile_required_lateral_accel_mps2" in metrics)
    required = metrics["profile_required_lateral_accel_mps2"] if profiled else metrics["required_lateral_accel_mps2"]
    available = metrics["friction_limit_mps2"]
    return {"speed_mps": speed_mps, "speed_profile": profiled,
            "required_lateral_accel_mps2": required,
            "required_at_top_speed_mps2": metrics["required_lateral_accel_mps2"],
            "friction_limit_mps2": available, "beyond_friction": bool(required > available)}


def run_friction_verdict(max_abs_ay_mps2: float, *, friction_limit_mps2: float) -> str:
    """"within", "at the limit" (from AT_LIMIT_SHARE of mu g) or "beyond" (over mu g: tyres
    without a friction limit, the bicycle plant's linear ones)."""
    if not math.isfinite(max_abs_ay_mps2):
        return "n/a"
    share = max_abs_ay_mps2 / friction_limit_mps2
    return "beyond" if share > 1.0 else "at the limit" if share >= AT_LIMIT_SHARE else "within"


def run_gap(*, scenario_name: str, out_dir: FilePath, overrides: Sequence[str] = (),
            controllers: Sequence[str] = (), log: Callable[[str], None] = lambda text: None) -> dict:
    """Run every (controller, plant, variant) cell, write gap.json, gap.md, gap.png; return the
    report {"scenario", "path", "rows", "effects", "reading"}. out_dir must exist."""
    base = load_scenario(scenario_name, overrides=overrides)
    names = _controllers(base, controllers)
    variants = [v for v in VARIANTS if has_delay(base) or not v.needs_delay]
    # Validate every variant's scenario before the first run.
    scenarios = {v.name: load_scenario(scenario_name, overrides=[*overrides, *v.overrides]) for v in variants}
    rows, path = [], None
    for controller in names:
        for plant in PLANT_NAMES:
            for variant in variants:
                scenario = scenarios[variant.name]
                result = simulate(scenario=scenario, controller=controller, plant=plant)
                m = result.metrics
                if path is None:
                    path = path_verdict(m, speed_mps=scenario.speed_mps)
                front, rear = steering_activity(result.trace, ts_s=scenario.controller_config(controller).ts_s,
                                                four_wheel_steering=controller.endswith("4ws"))
                covered = result.trace.column("path_s_m")
                row = {"controller": controller, "plant": plant, "variant": variant.name,
                       "status": m["status"], "status_reason": m["status_reason"],
                       "max_deviation_m": m["max_deviation_m"], "rms_deviation_m": m["rms_deviation_m"],
                       "max_deviation_after_capture_m": m["max_deviation_after_capture_m"],
                       "max_abs_ay_mps2": m["max_abs_ay_mps2"],
                       "friction": run_friction_verdict(m["max_abs_ay_mps2"],
                                                        friction_limit_mps2=m["friction_limit_mps2"]),
                       "rms_steer_rate_front_radps": front,
                       "rms_steer_rate_rear_radps": rear, "simulated_time_s": m["simulated_time_s"],
                       "path_covered_m": float(np.max(covered)) if len(covered) else 0.0}
                rows.append(row)
                log(f"{controller} · {plant} · {variant.name}: {_describe(row)}")
    effect_rows = effects(rows, path_beyond_friction=bool(path and path["beyond_friction"]))
    report = {"scenario": base.name, "overrides": list(overrides), "path": path,
              "variants": {v.name: {"overrides": list(v.overrides), "description": v.description}
                           for v in variants},
              "skipped_variants": [v.name for v in VARIANTS if v not in variants],
              "rows": [jsonable(r) for r in rows], "effects": [jsonable(e) for e in effect_rows]}
    report["reading"] = reading(report)
    write_json_atomic(out_dir / "gap.json", report)
    write_text_atomic(out_dir / "gap.md", render_markdown(report))
    write_gap_figure(rows, out_dir / "gap.png", title=f"{base.name}: model-plant gap")
    return report


def effects(rows: Sequence[dict], *, path_beyond_friction: bool = False) -> list[dict]:
    """Pairs of rows that differ in one change, before → after: the plant (bicycle → mujoco,
    same variant) and each variant against "plain" on the same plant.

    Each says what it is attributed to ("attribution"): "model-plant gap" (a plant change),
    "prediction" (a variant), "friction" (a plant change, or a change on the MuJoCo car, on a
    path beyond friction: the limit, not the model) or "not comparable". "comparable" is False
    where the runs cover different lengths of the path; the metrics are then None.
    """
    index = {(r["controller"], r["plant"], r["variant"]): r for r in rows}
    out = []
    for (controller, plant, variant), after in index.items():
        pairs = []
        if plant == "mujoco" and (controller, "bicycle", variant) in index:
            pairs.append((f"plant bicycle → mujoco ({variant})", index[(controller, "bicycle", variant)], "plant"))
        if variant != "plain" and (controller, plant, "plain") in index:
            pairs.append((f"prediction plain → {variant} ({plant})", index[(controller, plant, "plain")],
                          "prediction"))
        for change, before, kind in pairs:
            covered = [before.get("path_covered_m"), after.get("path_covered_m")]
            comparable = None in covered or abs(covered[0] - covered[1]) <= SAME_PATH_M
            if path_beyond_friction and (kind == "plant" or plant == "mujoco"):
                attribution = "friction"
            elif not comparable:
                attribution = "not comparable"
            else:
                attribution = "model-plant gap" if kind == "plant" else "prediction"
            effect = {"controller": controller, "change": change, "attribution": attribution,
                      "comparable": comparable,
                      "status": [before["status"], after["status"]], "path_covered_m": covered}
            for key in _METRICS:
                effect[key] = [before[key], after[key]] if comparable else None
            out.append(effect)
    return out


def reading(report: dict) -> str:
    """One paragraph: what the tables say, and what they do not."""
    path, rows, effect_rows = report["path"], report["rows"], report["effects"]
    parts = []
    if path is not None:
        speed = "its speed profile" if path["speed_profile"] else f"{path['speed_mps']:.4g} m/s"
        share = path["required_lateral_accel_mps2"] / path["friction_limit_mps2"]
        if path["beyond_friction"]:
            parts.append(f"At {speed} the path needs {path['required_lateral_accel_mps2']:.2f} m/s² of lateral "
                         f"acceleration and μg is {path['friction_limit_mps2']:.2f} m/s²: the path is beyond "
                         f"friction ({share:.0%} of μg). No controller can follow it on the MuJoCo car, whose "
                         f"tyres saturate, while the bicycle plant's linear tyres follow it anyway; so the "
                         f"bicycle → MuJoCo differences here are the friction limit, and nothing is attributed "
                         f"to the model.")
        else:
            parts.append(f"At {speed} the path needs {path['required_lateral_accel_mps2']:.2f} m/s² of lateral "
                         f"acceleration, {share:.0%} of μg ({path['friction_limit_mps2']:.2f} m/s²): within "
                         f"friction, so a bicycle → MuJoCo difference is the model-plant gap.")
    done = sum(r["status"] == "completed" for r in rows)
    parts.append(f"{done} of {len(rows)} runs complete.")
    limited = [r for r in rows if r["friction"] in ("at the limit", "beyond")]
    if limited:
        parts.append(f"{len(limited)} run(s) reach the friction limit or beyond it "
                     f"({', '.join(sorted({r['plant'] + ': ' + r['friction'] for r in limited}))}).")
    gaps = [e for e in effect_rows if e["attribution"] == "model-plant gap"]
    if gaps:
        worst = max(gaps, key=lambda e: e["max_deviation_m"][1] - e["max_deviation_m"][0])
        parts.append(f"The largest model-plant gap in max ε is {worst['controller']}'s {worst['change']}: "
                     f"{_fmt(worst['max_deviation_m'][0])} → {_fmt(worst['max_deviation_m'][1])} m.")
    predictions = [e for e in effect_rows if e["attribution"] == "prediction" and e["change"].endswith("(mujoco)")]
    if predictions:
        best = min(predictions, key=lambda e: e["max_deviation_m"][1] - e["max_deviation_m"][0])
        parts.append(f"On the MuJoCo car the largest gain of a prediction variant is {best['controller']}'s "
                     f"{best['change']}: max ε {_fmt(best['max_deviation_m'][0])} → "
                     f"{_fmt(best['max_deviation_m'][1])} m.")
    apart = [e for e in effect_rows if not e["comparable"]]
    if apart:
        parts.append(f"{len(apart)} pair(s) are not compared: their runs cover different lengths of the path "
                     f"(one left the road or stopped).")
    if report.get("skipped_variants"):
        parts.append(f"Not run: {', '.join(report['skipped_variants'])} (the scenario has no latency or dead "
                     f"time to compensate; give noise.latency_s / noise.actuation_delay_s).")
    return " ".join(parts)


def _fmt(value, digits: int = 3) -> str:
    if value is None:
        return "–"
    if isinstance(value, float) and not math.isfinite(value):
        return "n/a"
    return f"{value:.{digits}f}"


def _describe(row: dict) -> str:
    return (f"{row['status']}, ε max {_fmt(row['max_deviation_m'])} m, max |ay| "
            f"{_fmt(row['max_abs_ay_mps2'], 2)} m/s², rms δ̇f {_fmt(row['rms_steer_rate_front_radps'], 4)} rad/s")


def render_markdown(report: dict) -> str:
    lines = [f"# Model-plant gap: {report['scenario']}", "", report.get("reading", ""), "",
             "Generated by `python -m rcvsim gap`. ay is the true lateral acceleration; steering activity "
             "is the rms rate of the commanded steering angle; ε after capture ignores a start offset "
             "(rcvsim.loop.metrics); – means not applicable (2WS rear) or never captured. Prediction variants: "
             + "; ".join(f"**{name}**: {v['description']} (`{' '.join(v['overrides'])}`)"
                         for name, v in report["variants"].items()) + ".", "",
             "| controller | plant | prediction | status | path covered [m] | max ε [m] | rms ε [m] | "
             "max ε after capture [m] | max \\|ay\\| [m/s²] | friction | rms δ̇f [rad/s] | rms δ̇r [rad/s] |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in report["rows"]:
        lines.append(f"| {r['controller']} | {r['plant']} | {r['variant']} | {r['status']} | "
                     f"{_fmt(r['path_covered_m'], 1)} | "
                     f"{_fmt(r['max_deviation_m'])} | {_fmt(r['rms_deviation_m'])} | "
                     f"{_fmt(r['max_deviation_after_capture_m'])} | "
                     f"{_fmt(r['max_abs_ay_mps2'], 2)} | {r['friction']} | "
                     f"{_fmt(r['rms_steer_rate_front_radps'], 4)} | {_fmt(r['rms_steer_rate_rear_radps'], 4)} |")
    lines += ["", "## What each change does", "",
              "Before → after, between runs that cover the same path; attributed to the model-plant gap, the "
              "prediction, or friction (a path beyond μg: no controller follows it on the MuJoCo car).", "",
              "| controller | change | attributed to | status | max ε [m] | max ε after capture [m] | "
              "max \\|ay\\| [m/s²] | rms δ̇f [rad/s] |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for e in report["effects"]:
        if e["max_deviation_m"] is None:
            because = "friction; " if e["attribution"] == "friction" else ""
            lines.append(f"| {e['controller']} | {e['change']} | {because}not comparable: the runs cover "
                         f"{_fmt(e['path_covered_m'][0], 1)} m and {_fmt(e['path_covered_m'][1], 1)} m of the path | "
                         f"{e['status'][0]} → {e['status'][1]} | | | | |")
            continue
        lines.append(f"| {e['controller']} | {e['change']} | {e['attribution']} | "
                     f"{e['status'][0]} → {e['status'][1]} | "
                     f"{_fmt(e['max_deviation_m'][0])} → {_fmt(e['max_deviation_m'][1])} | "
                     f"{_fmt(e['max_deviation_after_capture_m'][0])} → {_fmt(e['max_deviation_after_capture_m'][1])} | "
                     f"{_fmt(e['max_abs_ay_mps2'][0], 2)} → {_fmt(e['max_abs_ay_mps2'][1], 2)} | "
                     f"{_fmt(e['rms_steer_rate_front_radps'][0], 4)} → {_fmt(e['rms_steer_rate_front_radps'][1], 4)} |")
    return "\n".join(lines) + "\n"


def write_gap_figure(rows: Sequence[dict], path: FilePath, *, title: str) -> FilePath:
    """Three panels (max ε, max |ay|, rms δ̇f), one group of bars per controller, one bar per
    plant and variant (log scale: ε spans mm to metres); a run that did not complete is hatched
    and labelled with its status."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    series = list(dict.fromkeys((r["plant"], r["variant"]) for r in rows))
    index = {(r["controller"], r["plant"], r["variant"]): r for r in rows}
    panels = (("max_deviation_m", "max ε [m]"), ("max_abs_ay_mps2", "max |ay| [m/s²]"),
              ("rms_steer_rate_front_radps", "rms δ̇f [rad/s]"))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 4.2))
    width = 0.8 / max(len(series), 1)
    for ax, (key, label) in zip(axes, panels):
        for j, (plant, variant) in enumerate(series):
            for i, controller in enumerate(controllers):
                row = index.get((controller, plant, variant))
                value = None if row is None else row[key]
                if value is None or not math.isfinite(value) or value <= 0.0:
                    continue
                x = i - 0.4 + (j + 0.5) * width
                failed = row["status"] != "completed"
                ax.bar(x, value, width, color=f"C{j}", hatch="//" if failed else None,
                       edgecolor="black" if failed else None)
                if failed:
                    ax.text(x, value, row["status"], rotation=90, ha="center", va="bottom", fontsize=6)
        ax.set_yscale("log")
        ax.set_xticks(range(len(controllers)), controllers, rotation=20, fontsize=8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, axis="y")
    handles = [Patch(color=f"C{j}", label=f"{plant} · {variant}") for j, (plant, variant) in enumerate(series)]
    handles.append(Patch(facecolor="white", edgecolor="black", hatch="//", label="did not complete"))
    fig.suptitle(title, y=0.98, fontsize=10)
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.93), ncol=len(handles), fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.86))
    tmp = path.with_name(f".{path.name}.tmp.png")
    try:
        fig.savefig(tmp, dpi=100)
    finally:
        plt.close(fig)
    tmp.replace(path)
    return path

