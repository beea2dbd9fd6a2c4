"""The run trace: one row per control step, plus each step's MPC prediction."""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from rcvsim.util.files import write_text_atomic

COLUMNS = (
    "time_s",
    "x_m", "y_m", "yaw_rad", "vx_mps", "vy_mps", "yaw_rate_radps",
    "meas_x_m", "meas_y_m", "meas_yaw_rad", "meas_vx_mps", "meas_vy_mps", "meas_yaw_rate_radps",
    "cmd_ax_mps2", "cmd_steer_front_rad", "cmd_steer_rear_rad",
    "applied_steer_front_rad", "applied_steer_rear_rad",
    "ref_x_m", "ref_y_m", "ref_yaw_rad", "ref_vx_mps", "ref_vy_mps", "ref_yaw_rate_radps",
    "ref_ax_mps2", "ref_steer_front_rad", "ref_steer_rear_rad",
    "deviation_m", "path_s_m", "ay_mps2", "vy_dot_mps2", "grade_rad", "bank_rad",
    "solve_time_ms", "step_time_ms", "qp_iterations", "solver_status", "fallback",
    "saturated_wheels",
)
_TEXT_COLUMNS = ("solver_status",)


class Trace:
    """Append rows (dicts with exactly COLUMNS as keys); read columns as numpy arrays.

    predictions[k]: (hp + 1, 2) predicted X, Y of step k (empty when the QP failed);
    references[k]: (hp + 1, 2) the reference points tracked at step k.
    """

    def __init__(self, *, extra_columns: tuple[str, ...] = ()) -> None:
        # Columns beyond COLUMNS that every row carries (the estimator's, rcvsim.loop.estimation).
        self.columns = COLUMNS + tuple(extra_columns)
        self._column_set = frozenset(self.columns)
        self._rows: list[dict[str, Any]] = []
        self.predictions: list[np.ndarray] = []
        self.references: list[np.ndarray] = []
        self.wheel_names: tuple[str, ...] = ()
        self.wheel_rows: list[np.ndarray] = []   # per step (n_wheels, 4): slip angle, slip ratio, load, saturated

    def append(self, row: dict[str, Any], *, prediction_xy: np.ndarray, reference_xy: np.ndarray,
               wheels: np.ndarray | None = None) -> None:
        # A subset test on the row's keys view: no set of the row built every period.
        if not self._column_set <= row.keys():
            raise KeyError(f"trace row lacks {sorted(self._column_set - row.keys())}")
        self._rows.append(row)
        self.predictions.append(prediction_xy)
        self.references.append(reference_xy)
        if wheels is not None:
            self.wheel_rows.append(wheels)

    def __len__(self) -> int:
        return len(self._rows)

    def column(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise KeyError(f"trace column: unknown {name!r}")
        values = [row[name] for row in self._rows]
        if name in _TEXT_COLUMNS:
            return np.array(values, dtype=object)
        return np.array(values, dtype=float)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every column by name: (steps,) float arrays, object arrays for the text columns."""
        return {name: self.column(name) for name in self.columns}

    def finished(self) -> TraceColumns:
        """The columns as they are now, read as a Trace is read (column, arrays, columns, len)."""
        return TraceColumns(values=self.arrays())

    def to_csv_text(self) -> str:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(self.columns)
        for row in self._rows:
            writer.writerow([_format(row[c]) for c in self.columns])
        return buffer.getvalue()

    def write_csv(self, path: FilePath) -> None:
        write_text_atomic(path, self.to_csv_text())


@dataclasses.dataclass(frozen=True)
class TraceColumns:
    """A finished trace's columns (Trace.finished), for the figure writers: what they read of a
    Trace, as one array a column. Sent to a figure worker process it pickles in 0.3 ms, where the
    Trace's row dicts and predictions took 14 ms (the s-turn's 884 steps)."""

    values: dict[str, np.ndarray]

    @property
    def columns(self) -> tuple[str, ...]:
        return tuple(self.values)

    def __len__(self) -> int:
        return len(self.values["time_s"])

    def column(self, name: str) -> np.ndarray:
        if name not in self.values:
            raise KeyError(f"trace column: unknown {name!r}")
        return self.values[name].copy()     # a fresh array, as Trace.column gives

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: self.column(name) for name in self.values}


def _format(value: Any) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.9g}"
    return str(value)


def read_trace_csv(path: FilePath) -> dict[str, np.ndarray]:
    """Read a trace.csv back into columns (numeric columns as float arrays), extra columns
    (an estimator's) included."""
    with open(path, newline="") as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
        header = tuple(reader.fieldnames or ())
    out = {}
    for name in COLUMNS + tuple(n for n in header if n not in COLUMNS):
        values = [r[name] for r in rows]
        out[name] = np.array(values, dtype=object if name in _TEXT_COLUMNS else float)
    return out
