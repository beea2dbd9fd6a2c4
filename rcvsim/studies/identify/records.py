"""The measurements an identification fits: one Record per trace, read from an rcvsim run
directory (its trace.csv, rcvsim.loop.trace) or from a car's CSV log (LOG_COLUMNS, docs/identify.md).

A Record holds, per sample k at time t_k (SI units, angles in radians, body frame at the CoG):
speed vx, yaw rate r, lateral acceleration ay (None if not logged), lateral velocity vy (None
if neither logged nor derivable from a sideslip angle), the commanded steering angles front and
rear (held from t_k to t_k+1, as a controller's command is), the commanded longitudinal
acceleration ax_cmd (None if not logged) and the measured one ax; the body's roll angle
(positive: left side up; None if not recorded: identify's manoeuvre traces record it) and roll
rate (None if not logged: a car's IMU gyro about its x axis). Without either the fit's model is
planar (rcvsim.studies.identify.yaw_roll).
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path as FilePath

import numpy as np

from rcvsim.util.config import ScenarioError
from rcvsim.util.files import write_text_atomic
from rcvsim.util.numbers import cut

# A car's log: column name -> what it holds. Required first, then optional.
LOG_COLUMNS = {
    "time_s": "sample time [s], strictly increasing",
    "speed_mps": "longitudinal speed vx at the CoG [m/s]",
    "yaw_rate_radps": "yaw rate r [rad/s], positive to the left",
    "lat_accel_mps2": "lateral acceleration ay at the CoG [m/s^2], positive to the left",
    "steer_front_rad": "commanded front steering angle [rad], positive turns the wheels left",
    "steer_rear_rad": "commanded rear steering angle [rad], positive turns the wheels left (0 for 2WS)",
    "long_accel_mps2": "measured longitudinal acceleration [m/s^2]",
    "cmd_ax_mps2": "optional: commanded longitudinal acceleration [m/s^2] (needed for the resistance fit)",
    "sideslip_rad": "optional: sideslip angle beta at the CoG [rad] (vy = vx tan beta)",
    "roll_rate_radps": "optional: body roll rate about its x axis [rad/s], positive raising the left side "
                       "(fits the roll; rcvsim.studies.identify.yaw_roll)",
    "gnss_x_m": "optional: GNSS east [m] (read and checked, not used by the fit)",
    "gnss_y_m": "optional: GNSS north [m] (read and checked, not used by the fit)",
}
REQUIRED_LOG_COLUMNS = tuple(list(LOG_COLUMNS)[:7])
# trace.csv columns a run directory must have.
TRACE_COLUMNS = ("time_s", "vx_mps", "vy_mps", "yaw_rate_radps", "ay_mps2", "cmd_ax_mps2",
                 "cmd_steer_front_rad", "cmd_steer_rear_rad")
# ... and may have (identify's manoeuvre traces do; `rcvsim run`'s do not).
TRACE_OPTIONAL_COLUMNS = ("roll_rad",)
# Beyond these a value is a unit mix-up, not a car (|steer| in degrees, speed in km/h is fine).
_RANGES = {"speed_mps": (-100.0, 100.0), "yaw_rate_radps": (-10.0, 10.0), "lat_accel_mps2": (-50.0, 50.0),
           "steer_front_rad": (-1.0, 1.0), "steer_rear_rad": (-1.0, 1.0), "long_accel_mps2": (-50.0, 50.0),
           "cmd_ax_mps2": (-50.0, 50.0), "sideslip_rad": (-1.0, 1.0), "roll_rate_radps": (-5.0, 5.0)}
MIN_SAMPLES = 50


class IdentifyInputError(ScenarioError):
    """A trace or log that cannot be fitted; the message names the file, the field and what is allowed."""


@dataclasses.dataclass(frozen=True)
class Record:
    """One trace: arrays of shape (n,), see the module docstring. name: where it came from."""

    name: str
    time_s: np.ndarray
    vx_mps: np.ndarray
    yaw_rate_radps: np.ndarray
    steer_front_rad: np.ndarray
    steer_rear_rad: np.ndarray
    ax_mps2: np.ndarray
    ay_mps2: np.ndarray | None = None
    vy_mps: np.ndarray | None = None
    ax_cmd_mps2: np.ndarray | None = None
    roll_rad: np.ndarray | None = None
    roll_rate_radps: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.time_s)

    def sliced(self, start: int, stop: int, *, name: str) -> Record:
        """Samples start..stop-1 as a Record called name."""
        changes = {f.name: (None if getattr(self, f.name) is None else getattr(self, f.name)[start:stop])
                   for f in dataclasses.fields(self) if f.name != "name"}
        return Record(name=name, **changes)


def read_record(path: FilePath) -> Record:
    """A run directory (its trace.csv) or a log CSV (LOG_COLUMNS)."""
    path = FilePath(path)
    shown = cut(str(path))
    if path.is_dir():
        trace = path / "trace.csv"
        if not trace.is_file():
            raise IdentifyInputError(f"{shown}: a run directory needs trace.csv (from `rcvsim run` or `identify`)")
        return _read_trace(trace, name=path.name)
    if not path.is_file():
        raise IdentifyInputError(f"{shown}: not found (expected a run directory or a log .csv)")
    header = _header(path)
    if "vx_mps" in header and "cmd_steer_front_rad" in header:
        return _read_trace(path, name=path.stem)
    return read_log_csv(path)


def _header(path: FilePath) -> list[str]:
    try:
        with open(path, newline="") as handle:
            return next(csv.reader(handle), [])
    except (OSError, UnicodeDecodeError) as exc:
        raise IdentifyInputError(f"{cut(str(path))}: cannot be read as CSV text ({type(exc).__name__})") from None


def _columns(path: FilePath, *, required: tuple[str, ...], optional: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Numeric columns of a CSV file; one-line errors naming file, row and column."""
    shown = cut(str(path))
    try:
        with open(path, newline="") as handle:
            reader = csv.DictReader(handle)
            header = reader.fieldnames or []
            missing = [c for c in required if c not in header]
            if missing:
                raise IdentifyInputError(f"{shown}: column {missing[0]!r} missing; required: {', '.join(required)}"
                                         f" (docs/identify.md)")
            wanted = [c for c in required + optional if c in header]
            values: dict[str, list[float]] = {c: [] for c in wanted}
            for row_number, row in enumerate(reader, start=2):
                for c in wanted:
                    text = row.get(c)
                    try:
                        value = float(text)
                    except (TypeError, ValueError):
                        raise IdentifyInputError(f"{shown}: row {row_number}, column {c}: expected a number, "
                                                 f"got {cut(repr(text))}") from None
                    if not math.isfinite(value):
                        raise IdentifyInputError(f"{shown}: row {row_number}, column {c}: must be finite, got {text}")
                    values[c].append(value)
    except (OSError, UnicodeDecodeError) as exc:
        raise IdentifyInputError(f"{shown}: cannot be read as CSV text ({type(exc).__name__})") from None
    out = {c: np.array(v, dtype=float) for c, v in values.items()}
    n = len(out[required[0]])
    if n < MIN_SAMPLES:
        raise IdentifyInputError(f"{shown}: {n} samples; a fit needs at least {MIN_SAMPLES}")
    time = out[required[0]]
    steps = np.diff(time)
    if not np.all(steps > 0.0):
        bad = int(np.flatnonzero(steps <= 0.0)[0]) + 3
        raise IdentifyInputError(f"{shown}: row {bad}, column {required[0]}: time must increase strictly")
    return out


