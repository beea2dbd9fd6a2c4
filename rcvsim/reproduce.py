"""`python -m rcvsim reproduce`: thesis Tables 4.2 and 4.3 on rcvsim's plants.

Each cell of the tables is run with the thesis's settings (scenarios/*.yaml). On the bicycle
plant both the plant and the MPC use the equations as printed (`equations: printed`: mass
m + mj, heading integrated with eq 4.2b), since that is what produced the thesis's numbers; the
MuJoCo plant is physics, so there the MPC uses the corrected model. The u-turn row searches
the sharpest steering fraction p (step 0.01) for which max deviation <= 0.3 m and max |v̇y|
<= 1.47 m/s², as the thesis did.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path as FilePath
from typing import Callable

from mpc.params import load_vehicle_params
from rcvsim.config import ScenarioError
from rcvsim.files import write_json_atomic, write_text_atomic
from rcvsim.path import uturn_radius_m
from rcvsim.scenario import CONTROLLER_NAMES, load_scenario
from rcvsim.session import simulate

DEVIATION_LIMIT_M = 0.3
VY_DOT_LIMIT_MPS2 = 1.47
MAX_STEER_CENTI = 100
COARSE_STEP_CENTI = 5
FINE_STEPS_DOWN = 5
# Thesis Tables 4.2 / 4.3: (deviation m, "ay" = v̇y m/s²) per test and controller; u-turn: (p, R).
THESIS = {
    "uturn_search": {"kinematic-2ws": (0.25, 1.46, 0.45, 18.45), "dynamic-2ws": (0.30, 1.34, 0.47, 17.66),
                     "kinematic-4ws": (0.26, 1.47, 0.55, 15.07), "dynamic-4ws": (0.26, 1.32, 0.67, 12.33)},
    "sturn": {"kinematic-2ws": (0.04, 0.79), "dynamic-2ws": (0.03, 0.51),
              "kinematic-4ws": (0.04, 0.63), "dynamic-4ws": (0.01, 0.36)},
    "sturn_noisy": {"kinematic-2ws": (0.26, 0.87), "dynamic-2ws": (0.29, 0.79),
                    "kinematic-4ws": (0.20, 1.38), "dynamic-4ws": (0.23, 1.38)},
    "downhill_uturn": {"kinematic-2ws": (0.05, 0.94), "dynamic-2ws": (0.04, 0.38),
                       "kinematic-4ws": (0.05, 0.63), "dynamic-4ws": (0.02, 0.60)},
}
TESTS = tuple(THESIS)


@dataclasses.dataclass
class Cell:
    test: str
    controller: str
    plant: str
    max_deviation_m: float
    max_abs_vy_dot_mps2: float
    max_abs_ay_mps2: float
    status: str
    steer_fraction: float | None = None
    radius_m: float | None = None
    # uturn_search only: the same controller at the thesis's own p, where ε and v̇y compare
    # directly with the thesis's (the searched p may differ).
    at_thesis_p: dict | None = None

    def row(self) -> dict:
        thesis = THESIS[self.test][self.controller]
        row = {"test": self.test, "controller": self.controller, "plant": self.plant,
               "max_deviation_m": self.max_deviation_m, "max_abs_vy_dot_mps2": self.max_abs_vy_dot_mps2,
               "max_abs_ay_mps2": self.max_abs_ay_mps2, "status": self.status,
               "thesis_deviation_m": thesis[0], "thesis_ay_mps2": thesis[1]}
        if self.test == "uturn_search":
            at = self.at_thesis_p or {}
            row.update({"steer_fraction": self.steer_fraction, "radius_m": self.radius_m,
                        "thesis_steer_fraction": thesis[2], "thesis_radius_m": thesis[3],
                        "thesis_p_max_deviation_m": at.get("max_deviation_m"),
                        "thesis_p_max_abs_vy_dot_mps2": at.get("max_abs_vy_dot_mps2"),
                        "thesis_p_status": at.get("status")})
        return row


def _overrides(plant: str) -> list[str]:
    return ["equations=printed"] if plant == "bicycle" else []


def _run_cell(test: str, controller: str, plant: str, extra: list[str] = ()) -> dict:
    scenario = load_scenario(test, overrides=_overrides(plant) + list(extra))
    return simulate(scenario=scenario, controller=controller, plant=plant).metrics


def _passes(metrics: dict) -> bool:
    return (metrics["status"] == "completed" and metrics["max_deviation_m"] <= DEVIATION_LIMIT_M
            and metrics["max_abs_vy_dot_mps2"] <= VY_DOT_LIMIT_MPS2)


def search_uturn(controller: str, plant: str, *, log: Callable[[str], None]) -> Cell:
    """Sharpest p (0.01 steps) passing both limits, starting from the thesis's p."""
    cache: dict[int, dict] = {}

    def run(p_centi: int) -> dict:
        if p_centi not in cache:
            cache[p_centi] = _run_cell("uturn", controller, plant, [f"path.uturn.steer_fraction={p_centi / 100}"])
            m = cache[p_centi]
            log(f"    p {p_centi / 100:.2f}: ε {m['max_deviation_m']:.3f} m, |v̇y| "
                f"{m['max_abs_vy_dot_mps2']:.2f} m/s², {m['status']} -> {'pass' if _passes(m) else 'fail'}")
        return cache[p_centi]

    p = int(round(THESIS["uturn_search"][controller][2] * 100))
    at_thesis_p = run(p)
    if _passes(at_thesis_p):
        while p < MAX_STEER_CENTI and _passes(run(p + 1)):
            p += 1
    else:
        # Fine steps down first (the thesis's p is usually close), then coarse ones; give up at
        # the floor; refine upward again after a coarse step.
        fine_steps = 0
        while p > COARSE_STEP_CENTI and not _passes(run(p)):
            step = 1 if fine_steps < FINE_STEPS_DOWN else COARSE_STEP_CENTI
            fine_steps += 1
            p -= step
        if not _passes(run(p)):
            m = run(p)
            return Cell("uturn_search", controller, plant, m["max_deviation_m"], m["max_abs_vy_dot_mps2"],
                        m["max_abs_ay_mps2"], "no_passing_radius", steer_fraction=None, radius_m=None,
                        at_thesis_p=at_thesis_p)
        while p < MAX_STEER_CENTI and p + 1 not in cache and _passes(run(p + 1)):
            p += 1
    m = run(p)
    params = load_vehicle_params()
    radius = uturn_radius_m(steer_fraction=p / 100, wheelbase_m=params.wheelbase_m, steer_max_rad=params.steer_max_rad)
    return Cell("uturn_search", controller, plant, m["max_deviation_m"], m["max_abs_vy_dot_mps2"],
                m["max_abs_ay_mps2"], m["status"], steer_fraction=p / 100, radius_m=radius,
                at_thesis_p=at_thesis_p)


