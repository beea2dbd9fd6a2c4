"""The acceptance table of issue 23 (docs/estimation_real_imu.md): the EKF with the real IMU on
the three 3D-road scenarios, from the rows of the real_imu_* sweeps.

Reads each sweep's rows/*.json (scenarios/sweeps/real_imu_<scenario>.yaml, run into
runs/docs/real_imu_<scenario>; a sweep stopped early counts the seeds it finished: a seed is
used only when all its rows are there, so every mean is over the same seeds with and without
the estimator) and writes docs/estimation_real_imu.md.

Per scenario and controller: completion with and without the EKF, the mean max ε of both and
their ratio, the EKF's average NEES over the runs against the 95 % band of the mean of M runs
(chi2(0.025 / 0.975; 6 M) / M, each run's time-averaged NEES one sample: Bar-Shalom's Monte
Carlo test with M = runs), the heading's rms error against the raw GNSS heading's, and each
update kind's average NIS against its band (dof of the kind, M runs).

    python tools/estimation_real_table.py [--runs runs/docs] [--out docs] [--command TEXT]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from rcvsim.estimation.consistency import NEES_DOF, NIS_DOF, nees_band
from rcvsim.studies.sweep.spec import load_sweep_spec
from rcvsim.util.provenance import provenance_line

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("sturn_noisy", "banked_sturn", "downhill_uturn")
CONTROLLERS = ("dynamic-2ws", "dynamic-4ws")


def _mean(values) -> float:
    values = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    return float(np.mean(values)) if len(values) else math.nan


def _fmt(value: float, digits: int = 3) -> str:
    return "–" if not math.isfinite(value) else f"{value:.{digits}g}"


def _rows(sweep_dir: Path, spec_path: Path) -> tuple[list[dict], int]:
    """The finished rows of the seeds that finished whole, and how many seeds the spec has."""
    spec = load_sweep_spec(spec_path)
    per_seed = len(spec.combinations()) // len({dict(c.settings)["seed"] for c in spec.combinations()})
    seeds_total = len(spec.combinations()) // per_seed
    rows = [json.loads(p.read_text()) for p in sorted((sweep_dir / "rows").glob("*.json"))]
    by_seed: dict[int, list[dict]] = {}
    for row in rows:
        by_seed.setdefault(int(row["settings"]["seed"]), []).append(row)
    whole = [r for seed, group in sorted(by_seed.items()) if len(group) == per_seed for r in group]
    return whole, seeds_total


def _metric(row: dict, name: str) -> float:
    value = (row.get("metrics") or {}).get(name)
    return float(value) if isinstance(value, (int, float)) else math.nan


def table(scenario_rows: dict[str, list[dict]]) -> str:
    lines = [
        "| scenario | controller | seeds | completed: none | completed: EKF | mean max ε none [m] "
        "| mean max ε EKF [m] | EKF / none | average NEES | 95 % band (M runs) | within "
        "| ψ rms EKF [rad] | ψ rms raw GNSS [rad] | raw / EKF | raw / EKF, worst run |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for scenario, rows in scenario_rows.items():
        for controller in CONTROLLERS:
            none = [
                r for r in rows if r["settings"]["controller"] == controller and r["settings"]["estimator"] == "none"
            ]
            ekf = [r for r in rows if r["settings"]["controller"] == controller and r["settings"]["estimator"] == "ekf"]
            if not ekf:
                lines.append(f"| {scenario} | {controller} | 0 | – | – | – | – | – | – | – | – | – | – | – | – |")
                continue
            done_none = sum(r["status"] == "completed" for r in none)
            done_ekf = sum(r["status"] == "completed" for r in ekf)
            eps_none = _mean(_metric(r, "max_deviation_m") for r in none)
            eps_ekf = _mean(_metric(r, "max_deviation_m") for r in ekf)
            nees = [v for v in (_metric(r, "nees_mean") for r in ekf) if math.isfinite(v)]
            low, high = nees_band(dof=NEES_DOF, samples=len(nees)) if nees else (math.nan, math.nan)
            average = _mean(nees)
            within = "yes" if low <= average <= high else "no"
            psi_ekf = _mean(_metric(r, "est_rms_error_yaw_rad") for r in ekf)
            psi_raw = _mean(_metric(r, "raw_heading_rms_error_rad") for r in ekf)
            ratios = [v for v in (_metric(r, "heading_error_ratio") for r in ekf) if math.isfinite(v)]
            worst = min(ratios, default=math.nan)
            lines.append(
                f"| {scenario} | {controller} | {len(ekf)} | {done_none}/{len(none)} | {done_ekf}/{len(ekf)} "
                f"| {_fmt(eps_none)} | {_fmt(eps_ekf)} | {_fmt(eps_ekf / eps_none, 2)} | {_fmt(average)} "
                f"| [{_fmt(low)}, {_fmt(high)}] | {within} | {_fmt(psi_ekf, 2)} | {_fmt(psi_raw, 2)} "
                f"| {_fmt(psi_raw / psi_ekf, 2)} | {_fmt(worst, 2)} |"
            )
    return "\n".join(lines)


def nis_table(scenario_rows: dict[str, list[dict]]) -> str:
    kinds = list(NIS_DOF)
    lines = [
        "| scenario | controller | " + " | ".join(f"NIS {k} ({NIS_DOF[k]} dof): mean [band]" for k in kinds) + " |",
        "|---|---|" + "---|" * len(kinds),
    ]
    for scenario, rows in scenario_rows.items():
        for controller in CONTROLLERS:
            ekf = [r for r in rows if r["settings"]["controller"] == controller and r["settings"]["estimator"] == "ekf"]
            if not ekf:
                continue
            cells = []
            for kind in kinds:
                values = [v for v in (_metric(r, f"nis_{kind}_mean") for r in ekf) if math.isfinite(v)]
                if not values:
                    cells.append("–")
                    continue
                low, high = nees_band(dof=NIS_DOF[kind], samples=len(values))
                cells.append(f"{_fmt(_mean(values))} [{_fmt(low)}, {_fmt(high)}]")
            lines.append(f"| {scenario} | {controller} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def error_table(scenario_rows: dict[str, list[dict]]) -> str:
    states = (
        ("x_m", "x [m]"),
        ("y_m", "y [m]"),
        ("yaw_rad", "ψ [rad]"),
        ("vx_mps", "vx [m/s]"),
        ("vy_mps", "vy [m/s]"),
        ("yaw_rate_radps", "r [rad/s]"),
    )
    lines = [
        "| scenario | controller | " + " | ".join(f"{label} rms" for _, label in states) + " | NEES in per-step band |",
        "|---|---|" + "---|" * (len(states) + 1),
    ]
    for scenario, rows in scenario_rows.items():
        for controller in CONTROLLERS:
            ekf = [r for r in rows if r["settings"]["controller"] == controller and r["settings"]["estimator"] == "ekf"]
            if not ekf:
                continue
            cells = [_fmt(_mean(_metric(r, f"est_rms_error_{s}") for r in ekf), 2) for s, _ in states]
            share = _mean(_metric(r, "nees_fraction_in_band") for r in ekf)
            lines.append(f"| {scenario} | {controller} | " + " | ".join(cells) + f" | {100 * share:.0f} % |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, default=ROOT / "runs" / "docs")
    parser.add_argument("--out", type=Path, default=ROOT / "docs")
    parser.add_argument(
        "--command", default="make docs-estimation-real", help="the command named in the document's provenance line"
    )
    args = parser.parse_args()
    scenario_rows = {}
    seeds_note = []
    for scenario in SCENARIOS:
        rows, total = _rows(
            args.runs / f"real_imu_{scenario}", ROOT / "scenarios" / "sweeps" / f"real_imu_{scenario}.yaml"
        )
        scenario_rows[scenario] = rows
        seeds = sorted({int(r["settings"]["seed"]) for r in rows})
        seeds_note.append(
            f"{scenario}: {len(seeds)} of {total} seeds" + (f" ({', '.join(str(s) for s in seeds)})" if seeds else "")
        )
    commit_file = args.runs / "real_imu_COMMIT"
    rows_commit = commit_file.read_text().strip() if commit_file.exists() else "unknown"
    text = [
        "# The EKF with the real IMU on the 3D-road scenarios (issue 23)",
        "",
        provenance_line(args.command),
        "",
        f"MuJoCo, `noise.imu: real`, `mpc.actuator_model: lag`; each MPC with a dynamic model without an estimator "
        f"(the thesis's noise model) and with the EKF. The rows were run from commit {rows_commit}. Seeds "
        f"finished (a sweep stopped early keeps whole seeds only): " + "; ".join(seeds_note) + ". Means over "
        "the seeds; the NEES and NIS bands are those of the mean of M runs' averages.",
        "",
        table(scenario_rows),
        "",
        "Average NIS of each update kind (GNSS position, heading, velocity at each fix; the gyro and the four "
        "wheels every step):",
        "",
        nis_table(scenario_rows),
        "",
        "EKF estimation error per state, mean over the seeds of each run's rms:",
        "",
        error_table(scenario_rows),
        "",
    ]
    (args.out / "estimation_real_imu.md").write_text("\n".join(text))
    print(f"wrote {args.out / 'estimation_real_imu.md'}")


if __name__ == "__main__":
    main()
