"""Conditioning of recorded paths: a penalised spline in the arc length of its own fit.

A GNSS recording carries its noise into anything differentiated from it: chord headings of
points 0.1 m apart with 2.5 cm noise swing by ~0.3 rad, curvature by ~0.1 1/m, and the polyline
is a few per cent longer than the road. Real loggers add more: uneven spacing, dropped fixes,
repeated and out-of-order fixes, multipath jumps of metres, a stationary start, and a noise
level nobody states. The conditioning here is built for that:

1. **Noise from the data** (`estimate_noise_m`): each fix is predicted from its neighbours
   (a cubic in a local frame, the fix itself left out) and the cross-track miss is scaled by
   the prediction's own variance; the noise is 1.4826 x the median absolute miss. Cross-track
   only, so jittered spacing along the track does not count as noise; a cubic, so a constant
   or linearly changing curvature leaves no miss; the median, so outliers, clothoid joins and
   a stationary cloud (under half the fixes) do not inflate it.
2. **Outliers** (multipath jumps) are fixes whose leave-one-out miss across the track exceeds
   max(8 noise sigmas, 1 m), or which lie beyond the median of their three neighbours on
   either side along it by more than max(1 m, 1.5 median steps); they are dropped (largest
   first, one per neighbourhood, until none is left), and again after the fit when further
   than max(8 sigmas, 5 cm) from it, the miss scaled by 1 / sqrt(1 - leverage) so that a
   jump alone at a gap's edge, which pulls the fit most of the way to itself, is seen too
   (`_far_from_fit`). A run of fixes within 5 sigmas of the first (or last)
   ones, longer than moving at the median spacing allows, is a stationary start (end) and
   becomes one fix.
3. **The fit**: x(u) and y(u) are cubic B-splines (knots a quarter bandwidth apart, at most
   one median step) minimising the weighted squared misses plus lambda * integral of the
   *third* derivative squared (`FitSettings.penalty_order` 3; a P-spline, the integral as a
   difference penalty on the coefficients), with zero curvature at the first and last fix.
   Penalising the rate of change of curvature, not curvature, leaves lines, arcs and (nearly)
   clothoids unpenalised: the fit pulls an arc of curvature kappa inward by ~b^6 kappa^5
   instead of a cubic smoothing spline's ~5 b^4 kappa^3, so it can average more fixes in a
   turn. u is the arc length of the previous fit at each fix's foot point: start from the
   chord length of the fixes thinned to steps of four noise sigmas, fit, project every fix
   onto the fit, re-parametrise, refit (`FitSettings.reparametrisations` times; the first
   two fits stiffer, 2 b and 1.5 b). A fix misplaced along the track (jitter, a gap, an
   out-of-order fix) then sits at its true arc length instead of bending the curve. Each fix
   is weighted by the length of track it stands for, so a gap does not let the penalty cut
   the corner and a cloud of fixes counts once.
4. **The smoothing criterion bounds what a controller reads.** The spline is a linear smoother
   of bandwidth b = (lambda h)^(1/6) (h the median spacing); its noise-induced error in
   heading and curvature is C1 sigma sqrt(h) b^-1.5 and C2 sigma sqrt(h) b^-2.5 (C1 0.28,
   C2 0.23, measured on white noise). b is the smallest that keeps both below
   `FitSettings.heading_noise_rad` and `curvature_noise_1pm`, and at most the bandwidth that
   pulls the tightest turn of the previous fit by half a noise sigma (~b^4 kappa^3 for short
   turns; not below 0.6 of the noise bound). b is a power law of the noise (b ~ sigma^0.4-0.67):
   halving or doubling the noise moves b and the curvature smoothly, without a cliff;
   FITPACK's knot placement (the method before issue 21) went from 51 to 188 knots when its
   smoothing budget ran out and folded the curve.

Where it falls short of issue 21's acceptance (tests/test_recorded_loggers.py, slow): 3 of
the 72 tuning-matrix recordings and 4 of the 72 held-out ones, all at 1-2 m spacing. A turn
of 11 m radius with 5.6 m clothoids and 3 m of arc sampled every 2 m with 10 cm noise comes
out with 0.08-0.09 rad and its peak curvature 0.023-0.026 1/m low, and 0.032 rad at 1 m / 5 cm:
the Cramer-Rao bound for that turn, even for an estimator told it is straight-clothoid-arc-
clothoid-straight, is 0.043 1/m and 0.072 rad (std) at 2 m / 10 cm, against 0.019 1/m and
0.05 rad allowed, and 0.015 1/m and 0.025 rad at 1 m / 5 cm (docs/recorded_conditioning.md,
`bend_bound` in tools/conditioning_comparison.py). The held-out misses, 0.034-0.036 rad in
the R 10 m turns of a loop with 5 m clothoids (and 0.031 rad on a mixed course), are not
bound by the noise (0.012-0.014 rad there): they are the fit's rounding of the curvature
profile's corners (~0.027 rad bias at 2 m spacing, clothoids ~2.4 b long). The refinement
`FitSettings.refinement` "curvature" (rcvsim.paths.curvature_fit: curvature against arc length,
a penalty on kappa'') rounds them too (the bias grows as K b^2 for both) and is an option: on the
tuning matrix it gains one recording (seed 75 at 1 m / 5 cm) and loses none, on the held-out
one it holds the same 68, at about twice the fit's time. The refinement "knots", the default
(rcvsim.paths.knot_fit: lines, arcs and clothoids between few knots at free places, their number
by BIC, this fit kept where that one is worse by BIC) does not round them: it holds at least as
many of the three matrices (tuning, held-out, and a check matrix of seeds 101-106) as this fit,
69, 70 and 67 of 72 against 69, 68 and 61, the loop's misses among those it removes
(docs/recorded_conditioning.md counts them). It costs a median 3.6 times this fit's time (at
most 9.9; 1.6 s for 5500 fixes at 1 cm), and where a short arc between two clothoids is not
resolved BIC takes a peak, whose curvature comes out high (tests/test_path_csv.py's chicane:
25 % against the spline's 13 %, inside issue 21's 10 % + 0.01 1/m). "none" keeps this fit
alone. A bandwidth minimising heading bias plus noise
(the bias 0.14 K b^2 beside a clothoid's end) did not help on the tuning matrix (69 of 72 at
best, 47-67 when it bit harder): the constant is 0.4-1.6, not 0.14, for clothoids 2-3 b long.

What was compared (docs/recorded_conditioning.md, tools/conditioning_comparison.py): the
previous FITPACK splprep (quintic, s = 2 m, chord-of-a-moving-average parameter), cubic
smoothing splines (penalty order 2) with lambda from GCV and from this bandwidth rule in this
module's parametrisation, and this rule with penalty order 3. FITPACK folded on six of eight
recordings. Order 3 against order 2 on the acceptance matrices: 4 against 10 misses of 72 on
the tuning matrix, 4 against 9 on the held-out one (before the leverage-scaled outlier test,
which took the tuning matrix to 3). A bandwidth varying along the road (by
weights, from a local pull/noise trade-off) was tried on the order-2 spline and did not
help (9-13 misses of 76 against 12).

Closed loops are fitted on the loop with a wrap-around copy of the fixes on either side, so
heading and curvature are continuous across the seam. The ends of an open fit are natural
(curvature tends to zero at the first and last fix), as the generated and recorded roads begin
and end on straights.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from rcvsim.paths.path import Path, PathError, check_point_budget, chord_lengths_m, dedupe_points, uniform_grid
from rcvsim.util.errors import InputError

# The smoothing needs at least this many distinct fixes.
MIN_FIT_POINTS = 7
# Memory and time grow linearly with the fixes; beyond this many the recording is first
# averaged in consecutive groups (which also lowers the noise by sqrt(group size)).
MAX_FIT_POINTS = 40_000
# Points per output spacing at which the fitted curve is integrated for its arc length.
_ARC_LENGTH_OVERSAMPLING = 8
_ARC_LENGTH_SAMPLES_MAX = 1_000_000
# Noise of a smoothing spline's derivatives per unit noise, by penalty order m (the derivative
# whose square is penalised): std f' = C1 sigma sqrt(h) b^-1.5, std f'' = C2 sigma sqrt(h) b^-2.5,
# the bandwidth being b = (lambda h)^(1 / 2m). Measured on white noise, h 0.1-2 m, b 1-4 m
# (m = 2: 0.26-0.39 for both; m = 3: C1 0.26-0.30, C2 0.21-0.24; f itself ~0.5 sigma sqrt(h / b)).
_C_NOISE = {2: (0.36, 0.36), 3: (0.28, 0.23)}
# Largest pull of the fit off a clothoid-eased turn per b^4 kappa^3, by penalty order. m = 2:
# measured on noise-free R 11 m hairpins with 5.5 m clothoids, b 1-2 m: 4-6. m = 3 pulls an
# arc by ~b^6 kappa^5 only, but a short turn (clothoid in, a short arc, clothoid out) is
# still rounded off; its constant is tuned (seeds 71-76, 51-54: 1.0 against 1.8 and 3.0).
_C_BIAS = {2: 5.0, 3: 1.0}
# Noise scale of a normal distribution from its median absolute deviation.
_MAD_TO_SIGMA = 1.4826

AUTO = "auto"
# What follows the spline fit: nothing, a fit of curvature against arc length (a smoother of the
# profile), or one with few knots at free places (the default, FitSettings.refinement).
REFINEMENTS = ("none", "curvature", "knots")


class PathFitError(InputError):
    """A recorded path cannot be fitted or driven; the message names the problem."""


@dataclasses.dataclass(frozen=True)
class FitSettings:
    """The smoothing criterion and the logger-fault thresholds of the conditioning.

    heading_noise_rad / curvature_noise_1pm: the largest noise-induced error std the fit may
    leave in heading / curvature (the bandwidth is the smallest that holds both).
    outlier_sigmas, outlier_floor_m: a fix further than max(outlier_sigmas x noise,
    2 x outlier_floor_m) across, or 1.5 median steps along, from what its neighbours predict
    is a jump and dropped before the fit; after it, a fix further than max(outlier_sigmas x
    noise, residual_floor_m) from the fit (its miss scaled by 1 / sqrt(1 - its leverage)).
    noise_window_m: span of the neighbourhood each fix is predicted from (at least 3 fixes on
    either side). gap_factor: a step this many median spacings long is counted as a gap.
    """

    heading_noise_rad: float = 0.006
    curvature_noise_1pm: float = 0.003
    min_bandwidth_m: float = 0.2
    # The derivative whose square the smoothing penalises: 3 (the rate of change of curvature,
    # a penalised cubic B-spline) or 2 (curvature, scipy's cubic smoothing spline).
    penalty_order: int = 3
    # Knots of the penalised B-spline: a quarter bandwidth apart, at most one median step.
    knot_step_per_bandwidth: float = 0.25
    reparametrisations: int = 5
    bias_noise_ratio: float = 0.5
    outlier_sigmas: float = 8.0
    outlier_floor_m: float = 0.5
    residual_floor_m: float = 0.05
    noise_window_m: float = 2.0
    gap_factor: float = 2.0
    # Largest noise-induced std of the grade from a height column (rise/run).
    grade_noise: float = 0.002
    # Floor of an estimated noise (a perfectly clean recording still has round-off).
    noise_floor_m: float = 0.001
    # After the spline: "knots" (the default) refits the road as lines, arcs and clothoids
    # between free knots (rcvsim.paths.knot_fit; the spline stays where that is worse by BIC),
    # "curvature" as a curvature profile against arc length (rcvsim.paths.curvature_fit), "none"
    # keeps the spline. Knots by default: it holds more of issue 21's acceptance matrices than
    # the spline (module docstring), at a few times the spline's fit time.
    refinement: str = "knots"

    def __post_init__(self) -> None:
        if self.penalty_order not in _C_NOISE:
            raise ValueError(f"penalty_order: must be one of {sorted(_C_NOISE)}, got {self.penalty_order!r}")
        if self.refinement not in REFINEMENTS:
            raise ValueError(f"refinement: must be one of {', '.join(REFINEMENTS)}, got {self.refinement!r}")


DEFAULT_SETTINGS = FitSettings()


@dataclasses.dataclass(frozen=True)
class FitReport:
    """How a recorded path was conditioned and how far the fit lies from the recording.

    noise_m: the noise the smoothing used; noise_source: "auto" (estimated from the recording)
    or "stated"; noise_estimated_m: the estimate (also when a noise was stated).
    residual_*: distance from each kept recorded fix to the fitted curve (its foot point).
    bandwidth_m: the smoother's bandwidth; heading/curvature_noise_*: the error std the noise
    leaves in heading and curvature at that bandwidth (the actual, estimated noise).
    Logger faults counted: outliers dropped, repeated fixes dropped, out-of-order fixes
    (re-sorted by the time column, or placed by the fit without one), stationary fixes at the
    ends, gaps longer than gap_factor median spacings and the longest step.
    row_s_m / rows: each kept fix's arc length on the fit and its row in the file (1-based,
    the header being row 1 when read from a CSV), for messages that name a place.
    """

    method: str
    noise_m: float
    closed: bool
    points: int
    residual_rms_m: float
    residual_max_m: float
    max_abs_curvature_1pm: float
    recorded_length_m: float
    fitted_length_m: float
    notes: tuple[str, ...] = ()
    noise_source: str = "stated"
    noise_estimated_m: float = float("nan")
    bandwidth_m: float = float("nan")
    heading_noise_rad: float = float("nan")
    curvature_noise_1pm: float = float("nan")
    spacing_median_m: float = float("nan")
    outliers: int = 0
    repeated_fixes: int = 0
    out_of_order_fixes: int = 0
    stationary_fixes: int = 0
    gaps: int = 0
    largest_gap_m: float = 0.0
    max_curvature_s_m: float = 0.0
    refinement: str = "none"
    total_climb_m: float | None = None
    max_grade: float | None = None
    elevation_noise_m: float | None = None
    height_column: str | None = None
    row_s_m: np.ndarray | None = dataclasses.field(default=None, repr=False, compare=False)
    rows: np.ndarray | None = dataclasses.field(default=None, repr=False, compare=False)
    grade_knots: tuple[tuple[float, float], ...] | None = dataclasses.field(default=None, repr=False,
                                                                            compare=False)

    def row_at(self, s_m: float) -> int | None:
        """The recorded row whose fix lies closest along the fit to arc length s_m."""
        if self.row_s_m is None or self.rows is None or len(self.rows) == 0:
            return None
        return int(self.rows[int(np.argmin(np.abs(self.row_s_m - s_m)))])

    def as_metrics(self) -> dict:
        out = {"path_conditioning": self.method, "path_noise_m": self.noise_m,
               "path_noise_source": self.noise_source, "path_noise_estimated_m": self.noise_estimated_m,
               "path_closed": self.closed, "path_fit_residual_rms_m": self.residual_rms_m,
               "path_fit_residual_max_m": self.residual_max_m,
               "path_max_abs_curvature_1pm": self.max_abs_curvature_1pm,
               "path_recorded_length_m": self.recorded_length_m,
               "path_length_m": self.fitted_length_m,
               "path_fit_bandwidth_m": self.bandwidth_m,
               "path_fit_curvature_noise_1pm": self.curvature_noise_1pm,
               "path_fit_heading_noise_rad": self.heading_noise_rad,
               "path_fixes": self.points, "path_outliers_dropped": self.outliers,
               "path_repeated_fixes": self.repeated_fixes, "path_out_of_order_fixes": self.out_of_order_fixes,
               "path_stationary_fixes": self.stationary_fixes, "path_gaps": self.gaps,
               "path_largest_gap_m": self.largest_gap_m, "path_fit_refinement": self.refinement}
        if self.total_climb_m is not None:
            out.update(path_total_climb_m=self.total_climb_m, path_max_grade=self.max_grade,
                       path_elevation_noise_m=self.elevation_noise_m, path_height_column=self.height_column)
        return out


def is_closed_loop(points_xy: np.ndarray, *, tolerance_m: float) -> bool:
    """True when the last point lies within tolerance_m of the first and the path is longer
    than a few tolerances (so two nearby points are not a loop)."""
    gap = float(np.hypot(*(points_xy[-1] - points_xy[0])))
    length = float(np.sum(chord_lengths_m(points_xy)))
    return gap <= tolerance_m and length > 10.0 * max(tolerance_m, gap)


def closure_tolerance_m(points_xy: np.ndarray, *, noise_m: float) -> float:
    """Gap below which a recording counts as closed: three median sample steps, at least six
    noise standard deviations."""
    steps = chord_lengths_m(points_xy)
    return max(3.0 * float(np.median(steps)), 6.0 * noise_m)


def _group_average(points_xy: np.ndarray, group: int) -> np.ndarray:
    n = (len(points_xy) // group) * group
    averaged = points_xy[:n].reshape(-1, group, 2).mean(axis=1)
    if n < len(points_xy):
        averaged = np.vstack([averaged, points_xy[n:].mean(axis=0)])
    averaged[0], averaged[-1] = points_xy[0], points_xy[-1]
    return averaged


# ---- noise and outliers from the fixes themselves ------------------------------------------

def _loo_misses(points_xy: np.ndarray, half: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cross-track miss of each fix from a cubic through its 2 * half neighbours (itself left
    out) in the frame of the chord between the outermost two, the miss's variance in units
    of the noise variance (1 + the prediction's leverage), and the frame's (n, 2) unit axis.
    Ends use one-sided windows."""
    n = len(points_xy)
    idx = np.arange(n)
    centre = np.clip(idx, half, n - 1 - half)
    window = centre[:, None] + np.arange(-half, half + 1)[None, :]          # (n, 2h + 1), holds i
    nb = window[window != idx[:, None]].reshape(n, 2 * half)
    first, last = points_xy[nb[:, 0]], points_xy[nb[:, -1]]
    axis = last - first
    norm = np.hypot(axis[:, 0], axis[:, 1])
    norm = np.where(norm > 0.0, norm, 1.0)
    tx, ty = axis[:, 0] / norm, axis[:, 1] / norm
    origin = points_xy[idx]
    rel = points_xy[nb] - origin[:, None, :]
    xs = rel[..., 0] * tx[:, None] + rel[..., 1] * ty[:, None]
    ys = -rel[..., 0] * ty[:, None] + rel[..., 1] * tx[:, None]
    scale = np.maximum(np.max(np.abs(xs), axis=1), 1e-9)
    u = xs / scale[:, None]
    design = np.stack([np.ones_like(u), u, u * u, u * u * u], axis=-1)         # (n, 2h, 4)
    gram = np.einsum("nki,nkj->nij", design, design) + 1e-9 * np.eye(4)
    rhs = np.einsum("nki,nk->ni", design, ys)
    coef = np.linalg.solve(gram, rhs[..., None])[..., 0]
    inv = np.linalg.inv(gram)
    # The fix sits at u = 0 in its own frame. An interior fix beyond all its neighbours along
    # the track (a jump with a part along it) is judged where the neighbours end, not by the
    # cubic extrapolated to it: there the prediction's variance grows as u^6 and would
    # excuse the jump itself (a 2.4 m jump among 1 cm fixes scored 0.58 m against the 1 m
    # pre-fit limit and folded the fit). The ends keep their one-sided windows' extrapolation.
    interior = centre == idx
    at = np.where(interior, np.clip(0.0, np.min(u, axis=1), np.max(u, axis=1)), 0.0)
    powers = np.stack([np.ones_like(at), at, at * at, at * at * at], axis=-1)           # (n, 4)
    miss = -np.einsum("ni,ni->n", powers, coef)
    variance = 1.0 + np.einsum("ni,nij,nj->n", powers, inv, powers)
    return miss, variance, np.stack([tx, ty], axis=1)


