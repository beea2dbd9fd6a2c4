"""The QP backends by name: which exist, which one a controller uses unless told, and how one is
made."""

from __future__ import annotations

import importlib.util

import numpy as np

from mpc.solvers.daqp_backend import DaqpBackend
from mpc.solvers.osqp_backend import OsqpBackend, OsqpSettings
from mpc.solvers.proxqp_backend import ProxqpBackend
from mpc.solvers.quadprog_backend import QuadprogBackend
from mpc.solvers.solution import UnknownSolverError

# The backends installed with rcvsim (its dependencies), then the optional ones of the qp extra
# (`pip install -e '.[qp]'`), each with the module it needs.
SOLVERS = ("osqp", "daqp")
OPTIONAL_SOLVERS = ("quadprog", "proxqp")
ALL_SOLVERS = SOLVERS + OPTIONAL_SOLVERS
_MODULES = {"osqp": "osqp", "daqp": "daqp", "quadprog": "quadprog", "proxqp": "proxsuite"}
_PACKAGES = {"osqp": "osqp", "daqp": "daqp", "quadprog": "quadprog", "proxqp": "proxsuite"}
# The backend a controller uses unless told: DAQP solved every QP OSQP solved and the hard ones
# OSQP gave up on (max_iter), exactly, in about a sixth of OSQP's solve time (BENCHMARKS.md,
# issue 11); of the exact backends on the bench's QPs it is also the fastest (issue 26).
DEFAULT_SOLVER = "daqp"


def installed_solvers() -> tuple[str, ...]:
    """The names of ALL_SOLVERS whose package this Python can import."""
    return tuple(name for name in ALL_SOLVERS if importlib.util.find_spec(_MODULES[name]) is not None)


def make_backend(name: str, constraint_matrix: np.ndarray, *, osqp_settings: OsqpSettings | None = None):
    """Backend by name; raises UnknownSolverError listing the accepted names, or saying how to
    install a known one whose package is missing.

    constraint_matrix: A, dense (mpc.condensed.constraint_matrix) or scipy.sparse (mpc.solvers.rows).

    osqp_settings: OSQP's stopping tolerances and iteration cap (OsqpSettings() unless given;
    ignored by the others).
    """
    if name not in ALL_SOLVERS:
        raise UnknownSolverError(f"solver: unknown {name!r}; accepted: {', '.join(ALL_SOLVERS)}")
    if importlib.util.find_spec(_MODULES[name]) is None:
        extra = " (pip install -e '.[qp]')" if name in OPTIONAL_SOLVERS else ""
        raise UnknownSolverError(f"solver: {name!r} needs the package {_PACKAGES[name]}, which is not installed: "
                                 f"pip install {_PACKAGES[name]}{extra}")
    if name == "osqp":
        return OsqpBackend(constraint_matrix, settings=osqp_settings or OsqpSettings())
    if name == "daqp":
        return DaqpBackend(constraint_matrix)
    if name == "quadprog":
        return QuadprogBackend(constraint_matrix)
    return ProxqpBackend(constraint_matrix)
