"""The OSQP backend: an operator-splitting solver that stops at its tolerance."""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import time
from collections.abc import Iterator

import numpy as np

from mpc.solvers.solution import QpSolution, QpStatus


@dataclasses.dataclass(frozen=True)
class OsqpSettings:
    """OSQP's absolute and relative tolerances, iteration limit and polishing (OsqpBackend)."""

    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    max_iter: int = 10000
    polishing: bool = False


class OsqpBackend:
    """OSQP 1.x, set up on the first call with the full upper-triangle pattern of H."""

    solves_least_distance = False    # takes H and f (DaqpBackend.solve_least_distance)
    name = "osqp"

    def __init__(self, constraint_matrix: np.ndarray, *, settings: OsqpSettings = OsqpSettings()) -> None:
        # OSQP alone takes A (and P) sparse: a controller with another backend imports no
        # scipy.sparse (mpc.solvers.rows says what that saves).
        import osqp  # noqa: PLC0415 - imported lazily so other backends need not install it
        import scipy.sparse as sp  # noqa: PLC0415

        self._osqp = osqp
        self._csc_matrix = sp.csc_matrix
        self._a = sp.csc_matrix(constraint_matrix)
        n = self._a.shape[1]
        cols, rows = np.meshgrid(np.arange(n), np.arange(n))
        upper = rows <= cols
        # CSC order of the upper triangle: column by column, rows ascending.
        self._rows = rows.T[upper.T]
        self._cols = cols.T[upper.T]
        self._indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
        self._flat_upper = self._rows * n + self._cols   # H.ravel() positions of those entries
        self._settings = settings
        self._solver = None

    def solve(self, hessian: np.ndarray, gradient: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> QpSolution:
        values = hessian.reshape(-1).take(self._flat_upper)
        start = time.perf_counter()
        if self._solver is None:
            n = len(gradient)
            p = self._csc_matrix((values, self._rows, self._indptr), shape=(n, n))
            self._solver = self._osqp.OSQP()
            s = self._settings
            self._solver.setup(p, gradient, self._a, lower, upper, verbose=False,
                               warm_starting=True, polishing=s.polishing, eps_abs=s.eps_abs,
                               eps_rel=s.eps_rel, max_iter=s.max_iter)
        else:
            self._solver.update(Px=values, q=gradient, l=lower, u=upper)
        with _sigint_held():
            result = self._solver.solve(raise_error=False)
        elapsed = time.perf_counter() - start
        if int(result.info.status_val) == _OSQP_SIGINT:
            # Another thread took the SIGINT during the solve; hand the interrupt back to Python.
            raise KeyboardInterrupt
        status = _OSQP_STATUS.get(int(result.info.status_val), QpStatus.NUMERICAL_ERROR)
        x = None if result.x is None else np.array(result.x)
        return QpSolution(x=x, status=status, iterations=int(result.info.iter), solve_time_s=elapsed)


_OSQP_SIGINT = 10


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """Block SIGINT in this thread for one OSQP solve.

    OSQP installs its own SIGINT handler while it solves: it swallows the signal, prints
    "Solver interrupted" on stdout (whatever `verbose` says) and returns a status. Held blocked,
    the signal stays pending and reaches Python's handler right after the solve (which lasts
    at most max_iter iterations), so the caller's policy (e.g. the CLI's) applies. Only this
    thread is masked: a process-directed SIGINT can still reach OSQP through a thread that does
    not block it (`python -m rcvsim` blocks SIGINT in every thread and takes it with a watcher,
    rcvsim.util.signals.route_signals_to_main_thread).
    """
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


_OSQP_STATUS = {  # osqp.SolverStatus values in OSQP 1.x
    1: QpStatus.SOLVED,
    2: QpStatus.SOLVED_INACCURATE,
    3: QpStatus.INFEASIBLE,
    4: QpStatus.INFEASIBLE,
    5: QpStatus.INFEASIBLE,
    6: QpStatus.INFEASIBLE,
    7: QpStatus.MAX_ITERATIONS,
    8: QpStatus.MAX_ITERATIONS,
}
