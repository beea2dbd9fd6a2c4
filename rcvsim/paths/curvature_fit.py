"""A recorded road refined as a curvature profile against arc length (issue 21).

Roads are built from lines, arcs and clothoids: their curvature kappa(s) is piecewise linear
in the arc length s. The spline fit (rcvsim.paths.path_fit) smooths x(u) and y(u) instead, and
rounds the corners of that profile where a clothoid meets an arc (a heading bias of ~0.03 rad
at 2 m spacing in an R 10 m turn with 5 m clothoids, well above the noise's share). This stage
starts from the spline fit and fits the road itself:

    theta(s) = theta0 + integral of kappa,   P(s) = P0 + integral of (cos theta, sin theta) ds,

kappa piecewise linear on knots `knot_step` apart, to the fixes' distances across the curve
(each fix's arc length re-projected onto the curve at every Gauss-Newton step, so the fit is an
orthogonal-distance one and jitter or gaps along the track do not count), plus lambda * the
integral of kappa''^2 (the second differences of the knot values): lines, arcs and clothoids
cost nothing, only the corners of the profile do. Linearised about a straight road the normal
offset y has y'' = kappa, so the smoother is one of penalty order 4 in position, bandwidth
b = (lambda h)^(1/8) (h the median fix step); b is the spline's own (from the estimated noise,
bounding heading and curvature noise and the pull in tight turns): its noise constants
(C_NOISE) are the spline's within 10 %. A bandwidth from the noise bounds alone rounded the
tight turns more (docs/recorded_conditioning.md). The corners are still rounded over about a
bandwidth (the heading bias beside a clothoid's end grows as K b^2, K the change in the slope
of curvature, as for the spline), which is why this stage is opt-in.

The knot values are the unknowns of a profile (`KnotValues`); rcvsim.paths.knot_fit gives them
as few free knots instead (its own parameters, their Jacobian and prior) and reuses this
module's integration, shooting, projection and Gauss-Newton (`gauss_newton`).

The integral is shot in segments of `SEGMENT_KNOTS` knots (each with its own start pose, tied to
the previous segment's end by stiff residuals): every fix then depends on its own segment's
knots only, the Jacobian is sparse and the normal equations are solved by a sparse LU. A
closed loop's profile is periodic and its last segment ends at the first one's start pose,
turned by the loop's whole turns.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from rcvsim.paths.path import uniform_grid

# Knots a quarter bandwidth apart (as the spline's): finer changes nothing the prior lets through.
KNOT_STEP_PER_BANDWIDTH = 0.25
# Knots per shooting segment: a fix's Jacobian row has this many + 4 entries.
SEGMENT_KNOTS = 16
# Integration cells per knot interval (the heading is exact, positions by the midpoint rule:
# ~h^3 kappa^2 / 24 per cell, below 1e-5 m at 0.5 m cells and kappa 0.1 1/m).
_CELLS_PER_KNOT = 4
# Noise of the fit's heading and curvature per unit noise, std theta = C1 sigma sqrt(h) b^-1.5
# and std kappa = C2 sigma sqrt(h) b^-2.5 (b = (lambda h)^(1/8)): measured on white noise
# about straight roads, h 0.1-2 m, b 1-6 m.
C_NOISE = (0.30, 0.22)
# Stiffness of the ties between segments, in noise sigmas per metre of mismatch (times 1e3):
# the mismatch left is ~1e-6 of the noise.
_TIE_WEIGHT = 1e3
MAX_ITERATIONS = 12
# Gauss-Newton stops when a step lowers the cost (~ the number of fixes) by less than this share.
GAIN_TOLERANCE = 1e-5


@dataclasses.dataclass(frozen=True)
class _Layout:
    """Knots, segments and the constant local matrices of one segment."""

    closed: bool
    s0: float           # arc length of the first knot
    knot_step: float
    knots: int          # number of distinct knot values
    segments: int
    cell: float
    local_kappa: np.ndarray      # (G+1, M+1) kappa at the segment's grid points per knot value
    local_theta: np.ndarray      # (G+1, M+1) theta - theta_j at the grid points
    local_theta_mid: np.ndarray  # (G, M+1) theta - theta_j at the cell midpoints

    @property
    def cells(self) -> int:
        return SEGMENT_KNOTS * _CELLS_PER_KNOT

    def knot_index(self) -> np.ndarray:
        """(segments, M+1) global knot of each segment's local knot."""
        idx = np.arange(self.segments)[:, None] * SEGMENT_KNOTS + np.arange(SEGMENT_KNOTS + 1)[None, :]
        return idx % self.knots if self.closed else idx


