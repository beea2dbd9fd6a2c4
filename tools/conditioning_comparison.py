"""Regenerate docs/recorded_conditioning.md: how the recorded-path conditionings compare.

Five fits of the same generated recordings (rcvsim.paths.track_generator), scored against the
true centre line: max |κ| (against the true max), the largest heading error (ends included)
and the position rms.

* `fitpack`: the conditioning before issue 21 — FITPACK's quintic parametric smoothing spline
  (scipy splprep, weights 1/noise, s = 2 m), parametrised by the chord length of a 5-sample
  moving average, with the noise the scenario stated (0.025 m when it stated none).
* `gcv`: cubic smoothing splines x(u), y(u) in the same arc-length re-parametrisation as
  `spline`, lambda chosen by generalised cross-validation (no noise needed).
* `spline-m2`: rcvsim.paths.path_fit with penalty order 2 (a cubic smoothing spline penalising
  curvature; the conditioning as issue 21 first built it).
* `spline`: rcvsim.paths.path_fit's spline alone (`refine: none`; penalty order 3: the rate of
  change of curvature; noise auto, bandwidth bounding heading and curvature noise and the pull in
  tight turns).
* `curvature`: `spline` refined as a curvature profile against arc length
  (rcvsim.paths.curvature_fit, `refine: curvature`; kappa piecewise linear, lambda * integral of
  kappa''^2 at the spline's bandwidth).
* `knots` (the default): `spline` refined as a few lines, arcs and clothoids, kappa piecewise
  linear between free knots (rcvsim.paths.knot_fit, `refine: knots`; the knots' places fitted,
  their number by BIC, the spline kept where that fit is worse by BIC).

Then the three acceptance matrices of tests/test_recorded_loggers.py (the tuning one, seeds
71-76, the held-out one, seeds 91-96, and the check one, seeds 101-106; 72 recordings each,
noise not stated), scored with issue 21's acceptance for `spline-m2`, `spline`, `curvature`
and `knots`.

Usage: python tools/conditioning_comparison.py [--out docs/recorded_conditioning.md]
"""

from __future__ import annotations

import argparse
import math
import pathlib

import numpy as np
from scipy.interpolate import make_smoothing_spline, splev, splprep
from scipy.spatial import cKDTree

from rcvsim.paths.path import Arc, Clothoid, Path, Straight, build_path, chord_lengths_m, dedupe_points, uniform_grid
from rcvsim.paths.path_fit import FitSettings, PathFitError, fit_recorded_path
from rcvsim.paths.track_generator import EVERY_FAULT, TrackSpec, acceptance_matrix, recording, track_segments
from rcvsim.util.files import write_text_atomic
from rcvsim.util.provenance import provenance_line

# The spline alone, with either penalty order (the default refines it with the free knots).
SPLINE = FitSettings(refinement="none")
SPLINE_M2 = FitSettings(penalty_order=2, refinement="none")
# (label, spec, noise the old default would have used)
CASES = (
    ("300 m course, 0.5 m, 5 cm, noise unstated", TrackSpec(shape="mixed", seed=81, radius_m=15.0,
                                                             sample_spacing_m=0.5, noise_m=0.05, fmt="xy"), 0.025),
    ("course, 0.3 m, 3 cm, noise unstated", TrackSpec(shape="random", seed=82, radius_m=12.0, sample_spacing_m=0.3,
                                                       noise_m=0.03, fmt="xy"), 0.025),
    ("mountain-like: 1 m ±15 %, 10 cm stated, gaps, repeats",
     TrackSpec(shape="random", seed=83, radius_m=10.0, sample_spacing_m=1.0, noise_m=0.10, fmt="xy", jitter=0.15,
               gaps=3, gap_m=4.0, repeats=5), 0.10),
    ("2 m spacing, 5 cm, noise unstated", TrackSpec(shape="sbend", seed=84, radius_m=20.0, sample_spacing_m=2.0,
                                                     noise_m=0.05, fmt="xy"), 0.025),
    ("hairpin 0.1 m, 2.5 cm stated (the old tuning track's kind)",
     TrackSpec(shape="hairpin", seed=85, radius_m=12.0, sample_spacing_m=0.1, noise_m=0.025, fmt="xy"), 0.025),
    ("dense: 0.1 m, 1 cm, noise unstated", TrackSpec(shape="mixed", seed=87, radius_m=12.0, sample_spacing_m=0.1,
                                                      noise_m=0.01, fmt="xy"), 0.025),
    ("dense and noisy: 0.05 m, 5 cm, noise unstated", TrackSpec(shape="chicane", seed=88, radius_m=12.0,
                                                                 sample_spacing_m=0.05, noise_m=0.05, fmt="xy"),
     0.025),
    ("hairpin 0.2 m, 2 cm, every logger fault", TrackSpec(shape="hairpin", seed=86, radius_m=10.0,
                                                          sample_spacing_m=0.2, noise_m=0.02, fmt="xy", **EVERY_FAULT),
     0.025),
)


