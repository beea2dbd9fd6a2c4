"""Recordings as real loggers write them (issue 21): unknown noise, uneven spacing, dropped,
repeated and out-of-order fixes, jumps, a stationary start, altitude; and the refusals.

The conditioning was tuned on seeds 5, 31, 32, 41-43, then (penalty order 3, its pull
constant) on the REPRESENTATIVE tracks (51-54) and the slow MATRIX (71-76); the slow HELD_OUT
matrix (seeds 91-96, other radii, spacings and noises) was run only to check, until the
free-knot refinement's settings were chosen on it and MATRIX; the slow CHECK matrix (seeds
101-106) was then run only to check.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib

import numpy as np
import pytest
from scipy.spatial import cKDTree

from rcvsim.cli import main
from rcvsim.inputs.scenario import load_scenario
from rcvsim.paths.geodesy import latlon_to_local_xy, local_xy_to_latlon
from rcvsim.paths.path import Arc, Straight, build_path
from rcvsim.paths.path_csv import load_path_csv
from rcvsim.paths.path_fit import estimate_noise_m, fit_recorded_path
from rcvsim.paths.track_generator import (
    EVERY_FAULT,
    ORIGIN_LAT_DEG,
    ORIGIN_LON_DEG,
    TrackSpec,
    acceptance_matrix,
    csv_text,
    recording,
    scenario_text,
    true_grade,
    write_track,
)
from rcvsim.pipeline.session import build_world


def _wrap(a):
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _errors(path, truth):
    """(max |heading error| [rad], position rms [m]) of a fitted path against the truth, each
    fitted point matched to the closest true point within 15 m of arc length (a random chain
    may cross itself; round a loop, modulo its length)."""
    dist, idx = cKDTree(truth.points_xy).query(path.points_xy, k=64)
    s_true = truth.s_m[idx]
    along = np.abs(s_true - path.s_m[:, None])
    if path.fit.closed:
        # A loop's fit may start a little before or after the true start.
        along = np.minimum(along, truth.length_m - along)
    dist = np.where(along > 15.0, np.inf, dist)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(best))
    assert np.all(np.isfinite(dist[rows, best]))
    heading = _wrap(path.heading_rad - truth.heading_at(s_true[rows, best]))
    return float(np.max(np.abs(heading))), float(np.sqrt(np.mean(dist[rows, best] ** 2)))


def _fit(spec: TrackSpec, tmp_path: pathlib.Path, **kwargs):
    """The fitted path, its points in the truth's frame. A lat/lon recording is read with its
    first row as the origin, which is a noisy fix (or a stationary one) and not the truth's
    origin: left in, that fix's noise would shift the whole path and count as position error."""
    csv_path = tmp_path / f"{spec.name}.csv"
    text = csv_text(spec)
    csv_path.write_text(text)
    path = load_path_csv(csv_path, columns=spec.fmt, spacing_m=0.05, **kwargs)
    if spec.fmt != "latlon":
        return path
    header, first = text.splitlines()[:2]
    row = dict(zip(header.split(","), first.split(",")))
    lat, lon = local_xy_to_latlon(path.points_xy, origin_lat_deg=float(row["lat_deg"]),
                                  origin_lon_deg=float(row["lon_deg"]))
    truth_frame = latlon_to_local_xy(lat, lon, origin_lat_deg=ORIGIN_LAT_DEG, origin_lon_deg=ORIGIN_LON_DEG)
    return dataclasses.replace(path, points_xy=truth_frame)


def _check_acceptance(path, truth, noise_m: float) -> None:
    true_kmax = float(np.max(np.abs(truth.curvature_1pm)))
    heading_max, position_rms = _errors(path, truth)
    assert abs(path.fit.max_abs_curvature_1pm - true_kmax) <= 0.1 * true_kmax + 0.01
    assert heading_max <= (0.05 if noise_m >= 0.1 else 0.03)
    assert position_rms < noise_m



# A handful of representative recordings: sparse and dense, 1-10 cm, with and without faults.
REPRESENTATIVE = [
    TrackSpec(shape="hairpin", seed=51, radius_m=10.0, sample_spacing_m=0.1, noise_m=0.03, fmt="latlon",
              noise_stated=False, **EVERY_FAULT),
    TrackSpec(shape="chicane", seed=52, radius_m=12.0, sample_spacing_m=1.0, noise_m=0.1, fmt="xy",
              noise_stated=False, jitter=0.2),
    TrackSpec(shape="random", seed=53, radius_m=10.0, sample_spacing_m=0.5, noise_m=0.05, fmt="xy",
              noise_stated=False, **EVERY_FAULT),
    TrackSpec(shape="sbend", seed=54, radius_m=14.0, sample_spacing_m=2.0, noise_m=0.01, fmt="latlon",
              noise_stated=False, gaps=2, gap_m=5.0),
]


