"""A sweep's table: its columns, its rows as values, and the CSV text, numbers written exactly."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from typing import Any

from rcvsim.studies.sweep.spec import SweepSpec


def metric_columns(spec: SweepSpec) -> list[str]:
    """The listed metrics, then left_lane (the summary's share needs it) unless listed."""
    return [*spec.metrics, *(name for name in ("left_lane",) if name not in spec.metrics)]


def table_columns(spec: SweepSpec) -> list[str]:
    return ["index", *spec.axis_names, "status", *metric_columns(spec), "wall_time_s", "error"]


def table_rows(rows: Sequence[dict], *, spec: SweepSpec) -> list[dict[str, Any]]:
    """One dict per row with the table's columns, values as Python objects (None: empty)."""
    out = []
    for record in rows:
        metrics = record["metrics"]
        line = {"index": record["index"], **record["settings"], "status": record["status"]}
        for name in metric_columns(spec):
            line[name] = metrics.get(name)
        line["wall_time_s"] = record["wall_time_s"]
        line["error"] = record["error"]
        out.append(line)
    return out


def csv_text(columns: Sequence[str], lines: Sequence[dict]) -> str:
    """A CSV of `columns`, one row per mapping in `lines`, numbers written exactly (cell)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for line in lines:
        writer.writerow([cell(line[c]) for c in columns])
    return buffer.getvalue()


def cell(value: Any) -> str:
    """repr for floats, so a table read back gives the same numbers bit for bit."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, dict)):
        return json.dumps(value)
    return str(value)