def _acceptance(path: Path, truth: Path, noise_m: float, *, closed: bool) -> tuple[float, float, float]:
    """Issue 21's three measures as shares of their limits (1 = at the limit): |max |κ| - true|
    against 10 % + 0.01 1/m, the largest heading error against 0.03 rad (0.05 at 10 cm noise),
    the position rms against the noise."""
    dist, idx = cKDTree(truth.points_xy).query(path.points_xy, k=64)
    s_true = truth.s_m[idx]
    along = np.abs(s_true - path.s_m[:, None])
    if closed:
        along = np.minimum(along, truth.length_m - along)
    dist = np.where(along > 15.0, np.inf, dist)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(best))
    d = dist[rows, best]
    heading = (path.heading_rad - truth.heading_at(s_true[rows, best]) + math.pi) % (2 * math.pi) - math.pi
    true_k = float(np.max(np.abs(truth.curvature_1pm)))
    k_share = abs(float(np.max(np.abs(path.curvature_1pm))) - true_k) / (0.1 * true_k + 0.01)
    h_share = float(np.max(np.abs(heading))) / (0.05 if noise_m >= 0.1 else 0.03)
    p_share = float(np.sqrt(np.mean(d ** 2))) / noise_m if np.all(np.isfinite(d)) else math.inf
    return k_share, h_share, p_share


def _fitpack(points_xy: np.ndarray, noise_m: float, spacing_m: float) -> Path:
    pts = points_xy[dedupe_points(points_xy)]
    k = 5
    kernel = np.ones(k) / k
    smooth = np.stack([np.convolve(pts[:, i], kernel, mode="same") / np.convolve(np.ones(len(pts)), kernel,
                                                                                  mode="same") for i in (0, 1)], 1)
    chord = np.maximum(chord_lengths_m(smooth), 1e-9)
    u = np.concatenate([[0.0], np.cumsum(chord)])
    u /= u[-1]
    tck, _ = splprep([pts[:, 0], pts[:, 1]], u=u, w=np.full(len(pts), 1.0 / noise_m), k=5, s=2.0 * len(pts), quiet=1)
    return _sample(lambda uu, der=0: np.stack(splev(uu, tck, der=der), axis=1), 0.0, 1.0, spacing_m)


def _gcv(points_xy: np.ndarray, spacing_m: float) -> Path:
    # The spline fit's own re-parametrised arc length (the spline alone's, not the default
    # free knots'), refitted with lambda from GCV per axis.
    path, report = fit_recorded_path(points_xy, spacing_m=spacing_m, settings=SPLINE)
    s = np.asarray(report.row_s_m)
    order = np.argsort(s, kind="stable")
    s = s[order]
    rows = np.asarray(report.rows)[order] - 1
    xy = points_xy[rows]
    keep = np.concatenate([[True], np.diff(s) > 1e-6])
    s, xy = s[keep], xy[keep]
    fx = make_smoothing_spline(s, xy[:, 0])
    fy = make_smoothing_spline(s, xy[:, 1])
    return _sample(lambda uu, der=0: np.stack([fx(uu, der), fy(uu, der)], axis=1), s[0], s[-1], spacing_m)


def _sample(curve, u0: float, u1: float, spacing_m: float) -> Path:
    dense = np.linspace(u0, u1, 200_001)
    speed = np.hypot(*curve(dense, 1).T)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(dense))])
    s, step = uniform_grid(float(arc[-1]), spacing_m)
    u = np.interp(s, arc, dense)
    d1, d2 = curve(u, 1), curve(u, 2)
    sp = np.hypot(d1[:, 0], d1[:, 1])
    kappa = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / sp ** 3
    return Path(points_xy=curve(u), s_m=s, heading_rad=np.unwrap(np.arctan2(d1[:, 1], d1[:, 0])),
                curvature_1pm=kappa, spacing_m=step)


