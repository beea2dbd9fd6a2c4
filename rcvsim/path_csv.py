"""Reference paths recorded as CSV files (local metres or GPS latitude/longitude).

Following thesis section 4.7.2, the heading of each recorded sample is averaged over a window
of samples centred on it (13 on the RCV: six behind to six ahead), which suppresses GPS noise
before the heading is used for the steering references. The window runs over the recorded
samples (the rows of the file, after dropping repeated positions), which are the thesis's
reference points; the averaged headings are then interpolated onto the resampled path.
"""

from __future__ import annotations

import csv
import math
import pathlib
import stat

import numpy as np

from rcvsim.geodesy import GeodesyError, latlon_to_local_xy
from rcvsim.numbers import cut, shown
from rcvsim.path import Path, PathError, dedupe_points, path_from_points, vertex_headings_rad

# Accepted header pairs per `columns` value, matched case-insensitively.
ACCEPTED_HEADERS: dict[str, tuple[tuple[str, str], ...]] = {
    "xy": (("x", "y"), ("x_m", "y_m")),
    "latlon": (("lat", "lon"), ("latitude", "longitude")),
}


# A recorded row is ~20 bytes and costs ~200 bytes while parsed: 64 MiB is ~3e6 rows, ~0.7 GB.
CSV_BYTES_MAX = 64 << 20


class CsvPathError(ValueError):
    """A path CSV file cannot be used; the message names the file and the problem."""


def _accepted_text(columns: str) -> str:
    names = {"xy": ("X,Y", "x_m,y_m"), "latlon": ("lat,lon", "latitude,longitude")}[columns]
    return " or ".join(names)


def _read_columns(path: pathlib.Path, columns: str) -> tuple[np.ndarray, np.ndarray]:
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
                           f"{_accepted_text(columns)}")
    header = [c.strip().lower() for c in rows[header_line]]
    pair = next((p for p in ACCEPTED_HEADERS[columns] if p[0] in header and p[1] in header), None)
    if pair is None:
        raise CsvPathError(f"{path}: missing position columns; accepted headers: "
                           f"{_accepted_text(columns)}")
    col_a, col_b = header.index(pair[0]), header.index(pair[1])
    names = (rows[header_line][col_a].strip(), rows[header_line][col_b].strip())
    first, second = [], []
    for line_no, row in enumerate(rows[header_line + 1:], start=header_line + 2):
        if not any(c.strip() for c in row):
            continue
        values = []
        for col, name in ((col_a, names[0]), (col_b, names[1])):
            text = row[col].strip() if col < len(row) else ""
            try:
                # Python's float() also reads '2_6' as 26; a recording never means that.
                if "_" in text:
                    raise ValueError(text)
                value = float(text)
            except ValueError:
                raise CsvPathError(f"{path}: row {line_no}: non-numeric value {shown(text)} in "
                                   f"column {cut(name)}") from None
            if not math.isfinite(value):
                raise CsvPathError(f"{path}: row {line_no}: non-finite value {shown(text)} in "
                                   f"column {cut(name)}")
            values.append(value)
        first.append(values[0])
        second.append(values[1])
    return np.array(first), np.array(second)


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


def load_path_csv(path: pathlib.Path, *, columns: str, spacing_m: float,
                  heading_window: int = 1) -> Path:
    """Read a recorded path and resample it to spacing_m.

    columns: "xy" (header X,Y or x_m,y_m, metres) or "latlon" (header lat,lon or
    latitude,longitude, degrees; converted with eq 4.12-4.15, origin = first row). Other
    columns are ignored. heading_window: odd number of samples averaged per heading (1 = none,
    13 in the thesis).
    """
    path = pathlib.Path(path)
    if columns not in ACCEPTED_HEADERS:
        raise CsvPathError(f"{path}: columns must be 'xy' or 'latlon', got {columns!r}")
    if (isinstance(heading_window, bool) or not isinstance(heading_window, (int, np.integer))
            or heading_window < 1 or heading_window % 2 == 0):
        raise CsvPathError(f"{path}: heading_window must be a positive odd integer, got "
                           f"{heading_window!r}")
    a, b = _read_columns(path, columns)
    if columns == "latlon":
        if a.size and (np.any(np.abs(a) > 90.0) or np.any(np.abs(b) > 180.0)):
            raise CsvPathError(f"{path}: latitude must lie in [-90, 90] and longitude in "
                               f"[-180, 180] degrees")
        try:
            xy = latlon_to_local_xy(a, b) if a.size else np.zeros((0, 2))
        except GeodesyError as exc:
            raise CsvPathError(f"{path}: {exc}") from None
    else:
        xy = np.stack([a, b], axis=1) if a.size else np.zeros((0, 2))
    if xy.shape[0] < 2 or dedupe_points(xy).size < 2:
        raise CsvPathError(f"{path}: fewer than 2 distinct points")
    xy = xy[dedupe_points(xy)]
    heading = average_headings_rad(vertex_headings_rad(xy), window=int(heading_window))
    try:
        return path_from_points(xy, spacing_m=spacing_m, heading_rad=heading)
    except PathError as exc:
        raise CsvPathError(f"{path}: {exc}") from None
