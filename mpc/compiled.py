"""The decorator of the MPC's compiled kernels, and what a kernel may compute.

Why compiled: an MPC step does ~100 elementwise operations on arrays of 6-60 numbers (the
Jacobians along the horizon, the references), and numpy's ~1 us per call then costs 10-50x
the arithmetic (BENCHMARKS.md). A numba kernel does the same arithmetic in one call.

What stays numpy's: every transcendental function (sin, cos, tan, atan, atan2, exp, expm1).
numba's math library rounds differently from numpy's in the last bit for atan2, exp, expm1,
tan and atan (measured: 5-7 % of random arguments), and numpy's own result is the same for
any length or stride of array. So a kernel takes those values from numpy and does only IEEE
arithmetic (+ - * /, abs, sqrt, comparisons, copies), in the order of the numpy expression it
replaced: its results are the same to the bit. When the kernels came in, whole runs (4 MPCs,
both plants, both lag models, printed equations, recorded and OpenDRIVE roads, the EKF, the
baselines, `reproduce --plant both`) were compared with the numpy code's: identical.
tests/test_compiled.py keeps the property: runs with every kernel interpreted from its Python
source equal the compiled runs bit for bit, and the kernels follow numpy's rules for ties,
signed zeros and NaN.

Settings: cache=True compiles a kernel once per change of its source (into __pycache__);
error_model="numpy" makes 0/0 a NaN, as in numpy, not a ZeroDivisionError; no fastmath,
which would let the compiler reorder or fuse (FMA) the operations.
"""

from __future__ import annotations

import numba

kernel = numba.njit(cache=True, error_model="numpy", nogil=True)

__all__ = ["kernel"]
