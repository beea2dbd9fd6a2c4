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
import json
from collections.abc import Callable
from pathlib import Path as FilePath

from mpc.params import load_vehicle_params
from rcvsim.inputs.scenario import CONTROLLER_NAMES, load_scenario
from rcvsim.paths.path import uturn_radius_m
from rcvsim.pipeline.session import simulate
from rcvsim.util.config import ScenarioError
from rcvsim.util.files import write_json_atomic, write_text_atomic
from rcvsim.util.provenance import provenance, provenance_line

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
    # The thesis's reference step (eq 4.7) whatever a scenario file says: the table is the thesis's.
    return (["equations=printed"] if plant == "bicycle" else []) + ["mpc.reference_step=thesis"]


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
    """One cell of the tables, as a task for the sweep engines (rcvsim.studies.sweep.engines)."""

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
        from rcvsim.studies.sweep.engines import run_rows

        finished: dict[int, dict] = {}

        def collect(result: dict) -> None:
            row = finished[result["index"]] = result["row"]
            log(f"{row['test']} · {row['controller']} · {row['plant']}: {_describe(row)}")

        run_rows(engine, jobs, workers=workers, on_result=collect, address=address, task=run_cell_job)
        rows = [finished[job.index] for job in jobs]
    command = f"python -m rcvsim reproduce --plant {plant} --out {out_dir}"
    previous = _previous_table(out_dir / "reproduction.json")
    write_json_atomic(out_dir / "reproduction.json", {"provenance": provenance(command), "rows": rows})
    notes_path = out_dir / "reproduction_notes.md"
    notes = notes_path.read_text(encoding="utf-8") if notes_path.is_file() else None
    write_text_atomic(out_dir / "reproduction.md", render_markdown(rows, command=command, previous=previous,
                                                                    notes=notes))
    from rcvsim.review.figures import write_reproduction_figures  # matplotlib only when writing

    write_reproduction_figures(rows, out_dir)
    log(f"wrote {out_dir}/reproduction.json and reproduction.md")
    return rows


def _previous_table(path: FilePath) -> dict | None:
    """The table this run replaces ({"provenance", "rows"}), None if there is none or it is not one."""
    try:
        table = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(table, dict) or not isinstance(table.get("rows"), list):
        return None
    return table


def _describe(row: dict) -> str:
    text = (f"ε {row['max_deviation_m']:.3f} m (thesis {row['thesis_deviation_m']:.2f}), "
            f"|v̇y| {row['max_abs_vy_dot_mps2']:.2f} m/s² (thesis 'ay' {row['thesis_ay_mps2']:.2f}), "
            f"true |ay| {row['max_abs_ay_mps2']:.2f} m/s², {row['status']}")
    if row["test"] == "uturn_search" and row["radius_m"] is not None:
        text = (f"R {row['radius_m']:.2f} m, p {row['steer_fraction']:.2f} "
                f"(thesis R {row['thesis_radius_m']:.2f} m); " + text)
    return text