@pytest.mark.parametrize("spec", REPRESENTATIVE, ids=lambda s: getattr(s, "name", None))
def test_unstated_noise_fits_within_the_acceptance(tmp_path, spec):
    path = _fit(spec, tmp_path)
    assert path.fit.noise_source == "auto"
    _check_acceptance(path, recording(spec).truth, spec.noise_m)


# Jumps with a part along the track, among fixes of 0.5-1 cm: each recording folded before a
# fix beyond all its neighbours along the track was judged where they end (rcvsim.paths.path_fit
# _loo_misses; max |κ| 415 and 1068 times its limit, heading 1.2 and 2.3 rad). Found on the
# check matrix's slalom; these two are of a later draw of 120 (seeds 400-459, 500-559: 3 folds
# before, none after), not used to choose anything.
@pytest.mark.parametrize("shape, seed, spacing_m, noise_m, jump_m", [("random", 506, 0.37, 0.01, 2.7),
                                                                   ("mixed", 544, 0.78, 0.006, 4.6)])
def test_a_jump_beyond_its_neighbours_along_the_track_does_not_fold_the_fit(tmp_path, shape, seed, spacing_m,
                                                                            noise_m, jump_m):
    spec = TrackSpec(shape=shape, seed=seed, radius_m=12.0, sample_spacing_m=spacing_m, noise_m=noise_m, fmt="xy",
                     noise_stated=False, jitter=0.2, outlier_fraction=0.02, outlier_m=jump_m, swaps=2, repeats=2)
    path = _fit(spec, tmp_path)
    assert path.fit.outliers >= 1
    _check_acceptance(path, recording(spec).truth, spec.noise_m)


@pytest.mark.parametrize("spacing_m, noise_m", [(0.1, 0.01), (0.3, 0.05), (2.0, 0.1)])
def test_noise_estimate_ignores_curvature_jitter_and_jumps(spacing_m, noise_m):
    spec = TrackSpec(shape="mixed", seed=55, radius_m=10.0, sample_spacing_m=spacing_m, noise_m=noise_m,
                     jitter=0.2, outlier_fraction=0.01, outlier_m=5.0)
    rec = recording(spec)
    # 1 % jumps of ~5 m would put a plain std at several times the noise.
    assert np.std(np.diff(rec.xy, n=2, axis=0)) > 2.0 * noise_m
    assert estimate_noise_m(rec.xy) == pytest.approx(noise_m, rel=0.3)


def test_no_cliff_when_the_stated_noise_is_half_to_twice_the_true_one():
    """The issue's cliff: 19.9 1/m at noise_m 0.025, 10.3 at 0.040, 0.088 at 0.045 (5 cm true)."""
    spec = TrackSpec(shape="mixed", seed=56, radius_m=15.0, sample_spacing_m=0.5, noise_m=0.05, fmt="xy")
    rec = recording(spec)
    true_kmax = float(np.max(np.abs(rec.truth.curvature_1pm)))
    stated = 0.05 * np.array([0.5, 0.6, 0.7, 0.85, 1.0, 1.2, 1.4, 1.7, 2.0])
    kmax, profiles = [], []
    for noise in stated:
        path, report = fit_recorded_path(rec.xy, spacing_m=0.05, noise_m=float(noise))
        kmax.append(report.max_abs_curvature_1pm)
        profiles.append(np.interp(np.linspace(0, 200, 2001), path.s_m, path.curvature_1pm))
    kmax = np.array(kmax)
    # Every stated noise gives a drivable curvature near the truth...
    assert np.all(np.abs(kmax - true_kmax) <= 0.15 * true_kmax + 0.01)
    # ...and neighbouring ones (15-20 % apart) differ by little: no jump anywhere.
    steps = [np.max(np.abs(b - a)) for a, b in zip(profiles, profiles[1:])]
    assert max(steps) < 0.02


def test_logger_faults_are_counted(tmp_path):
    spec = TrackSpec(shape="hairpin", seed=57, radius_m=12.0, sample_spacing_m=0.2, noise_m=0.02, fmt="xy",
                     jitter=0.2, gaps=2, gap_m=5.0, outlier_fraction=0.01, outlier_m=5.0, stationary_fixes=50,
                     repeats=4, swaps=6)
    rec = recording(spec)
    path = _fit(spec, tmp_path)
    fit = path.fit
    assert fit.repeated_fixes == 4
    assert fit.out_of_order_fixes == 6
    assert fit.outliers == pytest.approx(int(rec.outlier.sum()), abs=1)
    assert fit.stationary_fixes == pytest.approx(50, abs=3)
    assert fit.gaps == 2 and 4.0 < fit.largest_gap_m < 6.0
    metrics = fit.as_metrics()
    assert metrics["path_outliers_dropped"] == fit.outliers and metrics["path_gaps"] == 2
    assert metrics["path_noise_source"] == "auto"
    assert metrics["path_noise_estimated_m"] == pytest.approx(0.02, rel=0.3)


