"""A recorded road refitted as a few lines, arcs and clothoids: free knots (issue 21,
`refine: knots`, the default).

Roads are built from lines, arcs and clothoids, so their curvature kappa(s) is piecewise linear
and continuous in the arc length with few corners. The smoothers (rcvsim.paths.path_fit's
spline, rcvsim.paths.curvature_fit's profile) round those corners over about a bandwidth: in an
R 10 m turn with 5 m clothoids sampled every 2 m that is a heading bias of ~0.027 rad, where the
noise allows 0.012 (docs/recorded_conditioning.md). Here kappa is piecewise linear between a
few knots whose places are free: the corners are unknowns, not smoothed.

* The start: the spline's curvature profile cut into linear pieces (Douglas-Peucker on kappa(s)
  to `TOLERANCE` spline curvature noise stds: a fine set, tens to a few hundred knots), the
  pieces' values a least-squares fit to that profile.
* The fit: Gauss-Newton on the knots' values and places and the shooting segments' start poses,
  with curvature_fit's integration, segments, ties, re-projection of every fix (an
  orthogonal-distance fit) and natural ends; curvature_fit's dense knots carry the free-knot
  profile (its value at each, a grid at most `GRID_STEP_M` apart, so a corner is rounded over
  one grid step only). The knots' places get no damping: the ties make their columns' diagonal
  ~1e7 times their data curvature, and a damping relative to it froze them.
* The prior: `SLOPE_SHARE` x the spline's own weight on the integral of kappa'^2, one residual a
  piece (dv / sqrt(dt)). Zero on lines and arcs, it makes a short clothoid dearer than a long one
  where the fixes cannot tell them apart (a 5 m gap in a turn, 1-2 fixes on a clothoid); without
  it the fit's heading error was often worse than the spline's there (tuning matrix 67 of 72 and
  held-out 62 against the spline's 69 and 68; 0.05-0.5 of the spline's weight tried, 0.1 kept).
* The knot count: backward elimination. After each round's fit, every knot's removal (its value
  on the line through its neighbours) is scored by its Wald statistic, the cost it would add
  g^2 / (a' H^-1 a) with H = J'J; the knots below 2 log(n) (a value and a place, in the fit's
  own noise) are dropped, no two neighbours in one round, until none is. The round of least
  BIC (n log(cost / n) + log(n) per parameter: the noise from the fit's own misses, as the
  estimated one runs low at 1.5-2 m spacing) is converged and kept.
* The fallback: the spline's fit stays where this one does not converge, or where its BIC is
  above the spline's (the spline's cost, its parameters `SPLINE_DOF_PER_BANDWIDTH` L / b).

What it gives (docs/recorded_conditioning.md, tools/conditioning_comparison.py): on the three
acceptance matrices of tests/test_recorded_loggers.py it holds as many recordings as the
spline or more (each matrix's count in that document), and over 8 noise draws each of seven shapes at four spacing/noise
pairs 200 of 224 against 143 (R 10 m hairpins and loops at 1.5-2 m: 56 of 64 against 9, with
every fault 37 against 11), which is why it is the default (issue 21, stop 37). Its known
weakness: where the fixes cannot tell a short arc between two clothoids from a peak, BIC picks
the peak (fewer knots; the true corners cost 10 parameters for 5 of cost there) and the peak
curvature comes out high (a chicane of R 24 m arcs 8 m long at 0.5 m / 5 cm: 0.052 1/m against
0.042, the spline 0.047; inside issue 21's 10 % + 0.01 1/m, tests/test_path_csv.py). Its cost,
once per loaded road: over the 216 recordings of the three matrices a median 3.6 times the
spline's time (90 % below 5.1, at most 9.9 times); the longest on dense, clean recordings
(5500 fixes at 0.1 m / 1 cm: 1.6 s against 0.19 s), where the start has many knots to remove.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from rcvsim.paths import curvature_fit as cf

# The dense grid carrying the profile: a corner is rounded over one step (a heading error of
# ~K h^2 / 8 beside it, K the change of slope of curvature: 3e-4 rad at h 0.5 m, K 0.01 1/m^2).
# A quarter bandwidth apart (as the curvature refinement's knots), at most 0.5 m: 0.5 m always
# held the same recordings of the matrices in 0.6-0.75 of the time, but the noisy oval of
# tests/test_knot_fit.py (1 m / 3 cm, b 1.25 m) came out 0.022 rad off instead of 0.011 (its
# first clothoid 3.2 m long instead of 6): the knots' places sit on a cost that is flat at
# this noise, and the grid moves them.
GRID_STEP_M = 0.5
GRID_STEP_PER_BANDWIDTH = 0.25
# Douglas-Peucker tolerance, in the spline's curvature noise stds: the first, fine, knot set
# (coarser starts, 2-24 stds, were tried as further candidates and did worse: held-out loop 5 of
# 12 against 9; the knots' places then start far from the corners).
TOLERANCE = 1.5
# The spline's effective number of parameters per bandwidth of road (the sum of its fixes'
# leverages over L / b, measured on 23 recordings of both matrices, 0.1-2 m, 1-10 cm: 0.33-0.36).
SPLINE_DOF_PER_BANDWIDTH = 0.34
# The prior on kappa'^2, in shares of the spline's own weight on it (b^6 / h per noise variance).
SLOPE_SHARE = 0.1
# Rounds of knot removal at most.
_MAX_ROUNDS = 40
# Knots closer than this share of the grid step are not allowed (the step is halved).
_MIN_GAP_STEPS = 0.5
# A knot moves at most this share of the gap to its neighbours in one step.
_MOVE_SHARE = 0.45
# Levenberg-Marquardt share on the knot places' own curvature: none while they are free (see
# the docstring), and a stiff one to hold them while the start's values and poses settle.
_PLACE_DAMPING = 0.0
_HELD_DAMPING = 1e8
# Gauss-Newton steps with the places free (they converge more slowly than the values): in
# each round of the knots' removal, and for the fit chosen.
ROUND_ITERATIONS = 5
MAX_ITERATIONS = 30
# The chosen fit has converged when a step gains less than this (in noise variances: a
# hundredth of one fix's); the relative 1e-5 of curvature_fit made the knots' places creep for
# 30 steps and the fit fall back to the spline (random seed 75 at 1 m / 5 cm).
GAIN_FLOOR = 0.01


@dataclasses.dataclass(frozen=True)
class FreeKnots:
    """Curvature piecewise linear between knots with free places, carried on the grid `grid_s`.

    Parameters: the knots' values (m), then the free places (an open road's knots but the
    first and the last at the model's ends; a loop's but the first, at its seam)."""

    grid_s: np.ndarray
    closed: bool
    lo: float
    hi: float
    min_gap: float
    place_damping: float
    slope_weight: float = 0.0

    def values(self, params: np.ndarray) -> int:
        """How many knot values params holds (the rest are the free places)."""
        return (len(params) + (2 if not self.closed else 1)) // 2

    def split(self, params: np.ndarray):
        """Places and values of every knot, a loop's first repeated one period on."""
        m = self.values(params)
        v, free = params[:m], params[m:]
        if self.closed:
            return np.concatenate([[self.lo], free, [self.hi]]), np.concatenate([v, v[:1]]), m
        return np.concatenate([[self.lo], free, [self.hi]]), v, m

    def _pieces(self, params: np.ndarray):
        t, v, m = self.split(params)
        i = np.clip(np.searchsorted(t, self.grid_s, side="right") - 1, 0, len(t) - 2)
        gap = t[i + 1] - t[i]
        w = (self.grid_s - t[i]) / gap
        return t, v, m, i, w, gap

    def kappa(self, params: np.ndarray) -> np.ndarray:
        _, v, _, i, w, _ = self._pieces(params)
        return (1.0 - w) * v[i] + w * v[i + 1]

    def chain(self, params: np.ndarray):
        """d(grid values)/d(parameters): a grid point between knots i and i+1 at share w has
        d/dv_i = 1 - w, d/dv_i+1 = w, d/dt_i = -(v_i+1 - v_i)(1 - w)/gap, d/dt_i+1 = -(...) w/gap."""
        import scipy.sparse as sparse  # noqa: PLC0415

        t, v, m, i, w, gap = self._pieces(params)
        n = len(self.grid_s)
        rows = np.arange(n)
        value_col = (lambda k: k % m) if self.closed else (lambda k: k)
        # A free place's column: knot k's (k = 1 .. its count), the fixed ends' none (-1).
        free = len(params) - m
        place_col = np.full(len(t), -1)
        place_col[1:1 + free] = m + np.arange(free)
        slope = (v[i + 1] - v[i]) / gap
        entries = [(rows, value_col(i), 1.0 - w), (rows, value_col(i + 1), w),
                   (rows, place_col[i], -slope * (1.0 - w)), (rows, place_col[i + 1], -slope * w)]
        r = np.concatenate([e[0] for e in entries])
        c = np.concatenate([e[1] for e in entries])
        x = np.concatenate([e[2] for e in entries])
        keep = c >= 0
        return sparse.csr_matrix((x[keep], (r[keep], c[keep])), shape=(n, len(params)))

    def moved(self, params: np.ndarray, delta: np.ndarray) -> np.ndarray | None:
        t, _, m = self.split(params)
        gaps = np.diff(t)
        room = _MOVE_SHARE * np.minimum(gaps[:-1], gaps[1:])
        step = np.clip(delta[m:], -room, room)
        out = np.concatenate([params[:m] + delta[:m], params[m:] + step])
        t_new, _, _ = self.split(out)
        if not np.all(np.diff(t_new) >= self.min_gap):
            return None
        return out

    def prior(self, params: np.ndarray):
        """slope_weight^2 x the integral of kappa'^2, as one residual a piece:
        w dv / sqrt(dt) (a piece from v_i to v_i+1 over dt); zero on lines and arcs, it
        prefers a longer clothoid to a shorter one where the fixes cannot tell (a gap)."""
        import scipy.sparse as sparse  # noqa: PLC0415

        if self.slope_weight <= 0.0:
            return None
        t, v, m = self.split(params)
        dt, dv = np.diff(t), np.diff(v)
        w = self.slope_weight
        res = w * dv / np.sqrt(dt)
        pieces = np.arange(len(dt))
        free = len(params) - m
        rows, cols, vals = [], [], []
        for j, d_v, d_t in ((pieces, -w / np.sqrt(dt), 0.5 * w * dv * dt ** -1.5),
                            (pieces + 1, w / np.sqrt(dt), -0.5 * w * dv * dt ** -1.5)):
            rows += [pieces]
            cols += [j % m if self.closed else j]
            vals += [d_v]
            placed = (j >= 1) & (j <= free)
            rows += [pieces[placed]]
            cols += [m + j[placed] - 1]
            vals += [d_t[placed]]
        jac = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                shape=(len(dt), len(params)))
        return res, jac

    def damping(self, params: np.ndarray) -> np.ndarray:
        m = self.values(params)
        return np.concatenate([np.zeros(m), np.full(len(params) - m, self.place_damping)])


