"""Recorded paths from CSV: formats, lat/lon round trip, heading averaging, error messages."""

import math
import pathlib

import numpy as np
import pytest

from rcvsim.geodesy import local_xy_to_latlon
from rcvsim.path import Arc, Straight, build_path
from rcvsim.path_csv import CsvPathError, average_headings_rad, load_path_csv

TRACK = pathlib.Path(__file__).resolve().parent.parent / "scenarios" / "data" / "rcv_track.csv"


def _write(tmp_path: pathlib.Path, text: str, name: str = "p.csv") -> pathlib.Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_latlon_round_trip(tmp_path):
    truth = build_path([Straight(10.0), Arc(15.0, 2.0), Straight(10.0)], start_xy_m=(0, 0),
                       start_heading_rad=-0.4, spacing_m=0.01)
    samples = truth.point_at(np.arange(0.0, truth.length_m, 0.4))
    lat, lon = local_xy_to_latlon(samples, origin_lat_deg=59.2, origin_lon_deg=17.63)
    rows = "\n".join(f"{a:.10f},{b:.10f}" for a, b in zip(lat, lon))
    path = load_path_csv(_write(tmp_path, "Latitude,Longitude\n" + rows + "\n"),
                         columns="latlon", spacing_m=0.05)
    # Every recorded sample lies on the loaded path (1e-10 deg is ~1e-5 m).
    _, _, dist = path.project_many(samples)
    assert np.max(dist) < 1e-4
    assert path.points_xy[0] == pytest.approx([0.0, 0.0], abs=1e-5)
    # Heading follows the true path to within the chord error of 0.4 m samples on R 15 m.
    s_true, _, _ = truth.project_many(path.points_xy)
    err = np.abs(path.heading_rad - truth.heading_at(s_true))
    assert np.max(err[5:-5]) < 0.4 / 15.0 / 2 + 1e-3
    assert path.heading_rad[-1] == pytest.approx(-0.4 + 2.0, abs=1e-6)


@pytest.mark.parametrize("header", ["X,Y", "x_m,y_m", "t,x,y,extra", " Y , X "])
def test_xy_headers_accepted(tmp_path, header):
    names = [h.strip() for h in header.split(",")]
    values = {"x": [0.0, 1.0, 2.0], "y": [0.0, 1.0, 2.0]}
    lines = [header]
    for i in range(3):
        lines.append(",".join(str(values.get(n.lower().removesuffix("_m"), [9, 9, 9])[i])
                              for n in names))
    path = load_path_csv(_write(tmp_path, "\n".join(lines) + "\n\n"), columns="xy",
                         spacing_m=0.1)
    assert path.length_m == pytest.approx(2 * math.sqrt(2))
    assert path.heading_rad == pytest.approx(math.pi / 4)


def test_average_headings_hand_values():
    h = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    assert average_headings_rad(h, window=3) == pytest.approx([0.5, 1.0, 2.0, 3.0, 3.5])
    assert average_headings_rad(h, window=1) == pytest.approx(h)
    assert average_headings_rad(h, window=13) == pytest.approx([2.0, 2.0, 2.0, 2.0, 2.0])
    h7 = np.arange(7.0)
    assert average_headings_rad(h7, window=5) == pytest.approx([1.0, 1.5, 2.0, 3.0, 4.0, 4.5, 5.0])


