"""The acceptance table of issue 15 (docs/estimation_table.md) from the sturn_noisy_ekf sweep.

Reads the sweep's results.csv (scenarios/sweeps/sturn_noisy_ekf.yaml; `make estimation` runs the
sweep and then this), writes docs/estimation_table.md and copies the sweep's summary, results
and figure into docs/studies/sturn_noisy_ekf/.

Per controller: completion with and without the EKF, the mean max ε of both and their ratio,
the EKF's average NEES over the runs against the 95 % band of the mean of M runs
(chi2(0.025 / 0.975; 6 M) / M, each run's time-averaged NEES counting as one sample: Bar-Shalom's
Monte Carlo test with M = runs), and the heading's rms error against the raw GNSS heading's.

    python tools/estimation_table.py [--sweep runs/studies/sturn_noisy_ekf] [--out docs]
"""

from __future__ import annotations

import argparse
import csv
import math
import shutil
from pathlib import Path

import numpy as np

from rcvsim.estimation.consistency import NEES_DOF, nees_band
from rcvsim.util.provenance import provenance_line

ROOT = Path(__file__).resolve().parents[1]

CONTROLLERS = ("kinematic-2ws", "dynamic-2ws", "kinematic-4ws", "dynamic-4ws")
STATES = (
    ("x_m", "x [m]"),
    ("y_m", "y [m]"),
    ("yaw_rad", "ψ [rad]"),
    ("vx_mps", "vx [m/s]"),
    ("vy_mps", "vy [m/s]"),
    ("yaw_rate_radps", "r [rad/s]"),
)
COPIED = ("results.csv", "summary.csv", "summary.md", "max_deviation_m_vs_estimator.png")


def _number(text: str) -> float:
    return float(text) if text not in ("", None) else math.nan


def _rows(results: Path) -> list[dict]:
    with open(results, newline="") as handle:
        return list(csv.DictReader(handle))


def _mean(values) -> float:
    values = np.array([v for v in values if math.isfinite(v)], dtype=float)
    return float(np.mean(values)) if len(values) else math.nan


def _fmt(value: float, digits: int = 3) -> str:
    return "–" if not math.isfinite(value) else f"{value:.{digits}g}"


def table(rows: list[dict]) -> str:
    lines = [
        "| controller | seeds | completed: none | completed: EKF | mean max ε none [m] | mean max ε EKF [m] "
        "| EKF / none | average NEES (EKF) | 95 % band (M runs) | within | ψ rms EKF [rad] | ψ rms raw GNSS [rad] "
        "| raw / EKF | raw / EKF, worst run |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for controller in CONTROLLERS:
        none = [r for r in rows if r["controller"] == controller and r["estimator"] == "none"]
        ekf = [r for r in rows if r["controller"] == controller and r["estimator"] == "ekf"]
        if not none and not ekf:
            continue
        done_none = sum(r["status"] == "completed" for r in none)
        done_ekf = sum(r["status"] == "completed" for r in ekf)
        eps_none = _mean(_number(r["max_deviation_m"]) for r in none)
        eps_ekf = _mean(_number(r["max_deviation_m"]) for r in ekf)
        nees = [_number(r["nees_mean"]) for r in ekf]
        nees = [v for v in nees if math.isfinite(v)]
        low, high = nees_band(dof=NEES_DOF, samples=len(nees)) if nees else (math.nan, math.nan)
        average = _mean(nees)
        within = "yes" if low <= average <= high else "no"
        psi_ekf = _mean(_number(r["est_rms_error_yaw_rad"]) for r in ekf)
        psi_raw = _mean(_number(r["raw_heading_rms_error_rad"]) for r in ekf)
        ratios = [_number(r["heading_error_ratio"]) for r in ekf]
        worst = min((v for v in ratios if math.isfinite(v)), default=math.nan)
        lines.append(
            f"| {controller} | {len(ekf)} | {done_none}/{len(none)} | {done_ekf}/{len(ekf)} "
            f"| {_fmt(eps_none)} | {_fmt(eps_ekf)} | {_fmt(eps_ekf / eps_none, 2)} | {_fmt(average)} "
            f"| [{_fmt(low)}, {_fmt(high)}] | {within} | {_fmt(psi_ekf, 2)} | {_fmt(psi_raw, 2)} "
            f"| {_fmt(psi_raw / psi_ekf, 2)} | {_fmt(worst, 2)} |"
        )
    return "\n".join(lines)


def error_table(rows: list[dict]) -> str:
    lines = [
        "| controller | " + " | ".join(f"{label} rms / max" for _, label in STATES) + " | NEES in per-step band |",
        "|---|" + "---|" * (len(STATES) + 1),
    ]
    for controller in CONTROLLERS:
        ekf = [r for r in rows if r["controller"] == controller and r["estimator"] == "ekf"]
        if not ekf:
            continue
        cells = []
        for state, _ in STATES:
            rms = _mean(_number(r[f"est_rms_error_{state}"]) for r in ekf)
            peak = _mean(_number(r[f"est_max_error_{state}"]) for r in ekf)
            cells.append(f"{_fmt(rms, 2)} / {_fmt(peak, 2)}")
        share = _mean(_number(r["nees_fraction_in_band"]) for r in ekf)
        lines.append(f"| {controller} | " + " | ".join(cells) + f" | {100 * share:.0f} % |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", type=Path, default=ROOT / "runs" / "studies" / "sturn_noisy_ekf")
    parser.add_argument("--out", type=Path, default=ROOT / "docs")
    args = parser.parse_args()
    rows = _rows(args.sweep / "results.csv")
    seeds = sorted({int(r["seed"]) for r in rows})
    text = [
        "# The EKF against the raw measurements on the noisy s-turn",
        "",
        provenance_line("make estimation"),
        "",
        f"sturn_noisy on MuJoCo, seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}), each MPC without an "
        f"estimator and with the EKF ({len(rows)} runs). Means over the seeds; the NEES band is that of "
        f"the mean of M = {len(seeds)} runs' average NEES ({NEES_DOF} dof).",
        "",
        table(rows),
        "",
        "EKF estimation error per state, mean over the seeds of each run's rms and max "
        "(the whole run, off-road departures included):",
        "",
        error_table(rows),
        "",
    ]
    (args.out / "estimation_table.md").write_text("\n".join(text))
    study = args.out / "studies" / "sturn_noisy_ekf"
    study.mkdir(parents=True, exist_ok=True)
    for name in COPIED:
        if (args.sweep / name).exists():
            shutil.copyfile(args.sweep / name, study / name)
    print(f"wrote {args.out / 'estimation_table.md'} and {study}/")


if __name__ == "__main__":
    main()
