"""QP solver backends with one interface: set up once, update and warm-start each step.

A backend solves min 1/2 x'Hx + f'x s.t. lower <= A x <= upper for a fixed A and a
dense H whose values (not sparsity) change every call. Every solve returns a QpSolution whose
status must be checked: an unsolved problem's x is not to be used. One module a backend
(osqp_backend, daqp_backend, quadprog_backend, proxqp_backend), each importing its solver's
package only when it is made; the registry names them and makes one.
"""

from mpc.solvers.daqp_backend import DaqpBackend
from mpc.solvers.osqp_backend import OsqpBackend, OsqpSettings
from mpc.solvers.proxqp_backend import ProxqpBackend
from mpc.solvers.quadprog_backend import QuadprogBackend
from mpc.solvers.registry import (
    ALL_SOLVERS,
    DEFAULT_SOLVER,
    OPTIONAL_SOLVERS,
    SOLVERS,
    installed_solvers,
    make_backend,
)
from mpc.solvers.solution import QpSolution, QpStatus, UnknownSolverError

__all__ = ["ALL_SOLVERS", "DEFAULT_SOLVER", "OPTIONAL_SOLVERS", "SOLVERS", "DaqpBackend", "OsqpBackend",
           "OsqpSettings", "ProxqpBackend", "QpSolution", "QpStatus", "QuadprogBackend", "UnknownSolverError",
           "installed_solvers", "make_backend"]