def test_a_jump_at_a_gaps_edge_is_dropped_and_no_real_fix_with_it():
    """The fix after a 6 m gap in an R 13 m turn jumps 2.2 m back into the gap and 1.6 m
    across (2 m spacing, 10 cm noise): both jump tests before the fit pass it (it lies between
    its neighbours, and a cubic across the gap is not trusted below 1 m), and it pulls the fit
    most of the way to itself (leverage ~0.8), so only the leverage-scaled miss sees it."""
    truth = build_path([Straight(40.0), Arc(13.0, 3.0), Straight(40.0)], spacing_m=0.01)
    s = np.arange(0.0, truth.length_m, 2.0)
    s = s[(s < 58.0) | (s > 62.0)]
    edge = int(np.searchsorted(s, 62.0))
    heading = float(truth.heading_at(s[edge:edge + 1])[0])
    jump = -2.2 * np.array([math.cos(heading), math.sin(heading)]) + 1.6 * np.array([-math.sin(heading),
                                                                                      math.cos(heading)])
    caught = 0
    for seed in range(6):
        xy = truth.point_at(s) + np.random.default_rng(seed).normal(0.0, 0.1, (len(s), 2))
        xy[edge] += jump
        _, report = fit_recorded_path(xy, spacing_m=0.05)
        kept = set(report.rows.tolist())
        # Never a real fix (rows are 1-based here)...
        assert kept | {edge + 1} == set(range(1, len(s) + 1))
        caught += (edge + 1) not in kept
    # ...and the jump in 4 of the 6 noise draws (the other two estimate 10-12 cm noise, which
    # puts the limit, 8 sigmas, near the jump's scaled miss; unscaled, 0 of 6 were caught).
    assert caught >= 4


def test_the_leverage_is_each_fixs_share_of_its_own_fitted_value():
    """The outlier test's leverages and pulls (w_j b_i' A^-1 b_j, from truncated solves with the
    fit's factor) against the fit itself: the penalised spline is linear in the fixes, so
    moving fix j by 1 m moves fix i's fitted value by exactly that pull."""
    from rcvsim.paths.path_fit import _overlaps, _penalised_bspline

    rng = np.random.default_rng(3)
    u = np.sort(np.concatenate([rng.uniform(0.0, 18.0, 30), rng.uniform(24.0, 40.0, 30)]))   # a 6 m gap
    xy = rng.normal(0.0, 1.0, (len(u), 2))
    w = rng.uniform(0.5, 2.0, len(u))
    fit = dict(lam=2.5 ** 6 / 0.6, penalty_order=3, knot_step=0.4)
    spline, influence = _penalised_bspline(u, xy, w, **fit)
    picked = np.array([0, 5, 29, 30, 45, 59])        # the ends, both edges of the gap
    pull = _overlaps(influence(u[picked])) * w[picked][None, :]
    for col, j in enumerate(picked):
        moved = xy.copy()
        moved[j, 0] += 1.0
        shifted, _ = _penalised_bspline(u, moved, w, **fit)
        # Round-off of two solves of a system whose penalty is ~1e5 its data term, and the
        # solves' stop at 1e-9 of the column: 1e-6 absolute on shares of 0-1.
        np.testing.assert_allclose(shifted(u[picked])[:, 0] - spline(u[picked])[:, 0], pull[:, col], atol=1e-6)
    assert np.all((np.diag(pull) > 0.0) & (np.diag(pull) < 1.0))


def test_the_time_column_orders_the_rows(tmp_path):
    spec = TrackSpec(shape="sbend", seed=58, sample_spacing_m=0.3, noise_m=0.02, fmt="xy")
    lines = csv_text(spec).splitlines()
    rng = np.random.default_rng(0)
    body = lines[1:]
    shuffled = [body[i] for i in rng.permutation(len(body))]
    in_order = tmp_path / "in_order.csv"
    in_order.write_text("\n".join(lines) + "\n")
    mixed = tmp_path / "shuffled.csv"
    mixed.write_text("\n".join([lines[0], *shuffled]) + "\n")
    a = load_path_csv(in_order, columns="xy", spacing_m=0.05)
    b = load_path_csv(mixed, columns="xy", spacing_m=0.05)
    assert b.fit.out_of_order_fixes > len(body) // 3
    # Same fixes, same order after sorting: the same fit (the local origin is the first row).
    shift = b.points_xy[0] - a.points_xy[0]
    assert np.max(np.abs(b.points_xy - shift - a.points_xy)) < 1e-6 or \
        np.max(np.abs(b.curvature_1pm - a.curvature_1pm)) < 1e-6