def render_markdown(rows: list[dict], *, command: str, previous: dict | None = None,
                    notes: str | None = None) -> str:
    """docs/reproduction.md from the rows; command: what made them (its provenance line);
    previous: the table they replace (reproduction.json's content), whose moved cells are listed;
    notes: reproduction_notes.md's text, whose entry for the previous table says why they moved."""
    plants = sorted({r["plant"] for r in rows}, key=lambda p: ("bicycle", "mujoco").index(p))
    by = {(r["test"], r["controller"], r["plant"]): r for r in rows}
    lines = ["# Reproduction of thesis Tables 4.2 and 4.3", "", provenance_line(command), "",
             "Thesis \"ay\" is v̇y (docs/design.md); true lateral "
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
            cells = [_cell_text(by.get((test, controller, plant))) for plant in plants]
            lines.append(f"| {test} | {controller} | {thesis_text} | " + " | ".join(cells) + " |")
    lines += ["", "## U-turn at the thesis's p", "",
              "The search above may stop at another p than the thesis's; at the thesis's own p the "
              "numbers compare directly.", "",
              "| controller | p | thesis | " + " | ".join(plants) + " |", "|" + " --- |" * (3 + len(plants))]
    for controller in CONTROLLER_NAMES:
        thesis = THESIS["uturn_search"][controller]
        cells = [_thesis_p_text(by.get(("uturn_search", controller, plant))) for plant in plants]
        lines.append(f"| {controller} | {thesis[2]:.2f} | ε {thesis[0]:.2f}, v̇y {thesis[1]:.2f} | "
                     + " | ".join(cells) + " |")
    lines += ["", "Why cells differ from the thesis, which change moved which cell each time this table changed "
              "(its section \"What moved\"), and the real vehicle with delays (Table 4.4, claim 5): "
              "[reproduction_notes.md](reproduction_notes.md)."]
    if previous is not None:
        lines += _moved_section(rows, previous, notes=notes)
    return "\n".join(lines) + "\n"


def _cell_text(r: dict | None) -> str:
    """A cell of the main table as printed ("—" for a cell not run)."""
    if r is None:
        return "—"
    text = f"ε {r['max_deviation_m']:.3f}, v̇y {r['max_abs_vy_dot_mps2']:.2f}, ay {r['max_abs_ay_mps2']:.2f}"
    if r["test"] == "uturn_search" and r["radius_m"] is not None:
        text = f"R {r['radius_m']:.2f} m (p {r['steer_fraction']:.2f}), " + text
    elif r["test"] == "uturn_search":
        text = f"no p >= {COARSE_STEP_CENTI / 100:.2f} passes; at p {COARSE_STEP_CENTI / 100:.2f}: " + text
    if r["status"] != "completed":
        text += f" **{r['status']}**"
    return text


def _thesis_p_text(r: dict | None) -> str:
    """A cell of the u-turn at the thesis's p as printed."""
    if r is None or r.get("thesis_p_max_deviation_m") is None:
        return "—"
    text = f"ε {r['thesis_p_max_deviation_m']:.3f}, v̇y {r['thesis_p_max_abs_vy_dot_mps2']:.2f}"
    if r["thesis_p_status"] != "completed":
        text += f" **{r['thesis_p_status']}**"
    return text


def _moved_section(rows: list[dict], previous: dict, *, notes: str | None) -> list[str]:
    """The printed cells that differ from the previous table's, old -> new, and which change
    moved them and why: the lead of the notes' entry for the commit that made the previous table
    (written by hand, as no table can tell a cause), quoted here."""
    old = {(r.get("test"), r.get("controller"), r.get("plant")): r for r in previous["rows"] if isinstance(r, dict)}
    commit = (previous.get("provenance") or {}).get("commit", "unknown")
    moved = []
    for r in rows:
        before = old.get((r["test"], r["controller"], r["plant"]))
        for what, render in (("", _cell_text), (" at the thesis's p", _thesis_p_text)):
            try:
                was = render(before)
            except (KeyError, TypeError):   # a row of an older layout: shown as not comparable
                was = "(not comparable)"
            now = render(r)
            if was != now:
                moved.append(f"* {r['test']} · {r['controller']} · {r['plant']}{what}: {was} -> {now}")
    lines = ["", f"## What moved against the table this one replaced (commit {commit})", ""]
    lead = _notes_entry_lead(notes, commit=commit)
    why = (f"Which change moved them and why ([reproduction_notes.md](reproduction_notes.md), its entry against "
           f"commit {commit}): {lead}" if lead else
           f"reproduction_notes.md has no entry against commit {commit} yet: which change moved them and why "
           "belongs there, in the section \"What moved\".")
    if moved:
        return lines + [f"{len(moved)} printed cells moved.", "", why, "", *moved]
    # No printed cell moved: say whether the digits the table does not print did (reproduction.json).
    unprinted = sum(old.get((r["test"], r["controller"], r["plant"])) != r for r in rows)
    if unprinted == 0 and len(old) == len(rows):
        still = (f"Why ([reproduction_notes.md](reproduction_notes.md), its entry against commit {commit}): "
                 f"{lead}")
        return lines + ["No cell moved, printed or not: every row of reproduction.json equals the replaced "
                        "table's."] + (["", still] if lead else [])
    return lines + [f"No printed cell moved; {unprinted} rows moved in digits the table does not print "
                    "(reproduction.json).", "", why]


def _notes_entry_lead(notes: str | None, *, commit: str) -> str | None:
    """The first paragraph of the notes' bullet "* What moved against commit <commit>", on one
    line (its sub-bullets, the cells with their numbers, are listed here anyway)."""
    if not notes:
        return None
    lines = notes.splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith(f"* What moved against commit {commit}")), None)
    if start is None:
        return None
    lead = [lines[start][2:]]
    for line in lines[start + 1:]:
        if not line.startswith("  ") or line.lstrip().startswith("- "):
            break
        lead.append(line.strip())
    return " ".join(lead)
