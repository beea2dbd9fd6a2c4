"""Regenerate docs/recorded_conditioning.md: how the recorded-path conditionings compare.

Three fits of the same generated recordings (rcvsim.paths.track_generator), scored against the
true centre line: max |κ| (against the true max), the largest heading error (ends included)
and the position rms.

* `fitpack`: the conditioning before issue 21 — FITPACK's quintic parametric smoothing spline
  (scipy splprep, weights 1/noise, s = 2 m), parametrised by the chord length of a 5-sample
  moving average, with the noise the scenario stated (0.025 m when it stated none).
* `gcv`: cubic smoothing splines x(u), y(u) in the same arc-length re-parametrisation as
  `spline`, lambda chosen by generalised cross-validation (no noise needed).
* `spline-m2`: rcvsim.paths.path_fit with penalty order 2 (a cubic smoothing spline penalising
  curvature; the conditioning as issue 21 first built it).
* `spline`: rcvsim.paths.path_fit as it is (penalty order 3: the rate of change of curvature; noise
  auto, bandwidth bounding heading and curvature noise and the pull in tight turns).

Then both acceptance matrices of tests/test_recorded_loggers.py (the tuning one, seeds 71-76,
and the held-out one, seeds 91-96; 72 recordings each, noise not stated), scored with issue
21's acceptance for `spline-m2` and `spline`.

Usage: python tools/conditioning_comparison.py [--out docs/recorded_conditioning.md]
"""

from __future__ import annotations

import argparse
import math
import pathlib

import numpy as np
from scipy.interpolate import make_smoothing_spline, splev, splprep
from scipy.spatial import cKDTree

from rcvsim.paths.path import Path, chord_lengths_m, dedupe_points, uniform_grid
from rcvsim.paths.path_fit import FitSettings, PathFitError, fit_recorded_path
from rcvsim.paths.track_generator import TrackSpec, recording
from rcvsim.util.files import write_text_atomic
from rcvsim.util.provenance import provenance_line

FAULTS = dict(jitter=0.2, gaps=2, gap_m=5.0, outlier_fraction=0.01, stationary_fixes=30, repeats=3, swaps=3)

# (label, spec, noise the old default would have used)
CASES = (
    (
        "300 m course, 0.5 m, 5 cm, noise unstated",
        TrackSpec(shape="mixed", seed=81, radius_m=15.0, sample_spacing_m=0.5, noise_m=0.05, fmt="xy"),
        0.025,
    ),
    (
        "course, 0.3 m, 3 cm, noise unstated",
        TrackSpec(shape="random", seed=82, radius_m=12.0, sample_spacing_m=0.3, noise_m=0.03, fmt="xy"),
        0.025,
    ),
    (
        "mountain-like: 1 m ±15 %, 10 cm stated, gaps, repeats",
        TrackSpec(
            shape="random",
            seed=83,
            radius_m=10.0,
            sample_spacing_m=1.0,
            noise_m=0.10,
            fmt="xy",
            jitter=0.15,
            gaps=3,
            gap_m=4.0,
            repeats=5,
        ),
        0.10,
    ),
    (
        "2 m spacing, 5 cm, noise unstated",
        TrackSpec(shape="sbend", seed=84, radius_m=20.0, sample_spacing_m=2.0, noise_m=0.05, fmt="xy"),
        0.025,
    ),
    (
        "hairpin 0.1 m, 2.5 cm stated (the old tuning track's kind)",
        TrackSpec(shape="hairpin", seed=85, radius_m=12.0, sample_spacing_m=0.1, noise_m=0.025, fmt="xy"),
        0.025,
    ),
    (
        "dense: 0.1 m, 1 cm, noise unstated",
        TrackSpec(shape="mixed", seed=87, radius_m=12.0, sample_spacing_m=0.1, noise_m=0.01, fmt="xy"),
        0.025,
    ),
    (
        "dense and noisy: 0.05 m, 5 cm, noise unstated",
        TrackSpec(shape="chicane", seed=88, radius_m=12.0, sample_spacing_m=0.05, noise_m=0.05, fmt="xy"),
        0.025,
    ),
    (
        "hairpin 0.2 m, 2 cm, every logger fault",
        TrackSpec(shape="hairpin", seed=86, radius_m=10.0, sample_spacing_m=0.2, noise_m=0.02, fmt="xy", **FAULTS),
        0.025,
    ),
)