def douglas_peucker(s: np.ndarray, k: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices of the corners of the polyline (s, k) kept to within tolerance of it in k,
    the first and the last included."""
    keep = {0, len(s) - 1}
    stack = [(0, len(s) - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        inner = np.arange(a + 1, b)
        chord = k[a] + (k[b] - k[a]) * (s[inner] - s[a]) / (s[b] - s[a])
        off = np.abs(k[inner] - chord)
        worst = int(np.argmax(off))
        if off[worst] > tolerance:
            c = int(inner[worst])
            keep.add(c)
            stack += [(a, c), (c, b)]
    return np.array(sorted(keep))


@dataclasses.dataclass(frozen=True)
class KnotFit:
    """The chosen free-knot fit: the curve (a curvature_fit.CurvatureFit), its knots' places
    [m, model arc length] and values [1/m], its fixes' cost and BIC, and every elimination
    round's (parameters, cost, BIC)."""

    fit: cf.CurvatureFit
    knots_s_m: np.ndarray
    knots_kappa_1pm: np.ndarray
    cost: float
    bic: float
    rounds: tuple


def refine_knots(*, pts: np.ndarray, s_fix_m: np.ndarray, weights: np.ndarray, length_m: float, closed: bool,
                 initial, noise_m: float, spacing_median_m: float, bandwidth_m: float, curvature_noise_1pm: float,
                 spline_cost: float) -> KnotFit | None:
    """The free-knot fit of the fixes pts (K, 2) from the spline's curve (as
    curvature_fit.refine_curvature takes it); curvature_noise_1pm: the spline's curvature
    noise std (the unit of the segmentation's tolerance); spline_cost: the spline's fixes'
    cost (as `curvature_fit.data_cost`). None when the fit did not converge or its BIC is
    above the spline's (its effective parameters `SPLINE_DOF_PER_BANDWIDTH` L / b)."""
    b = float(bandwidth_m)
    step = min(max(GRID_STEP_PER_BANDWIDTH * b, 0.05), GRID_STEP_M)
    margin = 0.0 if closed else 2.0 * max(spacing_median_m, step)
    lo, hi = -margin, length_m + margin
    layout = cf._layout(s_lo=lo, s_hi=hi, closed=closed, knot_step_m=step)
    dense, turns = cf._initial_state(layout, initial, length_m=length_m, closed=closed)
    pts = np.asarray(pts, dtype=float)
    problem = cf._Problem(layout, pts, np.asarray(weights, dtype=float), noise_m, 0.0, turns, lo, hi)
    grid = layout.s0 + layout.knot_step * np.arange(layout.knots)
    # First the values and poses with the places held (a stiff damping: the start's poses do
    # not fit its profile yet), then everything.
    held = FreeKnots(grid, closed, lo, hi, _MIN_GAP_STEPS * layout.knot_step, _HELD_DAMPING,
                     _slope_weight(noise_m=noise_m, spacing_median_m=spacing_median_m, bandwidth_m=b))
    profile = dataclasses.replace(held, place_damping=_PLACE_DAMPING)
    corners = _corners(grid, dense.kappa, TOLERANCE * curvature_noise_1pm, closed=closed, hi=hi)
    params = _params(profile, grid, dense.kappa, np.array(corners), closed=closed)
    state = cf._State(profile.kappa(params), dense.theta0.copy(), dense.p0.copy(), params)
    state, s, _, _ = cf.gauss_newton(problem, state, np.asarray(s_fix_m, dtype=float).copy(), profile=held,
                                     max_iterations=ROUND_ITERATIONS)
    best, history = _backward(problem, state, s, profile)
    spline_bic = _bic(spline_cost, SPLINE_DOF_PER_BANDWIDTH * length_m / b, len(pts))
    if best is None or best[0] > spline_bic:
        return None
    bic, cost, state, s, iterations = best
    t, v, _ = profile.split(state.params)
    fit = cf.finished_fit(problem, state, s, length_m=length_m, bandwidth_m=b, iterations=iterations)
    return KnotFit(fit, t, v, cost, bic, tuple(history))


def _backward(problem, state, s, profile: FreeKnots):
    """Backward elimination: fit, drop the knots not worth their BIC (Wald), refit, until
    none is; each round's fit is cut short at ROUND_ITERATIONS (the next round moves the
    knots again) and the one of least BIC is then converged. Returns (bic, cost, state, s,
    iterations) or None when it does not converge, and every round's (parameters, cost, BIC)."""
    fixes = len(problem.pts)
    best, history = None, []
    for _ in range(_MAX_ROUNDS):
        state, s, _, _ = cf.gauss_newton(problem, state, s, profile=profile, max_iterations=ROUND_ITERATIONS)
        cost = cf.data_cost(problem, state, s)
        bic = _bic(cost, len(state.params), fixes)
        history.append((len(state.params), cost, bic))
        if best is None or bic < best[0]:
            best = (bic, state, s)
        # A knot (a value and a place) is worth 2 log n in BIC, in the fit's own noise.
        sigma2 = cost / max(fixes - len(state.params), 1.0)
        drop = _removable(problem, state, s, profile, threshold=2.0 * math.log(fixes) * sigma2)
        if not drop.size:
            break
        state = _without(state, drop, profile)
    state, s, iterations, converged = cf.gauss_newton(problem, best[1], best[2], profile=profile,
                                                      max_iterations=MAX_ITERATIONS, gain_floor=GAIN_FLOOR)
    if not converged:
        return None, history
    cost = cf.data_cost(problem, state, s)
    return (_bic(cost, len(state.params), fixes), cost, state, s, iterations), history


def _slope_weight(*, noise_m: float, spacing_median_m: float, bandwidth_m: float) -> float:
    """sqrt of SLOPE_SHARE x the spline's own weight on the integral of kappa'^2 (its penalty
    on the third derivative, b^6 / h, in the fixes' noise sigmas)."""
    return math.sqrt(SLOPE_SHARE * bandwidth_m ** 6 / spacing_median_m) / noise_m


def _bic(cost: float, params: int, fixes: int) -> float:
    """Schwarz's criterion with the noise unknown (its estimate from the fit's own misses):
    an estimate that is low (sparse fixes: 5 cm for 7) would otherwise buy knots."""
    return fixes * math.log(max(cost, 1e-300) / fixes) + params * math.log(fixes)


def _removable(problem, state, s, profile: FreeKnots, *, threshold: float) -> np.ndarray:
    """Knots whose removal (its value on the line through its neighbours) would raise the
    cost by less than threshold, by the Wald statistic g^2 / (a' H^-1 a) of that constraint
    (g its miss, a its gradient, H = J'J): the least first, no two neighbours in one round."""
    from scipy.sparse.linalg import splu  # noqa: PLC0415

    shot = cf._shoot(problem.layout, state, with_jacobian=True)
    normal = cf.normal_matrix(cf.profile_jacobian(problem, state, shot, s, profile=profile))
    t, v, m = profile.split(state.params)
    inner = np.arange(1, m) if profile.closed else np.arange(1, m - 1)
    if not inner.size:
        return inner
    grad = np.zeros((normal.shape[0], len(inner)))
    g = np.zeros(len(inner))
    free = len(state.params) - m
    for col, k in enumerate(inner):
        span = t[k + 1] - t[k - 1]
        alpha = (t[k] - t[k - 1]) / span
        g[col] = v[k] - (1.0 - alpha) * v[k - 1] - alpha * v[k + 1]
        for j, d in ((k - 1, -(1.0 - alpha)), (k, 1.0), (k + 1, -alpha)):
            grad[j % m, col] += d
        # dg/dt_j = -(v_k+1 - v_k-1) d alpha / dt_j, for the free places among the three.
        for j, d_alpha in ((k - 1, (alpha - 1.0) / span), (k, 1.0 / span), (k + 1, -alpha / span)):
            if 1 <= j <= free:
                grad[m + j - 1, col] += -(v[k + 1] - v[k - 1]) * d_alpha
    wald = g ** 2 / np.maximum(np.einsum("ij,ij->j", grad, splu(normal).solve(grad)), 1e-300)
    order = np.argsort(wald)
    taken: list[int] = []
    for col in order:
        if wald[col] >= threshold:
            break
        if all(abs(int(inner[col]) - k) > 1 for k in taken):
            taken.append(int(inner[col]))
    return np.array(sorted(taken), dtype=int)


def _without(state, drop: np.ndarray, profile: FreeKnots):
    """The state with the knots drop removed (their values and places)."""
    _, _, m = profile.split(state.params)
    values = np.delete(state.params[:m], drop)
    places = np.delete(state.params[m:], drop - 1)
    params = np.concatenate([values, places])
    return cf._State(profile.kappa(params), state.theta0, state.p0, params)


def _corners(grid: np.ndarray, kappa: np.ndarray, tolerance: float, *, closed: bool, hi: float) -> tuple:
    """Grid indices of the segmentation's knots (a loop's profile closed at its seam)."""
    if closed:
        s = np.concatenate([grid, [hi]])
        k = np.concatenate([kappa, kappa[:1]])
        return tuple(int(i) for i in douglas_peucker(s, k, tolerance)[:-1])
    return tuple(int(i) for i in douglas_peucker(grid, kappa, tolerance))


def _params(profile: FreeKnots, grid: np.ndarray, kappa: np.ndarray, corners: np.ndarray, *,
            closed: bool) -> np.ndarray:
    """The free-knot parameters at the segmentation: the values of the least-squares fit of
    the pieces to kappa at the grid, then the free places."""
    places = grid[corners]
    free = places[1:] if closed else places[1:-1]
    from scipy.sparse.linalg import spsolve  # noqa: PLC0415

    m = len(corners)
    start = np.concatenate([kappa[corners], free])
    chain = profile.chain(start)[:, :m].tocsc()
    # The normal equations of the hat functions (banded: each grid point has two; a dense
    # least-squares solve took 0.6 s for 186 knots on a 3300-point grid).
    values = spsolve((chain.T @ chain).tocsc(), chain.T @ kappa)
    return np.concatenate([np.atleast_1d(values), free])