@dataclasses.dataclass(frozen=True)
class CellJob:
    """One cell of the tables, as a task for the sweep engines (rcvsim.sweep_engines)."""

    index: int
    test: str
    controller: str
    plant: str


def _cell(job: CellJob, *, log: Callable[[str], None]) -> dict:
    if job.test == "uturn_search":
        return search_uturn(job.controller, job.plant, log=log).row()
    m = _run_cell(job.test, job.controller, job.plant)
    return Cell(job.test, job.controller, job.plant, m["max_deviation_m"], m["max_abs_vy_dot_mps2"],
                m["max_abs_ay_mps2"], m["status"]).row()


def run_cell_job(job: CellJob, run_root: str | None = None) -> dict:
    """A worker's task: {"index", "row"}; run_root is unused (reproduce writes no run directories)."""
    return {"index": job.index, "row": _cell(job, log=lambda text: None)}


def run_reproduction(*, plant: str, out_dir: FilePath, quiet: bool = False, workers: int = 1,
                     engine: str = "local", address: str | None = None) -> list[dict]:
    """Every cell, in the tables' order. workers > 1 or engine "ray": the cells run on the sweep
    engines (each u-turn search stays one task, it is sequential); the numbers are the same,
    each cell being the same deterministic run wherever it runs."""
    plants = ("bicycle", "mujoco") if plant == "both" else (plant,)
    log = (lambda text: None) if quiet else (lambda text: print(text, flush=True))
    try:   # before minutes of simulation, not after
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError(f"--out {out_dir}: cannot create directory ({exc.strerror})") from None
    cells = [(test, controller, plant_name) for plant_name in plants for test in TESTS
             for controller in CONTROLLER_NAMES]
    jobs = [CellJob(i, *cell) for i, cell in enumerate(cells)]
    if workers == 1 and engine == "local":
        rows = []
        for job in jobs:
            log(f"{job.test} · {job.controller} · {job.plant}")
            rows.append(_cell(job, log=log))
            log("  " + _describe(rows[-1]))
    else:
        from rcvsim.sweep_engines import run_rows

        finished: dict[int, dict] = {}

        def collect(result: dict) -> None:
            row = finished[result["index"]] = result["row"]
            log(f"{row['test']} · {row['controller']} · {row['plant']}: {_describe(row)}")

        run_rows(engine, jobs, workers=workers, on_result=collect, address=address, task=run_cell_job)
        rows = [finished[job.index] for job in jobs]
    write_json_atomic(out_dir / "reproduction.json", {"rows": rows})
    write_text_atomic(out_dir / "reproduction.md", render_markdown(rows))
    from rcvsim.review.figures import write_reproduction_figures  # matplotlib only when writing

    write_reproduction_figures(rows, out_dir)
    log(f"wrote {out_dir}/reproduction.json and reproduction.md")
    return rows