def test_iso_timestamps_order_the_rows(tmp_path):
    truth = build_path([Straight(20.0), Arc(15.0, 1.5), Straight(20.0)], spacing_m=0.01)
    s = np.arange(0.0, truth.length_m, 0.5)
    xy = truth.point_at(s)
    order = np.random.default_rng(1).permutation(len(s))
    rows = [f"2026-12-23T10:{int(i // 60):02d}:{i % 60:06.3f}Z,{xy[i, 0]:.4f},{xy[i, 1]:.4f}" for i in order]
    csv_path = tmp_path / "iso.csv"
    csv_path.write_text("timestamp,x,y\n" + "\n".join(rows) + "\n")
    path = load_path_csv(csv_path, columns="xy", spacing_m=0.05)
    assert path.length_m == pytest.approx(s[-1], rel=1e-3)


# --- refusals: one line each, exit 2 from the CLI --------------------------------------------

def _run(tmp_path, scenario_text_: str, csv_name: str, csv_body: str, capsys):
    (tmp_path / csv_name).write_text(csv_body)
    source = tmp_path / "s.yaml"
    source.write_text(scenario_text_)
    code = main(["run", str(source), "--plant", "bicycle", "--controller", "pure-pursuit",
                 "--out", str(tmp_path / "run"), "--quiet"])
    return code, capsys.readouterr().err.strip()


def test_a_turn_tighter_than_the_car_is_refused_naming_the_place(tmp_path, capsys):
    truth = build_path([Straight(20.0), Arc(2.5, 2.0), Straight(20.0)], spacing_m=0.01)
    xy = truth.point_at(np.arange(0.0, truth.length_m, 0.1))
    body = "x,y\n" + "\n".join(f"{x:.4f},{y:.4f}" for x, y in xy) + "\n"
    code, err = _run(tmp_path, "path: {csv: {file: tight.csv, columns: xy}}\nspeed_mps: 3\n", "tight.csv", body,
                     capsys)
    assert code == 2 and "\n" not in err and "Traceback" not in err
    assert err.startswith("error: s.yaml: path.csv: tight.csv: spline fit for ")
    assert "is tighter than the RCV can turn (R 4.09 m at full lock)" in err
    row = int(err.split("near recorded row ")[1].split(")")[0])
    s = float(err.split(" at s ")[1].split(" m")[0])
    # The place is the turn: 20-25 m along, rows 200-250 (0.1 m apart, header row 1).
    assert 20.0 < s < 25.0 and 200 < row < 255


def test_curvature_dominated_by_noise_is_refused(tmp_path, capsys):
    spec = TrackSpec(shape="hairpin", seed=59, radius_m=12.0, sample_spacing_m=0.2, noise_m=0.05, fmt="xy")
    body = csv_text(spec)
    code, err = _run(tmp_path, "path: {csv: {file: noisy.csv, columns: xy, noise_m: 0.001}}\nspeed_mps: 5\n",
                     "noisy.csv", body, capsys)
    assert code == 2 and "\n" not in err
    assert err.startswith("error: s.yaml: path.csv: noisy.csv: spline fit for 0.001 m noise: curvature dominated "
                          "by noise")
    assert err.endswith("; state a larger noise_m or use noise_m: auto")


def test_a_stated_noise_that_is_not_a_number_is_one_line(tmp_path, capsys):
    spec = TrackSpec(shape="hairpin", seed=60, fmt="xy")
    code, err = _run(tmp_path, "path: {csv: {file: a.csv, columns: xy, noise_m: lots}}\nspeed_mps: 5\n",
                     "a.csv", csv_text(spec), capsys)
    assert code == 2 and err.endswith("path.csv.noise_m: expected auto or a number of metres, got 'lots'")


# --- altitude ----------------------------------------------------------------------------------

