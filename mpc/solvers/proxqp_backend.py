"""The ProxQP backend (proxsuite): a proximal augmented-Lagrangian method for dense QPs,
stopping at its tolerance."""

from __future__ import annotations

import time

import numpy as np

from mpc.solvers.factor import upper_factor
from mpc.solvers.rows import general_rows
from mpc.solvers.solution import QpSolution, QpStatus

# ProxQP stops when the primal and dual residuals and the duality gap are below EPS_ABS
# (eps_rel 0, ProxQP's default). Its default, residuals only at 1e-5, left answers 4e-5 from
# DAQP's on the bench's QPs (gap 0.05); these agree to ~1e-8.
EPS_ABS = 1e-9
# Its infeasibility tests' tolerances: at ProxQP's 1e-4 it called 16 of the bench's 935 QPs
# (feasible: DAQP and quadprog solve them) infeasible.
EPS_INFEASIBLE = 1e-9
# Outer and inner iteration caps. ProxQP 0.8.0 does not detect an infeasible box-and-rate QP
# (u(0) in [-1, 1] with u(0) - u(-1) >= 5): it runs to the cap, which at its defaults (10000,
# 1500) took 7 s; at these 5 ms. The bench's QPs take 3-25 outer iterations.
MAX_ITER = 1000
MAX_ITER_IN = 50


class ProxqpBackend:
    """proxsuite.proxqp.dense.QP with the identity rows of A = [I; A_general] given as ProxQP's
    box constraints and A_general as its inequalities; set up on the first call, then updated
    (H, f, bounds).

    warm_start: False (the default) starts each call from ProxQP's own initial guess (the
    equality-constrained optimum); True from the previous primal and dual solution, ~4x
    faster on the bench's QPs, but 2 of its 935 answers were then "solved" up to 4e-3 from
    the optimum (objective 2e-5 above it, residuals and gap below EPS_ABS), so it is not used
    unless asked for (bench measures it as proxqp_warm).
    """

    solves_least_distance = False    # takes H and f (DaqpBackend.solve_least_distance)
    name = "proxqp"

    def __init__(self, constraint_matrix: np.ndarray, *, warm_start: bool = False) -> None:
        from proxsuite import proxqp  # noqa: PLC0415 - an optional backend (the qp extra)

        self._proxqp = proxqp
        self._general = general_rows(constraint_matrix, backend="proxqp")
        self._n = self._general.shape[1]
        self._warm_start = warm_start
        self._qp = None

    def solve(self, hessian: np.ndarray, gradient: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> QpSolution:
        start = time.perf_counter()
        if upper_factor(hessian) is None:
            # ProxQP would call a non-convex H's problem solved (a wrong x) and run a NaN or
            # inf H to its iteration cap: an H that is not positive definite is not passed.
            return QpSolution(x=None, status=QpStatus.NUMERICAL_ERROR, iterations=0,
                              solve_time_s=time.perf_counter() - start)
        n = self._n
        bounds = dict(l=lower[n:], u=upper[n:], l_box=lower[:n], u_box=upper[:n])
        if self._qp is None:
            self._set_up(hessian, gradient, bounds)
        else:
            self._qp.update(H=hessian, g=gradient, **bounds)
            self._qp.solve()
        results = self._qp.results
        status = _status(self._proxqp, results.info.status)
        x = np.array(results.x) if status is QpStatus.SOLVED else None
        return QpSolution(x=x, status=status, iterations=int(results.info.iter),
                          solve_time_s=time.perf_counter() - start)

    def _set_up(self, hessian, gradient, bounds) -> None:
        """The QP and its settings, and the first solve."""
        self._qp = self._proxqp.dense.QP(self._n, 0, self._general.shape[0], True)
        settings = self._qp.settings
        settings.eps_abs, settings.max_iter, settings.max_iter_in = EPS_ABS, MAX_ITER, MAX_ITER_IN
        settings.eps_primal_inf = settings.eps_dual_inf = EPS_INFEASIBLE
        settings.check_duality_gap, settings.eps_duality_gap_abs, settings.eps_duality_gap_rel = True, EPS_ABS, 0.0
        settings.verbose = False
        self._qp.init(hessian, gradient, None, None, self._general, **bounds)
        self._qp.solve()
        if self._warm_start:
            # Only now: asked for before the first solve, the warm start from a previous
            # result that does not exist crashes the process (proxsuite 0.8.0).
            settings.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT


def _status(proxqp, value) -> QpStatus:
    out = proxqp.QPSolverOutput
    return {out.PROXQP_SOLVED: QpStatus.SOLVED,
            out.PROXQP_MAX_ITER_REACHED: QpStatus.MAX_ITERATIONS,
            out.PROXQP_PRIMAL_INFEASIBLE: QpStatus.INFEASIBLE,
            out.PROXQP_DUAL_INFEASIBLE: QpStatus.INFEASIBLE,
            # The closest primal-feasible point of an infeasible problem (only with
            # primal_infeasibility_solving, off here): not a solution of the QP asked.
            out.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: QpStatus.INFEASIBLE}.get(value, QpStatus.NUMERICAL_ERROR)