def _describe(row: dict) -> str:
    text = (f"ε {row['max_deviation_m']:.3f} m (thesis {row['thesis_deviation_m']:.2f}), "
            f"|v̇y| {row['max_abs_vy_dot_mps2']:.2f} m/s² (thesis 'ay' {row['thesis_ay_mps2']:.2f}), "
            f"true |ay| {row['max_abs_ay_mps2']:.2f} m/s², {row['status']}")
    if row["test"] == "uturn_search" and row["radius_m"] is not None:
        text = f"R {row['radius_m']:.2f} m, p {row['steer_fraction']:.2f} (thesis R {row['thesis_radius_m']:.2f} m); " + text
    return text


def render_markdown(rows: list[dict]) -> str:
    plants = sorted({r["plant"] for r in rows}, key=lambda p: ("bicycle", "mujoco").index(p))
    by = {(r["test"], r["controller"], r["plant"]): r for r in rows}
    lines = ["# Reproduction of thesis Tables 4.2 and 4.3", "",
             "Generated by `python -m rcvsim reproduce`. Thesis \"ay\" is v̇y (DESIGN.md); true lateral "
             "acceleration is shown beside it. Bicycle plant: equations as printed (m + mj, heading from "
             "eq 4.2b); MuJoCo plant: physics, MPC with the corrected model.", ""]
    head = "| test | controller | thesis | " + " | ".join(plants) + " |"
    lines += [head, "|" + " --- |" * (3 + len(plants))]
    for test in TESTS:
        for controller in CONTROLLER_NAMES:
            thesis = THESIS[test][controller]
            if test == "uturn_search":
                thesis_text = f"R {thesis[3]:.2f} m (p {thesis[2]:.2f}), ε {thesis[0]:.2f}, v̇y {thesis[1]:.2f}"
            else:
                thesis_text = f"ε {thesis[0]:.2f}, v̇y {thesis[1]:.2f}"
            cells = []
            for plant in plants:
                r = by.get((test, controller, plant))
                if r is None:
                    cells.append("—")
                    continue
                text = (f"ε {r['max_deviation_m']:.3f}, v̇y {r['max_abs_vy_dot_mps2']:.2f}, "
                        f"ay {r['max_abs_ay_mps2']:.2f}")
                if test == "uturn_search" and r["radius_m"] is not None:
                    text = f"R {r['radius_m']:.2f} m (p {r['steer_fraction']:.2f}), " + text
                elif test == "uturn_search":
                    text = f"no p >= {COARSE_STEP_CENTI / 100:.2f} passes; at p {COARSE_STEP_CENTI / 100:.2f}: " + text
                if r["status"] != "completed":
                    text += f" **{r['status']}**"
                cells.append(text)
            lines.append(f"| {test} | {controller} | {thesis_text} | " + " | ".join(cells) + " |")
    lines += ["", "## U-turn at the thesis's p", "",
              "The search above may stop at another p than the thesis's; at the thesis's own p the "
              "numbers compare directly.", "",
              "| controller | p | thesis | " + " | ".join(plants) + " |", "|" + " --- |" * (3 + len(plants))]
    for controller in CONTROLLER_NAMES:
        thesis = THESIS["uturn_search"][controller]
        cells = []
        for plant in plants:
            r = by.get(("uturn_search", controller, plant))
            if r is None or r.get("thesis_p_max_deviation_m") is None:
                cells.append("—")
                continue
            text = f"ε {r['thesis_p_max_deviation_m']:.3f}, v̇y {r['thesis_p_max_abs_vy_dot_mps2']:.2f}"
            if r["thesis_p_status"] != "completed":
                text += f" **{r['thesis_p_status']}**"
            cells.append(text)
        lines.append(f"| {controller} | {thesis[2]:.2f} | ε {thesis[0]:.2f}, v̇y {thesis[1]:.2f} | "
                     + " | ".join(cells) + " |")
    lines += ["", "## Notes", "", NOTES.rstrip("\n"), "", "## Real vehicle with delays (Table 4.4, claim 5)", "",
              REAL_VEHICLE_NOTES]
    return "\n".join(lines) + "\n"


