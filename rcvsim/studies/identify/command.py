"""`python -m rcvsim identify`: run the manoeuvres (or read given traces), fit, write model.yaml and a report.

Held-out data: with --plant the manoeuvres whose role is `check` are held out; with given
traces, --check TRACE names the held-out ones, and a single trace without --check is split in
time (the first HOLDOUT_SPLIT fitted, the rest checked, simulated from its own first sample).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path as FilePath

from mpc.params import VehicleParams, load_vehicle_params
from rcvsim.inputs.bounds import PREDICTION_SUBSTEPS_MAX
from rcvsim.inputs.model_file import write_vehicle_model
from rcvsim.studies.identify.fit import (
    CONTINUOUS_REFINE,
    FIT_NAMES,
    LATERAL_NAMES,
    NO_ROLL,
    LateralFit,
    fit_lateral,
    fit_resistance,
    rms_errors,
    rolls,
)
from rcvsim.studies.identify.manoeuvres import DEFAULT_MANOEUVRES, load_manoeuvres, run_manoeuvres
from rcvsim.studies.identify.records import Record, read_record
from rcvsim.studies.identify.report import write_report
from rcvsim.studies.identify.yaw_roll import ROLL_NAMES, physical_roll
from rcvsim.util.config import ScenarioError

HOLDOUT_SPLIT = 0.7
# Manoeuvres slow enough that the lateral response is near steady state.
QUASI_STEADY_KINDS = ("step_steer", "steer_ramp")
STIFFNESS_NAMES = LATERAL_NAMES[:2]
# What the yaw-roll fit identifies besides Cf, Cr, and model.yaml's roll_model sets (the same
# names as in vehicle and actuator; with stage 1 both sets' Cf, Cr are its).
ROLL_MODEL_NAMES = LATERAL_NAMES[2:] + ROLL_NAMES
ROLL_SET_NAMES = LATERAL_NAMES
# Where the traces roll, the Jz and lags the MPC (which has no roll) predicts with: the yaw-roll
# fit's physical ones or the planar fit's roll-less equivalents (model.yaml roll_model.mpc_values).
# The physical ones: chosen when they predicted the s-turn's horizon better for three of the four
# MPCs; since stop 35's kinematic slip and reference residual the roll-less ones do, by 2-15 %,
# and the choice is open (docs/identify.md, docs/identify_roll_prediction.md).
MPC_VALUES = "physical"


def roll_model_section(*, roll: LateralFit, planar: LateralFit, params: VehicleParams) -> dict:
    """model.yaml's roll_model (rcvsim.inputs.model_file): the two sets, and the roll with the
    physical roll stiffness, damping and inertia it means (yaw_roll.physical_roll)."""
    return {"mpc_values": MPC_VALUES,
            "physical": {n: roll.values[n] for n in ROLL_SET_NAMES},
            "roll_less_equivalent": {n: planar.values[n] for n in ROLL_SET_NAMES},
            "roll": {**{n: roll.values[n] for n in ROLL_NAMES},
                     **physical_roll(**{n: roll.values[n] for n in ROLL_NAMES}, mass_kg=params.mass_kg,
                                     gravity_mps2=params.gravity_mps2)}}


def _for_the_mpc(*, planar: LateralFit, roll: LateralFit | None, records: Sequence[Record],
                 params: VehicleParams) -> LateralFit:
    """The values the MPC predicts with, as a planar fit: planar's, or (MPC_VALUES physical, and
    the traces rolled) roll's without its roll, with the planar model's errors on records."""
    if roll is None or MPC_VALUES != "physical":
        return planar
    theta = [roll.values[n] for n in LATERAL_NAMES]
    values = {**roll.values, **dict(zip(ROLL_NAMES, map(float, NO_ROLL)))}
    return dataclasses.replace(roll, values=values, std={**roll.std, **dict.fromkeys(ROLL_NAMES, 0.0)}, rolls=False,
                               rms=rms_errors(records, params=params, theta=theta, refine=roll.refine))


def split_in_time(record: Record) -> tuple[Record, Record]:
    cut_at = int(len(record) * HOLDOUT_SPLIT)
    return (record.sliced(0, cut_at, name=f"{record.name}[fit]"),
            record.sliced(cut_at, len(record), name=f"{record.name}[check]"))


def identify(*, fit_records: Sequence[Record], check_records: Sequence[Record], params: VehicleParams,
             out_dir: FilePath, command: str, fit_dead_time: bool = True, provenance: str = "",
             quasi_steady_records: Sequence[Record] = (), refine: int = CONTINUOUS_REFINE,
             log: Callable[[str], None] = lambda text: None) -> dict:
    """Fit, write out_dir/model.yaml, report.md and its figures; return the summary.

    quasi_steady_records: fitted records of slow manoeuvres (step steer, steering ramp). Given,
    the fit has two stages: Cf, Cr from these alone (near steady state, where the stiffness is
    what a tyre's small-slip stiffness is), then Jz, the lags, dead times and relaxation length
    from every fitted record with Cf, Cr held. A joint fit of all at once takes dynamics the
    model lacks (on the MuJoCo car roll and its load transfer) into Cf and Jz: Cf 20 % low there
    while predicting the held-out traces no better (docs/identify.md). Without them (a car's
    logs) everything is fitted jointly. refine: the fit's simulation sub-steps per MPC sub-step
    (rcvsim.studies.identify.fit: 1 for data from the MPC's own discrete model, the bicycle plant;
    CONTINUOUS_REFINE for a continuous car).

    Roll: when the traces measure the body's roll (fit.rolls), the last stage is fitted twice:
    planar (the MPC's model, which has no roll: its Jz and lags then also stand for the roll,
    the roll-less equivalents) and with the yaw-roll model (yaw_roll: the car's own Jz, servo lag
    and relaxation, and its roll). model.yaml's roll_model has both; vehicle and actuator hold
    the set MPC_VALUES names. Stage 1 is planar either way: in steady state the roll changes
    nothing lateral."""
    quasi = fit_lateral(quasi_steady_records, params=params, fit_dead_time=fit_dead_time, refine=refine,
                        fit_roll=False) if quasi_steady_records else None
    held = {n: quasi.values[n] for n in STIFFNESS_NAMES} if quasi is not None else {}
    lateral = _with_stiffness_std(fit_lateral(fit_records, params=params, fit_dead_time=fit_dead_time, held=held,
                                              refine=refine, fit_roll=False), quasi)
    roll = _with_stiffness_std(fit_lateral(fit_records, params=params, fit_dead_time=fit_dead_time, held=held,
                                           refine=refine), quasi) if rolls(fit_records) else None
    planar = lateral
    lateral = _for_the_mpc(planar=planar, roll=roll, records=fit_records, params=params)
    resistance = fit_resistance(fit_records, params=params, lateral=planar)
    theta = [lateral.values[n] for n in LATERAL_NAMES]
    held_out = rms_errors(check_records, params=params, theta=theta, refine=refine) if check_records else {}
    held_out_planar = rms_errors(check_records, params=params, theta=[planar.values[n] for n in LATERAL_NAMES],
                                 refine=refine) if check_records else {}
    held_out_roll = rms_errors(check_records, params=params, theta=[roll.values[n] for n in FIT_NAMES],
                               refine=refine) if check_records and roll is not None else {}
    thesis_theta = [params.cornering_stiffness_front_npr, params.cornering_stiffness_rear_npr,
                    params.yaw_inertia_kgm2, 0.0, 0.0, 0.0, 0.0, 0.0]
    held_out_thesis = rms_errors(check_records, params=params, theta=thesis_theta,
                                 refine=refine) if check_records else {}
    vehicle = {"mass_kg": params.mass_kg, **{n: lateral.values[n] for n in LATERAL_NAMES[:3]}}
    uncertainty = {n: lateral.std[n] for n in LATERAL_NAMES}
    if resistance is not None:
        vehicle.update(resistance.values)
        uncertainty.update(resistance.std)
    actuator = {n: lateral.values[n] for n in LATERAL_NAMES[3:]}
    fit_info = {"command": command, "provenance": provenance,
                "fitted": [r.name for r in fit_records], "held_out": [r.name for r in check_records],
                "rms_fit": lateral.rms, "rms_held_out": held_out, "rms_held_out_parameter_file": held_out_thesis,
                "rear_tied_to_front": lateral.rear_tied, "samples": lateral.samples,
                "stiffness_held_from_quasi_steady": quasi is not None, "simulation_refine": refine}
    if roll is not None:
        fit_info["roll_model"] = {"rms_fit": roll.rms, "rms_held_out": held_out_roll,
                                  "uncertainty": {n: roll.std[n] for n in ROLL_MODEL_NAMES},
                                  "roll_less_equivalent": {"rms_fit": planar.rms, "rms_held_out": held_out_planar,
                                                           "uncertainty": {n: planar.std[n] for n in ROLL_SET_NAMES}}}
    if quasi is not None:
        fit_info["quasi_steady"] = {"fitted": [r.name for r in quasi_steady_records],
                                    **{n: quasi.values[n] for n in LATERAL_NAMES[:3]},
                                    **{f"{n}_std": quasi.std[n] for n in LATERAL_NAMES[:3]}}
    out_dir.mkdir(parents=True, exist_ok=True)
    # The fit simulated `refine` steps a period from ~5 m/s up (fit.simulate_lateral), as the
    # MPC predicts with prediction_substeps = refine (mpc.models.SubStepped).
    write_vehicle_model(out_dir / "model.yaml", vehicle=vehicle, actuator=actuator, prediction_substeps=refine,
                        uncertainty=uncertainty, fit=fit_info,
                        roll_model=roll_model_section(roll=roll, planar=planar, params=params)
                        if roll is not None else None)
    summary = {"lateral": lateral, "quasi_steady": quasi, "quasi_steady_names": [r.name for r in quasi_steady_records],
               "roll": roll, "held_out_roll": held_out_roll, "planar": planar, "held_out_planar": held_out_planar,
               "resistance": resistance, "held_out": held_out,
               "held_out_parameter_file": held_out_thesis, "params": params}
    write_report(out_dir, summary=summary, fit_records=fit_records, check_records=check_records, command=command,
                 provenance=provenance)
    for name in LATERAL_NAMES:
        log(f"  {name}: {lateral.values[name]:.6g} ± {lateral.std[name]:.2g}")
    for name in ROLL_MODEL_NAMES if roll is not None else ():
        log(f"  roll model {name}: {roll.values[name]:.6g} ± {roll.std[name]:.2g}")
    return summary


def _with_stiffness_std(fit: LateralFit, quasi: LateralFit | None) -> LateralFit:
    """fit with the held stiffnesses' uncertainty taken from the stage that fitted them."""
    if quasi is None:
        return fit
    return dataclasses.replace(fit, std={**fit.std, **{n: quasi.std[n] for n in STIFFNESS_NAMES}})


def run_identify(*, inputs: Sequence[str], checks: Sequence[str], plant: str | None, out_dir: FilePath,
                 manoeuvres: FilePath | None, fit_dead_time: bool, command: str, refine: int | None = None,
                 log: Callable[[str], None] = print) -> dict:
    """The CLI's work (bad input raises ScenarioError before anything is written). refine None:
    1 with --plant bicycle (the plant is the MPC's discrete model), else CONTINUOUS_REFINE."""
    if refine is None:
        refine = 1 if plant == "bicycle" else CONTINUOUS_REFINE
    if not 1 <= refine <= PREDICTION_SUBSTEPS_MAX:
        raise ScenarioError(f"--refine: {refine} sub-steps; allowed 1..{PREDICTION_SUBSTEPS_MAX}")
    from rcvsim.util.provenance import provenance_line

    params = load_vehicle_params()
    if plant is not None:
        if inputs or checks:
            raise ScenarioError("identify: give traces or --plant, not both")
        items = load_manoeuvres(manoeuvres or DEFAULT_MANOEUVRES)
        log(f"identify: {len(items)} manoeuvres on the {plant} plant")
        runs = run_manoeuvres(items, plant=plant, params=params, out_dir=out_dir, log=log)
        fit_records = [read_record(p) for p in runs["fit"]]
        check_records = [read_record(p) for p in runs["check"]]
        slow = {m.name for m in items if m.role == "fit" and m.kind in QUASI_STEADY_KINDS}
        quasi_records = [r for r in fit_records if r.name in slow]
    else:
        quasi_records = []
        if manoeuvres is not None:
            raise ScenarioError("--manoeuvres: only with --plant")
        if not inputs:
            raise ScenarioError("identify: give one or more RUN_DIR|LOG.csv, or --plant bicycle|mujoco")
        fit_records = [read_record(FilePath(p)) for p in inputs]
        check_records = [read_record(FilePath(p)) for p in checks]
        if not check_records and len(fit_records) == 1:
            fit, check = split_in_time(fit_records[0])
            fit_records, check_records = [fit], [check]
        elif not check_records:
            check_records = [fit_records.pop()]
    return identify(fit_records=fit_records, check_records=check_records, params=params, out_dir=out_dir,
                    command=command, fit_dead_time=fit_dead_time, provenance=provenance_line(command),
                    quasi_steady_records=quasi_records, refine=refine, log=log)