def _window_half(points_xy: np.ndarray, settings: FitSettings) -> int:
    step = float(np.median(chord_lengths_m(points_xy))) if len(points_xy) > 1 else 1.0
    half = int(math.ceil(0.5 * settings.noise_window_m / max(step, 1e-6)))
    return int(min(max(half, 2), 25, max((len(points_xy) - 1) // 2, 1)))


def estimate_noise_m(points_xy: np.ndarray, *, settings: FitSettings = DEFAULT_SETTINGS) -> float:
    """Robust std of the position noise per coordinate [m] of (N, 2) fixes in driving order."""
    pts = np.asarray(points_xy, dtype=float)
    if len(pts) < 8:
        return settings.noise_floor_m
    miss, variance, _ = _loo_misses(pts, _window_half(pts, settings))
    scaled = miss / np.sqrt(variance)
    return max(_MAD_TO_SIGMA * float(np.median(np.abs(scaled))), settings.noise_floor_m)


def _along_excess_m(pts: np.ndarray, axis: np.ndarray, k: int = 3) -> np.ndarray:
    """How far each fix lies beyond its recorded neighbours along the local axis: past the
    median of the k fixes before it (behind) or of the k after it (ahead); 0 in between. The
    median, so a good fix next to a jump is not judged by the jump. Ends: one side only."""
    n = len(pts)
    idx = np.arange(n)
    excess = np.zeros(n)
    for side, offsets in ((-1, np.arange(-k, 0)), (1, np.arange(1, k + 1))):
        nb = idx[:, None] + offsets[None, :]
        valid = (nb >= 0) & (nb < n)
        nbc = np.clip(nb, 0, n - 1)
        x = np.einsum("nki,ni->nk", pts[nbc] - pts[:, None, :], axis)
        x = np.where(valid, x, np.nan)
        with np.errstate(all="ignore"):
            med = np.nanmedian(np.where(np.any(valid, axis=1)[:, None], x, 0.0), axis=1)
        # Behind must be negative, ahead positive.
        excess = np.maximum(excess, np.maximum(-side * med, 0.0))
    return excess


def _drop_jumps(points_xy: np.ndarray, noise_m: float, settings: FitSettings) -> np.ndarray:
    """Indices of the fixes kept after dropping isolated jumps, largest first."""
    keep = np.arange(len(points_xy))
    for _ in range(50):
        if len(keep) < 2 * 3 + 2:
            break
        pts = points_xy[keep]
        half = _window_half(pts, settings)
        miss, variance, axis = _loo_misses(pts, half)
        # Before any fit only clear jumps: a cubic through neighbours across a gap or a
        # stationary cloud can miss by decimetres. The fit's residuals catch smaller ones.
        limit = max(settings.outlier_sigmas * noise_m, 2.0 * settings.outlier_floor_m)
        cross = np.abs(miss) / np.sqrt(variance)
        # A jump along the track passes the cross-track test: it shows as a fix beyond its
        # neighbours. Beyond by more than 1.5 local steps (a swapped pair is one step, which
        # the re-parametrisation places), it is a jump too.
        along = _along_excess_m(pts, axis)
        along_limit = max(limit, 1.5 * float(np.median(chord_lengths_m(pts))))
        score = np.maximum(cross / limit, along / along_limit)
        bad = np.flatnonzero(score > 1.0)
        if bad.size == 0:
            break
        # A jump also spoils its neighbours' predictions: drop only the worst of each cluster.
        order = bad[np.argsort(-score[bad])]
        taken: list[int] = []
        for i in order:
            if all(abs(i - j) > half for j in taken):
                taken.append(int(i))
        keep = np.delete(keep, taken)
    return keep


# ---- the smoothing spline -------------------------------------------------------------------

def bandwidth_m(noise_m: float, spacing_m: float, settings: FitSettings = DEFAULT_SETTINGS) -> float:
    """Smallest bandwidth whose noise-induced heading and curvature errors stay within the
    settings' bounds, for noise_m per coordinate at a median spacing of spacing_m."""
    root = noise_m * math.sqrt(spacing_m)
    c_heading, c_curvature = _C_NOISE[settings.penalty_order]
    b_heading = (c_heading * root / settings.heading_noise_rad) ** (2.0 / 3.0)
    b_curvature = (c_curvature * root / settings.curvature_noise_1pm) ** 0.4
    return max(b_heading, b_curvature, settings.min_bandwidth_m, 0.5 * spacing_m)


def _noise_left(noise_m: float, *, spacing_m: float, bandwidth_m: float, settings: FitSettings) -> tuple[float, float]:
    """(heading std [rad], curvature std [1/m]) the fit of bandwidth bandwidth_m leaves of
    noise_m per coordinate at a median spacing of spacing_m (bandwidth_m's bounds, inverted)."""
    root = noise_m * math.sqrt(spacing_m)
    c_heading, c_curvature = _C_NOISE[settings.penalty_order]
    return float(c_heading * root / bandwidth_m ** 1.5), float(c_curvature * root / bandwidth_m ** 2.5)


def _bias_bandwidth_m(curve: _Curve, noise_m: float, settings: FitSettings) -> float:
    """Largest bandwidth whose position bias in the tightest turn of the previous fit stays
    within settings.bias_noise_ratio noise sigmas. A smoothing spline pulls a circle of radius
    R inward by ~ b^4 / R^3 (its equivalent kernel's fourth moment), which at sparse, noisy
    fixes (2 m, 10 cm) would otherwise reach 0.3 m in an R 10 m turn."""
    u = curve.u[:: max(len(curve.u) // 20_000, 1)]
    d1, d2 = curve.d1(u), curve.d2(u)
    speed = np.maximum(np.hypot(d1[:, 0], d1[:, 1]), 1e-9)
    kappa = np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed ** 3
    # The tightest turn as a running median over 5 m, not the maximum: a spike from a jump
    # not yet dropped must not set the whole fit.
    from scipy.ndimage import median_filter  # noqa: PLC0415

    step = max(float(curve.s_of_u(u[-1]) - curve.s_of_u(u[0])) / max(len(u) - 1, 1), 1e-9)
    width = int(min(max(5.0 / step, 1), len(kappa)))
    k = float(np.max(median_filter(kappa, size=width, mode="nearest")))
    if k <= 0.0:
        return math.inf
    bandwidth_m = (settings.bias_noise_ratio * noise_m / (_C_BIAS[settings.penalty_order] * k ** 3)) ** 0.25
    return max(bandwidth_m, settings.min_bandwidth_m)


def _coverage_weights(u: np.ndarray, step_m: float, *, closed: bool, period: float) -> np.ndarray:
    """Each fix's weight is the length of track it stands for (half the steps to its
    neighbours) in median steps: the penalty is per metre of curve, so the data term must be
    too. Unit weights let the curve cut a corner across a gap (13 cm in an R 10 m turn across
    8 m without fixes), and a stationary cloud of fixes counts once, not once per fix."""
    order = np.argsort(u, kind="stable")
    us = u[order]
    if closed:
        ext = np.concatenate([[us[-1] - period], us, [us[0] + period]])
    else:
        ext = np.concatenate([[us[0] - (us[1] - us[0])], us, [us[-1] + (us[-1] - us[-2])]])
    cover = 0.5 * (ext[2:] - ext[:-2])
    w = np.empty(len(u))
    w[order] = np.clip(cover / step_m, 0.02, 4.0)
    return w


def _merge_ties(u: np.ndarray, xy: np.ndarray, w: np.ndarray, min_step: float):
    """Fixes closer than min_step in u become one fix (weighted mean): the spline needs a
    strictly increasing abscissa."""
    order = np.argsort(u, kind="stable")
    u, xy, w = u[order], xy[order], w[order]
    group = np.concatenate([[0], np.cumsum(np.diff(u) > min_step)])
    if group[-1] == len(u) - 1:
        return u, xy, w
    count = group[-1] + 1
    wsum = np.bincount(group, weights=w, minlength=count)
    uu = np.bincount(group, weights=w * u, minlength=count) / wsum
    xx = np.stack([np.bincount(group, weights=w * xy[:, i], minlength=count) / wsum for i in (0, 1)], axis=1)
    return uu, xx, wsum


def _initial_parameter(pts: np.ndarray, noise_m: float) -> np.ndarray:
    """Chord length of the fixes thinned to steps of at least a few noise sigmas; each fix
    in between gets its kept predecessor's parameter plus its advance along the next chord.
    A stationary cloud (all within the step of its first fix) collapses to one parameter."""
    step_min = 4.0 * noise_m
    kept = [0]
    last = pts[0]
    for i in range(1, len(pts)):
        if math.hypot(pts[i, 0] - last[0], pts[i, 1] - last[1]) >= step_min:
            kept.append(i)
            last = pts[i]
    if kept[-1] != len(pts) - 1:
        kept.append(len(pts) - 1)
    kept_arr = np.array(kept)
    kpts = pts[kept_arr]
    chord = np.maximum(chord_lengths_m(kpts), 1e-9)
    s_kept = np.concatenate([[0.0], np.cumsum(chord)])
    seg = np.clip(np.searchsorted(kept_arr, np.arange(len(pts)), side="right") - 1, 0, len(kept_arr) - 2)
    a, b = kpts[seg], kpts[seg + 1]
    d = (b - a) / chord[seg][:, None]
    along = np.einsum("ni,ni->n", pts - a, d)
    return s_kept[seg] + np.clip(along, 0.0, chord[seg])


class _Curve:
    """x(u), y(u) smoothing splines and the arc-length table of the part [u0, u1]."""

    def __init__(self, u, xy, w, lam, u0, u1, dense, penalty_order=2, knot_step=1.0):
        # influence(u): the fixes' columns of L^-1 (L L' the system), for their leverages (None: not available).
        self.influence = None
        if penalty_order == 2:
            from scipy.interpolate import make_smoothing_spline  # noqa: PLC0415  (~75 ms import)

            self.spline = make_smoothing_spline(u, xy, w=w, lam=lam)
        else:
            self.spline, self.influence = _penalised_bspline(u, xy, w, lam=lam, penalty_order=penalty_order,
                                                            knot_step=knot_step)
        self.d1 = self.spline.derivative(1)
        self.d2 = self.spline.derivative(2)
        self.u = np.linspace(u0, u1, dense + 1)
        speed = np.hypot(*self.d1(self.u).T)
        self.arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(self.u))])
        self.length = float(self.arc[-1])

    def project(self, pts, u, lo, hi, max_step):
        """Foot-point parameters of pts by Newton steps on |r(u) - p|^2 from u."""
        for _ in range(4):
            diff = self.spline(u) - pts
            d1, d2 = self.d1(u), self.d2(u)
            g = np.einsum("ni,ni->n", diff, d1)
            h = np.einsum("ni,ni->n", d1, d1) + np.einsum("ni,ni->n", diff, d2)
            step = np.where(h > 1e-12, g / np.where(h > 1e-12, h, 1.0), 0.0)
            u = np.clip(u - np.clip(step, -max_step, max_step), lo, hi)
        return u

    def s_of_u(self, u):
        return np.interp(u, self.u, self.arc)


def _penalised_bspline(u, xy, w, *, lam, penalty_order, knot_step, degree=3, natural_ends=True):
    """Cubic B-spline with uniform knots knot_step apart minimising sum w_i |xy_i - f(u_i)|^2
    + lam * integral of |f^(m)|^2 (m = penalty_order, as a difference penalty on the
    coefficients: Eilers and Marx's P-spline). u sorted, (N,) ; xy (N, 2)."""
    import scipy.sparse as sparse  # noqa: PLC0415
    from scipy.interpolate import BSpline  # noqa: PLC0415
    from scipy.linalg import cho_solve_banded, cholesky_banded, solve_banded  # noqa: PLC0415

    u0, u1 = float(u[0]), float(u[-1])
    n_int = max(int(math.ceil((u1 - u0) / knot_step)), 1)
    step = (u1 - u0) / n_int
    # Knots continued evenly past the ends (not repeated): the difference penalty then
    # vanishes on polynomials of degree < m everywhere, the ends included.
    t = u0 + step * np.arange(-degree, n_int + degree + 1)
    t[degree], t[-degree - 1] = u0, u1
    n_coef = len(t) - degree - 1
    design = BSpline.design_matrix(np.clip(u, u0, u1), t, degree)
    diff = sparse.identity(n_coef, format="csr")
    for _ in range(penalty_order):
        diff = diff[1:] - diff[:-1]
    system = (design.T @ sparse.diags(w) @ design + (diff.T @ diff) * (lam / step ** (2 * penalty_order - 1))).tocsr()
    if natural_ends:
        # Zero curvature at the first and last fix (the natural end a cubic smoothing spline
        # has by itself; a higher penalty order leaves the ends free to bend).
        scale = 1e3 * float(system.diagonal().max()) * step ** 4
        ends = sparse.lil_matrix((2, n_coef))
        for row, (at, cols) in enumerate(((u0, np.arange(degree + 1)),
                                          (u1, np.arange(n_coef - degree - 1, n_coef)))):
            block = np.zeros((n_coef, degree + 1))
            block[cols, np.arange(degree + 1)] = 1.0
            ends[row, cols] = BSpline(t, block, degree).derivative(2)(at)
        ends = ends.tocsr()
        system = system + (ends.T @ ends) * scale
    system = system.tocoo()
    band = max(degree, penalty_order)
    banded = np.zeros((band + 1, n_coef))
    lower = (system.row >= system.col) & (system.row - system.col <= band)
    np.add.at(banded, (system.row[lower] - system.col[lower], system.col[lower]), system.data[lower])
    factor = cholesky_banded(banded, lower=True)
    coef = cho_solve_banded((factor, True), design.T @ (w[:, None] * xy))

    def influence(u_at):
        # For each parameter u_i, (j0, z): z = L^-1 b_i from coefficient j0 on (zero before),
        # b_i its row of the design matrix and L L' the system, so fix i's leverage is
        # w_i |z_i|^2 and fix j's pull on fix i's fitted value w_j z_i.z_j. L is lower
        # triangular, so z's first entries need only the factor from j0 on; they fade with
        # distance (as the fit's kernel), and the solve stops where they have faded to 1e-9.
        design = BSpline.design_matrix(np.clip(u_at, u0, u1), t, degree).tocsr()
        out = []
        for k in range(len(u_at)):
            cols = design.indices[design.indptr[k]:design.indptr[k + 1]]
            vals = design.data[design.indptr[k]:design.indptr[k + 1]]
            j0 = int(cols.min())
            span = 256
            while True:
                j1 = min(j0 + span, n_coef)
                rhs = np.zeros(j1 - j0)
                rhs[cols - j0] = vals
                z = solve_banded((band, 0), factor[:, j0:j1], rhs)
                if j1 == n_coef or abs(z[-1]) <= 1e-9 * float(np.max(np.abs(z))):
                    break
                span *= 4
            out.append((j0, z))
        return out

    return BSpline(t, coef, degree, extrapolate=True), influence


def _fit_curve(pts, u, weights, *, lam, closed, period, pad, dense, penalty_order=2, knot_step=1.0):
    if closed:
        lead = u > period - pad
        tail = u < pad
        uu = np.concatenate([u[lead] - period, u, u[tail] + period])
        pp = np.vstack([pts[lead], pts, pts[tail]])
        ww = np.concatenate([weights[lead], weights, weights[tail]])
    else:
        uu, pp, ww = u, pts, weights
    uu, pp, ww = _merge_ties(uu, pp, ww, 1e-6 * max(period, 1.0))
    if len(uu) < 5:
        raise PathFitError(f"need at least {MIN_FIT_POINTS} distinct fixes along the path for the "
                           f"smoothing fit, got {len(uu)}")
    # An open curve runs from its first fix to its last (no extrapolation past them).
    return _Curve(uu, pp, ww, lam, 0.0 if closed else float(uu[0]), period if closed else float(uu[-1]), dense,
                  penalty_order=penalty_order, knot_step=knot_step)


def fit_recorded_path(points_xy: np.ndarray, *, spacing_m: float, noise_m: float | str = AUTO,
                      closed: bool | None = None, heading_rad: np.ndarray | None = None,
                      rows: np.ndarray | None = None, repeated_fixes: int = 0, out_of_order_fixes: int = 0,
                      settings: FitSettings = DEFAULT_SETTINGS) -> tuple[Path, FitReport]:
    """Fit a smoothing spline to (N, 2) recorded fixes (in driving order) and sample it every
    spacing_m.

    noise_m: std of the position noise per coordinate [m] (> 0), or "auto" to estimate it.
    closed: None detects a loop (last fix within `closure_tolerance_m` of the first).
    heading_rad: optional (N,) recorded headings; when given they replace the fitted curve's
    tangent as the path heading (taken from each output point's closest recorded fix), while
    positions, arc length and curvature still come from the fit.
    rows: (N,) row numbers of the fixes in their file (for messages); repeated_fixes and
    out_of_order_fixes: faults the reader already handled, carried into the report.
    Returns the resampled Path (arc length of the fitted curve) and the FitReport.
    """
    pts = np.asarray(points_xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise PathFitError(f"points_xy: expected shape (N, 2), got {pts.shape}")
    auto = isinstance(noise_m, str) and noise_m == AUTO
    if not auto and not (isinstance(noise_m, (int, float)) and not isinstance(noise_m, bool)
                         and noise_m > 0.0 and np.isfinite(noise_m)):
        raise PathFitError(f"noise_m: must be a positive number or auto, got {noise_m!r}")
    fixes = _clean_fixes(pts, spacing_m=spacing_m, stated_noise_m=None if auto else float(noise_m),
                         heading_rad=heading_rad, rows=rows, repeated_fixes=repeated_fixes, settings=settings)
    noise = fixes.estimated_noise_m if auto else float(noise_m)
    if closed is None:
        closed = is_closed_loop(fixes.pts, tolerance_m=closure_tolerance_m(fixes.pts, noise_m=noise))
    fit_pts, fit_rows, fit_noise, fit_estimated = _fit_input(fixes, noise_m=noise, closed=closed)
    n_out = int(np.ceil(max(fixes.recorded_length_m, spacing_m) / spacing_m))
    fit = _fit_spline(fit_pts, fit_rows, closed=closed, noise_m=fit_noise, estimated_noise_m=fit_estimated,
                      dense=max(min(n_out * _ARC_LENGTH_OVERSAMPLING, n_out + _ARC_LENGTH_SAMPLES_MAX), 256),
                      settings=settings)
    points, s, heading, curvature, step = _sample_fit(fit.curve, spacing_m=spacing_m, closed=closed)
    refined = None
    if settings.refinement != "none":
        refined = _refine(fit, closed=closed, noise_m=fit_noise, settings=settings)
    if refined is not None:
        points, s, heading, curvature, step = refined.sample(spacing_m=spacing_m)
    if fixes.recorded_heading is not None:
        heading = _recorded_heading_on_fit(fixes.pts, np.unwrap(fixes.recorded_heading), points)
    report = _fit_report(fixes, fit, noise_m=noise, auto=auto, closed=closed, estimated_noise_m=fit_estimated,
                         s_m=s, curvature_1pm=curvature, out_of_order_fixes=out_of_order_fixes, settings=settings)
    if refined is not None:
        report = _refined_report(report, refined, refinement=settings.refinement, estimated_noise_m=fit_estimated)
    try:
        path = Path(points_xy=points, s_m=s, heading_rad=heading, curvature_1pm=curvature, spacing_m=step,
                    fit=report)
    except PathError as exc:
        raise PathFitError(str(exc)) from None
    return path, report


@dataclasses.dataclass(frozen=True)
class _CleanFixes:
    """The recorded fixes after the faults are handled (M of them, in driving order).

    pts (M, 2) [m], rows (M,) file rows, recorded_heading (M,) [rad] or None,
    estimated_noise_m [m]; outliers, repeated and stationary: fixes dropped or merged;
    recorded_length_m: chord length of pts [m].
    """

    pts: np.ndarray
    rows: np.ndarray
    recorded_heading: np.ndarray | None
    estimated_noise_m: float
    outliers: int
    repeated: int
    stationary: int
    recorded_length_m: float


def _clean_fixes(pts: np.ndarray, *, spacing_m: float, stated_noise_m: float | None, heading_rad, rows,
                 repeated_fixes: int, settings: FitSettings) -> _CleanFixes:
    """Drop repeated fixes and jumps, merge a stationary start or end, estimate the noise."""
    row_numbers = np.arange(1, len(pts) + 1) if rows is None else np.asarray(rows)
    keep = dedupe_points(pts) if len(pts) >= 2 else np.arange(len(pts))
    repeated = int(repeated_fixes) + (len(pts) - len(keep))
    pts, row_numbers = pts[keep], row_numbers[keep]
    recorded_heading = None if heading_rad is None else np.asarray(heading_rad, float)[keep]
    try:
        check_point_budget(length_m=float(np.sum(chord_lengths_m(pts))), spacing_m=spacing_m)
    except PathError as exc:
        raise PathFitError(str(exc)) from None
    if len(pts) < MIN_FIT_POINTS:
        raise PathFitError(f"need at least {MIN_FIT_POINTS} distinct points for the smoothing fit, "
                           f"got {len(pts)} (use conditioning: thesis for very short recordings)")
    estimated = estimate_noise_m(pts, settings=settings)
    # Jumps are judged against the larger of the estimated and the stated noise, so a stated
    # noise cannot make ordinary scatter look like jumps.
    judged = max(estimated, 0.0 if stated_noise_m is None else stated_noise_m)
    good = _drop_jumps(pts, judged, settings)
    outliers = len(pts) - len(good)
    pts, row_numbers = pts[good], row_numbers[good]
    if recorded_heading is not None:
        recorded_heading = recorded_heading[good]
    if outliers:
        estimated = estimate_noise_m(pts, settings=settings)
    pts, row_numbers, recorded_heading, stationary = _collapse_stationary(pts, row_numbers, estimated,
                                                                          recorded_heading)
    recorded_length = float(np.sum(chord_lengths_m(pts)))
    try:
        check_point_budget(length_m=recorded_length, spacing_m=spacing_m)
    except PathError as exc:
        raise PathFitError(str(exc)) from None
    return _CleanFixes(pts, row_numbers, recorded_heading, estimated, outliers, repeated, stationary,
                       recorded_length)


def _fit_input(fixes: _CleanFixes, *, noise_m: float, closed: bool):
    """The fixes the spline is fitted to: (K, 2) points, (K,) rows, their noise and its estimate [m].

    Averaged in groups beyond MAX_FIT_POINTS (the noise shrinks by sqrt(group)); a loop's
    repeat of its first fix dropped.
    """
    fit_pts, fit_rows, fit_noise, fit_estimated = fixes.pts, fixes.rows, noise_m, fixes.estimated_noise_m
    if len(fit_pts) > MAX_FIT_POINTS:
        group = int(np.ceil(len(fit_pts) / MAX_FIT_POINTS))
        fit_pts = _group_average(fit_pts, group)
        fit_rows = fit_rows[::group][: len(fit_pts)]
        fit_noise, fit_estimated = noise_m / np.sqrt(group), fixes.estimated_noise_m / np.sqrt(group)
    if closed:
        # A recording that ends where it started repeats its first fix (plus noise): drop the
        # fixes closer to the start than half a step, the periodic fit closes the curve.
        half_step = 0.5 * float(np.median(chord_lengths_m(fit_pts)))
        end = len(fit_pts)
        while end > MIN_FIT_POINTS and np.hypot(*(fit_pts[end - 1] - fit_pts[0])) < half_step:
            end -= 1
        fit_pts, fit_rows = fit_pts[:end], fit_rows[:end]
    return fit_pts, fit_rows, fit_noise, fit_estimated


@dataclasses.dataclass(frozen=True)
class _SplineFit:
    """The last round of the fit: the curve, each kept fix's foot parameter and arc length
    (K,), the kept fixes (K, 2) and rows (K,), the bandwidth b and the median fix step [m],
    and the fixes dropped for lying far from the fit."""

    curve: _Curve
    foot: np.ndarray
    s_fix: np.ndarray
    pts: np.ndarray
    rows: np.ndarray
    bandwidth_m: float
    step_median_m: float
    far_outliers: int
    miss_m: np.ndarray     # (K,) each fix's distance from its foot on the curve [m]


def _fit_spline(fit_pts: np.ndarray, fit_rows: np.ndarray, *, closed: bool, noise_m: float,
                estimated_noise_m: float, dense: int, settings: FitSettings) -> _SplineFit:
    """Fit, project every fix onto the fit, re-parametrise by its arc length, refit."""
    u = _initial_parameter(fit_pts, max(noise_m, estimated_noise_m))
    curve = None
    far_outliers = 0
    for rounds in range(settings.reparametrisations + 1):
        period, step_med, b, b_round = _round_bandwidth(u, fit_pts, curve, rounds=rounds, closed=closed,
                                                        noise_m=noise_m, settings=settings)
        pad = min(0.5 * period, 12.0 * b + 10.0 * step_med)
        curve = _fit_round(fit_pts, u, closed=closed, period=period, pad=pad, step_med=step_med,
                           round_bandwidth_m=b_round, dense=dense, settings=settings)
        lo, hi = (-pad, period + pad) if closed else (float(curve.u[0]), float(curve.u[-1]))
        foot = curve.project(fit_pts, np.clip(u, lo, hi), lo, hi, max_step=2.0 * b)
        if closed:
            foot = np.mod(foot, period)
        s_fix = curve.s_of_u(foot)
        if rounds == settings.reparametrisations:
            break
        # After a fit at the final bandwidth (a stiffer one cuts tight turns by decimetres): a
        # fix far from it (a jump the neighbourhood test could not see) is dropped too.
        far = _far_from_fit(curve, fit_pts, u, foot, closed=closed, period=period, step_med=step_med,
                            noise_m=estimated_noise_m, settings=settings)
        if b_round == b and np.any(far) and len(fit_pts) - int(np.sum(far)) >= MIN_FIT_POINTS:
            far_outliers += int(np.sum(far))
            fit_pts, fit_rows, s_fix = fit_pts[~far], fit_rows[~far], s_fix[~far]
        u = s_fix
    miss = np.hypot(*(curve.spline(foot) - fit_pts).T)
    return _SplineFit(curve, foot, s_fix, fit_pts, fit_rows, b, step_med, far_outliers, miss)


def _refine(fit: _SplineFit, *, closed: bool, noise_m: float, settings: FitSettings):
    """The spline's road refitted as a curvature profile against arc length, from the spline
    (None: the free knots stood down, the spline stays)."""
    from rcvsim.paths.curvature_fit import refine_curvature  # noqa: PLC0415

    curve = fit.curve

    def initial(s_m):
        u = np.interp(s_m, curve.arc, curve.u)
        d1, d2 = curve.d1(u), curve.d2(u)
        speed = np.maximum(np.hypot(d1[:, 0], d1[:, 1]), 1e-12)
        return (curve.spline(u), np.arctan2(d1[:, 1], d1[:, 0]),
                (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed ** 3)

    weights = _coverage_weights(fit.s_fix, fit.step_median_m, closed=closed, period=curve.length)
    common = dict(pts=fit.pts, s_fix_m=fit.s_fix, weights=weights, length_m=curve.length, closed=closed,
                  initial=initial, noise_m=noise_m, spacing_median_m=fit.step_median_m, bandwidth_m=fit.bandwidth_m)
    if settings.refinement == "curvature":
        return refine_curvature(**common)
    from rcvsim.paths.knot_fit import refine_knots  # noqa: PLC0415

    _, noise_k = _noise_left(noise_m, spacing_m=fit.step_median_m, bandwidth_m=fit.bandwidth_m, settings=settings)
    knots = refine_knots(**common, curvature_noise_1pm=noise_k,
                         spline_cost=float(np.sum(weights * fit.miss_m ** 2)) / noise_m ** 2)
    # The free-knot fit stands down for the spline when it did not converge or is worse by BIC.
    return None if knots is None else knots.fit


def _refined_report(report: FitReport, refined, *, refinement: str, estimated_noise_m: float) -> FitReport:
    """The report of the spline fit with the refinement's curve, residuals and bandwidth."""
    from rcvsim.paths.curvature_fit import C_NOISE  # noqa: PLC0415

    root = estimated_noise_m * math.sqrt(report.spacing_median_m)
    b = refined.bandwidth_m
    fitted = dict(residual_rms_m=float(np.sqrt(np.mean(refined.foot_distance_m ** 2))),
                  residual_max_m=float(np.max(refined.foot_distance_m)), row_s_m=refined.s_fix_m)
    if refinement == "knots":
        # The free knots have no bandwidth of their own: the spline's bandwidth and noise
        # bounds stay (what the drivability check judges the curvature's noise by).
        return dataclasses.replace(report, refinement=refinement, **fitted)
    return dataclasses.replace(
        report, refinement=refinement, bandwidth_m=float(b),
        heading_noise_rad=float(C_NOISE[0] * root / b ** 1.5), curvature_noise_1pm=float(C_NOISE[1] * root / b ** 2.5),
        **fitted)


def _far_from_fit(curve: _Curve, fit_pts: np.ndarray, u: np.ndarray, foot: np.ndarray, *, closed: bool,
                  period: float, step_med: float, noise_m: float, settings: FitSettings) -> np.ndarray:
    """(K,) True for the fixes to drop as lying far from the fit: the miss across it, r_i,
    scaled by 1 / sqrt(1 - H_ii) (H_ii the fix's leverage, the share of its fitted value it
    sets itself: the scaled miss's std is the noise), beyond max(outlier_sigmas noise,
    residual_floor_m).

    A fix alone at a gap's edge pulls the fit most of the way to itself (H_ii 0.5-0.9 at 2 m
    spacing), so a jump there leaves a small miss that passes an unscaled test, and its pull
    moves the fit off its good neighbours, even across the gap. So the flagged fixes are
    dropped one at a time, the one furthest from what the others predict (r_i / (1 - H_ii))
    first, each drop updating the others' misses and leverages exactly (the fit is linear in
    the fixes: a rank-one downdate); a neighbour that was only pulled is then within the limit.
    """
    residual = np.hypot(*(curve.spline(foot) - fit_pts).T)
    limit = max(settings.outlier_sigmas * noise_m, settings.residual_floor_m)
    if curve.influence is None:
        return residual > limit
    weights = _coverage_weights(u, step_med, closed=closed, period=period)
    # Below a quarter of the limit a fix would need H_ii > 0.94 to count: the leverage is
    # worked out only for the others (a short banded solve each), at most 128 a round, those
    # with the largest miss x weight first (the leverage grows with the track a fix stands
    # for; in a dense recording nearly all of them are noise at H_ii ~ 0.05).
    candidates = np.flatnonzero(residual > 0.25 * limit)
    candidates = candidates[np.argsort(-(residual * weights)[candidates], kind="stable")][:128]
    lev = np.zeros(len(residual))
    if candidates.size:
        lev[candidates] = weights[candidates] * np.array([z @ z for _, z in curve.influence(u[candidates])])
    lev = np.clip(lev, 0.0, 1.0 - 1e-6)
    flagged = np.flatnonzero(residual / np.sqrt(1.0 - lev) > limit)
    drop = np.zeros(len(residual), dtype=bool)
    if flagged.size == 0:
        return drop
    flagged = flagged[np.argsort(-residual[flagged] / (1.0 - lev[flagged]))][:64]
    q = _overlaps(curve.influence(u[flagged]))    # q[i, j] = b_i' A^-1 b_j
    w = weights[flagged]
    miss = fit_pts[flagged] - curve.spline(u[flagged])
    tangent = curve.d1(u[flagged])
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1) / np.hypot(*tangent.T)[:, None]
    alive = np.ones(len(flagged), dtype=bool)
    for _ in range(len(flagged)):
        h_diag = np.clip(w * np.diag(q), 0.0, 1.0 - 1e-6)
        across = np.abs(np.einsum("ni,ni->n", miss, normal))
        over = alive & (across / np.sqrt(1.0 - h_diag) > limit)
        if not np.any(over):
            break
        d = int(np.flatnonzero(over)[np.argmax((across / (1.0 - h_diag))[over])])
        drop[flagged[d]], alive[d] = True, False
        # Without fix d: e_j += H_jd e_d / (1 - H_dd), H_jd = w_d q_jd; A^-1 gains
        # w_d A^-1 b_d b_d' A^-1 / (1 - H_dd) (Sherman-Morrison).
        scale = w[d] / (1.0 - h_diag[d])
        miss = miss + scale * q[:, d:d + 1] * miss[d]
        q = q + scale * np.outer(q[:, d], q[d, :])
        w = np.where(alive, w, 0.0)
    return drop


def _overlaps(columns: list) -> np.ndarray:
    """(k, k) dot products of sparse columns given as (first index, values)."""
    q = np.zeros((len(columns), len(columns)))
    for i, (a0, za) in enumerate(columns):
        for j, (b0, zb) in enumerate(columns[: i + 1]):
            lo, hi = max(a0, b0), min(a0 + len(za), b0 + len(zb))
            if hi > lo:
                q[i, j] = q[j, i] = float(za[lo - a0:hi - a0] @ zb[lo - b0:hi - b0])
    return q


def _round_bandwidth(u: np.ndarray, fit_pts: np.ndarray, curve: _Curve | None, *, rounds: int, closed: bool,
                     noise_m: float, settings: FitSettings) -> tuple[float, float, float, float]:
    """One round's period of u, median fix step, bandwidth b and the round's own bandwidth [m]."""
    if closed:
        closing = float(np.hypot(*(fit_pts[-1] - fit_pts[0])))
        period = float(u[-1] if curve is None else curve.length) + (closing if curve is None else 0.0)
    else:
        period = float(np.max(u))
    order = np.argsort(u, kind="stable")
    steps = np.diff(u[order])
    step_med = float(np.median(steps[steps > 1e-9])) if np.any(steps > 1e-9) else 1.0
    b = bandwidth_m(noise_m, step_med, settings)
    if curve is not None:
        # Bounded below: a kink in a first fit (a jump not yet dropped) must not talk the
        # smoothing out of its noise bound.
        b = max(min(b, _bias_bandwidth_m(curve, noise_m, settings)), 0.6 * b)
    # Coarse to fine: the first fits are stiffer (2 b, 1.5 b), so a fix placed wrongly along
    # the track (a jump along it, a swapped pair) is projected to its place instead of
    # being followed.
    b_round = b * (2.0, 1.5)[rounds] if rounds < 2 and not closed else b
    return period, step_med, b, b_round


def _fit_round(fit_pts: np.ndarray, u: np.ndarray, *, closed: bool, period: float, pad: float, step_med: float,
               round_bandwidth_m: float, dense: int, settings: FitSettings) -> _Curve:
    """The penalised spline through fit_pts at parameters u, smoothed to round_bandwidth_m."""
    order_m = settings.penalty_order
    lam = round_bandwidth_m ** (2 * order_m) / step_med
    weights = _coverage_weights(u, step_med, closed=closed, period=period)
    try:
        return _fit_curve(fit_pts, u, weights, lam=lam, closed=closed, period=period, pad=pad,
                          dense=dense, penalty_order=order_m,
                          knot_step=min(settings.knot_step_per_bandwidth * round_bandwidth_m, max(step_med, 0.05)))
    except ValueError as exc:
        if isinstance(exc, PathFitError):
            raise
        raise PathFitError(f"smoothing fit failed ({exc})") from None


def _sample_fit(curve: _Curve, *, spacing_m: float, closed: bool):
    """The fitted curve every spacing_m: points (M, 2) [m], s (M,) [m], heading (M,) [rad],
    curvature (M,) [1/m] and the grid's actual spacing [m]."""
    length = curve.length
    if not (np.isfinite(length) and length > 0.0):
        raise PathFitError("smoothing fit degenerated to a point")
    s, step = uniform_grid(length, spacing_m)
    u_at_s = np.interp(s, curve.arc, curve.u)
    xy = curve.spline(u_at_s)
    d1 = curve.d1(u_at_s)
    d2 = curve.d2(u_at_s)
    speed_s = np.hypot(d1[:, 0], d1[:, 1])
    if np.min(speed_s) <= 1e-6 * max(float(np.max(speed_s)), 1.0):
        raise PathFitError("smoothing fit has a cusp; the recording may double back on itself")
    curvature = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed_s ** 3
    heading = np.unwrap(np.arctan2(d1[:, 1], d1[:, 0]))
    points = xy
    if closed:
        # The loop's last sample would coincide with its first; end one spacing short so a car
        # at the start projects onto s = 0, not onto the end.
        points, s, heading, curvature = points[:-1], s[:-1], heading[:-1], curvature[:-1]
    return points, s, heading, curvature, step


def _fit_report(fixes: _CleanFixes, fit: _SplineFit, *, noise_m: float, auto: bool, closed: bool,
                estimated_noise_m: float, s_m: np.ndarray, curvature_1pm: np.ndarray, out_of_order_fixes: int,
                settings: FitSettings) -> FitReport:
    """What the fit did and how well it follows the fixes."""
    curve, s_fix, spacing_med, b = fit.curve, fit.s_fix, fit.step_median_m, fit.bandwidth_m
    residual = fit.miss_m
    gaps, largest_gap = _gaps(s_fix, spacing_med, settings, closed=closed, length_m=curve.length)
    order_fault = int(out_of_order_fixes) + int(np.sum(np.diff(s_fix) < -max(3.0 * estimated_noise_m,
                                                                              0.5 * spacing_med)))
    heading_noise, curvature_noise = _noise_left(estimated_noise_m, spacing_m=spacing_med, bandwidth_m=b,
                                                 settings=settings)
    peak = int(np.argmax(np.abs(curvature_1pm)))
    return FitReport(method="spline", noise_m=float(noise_m), closed=bool(closed), points=int(len(fixes.pts)),
                     residual_rms_m=float(np.sqrt(np.mean(residual ** 2))),
                     residual_max_m=float(np.max(residual)),
                     max_abs_curvature_1pm=float(np.max(np.abs(curvature_1pm))),
                     recorded_length_m=fixes.recorded_length_m, fitted_length_m=float(s_m[-1]),
                     noise_source=AUTO if auto else "stated", noise_estimated_m=float(fixes.estimated_noise_m),
                     bandwidth_m=float(b),
                     heading_noise_rad=heading_noise, curvature_noise_1pm=curvature_noise,
                     spacing_median_m=float(spacing_med), outliers=int(fixes.outliers + fit.far_outliers),
                     repeated_fixes=int(fixes.repeated), out_of_order_fixes=order_fault,
                     stationary_fixes=int(fixes.stationary), gaps=int(gaps), largest_gap_m=float(largest_gap),
                     max_curvature_s_m=float(s_m[peak]), row_s_m=s_fix, rows=np.asarray(fit.rows))


def _gaps(s_fix, spacing_med, settings, *, closed, length_m):
    s_sorted = np.sort(s_fix)
    steps = np.diff(s_sorted)
    if closed and len(s_sorted):
        steps = np.append(steps, length_m - s_sorted[-1] + s_sorted[0])
    limit = max(settings.gap_factor * spacing_med, 0.5)
    return int(np.sum(steps > limit)), float(np.max(steps, initial=0.0))


def _collapse_stationary(pts: np.ndarray, rows: np.ndarray, noise_m: float, heading):
    """A run of fixes at either end logged while the car stood (more within five noise sigmas
    of the median of the end's first five than moving at the median spacing would give) becomes one fix, their
    mean. Left in, a loop's seam or an open end gets a knot of noise. Returns the fixes, their
    rows, the recorded headings (or None) and how many fixes were merged."""
    tol = max(5.0 * noise_m, 0.05)
    spacing = float(np.median(chord_lengths_m(pts)))
    merged = 0
    for end in ("start", "end"):
        seq = pts if end == "start" else pts[::-1]
        anchor = np.median(seq[: min(5, len(seq))], axis=0)
        inside = np.hypot(*(seq - anchor).T) <= tol
        # The run ends where two fixes in a row are outside: one stray fix of the cloud (the
        # noise's tail) does not end it.
        leaving = np.flatnonzero(~inside[:-1] & ~inside[1:])
        run = int(leaving[0]) if leaving.size else len(seq)
        if run <= 3.0 * (tol / max(spacing, 1e-6) + 1.0) + 3.0 or len(pts) - run < MIN_FIT_POINTS:
            continue
        mean = seq[:run].mean(axis=0)
        if end == "start":
            pts, rows = np.vstack([mean, pts[run:]]), np.concatenate([rows[:1], rows[run:]])
            heading = None if heading is None else np.concatenate([heading[:1], heading[run:]])
        else:
            pts, rows = np.vstack([pts[:-run], mean]), np.concatenate([rows[:-run], rows[-1:]])
            heading = None if heading is None else np.concatenate([heading[:-run], heading[-1:]])
        merged += run - 1
    return pts, rows, heading, merged


def elevation_report(report: FitReport, z_m: np.ndarray, *, length_m: float, column: str | None = None,
                     settings: FitSettings = DEFAULT_SETTINGS) -> FitReport:
    """The report with the road's grade profile from recorded heights z_m (one per kept fix,
    at report.row_s_m): a smoothing spline of height against arc length, its noise estimated
    the same way as the positions' and its bandwidth the smallest that keeps the grade's
    noise std within settings.grade_noise. Knots every half bandwidth (0.5-5 m)."""
    from scipy.interpolate import make_smoothing_spline  # noqa: PLC0415

    s = np.asarray(report.row_s_m, dtype=float)
    z = np.asarray(z_m, dtype=float)
    order = np.argsort(s, kind="stable")
    s, z = s[order], z[order]
    noise = estimate_noise_m(np.stack([s, z], axis=1), settings=settings)
    su, zu, w = _merge_ties(s, z[:, None].repeat(2, axis=1), np.ones(len(s)), 1e-6 * max(length_m, 1.0))
    if len(su) < 5:
        raise PathFitError(f"height: need at least 5 fixes at distinct places, got {len(su)}")
    steps = np.diff(su)
    step = float(np.median(steps))
    # (A cubic smoothing spline, penalty order 2: the height profile has no turns to round off.)
    b = max((_C_NOISE[2][0] * noise * math.sqrt(step) / settings.grade_noise) ** (2.0 / 3.0),
            settings.min_bandwidth_m, 0.5 * step)
    spline = make_smoothing_spline(su, zu[:, 0], w=w, lam=b ** 4 / step)
    knot_step = min(max(0.5 * b, 0.5), 5.0)
    knots = np.linspace(0.0, length_m, max(int(math.ceil(length_m / knot_step)), 1) + 1)
    inside = np.clip(knots, su[0], su[-1])
    grade = spline.derivative(1)(inside)
    grade = np.where((knots < su[0]) | (knots > su[-1]), 0.0, grade)
    height = spline(inside)
    climb = float(np.sum(np.maximum(np.diff(height), 0.0)))
    return dataclasses.replace(report, total_climb_m=climb, max_grade=float(np.max(np.abs(grade))),
                               elevation_noise_m=float(noise), height_column=column,
                               grade_knots=tuple((float(a), float(g)) for a, g in zip(knots, grade)))


def min_turn_radius_m(*, wheelbase_m: float, steer_max_rad: float, rear_steer_max_rad: float | None = None) -> float:
    """Tightest kinematic turn radius at full lock: wheelbase / (tan front + tan rear), the
    rear wheels steering against the front (four-wheel steering) when rear_steer_max_rad is
    given. The radius of the point between the axles (where the path is followed)."""
    rear = 0.0 if rear_steer_max_rad is None else math.tan(rear_steer_max_rad)
    return wheelbase_m / (math.tan(steer_max_rad) + rear)


def check_drivable(path: Path, *, min_radius_m: float, what: str = "the car") -> None:
    """Refuse a fitted path a car cannot drive: curvature tighter than min_radius_m, or
    curvature dominated by noise (the noise the smoothing used is far below the recording's)."""
    fit = path.fit
    if fit is None or fit.method != "spline":
        return
    curvature = np.abs(path.curvature_1pm)
    peak = int(np.argmax(curvature))
    s_peak = float(path.s_m[peak])
    row = fit.row_at(s_peak)
    place = f"s {s_peak:.1f} m" + (f" (near recorded row {row})" if row is not None else "")
    if fit.curvature_noise_1pm > max(0.02, 0.25 * float(curvature[peak])):
        raise PathFitError(
            f"spline fit for {fit.noise_m:g} m noise: curvature dominated by noise (±{fit.curvature_noise_1pm:.3f} "
            f"1/m; the recording scatters by {fit.noise_estimated_m:.3f} m), max |κ| {curvature[peak]:.3f} 1/m at "
            f"{place}; state a larger noise_m or use noise_m: auto")
    if curvature[peak] * min_radius_m > 1.0:
        raise PathFitError(
            f"spline fit for {fit.noise_m:g} m noise ({fit.noise_source}): radius {1.0 / curvature[peak]:.2f} m at "
            f"{place} is tighter than {what} can turn (R {min_radius_m:.2f} m at full lock); check the "
            f"recording there (a jump, a doubled-back stretch) or state a larger noise_m")


def _recorded_heading_on_fit(recorded_xy: np.ndarray, recorded_heading: np.ndarray,
                             fitted_xy: np.ndarray) -> np.ndarray:
    """Recorded headings carried to the fitted points: each fitted point takes the heading of
    its closest recorded sample, in recording order (monotone), unwrapped."""
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(recorded_xy).query(fitted_xy)
    nearest = np.maximum.accumulate(nearest)
    return np.unwrap(recorded_heading[nearest])
