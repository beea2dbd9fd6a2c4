"""The friction map's outcome per cell (docs/studies/friction_map/outcomes.md), from the
study's results.csv as `make docs-studies` copies it: one row per controller, speed reference
and friction, one column per speed, each cell the run's outcome (C = completed, with its max ε
in metres; otherwise its status). Rows whose cells are all alike across the frictions, then
across the speed references, are merged, so the table stays as short as the result allows.

    python tools/friction_map_table.py [--study docs/studies/friction_map]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from rcvsim.util.provenance import PROVENANCE_PREFIX, provenance_line

ROOT = Path(__file__).resolve().parents[1]
COMMAND = "python tools/friction_map_table.py"
STATUS_SHOWN = {"off_road": "off"}


def _cell(row: dict) -> str:
    if row["status"] == "completed":
        return f"C {float(row['max_deviation_m']):.3f}"
    return STATUS_SHOWN.get(row["status"], row["status"].replace("_", " "))


def _ordered(values) -> list:
    return list(dict.fromkeys(values))


def outcome_rows(rows: list[dict]) -> tuple[list[str], list[tuple[str, str, str, list[str]]]]:
    """(the speed columns, [(controller, speed reference, friction, cells)]) with the merges."""
    speeds = sorted(_ordered(r["speed_mps"] for r in rows), key=float)
    kinds = _ordered(r["speed_profile.kind"] for r in rows)
    frictions = sorted(_ordered(r["road.friction"] for r in rows), key=float)
    cells = {(r["controller"], r["speed_profile.kind"], r["road.friction"], r["speed_mps"]): _cell(r) for r in rows}
    table = []
    for controller in _ordered(r["controller"] for r in rows):
        per_kind = {}
        for kind in kinds:
            lines = [(f"{float(mu):g}", [cells.get((controller, kind, mu, v), "–") for v in speeds])
                     for mu in frictions]
            if all(line[1] == lines[0][1] for line in lines):
                lines = [("every μ", lines[0][1])]
            per_kind[kind] = lines
        if len(kinds) > 1 and all(per_kind[k] == per_kind[kinds[0]] for k in kinds):
            per_kind = {" and ".join(kinds): per_kind[kinds[0]]}
        table += [(controller, kind, mu, line) for kind, lines in per_kind.items() for mu, line in lines]
    return [f"{float(v):g} m/s" for v in speeds], table


def markdown(rows: list[dict], *, sweep_provenance: str) -> str:
    speeds, table = outcome_rows(rows)
    lines = ["# Friction map: the outcome of each cell", "", provenance_line(COMMAND), "",
             "From the study's results.csv (`scenarios/sweeps/friction_map.yaml`), whose sweep says: "
             f"{sweep_provenance}",
             "", "C = completed, with the run's max ε in metres; off = off the road; any other status by name.", "",
             "| controller | speed reference | μ \\\\ v | " + " | ".join(speeds) + " |",
             "|---|---|---|" + "---|" * len(speeds)]
    last = (None, None)
    for controller, kind, mu, cells in table:
        shown = ("" if controller == last[0] else controller, "" if (controller, kind) == last else kind)
        lines.append(f"| {shown[0]} | {shown[1]} | {mu} | " + " | ".join(cells) + " |")
        last = (controller, kind)
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, default=ROOT / "docs" / "studies" / "friction_map")
    args = parser.parse_args()
    with (args.study / "results.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    summary = (args.study / "summary.md").read_text().splitlines()
    sweep_provenance = next((ln.strip("_") for ln in summary if ln.startswith(PROVENANCE_PREFIX)),
                            "(no provenance line)")
    (args.study / "outcomes.md").write_text(markdown(rows, sweep_provenance=sweep_provenance))


if __name__ == "__main__":
    main()
