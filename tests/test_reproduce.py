"""`reproduce`: the table's shape, the u-turn search, and the files written."""

from __future__ import annotations

import json

import pytest

import rcvsim.studies.reproduce as reproduce
from rcvsim.cli import main

ROW_KEYS = {"test", "controller", "plant", "max_deviation_m", "max_abs_vy_dot_mps2", "max_abs_ay_mps2",
            "thesis_deviation_m", "thesis_ay_mps2"}
UTURN_KEYS = ROW_KEYS | {"steer_fraction", "radius_m", "thesis_radius_m", "thesis_p_max_deviation_m",
                         "thesis_p_max_abs_vy_dot_mps2", "thesis_p_status"}


@pytest.fixture
def one_controller(monkeypatch):
    """Reproduce only the dynamic-4ws column of the u-turn and downhill rows (fast)."""
    monkeypatch.setattr(reproduce, "TESTS", ("uturn_search", "downhill_uturn"))
    monkeypatch.setattr(reproduce, "CONTROLLER_NAMES", ("dynamic-4ws",))


def test_reproduce_bicycle_writes_json_and_markdown(tmp_path, one_controller, capsys):
    assert main(["reproduce", "--plant", "bicycle", "--out", str(tmp_path), "--quiet"]) == 0
    rows = json.loads((tmp_path / "reproduction.json").read_text())["rows"]
    assert [(r["test"], r["controller"], r["plant"]) for r in rows] == [
        ("uturn_search", "dynamic-4ws", "bicycle"), ("downhill_uturn", "dynamic-4ws", "bicycle")]
    assert set(rows[0]) >= UTURN_KEYS and set(rows[1]) >= ROW_KEYS
    uturn = rows[0]
    # Thesis Table 4.3: the dynamic 4WS MPC's sharpest u-turn is 12.33 m (p 0.67); within 10 %.
    assert uturn["thesis_radius_m"] == 12.33
    assert uturn["radius_m"] == pytest.approx(12.33, rel=0.10)
    # The searched radius satisfies both of the thesis's limits.
    assert uturn["max_deviation_m"] <= 0.3 and uturn["max_abs_vy_dot_mps2"] <= 1.47
    assert rows[1]["max_deviation_m"] < 0.1
    text = (tmp_path / "reproduction.md").read_text()
    assert "| uturn_search | dynamic-4ws | R 12.33 m (p 0.67), ε 0.26, v̇y 1.32 |" in text
    # At the thesis's own p the dynamic 4WS MPC is within 0.03 m and 0.1 m/s² of Table 4.3.
    assert uturn["thesis_p_max_deviation_m"] == pytest.approx(0.26, abs=0.03)
    assert uturn["thesis_p_max_abs_vy_dot_mps2"] == pytest.approx(1.32, abs=0.1)
    assert (f"| dynamic-4ws | 0.67 | ε 0.26, v̇y 1.32 | ε {uturn['thesis_p_max_deviation_m']:.3f}, "
            f"v̇y {uturn['thesis_p_max_abs_vy_dot_mps2']:.2f} |") in text
    assert (tmp_path / "reproduction_radius.png").is_file()


def test_search_stops_at_the_floor_when_nothing_passes(monkeypatch):
    calls = []

    def never_passes(test, controller, plant, extra=()):
        calls.append(extra[0])
        return {"status": "off_road", "max_deviation_m": 5.0, "max_abs_vy_dot_mps2": 3.0, "max_abs_ay_mps2": 9.0}

    monkeypatch.setattr(reproduce, "_run_cell", never_passes)
    cell = reproduce.search_uturn("kinematic-2ws", "mujoco", log=lambda text: None)
    assert cell.status == "no_passing_radius" and cell.radius_m is None
    # 0.45 down by 0.01 five times, then by 0.05 to the floor.
    expected = [45, 44, 43, 42, 41, 40, 35, 30, 25, 20, 15, 10, 5]
    assert calls == [f"path.uturn.steer_fraction={p / 100}" for p in expected]


def test_search_goes_sharper_while_the_limits_hold(monkeypatch):
    def passes_up_to_p50(test, controller, plant, extra=()):
        p = float(extra[0].split("=")[1])
        ok = p <= 0.50 + 1e-9
        return {"status": "completed", "max_deviation_m": 0.2 if ok else 0.4,
                "max_abs_vy_dot_mps2": 1.0, "max_abs_ay_mps2": 9.0}

    monkeypatch.setattr(reproduce, "_run_cell", passes_up_to_p50)
    cell = reproduce.search_uturn("kinematic-2ws", "bicycle", log=lambda text: None)
    assert cell.steer_fraction == 0.50
    assert cell.at_thesis_p["max_deviation_m"] == 0.2   # the run at the thesis's p 0.45
    assert cell.radius_m == pytest.approx(2.0 / __import__("math").tan(0.5 * 0.24))


