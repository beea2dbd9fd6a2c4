"""QP solver backends with one interface: set up once, update and warm-start each step.

A backend solves min 1/2 x'Hx + f'x s.t. lower <= A x <= upper for a fixed sparse A and a
dense H whose values (not sparsity) change every call. Every solve returns a QpSolution whose
status must be checked: an unsolved problem's x is not to be used.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import signal
import time
from collections.abc import Iterator

import numpy as np
import scipy.sparse as sp

from mpc.compiled import kernel
from mpc.errors import MpcInputError


class QpStatus(enum.Enum):
    """The outcome of one QP solve; only SOLVED with a finite x is used as it stands."""

    SOLVED = "solved"
    SOLVED_INACCURATE = "solved_inaccurate"
    MAX_ITERATIONS = "max_iterations"
    INFEASIBLE = "infeasible"
    NUMERICAL_ERROR = "numerical_error"
    # Not returned by a backend: the controller's names for a step whose solver reported
    # "solved" with a NaN/inf x, and for a backend that raised instead of returning.
    NON_FINITE = "non_finite"
    BACKEND_ERROR = "backend_error"


@dataclasses.dataclass(frozen=True)
class QpSolution:
    """One solve: x (n,) the stacked input increments (None without a solution), the status,
    the backend's iteration count and its solve time [s]."""

    x: np.ndarray | None
    status: QpStatus
    iterations: int
    solve_time_s: float

    @property
    def ok(self) -> bool:
        return self.status is QpStatus.SOLVED and self.x is not None and bool(np.isfinite(self.x).all())


class UnknownSolverError(MpcInputError):
    """A QP solver name that is not known or not installed; str(error) is one line."""


@dataclasses.dataclass(frozen=True)
class OsqpSettings:
    """OSQP's absolute and relative tolerances, iteration limit and polishing (OsqpBackend)."""

    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    max_iter: int = 10000
    polishing: bool = False


class OsqpBackend:
    """OSQP 1.x, set up on the first call with the full upper-triangle pattern of H."""

    name = "osqp"

    def __init__(self, constraint_matrix: sp.csc_matrix, *, settings: OsqpSettings = OsqpSettings()) -> None:
        import osqp  # noqa: PLC0415 - imported lazily so other backends need not install it

        self._osqp = osqp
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
            p = sp.csc_matrix((values, self._rows, self._indptr), shape=(n, n))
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
    """

    name = "daqp"

    def __init__(self, constraint_matrix: sp.csc_matrix) -> None:
        import daqp  # noqa: PLC0415
        from scipy.linalg import lapack  # noqa: PLC0415

        self._daqp = daqp
        self._potrf, self._trtri = lapack.dpotrf, lapack.dtrtri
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
        factor, info = self._potrf(hessian, lower=0, clean=1)      # H = R'R, R upper
        # A non-finite H either stops the factorisation (info > 0) or leaves an inf or NaN on
        # R's diagonal (an inf entry of row i makes r_jj NaN for j > i).
        if info != 0 or not _finite_diagonal(factor):
            return None, QpStatus.NUMERICAL_ERROR, 0
        inverse, info = self._trtri(factor, lower=0)
        if info != 0:
            return None, QpStatus.NUMERICAL_ERROR, 0
        n, rows, lag = self._n, self._rows, self._difference_lag
        if lag is None:
            rows[:n] = inverse
            np.matmul(self._general, inverse, out=rows[n:])
        else:
            _difference_rows(inverse, lag, rows)
        v, _, exitflag, info = self._daqp.solve(self._identity, inverse.T @ gradient, rows, upper, lower,
                                                self._sense)
        status = self._keep_active_set(exitflag, info)
        return (None if v is None else inverse @ np.asarray(v)), status, int(info.get("iterations", 0))

    def _solve_as_given(self, hessian, gradient, lower, upper):
        x, _, exitflag, info = self._daqp.solve(np.ascontiguousarray(hessian), np.ascontiguousarray(gradient),
                                                self._general, upper, lower, self._sense)
        status = self._keep_active_set(exitflag, info)
        return (None if x is None else np.array(x)), status, int(info.get("iterations", 0))

    def _keep_active_set(self, exitflag, info) -> QpStatus:
        status = _DAQP_STATUS.get(int(exitflag), QpStatus.NUMERICAL_ERROR)
        if status is QpStatus.SOLVED:
            # Keep the active set as the next warm start: bit 1 marks an active inequality,
            # bit 2 that it is active at its lower bound (negative multiplier).
            _active_set(np.asarray(info["lam"], dtype=float), self._sense)
        else:
            self._sense[:] = 0
        return status


@kernel
def _finite_diagonal(matrix):
    """np.isfinite(matrix.diagonal()).all() of a square matrix."""
    for i in range(matrix.shape[0]):
        if not np.isfinite(matrix[i, i]):
            return False
    return True


@kernel
def _difference_rows(inverse, lag, rows):
    """rows = [R^-1; D R^-1] for D the difference matrix of lag k: R^-1's first k rows, then
    row j minus row j - k (the same subtractions as numpy's)."""
    n = inverse.shape[0]
    for i in range(n):
        for j in range(n):
            rows[i, j] = inverse[i, j]
    for i in range(n):
        for j in range(n):
            rows[n + i, j] = inverse[i, j] if i < lag else inverse[i, j] - inverse[i - lag, j]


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

SOLVERS = ("osqp", "daqp")
# The backend a controller uses unless told: DAQP solved every QP OSQP solved and the hard ones
# OSQP gave up on (max_iter), exactly, in about a sixth of OSQP's solve time (BENCHMARKS.md,
# issue 11).
DEFAULT_SOLVER = "daqp"


def make_backend(name: str, constraint_matrix: sp.csc_matrix, *, osqp_settings: OsqpSettings = OsqpSettings()):
    """Backend by name; raises UnknownSolverError listing the accepted names.

    osqp_settings: OSQP's stopping tolerances and iteration cap (ignored by DAQP, which is exact).
    """
    if name == "osqp":
        return OsqpBackend(constraint_matrix, settings=osqp_settings)
    if name == "daqp":
        return DaqpBackend(constraint_matrix)
    raise UnknownSolverError(f"solver: unknown {name!r}; accepted: {', '.join(SOLVERS)}")
