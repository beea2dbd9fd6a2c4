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

Two horizon errors of lateral position, each at every step k the predicted CoG position i steps
ahead against the true position at step k + i, its component across the true heading there,
reported as the rms over k and i = 1..Hp (steps whose horizon runs past the run's end, or whose
QP failed, are left out):

* plan: the MPC's prediction as planned at k (under the inputs it planned then, through the
  QP's linearisation). The inputs actually sent at k+1, k+2, ... are re-planned, so this error
  is partly the re-planning's, which no model can remove.
* model: the MPC's own prediction model (controller.model, nonlinear, with its lag states)
  stepped from the state the MPC planned from at k under the commands actually sent at k ..
  k + Hp - 1: the error of the model alone, what an identified model can close.
* model, fine steps: the same, the model's one-period step split into FINE_SUBSTEPS sub-steps
  (mpc.models.SubStepped): the model's equations without the error of the thesis's
  discretisation (one forward-Euler step per period from ~5 m/s up, whose X, Y move along the
  heading at the period's start). For an MPC predicting in FINE_SUBSTEPS sub-steps already
  (mpc.prediction_substeps, the identified model's) it is its model error.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import math
import pathlib
import sys
import tempfile

import numpy as np

from mpc.models import SubStepped
from rcvsim.inputs.model_file import load_vehicle_model
from rcvsim.inputs.scenario import CONTROLLER_NAMES, load_scenario
from rcvsim.paths.track_generator import CHECK_TRACKS, scenario_text, write_track
from rcvsim.pipeline.session import build_world
from rcvsim.util.files import write_text_atomic
from rcvsim.util.provenance import provenance_line

# The plain variants state actuator_model none: the default tunings predict the lags themselves.
# The model file carries its fit's discretisation (10 sub-steps a period for the continuous fit),
# so the identified rows predict in it; the thesis's parameters in the same sub-steps show how
# much of the change is the discretisation's.
VARIANTS = {"thesis": ("mpc.actuator_model=none",), "thesis + lag model": ("mpc.actuator_model=lag",),
            "thesis, sub-steps": ("mpc.actuator_model=none", "mpc.prediction_substeps={substeps}"),
            "thesis + lag model, sub-steps": ("mpc.actuator_model=lag", "mpc.prediction_substeps={substeps}"),
            "thesis + lag model, sub-steps, side slip": ("mpc.actuator_model=lag", "mpc.prediction_substeps={substeps}",
                                                         "mpc.prediction_side_slip=steady"),
            # What a model file sets (mpc.prediction_substeps, prediction_side_slip, reference_residual)
            # with the thesis's parameters, the residual stated for every MPC (the file: only where the
            # references take the steady side slip).
            "thesis + lag model, sub-steps, side slip, residual": (
                "mpc.actuator_model=lag", "mpc.prediction_substeps={substeps}", "mpc.prediction_side_slip=steady",
                "mpc.reference_residual=across_path"),
            "identified": ("mpc.model={model}", "mpc.actuator_model=none"),
            "identified + lag model": ("mpc.model={model}", "mpc.actuator_model=lag")}
# mpc.prediction_side_slip acts on the kinematic lag model only (the others ignore it): the variant
# that states it runs for the kinematic MPCs.
KINEMATIC_ONLY = ("thesis + lag model, sub-steps, side slip",)


# Sub-steps per period of the "fine steps" replay: 10 leaves ~1/10 of one Euler step's error.
FINE_SUBSTEPS = 10


class PlanStarts:
    """A StepObserver keeping each step's first predicted state (the model state the MPC planned
    from, its X, Y at the CoG), None where the QP failed."""

    def __init__(self) -> None:
        self.states: list[np.ndarray | None] = []

    def on_step(self, *, index, observation, step, plant) -> None:
        self.states.append(step.predicted_states[0].copy() if len(step.predicted_states) else None)


def replayed_predictions(trace, *, starts: list, model, ts_s: float, hp: int) -> list[np.ndarray]:
    """Per step k, (hp + 1, 2) CoG X, Y of `model` stepped from starts[k] under the commands the
    trace records as sent at k .. k + hp - 1 (empty where starts[k] is None or the run ends first)."""
    names = model.input_names
    sent = np.column_stack([trace.column({"ax_mps2": "cmd_ax_mps2", "steer_front_rad": "cmd_steer_front_rad",
                                          "steer_rear_rad": "cmd_steer_rear_rad"}[n]) for n in names])
    back = getattr(model, "point_behind_cog_m", 0.0)
    ix, iy = model.state_names.index("x_m"), model.state_names.index("y_m")
    out = []
    for k, start in enumerate(starts):
        if start is None or k + hp >= len(sent):
            out.append(np.empty((0, 2)))
            continue
        z = model.moved_along_heading(start[None, :], distance_m=-back)[0] if back else start
        rows = [start[[ix, iy]]]
        for i in range(hp):
            z = model.step(z, sent[k + i], ts_s=ts_s)
            at_cog = model.moved_along_heading(z[None, :], distance_m=back)[0] if back else z
            rows.append(at_cog[[ix, iy]])
        out.append(np.array(rows))
    return out


def horizon_lateral_error_m(trace, predictions=None) -> float:
    """rms lateral error of the predicted positions over the horizon (module docstring);
    predictions: per step (hp + 1, 2) X, Y, the trace's (the plan) unless given."""
    x, y, yaw = trace.column("x_m"), trace.column("y_m"), trace.column("yaw_rad")
    errors = []
    n = len(x)
    for k, prediction in enumerate(trace.predictions if predictions is None else predictions):
        if len(prediction) < 2 or k + len(prediction) - 1 >= n:
            continue
        steps = np.arange(1, len(prediction))
        dx = prediction[1:, 0] - x[k + steps]
        dy = prediction[1:, 1] - y[k + steps]
        errors.append(-np.sin(yaw[k + steps]) * dx + np.cos(yaw[k + steps]) * dy)
    if not errors:
        return math.nan
    e = np.concatenate(errors)
    return float(np.sqrt(np.mean(e ** 2)))


def _run(job: dict) -> dict:
    overrides = [o.format(model=job["model"], substeps=job["substeps"])
                 for o in VARIANTS[job["variant"]]] + job["extra"]
    scenario = load_scenario(job["scenario"], overrides=overrides)
    world = build_world(scenario=scenario, controller=job["controller"], plant="mujoco")
    starts = PlanStarts()
    result = world.run(seed=None, observers=[starts])
    m = result.metrics
    config = world.controller.config
    model = world.controller.model
    replayed = replayed_predictions(result.trace, starts=starts.states, model=model, ts_s=config.ts_s, hp=config.hp)
    # The model's own one-period step (a SubStepped MPC's inner model), in FINE_SUBSTEPS sub-steps:
    # the MPC's model itself when it predicts in as many.
    if config.prediction_substeps == FINE_SUBSTEPS:
        fine = replayed
    else:
        one_period = model.model if isinstance(model, SubStepped) else model
        fine = replayed_predictions(result.trace, starts=starts.states, model=SubStepped(
            model=one_period, prediction_substeps=FINE_SUBSTEPS), ts_s=config.ts_s, hp=config.hp)
    return {**{k: job[k] for k in ("road", "controller", "variant")}, "status": result.status,
            "max_deviation_m": m.get("max_deviation_m", math.nan),
            "rms_deviation_m": m.get("rms_deviation_m", math.nan),
            "plan_lateral_error_m": horizon_lateral_error_m(result.trace),
            "model_lateral_error_m": horizon_lateral_error_m(result.trace, replayed),
            "fine_lateral_error_m": horizon_lateral_error_m(result.trace, fine)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=pathlib.Path, required=True)
    parser.add_argument("--out", type=pathlib.Path, required=True)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tracks", nargs="*", default=["sbend-21", "hairpin-24"],
                        help="check tracks by shape-seed (rcvsim.paths.track_generator.CHECK_TRACKS)")
    parser.add_argument("--speed", type=float, default=10.0, help="check tracks' top speed [m/s]")
    args = parser.parse_args(argv)
    command = ("python tools/identified_gap.py --model " + str(args.model) + " --out " + str(args.out)
               + " --tracks " + " ".join(args.tracks) + f" --speed {args.speed:g}")
    model = str(args.model.resolve())
    load_scenario("sturn", overrides=[f"mpc.model={model}"])     # a bad model file fails here, in one line
    substeps = load_vehicle_model(args.model).prediction_substeps
    specs = {f"{s.shape}-{s.seed}": s for s in CHECK_TRACKS}
    with tempfile.TemporaryDirectory(prefix="rcvsim-idgap-") as tmp:
        roads = {"sturn": "sturn"}
        for name in args.tracks:
            spec = specs[name]
            csv_path = write_track(spec, pathlib.Path(tmp) / f"{spec.name}.csv")
            scenario = pathlib.Path(tmp) / f"{spec.name}.yaml"
            scenario.write_text(scenario_text(spec, csv_name=csv_path.name, speed_mps=args.speed))
            roads[name] = str(scenario)
        jobs = [{"road": road, "scenario": path, "controller": c, "variant": v, "model": model, "substeps": substeps,
                 "extra": []}
                for road, path in roads.items() for c in CONTROLLER_NAMES for v in VARIANTS
                if c.startswith("kinematic") or v not in KINEMATIC_ONLY]
        with concurrent.futures.ProcessPoolExecutor(max_workers=args.workers) as pool:
            futures = [pool.submit(_run, job) for job in jobs]
            for done, _ in enumerate(concurrent.futures.as_completed(futures), start=1):
                print(f"{done}/{len(jobs)} runs done", file=sys.stderr, flush=True)
            rows = [f.result() for f in futures]
    lines = ["# The gap closed: identified model against the thesis's parameters (MuJoCo)", "",
             provenance_line(command), "",
             f"Model: `{args.model}` (identified by `python -m rcvsim identify --plant mujoco` on the manoeuvres of "
             "scenarios/identify/manoeuvres.yaml; none of these roads was used). Roads: the thesis s-turn at 13.89 m/s "
             f"and the generated check tracks {', '.join(args.tracks)} at {args.speed:g} m/s with the speed profile "
             "(no tuning was done on them). Every run on the MuJoCo car with the default tunings.", "",
             f"The model file says its fit simulated {substeps} sub-steps a control period, so the *identified* "
             f"rows predict in {substeps} sub-steps (`mpc.prediction_substeps`, mpc.models.SubStepped; the "
             "thesis's is one forward-Euler step); *thesis, sub-steps* are the thesis's parameters predicted in "
             "the same sub-steps, so the change from *thesis* splits into the discretisation's "
             "(*thesis, sub-steps*) and the parameters' (*identified* against it). "
             "The kinematic MPCs' plain model has no cornering stiffness or inertia: `mpc.model` changes them only "
             "through the lag model or the delay compensation, so their *identified* rows equal *thesis, "
             "sub-steps*. *identified + lag model*: the identified values, and the lag model with the identified "
             "servo lag and relaxation length; a model file also sets `mpc.prediction_side_slip: steady`, so the "
             "kinematic lag model's point moves at the linear bicycle's steady side slip with the identified "
             "Cf, Cr (of the rear axle vx δr − m lf vx² r / (Cr L); without it a 4WS kinematic model's rear "
             "axle moves along the heading). *thesis + lag model, sub-steps, side slip* (kinematic MPCs only) "
             "is that with the thesis's parameters. A model file also sets `mpc.reference_residual: across_path` "
             "(mpc.residual): the QP's error model takes in the model's residual on the reference rows (but for "
             "their speed and their progress along the path), so the plan predicts with the model rather than as "
             "if the reference were the model's trajectory, which it is not where the curvature changes. *thesis + "
             "lag model, sub-steps, side slip, residual* with the thesis's parameters: against the *identified + lag "
             "model* rows, which have every setting a model file makes, it is the parameters' share.", "",
             "Horizon lateral error (rms over the steps and the horizon): *model*, the MPC's prediction model "
             "stepped from the state it planned from under the commands actually sent, the error an "
             "identified model can close; *plan*, the plan made at each step against what followed, which "
             "also charges the model for the later re-planning (the measure of the previous version of "
             "this page). The issue's acceptance is on the model error. *fine steps*: the model error with the "
             f"model's one-period step split into {FINE_SUBSTEPS} sub-steps, i.e. without the error of the thesis's "
             "one forward-Euler step per period (its X, Y move along the heading at the period's start, so in a "
             "turn the prediction lags the car by about vx r Ts / 2 of lateral speed); what remains is the "
             f"model's equations and parameters. For rows predicting in {FINE_SUBSTEPS} sub-steps it is their "
             "model error.", "",
             "| road | MPC | prediction | status | horizon lateral error, model [m] | fine steps [m] | plan [m] "
             "| max ε [m] | rms ε [m] |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lines.append(f"| {r['road']} | {r['controller']} | {r['variant']} | {r['status']} | "
                     f"{r['model_lateral_error_m']:.4f} | {r['fine_lateral_error_m']:.4f} | "
                     f"{r['plan_lateral_error_m']:.4f} | {r['max_deviation_m']:.4f} | {r['rms_deviation_m']:.4f} |")
    lines += ["", "Change against the thesis's parameters (negative: better; fine steps against the thesis's "
              "model error as the MPC predicts, i.e. what a model that also removes the discretisation error "
              "would gain):", "",
              "| road | MPC | prediction | horizon lateral error, model | fine steps | plan | max ε |",
              "| --- | --- | --- | --- | --- | --- | --- |"]
    index = {(r["road"], r["controller"], r["variant"]): r for r in rows}
    for (road, c, v), r in index.items():
        base = index[(road, c, "thesis")]
        pairs = (("model_lateral_error_m", "model_lateral_error_m"), ("fine_lateral_error_m", "model_lateral_error_m"),
                 ("plan_lateral_error_m", "plan_lateral_error_m"), ("max_deviation_m", "max_deviation_m"))
        change = [f"{100 * (r[key] / base[against] - 1):+.0f} %" for key, against in pairs]
        lines.append(f"| {road} | {c} | {v} | " + " | ".join(change) + " |")
    lines += _acceptance_lines(index)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, "\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


def _acceptance_lines(index: dict) -> list[str]:
    """Issue 27's acceptance per prediction, over every road and MPC: rows whose model error is at
    least 50 % below the thesis's, rows whose max / rms ε is worse, and the mean changes."""
    lines = ["", "Acceptance (issue 27: model error >= 50 % below the thesis's on every row; ε not worse "
             "anywhere and >= 20 % better on average), per prediction over the rows above:", "",
             "| prediction | rows | model error >= 50 % below | mean model error change | max ε worse "
             "| mean max ε change | rms ε worse | mean rms ε change |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for variant in VARIANTS:
        if variant == "thesis":
            continue
        pairs = [(r, index[(road, c, "thesis")]) for (road, c, v), r in index.items() if v == variant]

        def changes(key, pairs=pairs):
            return np.array([r[key] / base[key] - 1.0 for r, base in pairs])

        model, max_eps, rms_eps = (changes(k) for k in ("model_lateral_error_m", "max_deviation_m",
                                                        "rms_deviation_m"))
        lines.append(f"| {variant} | {len(pairs)} | {int(np.sum(model <= -0.5))} | {100 * model.mean():+.0f} % | "
                     f"{int(np.sum(max_eps > 0))} | {100 * max_eps.mean():+.0f} % | {int(np.sum(rms_eps > 0))} | "
                     f"{100 * rms_eps.mean():+.0f} % |")
    return lines


if __name__ == "__main__":
    raise SystemExit(main())