# The acceptance matrices, as in tests/test_recorded_loggers.py (MATRIX, HELD_OUT).
_PAIRS = {
    "tuning": ((0.1, 0.01), (0.1, 0.1), (0.5, 0.03), (1.0, 0.05), (2.0, 0.02), (2.0, 0.1)),
    "held-out": ((0.2, 0.02), (0.3, 0.08), (0.7, 0.04), (1.5, 0.07), (2.0, 0.05), (1.0, 0.1)),
}
_SHAPES = {
    "tuning": (
        (71, "hairpin", 10.0),
        (72, "chicane", 12.0),
        (73, "sbend", 10.0),
        (74, "mixed", 11.0),
        (75, "random", 10.0),
        (76, "loop", 13.0),
    ),
    "held-out": (
        (91, "random", 12.0),
        (92, "loop", 10.0),
        (93, "mixed", 14.0),
        (94, "hairpin", 13.0),
        (95, "sbend", 12.0),
        (96, "chicane", 10.0),
    ),
}


def acceptance_matrix(which: str) -> list[TrackSpec]:
    return [
        TrackSpec(
            shape=shape,
            seed=seed,
            radius_m=radius,
            sample_spacing_m=h,
            noise_m=noise,
            fmt="xy",
            noise_stated=False,
            **faults,
        )
        for seed, shape, radius in _SHAPES[which]
        for h, noise in _PAIRS[which]
        for faults in ({}, FAULTS)
    ]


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
    p_share = float(np.sqrt(np.mean(d**2))) / noise_m if np.all(np.isfinite(d)) else math.inf
    return k_share, h_share, p_share


def _fitpack(points_xy: np.ndarray, noise_m: float, spacing_m: float) -> Path:
    pts = points_xy[dedupe_points(points_xy)]
    k = 5
    kernel = np.ones(k) / k
    smooth = np.stack(
        [
            np.convolve(pts[:, i], kernel, mode="same") / np.convolve(np.ones(len(pts)), kernel, mode="same")
            for i in (0, 1)
        ],
        1,
    )
    chord = np.maximum(chord_lengths_m(smooth), 1e-9)
    u = np.concatenate([[0.0], np.cumsum(chord)])
    u /= u[-1]
    tck, _ = splprep([pts[:, 0], pts[:, 1]], u=u, w=np.full(len(pts), 1.0 / noise_m), k=5, s=2.0 * len(pts), quiet=1)
    return _sample(lambda uu, der=0: np.stack(splev(uu, tck, der=der), axis=1), 0.0, 1.0, spacing_m)


