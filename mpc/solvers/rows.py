"""The constraint matrix A of lower <= A x <= upper as the dense backends take it.

mpc.condensed.constraint_matrix gives A as a numpy array, so that making a controller with a
dense backend (DAQP, quadprog, ProxQP) imports no scipy.sparse: ~0.1 s of `python -m rcvsim
sweep`'s own process, which reads the spec and loads no compiled kernel (issue 26). A process
that loads kernels gets scipy.linalg from numba (its BLAS check), and scipy.sparse then adds
~5 ms. OSQP makes its own sparse copy. A scipy.sparse matrix is taken too (its toarray()), so a
caller's own sparse A works with every backend.
"""

from __future__ import annotations

import numpy as np


def dense_rows(matrix) -> np.ndarray:
    """matrix as a C-contiguous float array: a scipy.sparse matrix's toarray(), else the array."""
    dense = matrix.toarray() if hasattr(matrix, "toarray") else matrix
    return np.ascontiguousarray(dense, dtype=float)


def general_rows(matrix, *, backend: str) -> np.ndarray:
    """A_general of A = [I; A_general] (C-contiguous); ValueError naming the backend otherwise."""
    a = dense_rows(matrix)
    n = a.shape[1] if a.ndim == 2 else 0
    if a.ndim != 2 or a.shape[0] < n or not np.array_equal(a[:n], np.eye(n)):
        raise ValueError(f"{backend} backend expects the constraint matrix [I; A_general]")
    return np.ascontiguousarray(a[n:])
