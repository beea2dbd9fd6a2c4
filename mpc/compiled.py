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
which would let the compiler reorder or fuse (FMA) the operations. A long kernel is split
into named steps (`step`), which numba inlines into the kernels that call them.
"""

from __future__ import annotations

import os
import stat
import sys
import tempfile

import numba

_OPTIONS = dict(error_model="numpy", nogil=True)
_cached = numba.njit(cache=True, **_OPTIONS)
_uncached = numba.njit(cache=False, **_OPTIONS)
_cached_step = numba.njit(cache=True, inline="always", **_OPTIONS)
_uncached_step = numba.njit(cache=False, inline="always", **_OPTIONS)
# numba's words when neither the package's __pycache__ nor the user's cache folder is writable
# (an install owned by another user, a read-only home): then a folder of the user's own in the
# temporary directory, else no cache at all (said once).
_NO_LOCATOR = "no locator available"
_said_uncached: list[bool] = []


def kernel(function):
    """numba.njit with the settings above; where no cache folder is writable, the kernel is
    compiled in every process instead (a few seconds at the first run's start), said once."""
    return _compiled(function, cached=_cached, uncached=_uncached)


def step(function):
    """A kernel that is one named step of other kernels: numba inlines it into each kernel that
    calls it (inline="always", in numba's own IR, before LLVM sees it). Inlining moves no
    operation: the results are the same to the bit. Callable from Python too, like any kernel.

    A step that writes into arrays it is handed is best straight-line code, the branches and
    loops left to its caller: numba counts references to an array handed on, and its pruning
    pass removes that counting only where no branch intervenes. Measured on the lag model's
    Jacobian kernel (mpc.lag_kernels._fill, 24 points), against it written in one piece: its
    steps as plain kernels (called) 1.3x the time, inlined with branches inside 1.1x, inlined
    and straight-line 0.95x; a step holding the Euler loops made the dynamic bicycle's
    Jacobian kernel 1.1-1.8x slower, so those loops stay in the kernels.
    """
    return _compiled(function, cached=_cached_step, uncached=_uncached_step)


def _compiled(function, *, cached, uncached):
    try:
        return cached(function)
    except RuntimeError as exc:
        if _NO_LOCATOR not in str(exc):
            raise
    if not numba.config.CACHE_DIR and _use_temporary_cache():
        try:
            return cached(function)
        except RuntimeError as exc:
            if _NO_LOCATOR not in str(exc):
                raise
    if not _said_uncached:
        _said_uncached.append(True)
        sys.stderr.write("note: no writable cache folder for the compiled MPC kernels (set NUMBA_CACHE_DIR to "
                         "one); they are compiled anew in each process\n")
    return uncached(function)


def _use_temporary_cache() -> bool:
    """Point numba's cache at a folder of this user's own in the temporary directory (a
    read-only install whose user has no writable home): True when it is there. A folder that is
    not this user's, or open to others, is not used: numba loads pickled code from its cache."""
    folder = os.path.join(tempfile.gettempdir(), f"mpc-numba-cache-{os.getuid()}")
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
        info = os.lstat(folder)
    except OSError:
        return False
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid() or info.st_mode & 0o077:
        return False
    numba.config.CACHE_DIR = folder
    return True


__all__ = ["kernel", "step"]
