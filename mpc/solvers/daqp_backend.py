"""The DAQP backend: a dual active-set solver, exact on small dense QPs, given the problem in
its least-distance form and warm-started from the previous active set."""

from __future__ import annotations

import math
import time

import numpy as np

from mpc.compiled import kernel, step
from mpc.solvers.factor import inverse_factor
from mpc.solvers.rows import general_rows
from mpc.solvers.solution import QpSolution, QpStatus


class DaqpBackend:
    """DAQP, a dual active-set solver: exact on small dense QPs, warm-started from the
    previous active set.

    DAQP solves a dense QP as the least-distance problem min 1/2 |w|^2, and its own setup of
    that (Cholesky factor, its inverse, A R^-1, in plain C loops) was ~80 % of a call at Hp 24.
    The backend passes DAQP the least-distance problem itself, from any G with G^-T G^-1 = H:
    the caller's with linear = G' f (solve_least_distance: the controller hands
    mpc.condensed.QpBuilder.least_distance's, made in O(Hp^2) from the stages, H and f never
    formed) or else R^-1 of LAPACK's Cholesky H = R'R (solve). With x = G w + x_free
    (x_free = -G G' f, the unconstrained optimum) the constraint rows are A G, A = [I; A_general],
    and the bounds less A x_free; DAQP is given no H and no f (H = None: it forms nothing, where
    an identity H still cost it a factorisation and A times its inverse). Same optimum and
    multipliers (the constraints are the same rows in other coordinates, shifted), so the
    active set still warm-starts the next call. When A_general is a difference matrix (u(j) -
    u(j-k), the rate rows), A G is a subtraction of G's rows.

    Where the previous call's active set is this one's optimal set too (two thirds of the
    bench's steps), DAQP is not called: the equality-constrained problem on that set is
    solved from its rows alone and taken where it meets the optimality conditions with no
    tolerance ("the warm start's own optimum" below), leaving the same active set; x is
    DAQP's to rounding (~1e-12 on the bench's QPs). Elsewhere DAQP, as before.

    A nearly singular H (condition ~1e15, e.g. weights 1e8 beside 1e-6) can make the
    least-distance rows too badly scaled for DAQP's absolute tolerances, or fail the
    factorisation; a call that does not solve is then repeated with DAQP's own setup (which
    regularises such an H), from the same warm start, so no QP fails that DAQP alone solves.

    warm_start: start each call from the previous call's active set (the default); False
    starts every call from the empty set (bench measures what the warm start saves).
    """

    solves_least_distance = True
    name = "daqp"

    def __init__(self, constraint_matrix: np.ndarray, *, warm_start: bool = True) -> None:
        import daqp  # noqa: PLC0415

        self._daqp = daqp
        self._warm_start = warm_start
        self._general = general_rows(constraint_matrix, backend="daqp")
        n = self._general.shape[1]
        rows = n + self._general.shape[0]
        self._n = n
        self._difference_lag = _difference_lag(self._general)
        self._identity = np.eye(n)
        self._rows = np.empty((rows, n))     # A R^-1, rewritten every call
        self._sense = np.zeros(rows, dtype=np.int32)
        # The least-distance problem's free optimum and shifted bounds, rewritten every call
        # (x, which the caller keeps, is fresh).
        self._warm = _WarmWork(n, rows=rows)
        vectors = self._warm.vectors
        self._free = vectors[_FREE, :n]
        self._shifted_lower, self._shifted_upper = vectors[_SHIFTED_LOWER, :rows], vectors[_SHIFTED_UPPER, :rows]
        # Load the compiled kernels (mpc.compiled) now, not in the first solve's timing: two
        # trivial QPs, the first's free optimum feasible (the warm start's own optimum), the
        # second's not (DAQP's), then the cold warm start again.
        for first_lower in (-1.0, 0.5):
            lower = np.full(rows, -1.0)
            lower[0] = first_lower
            self._solve_least_distance(self._identity, np.zeros(n), lower, np.full(rows, 1.0))
            self._sense[:] = 0

    def solve(self, hessian: np.ndarray, gradient: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> QpSolution:
        """G = R^-1 of LAPACK's Cholesky H = R'R (O(n^3)), the least-distance problem from it,
        and DAQP's own set-up where that does not solve."""
        start = time.perf_counter()
        upper, lower = np.ascontiguousarray(upper), np.ascontiguousarray(lower)
        x, status, iterations = None, QpStatus.NUMERICAL_ERROR, 0
        inverse = inverse_factor(hessian)
        if inverse is not None:
            linear = np.empty(self._n)
            _transposed_times(inverse, np.ascontiguousarray(gradient, dtype=float), linear)
            x, status, iterations = self._solve_least_distance(inverse, linear, lower, upper)
        if status is not QpStatus.SOLVED:   # from the same warm start (_solve_least_distance kept it)
            x, status, iterations = self._solve_as_given(hessian, gradient, lower, upper)
        return QpSolution(x=x, status=status, iterations=iterations, solve_time_s=time.perf_counter() - start)

    def solve_least_distance(self, *, inverse_factor: np.ndarray, linear: np.ndarray, lower: np.ndarray,
                             upper: np.ndarray) -> QpSolution:
        """The QP given as G (inverse_factor, G^-T G^-1 = H) and linear = G' f, H and f not
        formed (mpc.condensed.QpBuilder.least_distance, O(Hp^2)). Not solved, the warm start is
        kept for the caller's next attempt (solve, from H and f)."""
        start = time.perf_counter()
        x, status, iterations = self._solve_least_distance(inverse_factor, linear, lower, upper)
        return QpSolution(x=x, status=status, iterations=iterations, solve_time_s=time.perf_counter() - start)

    def _solve_least_distance(self, inverse, linear, lower, upper):
        """(x, status, iterations) of the least-distance problem of G = inverse, G' f = linear;
        solved, the active set is the next warm start (_keep_active_set), else the warm start
        is left as it was (for the caller's next attempt)."""
        n, rows, lag = self._n, self._rows, self._difference_lag
        free, shifted_lower, shifted_upper = self._free, self._shifted_lower, self._shifted_upper
        if lag is None:
            np.negative(inverse @ linear, out=free)
            rows[:n] = inverse
            np.matmul(self._general, inverse, out=rows[n:])
            shift = np.concatenate([free, self._general @ free])
            np.subtract(lower, shift, out=shifted_lower)
            np.subtract(upper, shift, out=shifted_upper)
        elif self._warm_start:
            # The warm start's own optimum where it is the optimum (the section below): x is
            # then DAQP's to rounding, and the warm start stays as DAQP would leave it.
            warm, x = self._warm, np.empty(n)
            if _warm_optimum_or_problem(inverse, lag, linear, lower, upper, self._sense, rows, x, warm.vectors,
                                        warm.squares, warm.active, warm.extent):
                return x, QpStatus.SOLVED, 1
        else:
            _least_distance_problem(inverse, lag, linear, lower, upper, rows, free, shifted_lower, shifted_upper)
        w, _, exitflag, info = self._daqp.solve(None, None, rows, shifted_upper, shifted_lower, self._sense)
        iterations = int(info.get("iterations", 0))
        status = _DAQP_STATUS.get(int(exitflag), QpStatus.NUMERICAL_ERROR)
        if w is not None and self._warm_start and status is QpStatus.SOLVED:
            # The usual step: x and the next warm start in one compiled call (_keep_active_set's).
            x = np.empty(n)
            _solution_and_active_set(inverse, np.asarray(w, dtype=float), free, np.asarray(info["lam"], dtype=float),
                                     x, self._sense)
            return x, status, iterations
        if status is QpStatus.SOLVED:
            status = self._keep_active_set(exitflag, info)
        if w is None:
            return None, status, iterations
        x = np.empty(n)
        _times_plus(inverse, np.asarray(w, dtype=float), free, x)
        return x, status, iterations

    def _solve_as_given(self, hessian, gradient, lower, upper):
        x, _, exitflag, info = self._daqp.solve(np.ascontiguousarray(hessian), np.ascontiguousarray(gradient),
                                                self._general, upper, lower, self._sense)
        status = self._keep_active_set(exitflag, info)
        return (None if x is None else np.array(x)), status, int(info.get("iterations", 0))

    def _keep_active_set(self, exitflag, info) -> QpStatus:
        status = _DAQP_STATUS.get(int(exitflag), QpStatus.NUMERICAL_ERROR)
        if status is QpStatus.SOLVED and self._warm_start:
            # Keep the active set as the next warm start: bit 1 marks an active inequality,
            # bit 2 that it is active at its lower bound (negative multiplier).
            _active_set(np.asarray(info["lam"], dtype=float), self._sense)
        else:
            self._sense[:] = 0
        return status


@kernel
def _least_distance_problem(inverse, lag, linear, lower, upper, rows, free, shifted_lower, shifted_upper):
    """The least-distance problem of min 1/2 x'Hx + f'x s.t. lower <= [I; D] x <= upper, D the
    difference matrix of lag k, for G = inverse (G^-T G^-1 = H) and linear = G' f, in one call
    (a call from Python costs ~0.5 us, as much as the arithmetic here): with x = G w + free,
    free = -G G' f the unconstrained optimum, it is min 1/2 |w|^2 s.t. shifted_lower <= rows w
    <= shifted_upper, rows = [G; D G] (G's first k rows, then row j minus row j - k) and the
    bounds less [free; D free]. Written: rows, free, shifted_*."""
    _free_and_bounds(inverse, lag, linear, lower, upper, free, shifted_lower, shifted_upper)
    _least_distance_rows(inverse, lag, rows)


@step
def _free_and_bounds(inverse, lag, linear, lower, upper, free, shifted_lower, shifted_upper):
    """_least_distance_problem's free optimum and shifted bounds: free[i] = -sum_j G_ij (G' f)_j
    in order of j, each bound less its row of [free; D free]."""
    n = inverse.shape[0]
    for i in range(n):
        source = inverse[i]
        total = 0.0
        for j in range(n):
            total += source[j] * linear[j]
        free[i] = -total
    for i in range(n):
        rate = free[i] if i < lag else free[i] - free[i - lag]
        shifted_lower[i] = lower[i] - free[i]
        shifted_upper[i] = upper[i] - free[i]
        shifted_lower[n + i] = lower[n + i] - rate
        shifted_upper[n + i] = upper[n + i] - rate


@step
def _least_distance_rows(inverse, lag, rows):
    """_least_distance_problem's rows [G; D G]."""
    for r in range(2 * inverse.shape[0]):
        _least_distance_row(inverse, lag, r, rows[r])


@step
def _least_distance_row(inverse, lag, r, out):
    """Row r of [G; D G] into out: G's row r, or for a rate row (r >= n) G's row j = r - n less
    its row j - lag (G's row j itself for j < lag)."""
    n = inverse.shape[0]
    i = r if r < n else r - n
    if r < n or i < lag:
        for k in range(n):
            out[k] = inverse[i, k]
    else:
        for k in range(n):
            out[k] = inverse[i, k] - inverse[i - lag, k]


@kernel
def _transposed_times(matrix, v, out):
    """out = matrix' v (the linear term G' f), a row of matrix at a time (unit stride), each
    sum in order of the row."""
    for j in range(out.shape[0]):
        out[j] = 0.0
    for i in range(matrix.shape[0]):
        factor, source = v[i], matrix[i]
        for j in range(out.shape[0]):
            out[j] += factor * source[j]


@step
def _times_plus(matrix, v, offset, out):
    """out = matrix @ v + offset (x = G w + free), row i summing j in order."""
    for i in range(matrix.shape[0]):
        total = 0.0
        source = matrix[i]
        for j in range(matrix.shape[1]):
            total += source[j] * v[j]
        out[i] = total + offset[i]


@step
def _active_set(multipliers, sense):
    """DAQP's warm start from the multipliers: 1 for an active upper bound (lam > 0), 3 for an
    active lower bound (lam < 0), 0 for an inactive or NaN one; written into sense."""
    for i in range(multipliers.shape[0]):
        lam = multipliers[i]
        sense[i] = 1 if lam > 0.0 else (3 if lam < 0.0 else 0)


@kernel
def _solution_and_active_set(inverse, w, free, multipliers, x, sense):
    """x = inverse @ w + free (_times_plus) and the warm start from the multipliers into sense
    (_active_set), in one call (each call from Python costs ~0.5 us)."""
    _times_plus(inverse, w, free, x)
    _active_set(multipliers, sense)


# ---- the warm start's own optimum ----------------------------------------------------------
#
# DAQP's least-distance problem solved on the previous call's active set alone, taken where it
# satisfies the optimality conditions with no tolerance.
#
# In the closed loop the previous step's active set is usually this step's too (on the
# bench's 935 QPs, 626 times: DAQP then ends after its first iteration), and a DAQP call then
# spends most of its ~20 us on its set-up (copying the 2n rows, normalising them, factorising
# the active ones; BENCHMARKS.md). With the active set S known, the least-distance problem
# min 1/2 |w|^2 s.t. lower <= M w <= upper, M = [G; D G], is the equality-constrained one
# M_S w = b_S (b_S each row's bound it is active at), whose solution is w = M_S' mu with
# (M_S M_S') mu = b_S: a Gram matrix of |S| rows and a Cholesky factor, made here from the
# active rows alone (each is a row of G or a difference of two), not from all 2n.
#
# It is the QP's optimum exactly where the KKT conditions hold: every other row within its
# bounds, and each multiplier lam = -mu of the sign its bound needs (lam > 0 at an upper bound,
# < 0 at a lower one; DAQP's convention, _active_set). They are checked here with no tolerance
# (DAQP accepts a row up to 1e-6 outside its bound), so wherever this accepts, DAQP from the
# same warm start ends at the same active set, and its x differs from this one by the rounding
# of the two factorisations (the same linear system). A set that is nearly dependent or a
# multiplier near zero is left to DAQP (WARM_PIVOT_MIN_SHARE, WARM_MULTIPLIER_MIN), as is
# anything not finite (the comparisons fail on NaN).

# A row of the active set whose part outside the span of the rows before it is at most this
# share of its squared length is left to DAQP: nearly dependent rows are DAQP's to drop (its
# pivot tolerance is 1e-6 on the rows it has normalised).
WARM_PIVOT_MIN_SHARE = 1e-6
# A multiplier whose size on DAQP's normalised row (|lam| |row|) is at most this is left to
# DAQP: its sign, which is the next warm start's bit, could be rounding's. (DAQP's dual
# tolerance is 1e-12; on the bench's QPs the smallest such multiplier is 1e-5.)
WARM_MULTIPLIER_MIN = 1e-9


class _WarmWork:
    """The buffers of _warm_optimum_or_problem for n variables and `rows` rows (2n unless
    DaqpBackend's rows are not [I; D]), made once per backend: vectors (_VECTORS, max(rows, n)) and
    squares (2, n, n), each row a buffer (one argument for them all: a kernel call from Python
    costs ~0.05 us an array), the active rows' indices and the rows' extents."""

    def __init__(self, n: int, *, rows: int) -> None:
        self.vectors = np.empty((_VECTORS, max(rows, n)))
        self.squares = np.empty((2, n, n))
        self.active = np.empty(n, dtype=np.int64)
        self.extent = np.empty(n, dtype=np.int64)


# The rows of _WarmWork.vectors: the free optimum, the shifted bounds (the backend's own, handed
# to DAQP), then _warm_optimum's multipliers, row norms, reciprocal pivots and w.
_FREE, _SHIFTED_LOWER, _SHIFTED_UPPER, _MU, _NORM, _RECIPROCAL, _W, _VECTORS = range(8)


@kernel
def _warm_optimum_or_problem(inverse, lag, linear, lower, upper, sense, rows, x, vectors, squares, active, extent):
    """_least_distance_problem's free optimum and shifted bounds (into vectors' rows _FREE,
    _SHIFTED_*), then True with x the warm start's optimum where it is the optimum
    (_warm_optimum), else False with rows made too (DAQP's to solve): one call either way.
    vectors, squares, active, extent: _WarmWork's."""
    n = inverse.shape[0]
    free = vectors[_FREE, :n]
    shifted_lower, shifted_upper = vectors[_SHIFTED_LOWER, :2 * n], vectors[_SHIFTED_UPPER, :2 * n]
    _free_and_bounds(inverse, lag, linear, lower, upper, free, shifted_lower, shifted_upper)
    if _warm_optimum(inverse, lag, sense, lower, upper, x, vectors, squares[0], squares[1], active, extent):
        return True
    _least_distance_rows(inverse, lag, rows)
    return False


@step
def _warm_optimum(inverse, lag, sense, lower, upper, x, vectors, active_rows, factor, active, extent):
    """True and x = G w + free, the optimum, where the active set of sense (DAQP's: 1 active at
    the upper bound, 3 at the lower, 0 inactive) is the optimal one (the section's comment);
    False (x then undefined) where it is not or may not be. Rows [G; D G] of lag `lag`, G =
    inverse (n, n); lower, upper: the bounds of [I; D] x; vectors' rows _FREE and _SHIFTED_*
    made. active_rows, factor: (n, n) buffers for the active rows and their Gram matrix's
    Cholesky factor."""
    n = inverse.shape[0]
    mu, norm, reciprocal, w = vectors[_MU, :n], vectors[_NORM, :n], vectors[_RECIPROCAL, :n], vectors[_W, :n]
    m = _active_rows(sense, active, n)
    if m < 0:
        return False
    _row_extents(inverse, extent)
    _gather(inverse, lag, sense, active, m, vectors[_SHIFTED_LOWER, :2 * n], vectors[_SHIFTED_UPPER, :2 * n],
            active_rows, mu)
    if not _gram_factor(active_rows, m, active, extent, lag, factor, norm, reciprocal):
        return False
    _solve_factored(factor, m, reciprocal, mu)
    for a in range(m):
        # lam = -mu must be > 0 at an upper bound (sense 1), < 0 at a lower one (3).
        signed = -mu[a] if sense[active[a]] == 1 else mu[a]
        if not signed * norm[a] > WARM_MULTIPLIER_MIN:
            return False
    _transposed_times_active(active_rows, mu, m, w)
    _times_plus_extents(inverse, extent, w, vectors[_FREE, :n], x)
    return _inactive_within_bounds(x, lag, sense, lower, upper)


@step
def _active_rows(sense, active, n):
    """How many rows sense marks active (their indices into active), or -1 where a mark is not
    DAQP's 0, 1 or 3 or more than n rows are active (dependent)."""
    m = 0
    for r in range(sense.shape[0]):
        mark = sense[r]
        if mark == 0:
            continue
        if (mark != 1 and mark != 3) or m == n:
            return -1
        active[m] = r
        m += 1
    return m


@step
def _row_extents(inverse, extent):
    """extent[i]: 1 + the column of row i's last nonzero entry (0 for a zero row). G by stages
    is block lower triangular (mpc.condensed_factor): its rows' sums need only their extents
    (a zero product added to a finite sum leaves it as it is)."""
    n = inverse.shape[1]
    for i in range(inverse.shape[0]):
        end = n
        while end > 0 and inverse[i, end - 1] == 0.0:
            end -= 1
        extent[i] = end


@step
def _gather(inverse, lag, sense, active, m, shifted_lower, shifted_upper, active_rows, target):
    """The active rows of [G; D G] into active_rows (_least_distance_row), and each one's bound
    into target."""
    for a in range(m):
        r = active[a]
        _least_distance_row(inverse, lag, r, active_rows[a])
        target[a] = shifted_lower[r] if sense[r] == 3 else shifted_upper[r]


@step
def _gram_factor(active_rows, m, active, extent, lag, factor, norm, reciprocal):
    """The Cholesky factor L of the active rows' Gram matrix M_S M_S' (L L' = M_S M_S', in
    factor's lower triangle; _gram), reciprocal[a] = 1 / L_aa, norm[a] = |row a|; False where
    a pivot is not above WARM_PIVOT_MIN_SHARE of its row's squared length (or not finite)."""
    _gram(active_rows, m, active, extent, lag, factor)
    for a in range(m):
        squared = factor[a, a]
        norm[a] = math.sqrt(squared)
        for b in range(a + 1):
            total = factor[a, b]
            for c in range(b):
                total -= factor[a, c] * factor[b, c]
            if b < a:
                factor[a, b] = total * reciprocal[b]
            elif total > WARM_PIVOT_MIN_SHARE * squared:
                pivot = math.sqrt(total)
                factor[a, a] = pivot
                reciprocal[a] = 1.0 / pivot
            else:
                return False
    return True


@step
def _gram(active_rows, m, active, extent, lag, gram):
    """The lower triangle of M_S M_S': entry (a, b) summed in order over the columns row a may
    fill (its extent, _row_extents), four entries of a row at a time (four sums in flight: each
    addition waits on the one before it in its own sum only)."""
    n = active_rows.shape[1]
    for a in range(m):
        source = active_rows[a]
        r = active[a]
        i = r if r < n else r - n
        reach = extent[i] if r < n or i < lag else max(extent[i], extent[i - lag])
        b = 0
        while b + 4 <= a + 1:
            first, second, third, fourth = active_rows[b], active_rows[b + 1], active_rows[b + 2], active_rows[b + 3]
            t0 = t1 = t2 = t3 = 0.0
            for k in range(reach):
                value = source[k]
                t0 += value * first[k]
                t1 += value * second[k]
                t2 += value * third[k]
                t3 += value * fourth[k]
            gram[a, b], gram[a, b + 1], gram[a, b + 2], gram[a, b + 3] = t0, t1, t2, t3
            b += 4
        while b <= a:
            other = active_rows[b]
            total = 0.0
            for k in range(reach):
                total += source[k] * other[k]
            gram[a, b] = total
            b += 1


@step
def _solve_factored(factor, m, reciprocal, v):
    """v = (L L')^-1 v for the Cholesky factor L in factor's lower triangle (reciprocal: 1 / its
    diagonal)."""
    for a in range(m):
        total = v[a]
        for c in range(a):
            total -= factor[a, c] * v[c]
        v[a] = total * reciprocal[a]
    for a in range(m - 1, -1, -1):
        total = v[a]
        for c in range(a + 1, m):
            total -= factor[c, a] * v[c]
        v[a] = total * reciprocal[a]


@step
def _transposed_times_active(active_rows, mu, m, w):
    """w = M_S' mu, a row of M_S at a time (the loop over columns carries no sum)."""
    for k in range(w.shape[0]):
        w[k] = 0.0
    for a in range(m):
        factor, row = mu[a], active_rows[a]
        for k in range(w.shape[0]):
            w[k] += factor * row[k]


@step
def _times_plus_extents(matrix, extent, v, offset, out):
    """out = matrix @ v + offset, row i summing its extent's columns in order (_row_extents)."""
    for i in range(matrix.shape[0]):
        total = 0.0
        source = matrix[i]
        for j in range(extent[i]):
            total += source[j] * v[j]
        out[i] = total + offset[i]


@step
def _inactive_within_bounds(x, lag, sense, lower, upper):
    """Whether every row of [I; D] x that sense marks inactive is within its bounds (NaN is not)."""
    n = x.shape[0]
    for i in range(n):
        if sense[i] == 0 and not (lower[i] <= x[i] <= upper[i]):
            return False
    for i in range(n):
        rate = x[i] if i < lag else x[i] - x[i - lag]
        if sense[n + i] == 0 and not (lower[n + i] <= rate <= upper[n + i]):
            return False
    return True


def _difference_lag(general: np.ndarray) -> int | None:
    """k if general (n, n) is I minus the identity shifted k rows down (row j: x_j - x_{j-k}),
    else None."""
    n = general.shape[1]
    minus_ones = np.argwhere(general == -1.0)
    if general.shape != (n, n) or not len(minus_ones):
        return None
    lag = int(minus_ones[0, 0] - minus_ones[0, 1])
    return lag if lag >= 1 and np.array_equal(general, np.eye(n) - np.eye(n, k=-lag)) else None


_DAQP_STATUS = {  # DAQP exit flags
    1: QpStatus.SOLVED,
    2: QpStatus.SOLVED,            # soft constraints violated / optimal
    -1: QpStatus.INFEASIBLE,
    -4: QpStatus.MAX_ITERATIONS,
    -2: QpStatus.NUMERICAL_ERROR,  # cycling
    -3: QpStatus.NUMERICAL_ERROR,  # unbounded
    -5: QpStatus.NUMERICAL_ERROR,  # non-convex
}
