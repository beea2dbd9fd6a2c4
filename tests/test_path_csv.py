"""Recorded paths from CSV: formats, lat/lon round trip, both conditionings, error messages."""

import math
import pathlib

import numpy as np
import pytest

from rcvsim.paths.geodesy import local_xy_to_latlon
from rcvsim.paths.path import Arc, Straight, build_path
from rcvsim.paths.path_csv import CsvPathError, average_headings_rad, load_path_csv
from rcvsim.paths.track_generator import TrackSpec, csv_text, record

TRACK = pathlib.Path(__file__).resolve().parent.parent / "scenarios" / "data" / "rcv_track.csv"


def _wrap_rad(angle_rad):
    """Angle(s) wrapped to [-pi, pi)."""
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi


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
                         columns="latlon", spacing_m=0.05, conditioning="thesis")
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
                         spacing_m=0.1, conditioning="thesis")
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
    raw = load_path_csv(csv_path, columns="xy", spacing_m=0.33, conditioning="thesis", heading_window=1)
    avg = load_path_csv(csv_path, columns="xy", spacing_m=0.33, conditioning="thesis", heading_window=13)
    err_raw = _wrap_rad(raw.heading_rad - math.pi)
    err_avg = _wrap_rad(avg.heading_rad - math.pi)
    assert np.ptp(raw.heading_rad) < math.pi   # unwrapped: no 2 pi jumps
    # Vertex heading ~ (y[i+1] - y[i-1]) / 2h; the 13-sample mean telescopes to 4 samples
    # over 26 h: std ratio ~ (2 / 26) / (sqrt(2) / 2) ~ 0.11.
    assert np.std(err_avg) < 0.25 * np.std(err_raw)
    assert np.max(np.abs(err_avg)) < 0.02


def test_rcv_track_data_file():
    path = load_path_csv(TRACK, columns="latlon", spacing_m=0.01, conditioning="thesis", heading_window=13)
    lo, hi = path.points_xy.min(axis=0), path.points_xy.max(axis=0)
    assert -62.0 < lo[0] < -50.0 and 25.0 < hi[0] < 35.0
    assert -1.0 < lo[1] < 1.0 and 55.0 < hi[1] < 65.0
    assert 150.0 < path.length_m < 170.0
    assert path.heading_rad[-1] == pytest.approx(math.pi, abs=0.05)
    rows = TRACK.read_text().splitlines()
    assert rows[0] == "time_s,lat,lon" and len(rows) - 1 == 475
    lat = np.array([float(r.split(",")[1]) for r in rows[1:]])
    assert 59.19 < lat.min() and lat.max() < 59.21


XY_NAMES = "x: x, x_m, east, east_m, easting, easting_m; y: y, y_m, north, north_m, northing, northing_m"
NOT_A_NUMBER = "; accepted: numbers such as 12.5, -3 or 4.1e-2"
LATLON_NAMES = "lat: lat, lat_deg, latitude, latitude_deg; lon: lon, lon_deg, lng, long, longitude, longitude_deg"


