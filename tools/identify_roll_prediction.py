"""Which identified values the MPC predicts better with (docs/identify.md): the planar fit's
roll-less equivalents (which also stand for the body's roll) or the yaw-roll fit's physical Jz,
servo lag and relaxation (model.yaml's roll_model sets), in an MPC whose model has no roll.
Every MPC with the lag model on the MuJoCo car on the s-turn (the check tracks are for
checking, not for choosing); the horizon model error as tools/identified_gap.py measures it (the
MPC's prediction model stepped from the state it planned from under the commands sent) and the
deviation. Writes a markdown page (docs/identify_roll_prediction.md; `make docs-identify`).

    python tools/identify_roll_prediction.py --model docs/identify/mujoco/model.yaml \
        --out docs/identify_roll_prediction.md [--workers 2]
"""

from __future__ import annotations

import argparse
import concurrent.futures
import math
import pathlib
import tempfile

import yaml
from identified_gap import PlanStarts, horizon_lateral_error_m, replayed_predictions

from rcvsim.inputs.model_file import ACTUATOR_KEYS, ROLL_VALUE_SETS, VEHICLE_KEYS, load_vehicle_model
from rcvsim.inputs.scenario import CONTROLLER_NAMES, load_scenario
from rcvsim.pipeline.session import build_world
from rcvsim.util.provenance import provenance_line

SCENARIO = "sturn"


def model_file_with(source: pathlib.Path, target: pathlib.Path, *, values: str) -> pathlib.Path:
    """source with its vehicle Cf, Cr, Jz and actuator those of its roll_model's set `values`."""
    data = yaml.safe_load(source.read_text())
    chosen = data["roll_model"][values]
    for key in VEHICLE_KEYS[1:4]:
        data["vehicle"][key] = chosen[key]
    data["actuator"] = {key: chosen[key] for key in ACTUATOR_KEYS}
    data["roll_model"]["mpc_values"] = values
    target.write_text(yaml.safe_dump(data, sort_keys=False))
    return target


def run(job: dict) -> dict:
    scenario = load_scenario(SCENARIO, overrides=[f"mpc.model={job['model']}", "mpc.actuator_model=lag"])
    world = build_world(scenario=scenario, controller=job["controller"], plant="mujoco")
    starts = PlanStarts()
    result = world.run(seed=None, observers=[starts])
    config = world.controller.config
    replayed = replayed_predictions(result.trace, starts=starts.states, model=world.controller.model,
                                    ts_s=config.ts_s, hp=config.hp)
    return {**job, "status": result.status, "model_lateral_error_m": horizon_lateral_error_m(result.trace, replayed),
            "max_deviation_m": result.metrics.get("max_deviation_m", math.nan),
            "rms_deviation_m": result.metrics.get("rms_deviation_m", math.nan)}


def page(rows: list[dict], *, command: str) -> str:
    """The markdown page: provenance, the table, and per MPC which set predicted better."""
    lines = ["# Which identified values the MPC predicts with (MuJoCo, s-turn)", "",
             provenance_line(command), "",
             "Every MPC with its lag model on the MuJoCo car on the s-turn, once with the yaw-roll fit's "
             "physical values and once with the planar fit's roll-less equivalents (model.yaml's "
             "`roll_model` sets; docs/identify.md says why this choice exists). Horizon lateral error as "
             "tools/identified_gap.py measures it (the MPC's model stepped from the state it planned from "
             "under the commands sent).", "",
             "| MPC (lag model, s-turn, MuJoCo) | values | status | horizon lateral error, model [m] | max ε [m] "
             "| rms ε [m] |", "| --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {r['controller']} | {r['values']} | {r['status']} | {r['model_lateral_error_m']:.5f} | "
              f"{r['max_deviation_m']:.5f} | {r['rms_deviation_m']:.5f} |" for r in rows]
    better = {}
    for r in rows:
        best = better.get(r["controller"])
        if best is None or r["model_lateral_error_m"] < best["model_lateral_error_m"]:
            better[r["controller"]] = r
    lower = [c for c, r in better.items() if r["values"] == "physical"]
    lines += ["", f"Lower model error with the physical set: {len(lower)} of {len(better)} MPCs"
              + (f" ({', '.join(lower)})." if lower else ".")]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=pathlib.Path, required=True)
    parser.add_argument("--out", type=pathlib.Path, required=True)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    if load_vehicle_model(args.model).roll_model is None:
        raise SystemExit(f"{args.model}: has no roll_model section (its traces had no roll)")
    with tempfile.TemporaryDirectory(prefix="rcvsim-rollpred-") as tmp:
        files = {v: str(model_file_with(args.model, pathlib.Path(tmp) / f"{v}.yaml", values=v))
                 for v in ROLL_VALUE_SETS}
        jobs = [{"controller": c, "values": v, "model": f} for c in CONTROLLER_NAMES for v, f in files.items()]
        with concurrent.futures.ProcessPoolExecutor(max_workers=args.workers) as pool:
            rows = list(pool.map(run, jobs))
    args.out.write_text(page(rows, command=f"python tools/identify_roll_prediction.py --model {args.model} "
                                           f"--out {args.out}"), encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
