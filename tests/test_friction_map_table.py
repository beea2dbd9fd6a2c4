"""tools/friction_map_table.py: the friction map's outcome per cell, made from results.csv (so
docs/studies.md no longer carries a hand-copied table), with its rows merged only where every
cell agrees."""

from __future__ import annotations

import csv
from pathlib import Path

from tool_modules import load_tool

ROOT = Path(__file__).resolve().parent.parent


TOOL = load_tool("friction_map_table")


def _row(controller, kind, speed, mu, status, eps=1.0):
    return {"controller": controller, "speed_profile.kind": kind, "speed_mps": str(speed), "road.friction": str(mu),
            "status": status, "max_deviation_m": str(eps)}


def test_rows_merge_only_where_every_cell_agrees():
    rows = [_row(c, k, v, mu, "off_road") for c in ("kinematic-2ws",) for k in ("constant", "limit")
            for v in (8.0, 16.0) for mu in (0.5, 1.0)]
    rows += [_row("dynamic-4ws", k, v, mu, "completed" if (k, v) != ("limit", 16.0) or mu == 1.0 else "stalled",
                  0.0614) for k in ("constant", "limit") for v in (8.0, 16.0) for mu in (0.5, 1.0)]
    speeds, table = TOOL.outcome_rows(rows)
    assert speeds == ["8 m/s", "16 m/s"]
    assert table[0] == ("kinematic-2ws", "constant and limit", "every μ", ["off", "off"])
    assert ("dynamic-4ws", "constant", "every μ", ["C 0.061", "C 0.061"]) in table
    # The limit rows differ at 16 m/s: one a friction, the status by name.
    assert ("dynamic-4ws", "limit", "0.5", ["C 0.061", "stalled"]) in table
    assert ("dynamic-4ws", "limit", "1", ["C 0.061", "C 0.061"]) in table


def test_the_document_reads_the_committed_study(tmp_path):
    study = ROOT / "docs" / "studies" / "friction_map"
    with (study / "results.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    text = TOOL.markdown(rows, sweep_provenance="made at commit x")
    assert text.startswith("# Friction map: the outcome of each cell\n\n_Made by `python tools/friction_map_table.py`")
    # Each controller at least one row, each row its three speeds.
    body = [ln for ln in text.splitlines() if ln.startswith("| ") and not ln.startswith("| controller")]
    assert len(body) >= 4
    assert all(ln.count("|") == 7 for ln in body)