def _read_trace(path: FilePath, *, name: str) -> Record:
    c = _columns(path, required=TRACE_COLUMNS, optional=TRACE_OPTIONAL_COLUMNS)
    vx = c["vx_mps"]
    return Record(name=name, time_s=c["time_s"], vx_mps=vx, yaw_rate_radps=c["yaw_rate_radps"],
                  steer_front_rad=c["cmd_steer_front_rad"], steer_rear_rad=c["cmd_steer_rear_rad"],
                  ax_mps2=_forward_difference(c["time_s"], vx), ay_mps2=c["ay_mps2"], vy_mps=c["vy_mps"],
                  ax_cmd_mps2=c["cmd_ax_mps2"], roll_rad=c.get("roll_rad"))


def _forward_difference(time_s: np.ndarray, values: np.ndarray) -> np.ndarray:
    """(v[k+1] - v[k]) / (t[k+1] - t[k]), the last repeated: the rate an Euler step from k uses."""
    rate = np.diff(values) / np.diff(time_s)
    return np.append(rate, rate[-1])


def read_log_csv(path: FilePath) -> Record:
    """A car's log in the LOG_COLUMNS form."""
    optional = tuple(c for c in LOG_COLUMNS if c not in REQUIRED_LOG_COLUMNS)
    c = _columns(FilePath(path), required=REQUIRED_LOG_COLUMNS, optional=optional)
    shown = cut(str(path))
    for column, (low, high) in _RANGES.items():
        if column in c:
            values = c[column]
            bad = np.flatnonzero((values < low) | (values > high))
            if len(bad):
                raise IdentifyInputError(f"{shown}: row {int(bad[0]) + 2}, column {column}: must be in "
                                         f"[{low:g}, {high:g}] ({LOG_COLUMNS[column]}), got {values[bad[0]]:g}")
    if ("gnss_x_m" in c) != ("gnss_y_m" in c):
        raise IdentifyInputError(f"{shown}: gnss_x_m and gnss_y_m come together; got only one")
    vx = c["speed_mps"]
    vy = vx * np.tan(c["sideslip_rad"]) if "sideslip_rad" in c else None
    return Record(name=FilePath(path).stem, time_s=c["time_s"], vx_mps=vx, yaw_rate_radps=c["yaw_rate_radps"],
                  steer_front_rad=c["steer_front_rad"], steer_rear_rad=c["steer_rear_rad"],
                  ax_mps2=c["long_accel_mps2"], ay_mps2=c["lat_accel_mps2"], vy_mps=vy,
                  ax_cmd_mps2=c.get("cmd_ax_mps2"), roll_rate_radps=c.get("roll_rate_radps"))