@pytest.mark.parametrize("text, kwargs, message", [
    (None, {}, "{f}: no such file"),
    ("", {}, "{f}: empty file, expected a header row with " + XY_NAMES),
    ("a,b\n1,2\n", {}, "{f}: no x column in header 'a,b'; accepted names: " + XY_NAMES
     + "; or map them with columns: {{x: NAME, y: NAME}}"),
    ("X,Y\n1,2\n", {"columns": "latlon"}, "{f}: no lat column in header 'X,Y' (it has x and y columns: "
     "columns: xy?); accepted names: "
     + LATLON_NAMES + "; or map them with columns: {{lat: NAME, lon: NAME}}"),
    # The other kind's header: the message suggests the kind it is (issue 28).
    ("lat,lon\n59.3,18.0\n", {"columns": "xy"}, "{f}: no x column in header 'lat,lon' (it has lat and lon "
     "columns: columns: latlon?); accepted names: " + XY_NAMES + "; or map them with columns: {{x: NAME, y: NAME}}"),
    ("east,north\n1,2\n", {"columns": "latlon"}, "{f}: no lat column in header 'east,north' (it has x and y "
     "columns: columns: xy?); accepted names: " + LATLON_NAMES
     + "; or map them with columns: {{lat: NAME, lon: NAME}}"),
    ("e,n\n1,2\n", {"columns": {"x": "e", "y": "north"}}, "{f}: column 'north' not in header 'e,n'"),
    # A file that is no CSV (a mistyped path, /etc/passwd) does not come back in the message (issue 24).
    ("root:x:0:0:root:/root:/bin/bash\nbin:x:1:1::/:\n", {}, "{f}: no x column in its first line, which is not a "
     "CSV header of column names (not shown); accepted names: " + XY_NAMES + "; or map them with columns: "
     "{{x: NAME, y: NAME}}"),
    ("PATH=/usr/bin\x00HOME=/root\n1,2\n", {}, "{f}: no x column in its first line, which is not a CSV header of "
     "column names (not shown); accepted names: " + XY_NAMES + "; or map them with columns: {{x: NAME, y: NAME}}"),
    ("X,Y\n1,2\n3,abc\n", {}, "{f}: row 3: column Y is not a decimal number (a value of 3 characters, not shown)"
     + NOT_A_NUMBER),
    ("X,Y\n1,2\n3\n", {}, "{f}: row 3: column Y is not a decimal number (an empty value)"
     + NOT_A_NUMBER),
    ("X,Y\n1,2\n2_6,2\n", {}, "{f}: row 3: column X is not a decimal number (a value of 3 characters, not shown)"
     + NOT_A_NUMBER),
    ("X,Y\n1,2\nnan,2\n", {}, "{f}: row 3: non-finite value 'nan' in column X"),
    ("X,Y\n1,2\n1,2\n", {}, "{f}: fewer than 2 distinct points"),
    ("X,Y\n1,2\n", {}, "{f}: fewer than 2 distinct points"),
    ("X,Y\n1,2\n2,3\n", {}, "{f}: need at least 7 distinct points for the smoothing fit, got 2 "
     "(use conditioning: thesis for very short recordings)"),
    ("X,Y\n1,2\n2,3\n", {"heading_window": 4, "conditioning": "thesis"},
     "{f}: heading_window must be a positive odd integer, got 4"),
    ("X,Y\n1,2\n2,3\n", {"heading_window": -3, "conditioning": "thesis"},
     "{f}: heading_window must be a positive odd integer, got -3"),
    ("X,Y\n1,2\n2,3\n", {"columns": "XY"}, "columns: unknown 'XY'; accepted: xy, latlon, or a mapping "
     "{{x: NAME, y: NAME}} / {{lat: NAME, lon: NAME}}"),
    ("X,Y\n1,2\n2,3\n", {"columns": {"x": "X", "lat": "Y"}}, "columns: name either both of x, y or both of lat, lon"),
    ("X,Y\n1,2\n2,3\n", {"columns": {"x": "X", "y": "Y", "heading_unit": "grad"}},
     "columns.heading_unit: unknown 'grad'; accepted: rad, deg"),
    ("lat,lon\n1,2\n95,3\n", {"columns": "latlon"},
     "{f}: latitude must lie in (-90, 90) and longitude in [-180, 180] degrees"),
    ("lat,lon\n90,2\n89,3\n", {"columns": "latlon"},
     "{f}: latitude must lie in (-90, 90) and longitude in [-180, 180] degrees"),
    ("X,Y\n1,2\n2,3\n", {"spacing_m": -1.0, "conditioning": "thesis"},
     "{f}: spacing_m: must be in (0, 10] m, got -1.0"),
])
def test_error_messages(tmp_path, text, kwargs, message):
    csv_path = tmp_path / "bad.csv"
    if text is not None:
        csv_path.write_text(text)
    args = {"columns": "xy", "spacing_m": 0.1, **kwargs}
    with pytest.raises(CsvPathError) as info:
        load_path_csv(csv_path, **args)
    assert str(info.value) == message.format(f=csv_path)


# --- the spline conditioning against recordings of known tracks ------------------------------