def test_cells_run_on_the_sweep_engine_give_the_table_s_numbers(assert_recorded_row):
    """`reproduce --workers N` runs cells as tasks of the sweep engines; each cell is the same
    deterministic run, so the numbers are those of docs/reproduction.json (bicycle s-turn)."""
    from pathlib import Path

    from rcvsim.studies.sweep.engines import run_rows

    table = json.loads((Path(__file__).resolve().parent.parent / "docs" / "reproduction.json").read_text())
    expected = {(r["test"], r["controller"], r["plant"]): r for r in table["rows"]}
    jobs = [reproduce.CellJob(0, "sturn", "kinematic-2ws", "bicycle"),
            reproduce.CellJob(1, "sturn", "dynamic-4ws", "bicycle")]
    rows: dict[int, dict] = {}
    run_rows("local", jobs, workers=2, on_result=lambda r: rows.update({r["index"]: r["row"]}),
             task=reproduce.run_cell_job)
    for job in jobs:
        assert_recorded_row(rows[job.index], expected[(job.test, job.controller, job.plant)])


@pytest.mark.slow
def test_reproduce_on_two_workers_gives_the_committed_bicycle_table(tmp_path, assert_recorded_row):
    from pathlib import Path

    assert main(["reproduce", "--plant", "bicycle", "--workers", "2", "--out", str(tmp_path), "--quiet"]) == 0
    table = json.loads((Path(__file__).resolve().parent.parent / "docs" / "reproduction.json").read_text())
    committed = [r for r in table["rows"] if r["plant"] == "bicycle"]
    rows = json.loads((tmp_path / "reproduction.json").read_text())["rows"]
    assert len(rows) == len(committed)
    for row, want in zip(rows, committed):
        # The sensor-noise row follows near-ties of DAQP's active set, which the BLAS kernel's
        # rounding can tip: measured 1.6e-5 relative between an Intel Xeon and an AMD EPYC.
        assert_recorded_row(row, want, rtol=1e-3 if row["test"] == "sturn_noisy" else None)


def test_the_table_lists_each_printed_cell_that_moved_against_the_one_it_replaces():
    """render_markdown with the previous reproduction.json: the main table is unchanged, and
    each printed cell that differs is listed old -> new under the previous table's commit."""
    import json
    from pathlib import Path

    from rcvsim.studies.reproduce import render_markdown

    table = json.loads((Path(__file__).parents[1] / "docs" / "reproduction.json").read_text())
    rows = table["rows"]
    same = render_markdown(rows, command="c", previous=table)
    assert same.startswith(render_markdown(rows, command="c"))
    assert same.endswith("## What moved against the table this one replaced "
                         f"(commit {table['provenance']['commit']})\n\nNo cell moved, printed or not: every row "
                         "of reproduction.json equals the replaced table's.\n")
    digits = json.loads(json.dumps(table))
    next(r for r in digits["rows"] if r["test"] == "sturn" and r["plant"] == "bicycle")["max_deviation_m"] += 1e-9
    unprinted = render_markdown(rows, command="c", previous=digits)
    assert ("No printed cell moved; 1 rows moved in digits the table does not print (reproduction.json).\n\n"
            f"reproduction_notes.md has no entry against commit {table['provenance']['commit']} yet") in unprinted
    older = json.loads(json.dumps(table))
    cell = next(r for r in older["rows"] if r["test"] == "sturn" and r["plant"] == "bicycle")
    cell["max_deviation_m"] += 0.01
    text = render_markdown(rows, command="c", previous=older)
    moved = [line for line in text.splitlines() if line.startswith("* ")]
    assert len(moved) == 1 and moved[0].startswith(f"* sturn · {cell['controller']} · bicycle: ε ")
    assert "1 printed cells moved" in text


def test_the_moved_cells_come_with_the_notes_entry_that_says_which_change_and_why():
    """The lead paragraph of reproduction_notes.md's entry for the replaced table's commit is
    quoted beside the moved cells; without an entry the section says where one belongs."""
    import json
    from pathlib import Path

    from rcvsim.studies.reproduce import render_markdown

    table = json.loads((Path(__file__).parents[1] / "docs" / "reproduction.json").read_text())
    older = json.loads(json.dumps(table))
    older["provenance"]["commit"] = "abc123"
    next(r for r in older["rows"] if r["plant"] == "bicycle")["max_deviation_m"] += 0.01
    notes = ("* What moved against commit abc123 (the X change), and why: **rounding.**\n"
             "  No status moved.\n  - MuJoCo, a cell: 0.1 -> 0.2\n* What moved against commit def456: other.\n")
    text = render_markdown(table["rows"], command="c", previous=older, notes=notes)
    assert ("Which change moved them and why ([reproduction_notes.md](reproduction_notes.md), its entry against "
            "commit abc123): What moved against commit abc123 (the X change), and why: **rounding.** "
            "No status moved.\n") in text
    unmoved = json.loads(json.dumps(table))
    unmoved["provenance"]["commit"] = "abc123"
    still = render_markdown(table["rows"], command="c", previous=unmoved, notes=notes)
    assert still.endswith("No cell moved, printed or not: every row of reproduction.json equals the replaced "
                          "table's.\n\nWhy ([reproduction_notes.md](reproduction_notes.md), its entry against "
                          "commit abc123): What moved against commit abc123 (the X change), and why: **rounding.** "
                          "No status moved.\n")
    bare = render_markdown(table["rows"], command="c", previous=older, notes=None)
    assert "reproduction_notes.md has no entry against commit abc123 yet" in bare
