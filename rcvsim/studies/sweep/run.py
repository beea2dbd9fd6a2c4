"""`python -m rcvsim sweep SPEC.yaml --out DIR`: every combination of a spec's axes, one run each.

Files in DIR:

* sweep.json: the spec's fingerprint (rcvsim.studies.sweep.spec.SweepSpec.fingerprint) and row count;
  a restart with a spec whose scenario, base overrides or axes differ is refused;
* rows/NNNNNN.json: one file per finished row (its settings, status, error, wall time and the
  run's whole metrics.json), written atomically as the row finishes, so a sweep stopped at any
  point keeps every finished row and a restart runs only the missing ones;
* runs/NNNNNN/ (spec `write_runs: true`): each run's directory as `rcvsim run --out` writes it;
* results.csv: one line per combination in index order (rcvsim.studies.sweep.spec), the columns
  `index`, each axis (named as in the spec), `status`, each listed metric, `left_lane`,
  `wall_time_s`, `error`; written when every row is in;
* summary.csv, summary.md and figures (rcvsim.studies.sweep.report).

A row's `status` is the run's (completed, timeout, off_road, diverged, controller_failed) or
`error` when the combination was rejected or the run raised; `error` holds the one-line message.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path as FilePath
from typing import Any

from rcvsim.loop.metrics import STATUSES
from rcvsim.studies.sweep.engines import LocalPool, run_rows
from rcvsim.studies.sweep.spec import Combination, SweepSpec, file_digest
from rcvsim.studies.sweep.table import csv_text, table_columns, table_rows
from rcvsim.util.config import ScenarioError
from rcvsim.util.files import write_json_atomic, write_text_atomic
from rcvsim.util.numbers import PATH_CHARS_MAX, cut

STATE_FILE = "sweep.json"
# A row's status: a run's, or error (the row could not run).
ROW_STATUSES = (*STATUSES, "error")
ROWS_DIR = "rows"
RUNS_DIR = "runs"
RESULTS_FILE = "results.csv"


def run_sweep(spec: SweepSpec, *, out_dir: FilePath, engine: str = "local", workers: int = 1,
              address: str | None = None, progress: Callable[[dict], None] | None = None,
              pool: LocalPool | None = None) -> dict:
    """Run the missing rows of `spec` into out_dir and write the table and summary.

    progress: called with {"done", "failed", "running", "total", "left_s"} after each row.
    pool: the local engine's workers, started before the spec was read (None: started here).
    Returns {"rows": [row records in index order], "ran": rows run now, "written": file names}.
    """
    combinations = spec.combinations()
    rows_dir = _prepare(out_dir, spec=spec, total=len(combinations))
    finished = _finished_rows(rows_dir, combinations)
    missing = [c for c in combinations if c.index not in finished]
    by_index = {c.index: c for c in combinations}
    started = time.perf_counter()
    # Counted as rows come in (the finished rows on disk once), not over every row per result.
    ran, failed = 0, sum(r["status"] == "error" for r in finished.values())

    def on_result(result: dict) -> None:
        nonlocal ran, failed
        combination = by_index[result["index"]]
        record = {"index": combination.index, "settings": dict(combination.settings),
                  "controller": combination.controller, "plant": combination.plant,
                  "seed": combination.seed, "overrides": list(combination.overrides), **result}
        write_json_atomic(rows_dir / _row_name(combination.index), record)
        finished[combination.index] = record
        ran += 1
        failed += record["status"] == "error"
        if progress is not None:
            left = len(combinations) - len(finished)
            elapsed = time.perf_counter() - started
            progress({"done": len(finished), "failed": failed,
                      "running": min(workers, left), "total": len(combinations),
                      "left_s": elapsed / ran * left if ran else float("nan")})

    run_root = str(out_dir / RUNS_DIR) if spec.write_runs else None
    from rcvsim.studies.sweep.report import sweep_provenance, write_report

    provenance = sweep_provenance(spec=spec, out_dir=out_dir)    # before the rows: off the command's tail
    run_rows(engine, missing, workers=workers, on_result=on_result, address=address, run_root=run_root,
             pool=pool)
    rows = [finished[c.index] for c in combinations]
    lines = table_rows(rows, spec=spec)
    write_text_atomic(out_dir / RESULTS_FILE, csv_text(table_columns(spec), lines))
    written = [RESULTS_FILE, *write_report(lines, spec=spec, out_dir=out_dir, provenance=provenance)]
    return {"rows": rows, "ran": len(missing), "written": written}


def _prepare(out_dir: FilePath, *, spec: SweepSpec, total: int) -> FilePath:
    """Create out_dir, or check that it holds this spec's sweep; return the rows directory."""
    shown = cut(str(out_dir), limit=PATH_CHARS_MAX)
    state_path = out_dir / STATE_FILE
    state = {"fingerprint": spec.fingerprint(), "spec": str(spec.source), "combinations": total,
             "inputs": _input_digests(spec, shown_out=shown)}
    try:
        if out_dir.exists() and not out_dir.is_dir():
            raise ScenarioError(f"--out {shown}: exists and is not a directory")
        if state_path.is_file():
            try:
                previous = json.loads(state_path.read_text())
            except (OSError, ValueError):
                raise ScenarioError(f"--out {shown}: {STATE_FILE} is unreadable; use another --out") from None
            if not isinstance(previous, dict):
                raise ScenarioError(f"--out {shown}: {STATE_FILE} is not a sweep's state (a JSON object); "
                                    f"use another --out")
            if previous.get("fingerprint") != state["fingerprint"]:
                raise ScenarioError(f"--out {shown}: holds a sweep of another spec (its scenario, set or axes "
                                    f"differ); use another --out")
            _check_inputs_unchanged(previous.get("inputs"), state["inputs"], shown_out=shown)
        elif out_dir.is_dir() and any(out_dir.iterdir()):
            raise ScenarioError(f"--out {shown}: directory is not empty and holds no sweep ({STATE_FILE})")
        for name in (ROWS_DIR, RUNS_DIR):
            if (out_dir / name).is_symlink():
                raise ScenarioError(f"--out {shown}: {name} is a symbolic link; a sweep writes only inside --out "
                                    f"(replace it by a directory, or use another --out)")
        (out_dir / ROWS_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ScenarioError(f"--out {shown}: cannot create directory ({exc.strerror or exc})") from None
    write_json_atomic(state_path, state)
    return out_dir / ROWS_DIR


def _input_digests(spec: SweepSpec, *, shown_out: str) -> dict[str, str]:
    """{file path: sha256} of every file the rows read (SweepSpec.input_files)."""
    digests = {}
    for path in spec.input_files:
        try:
            digests[str(path)] = file_digest(path)
        except OSError as exc:
            raise ScenarioError(f"--out {shown_out}: cannot read the sweep's input "
                                f"{cut(str(path), limit=PATH_CHARS_MAX)} "
                                f"({exc.strerror or exc.__class__.__name__})") from None
    return digests


def _check_inputs_unchanged(previous: Any, current: dict[str, str], *, shown_out: str) -> None:
    """Rows already on disk were made from the inputs sweep.json recorded: a restart after a
    recording or a plug-in changed would mix rows of two inputs in one table."""
    if not isinstance(previous, dict):
        raise ScenarioError(f"--out {shown_out}: {STATE_FILE} records no input hashes (a sweep begun by an older "
                            f"rcvsim); use another --out")
    for path, digest in current.items():
        if path in previous and previous[path] != digest:
            raise ScenarioError(f"--out {shown_out}: {cut(path, limit=PATH_CHARS_MAX)} changed since this sweep "
                                f"began (its content hash differs); restore it, or use another --out for the new "
                                f"content")
    if set(previous) != set(current):
        changed = sorted(set(previous) ^ set(current))
        raise ScenarioError(f"--out {shown_out}: the sweep now reads other input files than when it began "
                            f"({cut(changed[0], limit=PATH_CHARS_MAX)}); use another --out")


def _row_name(index: int) -> str:
    return f"{index:06d}.json"


def _finished_rows(rows_dir: FilePath, combinations: Sequence[Combination]) -> dict[int, dict]:
    """Rows on disk that belong to these combinations; one that is unreadable, of another
    combination or not a complete row record is run again (nothing on disk is trusted)."""
    found = {}
    for combination in combinations:
        path = rows_dir / _row_name(combination.index)
        if path.is_symlink() or (path.exists() and not path.is_file()):
            raise ScenarioError(f"--out {cut(str(rows_dir.parent), limit=PATH_CHARS_MAX)}: {ROWS_DIR}/{path.name} "
                                f"is not a regular file; remove it (the row runs again) or use another --out")
        if not path.is_file():
            continue
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if _is_row_of(record, combination):
            found[combination.index] = record
    return found


def _is_row_of(record: Any, combination: Combination) -> bool:
    """A row record as on_result writes it, for this combination."""
    if not isinstance(record, dict):
        return False
    wall = record.get("wall_time_s")
    return (record.get("index") == combination.index and record.get("overrides") == list(combination.overrides)
            and record.get("settings") == dict(combination.settings) and record.get("status") in ROW_STATUSES
            and isinstance(record.get("metrics"), dict) and isinstance(record.get("error"), str)
            and isinstance(wall, (int, float)) and not isinstance(wall, bool))


class SweepProgress:
    """One line on a terminal (stderr): rows done, failed, running, time left; silent otherwise."""

    def __init__(self, *, enabled: bool, stream=None) -> None:
        self._stream = stream or sys.stderr
        self._enabled = enabled and hasattr(self._stream, "isatty") and self._stream.isatty()
        self._drawn = False

    def update(self, state: dict) -> None:
        if not self._enabled:
            return
        left = state["left_s"]
        eta = "" if left != left else f", ~{left:.0f} s left"
        self._stream.write(f"\rsweep: {state['done']}/{state['total']} done, {state['failed']} failed, "
                           f"{state['running']} running{eta}   ")
        self._stream.flush()
        self._drawn = True

    def close(self) -> None:
        if self._drawn:
            self._stream.write("\n")
            self._stream.flush()
