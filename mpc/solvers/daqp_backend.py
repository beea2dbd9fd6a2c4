"""The DAQP backend: a dual active-set solver, exact on small dense QPs, given the problem in
its least-distance form and warm-started from the previous active set."""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from mpc.compiled import kernel
from mpc.solvers.factor import inverse_factor
from mpc.solvers.solution import QpSolution, QpStatus


class DaqpBackend:
    """DAQP, a dual active-set solver: exact on small dense QPs, warm-started from the
    previous active set.

    DAQP solves a dense QP as the least-distance problem min 1/2 |v|^2 with v = R x, H = R'R,
    and its own setup of that (Cholesky factor, its inverse, A R^-1, in plain C loops) was
    ~80 % of a call at Hp 24. The backend does the setup with LAPACK instead (R, R^-1) and
    passes DAQP the least-distance problem itself: H = I, f_v = R^-T f, the constraint rows
    A R^-1 with A = [I; A_general]; then x = R^-1 v. Same optimum and multipliers (the
    constraints are the same rows in other coordinates), so the active set still warm-starts
    the next call. When A_general is a difference matrix (u(j) - u(j-k), the rate rows), A R^-1
    is a subtraction of R^-1's rows.

    A nearly singular H (condition ~1e15, e.g. weights 1e8 beside 1e-6) can make the
    least-distance rows too badly scaled for DAQP's absolute tolerances, or fail the
    factorisation; a call that does not solve is then repeated with DAQP's own setup (which
    regularises such an H), from the same warm start, so no QP fails that DAQP alone solves.

    warm_start: start each call from the previous call's active set (the default); False
    starts every call from the empty set (bench measures what the warm start saves).
    """

    name = "daqp"

    def __init__(self, constraint_matrix: sp.csc_matrix, *, warm_start: bool = True) -> None:
        import daqp  # noqa: PLC0415

        self._daqp = daqp
        self._warm_start = warm_start
        a = sp.csr_matrix(constraint_matrix)
        n = a.shape[1]
        if a.shape[0] < n or (a[:n] != sp.eye(n)).nnz:
            raise ValueError("daqp backend expects the constraint matrix [I; A_general]")
        self._general = np.ascontiguousarray(a[n:].toarray())
        self._n = n
        self._difference_lag = _difference_lag(self._general)
        self._identity = np.eye(n)
        self._rows = np.empty((a.shape[0], n))     # A R^-1, rewritten every call
        self._sense = np.zeros(a.shape[0], dtype=np.int32)
        # Load the compiled kernels (mpc.compiled) now, not in the first solve's timing: a
        # trivial QP, then the cold warm start again.
        self._solve_least_distance(self._identity, np.zeros(n), np.full(a.shape[0], -1.0), np.full(a.shape[0], 1.0))
        self._sense[:] = 0

    def solve(self, hessian: np.ndarray, gradient: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> QpSolution:
        start = time.perf_counter()
        upper, lower = np.ascontiguousarray(upper), np.ascontiguousarray(lower)
        warm_start = self._sense.copy()
        x, status, iterations = self._solve_least_distance(hessian, gradient, lower, upper)
        if status is not QpStatus.SOLVED:
            self._sense = warm_start
            x, status, iterations = self._solve_as_given(hessian, gradient, lower, upper)
        return QpSolution(x=x, status=status, iterations=iterations, solve_time_s=time.perf_counter() - start)

    def _solve_least_distance(self, hessian, gradient, lower, upper):
        inverse = inverse_factor(hessian)
        if inverse is None:
            return None, QpStatus.NUMERICAL_ERROR, 0
        n, rows, lag = self._n, self._rows, self._difference_lag
        linear = np.empty(n)
        if lag is None:
            rows[:n] = inverse
            np.matmul(self._general, inverse, out=rows[n:])
            np.matmul(inverse.T, gradient, out=linear)
        else:
            _difference_rows_and_linear_term(inverse, lag, gradient, rows, linear)
        v, _, exitflag, info = self._daqp.solve(self._identity, linear, rows, upper, lower, self._sense)
        status = self._keep_active_set(exitflag, info)
        if v is None:
            return None, status, int(info.get("iterations", 0))
        x = np.empty(n)
        _upper_times(inverse, np.asarray(v, dtype=float), x)
        return x, status, int(info.get("iterations", 0))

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
def _difference_rows_and_linear_term(inverse, lag, gradient, rows, linear):
    """rows = [R^-1; D R^-1] for D the difference matrix of lag k (R^-1's first k rows, then
    row j minus row j - k, the same subtractions as numpy's), and the least-distance linear term
    linear = R^-T f, in one call (a call from Python costs ~0.5 us, as much as the arithmetic).
    linear[j] = sum_i R^-1[i, j] f[i] over i <= j (R^-1 is upper triangular: the zeros below
    would add only +-0), in order of i. The loops run down R^-1's columns: LAPACK's dtrtri
    returns it in column-major order, and reading it along rows was 1.5x the time."""
    n = inverse.shape[0]
    for j in range(n):
        total = 0.0
        for i in range(n):
            value = inverse[i, j]
            rows[i, j] = value
            rows[n + i, j] = value if i < lag else value - inverse[i - lag, j]
            if i <= j:
                total += value * gradient[i]
        linear[j] = total


@kernel
def _upper_times(upper, v, out):
    """out = upper @ v for an upper triangular upper (x = R^-1 v): row i sums j >= i in order."""
    n = upper.shape[0]
    for i in range(n):
        total = 0.0
        for j in range(i, n):
            total += upper[i, j] * v[j]
        out[i] = total


@kernel
def _active_set(multipliers, sense):
    """DAQP's warm start from the multipliers: 1 for an active upper bound (lam > 0), 3 for an
    active lower bound (lam < 0), 0 for an inactive or NaN one; written into sense."""
    for i in range(multipliers.shape[0]):
        lam = multipliers[i]
        sense[i] = 1 if lam > 0.0 else (3 if lam < 0.0 else 0)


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