NOTES = """\
How to read this table, and why cells differ from the thesis:

* Equations. On the bicycle plant the thesis's tables are reproduced with its equations as
  printed: mass m + mj = 625 kg and heading integrated with the kinematic relation eq 4.2b, in
  the plant and in the dynamic MPC alike, forward Euler at Ts = 0.03 s. Only this version
  reproduces the thesis's u-turn v̇y values (at the thesis's p the dynamic MPCs come within
  0.04 m/s²). With the corrected heading (integrated from the yaw-rate state, DESIGN.md) the
  kinematic MPCs, whose model turns the heading with the steering instantly, enter a steering
  limit cycle at the thesis's rate limits
  (`python -m rcvsim run uturn --plant bicycle --controller kinematic-2ws`).
* Geometry is rcvsim's where the thesis gives none (each scenario file's `notes` says what and
  why). Every test starts at rest, as the thesis's did; the straights before the curves are long
  enough (120-200 m) for the speed to settle after the overshoot the 0.72 s horizon and the
  0.9 m/s³ jerk limit cause, because otherwise the deviation depends mostly on where in that
  overshoot the curve begins. The u-turn is a step-curvature half circle after 150 m; the s-turn
  two 50 m-radius curves with 30 m clothoids (the extent of thesis Figure 4.14); the downhill
  u-turn a clothoid u-turn (R 18.45 m, 20 m transitions) on a plane falling 10 % along the entry.
* s-turn: ε and v̇y are 2-7x below the thesis's. Both scale with how fast the curvature
  changes, which the thesis does not give; rcvsim keeps the extent of Figure 4.14 (R 50 m,
  30 m clothoids). With R 25 m and 15 m clothoids all eight values come within ~2x of the
  thesis's (ε 0.021-0.055 m, v̇y 0.17-0.70 m/s²), but that s-turn asks 8.3 m/s² of lateral
  acceleration at 50 kph (0.94 mu g), which is no comfort test and no fair test of a
  friction-limited car. The u-turn cells, where the geometry is fully specified, match v̇y
  closely.
* Reference generation. §4.1.4 applies eq 4.3-4.6 to the selected points (every zeta-th, eq
  4.7), so the heading reference is the chord to the next selected point and the yaw-rate and
  steering references come from the heading change between successive chords
  (mpc.reference, differences="horizon"). A curvature step then reaches the MPC as a two-sample
  ramp placed by where the step lies between the samples. Taking the differences between
  neighbouring 0.01 m path points instead makes the steering reference a step up to one control
  period late, and the u-turn results jump with the sub-step (0.41 m) position of the curve
  start: moving the curve start by 0.05-0.40 m changed the dynamic 2WS deviation at p = 0.47
  between 0.42 and 0.66 m and the 4WS v̇y between 1.07 and 1.92 m/s²; with the chord references
  the same shifts move ε by < 0.04 m and v̇y by < 0.08 m/s².
* U-turns and claim 1. At the thesis's p (table above) the dynamic MPCs match the thesis
  (dynamic 2WS ε 0.312 m against 0.30, v̇y 1.33 against 1.34; dynamic 4WS 0.240 against 0.26,
  1.27 against 1.32), but at matching ε the kinematic MPCs' v̇y is 10-18 % lower (2WS 1.31
  against 1.46, 4WS 1.21 against 1.47), so their v̇y limit binds later. The kinematic 2WS MPC
  passes up to p 0.48, R 17.28 m, 6.3 % below the thesis's 18.45 m; the dynamic 2WS one, whose
  ε crosses 0.3 m between p 0.46 and 0.47, stops at 0.46; so claim 1 (dynamic sharper than
  kinematic) holds for 4WS only. The kinematic peak comes at turn-in, where the steering,
  ramping at its rate limit, overshoots the reference and reverses. One rate-limited step
  (4.5 mrad at 0.15 rad/s) is worth 0.36 m/s² of v̇y (Cf / m = 80 m/s² per rad), so the
  thesis's 1.46 is about one steering increment from rcvsim's 1.32, and the peak is not
  monotonic in the rate limit (kinematic 2WS at p 0.45: 1.32, 1.43, 1.48, 1.34, 1.39 m/s² at
  0.15, 0.16, 0.17, 0.18, 0.20 rad/s) nor in p (a second reversal after the turn switches on
  at p 0.47). About 65 other readings of the thesis were run and measured; none closes the gap
  without spoiling the dynamic MPCs' match. MPC side: linearisation point and speed, the initial
  error from the closest 0.01 m point or an exact projection, the rate bounds of eq 2.7/2.21
  read five ways, the input after Hc (held error, held input, zero error), cost bounds, affine
  terms, reference lags and zeta rounding, references between neighbouring path points, OSQP
  against DAQP. Plant side: which yaw rate enters eq 4.2a/4.2e and the slip angles, psi(k) or
  psi(k+1) in eq 4.2c/d, in-place sequential updates, drag and rolling resistance, the 5 m/s
  hand-over, a finer integration step, a one-period input delay. Geometry and measurement:
  lead-ins of 90-250 m including Figure 4.3's ~90/90 m, sub-metre shifts of the curve start, a
  30 m/s³ jerk limit, which sample's v̇y is recorded. The dynamic 2WS pass at 0.30 m is close
  to chance: shifting the curve start by up to 0.4 m moves its ε at p 0.47 between 0.297 and
  0.336 m. Its turn-in is what limits it: the 0.14 rad/s steering ramp takes 0.8 s, longer
  than the 0.72 s horizon (Hp 60 instead of 24, a test only, brings ε at p 0.47 from 0.31 to
  0.20 m), and in the arc a ~0.06 m offset remains because the references (vy = 0, heading
  along the path) contradict steady cornering with side slip.
* Sensor noise: the MPCs get the noisy state directly (no estimator, as in the thesis). Heading
  noise (sigma 0.018 rad) is what hurts: with the printed equations the dynamic 2WS MPC at
  0.10 rad/s drifts into growing oscillations (with the scenario's seed it leaves the road;
  with heading noise alone too, with every other noise source alone it does not);
  on plants with yaw dynamics they leave the road (corrected bicycle: all but the dynamic
  4WS MPC, which keeps ε 0.27 m; MuJoCo: all four). Claim 4
  (with noise the kinematic MPC keeps ε lower than the dynamic) holds for 2WS on the printed
  bicycle plant.
* Bicycle plant below 5 m/s (a plant fix that moved the sensor-noise row). The plant used to
  drive eq 4.1 below 5 m/s with vy = 0 and hand the dynamic model vy = 0 at the switch, so vy
  jumped by the whole side slip in one step (0.18 m/s at δf 0.1, 5 m/s; `rcv_track_15kph` at
  5 m/s: max |v̇y| 13.8 m/s², off road, now 1.9 m/s², completed). Below 5 m/s vy and r now
  sit at the dynamic model's equilibrium (its lateral modes, time constant m vx / (Cf + Cr)
  <= 0.03 s, are faster than the step there; this tends to the kinematic bicycle at the CoG as
  vx -> 0), so the hand-over is continuous both ways (rcvsim/plants/bicycle.py). Every test
  starts at rest on a straight, so the clean cells, which do not steer below 5 m/s, are
  unchanged to the last digit. With sensor noise the MPCs steer
  during the 3.4 s start-up, the plant now moves differently there, and the noisy closed loop
  then follows another realisation: ε of the scenario's seed before -> after, kinematic 2WS
  0.367 -> 0.170, kinematic 4WS 0.102 -> 0.105, dynamic 4WS 0.166 -> 0.153 m (v̇y 1.12 -> 1.07,
  1.31 -> 1.45, 1.70 -> 1.52), dynamic 2WS off road either way. Over seeds 0-7 the spread is
  larger than the change: kinematic 2WS ε 0.20-0.46 m (mean 0.31) before, 0.17-0.32 (0.25)
  after; kinematic 4WS 0.075-0.148 (0.117) and 0.105-0.167 (0.133); dynamic 4WS 0.120-0.190
  (0.154) and 0.117-0.199 (0.156); dynamic 2WS off road with 8 and 7 of the 8 seeds.
* MuJoCo column: the same controllers, tunings and corrected prediction models on the MuJoCo
  RCV with friction-limited tyres (mu 0.9). The 50 kph u-turns of the thesis need 10.5-16 m/s²
  of lateral acceleration, beyond mu g = 8.8 m/s², so no tyre can make them; the u-turn search
  therefore ends at radii of ~50 m, where max |v̇y| <= 1.47 m/s² holds. The kinematic MPCs leave
  the road in every MuJoCo test (their limit cycle, see above); the dynamic ones complete the
  clean s-turn. No prediction model has the tyres' lateral relaxation length (0.4 m, a lag of
  ~0.03 s at 14 m/s), and with the s-turn tuning (rear-steer weight 1) the dynamic 4WS MPC is
  only marginally stable against it: started 5 cm off a straight it settles into a 3 Hz steering
  limit cycle of +-25 mrad at its 0.12 rad/s rate limit (`run sturn --plant mujoco --controller
  dynamic-4ws --set start.lateral_offset_m=0.05`); with a 0.05 m relaxation length, or with the
  u-turn tuning's rear-steer weight 10000, the offset decays. The clean s-turn never excites it
  because the car starts exactly on a straight path.
* What moved from commit 7c8c2d3 to b3d0f84 (both OSQP), and why. The thesis's scenarios keep
  the thesis's settings: constant speed (`speed_profile` stays `constant`), their own tunings
  (the default tunings of assets/rcv/tuning.yaml reach no thesis cell), `actuator_model` and
  `delay_compensation` off, no latency; the RCV track scenarios state `conditioning: thesis`.
  None of these options moves a cell (checked: the bicycle column with the new code before the
  plant fixes was identical to the last digit). Two plant fixes moved 20 of the 32 cells; every
  status and every searched p is unchanged:
  - The bicycle plant's hand-over below 5 m/s (see the note above) moved the sensor-noise row
    only, the one row whose MPCs steer during the start-up: kinematic 2WS ε 0.367 -> 0.170 m
    (v̇y 1.12 -> 1.07), kinematic 4WS 0.102 -> 0.105 (1.31 -> 1.45), dynamic 4WS 0.166 ->
    0.153 (1.70 -> 1.52), dynamic 2WS off road either way (4.83 -> 4.96 at departure).
  - The MuJoCo observation's pose, which used to be read before the last 5 ms physics sub-step
    while the velocities were read after it (0.07 m of position at 13.89 m/s; now both after),
    moved every MuJoCo cell. It alone did: the MuJoCo table measured right after that fix is
    identical, cell for cell and digit for digit, to this one, so the later adaptive
    wheel-surface mesh (sectioned by how the surface bends, within 0.03 mm) moved nothing.
    Completed cells: u-turn search dynamic 2WS ε 0.255 -> 0.241 m (v̇y 1.43 -> 1.41), dynamic
    4WS 0.179 -> 0.168 (1.39 -> 1.42); s-turn dynamic 2WS 0.008 -> 0.011 (0.19 both), dynamic
    4WS 0.069 -> 0.060 (1.17 -> 1.21). The off-road cells (the kinematic MPCs everywhere, every
    MPC with noise or on the downhill u-turn) report ε and v̇y up to the moment the car left the
    road, which shift with any change of the trajectory: ε by 0.01-0.74 m (s-turn kinematic
    2WS 4.88 -> 5.46 m the most) and v̇y by up to 2.1 m/s² (u-turn kinematic 4WS 10.26 ->
    12.37).
* What moved when DAQP became the default QP solver (issue 11; the tables up to b3d0f84 were
  solved by OSQP, which stops at eps 1e-5, DAQP solves each QP exactly). OSQP's and DAQP's
  commands differ by up to ~2e-3 (rad, m/s²) a step, and the closed loop carries that on. No
  status moved; two searched p moved by one step, to where the exact QP solution puts them:
  - u-turn search, bicycle: kinematic 2WS p 0.50 -> 0.48 (R 16.59 -> 17.28 m; at p 0.49 ε is
    0.251 m with OSQP and 0.305 m with DAQP, over the 0.3 m limit) and dynamic 4WS p 0.69 ->
    0.70 (R 11.97 -> 11.79 m; at p 0.70 v̇y 1.475 with OSQP, over 1.47, and 1.427 with DAQP).
    OSQP at eps 1e-9 gives DAQP's numbers on these runs (ε 0.3053 and 0.2327 m, v̇y 1.416 and
    1.427 m/s², equal to 1e-4): the old cells were OSQP's tolerance, not the controller.
  - sensor-noise s-turn, bicycle: kinematic 2WS ε 0.170 -> 0.262 m, kinematic 4WS 0.105 ->
    0.111, dynamic 4WS 0.153 -> 0.169 (v̇y 1.52 -> 1.48). These runs follow any change of the
    commands at rounding level (OSQP at eps 1e-9 gives kinematic 2WS 0.381 m, dynamic 4WS
    0.168): like the spread over seeds above, the kinematic 2WS cell is a sample from
    ~0.17-0.38 m, and claim 4 holds across it.
  - the other completed bicycle cells: ε by at most 0.003 m (u-turn kinematic 4WS 0.228 ->
    0.225), v̇y by at most 0.16 m/s² (downhill u-turn kinematic 2WS 0.59 -> 0.76; u-turn
    kinematic 4WS 1.18 -> 1.06, dynamic 2WS 1.16 -> 1.20); at the thesis's p ε by <= 0.002 m
    and v̇y by <= 0.03 m/s². The true ay (max |ay|) of those cells by at most 0.7 m/s² (u-turn
    kinematic 2WS 13.77 -> 13.07, at its new p), of the sensor-noise s-turn by up to 0.44 m/s²
    (kinematic 2WS 5.81 -> 6.25); its off-road dynamic 2WS cell ε 4.96 -> 4.92 m, ay 6.5 ->
    12.0 m/s² (a sample of the departure).
  - MuJoCo, completed cells: u-turn search dynamic 2WS and 4WS and s-turn dynamic 2WS unchanged
    to the printed digit (at the thesis's p, where both leave the road, ε by <= 0.004 m); s-turn dynamic 4WS ε 0.060 -> 0.064 m (v̇y 1.21 -> 1.29, ay 5.54 ->
    5.60). That MPC is only marginally stable against the tyres' relaxation there (above) and
    follows rounding-level changes: DAQP with its own factorisation of H gave 0.061 m (v̇y 1.21),
    the backend's LAPACK factorisation (mpc.solvers.DaqpBackend; commands within 2e-12 a
    period, 2e-8 at single periods) 0.064. The bicycle column is the same to the printed digit either way. The off-road cells
    report the run up to the departure and move as any trajectory change moves them: ε by up
    to 0.99 m (sensor-noise kinematic 4WS 4.74 -> 5.73), v̇y by up to 4.9 m/s² (s-turn
    kinematic 4WS 8.79 -> 3.86).
* ε is the distance from the CoG to the reference polyline; v̇y and the true ay are sampled every
  control step.
"""