def write_log_csv(record: Record, path: FilePath, *, sideslip: bool = True) -> None:
    """record in the LOG_COLUMNS form (how a run is exported as a car's log); sideslip=False
    leaves the sideslip column out, as a car without a slip sensor would. A recorded roll angle
    is exported as the roll rate a gyro would give (its central difference, np.gradient: at the
    manoeuvres' 33 Hz it is ~2 % low at the MuJoCo car's ~3 Hz roll mode, with no phase error)."""
    columns = ["time_s", "speed_mps", "yaw_rate_radps", "lat_accel_mps2", "steer_front_rad", "steer_rear_rad",
               "long_accel_mps2"]
    data = [record.time_s, record.vx_mps, record.yaw_rate_radps, record.ay_mps2, record.steer_front_rad,
            record.steer_rear_rad, record.ax_mps2]
    if record.ax_cmd_mps2 is not None:
        columns.append("cmd_ax_mps2")
        data.append(record.ax_cmd_mps2)
    if sideslip and record.vy_mps is not None:
        columns.append("sideslip_rad")
        data.append(np.arctan2(record.vy_mps, record.vx_mps))
    if record.roll_rad is not None or record.roll_rate_radps is not None:
        columns.append("roll_rate_radps")
        data.append(record.roll_rate_radps if record.roll_rate_radps is not None
                    else np.gradient(record.roll_rad, record.time_s))
    lines = [",".join(columns)]
    for row in zip(*data):
        lines.append(",".join(f"{v:.9g}" for v in row))
    write_text_atomic(FilePath(path), "\n".join(lines) + "\n")