def test_heading_window_reduces_noise_and_respects_wrap(tmp_path):
    rng = np.random.default_rng(5)
    s = np.arange(0.0, 60.0, 0.33)
    # Driving west (heading pi): raw chord headings straddle +-pi; averaging must not fold.
    xy = np.stack([-s, np.zeros_like(s)], axis=1) + rng.normal(0.0, 0.01, (len(s), 2))
    rows = "\n".join(f"{x:.6f},{y:.6f}" for x, y in xy)
    csv_path = _write(tmp_path, "X,Y\n" + rows + "\n")
    raw = load_path_csv(csv_path, columns="xy", spacing_m=0.33, heading_window=1)
    avg = load_path_csv(csv_path, columns="xy", spacing_m=0.33, heading_window=13)
    wrap = lambda a: (a + math.pi) % (2 * math.pi) - math.pi
    err_raw = wrap(raw.heading_rad - math.pi)
    err_avg = wrap(avg.heading_rad - math.pi)
    assert np.ptp(raw.heading_rad) < math.pi   # unwrapped: no 2 pi jumps
    # Vertex heading ~ (y[i+1] - y[i-1]) / 2h; the 13-sample mean telescopes to 4 samples
    # over 26 h: std ratio ~ (2 / 26) / (sqrt(2) / 2) ~ 0.11.
    assert np.std(err_avg) < 0.25 * np.std(err_raw)
    assert np.max(np.abs(err_avg)) < 0.02


def test_rcv_track_data_file():
    path = load_path_csv(TRACK, columns="latlon", spacing_m=0.01, heading_window=13)
    lo, hi = path.points_xy.min(axis=0), path.points_xy.max(axis=0)
    assert -62.0 < lo[0] < -50.0 and 25.0 < hi[0] < 35.0
    assert -1.0 < lo[1] < 1.0 and 55.0 < hi[1] < 65.0
    assert 150.0 < path.length_m < 170.0
    assert path.heading_rad[-1] == pytest.approx(math.pi, abs=0.05)
    rows = TRACK.read_text().splitlines()
    assert rows[0] == "time_s,lat,lon" and len(rows) - 1 == 475
    lat = np.array([float(r.split(",")[1]) for r in rows[1:]])
    assert 59.19 < lat.min() and lat.max() < 59.21


@pytest.mark.parametrize("text, kwargs, message", [
    (None, {}, "{f}: no such file"),
    ("", {}, "{f}: empty file, expected a header row with X,Y or x_m,y_m"),
    ("a,b\n1,2\n", {}, "{f}: missing position columns; accepted headers: X,Y or x_m,y_m"),
    ("X,Y\n1,2\n", {"columns": "latlon"},
     "{f}: missing position columns; accepted headers: lat,lon or latitude,longitude"),
    ("X,Y\n1,2\n3,abc\n", {}, "{f}: row 3: non-numeric value 'abc' in column Y"),
    ("X,Y\n1,2\n3\n", {}, "{f}: row 3: non-numeric value '' in column Y"),
    ("X,Y\n1,2\nnan,2\n", {}, "{f}: row 3: non-finite value 'nan' in column X"),
    ("X,Y\n1,2\n1,2\n", {}, "{f}: fewer than 2 distinct points"),
    ("X,Y\n1,2\n", {}, "{f}: fewer than 2 distinct points"),
    ("X,Y\n1,2\n2,3\n", {"heading_window": 4},
     "{f}: heading_window must be a positive odd integer, got 4"),
    ("X,Y\n1,2\n2,3\n", {"heading_window": -3},
     "{f}: heading_window must be a positive odd integer, got -3"),
    ("X,Y\n1,2\n2,3\n", {"columns": "XY"}, "{f}: columns must be 'xy' or 'latlon', got 'XY'"),
    ("lat,lon\n1,2\n95,3\n", {"columns": "latlon"},
     "{f}: latitude must lie in [-90, 90] and longitude in [-180, 180] degrees"),
    ("X,Y\n1,2\n2,3\n", {"spacing_m": -1.0}, "{f}: spacing_m: must be in (0, 10] m, got -1.0"),
])
def test_error_messages(tmp_path, text, kwargs, message):
    csv_path = tmp_path / "bad.csv"
    if text is not None:
        csv_path.write_text(text)
    args = {"columns": "xy", "spacing_m": 0.1, **kwargs}
    with pytest.raises(CsvPathError) as info:
        load_path_csv(csv_path, **args)
    assert str(info.value) == message.format(f=csv_path)
