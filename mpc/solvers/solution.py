"""What every QP backend returns: the solution, its status, and the error for a backend that
cannot be made."""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

from mpc.compiled import kernel
from mpc.errors import MpcInputError


@kernel
def all_finite(x):
    """np.isfinite(x).all() of a 1-d array, in one compiled call (numpy's takes two, ~2 us)."""
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    return True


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
        return self.status is QpStatus.SOLVED and self.x is not None and all_finite(self.x)


class UnknownSolverError(MpcInputError):
    """A QP solver name that is not known or not installed; str(error) is one line."""
