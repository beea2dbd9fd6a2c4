"""The DAQP backend: a dual active-set solver, exact on small dense QPs, given the problem in
its least-distance form and warm-started from the previous active set."""

from __future__ import annotations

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
        self._free = np.empty(n)
        self._shifted_lower, self._shifted_upper = np.empty(rows), np.empty(rows)
        # Load the compiled kernels (mpc.compiled) now, not in the first solve's timing: a
        # trivial QP, then the cold warm start again.
        self._solve_least_distance(self._identity, np.zeros(n), np.full(rows, -1.0), np.full(rows, 1.0))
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
    n = inverse.shape[0]
    for i in range(n):
        source, top, below = inverse[i], rows[i], rows[n + i]
        total = 0.0
        for j in range(n):
            value = source[j]
            total += value * linear[j]
            top[j] = value
            below[j] = value if i < lag else value - inverse[i - lag, j]
        free[i] = -total
    for i in range(n):
        rate = free[i] if i < lag else free[i] - free[i - lag]
        shifted_lower[i] = lower[i] - free[i]
        shifted_upper[i] = upper[i] - free[i]
        shifted_lower[n + i] = lower[n + i] - rate
        shifted_upper[n + i] = upper[n + i] - rate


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
