"""Reference paths recorded as CSV files (local metres or GPS latitude/longitude).

Columns are found by name (case-insensitive, common aliases accepted, see POSITION_ALIASES) or
named explicitly with a mapping. Two conditionings:

* "spline" (default): a smoothing-spline fit (rcvsim.paths.path_fit) with the position noise the
  scenario states or, by default, estimated from the recording, refined by default as few
  lines, arcs and clothoids between free knots (`refine: knots`, rcvsim.paths.knot_fit; "none"
  keeps the spline alone); heading, curvature and arc length come from the fitted curve. A
  time column orders the fixes (rows logged out of order, a fix repeated with its time
  dropped); a height column gives the road's grade profile.
* "thesis": thesis section 4.7.2 — the heading of each recorded sample is averaged over a
  window of samples centred on it (13 on the RCV: six behind to six ahead); positions are the
  recorded ones. The window runs over the recorded samples (the rows of the file, after
  dropping repeated positions), which are the thesis's reference points; the averaged headings
  are then interpolated onto the resampled path. Kept for the §4.7 scenarios.

A recorded heading column is used only when the column mapping names it (`heading: NAME`);
a heading-like column that is not named is reported in the notes, not silently dropped.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import math
import pathlib
import re
import stat
from collections.abc import Mapping
from typing import Any

import numpy as np

from rcvsim.paths.geodesy import GeodesyError, latlon_to_local_xy
from rcvsim.paths.path import Path, PathError, chord_lengths_m, dedupe_points, path_from_points, vertex_headings_rad
from rcvsim.paths.path_fit import (
    DEFAULT_SETTINGS,
    REFINEMENTS,
    FitReport,
    FitSettings,
    PathFitError,
    elevation_report,
    fit_recorded_path,
)
from rcvsim.util.errors import InputError
from rcvsim.util.numbers import shown
from rcvsim.util.text import unshown_value

CONDITIONINGS = ("spline", "thesis")
# What follows the spline fit by default (path_fit.FitSettings.refinement).
DEFAULT_REFINEMENT = DEFAULT_SETTINGS.refinement
COLUMN_KINDS = ("xy", "latlon")
HEADING_UNITS = ("rad", "deg")
# enu: counter-clockwise from east (the path's own heading); compass: clockwise from north.
HEADING_CONVENTIONS = ("enu", "compass")
# Accepted names of each coordinate, matched case-insensitively after stripping blanks.
POSITION_ALIASES: dict[str, tuple[str, ...]] = {
    "x": ("x", "x_m", "east", "east_m", "easting", "easting_m"),
    "y": ("y", "y_m", "north", "north_m", "northing", "northing_m"),
    "lat": ("lat", "lat_deg", "latitude", "latitude_deg"),
    "lon": ("lon", "lon_deg", "lng", "long", "longitude", "longitude_deg"),
}
KIND_AXES = {"xy": ("x", "y"), "latlon": ("lat", "lon")}
_HEADING_LIKE = ("heading", "heading_rad", "heading_deg", "yaw", "yaw_rad", "yaw_deg", "course",
                 "course_deg", "psi")
_MAPPING_KEYS = ("x", "y", "lat", "lon", "z", "time", "heading", "heading_unit", "heading_convention")
# A height column (metres) found by itself when the mapping does not name one, and a time
# column (seconds, or ISO 8601 date-times) that orders the fixes.
HEIGHT_ALIASES = tuple(n + suffix for n in ("z", "alt", "altitude", "height", "ele", "elevation")
                       for suffix in ("", "_m"))
TIME_ALIASES = ("t", "t_s", "time", "time_s", "timestamp", "gps_time", "utc", "datetime")
# A plain decimal or exponent number: Python's float() would also take '2_6', 'inf', 'nan'.
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
# A time stamp's seconds: the epoch seconds of year 9999 are 2.5e11 (datetime's last year); a
# value beyond is no time, and one of 1e308 or 1e400 (inf) put its row last in the path.
TIME_ABS_MAX_S = 1e12
# A recorded heading may be unwrapped over many laps; 1e4 rad is 1600 turns. Beyond, sin and cos
# of it keep no digit of the angle (a heading of 1e300 was accepted as noise).
HEADING_ABS_MAX_RAD = 1e4


# A recorded row is ~20 bytes and costs ~200 bytes while parsed: 64 MiB is ~3e6 rows, ~0.7 GB.
CSV_BYTES_MAX = 64 << 20


class CsvPathError(InputError):
    """A path CSV file cannot be used; the message names the file and the problem."""


@dataclasses.dataclass(frozen=True)
class CsvColumns:
    """Which columns hold the positions (and optionally the heading) and what they mean.

    kind: "xy" (metres, X east, Y north) or "latlon" (WGS-84 degrees). first / second: the
    header names of x / y or lat / lon, or None to find them by POSITION_ALIASES.
    heading: header name of a recorded heading to use, or None.
    z / time: header names of the height [m] and time columns, or None to find them by
    HEIGHT_ALIASES / TIME_ALIASES (none found: a flat road, fixes in file order).
    """

    kind: str
    first: str | None = None
    second: str | None = None
    heading: str | None = None
    heading_unit: str = "rad"
    heading_convention: str = "enu"
    z: str | None = None
    time: str | None = None

    @classmethod
    def parse(cls, value: Any, *, where: str = "columns") -> CsvColumns:
        """From `xy`, `latlon` or a mapping {x: NAME, y: NAME} / {lat: NAME, lon: NAME} with
        optional z: NAME (height, m), time: NAME, heading: NAME, heading_unit: rad|deg,
        heading_convention: enu|compass."""
        if isinstance(value, CsvColumns):
            return value
        if isinstance(value, str):
            if value not in COLUMN_KINDS:
                raise CsvPathError(f"{where}: unknown {value!r}; accepted: xy, latlon, or a mapping "
                                   f"{{x: NAME, y: NAME}} / {{lat: NAME, lon: NAME}}")
            return cls(kind=value)
        if not isinstance(value, Mapping):
            raise CsvPathError(f"{where}: expected xy, latlon or a mapping of column names, got {value!r}")
        unknown = [k for k in value if k not in _MAPPING_KEYS]
        if unknown:
            raise CsvPathError(f"{where}.{unknown[0]}: unknown key; accepted: {', '.join(_MAPPING_KEYS)}")
        kinds = [kind for kind, axes in KIND_AXES.items() if any(a in value for a in axes)]
        if len(kinds) != 1 or not all(a in value for a in KIND_AXES[kinds[0]]):
            raise CsvPathError(f"{where}: name either both of x, y or both of lat, lon")
        names = {}
        for key in (*KIND_AXES[kinds[0]], "heading", "z", "time"):
            if key in value:
                if not isinstance(value[key], str) or not value[key].strip():
                    raise CsvPathError(f"{where}.{key}: expected a column name, got {value[key]!r}")
                names[key] = value[key].strip()
        taken: dict[str, str] = {}      # header names match without case (_find_column)
        for key, name in names.items():
            if name.lower() in taken:
                raise CsvPathError(f"{where}.{key}: column {shown(name)} is {where}.{taken[name.lower()]} already; "
                                   f"each key names its own column")
            taken[name.lower()] = key
        unit = value.get("heading_unit", "rad")
        convention = value.get("heading_convention", "enu")
        for key, got, accepted in (("heading_unit", unit, HEADING_UNITS),
                                   ("heading_convention", convention, HEADING_CONVENTIONS)):
            if got not in accepted:
                raise CsvPathError(f"{where}.{key}: unknown {got!r}; accepted: {', '.join(accepted)}")
        for key in ("heading_unit", "heading_convention"):
            if key in value and "heading" not in value:
                raise CsvPathError(f"{where}.{key}: only with heading: NAME (the column it describes)")
        a, b = KIND_AXES[kinds[0]]
        return cls(kind=kinds[0], first=names[a], second=names[b], heading=names.get("heading"),
                   heading_unit=unit, heading_convention=convention, z=names.get("z"), time=names.get("time"))


def accepted_names_text(kind: str) -> str:
    return "; ".join(f"{axis}: {', '.join(POSITION_ALIASES[axis])}" for axis in KIND_AXES[kind])


# What a header cell may look like to be quoted in a message: a column name, not a line of a file
# that is no CSV (a user's typo of the path, e.g. /etc/passwd, must not come back in the error).
_HEADER_CELL = re.compile(r"[A-Za-z_][A-Za-z0-9_ .()\[\]/%-]{0,39}")
_HEADER_SHOWN_MAX = 120


def _header_phrase(raw_header: str) -> str:
    """'header 'x,y'' when the first line reads as CSV column names; otherwise it is not shown."""
    cells = [c.strip() for c in raw_header.split(",")]
    if len(raw_header) <= _HEADER_SHOWN_MAX and all(_HEADER_CELL.fullmatch(c) for c in cells) \
            and (len(cells) > 1 or "/" not in raw_header):
        return f"header {shown(raw_header)}"
    return "its first line, which is not a CSV header of column names (not shown)"


def _find_column(header: list[str], name: str | None, axis: str, *, path: pathlib.Path,
                 raw_header: str, kind: str) -> int:
    lowered = [h.lower() for h in header]
    if name is not None:
        if name.lower() not in lowered:
            raise CsvPathError(f"{path}: column {name!r} not in {_header_phrase(raw_header)}")
        return lowered.index(name.lower())
    for alias in POSITION_ALIASES[axis]:
        if alias in lowered:
            return lowered.index(alias)
    # A header of the other kind (lat, lon under columns: xy) is the likelier mistake: say so first.
    other = next((k for k in KIND_AXES if k != kind and all(
        any(a in lowered for a in POSITION_ALIASES[ax]) for ax in KIND_AXES[k])), None)
    hint = f" (it has {' and '.join(KIND_AXES[other])} columns: columns: {other}?)" if other else ""
    raise CsvPathError(f"{path}: no {axis} column in {_header_phrase(raw_header)}{hint}; accepted names: "
                       f"{accepted_names_text(kind)}; or map them with columns: "
                       f"{{{KIND_AXES[kind][0]}: NAME, {KIND_AXES[kind][1]}: NAME}}")


def _parse_value(text: str, *, path: pathlib.Path, line_no: int, name: str) -> float:
    if not _NUMBER.fullmatch(text):
        kind = "non-finite" if text.lower().lstrip("+-") in ("nan", "inf", "infinity") else "non-numeric"
        if kind == "non-finite":
            raise CsvPathError(f"{path}: row {line_no}: non-finite value {shown(text)} in column {name}")
        raise CsvPathError(f"{path}: row {line_no}: column {name} is not a decimal number ({unshown_value(text)}); "
                           f"accepted: numbers such as 12.5, -3 or 4.1e-2")
    value = float(text)
    if not math.isfinite(value):
        raise CsvPathError(f"{path}: row {line_no}: non-finite value {shown(text)} in column {name}")
    return value


@dataclasses.dataclass(frozen=True)
class _Table:
    """The columns read from a recording: (N,) arrays, optional ones None; rows: each value's
    row in the file (the header is row 1 when it is the first line)."""

    first: np.ndarray
    second: np.ndarray
    heading: np.ndarray | None
    z: np.ndarray | None
    time: np.ndarray | None
    rows: np.ndarray
    notes: tuple[str, ...]
    z_name: str | None = None


def _optional_column(header: list[str], name: str | None, aliases: tuple[str, ...], *, path, raw_header) -> int | None:
    lowered = [h.lower() for h in header]
    if name is not None:
        if name.lower() not in lowered:
            raise CsvPathError(f"{path}: column {name!r} not in {_header_phrase(raw_header)}")
        return lowered.index(name.lower())
    return next((lowered.index(a) for a in aliases if a in lowered), None)


def _parse_time(text: str, *, path: pathlib.Path, line_no: int, name: str) -> float:
    """Seconds: a plain number, or an ISO 8601 date-time (seconds since the epoch, UTC if it
    names no zone)."""
    if _NUMBER.fullmatch(text):
        seconds = float(text)
        if not abs(seconds) <= TIME_ABS_MAX_S:
            raise CsvPathError(f"{path}: row {line_no}: time {shown(text)} in column {name} is beyond "
                               f"+-{TIME_ABS_MAX_S:g} s (seconds or an ISO 8601 date-time)")
        return seconds
    try:
        stamp = datetime.datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise CsvPathError(f"{path}: row {line_no}: {shown(text)} in column {name} is neither seconds nor an "
                           f"ISO 8601 date-time") from None
    if stamp.tzinfo is None:
        stamp = stamp.replace(tzinfo=datetime.UTC)
    return stamp.timestamp()


def _read_columns(path: pathlib.Path, columns: CsvColumns) -> _Table:
    try:
        info = path.stat()
    except FileNotFoundError:
        raise CsvPathError(f"{path}: no such file") from None
    except OSError as exc:
        raise CsvPathError(f"{path}: cannot read file ({exc.strerror})") from None
    if not stat.S_ISREG(info.st_mode):
        raise CsvPathError(f"{path}: not a regular file")
    if info.st_size > CSV_BYTES_MAX:
        raise CsvPathError(f"{path}: {info.st_size} bytes, over the budget of {CSV_BYTES_MAX} bytes; "
                           f"thin the recording (fewer rows)")
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            rows = list(csv.reader(handle))
    except FileNotFoundError:
        raise CsvPathError(f"{path}: no such file") from None
    except UnicodeDecodeError as exc:
        raise CsvPathError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except (OSError, csv.Error) as exc:
        raise CsvPathError(f"{path}: cannot read file ({exc.__class__.__name__})") from None
    header_line = next((i for i, row in enumerate(rows) if any(c.strip() for c in row)), None)
    if header_line is None:
        raise CsvPathError(f"{path}: empty file, expected a header row with "
                           f"{accepted_names_text(columns.kind)}")
    raw_header = ",".join(rows[header_line])
    header = [c.strip() for c in rows[header_line]]
    where = dict(path=path, raw_header=raw_header, kind=columns.kind)
    a, b = KIND_AXES[columns.kind]
    indices = [_find_column(header, columns.first, a, **where), _find_column(header, columns.second, b, **where)]
    if columns.heading is not None:
        indices.append(_find_column(header, columns.heading, "heading", **where))
    z_col = _optional_column(header, columns.z, HEIGHT_ALIASES, path=path, raw_header=raw_header)
    time_col = _optional_column(header, columns.time, TIME_ALIASES, path=path, raw_header=raw_header)
    notes = []
    if columns.heading is None:
        unused = [h for h in header if h.lower() in _HEADING_LIKE]
        if unused:
            notes.append(f"column {unused[0]!r} is not used (the heading comes from the positions); "
                         f"name it with path.csv.columns: {{..., heading: {unused[0]}}} to use it")
    names = [header[col] for col in indices]
    values: list[list[float]] = [[] for _ in indices]
    z_values: list[float] = []
    time_values: list[float] = []
    line_numbers: list[int] = []
    for line_no, row in enumerate(rows[header_line + 1:], start=header_line + 2):
        if not any(c.strip() for c in row):
            continue
        line_numbers.append(line_no)
        for slot, (col, name) in enumerate(zip(indices, names)):
            text = row[col].strip() if col < len(row) else ""
            values[slot].append(_parse_value(text, path=path, line_no=line_no, name=name))
        if z_col is not None:
            text = row[z_col].strip() if z_col < len(row) else ""
            z_values.append(_parse_value(text, path=path, line_no=line_no, name=header[z_col]))
        if time_col is not None:
            text = row[time_col].strip() if time_col < len(row) else ""
            time_values.append(_parse_time(text, path=path, line_no=line_no, name=header[time_col]))
    heading = np.array(values[2]) if columns.heading is not None else None
    return _Table(first=np.array(values[0]), second=np.array(values[1]), heading=heading,
                  z=np.array(z_values) if z_col is not None else None,
                  time=np.array(time_values) if time_col is not None else None,
                  rows=np.array(line_numbers, dtype=int), notes=tuple(notes),
                  z_name=header[z_col] if z_col is not None else None)


def _time_order(table: _Table, xy: np.ndarray) -> tuple[np.ndarray, int, int]:
    """(row order to fit in, out-of-order fixes, repeated fixes): sorted by the time column
    (stable), a fix repeating the time and position of the one before it dropped."""
    n = len(xy)
    if table.time is None or n < 2:
        return np.arange(n), 0, 0
    t = table.time
    out_of_order = int(np.sum(t[1:] < np.maximum.accumulate(t)[:-1]))
    order = np.argsort(t, kind="stable")
    same = np.concatenate([[False], (np.diff(t[order]) == 0.0) & np.all(np.diff(xy[order], axis=0) == 0.0, axis=1)])
    return order[~same], out_of_order, int(np.sum(same))


def average_headings_rad(heading_rad: np.ndarray, *, window: int) -> np.ndarray:
    """Centred moving average of an (N,) unwrapped heading over `window` (odd) samples.

    Near the ends the window is cut to the samples that exist (so the first sample averages
    itself and the (window-1)/2 ahead): less noise at the start, a small lag in a curve.
    """
    half = (window - 1) // 2
    csum = np.concatenate([[0.0], np.cumsum(heading_rad)])
    idx = np.arange(len(heading_rad))
    lo = np.maximum(idx - half, 0)
    hi = np.minimum(idx + half + 1, len(heading_rad))
    return (csum[hi] - csum[lo]) / (hi - lo)


def _heading_to_enu_rad(heading: np.ndarray, columns: CsvColumns) -> np.ndarray:
    rad = np.radians(heading) if columns.heading_unit == "deg" else heading
    return 0.5 * math.pi - rad if columns.heading_convention == "compass" else rad


def _fit_settings(path: pathlib.Path, refine: str) -> FitSettings:
    if refine not in REFINEMENTS:
        raise CsvPathError(f"{path}: refine must be one of {', '.join(REFINEMENTS)}, got {refine!r}")
    return DEFAULT_SETTINGS if refine == DEFAULT_REFINEMENT else dataclasses.replace(DEFAULT_SETTINGS,
                                                                                     refinement=refine)


def load_path_csv(path: pathlib.Path, *, columns: str | Mapping | CsvColumns, spacing_m: float,
                  conditioning: str = "spline", noise_m: float | str = "auto", heading_window: int = 1,
                  closed: bool | None = None, refine: str = DEFAULT_REFINEMENT) -> Path:
    """Read a recorded path, condition it and resample it to spacing_m.

    The returned Path's `fit` is the FitReport (method, residuals, max curvature, notes such
    as an unused heading column).

    columns: "xy" (metres), "latlon" (degrees; converted with eq 4.12-4.15, origin = first
    row) or a mapping naming the columns (see CsvColumns.parse). Other columns are ignored.
    conditioning: "spline" (noise_m: position noise std per coordinate [m], or "auto" to
    estimate it; closed: None detects a loop; fixes are ordered by a time column when there is
    one; a height column makes the report's grade profile; refine: "knots", the default, lines,
    arcs and clothoids between free knots, rcvsim.paths.knot_fit, "none", the spline alone, or
    "curvature", a refit of curvature against arc length, rcvsim.paths.curvature_fit) or "thesis" (heading_window: odd
    number of samples averaged per heading, 1 = none, 13 in the thesis; file order, flat).
    """
    path = pathlib.Path(path)
    spec = CsvColumns.parse(columns)
    if conditioning not in CONDITIONINGS:
        raise CsvPathError(f"{path}: conditioning must be one of {', '.join(CONDITIONINGS)}, got {conditioning!r}")
    if (isinstance(heading_window, bool) or not isinstance(heading_window, (int, np.integer))
            or heading_window < 1 or heading_window % 2 == 0):
        raise CsvPathError(f"{path}: heading_window must be a positive odd integer, got "
                           f"{heading_window!r}")
    table = _read_columns(path, spec)
    a, b, recorded_heading, notes = table.first, table.second, table.heading, table.notes
    if spec.kind == "latlon":
        if a.size and (np.any(np.abs(a) >= 90.0) or np.any(np.abs(b) > 180.0)):
            raise CsvPathError(f"{path}: latitude must lie in (-90, 90) and longitude in "
                               f"[-180, 180] degrees")
        try:
            xy = latlon_to_local_xy(a, b) if a.size else np.zeros((0, 2))
        except GeodesyError as exc:
            raise CsvPathError(f"{path}: {exc}") from None
    else:
        xy = np.stack([a, b], axis=1) if a.size else np.zeros((0, 2))
    keep = dedupe_points(xy)
    if xy.shape[0] < 2 or keep.size < 2:
        raise CsvPathError(f"{path}: fewer than 2 distinct points")
    heading_enu = None if recorded_heading is None else _heading_to_enu_rad(recorded_heading, spec)
    if heading_enu is not None and heading_enu.size and not np.max(np.abs(heading_enu)) <= HEADING_ABS_MAX_RAD:
        worst = int(np.argmax(np.abs(heading_enu)))
        raise CsvPathError(f"{path}: row {int(table.rows[worst])}: heading {shown(float(recorded_heading[worst]))} "
                           f"{spec.heading_unit} in column {spec.heading} is beyond +-{HEADING_ABS_MAX_RAD:g} rad")
    try:
        if conditioning == "spline":
            order, out_of_order, repeated = _time_order(table, xy)
            fitted, report = fit_recorded_path(xy[order], spacing_m=spacing_m, noise_m=noise_m, closed=closed,
                                               heading_rad=None if heading_enu is None else heading_enu[order],
                                               rows=table.rows[order], repeated_fixes=repeated,
                                               out_of_order_fixes=out_of_order,
                                               settings=_fit_settings(path, refine))
            if table.z is not None:
                z_of_row = dict(zip(table.rows.tolist(), table.z.tolist()))
                report = elevation_report(report, np.array([z_of_row[r] for r in report.rows.tolist()]),
                                          length_m=fitted.length_m, column=table.z_name)
            report = dataclasses.replace(report, notes=notes)
            return dataclasses.replace(fitted, fit=report)
        heading = (np.unwrap(heading_enu[keep]) if heading_enu is not None
                   else vertex_headings_rad(xy[keep]))
        heading = average_headings_rad(heading, window=int(heading_window))
        resampled = path_from_points(xy[keep], spacing_m=spacing_m, heading_rad=heading)
    except (PathError, PathFitError) as exc:
        raise CsvPathError(f"{path}: {exc}") from None
    recorded_length = float(np.sum(chord_lengths_m(xy[keep])))
    report = FitReport(method="thesis", noise_m=0.0, closed=False, points=int(len(keep)),
                       residual_rms_m=0.0, residual_max_m=0.0,
                       max_abs_curvature_1pm=float(np.max(np.abs(resampled.curvature_1pm))),
                       recorded_length_m=recorded_length, fitted_length_m=resampled.length_m,
                       notes=notes)
    return dataclasses.replace(resampled, fit=report)
