"""The identification's report: report.md (parameters with uncertainty, errors on fitted and
held-out data, the yaw-roll fit's where the traces have roll) and heldout.png (measured against
predicted on the held-out traces)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path as FilePath

import numpy as np

from rcvsim.studies.identify.fit import FIT_NAMES, FIT_SPEED_MIN_MPS, LATERAL_NAMES, predicted
from rcvsim.studies.identify.records import Record
from rcvsim.studies.identify.yaw_roll import ROLL_NAMES, physical_roll
from rcvsim.util.files import write_text_atomic

_UNITS = {"vy_mps": "m/s", "yaw_rate_radps": "rad/s", "ay_mps2": "m/s²", "roll_rad": "rad",
          "roll_rate_radps": "rad/s"}


def write_report(out_dir: FilePath, *, summary: dict, fit_records: Sequence[Record],
                 check_records: Sequence[Record], command: str, provenance: str) -> None:
    lateral, resistance, params = summary["lateral"], summary["resistance"], summary["params"]
    discretisation = "the MPC's own discrete model" if lateral.refine == 1 else "the continuous model"
    lines = ["# Identified vehicle model", "", provenance, "",
             f"Command: `{command}`. Model file: model.yaml (docs/identify.md). Mass held at "
             f"{params.mass_kg:g} kg (not identifiable from lateral data).", "",
             f"Simulated with {lateral.refine} Euler sub-step(s) per MPC sub-step (`--refine`: {discretisation}).",
             f"Fitted on: {', '.join(r.name for r in fit_records)}.",
             f"Held out: {', '.join(r.name for r in check_records) or 'none'}.", "",
             "| parameter | identified | ± 1 σ | parameter file |", "| --- | --- | --- | --- |"]
    file_values = {"cornering_stiffness_front_npr": params.cornering_stiffness_front_npr,
                   "cornering_stiffness_rear_npr": params.cornering_stiffness_rear_npr,
                   "yaw_inertia_kgm2": params.yaw_inertia_kgm2,
                   "rolling_resistance_coeff": params.rolling_resistance_coeff,
                   "drag_coefficient": params.drag_coefficient}
    for name in LATERAL_NAMES:
        lines.append(f"| {name} | {lateral.values[name]:.5g} | {lateral.std[name]:.2g} | "
                     f"{file_values.get(name, 0.0):.5g} |")
    if resistance is not None:
        for name, value in resistance.values.items():
            lines.append(f"| {name} | {value:.4g} | {resistance.std[name]:.2g} | {file_values[name]:.4g} |")
    else:
        lines.append("| rolling_resistance_coeff, drag_coefficient | not fitted (no commanded ax or no speed "
                     "variation) | | |")
    quasi = summary.get("quasi_steady")
    if quasi is not None:
        lines += ["", f"Stage 1, the slow manoeuvres alone ({', '.join(summary['quasi_steady_names'])}: "
                  "near steady state): the stiffnesses as steady-state quantities. The model's Cf, Cr are "
                  "these; stage 2 fitted the rest on every fitted manoeuvre with them held.", "",
                  "| parameter | quasi-steady fit | ± 1 σ |", "| --- | --- | --- |"]
        for name in LATERAL_NAMES[:3]:
            lines.append(f"| {name} | {quasi.values[name]:.5g} | {quasi.std[name]:.2g} |")
    if lateral.rear_tied:
        lines += ["", "The rear axle was not steered: its lag and dead time are held equal to the front's."]
    lines += ["", "σ: from the Jacobian at the optimum scaled by the residual variance; the residuals are "
              "correlated in time, so it is a lower bound.", "",
              "| rms error | fitted data | held out | held out, parameter file's model |", "| --- | --- | --- | --- |"]
    for name in ("vy_mps", "yaw_rate_radps", "ay_mps2"):
        if name in lateral.rms or name in summary["held_out"]:
            fit = lateral.rms.get(name, float("nan"))
            held = summary["held_out"].get(name, float("nan"))
            base = summary["held_out_parameter_file"].get(name, float("nan"))
            lines.append(f"| {name} [{_UNITS[name]}] | {fit:.4g} | {held:.4g} | {base:.4g} |")
    if summary.get("roll") is not None:
        lines += _roll_lines(summary)
    if check_records:
        _plot(out_dir / "heldout.png", check_records, summary)
        lines += ["", "![measured and predicted yaw rate on the held-out traces](heldout.png)"]
    write_text_atomic(out_dir / "report.md", "\n".join(lines) + "\n")


def _roll_lines(summary: dict) -> list[str]:
    """The yaw-roll fit and the planar one (model.yaml's roll_model sets), and their errors."""
    roll, planar, params = summary["roll"], summary["planar"], summary["params"]
    mpc = "the physical values" if summary["lateral"] is not planar else "the roll-less equivalents"
    lines = ["", "## With the body's roll (model.yaml `roll_model`)", "",
             "The traces measure the body's roll, so the last stage was fitted twice, Cf and Cr held as above: "
             "with the yaw-roll model (rcvsim.studies.identify.yaw_roll; docs/identify.md), whose Jz, lags and "
             "relaxation are the car's own (*physical*), and with the planar model the MPC has, whose values also "
             f"stand for the roll (*roll-less equivalent*). The MPC predicts with {mpc} (the table above).", "",
             "| parameter | physical (yaw-roll fit) | ± 1 σ | roll-less equivalent (planar fit) | ± 1 σ |",
             "| --- | --- | --- | --- | --- |"]
    for name in LATERAL_NAMES[2:] + ROLL_NAMES:
        other = (f"{planar.values[name]:.5g} | {planar.std[name]:.2g}" if name in LATERAL_NAMES else "— | ")
        lines.append(f"| {name} | {roll.values[name]:.5g} | {roll.std[name]:.2g} | {other} |")
    physical = physical_roll(**{n: roll.values[n] for n in ROLL_NAMES}, mass_kg=params.mass_kg,
                             gravity_mps2=params.gravity_mps2)
    for name, value in physical.items():
        lines.append(f"| {name} (from the four above and m {params.mass_kg:g} kg) | {value:.5g} | | — | |")
    lines += ["", "| rms error | yaw-roll, fitted | yaw-roll, held out | planar fit, fitted | planar fit, held out |",
              "| --- | --- | --- | --- | --- |"]
    for name in _UNITS:
        if name in roll.rms:
            cells = (roll.rms.get(name), summary["held_out_roll"].get(name), planar.rms.get(name),
                     summary["held_out_planar"].get(name))
            lines.append(f"| {name} [{_UNITS[name]}] | " + " | ".join(
                "—" if c is None else f"{c:.4g}" for c in cells) + " |")
    lines += ["", "(A planar model's roll is 0: its roll error is the measured roll's rms.)"]
    return lines


def _plot(path: FilePath, records: Sequence[Record], summary: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    theta = [summary["lateral"].values[n] for n in LATERAL_NAMES]
    params = summary["params"]
    base = [params.cornering_stiffness_front_npr, params.cornering_stiffness_rear_npr, params.yaw_inertia_kgm2,
            0.0, 0.0, 0.0, 0.0, 0.0]
    fig, axes = plt.subplots(len(records), 1, figsize=(9, 2.6 * len(records)), squeeze=False)
    for ax, rec in zip(axes[:, 0], records):
        refine = summary["lateral"].refine
        pred = predicted(rec, params=params, theta=theta, refine=refine)
        ref = predicted(rec, params=params, theta=base, refine=refine)
        # The samples the errors are taken over (the start from rest is simulated, not compared).
        shown = rec.vx_mps >= FIT_SPEED_MIN_MPS
        t = np.where(shown, rec.time_s, np.nan)
        ax.plot(t, rec.yaw_rate_radps, "k", lw=1.2, label="measured")
        ax.plot(t, pred["yaw_rate_radps"], "C0--", lw=1.0, label="identified model")
        if summary.get("roll") is not None:
            rolled = predicted(rec, params=params, theta=[summary["roll"].values[n] for n in FIT_NAMES],
                               refine=refine)
            ax.plot(t, rolled["yaw_rate_radps"], "C2-.", lw=1.0, label="identified yaw-roll model")
        ax.plot(t, ref["yaw_rate_radps"], "C3:", lw=1.0, label="parameter file's model")
        ax.set_title(rec.name, fontsize=9)
        ax.set_ylabel("r [rad/s]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