@pytest.mark.parametrize("shape, sampling_m, noise_m", [
    ("hairpin", 0.1, 0.025), ("chicane", 0.5, 0.05), ("sbend", 0.1, 0.01), ("random", 0.2, 0.03)])
def test_spline_fit_recovers_the_recorded_geometry(tmp_path, shape, sampling_m, noise_m):
    spec = TrackSpec(shape=shape, seed=11, radius_m=12.0, sample_spacing_m=sampling_m, noise_m=noise_m, fmt="xy")
    _, truth = record(spec)
    path = load_path_csv(_write(tmp_path, csv_text(spec)), columns="xy", spacing_m=0.05, noise_m=noise_m,
                         refine="none")
    s, _, distance = truth.project_many(path.points_xy)
    true_kmax = float(np.max(np.abs(truth.curvature_1pm)))
    # The spline alone (refine: none), not the default free knots (tested below).
    # Positions within ~2 noise sigmas, arc length within 0.3 % (the raw polyline is 1-7 % long),
    # curvature within 15 % of the tightest turn's at its peak, and rms within 6 % of it or
    # 0.008 1/m (sparse, noisy samples of a gentle chicane), against 0.03-0.11 1/m of noise left
    # by the thesis's heading averaging.
    assert np.max(distance) < 2.0 * noise_m + 0.01
    assert path.length_m == pytest.approx(truth.length_m, rel=3e-3)
    assert path.fit.recorded_length_m > path.length_m
    assert path.fit.max_abs_curvature_1pm == pytest.approx(true_kmax, rel=0.15)
    k_error = path.curvature_1pm - truth.curvature_at(s)
    assert np.sqrt(np.mean(k_error ** 2)) < max(0.06 * true_kmax, 0.008)
    # The residual is the distance to the fit's foot point (across the track): one coordinate's
    # noise, where the FITPACK fit's parameter-point residual carried both (sqrt 2 x).
    assert path.fit.residual_rms_m == pytest.approx(noise_m, rel=0.2)
    assert path.fit.method == "spline" and not path.fit.closed



@pytest.mark.parametrize("shape, sampling_m, noise_m", [
    ("hairpin", 0.1, 0.025), ("chicane", 0.5, 0.05), ("sbend", 0.1, 0.01), ("random", 0.2, 0.03)])
def test_default_fit_recovers_the_recorded_geometry(tmp_path, shape, sampling_m, noise_m):
    """The default conditioning (the spline refined by the free knots) on the spline test's
    recordings, its peak within issue 21's own limit, 10 % + 0.01 1/m, not the spline's 15 %:
    where the fixes do not resolve the chicane's short arcs (R 24 m, 8 m long, between clothoids;
    0.5 m / 5 cm) BIC rightly takes the simpler peak, which comes out ~25 % high (0.0103 1/m
    against 0.0142 allowed), while the spline rounds it to ~13 %."""
    spec = TrackSpec(shape=shape, seed=11, radius_m=12.0, sample_spacing_m=sampling_m, noise_m=noise_m, fmt="xy")
    _, truth = record(spec)
    path = load_path_csv(_write(tmp_path, csv_text(spec)), columns="xy", spacing_m=0.05, noise_m=noise_m)
    s, _, distance = truth.project_many(path.points_xy)
    true_kmax = float(np.max(np.abs(truth.curvature_1pm)))
    assert path.fit.refinement == "knots"
    assert abs(path.fit.max_abs_curvature_1pm - true_kmax) <= 0.1 * true_kmax + 0.01
    # The other bounds are the spline test's: positions, arc length, rms curvature, residual.
    assert np.max(distance) < 2.0 * noise_m + 0.01
    assert path.length_m == pytest.approx(truth.length_m, rel=3e-3)
    k_error = path.curvature_1pm - truth.curvature_at(s)
    assert np.sqrt(np.mean(k_error ** 2)) < max(0.06 * true_kmax, 0.008)
    assert path.fit.residual_rms_m == pytest.approx(noise_m, rel=0.2)

