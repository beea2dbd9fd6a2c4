"""Conditioning of recorded paths: a smoothing-spline fit with a stated position noise.

A GNSS recording carries its noise into anything differentiated from it: chord headings of
points 0.1 m apart with 2.5 cm noise swing by ~0.3 rad, curvature by ~0.1 1/m, and the polyline
is a few per cent longer than the road. The fit here is FITPACK's parametric smoothing spline
(scipy.interpolate.splprep) with weights 1/noise and the smoothing factor at the expected sum
of squared residuals (two coordinates per point), so it removes what the stated noise explains
and keeps the shape; heading, curvature and arc length are then taken from the fitted curve
analytically, not from differences of points.

The spline is quintic, so its curvature (a second derivative) is smooth, not piecewise linear.
The parameter is the chord length of a lightly averaged copy of the points: it only orders the
points along the curve; the arc length of the fit is computed afterwards.

Closed loops (the last point back at the first) are fitted as periodic splines, so heading and
curvature are continuous across the seam.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from rcvsim.path import Path, PathError, check_point_budget, chord_lengths_m, dedupe_points, uniform_grid

SPLINE_DEGREE = 5
# FITPACK allocates knots and work arrays per point; beyond this many points the recording is
# first averaged in consecutive groups (which also lowers the noise by sqrt(group size)).
MAX_FIT_POINTS = 20_000
# Points per output spacing at which the fitted curve is integrated for its arc length.
_ARC_LENGTH_OVERSAMPLING = 8
_ARC_LENGTH_SAMPLES_MAX = 1_000_000
_PARAMETER_AVERAGING = 5


class PathFitError(ValueError):
    """A recorded path cannot be fitted; the message names the problem."""


@dataclasses.dataclass(frozen=True)
class FitReport:
    """How a recorded path was conditioned and how far the fit lies from the recording.

    residual_*: distance from each recorded point to the fitted curve's point at its parameter
    (an upper bound on the distance to the curve).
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

    def as_metrics(self) -> dict:
        return {"path_conditioning": self.method, "path_noise_m": self.noise_m,
                "path_closed": self.closed, "path_fit_residual_rms_m": self.residual_rms_m,
                "path_fit_residual_max_m": self.residual_max_m,
                "path_max_abs_curvature_1pm": self.max_abs_curvature_1pm,
                "path_recorded_length_m": self.recorded_length_m,
                "path_length_m": self.fitted_length_m}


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
    # Keep the recorded end points: the path starts where the recording starts.
    averaged[0], averaged[-1] = points_xy[0], points_xy[-1]
    return averaged