def _layout(*, s_lo: float, s_hi: float, closed: bool, knot_step_m: float) -> _Layout:
    span = s_hi - s_lo
    segments = max(int(math.ceil(span / (SEGMENT_KNOTS * knot_step_m))), 1)
    step = span / (segments * SEGMENT_KNOTS)
    knots = segments * SEGMENT_KNOTS + (0 if closed else 1)
    cells = SEGMENT_KNOTS * _CELLS_PER_KNOT
    cell = step / _CELLS_PER_KNOT
    g = np.arange(cells + 1)
    q, r = np.minimum(g // _CELLS_PER_KNOT, SEGMENT_KNOTS - 1), g - np.minimum(g // _CELLS_PER_KNOT,
                                                                              SEGMENT_KNOTS - 1) * _CELLS_PER_KNOT
    basis = np.zeros((cells + 1, SEGMENT_KNOTS + 1))
    basis[g, q] = 1.0 - r / _CELLS_PER_KNOT
    basis[g, q + 1] += r / _CELLS_PER_KNOT
    # Exact integrals of the linear kappa over each cell and over its first half.
    theta = np.vstack([np.zeros((1, SEGMENT_KNOTS + 1)), np.cumsum(0.5 * cell * (basis[:-1] + basis[1:]), axis=0)])
    theta_mid = theta[:-1] + cell * (3.0 * basis[:-1] + basis[1:]) / 8.0
    return _Layout(closed, s_lo, step, knots, segments, cell, basis, theta, theta_mid)


@dataclasses.dataclass
class _State:
    kappa: np.ndarray    # (knots,)
    theta0: np.ndarray   # (segments,)
    p0: np.ndarray       # (segments, 2)
    params: np.ndarray   # the profile's parameters (`KnotValues`: kappa itself)


class KnotValues:
    """The profile's parameters are the knot values themselves (this module's smoother);
    rcvsim.paths.knot_fit parametrises them by a few free knots instead. A profile gives the
    knot values of its parameters, d(knot values)/d(parameters) (None: the identity), the
    parameters moved by a step (None: the step leaves the profile's domain), the share of
    each parameter's own curvature added to the normal equations (Levenberg-Marquardt) and
    a prior of its own."""

    def kappa(self, params: np.ndarray) -> np.ndarray:
        return params

    def chain(self, params: np.ndarray):
        return None

    def moved(self, params: np.ndarray, delta: np.ndarray) -> np.ndarray | None:
        return params + delta

    def damping(self, params: np.ndarray) -> np.ndarray | None:
        return None

    def prior(self, params: np.ndarray):
        """The profile's own prior as (residuals, their sparse Jacobian), or None (this
        module's prior on kappa'' is in `_residuals`, as lambda is the problem's)."""
        return None


_KNOT_VALUES = KnotValues()


@dataclasses.dataclass(frozen=True)
class _Shot:
    """The state integrated over every segment: grid theta, kappa, points and d(points)/d(knots)."""

    theta: np.ndarray    # (S, G+1)
    kappa: np.ndarray    # (S, G+1)
    points: np.ndarray   # (S, G+1, 2)
    dpoints: np.ndarray | None  # (S, G+1, 2, M+1)


