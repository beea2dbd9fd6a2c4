"""What biases the identified lag and yaw inertia on the MuJoCo car (docs/identify.md): three of
the identification manoeuvres driven on the car as built, without tyre relaxation, with its
roll stiffened, and both; each fitted in identify's two stages with the planar model (the MPC's)
in the MPC's discretisation (refine 1) and the continuous model's (refine 10), and with the
yaw-roll model (rcvsim.studies.identify.yaw_roll, refine 10): the roll's parameters should move
as the stiffening says, the others not. Prints markdown tables.

    python tools/identify_attribution.py [--out DIR]     # DIR keeps the traces (default: a temporary one)
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import tempfile

from mpc.params import load_vehicle_params
from rcvsim.plants.mujoco.params import load_mujoco_params
from rcvsim.studies.identify.fit import CONTINUOUS_REFINE, LATERAL_NAMES, fit_lateral
from rcvsim.studies.identify.manoeuvres import load_manoeuvres, run_manoeuvre
from rcvsim.studies.identify.records import read_record
from rcvsim.studies.identify.yaw_roll import ROLL_NAMES, physical_roll

MANOEUVRES = ("step_steer_10", "steer_ramp_8", "sine_sweep_14")
QUASI_STEADY = ("step_steer_10", "steer_ramp_8")
# A relaxation length short enough that the tyre's lag (sigma / vx < 3 ms at 8 m/s) is gone.
NO_RELAXATION_M = 0.02
# Roll stiffened: 6 Hz springs, well damped, 300 kN/m anti-roll bars on both axles (roll angle
# a small fraction of the built car's).
STIFF_ROLL = {"suspension_frequency_hz": 6.0, "suspension_damping_ratio": 0.7,
              "anti_roll_front_npm": 300000.0, "anti_roll_rear_npm": 300000.0}


def cars():
    built = load_mujoco_params()
    no_relaxation = dataclasses.replace(built.tyre, lateral_relaxation_length_m=NO_RELAXATION_M)
    return {"as built": built,
            f"σ {NO_RELAXATION_M:g} m": built.replace(tyre=no_relaxation),
            "roll stiffened": built.replace(**STIFF_ROLL),
            f"roll stiffened, σ {NO_RELAXATION_M:g} m": built.replace(tyre=no_relaxation, **STIFF_ROLL)}


def two_stage(records: dict, *, params, refine: int, roll: bool = False):
    """identify's stages: stage 1 planar, stage 2 planar or (roll) with the yaw-roll model."""
    quasi = fit_lateral([records[n] for n in QUASI_STEADY], params=params, refine=refine, fit_roll=False)
    held = {n: quasi.values[n] for n in LATERAL_NAMES[:2]}
    return fit_lateral(list(records.values()), params=params, held=held, refine=refine, fit_roll=roll)


def roll_row(car: str, fit, *, params) -> str:
    v = fit.values
    k = physical_roll(**{n: v[n] for n in ROLL_NAMES}, mass_kg=params.mass_kg,
                      gravity_mps2=params.gravity_mps2).get("roll_stiffness_nmprad", 0.0)
    return (f"| {car} | {v['yaw_inertia_kgm2']:.0f} | {v['steer_lag_front_s']:.3f} | {v['dead_time_front_s']:.3f} | "
            f"{v['relaxation_length_m']:.2f} | {v['roll_arm_m']:.2f} | {v['roll_frequency_hz']:.2f} | "
            f"{v['roll_damping_ratio']:.2f} | {1e3 * v['roll_gradient_radpmps2']:.2f} | {k / 1e3:.0f} |")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path)
    args = parser.parse_args(argv)
    params = load_vehicle_params()
    items = {m.name: m for m in load_manoeuvres()}
    lines = ["| car | refine | Cf, Cr [kN/rad] | Jz | τ_f [s] | d_f [s] | σ [m] |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    rolled = ["| car | Jz | τ_f [s] | d_f [s] | σ [m] | h [m] | f_φ [Hz] | ζ_φ | G [mrad/(m/s²)] | k_φ [kN m/rad] |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    with tempfile.TemporaryDirectory(prefix="rcvsim-attribution-") as tmp:
        root = args.out or pathlib.Path(tmp)
        for index, (car, mujoco_params) in enumerate(cars().items()):
            runs = [run_manoeuvre(items[n], plant="mujoco", params=params, mujoco_params=mujoco_params,
                                  out_dir=root / f"car{index}" / n) for n in MANOEUVRES]
            records = {run.name: read_record(run) for run in runs}
            for refine in (1, CONTINUOUS_REFINE):
                v = two_stage(records, params=params, refine=refine).values
                lines.append(f"| {car} | {refine} | {v[LATERAL_NAMES[0]] / 1e3:.1f}, {v[LATERAL_NAMES[1]] / 1e3:.1f} | "
                             f"{v['yaw_inertia_kgm2']:.0f} | {v['steer_lag_front_s']:.3f} | "
                             f"{v['dead_time_front_s']:.3f} | {v['relaxation_length_m']:.2f} |")
                print(lines[-1], flush=True)
            rolled.append(roll_row(car, two_stage(records, params=params, refine=CONTINUOUS_REFINE, roll=True),
                                   params=params))
            print(rolled[-1], flush=True)
    print("\nPlanar model (the MPC's):\n")
    print("\n".join(lines))
    print(f"\nYaw-roll model (refine {CONTINUOUS_REFINE}):\n")
    print("\n".join(rolled))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
