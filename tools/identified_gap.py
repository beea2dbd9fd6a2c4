"""The gap closed, measured (issue 27): the MPCs on the MuJoCo car with the thesis's parameters,
with the thesis's parameters and the lag model, and with the identified model (mpc.model) without
and with the lag model (which then takes the identified servo lag and relaxation length), on
the s-turn and generated check tracks; horizon prediction error of lateral position and the
deviation ε.

    python tools/identified_gap.py --model docs/identify/mujoco/model.yaml --out docs/identified_gap.md
                                   [--workers 2] [--tracks sbend-21 hairpin-24] [--speed 10]

The model is identified on the manoeuvres of scenarios/identify/manoeuvres.yaml (straight road,
open-loop steering), none of which is one of these roads. The check tracks are
rcvsim.paths.track_generator.CHECK_TRACKS (seeds 21-24), on which no identification or tuning was done.

Horizon prediction error of lateral position: at each step k, the MPC's predicted CoG position
i steps ahead against the true position at step k + i, its component across the true heading
there; reported as the rms over k and i = 1..Hp (steps whose horizon runs past the run's end
are left out).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import math
import pathlib
import tempfile

import numpy as np

from rcvsim.inputs.scenario import CONTROLLER_NAMES, load_scenario
from rcvsim.paths.track_generator import CHECK_TRACKS, scenario_text, write_track
from rcvsim.pipeline.session import simulate
from rcvsim.util.files import write_text_atomic
from rcvsim.util.provenance import provenance_line

# The plain variants state actuator_model none: the default tunings predict the lags themselves.
VARIANTS = {
    "thesis": ("mpc.actuator_model=none",),
    "thesis + lag model": ("mpc.actuator_model=lag",),
    "identified": ("mpc.model={model}", "mpc.actuator_model=none"),
    "identified + lag model": ("mpc.model={model}", "mpc.actuator_model=lag"),
}


def horizon_lateral_error_m(trace) -> float:
    """rms lateral error of the predicted positions over the horizon (module docstring)."""
    x, y, yaw = trace.column("x_m"), trace.column("y_m"), trace.column("yaw_rad")
    errors = []
    n = len(x)
    for k, prediction in enumerate(trace.predictions):
        if len(prediction) < 2 or k + len(prediction) - 1 >= n:
            continue
        steps = np.arange(1, len(prediction))
        dx = prediction[1:, 0] - x[k + steps]
        dy = prediction[1:, 1] - y[k + steps]
        errors.append(-np.sin(yaw[k + steps]) * dx + np.cos(yaw[k + steps]) * dy)
    if not errors:
        return math.nan
    e = np.concatenate(errors)
    return float(np.sqrt(np.mean(e**2)))


def _run(job: dict) -> dict:
    overrides = [o.format(model=job["model"]) for o in VARIANTS[job["variant"]]] + job["extra"]
    scenario = load_scenario(job["scenario"], overrides=overrides)
    result = simulate(scenario=scenario, controller=job["controller"], plant="mujoco")
    m = result.metrics
    return {
        **{k: job[k] for k in ("road", "controller", "variant")},
        "status": result.status,
        "max_deviation_m": m.get("max_deviation_m", math.nan),
        "rms_deviation_m": m.get("rms_deviation_m", math.nan),
        "horizon_lateral_error_m": horizon_lateral_error_m(result.trace),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=pathlib.Path, required=True)
    parser.add_argument("--out", type=pathlib.Path, required=True)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--tracks",
        nargs="*",
        default=["sbend-21", "hairpin-24"],
        help="check tracks by shape-seed (rcvsim.paths.track_generator.CHECK_TRACKS)",
    )
    parser.add_argument("--speed", type=float, default=10.0, help="check tracks' top speed [m/s]")
    args = parser.parse_args(argv)
    command = (
        "python tools/identified_gap.py --model "
        + str(args.model)
        + " --out "
        + str(args.out)
        + " --tracks "
        + " ".join(args.tracks)
        + f" --speed {args.speed:g}"
    )
    model = str(args.model.resolve())
    load_scenario("sturn", overrides=[f"mpc.model={model}"])  # a bad model file fails here, in one line
    specs = {f"{s.shape}-{s.seed}": s for s in CHECK_TRACKS}
    with tempfile.TemporaryDirectory(prefix="rcvsim-idgap-") as tmp:
        roads = {"sturn": "sturn"}
        for name in args.tracks:
            spec = specs[name]
            csv_path = write_track(spec, pathlib.Path(tmp) / f"{spec.name}.csv")
            scenario = pathlib.Path(tmp) / f"{spec.name}.yaml"
            scenario.write_text(scenario_text(spec, csv_name=csv_path.name, speed_mps=args.speed))
            roads[name] = str(scenario)
        jobs = [
            {"road": road, "scenario": path, "controller": c, "variant": v, "model": model, "extra": []}
            for road, path in roads.items()
            for c in CONTROLLER_NAMES
            for v in VARIANTS
        ]
        with concurrent.futures.ProcessPoolExecutor(max_workers=args.workers) as pool:
            rows = list(pool.map(_run, jobs))
    lines = [
        "# The gap closed: identified model against the thesis's parameters (MuJoCo)",
        "",
        provenance_line(command),
        "",
        f"Model: `{args.model}` (identified by `python -m rcvsim identify --plant mujoco` on the manoeuvres of "
        "scenarios/identify/manoeuvres.yaml; none of these roads was used). Roads: the thesis s-turn at 13.89 m/s "
        f"and the generated check tracks {', '.join(args.tracks)} at {args.speed:g} m/s with the speed profile "
        "(no tuning was done on them). Every run on the MuJoCo car with the default tunings.",
        "",
        "The kinematic MPCs' plain model has no cornering stiffness or inertia: `mpc.model` changes them only "
        "through the lag model or the delay compensation, so their *identified* rows equal *thesis*. "
        "*identified + lag model*: the identified values, and the lag model with the identified servo "
        "lag and relaxation length.",
        "",
        "| road | MPC | prediction | status | horizon lateral error [m] | max ε [m] | rms ε [m] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['road']} | {r['controller']} | {r['variant']} | {r['status']} | "
            f"{r['horizon_lateral_error_m']:.4f} | {r['max_deviation_m']:.4f} | {r['rms_deviation_m']:.4f} |"
        )
    lines += [
        "",
        "Change against the thesis's parameters (negative: better):",
        "",
        "| road | MPC | prediction | horizon lateral error | max ε |",
        "| --- | --- | --- | --- | --- |",
    ]
    index = {(r["road"], r["controller"], r["variant"]): r for r in rows}
    for (road, c, v), r in index.items():
        if v == "thesis":
            continue
        base = index[(road, c, "thesis")]
        lines.append(
            f"| {road} | {c} | {v} | "
            f"{100 * (r['horizon_lateral_error_m'] / base['horizon_lateral_error_m'] - 1):+.0f} % | "
            f"{100 * (r['max_deviation_m'] / base['max_deviation_m'] - 1):+.0f} % |"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, "\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