def _shoot(layout: _Layout, state: _State, *, with_jacobian: bool) -> _Shot:
    c = state.kappa[layout.knot_index()]                           # (S, M+1)
    theta = state.theta0[:, None] + c @ layout.local_theta.T
    theta_mid = state.theta0[:, None] + c @ layout.local_theta_mid.T
    kappa = c @ layout.local_kappa.T
    step = layout.cell * np.stack([np.cos(theta_mid), np.sin(theta_mid)], axis=-1)   # (S, G, 2)
    points = state.p0[:, None, :] + np.concatenate([np.zeros((layout.segments, 1, 2)), np.cumsum(step, axis=1)],
                                                   axis=1)
    dpoints = None
    if with_jacobian:
        # d(cell step)/dc = cell * (-sin, cos)(theta_mid) * d theta_mid / dc.
        perp = np.stack([-step[..., 1], step[..., 0]], axis=-1)                        # (S, G, 2)
        dstep = perp[..., None] * layout.local_theta_mid[None, :, None, :]            # (S, G, 2, M+1)
        dpoints = np.concatenate([np.zeros((layout.segments, 1, 2, SEGMENT_KNOTS + 1)),
                                  np.cumsum(dstep, axis=1)], axis=1)
    return _Shot(theta, kappa, points, dpoints)


@dataclasses.dataclass(frozen=True)
class _Place:
    seg: np.ndarray
    cell: np.ndarray
    d: np.ndarray