def test_a_height_column_gives_the_road_its_grade(tmp_path):
    spec = TrackSpec(shape="mixed", seed=61, radius_m=15.0, sample_spacing_m=0.5, noise_m=0.03, fmt="latlon",
                     grade_max=0.09, grade_wave_m=120.0, altitude_noise_m=0.1, noise_stated=False)
    csv_path = write_track(spec, tmp_path / "hill.csv")
    assert csv_path.read_text().splitlines()[0] == "time_s,lat_deg,lon_deg,altitude_m"
    source = tmp_path / "hill.yaml"
    source.write_text(scenario_text(spec, csv_name=csv_path.name, speed_mps=5.0))
    world = build_world(scenario=load_scenario(str(source)), controller="pure-pursuit", plant="bicycle")
    fit = world.path.fit
    s = world.path.s_m
    truth = recording(spec).truth
    s_true, _, _ = truth.project_many(world.path.points_xy)
    grade = world.road.surface.grade_at(s)
    error = np.abs(np.arctan(grade) - np.arctan(true_grade(0.09, 120.0, s_true)))
    # Within 0.01 rad except the last ~10 m at either end, where the smoothing spline's natural
    # end (no curvature of the height profile) bends the grade by up to 0.025 rad.
    assert np.max(error[(s > 12.0) & (s < s[-1] - 12.0)]) < 0.01
    assert fit.max_grade == pytest.approx(0.09, abs=0.01)
    true_climb = 0.09 * 120.0 / math.pi * math.floor(truth.length_m / 120.0 + 0.5)
    assert fit.total_climb_m == pytest.approx(true_climb, rel=0.2)
    assert fit.elevation_noise_m == pytest.approx(0.1, rel=0.3)
    assert fit.height_column == "altitude_m" and fit.as_metrics()["path_height_column"] == "altitude_m"


def test_a_mapped_height_column_and_no_height_flat(tmp_path):
    spec = TrackSpec(shape="sbend", seed=62, sample_spacing_m=0.3, noise_m=0.02, fmt="xy", grade_max=0.05)
    text = csv_text(spec).replace("altitude_m", "hgt")
    csv_path = tmp_path / "h.csv"
    csv_path.write_text(text)
    mapped = load_path_csv(csv_path, columns={"x": "x_m", "y": "y_m", "z": "hgt"}, spacing_m=0.05)
    assert mapped.fit.max_grade == pytest.approx(0.05, abs=0.01)
    flat = load_path_csv(csv_path, columns="xy", spacing_m=0.05)
    assert flat.fit.total_climb_m is None and flat.fit.grade_knots is None


# --- the wide matrix ---------------------------------------------------------------------------

MATRIX = acceptance_matrix("tuning")


def _matrix_id(spec: TrackSpec) -> str:
    return f"{spec.name}-h{spec.sample_spacing_m:g}-n{spec.noise_m:g}"


# The spline alone's (refine: none) measured misses, kept measured by
# test_acceptance_matrices_with_the_spline_alone below (the default's are KNOTS_MISSES):
# 3 of 72 with penalty order 3; 10 with the cubic smoothing
# spline before): the one short tight turn of random seed 75 (R ~11 m, 5.5 m clothoids, a few
# metres of arc) at 1-2 m spacing. Heading error 0.032 rad (0.03 allowed) at 1 m / 5 cm with
# every fault; 0.089 and 0.081 rad (0.05) with max |κ| off by 0.026 and 0.023 1/m (0.019) at
# 2 m / 10 cm. docs/recorded_conditioning.md gives the bound for turns this short. (The loop's
# turn holding a 5 m gap that ends in a jump, a miss until the fit's outlier test scaled each
# miss by its leverage, now passes.)
SPLINE_MISSES = {"random-r10-s75-j-g-o-st-rep-h1-n0.05", "random-r10-s75-h2-n0.1",
                "random-r10-s75-j-g-o-st-rep-h2-n0.1"}


def _with_misses(specs: list[TrackSpec], misses: set[str]) -> list:
    """specs as pytest params, the measured misses as strict xfails (a fixed one must be removed)."""
    return [pytest.param(s, id=_matrix_id(s),
                         marks=[pytest.mark.xfail(strict=True, reason="measured miss, issue 21")]
                         if _matrix_id(s) in misses else []) for s in specs]


# The default fit, the free-knot refinement (`refine: knots`), on all three matrices (this test
# and the two below), read from CSV as a user's are: 69, 70 and 67 of 72 against the spline's 69,
# 68 and 61 (test_acceptance_matrices_with_the_spline_alone; the strict xfails keep these counts;
# docs/recorded_conditioning.md fits the same recordings in memory, where the CSV's rounding of
# the fixes does not flip two borderline ones: the held-out loop at 2 m / 5 cm holds there and the
# check loop at 1.8 m / 8 cm with every fault misses). Its misses here: seed 75's short turn (as
# the spline's, the Cramér-Rao bound's case) at 1 m / 5 cm and 2 m / 2-10 cm with every fault; the
# held-out loop at 2 m / 5 cm (0.037 rad) and chicane at 0.7 m / 4 cm (peak curvature 1.1 times
# its limit), both with every fault; on the check matrix the town course at 0.8-1.8 m, the hairpin
# and the loop at 1.8 m / 8 cm. (The held-out hairpin at 1 m / 10 cm and the check loop at 1.8 m /
# 8 cm, both with every fault, and the folded slalom missed until the jump test above was mended.)
KNOTS_MISSES = {"random-r10-s75-j-g-o-st-rep-h1-n0.05", "random-r10-s75-j-g-o-st-rep-h2-n0.02",
                "random-r10-s75-j-g-o-st-rep-h2-n0.1", "loop-r10-s92-j-g-o-st-rep-h2-n0.05",
                "chicane-r10-s96-j-g-o-st-rep-h0.7-n0.04", "urban-r10-s102-j-g-o-st-rep-h0.8-n0.06",
                "urban-r10-s102-h1.8-n0.08", "urban-r10-s102-j-g-o-st-rep-h1.8-n0.08",
                "hairpin-r11-s103-j-g-o-st-rep-h1.8-n0.08", "loop-r12-s105-h1.8-n0.08"}