REAL_VEHICLE_NOTES = """\
Table 4.4 (K2WS on the RCV, Ts 0.05 s, Hp 5, Hc 4: ε 0.50 m at 10 kph, 1.20 m at 15 kph, a
ratio of 2.4, "the RCV oscillates around the path" at 15 kph) and claim 5 (Hp 5 oscillates at
15 kph; longer horizons remove it) come from a car with delays the simulation had not: GNSS
latency, CAN and actuator dead time. `noise.latency_s` and `noise.actuation_delay_s` add them;
`python tools/real_vehicle_delays.py [--plant mujoco]` runs `rcv_track_10kph` and
`rcv_track_15kph` (sensor noise on, start 3 m off) at Hp 5, 10 and 20 (Hc = Hp - 1, the
thesis's weights) for a sensor-latency sweep and for one stated car, and writes
docs/real_vehicle_delays.md (bicycle plant) and docs/real_vehicle_delays_mujoco.md. The stated
car: GNSS 0.10 s (RTK receivers deliver 10-20 Hz fixes 0.05-0.2 s old; the middle) plus 0.05 s
from the steering command to the corner actuator (CAN cycle and actuator response, 0.02-0.1 s;
the middle), 0.15 s in all. ε is the max deviation from path s >= 50 m (after the 3 m approach,
which the thesis leaves out too); oscillation is the amplitude of the largest 0.1-2 Hz sinusoid
of δf - δf_ref (rcvsim.oscillation), since the rms δf rate (0.3-0.45 rad/s in every run, near
the 0.48 rad/s limit) is sensor-noise chatter.

ε at 10 / 15 kph [m] and the 15 kph oscillation [mrad], bicycle plant:

| delay | Hp 5 | Hp 10 | Hp 20 |
| --- | --- | --- | --- |
| none | 0.07 / 0.08, 11 | 0.08 / 0.08, 31 | 0.11 / 0.11, 43 |
| latency 0.05 s | 0.08 / 0.08, 12 | 0.08 / 0.81, 232 | 0.12 / 0.30, 58 |
| latency 0.10 s | 0.07 / 0.08, 17 | 0.07 / 2.30, 272 | 0.24 / 0.46, 144 |
| latency 0.15 s | 0.07 / 0.23, 24 | 0.10 / 3.35, 284 | 0.29 / 0.79, 221 |
| latency 0.17 s | 0.07 / 2.08, 261 | 0.10 / 4.24, 275 | 0.30 / 1.04, 241 |
| latency 0.20 s | 0.07 / 4.97 off road | 0.47 / 4.97 off road | 0.47 / 1.45, 265 |
| car (0.10 + 0.05 s) | 0.07 / 0.09, 23 | 0.10 / 3.32, 274 | 0.27 / 0.80, 239 |
| car, delay_compensation: predict | 0.09 / 0.11, 17 | 0.10 / 0.67, 102 | 0.17 / 0.23, 68 |

* Claim 5, first half (Hp 5 oscillates at 15 kph): reproduces with a latency at the top of the
  GNSS range, not below. Without delay nothing oscillates. At Hp 5 the 15 kph loop loses
  stability between 0.16 s (ε 0.37 m) and 0.17 s of latency (ε 2.08 m, 261 mrad at 0.22 Hz,
  the steering swinging between its limits) while the 10 kph loop keeps ε 0.07 m up to 0.2 s.
  On MuJoCo the threshold lies between 0.17 s (ε 0.16 m) and 0.20 s (2.09 m, 256 mrad). With
  the stated car's 0.15 s Hp 5 does not oscillate on either plant (ε 0.09 / 0.16 m at 15 kph).
  The oscillation a latency produces is a limit cycle of ~2 m, not the thesis's 1.2 m.
* Claim 5, second half (longer horizons remove it): does not reproduce; the opposite holds.
  With the thesis's weights the longer horizons oscillate at smaller latencies: at 15 kph Hp 10
  from 0.05 s, Hp 20 from 0.10 s, and on MuJoCo (whose steering servo lag and tyre relaxation
  no prediction model has) both already without delay (ε 1.09 and 0.51 m, 142 and 190 mrad;
  Hp 5 0.11 m, 14 mrad). Part of it is the larger summed position weight: with q scaled by
  5/20, Hp 20 at 0.10 s drops from 144 to 39 mrad (Hp 5: 17), at 0.15 s it does not (212
  against 221). What lets a long horizon work is predicting through the known delay: with the
  stated car Hp 20 goes from ε 0.80 to 0.23 m on the bicycle plant and from 1.70 to 0.72 m on
  MuJoCo, where the unmodelled lags remain.
* Table 4.4's 2.4 ratio: not reproduced. At Hp 5 the ratio goes from 1.0 (no delay) through 1.2
  (0.10 s) and 3.4 (0.15 s) to 29 (0.17 s): it passes 2.4 between 0.10 and 0.15 s only as the
  15 kph ε grows from 0.08 to ~0.2 m while the 10 kph ε stays at 0.07 m. No latency up to
  0.2 s moves the 10 kph ε above 0.08 m at Hp 5 on either plant, against the thesis's 0.50 m
  (and its 0.25 and 0.15 m on the straights, which read as steady offsets: a steering offset,
  the bank on a kinematic model, recording error; a delay makes none). Hp 20 gives like
  magnitudes (bicycle 0.29 / 0.79 m at 0.15 s, ratio 2.7; MuJoCo 0.56 / 1.71 m, 3.1), but the
  thesis ran Hp 5.
* Lateral acceleration: at Hp 5 with the stated car max |true ay| is 1.20 / 2.72 m/s² (bicycle)
  and 0.99 / 2.18 (MuJoCo) against Table 4.4's 1.02 / 2.75; the noise chatter sets it in every
  row (without delay 1.14 / 2.02 and 1.01 / 1.75).
* So the two rcv_track scenarios keep no latency by default (none reproduces Table 4.4);
  `--set noise.latency_s=0.1 --set noise.actuation_delay_s=0.05` runs the stated car. The
  MuJoCo numbers predate the fix of its one-sub-step-late pose report (issue 9).
"""
