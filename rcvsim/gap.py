"""`python -m rcvsim gap SCENARIO`: what each change does to the model-plant gap.

One scenario runs with each of its MPC tunings on both plants (the thesis's bicycle model and
the MuJoCo car) and with each prediction variant, every run through rcvsim.session.simulate
(the same path as `run`). The report says, per run, the maximum and rms deviation ε, the
maximum true lateral acceleration, the steering activity (rms rate of the commanded δf and δr)
and the status, and then what each change does: the plant (bicycle → mujoco) with the same
prediction, and each variant against the plain prediction on the same plant.

Prediction variants (VARIANTS) are scenario overrides, so a new one is one more entry:

* "plain": the thesis's models (mpc.actuator_model none);
* "lag": mpc.actuator_model lag, the steering servo and tyre relaxation predicted
  (mpc.lag_model for the dynamic MPCs; mpc.kinematic_lag, the servo and a first-order yaw-rate
  response, for the kinematic ones).

Delay compensation (mpc.delay_compensation, issue 9, another branch) is not in this code; once
it is, it is one more VARIANTS entry with its overrides (and the dead time it compensates),
and nothing else here changes.

Files in --out: gap.json (rows and effects), gap.md (the two tables), gap.png (the figure).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path as FilePath
from typing import Callable, Sequence

import numpy as np

from rcvsim.files import jsonable, write_json_atomic, write_text_atomic
from rcvsim.scenario import CONTROLLER_NAMES, PLANT_NAMES, Scenario, load_scenario
from rcvsim.session import simulate
from rcvsim.trace import Trace


@dataclasses.dataclass(frozen=True)
class Variant:
    """A prediction variant: the scenario overrides that make it (every MPC runs each)."""

    name: str
    overrides: tuple[str, ...]
    description: str


VARIANTS = (
    Variant("plain", ("mpc.actuator_model=none",), "the thesis's prediction models"),
    Variant("lag", ("mpc.actuator_model=lag",), "steering servo lag and tyre relaxation predicted"),
)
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


def run_gap(*, scenario_name: str, out_dir: FilePath, overrides: Sequence[str] = (),
            controllers: Sequence[str] = (), log: Callable[[str], None] = lambda text: None) -> dict:
    """Run every (controller, plant, variant) cell, write gap.json, gap.md, gap.png; return the
    report {"scenario", "rows", "effects"}. out_dir must exist."""
    base = load_scenario(scenario_name, overrides=overrides)
    names = _controllers(base, controllers)
    # Validate every variant's scenario before the first run.
    scenarios = {v.name: load_scenario(scenario_name, overrides=[*overrides, *v.overrides]) for v in VARIANTS}
    rows = []
    for controller in names:
        for plant in PLANT_NAMES:
            for variant in VARIANTS:
                scenario = scenarios[variant.name]
                result = simulate(scenario=scenario, controller=controller, plant=plant)
                m = result.metrics
                front, rear = steering_activity(result.trace, ts_s=scenario.controller_config(controller).ts_s,
                                                four_wheel_steering=controller.endswith("4ws"))
                row = {"controller": controller, "plant": plant, "variant": variant.name,
                       "status": m["status"], "status_reason": m["status_reason"],
                       "max_deviation_m": m["max_deviation_m"], "rms_deviation_m": m["rms_deviation_m"],
                       "max_deviation_after_capture_m": m["max_deviation_after_capture_m"],
                       "max_abs_ay_mps2": m["max_abs_ay_mps2"], "rms_steer_rate_front_radps": front,
                       "rms_steer_rate_rear_radps": rear, "simulated_time_s": m["simulated_time_s"]}
                rows.append(row)
                log(f"{controller} · {plant} · {variant.name}: {_describe(row)}")
    report = {"scenario": base.name, "overrides": list(overrides),
              "variants": {v.name: {"overrides": list(v.overrides), "description": v.description}
                           for v in VARIANTS},
              "rows": [jsonable(r) for r in rows], "effects": [jsonable(e) for e in effects(rows)]}
    write_json_atomic(out_dir / "gap.json", report)
    write_text_atomic(out_dir / "gap.md", render_markdown(report))
    write_gap_figure(rows, out_dir / "gap.png", title=f"{base.name}: model-plant gap")
    return report


def effects(rows: Sequence[dict]) -> list[dict]:
    """Pairs of rows that differ in one change, before → after: the plant (bicycle → mujoco,
    same variant) and each variant against "plain" on the same plant."""
    index = {(r["controller"], r["plant"], r["variant"]): r for r in rows}
    out = []
    for (controller, plant, variant), after in index.items():
        pairs = []
        if plant == "mujoco" and (controller, "bicycle", variant) in index:
            pairs.append((f"plant bicycle → mujoco ({variant})", index[(controller, "bicycle", variant)]))
        if variant != "plain" and (controller, plant, "plain") in index:
            pairs.append((f"prediction plain → {variant} ({plant})", index[(controller, plant, "plain")]))
        for change, before in pairs:
            effect = {"controller": controller, "change": change,
                      "status": [before["status"], after["status"]]}
            for key in _METRICS:
                effect[key] = [before[key], after[key]]
            out.append(effect)
    return out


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
    lines = [f"# Model-plant gap: {report['scenario']}", "",
             "Generated by `python -m rcvsim gap`. ay is the true lateral acceleration; steering activity "
             "is the rms rate of the commanded steering angle; ε after capture ignores a start offset "
             "(rcvsim.metrics); – means not applicable (2WS rear) or never captured. Prediction variants: "
             + "; ".join(f"**{name}**: {v['description']} (`{' '.join(v['overrides'])}`)"
                         for name, v in report["variants"].items()) + ".", "",
             "| controller | plant | prediction | status | max ε [m] | rms ε [m] | max ε after capture [m] | "
             "max \\|ay\\| [m/s²] | rms δ̇f [rad/s] | rms δ̇r [rad/s] |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in report["rows"]:
        lines.append(f"| {r['controller']} | {r['plant']} | {r['variant']} | {r['status']} | "
                     f"{_fmt(r['max_deviation_m'])} | {_fmt(r['rms_deviation_m'])} | {_fmt(r['max_deviation_after_capture_m'])} | "
                     f"{_fmt(r['max_abs_ay_mps2'], 2)} | "
                     f"{_fmt(r['rms_steer_rate_front_radps'], 4)} | {_fmt(r['rms_steer_rate_rear_radps'], 4)} |")
    lines += ["", "## What each change does", "", "Before → after.", "",
              "| controller | change | status | max ε [m] | max ε after capture [m] | max \\|ay\\| [m/s²] | "
              "rms δ̇f [rad/s] |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    for e in report["effects"]:
        lines.append(f"| {e['controller']} | {e['change']} | {e['status'][0]} → {e['status'][1]} | "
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