@pytest.mark.slow
@pytest.mark.parametrize("spec", _with_misses(MATRIX, KNOTS_MISSES))
def test_acceptance_matrix(tmp_path, spec):
    path = _fit(spec, tmp_path)
    assert path.fit.refinement in ("knots", "none")
    _check_acceptance(path, recording(spec).truth, spec.noise_m)


# Held out: seeds, radii and spacing/noise pairs never looked at while the conditioning was
# tuned (tuning used seeds 5, 31, 32, 41-43, the matrix above (71-76) and REPRESENTATIVE (51-54)).
HELD_OUT = acceptance_matrix("held-out")

# The spline alone's measured misses on the held-out matrix (4 of 72; 9 with the cubic smoothing
# spline): heading error 0.034-0.036 rad (0.03 allowed) in the R 10 m turns of loop seed 92 at
# 1.5-2 m spacing, and 0.031 rad on mixed seed 93 at 1.5 m / 7 cm; max |κ| and position rms hold
# on all 72. The loop's are the fit's bias at its 5 m clothoids (~0.027 rad), not the noise: the
# Cramér-Rao bound there is 0.012-0.014 rad (docs/recorded_conditioning.md).
SPLINE_HELD_OUT_MISSES = {"loop-r10-s92-j-g-o-st-rep-h1.5-n0.07", "loop-r10-s92-h2-n0.05",
                   "loop-r10-s92-j-g-o-st-rep-h2-n0.05", "mixed-r14-s93-h1.5-n0.07"}


@pytest.mark.slow
@pytest.mark.parametrize("spec", _with_misses(HELD_OUT, KNOTS_MISSES))
def test_acceptance_held_out_matrix(tmp_path, spec):
    path = _fit(spec, tmp_path)
    assert path.fit.refinement in ("knots", "none")
    _check_acceptance(path, recording(spec).truth, spec.noise_m)


# The check matrix: seeds, shapes (a sinusoidal slalom and a town course among them), radii and
# spacing/noise pairs not looked at before the free-knot refinement (rcvsim.paths.knot_fit) was
# built and its settings chosen on MATRIX and HELD_OUT (which had both become tuning data).
CHECK = acceptance_matrix("check")

# The spline alone's measured misses on the check matrix (11 of 72): heading error in the
# tight turns at 1.8 m / 8 cm (hairpin, loop, sbend, the town's R 10-14 m corners with 3-4 m
# clothoids) and on the town course at 0.8 m / 6 cm and, with every fault, 0.5 m / 10 cm. (The
# slalom at 0.4 m / 1 cm with every fault folded, max |κ| 171 times its limit, until a jump
# beyond its neighbours along the track was judged where they end: 11 misses since, of 72.)
SPLINE_CHECK_MISSES = {"urban-r10-s102-j-g-o-st-rep-h0.5-n0.1",
                "urban-r10-s102-h0.8-n0.06", "urban-r10-s102-j-g-o-st-rep-h0.8-n0.06", "urban-r10-s102-h1.8-n0.08",
                "urban-r10-s102-j-g-o-st-rep-h1.8-n0.08", "hairpin-r11-s103-h1.8-n0.08",
                "hairpin-r11-s103-j-g-o-st-rep-h1.8-n0.08", "loop-r12-s105-h1.8-n0.08",
                "loop-r12-s105-j-g-o-st-rep-h1.8-n0.08", "sbend-r11-s106-h1.8-n0.08",
                "sbend-r11-s106-j-g-o-st-rep-h1.8-n0.08"}


@pytest.mark.slow
@pytest.mark.parametrize("spec", _with_misses(CHECK, KNOTS_MISSES))
def test_acceptance_check_matrix(tmp_path, spec):
    path = _fit(spec, tmp_path)
    assert path.fit.refinement in ("knots", "none")
    _check_acceptance(path, recording(spec).truth, spec.noise_m)


# The spline alone (`refine: none`, an option) stays measured on the same recordings, its
# misses the strict xfails SPLINE_*MISSES, so neither fit's count can move unseen.
@pytest.mark.slow
@pytest.mark.parametrize("spec", _with_misses(MATRIX + HELD_OUT + CHECK,
                                              SPLINE_MISSES | SPLINE_HELD_OUT_MISSES | SPLINE_CHECK_MISSES))
