"""H = R'R (R upper triangular) and R^-1, with LAPACK: the form DAQP's least-distance problem
and quadprog's factorized call take instead of H, and the check that H is positive definite."""

from __future__ import annotations

import numpy as np

from mpc.compiled import kernel


def inverse_factor(hessian: np.ndarray) -> np.ndarray | None:
    """R^-1, or None where H is not positive definite or not finite."""
    factor = upper_factor(hessian)
    if factor is None:
        return None
    from scipy.linalg import lapack  # noqa: PLC0415 - see upper_factor

    inverse, info = lapack.dtrtri(factor, lower=0, overwrite_c=1)   # factor is ours: no copy
    return inverse if info == 0 else None


def upper_factor(hessian: np.ndarray) -> np.ndarray | None:
    """R, or None where H is not positive definite or not finite."""
    # scipy.linalg on the first call, not when a controller is made (~0.1 s of a process that
    # loads no compiled kernel, mpc.solvers.rows): DAQP's usual step never factors H
    # (mpc.condensed.QpBuilder.least_distance), only a QP it does not solve that way does.
    from scipy.linalg import lapack  # noqa: PLC0415

    factor, info = lapack.dpotrf(hessian, lower=0, clean=1)      # H = R'R, R upper
    # A non-finite H either stops the factorisation (info > 0) or leaves an inf or NaN on
    # R's diagonal (an inf entry of row i makes r_jj NaN for j > i).
    return factor if info == 0 and _finite_diagonal(factor) else None


@kernel
def _finite_diagonal(matrix):
    """np.isfinite(matrix.diagonal()).all() of a square matrix."""
    for i in range(matrix.shape[0]):
        if not np.isfinite(matrix[i, i]):
            return False
    return True