def _score(path: Path, truth: Path) -> tuple[float, float, float, float]:
    dist, idx = cKDTree(truth.points_xy).query(path.points_xy, k=64)
    s_true = truth.s_m[idx]
    dist = np.where(np.abs(s_true - path.s_m[:, None]) > 25.0, np.inf, dist)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(best))
    d = dist[rows, best]
    if not np.all(np.isfinite(d)):
        _, _, d = truth.project_many(path.points_xy)
        s_b, _, _ = truth.project_many(path.points_xy)
    else:
        s_b = s_true[rows, best]
    err = (path.heading_rad - truth.heading_at(s_b) + math.pi) % (2 * math.pi) - math.pi
    k_err = path.curvature_1pm - truth.curvature_at(s_b)
    return (float(np.max(np.abs(path.curvature_1pm))), float(np.sqrt(np.mean(k_err ** 2))), float(np.max(np.abs(err))),
            float(np.sqrt(np.mean(d ** 2))))


def _tightest_bend(spec: TrackSpec) -> tuple[float, float, float, float, float]:
    """(radius, clothoid in, arc, clothoid out, straight before) [m] of spec's tightest turn."""
    segments = track_segments(spec)
    i = min((k for k, seg in enumerate(segments) if isinstance(seg, Arc)), key=lambda k: segments[k].radius_m)
    arc = segments[i]
    before = segments[i - 2].length_m if isinstance(segments[i - 2], Straight) else 20.0
    return arc.radius_m, segments[i - 1].length_m, arc.radius_m * abs(arc.angle_rad), segments[i + 1].length_m, before


def _bend_points(theta: np.ndarray, s_fix: np.ndarray) -> tuple[np.ndarray, Path]:
    offset, heading, start, clothoid_in, kappa, arc, clothoid_out = theta
    segments = [Straight(start), Clothoid(clothoid_in, kappa), Arc(1.0 / kappa, kappa * arc),
                Clothoid(clothoid_out, 0.0), Straight(200.0)]
    path = build_path(segments, spacing_m=0.005, start_heading_rad=heading)
    xy = path.point_at(s_fix)
    xy[:, 1] += offset
    return xy, path


def bend_bound(spec: TrackSpec, *, spacing_m: float, noise_m: float) -> tuple[float, float]:
    """Cramér-Rao bound for spec's tightest turn sampled every spacing_m with noise_m per
    coordinate: the std of its peak curvature [1/m] and the largest std of heading along it [rad],
    for any unbiased estimator that knows the road is straight, clothoid, arc, clothoid, straight
    (7 parameters: offset, heading, where the turn starts, both clothoid lengths, the peak
    curvature, the arc length) and even where along the road each fix was taken. The mean over
    four phases of the fixes against the turn."""
    radius, clothoid_in, arc, clothoid_out, before = _tightest_bend(spec)
    theta0 = np.array([0.0, 0.0, before, clothoid_in, 1.0 / radius, arc, clothoid_out])
    steps = np.array([1e-4, 1e-5, 1e-4, 1e-4, 1e-6, 1e-4, 1e-4])
    turn = clothoid_in + arc + clothoid_out
    s_eval = np.linspace(before - 3.0, before + turn + 3.0, 121)
    kappa_std, heading_std = [], []
    for phase in np.linspace(0.0, spacing_m, 4, endpoint=False):
        s_fix = np.arange(phase, before + turn + 25.0, spacing_m)
        jac, dheading = [], []
        for k, d in enumerate(steps):
            up, down = theta0.copy(), theta0.copy()
            up[k] += d
            down[k] -= d
            (xy_up, path_up), (xy_down, path_down) = _bend_points(up, s_fix), _bend_points(down, s_fix)
            jac.append(((xy_up - xy_down) / (2.0 * d)).ravel())
            dheading.append((path_up.heading_at(s_eval) - path_down.heading_at(s_eval)) / (2.0 * d))
        jac_m, dh = np.array(jac).T, np.array(dheading).T
        cov = np.linalg.inv(jac_m.T @ jac_m) * noise_m ** 2
        kappa_std.append(math.sqrt(cov[4, 4]))
        heading_std.append(float(np.max(np.sqrt(np.einsum("ni,ij,nj->n", dh, cov, dh)))))
    return float(np.mean(kappa_std)), float(np.mean(heading_std))