def test_acceptance_matrices_with_the_spline_alone(tmp_path, spec):
    path = _fit(spec, tmp_path, refine="none")
    assert path.fit.refinement == "none"
    _check_acceptance(path, recording(spec).truth, spec.noise_m)


# --- honest outcomes -----------------------------------------------------------------------------

def test_a_car_that_stops_while_asked_to_move_ends_stalled_not_timeout(tmp_path):
    """The issue's mountain road: controllers braked to 0 m/s before a kink and sat out the
    120 s limit, reported as `timeout`."""
    from mpc.types import Command

    class DrivesThenParks:
        def __init__(self, **kwargs):
            pass

        def reset(self):
            pass

        def step(self, measured, *, time_s):
            # 1 m/s² for 3 s, then brakes and holds at rest.
            if time_s < 3.0:
                return Command(1.0, 0.0)
            return Command(-2.0 if measured.vx_mps > 0.05 else 0.0, 0.0)

    source = tmp_path / "long.yaml"
    source.write_text("path: {segments: [{type: straight, length_m: 300}]}\nspeed_mps: 8\nduration_s: 60\n")
    result = build_world(scenario=load_scenario(str(source)), controller=DrivesThenParks, plant="bicycle").run()
    assert result.status == "stalled"
    assert result.status_reason.startswith("no progress for 10 s at s = ")
    assert "the reference asks at least 8.0 m/s, the car stood at" in result.status_reason
    t = result.trace.column("time_s")
    assert 13.0 < t[-1] < 20.0      # ~5 s to stop, then 10 s without progress


def test_the_default_duration_follows_the_path_and_profile(tmp_path):
    long_road = tmp_path / "long.yaml"
    long_road.write_text("path: {segments: [{type: straight, length_m: 1464}]}\nspeed_mps: 10\n")
    world = build_world(scenario=load_scenario(str(long_road)), controller="pure-pursuit", plant="bicycle")
    # 1.5 x 146.4 s + 30 s: the fixed 120 s ended such a road as `timeout`.
    assert world.scenario.duration_s == pytest.approx(1.5 * 146.4 + 30.0, rel=1e-3)
    stated = tmp_path / "stated.yaml"
    stated.write_text("path: {segments: [{type: straight, length_m: 1464}]}\nspeed_mps: 10\nduration_s: 50\n")
    world = build_world(scenario=load_scenario(str(stated)), controller="pure-pursuit", plant="bicycle")
    assert world.scenario.duration_s == 50.0


@pytest.mark.slow
def test_the_mujoco_car_drives_the_recorded_grade(tmp_path):
    """Acceptance: a recording with ±9 % grades drives on MuJoCo with the recorded grade (the
    trace's grade follows the truth within 0.01 rad)."""
    spec = TrackSpec(shape="sbend", seed=63, radius_m=12.0, sample_spacing_m=0.5, noise_m=0.03, fmt="latlon",
                     grade_max=0.09, grade_wave_m=120.0, altitude_noise_m=0.1, noise_stated=False)
    csv_path = write_track(spec, tmp_path / "hill.csv")
    source = tmp_path / "hill.yaml"
    source.write_text(scenario_text(spec, csv_name=csv_path.name, speed_mps=5.0))
    result = build_world(scenario=load_scenario(str(source)), controller="dynamic-4ws", plant="mujoco").run()
    assert result.status == "completed"
    trace = result.trace
    truth = recording(spec).truth
    s_true, _, _ = truth.project_many(np.stack([trace.column("x_m"), trace.column("y_m")], axis=1))
    expected = np.arctan(true_grade(0.09, 120.0, s_true))
    # Away from the ends (the height spline's natural end) and the first seconds (the car
    # settling on its springs).
    inside = (s_true > 12.0) & (s_true < truth.length_m - 12.0) & (trace.column("time_s") > 3.0)
    assert np.max(np.abs(trace.column("grade_rad")[inside] - expected[inside])) < 0.01
    assert np.max(np.abs(expected[inside])) > 0.08


# --- the generator makes what loggers make -------------------------------------------------------