def _gcv(points_xy: np.ndarray, spacing_m: float) -> Path:
    # The spline fit's own re-parametrised arc length, refitted with lambda from GCV per axis.
    path, report = fit_recorded_path(points_xy, spacing_m=spacing_m)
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
    kappa = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / sp**3
    return Path(
        points_xy=curve(u),
        s_m=s,
        heading_rad=np.unwrap(np.arctan2(d1[:, 1], d1[:, 0])),
        curvature_1pm=kappa,
        spacing_m=step,
    )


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
    return (
        float(np.max(np.abs(path.curvature_1pm))),
        float(np.sqrt(np.mean(k_err**2))),
        float(np.max(np.abs(err))),
        float(np.sqrt(np.mean(d**2))),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("docs/recorded_conditioning.md"))
    args = parser.parse_args(argv)
    lines = [
        "# Recorded paths: the conditionings compared",
        "",
        provenance_line("python tools/conditioning_comparison.py"),
        "",
        "Each row is one generated recording "
        "(`rcvsim.paths.track_generator`, seeds not used for tuning), fitted four ways "
        "(see the tool's docstring): "
        "`fitpack` is the conditioning before issue 21 with the noise the scenario would have used, `gcv` "
        "chooses the smoothing by cross-validation, `spline-m2` is the cubic smoothing spline (penalty on "
        "curvature) with the bandwidth rule, `spline` the current one (penalty on the rate of change of "
        "curvature; noise estimated). "
        "max |κ| against the true max; κ error rms: against the true curvature along the path; heading "
        "error: the largest, ends included; position: rms distance to the true centre line.",
        "",
        "| recording | true max \\|κ\\| 1/m | fit | max \\|κ\\| 1/m | κ error rms 1/m | heading error max rad "
        "| position rms m |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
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
        fits["spline-m2"] = fit_recorded_path(xy, spacing_m=0.05, settings=FitSettings(penalty_order=2))[0]
        fits["spline"] = fit_recorded_path(xy, spacing_m=0.05)[0]
        for name, path in fits.items():
            if isinstance(path, str):
                lines.append(f"| {label} | {true_k:.3f} | {name} | failed: {path} | | | |")
                continue
            kmax, k_rms, heading, rms = _score(path, truth)
            lines.append(f"| {label} | {true_k:.3f} | {name} | {kmax:.3f} | {k_rms:.4f} | {heading:.3f} | {rms:.3f} |")
    lines += [
        "",
        "## The acceptance matrices",
        "",
        "Issue 21's acceptance on the two matrices of tests/test_recorded_loggers.py (6 shapes x 6 "
        "spacing/noise pairs x without / with every logger fault, noise not stated). `tuning` (seeds "
        "71-76) is where penalty order 3 and its pull constant were chosen; `held-out` (seeds 91-96, "
        "other radii, spacings and noises) was only run to check. A recording holds when all three "
        "measures are within their limits; the worst column gives each measure's largest share of its "
        "limit (1 = at the limit).",
        "",
        "| matrix | fit | hold | worst max \\|κ\\| error / limit | worst heading error / limit "
        "| worst position rms / noise | misses |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for which in ("tuning", "held-out"):
        specs = acceptance_matrix(which)
        for name, settings in (("spline-m2", FitSettings(penalty_order=2)), ("spline", FitSettings())):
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
            lines.append(
                f"| {which} | {name} | {len(specs) - len(misses)} of {len(specs)} | {worst[0]:.2f} | "
                f"{worst[1]:.2f} | {worst[2]:.2f} | {'; '.join(misses) or 'none'} |"
            )
    lines += [
        "",
        "What the tables say: the gain over `fitpack` comes from the parametrisation (the arc length "
        "of the previous fit, not the chord of the fixes) and the fault handling (jumps, stationary ends, "
        "the time column), which `gcv` and `spline-m2` share here. On the eight recordings `gcv`, "
        "`spline-m2` and `spline` are close, none better everywhere (`gcv` and `spline-m2` have the lower "
        "curvature error rms on the dense ones, `spline` the lower heading error on the faulty hairpin). "
        "The acceptance matrices decide between the penalty orders: penalising curvature (`spline-m2`) "
        "pulls a turn inward by ~5 b^4 κ^3, so in R 10 m turns the bandwidth b has to stay small and "
        "the noise of 1-2 m fixes passes into heading and curvature; penalising its rate of change "
        "(`spline`) leaves arcs and clothoids nearly unpulled and averages more fixes. It holds 68 of "
        "72 on both matrices against 62 and 63, on the held-out one too. Also tried and dropped "
        "(measured on the tuning matrix and the four recordings of REPRESENTATIVE in the tests): a "
        "bandwidth varying along the road for `spline-m2` (data weights from a local pull against noise "
        "trade-off): 9-13 misses of 76 against 12, no better. The remaining misses are turns of R 10-13 "
        "m at 1.5-2 m spacing (heading 0.031-0.036 rad against 0.03), and one short turn (R 11 m, "
        "5.6 m clothoids, 3 m of arc) at 2 m / 10 cm: its peak curvature region spans ~4 m, two fixes; "
        "a curvature from three fixes 2 m apart with 10 cm noise has a std of ~0.06 1/m (2 x 0.1 x "
        "sqrt(1.5) / 2^2), against 0.019 1/m allowed, so no local smoother resolves it; a fit of the "
        "whole bend as clothoid-arc-clothoid (pooling the fixes of the straights and clothoids) could, "
        "and is not built. The smoothing rule (rather than `gcv`) is kept because it also works from "
        "a stated noise without a cliff (a scenario may state one), because it says what noise it "
        "leaves in heading and curvature (the drivability check refuses a fit whose curvature is "
        "dominated by noise from that), and because it does not assume independent errors, where "
        "cross-validation is known to under-smooth noise correlated from fix to fix (as a receiver's "
        "is; not measured here).",
        "",
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, "\n".join(lines))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