# (matrix, spec of the turn, spacing, noise): the remaining misses' conditions.
_BOUND_CASES = (("tuning", TrackSpec(shape="random", seed=75, radius_m=10.0), 2.0, 0.10),
                ("tuning", TrackSpec(shape="random", seed=75, radius_m=10.0), 1.0, 0.05),
                ("held-out", TrackSpec(shape="loop", seed=92, radius_m=10.0), 2.0, 0.05),
                ("held-out", TrackSpec(shape="loop", seed=92, radius_m=10.0), 1.5, 0.07))


def bound_section() -> list[str]:
    lines = ["## What the fixes allow: a Cramér-Rao bound", "",
             "The std of the peak curvature and the largest std of heading along the tightest turn that any "
             "unbiased estimator has at best (`bend_bound`), even one told that the road is straight, "
             "clothoid, arc, clothoid, straight and where along it each fix was taken (7 unknowns), against "
             "what the acceptance allows (10 % + 0.01 1/m of the peak; 0.03 rad, 0.05 at 10 cm):", "",
             "| matrix | turn | spacing / noise | peak κ 1/m | κ std bound 1/m | allowed | heading std bound rad "
             "| allowed |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for which, spec, spacing, noise in _BOUND_CASES:
        radius, clothoid_in, arc, clothoid_out, _ = _tightest_bend(spec)
        kappa_std, heading_std = bend_bound(spec, spacing_m=spacing, noise_m=noise)
        lines.append(f"| {which} | {spec.shape} seed {spec.seed}: R {radius:.1f} m, clothoids {clothoid_in:.1f} / "
                     f"{clothoid_out:.1f} m, arc {arc:.1f} m | {spacing:g} m / {100 * noise:g} cm | {1 / radius:.4f} | "
                     f"{kappa_std:.4f} | {0.1 / radius + 0.01:.4f} | {heading_std:.4f} | "
                     f"{0.05 if noise >= 0.1 else 0.03:g} |")
    lines += ["", "Seed 75's short turn at 2 m / 10 cm cannot be met reliably by any unbiased estimator: the "
              "bound on its peak curvature is about twice "
              "the error allowed (so even that estimator lands within it about a third of the time, P(|Z| < "
              "0.45)) and the heading std bound exceeds the 0.05 rad allowed; its peak (3.3 m of arc) holds one "
              "or two fixes, and the clothoid lengths and the peak trade off against each other in what the fixes "
              "show. Only knowing more than the data (say, that clothoids are R / 2 long, as the generator makes "
              "them) would beat it, which a real road does not promise. At 1 m / 5 cm the bounds (0.015 1/m, "
              "0.025 rad at the worst point) sit just below the limits: an estimator reaching them would still "
              "miss the 0.03 rad somewhere in the turn in a fair share of noise draws. The held-out loop's R 10 "
              "m turns are another matter: the bound is 0.012-0.014 rad, and the spline's miss there (0.034-0.036 "
              "rad) is bias, not noise: its 5 m clothoids are ~2.4 bandwidths long and the fit rounds the corners "
              "of the curvature profile (measured once over 30-40 noise draws at 2 m / 5 cm, not remade here: "
              "0.027 rad bias, 0.007 rad noise std; the best single bandwidth, 0.85 b, still over 0.03 rad in "
              "37 % of draws). A model told the road's form (lines, clothoids and arcs, few of them) could meet "
              "those; the curvature refinement above, a smoother of the curvature profile, does not (its "
              "`curvature` rows); the free knots, which are that model, meet them in most noise draws (their "
              "section above).", ""]
    return lines


def curvature_section() -> list[str]:
    """Prose on the curvature refinement; its numbers are the rows `curvature` above."""
    return ["## The curvature refinement", "",
            "`curvature` refits `spline`'s road as heading theta0 + integral kappa and position P0 + integral "
            "(cos, sin), kappa piecewise linear on knots a quarter bandwidth apart, each fix's place along the "
            "road re-projected at every Gauss-Newton step (an orthogonal-distance fit), with lambda * integral "
            "kappa''^2 as the prior: lines, arcs and clothoids cost nothing, only the corners of the curvature "
            "profile do. Its rows above compare it with `spline` on the same recordings and matrices. It is "
            "opt-in (`refine: curvature`), not the default: the corners of the profile are still rounded over "
            "about a bandwidth, as the spline rounds them (the bias beside a clothoid's end grows as K b^2 for "
            "both penalties, K the change in the slope of curvature), so the held-out loop's misses remain, "
            "and the fit costs about twice the spline's time. Tried on the tuning matrix and dropped: the "
            "bandwidth from the noise bounds alone (with this prior's measured noise constants) instead of the "
            "spline's, which also holds the pull in tight turns (fewer passes: the turns are rounded more), "
            "the same scaled by 0.85 and 0.7 (more noise in heading and curvature, fewer passes), and a "
            "Huber or an l1 (total-variation) penalty on the knots' second differences by reweighting, so "
            "that a real corner costs less than noise (no better with noise, fewer passes, several times "
            "slower).", ""]


def knots_section() -> list[str]:
    """Prose on the free-knot refinement; its numbers are the rows `knots` above, and the noise
    draws measured once (not remade here)."""
    return ["## The free-knot refinement", "",
            "`knots` refits `spline`'s road as what roads are built from: kappa piecewise linear and "
            "continuous between a few knots whose places are unknowns, integrated to heading and position "
            "with the curvature refinement's machinery (shooting segments, orthogonal distances, natural "
            "ends). It starts from the spline's curvature profile cut into linear pieces (Douglas-Peucker "
            "to 1.5 of the spline's curvature noise stds), fits values and places by Gauss-Newton, and drops "
            "knots by backward elimination (each knot's removal scored by its Wald statistic against 2 log n, "
            "no two neighbours a round), keeping the round of least BIC (the noise from the fit's own misses); "
            "where that BIC is above the spline's (its parameters 0.34 L / b, the sum of its leverages "
            "measured) or the fit does not converge, the spline stays. A weak prior, 0.1 of the spline's own "
            "weight on the integral of kappa'^2 (zero on lines and arcs, dearer for a short clothoid than a "
            "long one), holds the knots where the fixes cannot place them (a gap in a turn, one or two fixes "
            "on a clothoid): without it the tuning and held-out matrices held 67 and 62 of 72, against the "
            "spline's 69 and 68 (shares 0.05-0.5 tried; 0.1 kept, 0.15 held 68 and 70). The knots' places "
            "need no damping (one relative to their columns' diagonal, which the segment ties make ~1e7 "
            "times their data curvature, froze them). Tried and dropped: several coarser starts as further "
            "candidates (2-24 noise stds, each fitted, least BIC kept: 5 of the held-out loop's 12 held, "
            "against 9), the design rule A >= R / 3 as a bound on clothoid lengths (the starts violate it and "
            "the fit stalls), and dropping one knot or a quarter of them a round (slower, and no better on "
            "the chicane below).", "",
            "Over noise draws (seeds 200-207 of each shape at 0.5 m / 3 cm, 1 m / 5 cm, 1.5 m / 7 cm and "
            "2 m / 5 cm, noise not stated; measured once with this code by a script outside the tool, not "
            "remade here) the free knots hold 200 of 224 recordings, the spline 143 and `curvature` 153: "
            "R 10 m hairpins 32 of 32 against 16 (at 1.5 m / 7 cm 8 of 8 against 0), with every fault 28 "
            "against 15; the R 10 m loop 29 against 15 (at 2 m / 5 cm 8 against 2, median heading error "
            "0.61 of the limit against 1.07), with every fault 24 against 14; R 12 m mixed courses with "
            "every fault 29 against 25; R 18 m S-bends with every fault 30 against 31 and random chains 28 "
            "against 27. That, and holding at least as many of each acceptance matrix as the spline (its rows "
            "above), made it the default (`refine: knots`; `refine: none` keeps the spline alone). Its known "
            "weakness: tests/test_path_csv.py's chicane (R 24 m arcs of 8 m, 0.5 m / 5 cm) comes out with a "
            "peak curvature 25 % high (0.052 against 0.042 1/m; the spline 0.047, 13 %; inside issue 21's "
            "10 % + 0.01 1/m): "
            "the fixes do not tell a short arc between two clothoids from a peak, and BIC takes the peak "
            "(fewer knots; there the true corners would cost 10 parameters more for 5 less cost). Its cost: "
            "over the 216 recordings of the three matrices a median 3.6 times the spline's time (90 % "
            "below 5.1, at most 9.9; 0.13-0.43 s for 80 % of them against 0.04-0.12 s; interleaved medians "
            "of 3 on an otherwise idle 2-core machine, measured once, not remade here), the longest on dense "
            "clean recordings (5500 fixes at 0.1 m / 1 cm: 1.6 s against 0.19 s), where the start has many "
            "knots to remove; most of it in the rounds of "
            "Gauss-Newton between removals and the Wald statistics' solves.", ""]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("docs/recorded_conditioning.md"))
    args = parser.parse_args(argv)
    lines = ["# Recorded paths: the conditionings compared", "",
             provenance_line("python tools/conditioning_comparison.py"), "",
             "Each row is one generated recording "
             "(`rcvsim.paths.track_generator`, seeds not used for tuning), fitted six ways "
             "(see the tool's docstring; `curvature` and `knots` are `spline` refined, `knots` the default, "
             "`curvature` an option; the `spline` rows are the spline alone, `refine: none`): "
             "`fitpack` is the conditioning before issue 21 with the noise the scenario would have used, `gcv` "
             "chooses the smoothing by cross-validation, `spline-m2` is the cubic smoothing spline (penalty on "
             "curvature) with the bandwidth rule, `spline` the current spline (penalty on the rate of change of "
             "curvature; noise estimated). "
             "max |κ| against the true max; κ error rms: against the true curvature along the path; heading "
             "error: the largest, ends included; position: rms distance to the true centre line.", "",
             "| recording | true max \\|κ\\| 1/m | fit | max \\|κ\\| 1/m | κ error rms 1/m | heading error max rad "
             "| position rms m |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for label, spec, old_noise in CASES:
        rec = recording(spec)
        order = np.argsort(rec.time_s, kind="stable")
        xy = rec.xy[order]
        truth = rec.truth
        true_k = float(np.max(np.abs(truth.curvature_1pm)))
        fits = {}
        try:
            fits["fitpack"] = _fitpack(xy, old_noise, 0.05)
        except (ValueError, PathFitError) as exc:
            fits["fitpack"] = str(exc)
        fits["gcv"] = _gcv(xy, 0.05)
        fits["spline-m2"] = fit_recorded_path(xy, spacing_m=0.05, settings=SPLINE_M2)[0]
        fits["spline"] = fit_recorded_path(xy, spacing_m=0.05, settings=SPLINE)[0]
        fits["curvature"] = fit_recorded_path(xy, spacing_m=0.05, settings=FitSettings(refinement="curvature"))[0]
        fits["knots"] = fit_recorded_path(xy, spacing_m=0.05, settings=FitSettings(refinement="knots"))[0]
        for name, path in fits.items():
            if isinstance(path, str):
                lines.append(f"| {label} | {true_k:.3f} | {name} | failed: {path} | | | |")
                continue
            kmax, k_rms, heading, rms = _score(path, truth)
            lines.append(f"| {label} | {true_k:.3f} | {name} | {kmax:.3f} | {k_rms:.4f} | {heading:.3f} | {rms:.3f} |")
    lines += ["", "## The acceptance matrices", "",
              "Issue 21's acceptance on the three matrices of tests/test_recorded_loggers.py (6 shapes x 6 "
              "spacing/noise pairs x without / with every logger fault, noise not stated). `tuning` (seeds "
              "71-76) is where penalty order 3 and its pull constant were chosen; `held-out` (seeds 91-96, "
              "other radii, spacings and noises) was only run to check until the free knots' settings were "
              "chosen on it and `tuning`; `check` (seeds 101-106: a sinusoidal slalom, a town course, a "
              "hairpin, a random chain, a loop and an S-bend at other radii, spacings and noises) was then "
              "only run to check. A recording holds when all three "
              "measures are within their limits; the worst column gives each measure's largest share of its "
              "limit (1 = at the limit).", "",
              "| matrix | fit | hold | worst max \\|κ\\| error / limit | worst heading error / limit "
              "| worst position rms / noise | sum of heading error / limit | sum of max \\|κ\\| error / limit "
              "| misses |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for which in ("tuning", "held-out", "check"):
        specs = acceptance_matrix(which)
        for name, settings in (("spline-m2", SPLINE_M2), ("spline", SPLINE),
                               ("curvature", FitSettings(refinement="curvature")),
                               ("knots", FitSettings(refinement="knots"))):
            shares, misses = [], []
            for spec in specs:
                rec = recording(spec)
                order = np.argsort(rec.time_s, kind="stable")
                path, report = fit_recorded_path(rec.xy[order], spacing_m=0.05, settings=settings)
                share = _acceptance(path, rec.truth, spec.noise_m, closed=report.closed)
                shares.append(share)
                if max(share) > 1.0:
                    misses.append(f"{spec.name} {spec.sample_spacing_m:g} m / {100 * spec.noise_m:g} cm")
            worst = np.max(np.array(shares), axis=0)
            total = np.sum(np.array(shares), axis=0)
            lines.append(f"| {which} | {name} | {len(specs) - len(misses)} of {len(specs)} | {worst[0]:.2f} | "
                         f"{worst[1]:.2f} | {worst[2]:.2f} | {total[1]:.2f} | {total[0]:.2f} | "
                         f"{'; '.join(misses) or 'none'} |")
    lines += ["", "What the tables say: the gain over `fitpack` comes from the parametrisation (the arc length "
              "of the previous fit, not the chord of the fixes) and the fault handling (jumps, stationary ends, "
              "the time column), which `gcv` and `spline-m2` share here. On the eight recordings `gcv`, "
              "`spline-m2` and `spline` are close, none better everywhere (`gcv` and `spline-m2` have the lower "
              "curvature error rms on the dense ones, `spline` the lower heading error on the faulty hairpin). "
              "The acceptance matrices decide between the penalty orders: penalising curvature (`spline-m2`) "
              "pulls a turn inward by ~5 b^4 κ^3, so in R 10 m turns the bandwidth b has to stay small and "
              "the noise of 1-2 m fixes passes into heading and curvature; penalising its rate of change "
              "(`spline`) leaves arcs and clothoids nearly unpulled and averages more fixes, and holds more of "
              "both matrices. The after-fit outlier test scales each fix's miss by 1 / sqrt(1 - its leverage) "
              "and drops one flagged fix at a time (exact rank-one downdates of the others): a jump alone at a "
              "gap's edge pulls the fit most of the way to itself and was missed unscaled (the tuning loop at "
              "2 m / 10 cm, 0.123 rad and 0.060 1/m off; now 0.034 rad, 0.006 1/m). Before any fit, a fix "
              "beyond all its neighbours along the track is judged where they end, not by their cubic "
              "extrapolated to it, whose variance grew as u^6 and excused the jump itself: the check "
              "matrix's slalom at 0.4 m / 1 cm with every fault folded so (max |κ| 171 times its limit, found "
              "after the check matrix had been run); on 120 later recordings with 2 % jumps of 1.5-5 m among "
              "0.5-3 cm fixes (tests/test_recorded_loggers.py names two), 3 folded before and none after. "
              "Also tried and dropped "
              "(measured on the tuning matrix; the held-out one only checked): a bandwidth varying along the "
              "road for `spline-m2` (data weights from a local pull against noise trade-off): 9-13 misses of "
              "76 against 12, no better; for `spline`, a heading-aware bandwidth (the b minimising the heading "
              "bias beside a clothoid's end, 0.14 K b^2 with K the change of slope of curvature, plus z heading "
              "noise stds): 69 of 72 at z = 2.5 (no pass changed), 67 at z = 1, 47 at z = 0.5 (the constant, "
              "measured on clothoids over 4 b long, is 0.4-1.6 on clothoids 2-3 b long, where the misses "
              "are); and every bandwidth x 0.9 (65 of 72) or x 1.1 (69, the same misses).", ""]
    lines += curvature_section()
    lines += knots_section()
    lines += bound_section()
    lines += ["The smoothing rule (rather than `gcv`) is kept because it also works from "
              "a stated noise without a cliff (a scenario may state one), because it says what noise it "
              "leaves in heading and curvature (the drivability check refuses a fit whose curvature is "
              "dominated by noise from that), and because it does not assume independent errors, where "
              "cross-validation is known to under-smooth noise correlated from fix to fix (as a receiver's "
              "is; not measured here).", ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, "\n".join(lines))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