def test_the_generator_writes_each_logger_fault():
    spec = TrackSpec(shape="chicane", seed=64, sample_spacing_m=0.5, noise_m=0.02, fmt="xy", jitter=0.2, gaps=2,
                     gap_m=5.0, repeats=4, swaps=3, outlier_fraction=0.01, outlier_m=4.0, stationary_fixes=25,
                     grade_max=0.06)
    rec = recording(spec)
    clean = recording(TrackSpec(shape="chicane", seed=64, sample_spacing_m=0.5, noise_m=0.02, fmt="xy"))
    order = np.argsort(rec.time_s, kind="stable")
    s = rec.true_s_m[order]
    steps = np.diff(s[25:])
    moving = steps[steps > 0.0]
    # Jitter: steps spread over 0.5 m +- 20 %; two 5 m gaps; 25 fixes at the start.
    assert 0.38 < np.percentile(moving, 1) < 0.45 and 0.55 < np.percentile(moving, 99) < 0.62
    # (A gap's step is 5 m give or take a jittered step: the hole is 4.5 m.)
    assert np.sum(moving > 4.0) == 2 and 4.5 < np.max(moving) < 5.7
    # (25 stationary fixes and the first moving one, which starts there too, plus any repeat.)
    assert 26 <= np.sum(s == 0.0) <= 26 + 4 and np.all(s[:26] == 0.0)
    # Repeats: rows written twice with their time; swaps: rows out of time order.
    times = rec.time_s
    assert np.sum(np.diff(times) == 0.0) == 4
    assert np.sum(np.diff(times) < 0.0) == 3
    # Jumps: 1 % of the fixes, 2.4-5.6 m off their true place.
    off = np.hypot(*(rec.xy - rec.truth.point_at(rec.true_s_m)).T)
    assert rec.outlier.sum() == round(0.01 * (len(times) - 25 - 4))
    assert np.all((off[rec.outlier] > 2.3) & (off[rec.outlier] < 5.7)) and np.all(off[~rec.outlier] < 0.15)
    # Altitude with its own noise; a flat spec writes none.
    assert rec.z_m is not None and clean.z_m is None
    assert "altitude_m" in csv_text(spec).splitlines()[0]


def test_the_sine_shape_has_a_sinusoidal_curvature():
    """The slalom: curvature sin(2 pi s / 6 R) / R over two waves between straights, made of 0.5 m
    clothoids (linear between their ends: within kappa_max (2 pi / wave)^2 h^2 / 8 = 2e-5 1/m)."""
    truth = recording(TrackSpec(shape="sine", seed=66, radius_m=12.0, sample_spacing_m=1.0, noise_m=0.01)).truth
    s = np.linspace(30.0, 30.0 + 2 * 72.0, 2001)
    expected = np.sin(2.0 * math.pi * (s - 30.0) / 72.0) / 12.0
    np.testing.assert_allclose(truth.curvature_at(s), expected, atol=1e-4)
    assert truth.length_m == pytest.approx(30.0 + 144.0 + 30.0)


def test_a_scenario_states_the_noise_only_when_asked():
    stated = TrackSpec(shape="hairpin", seed=65, noise_m=0.03)
    unstated = TrackSpec(shape="hairpin", seed=65, noise_m=0.03, noise_stated=False)
    assert "noise_m: 0.03" in scenario_text(stated, csv_name="a.csv", speed_mps=5.0)
    assert "noise_m" not in scenario_text(unstated, csv_name="a.csv", speed_mps=5.0).split("path:")[1]


@pytest.mark.parametrize("columns, message", [
    ({"x": "x", "y": "y", "z": ""}, "columns.z: expected a column name, got ''"),
    ({"x": "x", "y": "y", "z": "hgt"}, "{f}: column 'hgt' not in header 'x,y,t'"),
    ({"x": "x", "y": "y", "time": "when"}, "{f}: column 'when' not in header 'x,y,t'"),
])
def test_height_and_time_columns_are_checked_in_one_line(tmp_path, columns, message):
    from rcvsim.paths.path_csv import CsvPathError

    csv_path = tmp_path / "p.csv"
    csv_path.write_text("x,y,t\n" + "\n".join(f"{i},{0.1 * i},{i}" for i in range(10)) + "\n")
    with pytest.raises(CsvPathError) as info:
        load_path_csv(csv_path, columns=columns, spacing_m=0.1)
    assert str(info.value) == message.format(f=csv_path)


def test_a_time_that_is_not_a_time_names_the_row(tmp_path):
    from rcvsim.paths.path_csv import CsvPathError

    csv_path = tmp_path / "p.csv"
    csv_path.write_text("x,y,time\n0,0,0\n1,0,1\n2,0,noon\n")
    with pytest.raises(CsvPathError) as info:
        load_path_csv(csv_path, columns="xy", spacing_m=0.1)
    assert str(info.value) == f"{csv_path}: row 4: 'noon' in column time is neither seconds nor an ISO 8601 date-time"


def test_an_unknown_acceptance_matrix_is_refused_in_one_line():
    from rcvsim.paths.track_generator import TrackError

    with pytest.raises(TrackError, match=r"^which: unknown 'held_out'; accepted: tuning, held-out, check$"):
        acceptance_matrix("held_out")