def test_noisy_recording_thesis_conditioning_keeps_the_noise_the_spline_removes(tmp_path):
    spec = TrackSpec(shape="mixed", seed=2, sample_spacing_m=0.1, noise_m=0.025)
    _, truth = record(spec)
    csv_path = _write(tmp_path, csv_text(spec))
    spline = load_path_csv(csv_path, columns="latlon", spacing_m=0.05)
    thesis = load_path_csv(csv_path, columns="latlon", spacing_m=0.05, conditioning="thesis", heading_window=13)
    true_kmax = float(np.max(np.abs(truth.curvature_1pm)))
    # The measurement: 0.53 1/m with 13 samples against 0.083 true.
    assert np.max(np.abs(thesis.curvature_1pm)) > 3.0 * true_kmax
    assert np.max(np.abs(spline.curvature_1pm)) < 1.15 * true_kmax


def test_closed_loop_is_fitted_periodic(tmp_path):
    spec = TrackSpec(shape="loop", seed=4, sample_spacing_m=0.2, noise_m=0.02, fmt="xy")
    _, truth = record(spec)
    path = load_path_csv(_write(tmp_path, csv_text(spec)), columns="xy", spacing_m=0.05)
    assert path.fit.closed
    # Ends one spacing short of its start, heading continuous across the seam (one turn).
    gap = np.hypot(*(path.points_xy[-1] - path.points_xy[0]))
    assert gap == pytest.approx(path.spacing_m, rel=0.05)
    assert path.heading_rad[-1] - path.heading_rad[0] == pytest.approx(2 * math.pi, abs=0.02)
    assert path.curvature_1pm[-1] == pytest.approx(path.curvature_1pm[0], abs=0.005)
    assert path.length_m == pytest.approx(truth.length_m, rel=3e-3)
    assert load_path_csv(tmp_path / "p.csv", columns="xy", spacing_m=0.05, closed=False).fit.closed is False


@pytest.mark.parametrize("header", ["lat_deg,lon_deg", "Latitude,lng", "LAT,LONGITUDE_DEG"])
def test_latlon_aliases(tmp_path, header):
    spec = TrackSpec(shape="hairpin", seed=1, noise_m=0.01)
    rows = csv_text(spec).splitlines()[1:]
    body = "\n".join(",".join(r.split(",")[1:]) for r in rows)
    path = load_path_csv(_write(tmp_path, header + "\n" + body + "\n"), columns="latlon", spacing_m=0.1)
    assert path.length_m == pytest.approx(record(spec)[1].length_m, rel=3e-3)


def test_column_mapping_and_recorded_heading(tmp_path):
    xy, truth = record(TrackSpec(shape="sbend", seed=5, noise_m=0.01, fmt="xy"))
    s, _, _ = truth.project_many(xy)
    compass_deg = np.degrees(0.5 * math.pi - truth.heading_at(s))
    lines = ["E,N,hdg"] + [f"{x:.4f},{y:.4f},{h:.4f}" for (x, y), h in zip(xy, compass_deg)]
    csv_path = _write(tmp_path, "\n".join(lines) + "\n")
    columns = {"x": "E", "y": "N", "heading": "hdg", "heading_unit": "deg", "heading_convention": "compass"}
    path = load_path_csv(csv_path, columns=columns, spacing_m=0.05)
    s_fit, _, _ = truth.project_many(path.points_xy)
    assert np.max(np.abs(_wrap_rad(path.heading_rad - truth.heading_at(s_fit)))) < 0.01
    assert path.fit.notes == ()


def test_an_unused_heading_column_is_reported(tmp_path):
    xy, _ = record(TrackSpec(shape="hairpin", seed=5, noise_m=0.01, fmt="xy"))
    lines = ["x_m,y_m,heading_rad"] + [f"{x:.4f},{y:.4f},0.0" for x, y in xy]
    path = load_path_csv(_write(tmp_path, "\n".join(lines) + "\n"), columns="xy", spacing_m=0.05)
    assert path.fit.notes == ("column 'heading_rad' is not used (the heading comes from the positions); "
                              "name it with path.csv.columns: {..., heading: heading_rad} to use it",)
