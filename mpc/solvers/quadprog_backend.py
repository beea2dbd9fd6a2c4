"""The quadprog backend: Goldfarb and Idnani's dual active-set method, exact on small dense
strictly convex QPs, with no warm start (every call starts from the unconstrained optimum)."""

from __future__ import annotations

import time

import numpy as np

from mpc.solvers.factor import inverse_factor
from mpc.solvers.rows import dense_rows
from mpc.solvers.solution import QpSolution, QpStatus


class QuadprogBackend:
    """quadprog.solve_qp on lower <= A x <= upper as one-sided rows C'x >= b.

    quadprog takes min 1/2 x'Gx - a'x s.t. C'x >= b (the first meq rows equalities): a row
    with lower == upper is an equality, each other finite bound one inequality (A_i x >= lower_i,
    -A_i x >= -upper_i), an infinite bound none. H is given factorized (R^-1 from LAPACK,
    H = R'R), the same factor the DAQP backend uses, which spares quadprog its own Cholesky.
    """

    solves_least_distance = False    # takes H and f (DaqpBackend.solve_least_distance)
    name = "quadprog"

    def __init__(self, constraint_matrix: np.ndarray) -> None:
        import quadprog  # noqa: PLC0415 - an optional backend (the qp extra)

        self._solve_qp = quadprog.solve_qp
        a = dense_rows(constraint_matrix)
        self._both = np.vstack([a, -a])     # rows for lower bounds, then for upper bounds

    def solve(self, hessian: np.ndarray, gradient: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> QpSolution:
        start = time.perf_counter()
        x, status, iterations = self._solve(hessian, gradient, lower, upper)
        return QpSolution(x=x, status=status, iterations=iterations, solve_time_s=time.perf_counter() - start)

    def _solve(self, hessian, gradient, lower, upper):
        inverse = inverse_factor(hessian)
        if inverse is None:
            return None, QpStatus.NUMERICAL_ERROR, 0
        rows, bounds, equalities = self._one_sided(lower, upper)
        try:
            x, _, _, iterations, _, _ = self._solve_qp(inverse, -gradient, rows.T, bounds, equalities,
                                                       factorized=True)
        except ValueError as error:
            # quadprog's two failures: "constraints are inconsistent, no solution" and "matrix G
            # is not positive definite" (not reached: the factor above exists).
            status = QpStatus.INFEASIBLE if "inconsistent" in str(error) else QpStatus.NUMERICAL_ERROR
            return None, status, 0
        return np.array(x), QpStatus.SOLVED, int(iterations[0])

    def _one_sided(self, lower, upper):
        """The rows C' (equalities first), their bounds b and the number of equalities."""
        m = len(lower)
        equal = lower == upper
        below = np.isfinite(lower) & ~equal
        above = np.isfinite(upper) & ~equal
        picked = np.concatenate([np.flatnonzero(equal), np.flatnonzero(below), m + np.flatnonzero(above)])
        bounds = np.concatenate([lower[equal], lower[below], -upper[above]])
        return self._both[picked], bounds, int(equal.sum())