def _ordering_parameter(points_xy: np.ndarray, *, closed: bool) -> np.ndarray:
    """Chord length of a moving average of the points, scaled to [0, 1]."""
    k = min(_PARAMETER_AVERAGING, len(points_xy))
    if closed:
        padded = np.vstack([points_xy[-(k // 2) - 1:-1], points_xy, points_xy[1:k // 2 + 1]]) \
            if k > 1 else points_xy
        kernel = np.ones(k) / k
        smooth = np.stack([np.convolve(padded[:, i], kernel, mode="valid") for i in (0, 1)], axis=1)
        smooth = smooth[: len(points_xy)]
    else:
        kernel = np.ones(k) / k
        smooth = np.stack([np.convolve(points_xy[:, i], kernel, mode="same") /
                           np.convolve(np.ones(len(points_xy)), kernel, mode="same") for i in (0, 1)], axis=1)
    chord = chord_lengths_m(smooth)
    # Averaging can collapse neighbours; a strictly increasing parameter needs positive steps.
    chord = np.maximum(chord, 1e-6 * max(float(np.mean(chord)), 1e-9))
    u = np.concatenate([[0.0], np.cumsum(chord)])
    return u / u[-1]


def fit_recorded_path(points_xy: np.ndarray, *, spacing_m: float, noise_m: float,
                      closed: bool | None = None, heading_rad: np.ndarray | None = None
                      ) -> tuple[Path, FitReport]:
    """Fit a smoothing spline to (N, 2) recorded points and sample it every spacing_m.

    noise_m: standard deviation of the recording's position noise per coordinate [m] (> 0).
    closed: None detects a loop (last point within `closure_tolerance_m` of the first).
    heading_rad: optional (N,) recorded headings; when given they replace the fitted curve's
    tangent as the path heading (interpolated at each output point's recorded neighbours),
    while positions, arc length and curvature still come from the fit.
    Returns the resampled Path (arc length of the fitted curve) and the FitReport.
    """
    pts = np.asarray(points_xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise PathFitError(f"points_xy: expected shape (N, 2), got {pts.shape}")
    if not (isinstance(noise_m, (int, float)) and noise_m > 0.0 and np.isfinite(noise_m)):
        raise PathFitError(f"noise_m: must be a positive number, got {noise_m!r}")
    keep = dedupe_points(pts) if len(pts) >= 2 else np.arange(len(pts))
    pts = pts[keep]
    recorded_heading = None if heading_rad is None else np.unwrap(np.asarray(heading_rad, float)[keep])
    recorded_length = float(np.sum(chord_lengths_m(pts)))
    try:
        check_point_budget(length_m=recorded_length, spacing_m=spacing_m)
    except PathError as exc:
        raise PathFitError(str(exc)) from None
    if len(pts) < SPLINE_DEGREE + 2:
        raise PathFitError(f"need at least {SPLINE_DEGREE + 2} distinct points for the smoothing fit, "
                           f"got {len(pts)} (use conditioning: thesis for very short recordings)")
    if closed is None:
        closed = is_closed_loop(pts, tolerance_m=closure_tolerance_m(pts, noise_m=noise_m))
    noise = float(noise_m)
    fit_pts = pts
    if len(fit_pts) > MAX_FIT_POINTS:
        group = int(np.ceil(len(fit_pts) / MAX_FIT_POINTS))
        fit_pts = _group_average(fit_pts, group)
        noise = noise / np.sqrt(group)
    if closed:
        # A recording that ends where it started repeats its first point (plus noise): drop the
        # samples closer to the start than half a step, or the seam gets a kink. A periodic fit
        # then ignores its last point and closes the curve onto the first.
        half_step = 0.5 * float(np.median(chord_lengths_m(fit_pts)))
        end = len(fit_pts)
        while end > SPLINE_DEGREE + 2 and np.hypot(*(fit_pts[end - 1] - fit_pts[0])) < half_step:
            end -= 1
        fit_pts = np.vstack([fit_pts[:end], fit_pts[:1]])
    # scipy.interpolate costs ~75 ms to import: only recorded paths need it.
    from scipy.interpolate import splev, splprep  # noqa: PLC0415

    u = _ordering_parameter(fit_pts, closed=closed)
    m = len(fit_pts)
    weights = np.full(m, 1.0 / noise)
    try:
        tck, _ = splprep([fit_pts[:, 0], fit_pts[:, 1]], u=u, w=weights, k=SPLINE_DEGREE,
                         s=2.0 * m, per=1 if closed else 0, quiet=1)
    except (ValueError, TypeError) as exc:
        raise PathFitError(f"smoothing fit failed ({exc})") from None

    n_out = int(np.ceil(recorded_length / spacing_m))
    # The integrand |r'(u)| is smooth: a few samples per output point are plenty, and a long
    # path (up to the point budget) needs no more than one.
    dense = max(min(n_out * _ARC_LENGTH_OVERSAMPLING, n_out + _ARC_LENGTH_SAMPLES_MAX), 64)
    dense_u = np.linspace(0.0, 1.0, dense + 1)
    dx, dy = splev(dense_u, tck, der=1)
    speed = np.hypot(dx, dy)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(dense_u))])
    length = float(arc[-1])
    if not (np.isfinite(length) and length > 0.0):
        raise PathFitError("smoothing fit degenerated to a point")
    s, step = uniform_grid(length, spacing_m)
    u_at_s = np.interp(s, arc, dense_u)
    x, y = splev(u_at_s, tck)
    d1x, d1y = splev(u_at_s, tck, der=1)
    d2x, d2y = splev(u_at_s, tck, der=2)
    speed_s = np.hypot(d1x, d1y)
    if np.min(speed_s) <= 1e-9 * max(float(np.max(speed_s)), 1.0):
        raise PathFitError("smoothing fit has a cusp; the recording may double back on itself")
    curvature = (d1x * d2y - d1y * d2x) / speed_s ** 3
    heading = np.unwrap(np.arctan2(d1y, d1x))
    points = np.stack([x, y], axis=1)
    if closed:
        # The loop's last sample would coincide with its first; end one spacing short so a car
        # at the start projects onto s = 0, not onto the end.
        points, s, heading, curvature = points[:-1], s[:-1], heading[:-1], curvature[:-1]
    if recorded_heading is not None:
        heading = _recorded_heading_on_fit(pts, recorded_heading, points)
    fx, fy = splev(u, tck)
    residual = np.hypot(fx - fit_pts[:, 0], fy - fit_pts[:, 1])
    if closed:
        residual = residual[:-1]     # the closing copy of the first point
    report = FitReport(method="spline", noise_m=float(noise_m), closed=bool(closed), points=int(len(pts)),
                       residual_rms_m=float(np.sqrt(np.mean(residual ** 2))),
                       residual_max_m=float(np.max(residual)),
                       max_abs_curvature_1pm=float(np.max(np.abs(curvature))),
                       recorded_length_m=recorded_length, fitted_length_m=float(s[-1]))
    try:
        path = Path(points_xy=points, s_m=s, heading_rad=heading, curvature_1pm=curvature, spacing_m=step,
                    fit=report)
    except PathError as exc:
        raise PathFitError(str(exc)) from None
    return path, report


def _recorded_heading_on_fit(recorded_xy: np.ndarray, recorded_heading: np.ndarray,
                             fitted_xy: np.ndarray) -> np.ndarray:
    """Recorded headings carried to the fitted points: each fitted point takes the heading of
    its closest recorded sample, in recording order (monotone), unwrapped."""
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(recorded_xy).query(fitted_xy)
    nearest = np.maximum.accumulate(nearest)
    return np.unwrap(recorded_heading[nearest])