def _place(layout: _Layout, s: np.ndarray) -> _Place:
    rel = (s - layout.s0) / layout.cell
    total = layout.segments * layout.cells
    if layout.closed:
        rel = np.mod(rel, total)
    rel = np.clip(rel, 0.0, total)
    idx = np.minimum(np.floor(rel).astype(int), total - 1)
    return _Place(idx // layout.cells, idx % layout.cells, (rel - idx) * layout.cell)


def _evaluate(layout: _Layout, shot: _Shot, place: _Place):
    """theta, kappa, points and theta at half the way from the cell start, at places."""
    j, c, d = place.seg, place.cell, place.d
    k0, k1 = shot.kappa[j, c], shot.kappa[j, c + 1]
    slope = (k1 - k0) / layout.cell
    theta = shot.theta[j, c] + d * k0 + 0.5 * d * d * slope
    half = shot.theta[j, c] + 0.5 * d * k0 + 0.125 * d * d * slope
    points = shot.points[j, c] + d[:, None] * np.stack([np.cos(half), np.sin(half)], axis=1)
    return theta, k0 + d * slope, points, half


def _project(layout: _Layout, shot: _Shot, pts: np.ndarray, s: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Foot points of pts on the curve by Newton steps in s from s."""
    for _ in range(3):
        theta, kappa, p, _ = _evaluate(layout, shot, _place(layout, s))
        diff = pts - p
        along = diff[:, 0] * np.cos(theta) + diff[:, 1] * np.sin(theta)
        across = -diff[:, 0] * np.sin(theta) + diff[:, 1] * np.cos(theta)
        step = along / np.maximum(1.0 - kappa * across, 0.2)
        s = s + np.clip(step, -layout.knot_step * 4.0, layout.knot_step * 4.0)
        s = np.mod(s - lo, hi - lo) + lo if layout.closed else np.clip(s, lo, hi)
    return s


@dataclasses.dataclass(frozen=True)
class _Problem:
    """The fixes and the prior: pts (K, 2), coverage weights (K,), the noise [m], lambda, the
    loop's whole turns and the model's arc-length range [lo, hi]."""

    layout: _Layout
    pts: np.ndarray
    weights: np.ndarray
    noise_m: float
    lam: float
    turns: int
    lo: float
    hi: float

    @property
    def tie_position(self) -> float:
        return _TIE_WEIGHT / self.noise_m

    @property
    def tie_heading(self) -> float:
        return self.tie_position * SEGMENT_KNOTS * self.layout.knot_step

    @property
    def tie_curvature(self) -> float:
        return self.tie_position * (SEGMENT_KNOTS * self.layout.knot_step) ** 2

    @property
    def prior(self) -> float:
        return math.sqrt(self.lam / self.layout.knot_step ** 3) / self.noise_m


def _tied(layout: _Layout):
    """Segments whose end is tied to the next one's start, and that next one."""
    ends = np.arange(layout.segments if layout.closed else layout.segments - 1)
    return ends, (ends + 1) % layout.segments


def _prior_knots(layout: _Layout) -> np.ndarray:
    kn = layout.knots
    return np.arange(kn) if layout.closed else np.arange(1, kn - 1)


def _end_weights(layout: _Layout, s: np.ndarray):
    """An open road's first and last foot: the knot before each and the share of the next."""
    at = (np.array([np.min(s), np.max(s)]) - layout.s0) / layout.knot_step
    k0 = np.clip(np.floor(at).astype(int), 0, layout.knots - 2)
    return k0, at - k0


def _residuals(problem: _Problem, state: _State, shot: _Shot, s: np.ndarray) -> np.ndarray:
    """The fixes' distances across the curve (in noise sigmas, by coverage), the ties between
    segments, an open road's natural ends and the prior on kappa''."""
    layout = problem.layout
    theta, _, p, _ = _evaluate(layout, shot, _place(layout, s))
    across = -np.sin(theta) * (problem.pts[:, 0] - p[:, 0]) + np.cos(theta) * (problem.pts[:, 1] - p[:, 1])
    res = [np.sqrt(problem.weights) / problem.noise_m * across]
    ends, nxt = _tied(layout)
    g = layout.cells
    wrap = np.where(ends == layout.segments - 1, 2.0 * math.pi * problem.turns, 0.0) if layout.closed else 0.0
    res += [problem.tie_heading * (shot.theta[ends, g] - state.theta0[nxt] - wrap),
            problem.tie_position * (shot.points[ends, g, 0] - state.p0[nxt, 0]),
            problem.tie_position * (shot.points[ends, g, 1] - state.p0[nxt, 1])]
    if not layout.closed:
        # Natural ends, as the spline's: the road is straight at its first and last fix (the
        # prior alone leaves the end's curvature and its slope free: a cubic's variance).
        k0, frac = _end_weights(layout, s)
        res.append(problem.tie_curvature * ((1.0 - frac) * state.kappa[k0] + frac * state.kappa[k0 + 1]))
    kn, k = layout.knots, _prior_knots(layout)
    res.append(problem.prior * (state.kappa[(k - 1) % kn] - 2.0 * state.kappa[k] + state.kappa[(k + 1) % kn]))
    return np.concatenate(res)


def _jacobian(problem: _Problem, state: _State, shot: _Shot, s: np.ndarray):
    """Sparse Jacobian of `_residuals`: columns the knot values, then (theta, x, y) of each
    segment's start. At a foot the distance's change along the curve is zero, so only the
    curve's move across counts (an orthogonal-distance fit)."""
    import scipy.sparse as sparse  # noqa: PLC0415

    layout = problem.layout
    place = _place(layout, s)
    theta, _, p, half = _evaluate(layout, shot, place)
    nrm = np.stack([-np.sin(theta), np.cos(theta)], axis=1)
    tan = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    scale = np.sqrt(problem.weights) / problem.noise_m
    j, c, d = place.seg, place.cell, place.d
    m1, kn, n = SEGMENT_KNOTS + 1, layout.knots, len(s)
    # d theta(half way into the cell)/d knots, exact for the linear kappa of the cell.
    basis0, basis1 = layout.local_kappa[c], layout.local_kappa[c + 1]
    d_half = (layout.local_theta[c] + (0.5 * d)[:, None] * basis0
              + (0.125 * d * d / layout.cell)[:, None] * (basis1 - basis0))
    dk = np.einsum("ni,nik->nk", nrm, shot.dpoints[j, c]) + (d * np.cos(theta - half))[:, None] * d_half
    knots = layout.knot_index()
    rows = [np.repeat(np.arange(n), m1), np.repeat(np.arange(n), 3)]
    cols = [knots[j].ravel(), (kn + 3 * j[:, None] + np.arange(3)[None, :]).ravel()]
    vals = [(-scale[:, None] * dk).ravel(),
            np.stack([-scale * np.einsum("ni,ni->n", tan, p - state.p0[j]), -scale * nrm[:, 0], -scale * nrm[:, 1]],
                     axis=1).ravel()]
    row = n
    ends, nxt = _tied(layout)
    g, e = layout.cells, len(ends)
    p_end = shot.points[ends, g] - state.p0[ends]
    # Each tie: d(end)/d(knots), d(end)/d(own start heading), own start (x or y), next start.
    ties = ((problem.tie_heading, layout.local_theta[g][None, :].repeat(e, 0), np.ones(e), None),
            (problem.tie_position, shot.dpoints[ends, g, 0], -p_end[:, 1], 1),
            (problem.tie_position, shot.dpoints[ends, g, 1], p_end[:, 0], 2))
    for a, (weight, d_knots, d_heading, own) in enumerate(ties):
        r0 = row + np.arange(e)
        rows += [np.repeat(r0, m1), r0, r0]
        cols += [knots[ends].ravel(), kn + 3 * ends, kn + 3 * nxt + a]
        vals += [weight * d_knots.ravel(), weight * d_heading, -weight * np.ones(e)]
        if own is not None:
            rows.append(r0)
            cols.append(kn + 3 * ends + own)
            vals.append(weight * np.ones(e))
        row += e
    if not layout.closed:
        k0, frac = _end_weights(layout, s)
        rows += [row + np.arange(2)] * 2
        cols += [k0, k0 + 1]
        vals += [problem.tie_curvature * (1.0 - frac), problem.tie_curvature * frac]
        row += 2
    k = _prior_knots(layout)
    r0 = row + np.arange(len(k))
    rows += [r0] * 3
    cols += [(k - 1) % kn, k, (k + 1) % kn]
    vals += [np.full(len(k), problem.prior), np.full(len(k), -2.0 * problem.prior), np.full(len(k), problem.prior)]
    row += len(k)
    return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(row, kn + 3 * layout.segments))


@dataclasses.dataclass(frozen=True)
class CurvatureFit:
    """The refined road: its curvature profile and the fixes' arc lengths on it.

    s_lo_m, s_hi_m: the part of the model the road covers (an open road: its first and last
    fix's feet; a loop: one period from s_lo_m); s_fix_m: each fix's foot [m]; foot_distance_m:
    each fix's distance from the curve [m]; bandwidth_m, knot_step_m: the smoother's.
    """

    layout: _Layout
    shot: _Shot
    s_lo_m: float
    s_hi_m: float
    s_fix_m: np.ndarray
    foot_distance_m: np.ndarray
    bandwidth_m: float
    knot_step_m: float
    iterations: int

    def sample(self, *, spacing_m: float):
        """Points (M, 2), s (M,) from 0, heading (M,) [rad], curvature (M,) [1/m] every
        spacing_m and the grid's step; a loop ends one step short of its start."""
        s, step = uniform_grid(self.s_hi_m - self.s_lo_m, spacing_m)
        theta, kappa, points, _ = _evaluate(self.layout, self.shot, _place(self.layout, s + self.s_lo_m))
        if self.layout.closed:
            points, s, theta, kappa = points[:-1], s[:-1], theta[:-1], kappa[:-1]
        return points, s, np.unwrap(theta), kappa, step


def refine_curvature(*, pts: np.ndarray, s_fix_m: np.ndarray, weights: np.ndarray, length_m: float, closed: bool,
                     initial, noise_m: float, spacing_median_m: float, bandwidth_m: float) -> CurvatureFit:
    """Fit the curvature profile to the fixes pts (K, 2), starting from a curve whose arc
    length runs over [0, length_m] (a loop's: one period) and on which the fixes lie at
    s_fix_m; initial(s) gives its (points (n, 2), heading (n,), curvature (n,)) at arc lengths
    s within [0, length_m]. weights: each fix's share of the track (in median steps);
    noise_m: the position noise per coordinate; spacing_median_m: the median fix step;
    bandwidth_m: the smoother's bandwidth b (lambda = b^8 / h)."""
    b = float(bandwidth_m)
    knot_step = min(max(KNOT_STEP_PER_BANDWIDTH * b, 0.05), 2.0)
    # An open road is modelled a little past its first and last fix, so their feet are free.
    margin = 0.0 if closed else 2.0 * max(spacing_median_m, knot_step)
    lo, hi = -margin, length_m + margin
    layout = _layout(s_lo=lo, s_hi=hi, closed=closed, knot_step_m=knot_step)
    state, turns = _initial_state(layout, initial, length_m=length_m, closed=closed)
    lam = b ** 8 / spacing_median_m
    s = np.asarray(s_fix_m, dtype=float).copy()
    pts = np.asarray(pts, dtype=float)
    problem = _Problem(layout, pts, np.asarray(weights, dtype=float), noise_m, lam, turns, lo, hi)
    state, s, iterations, _ = gauss_newton(problem, state, s)
    return finished_fit(problem, state, s, length_m=length_m, bandwidth_m=b, iterations=iterations)


def finished_fit(problem: _Problem, state: _State, s: np.ndarray, *, length_m: float, bandwidth_m: float,
                 iterations: int) -> CurvatureFit:
    """The fit of a converged state: the fixes' last feet and distances from the curve."""
    layout, pts = problem.layout, problem.pts
    shot = _shoot(layout, state, with_jacobian=False)
    s = _project(layout, shot, pts, s, problem.lo, problem.hi)
    _, _, p, _ = _evaluate(layout, shot, _place(layout, s))
    dist = np.hypot(*(pts - p).T)
    s_lo, s_hi = (0.0, length_m) if layout.closed else (float(np.min(s)), float(np.max(s)))
    return CurvatureFit(layout, shot, s_lo, s_hi, s - s_lo if not layout.closed else s, dist, bandwidth_m,
                        layout.knot_step, iterations)


def gauss_newton(problem: _Problem, state: _State, s: np.ndarray, *, profile=None,
                 max_iterations: int = MAX_ITERATIONS, gain_floor: float = 0.0):
    """Gauss-Newton steps (halved while they do not lower the cost), each fix re-projected
    onto the curve before its distance is taken; the profile's parameters (`KnotValues` when
    None) are the unknowns with the segments' start poses. Returns the state, the feet, the
    iterations and whether it converged (the last step's gain below GAIN_TOLERANCE of the
    cost or gain_floor, or no step lowering the cost)."""
    profile = _KNOT_VALUES if profile is None else profile
    layout, pts, lo, hi = problem.layout, problem.pts, problem.lo, problem.hi
    shot = _shoot(layout, state, with_jacobian=True)
    s = _project(layout, shot, pts, s, lo, hi)
    res = profile_residuals(problem, state, shot, s, profile=profile)
    cost = float(res @ res)
    iterations, converged = 0, False
    while iterations < max_iterations and not converged:
        iterations += 1
        jac = profile_jacobian(problem, state, shot, s, profile=profile)
        delta = _solve(jac, res, profile.damping(state.params))
        for scale in (1.0, 0.5, 0.25, 0.125):
            # From the spline's fit a full step nearly always lowers the cost; halvings guard.
            trial = _step(state, delta, scale, profile)
            if trial is None:
                continue
            trial_shot = _shoot(layout, trial, with_jacobian=False)
            s_trial = _project(layout, trial_shot, pts, s, lo, hi)
            res_trial = profile_residuals(problem, trial, trial_shot, s_trial, profile=profile)
            if float(res_trial @ res_trial) <= cost:
                break
        else:
            # No step along the Gauss-Newton direction lowers the cost: a minimum as far as
            # the linearisation sees.
            converged = True
            break
        gain = cost - float(res_trial @ res_trial)
        state, s, res, cost = trial, s_trial, res_trial, float(res_trial @ res_trial)
        converged = gain <= max(GAIN_TOLERANCE * cost, gain_floor)
        shot = _shoot(layout, state, with_jacobian=True)
    return state, s, iterations, converged


def profile_residuals(problem: _Problem, state: _State, shot: _Shot, s: np.ndarray, *, profile) -> np.ndarray:
    """`_residuals` and the profile's own prior's (none for `KnotValues`)."""
    res = _residuals(problem, state, shot, s)
    prior = profile.prior(state.params)
    return res if prior is None else np.concatenate([res, prior[0]])


def profile_jacobian(problem: _Problem, state: _State, shot: _Shot, s: np.ndarray, *, profile):
    """`_jacobian` with the profile's parameters for columns in place of the knot values, and
    the rows of the profile's prior."""
    import scipy.sparse as sparse  # noqa: PLC0415

    jac = _jacobian(problem, state, shot, s)
    chain = profile.chain(state.params)
    if chain is None:
        return jac
    kn = problem.layout.knots
    jac = sparse.hstack([jac[:, :kn] @ chain, jac[:, kn:]]).tocsr()
    prior = profile.prior(state.params)
    if prior is None:
        return jac
    poses = sparse.csr_matrix((prior[1].shape[0], jac.shape[1] - prior[1].shape[1]))
    return sparse.vstack([jac, sparse.hstack([prior[1], poses])]).tocsr()


def data_cost(problem: _Problem, state: _State, s: np.ndarray) -> float:
    """The fixes' share of the cost: their squared distances across the curve in noise
    sigmas, by coverage (the first rows of `_residuals`)."""
    shot = _shoot(problem.layout, state, with_jacobian=False)
    res = _residuals(problem, state, shot, s)[: len(s)]
    return float(res @ res)


def _solve(jac, res, damping=None) -> np.ndarray:
    from scipy.sparse.linalg import spsolve  # noqa: PLC0415

    return -spsolve(normal_matrix(jac, damping), jac.T @ res)


def normal_matrix(jac, damping=None):
    """J'J (CSC) with a whisper of damping on its diagonal, which keeps a segment with no fixes
    (a long gap) regular, plus damping (a share of the diagonal, for the leading columns) where
    given (Levenberg-Marquardt)."""
    import scipy.sparse as sparse  # noqa: PLC0415

    normal = (jac.T @ jac).tocsc()
    diagonal = normal.diagonal()
    extra = np.full(normal.shape[0], 1e-12 * float(diagonal.max()))
    if damping is not None:
        extra[: len(damping)] += damping * diagonal[: len(damping)]
    return normal + sparse.diags(extra, format="csc")


def _step(state: _State, delta: np.ndarray, scale: float, profile) -> _State | None:
    p = len(state.params)
    d = delta.reshape(-1)
    params = profile.moved(state.params, scale * d[:p])
    if params is None:
        return None
    poses = d[p:].reshape(-1, 3)
    return _State(profile.kappa(params), state.theta0 + scale * poses[:, 0], state.p0 + scale * poses[:, 1:],
                  params)


def _initial_state(layout: _Layout, initial, *, length_m: float, closed: bool) -> tuple[_State, int]:
    """Knot curvatures and segment start poses from the initial curve; an open road's margin
    continues its end straight on (the spline's ends are natural, zero curvature)."""
    knots_s = layout.s0 + layout.knot_step * np.arange(layout.knots)
    starts_s = layout.s0 + layout.knot_step * SEGMENT_KNOTS * np.arange(layout.segments)
    inside = np.mod(knots_s, length_m) if closed else np.clip(knots_s, 0.0, length_m)
    _, _, kappa = initial(inside)
    if not closed:
        kappa = np.where((knots_s < 0.0) | (knots_s > length_m), 0.0, kappa)
    at = np.mod(starts_s, length_m) if closed else np.clip(starts_s, 0.0, length_m)
    points, heading, _ = initial(at)
    heading = np.unwrap(heading)
    before = starts_s - at
    points = points + before[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=1)
    turns = 0
    if closed:
        _, ends_heading, _ = initial(np.linspace(0.0, length_m, 2001))
        turns = int(round(float(np.unwrap(ends_heading)[-1] - ends_heading[0]) / (2.0 * math.pi)))
    kappa = np.asarray(kappa, float)
    return _State(kappa, heading, points, kappa), turns
