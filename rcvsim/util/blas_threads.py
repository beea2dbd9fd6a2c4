"""BLAS held to one thread while the closed loop runs.

The controller's matrices are small (Γ'WΓ at Hp 48 / Hc 43 is 129 × 129): a multi-threaded
BLAS gains nothing on them and, when the other cores are busy (sweeps with several workers,
shared machines), waits for them: 15 ms instead of 0.19 ms for that product (issue 11). One
thread per run lets N runs use N cores.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits


def single_threaded_blas():
    """Limit every BLAS loaded in the process to one thread from now on; the returned limiter's
    restore_original_limits() (or leaving it as a context manager) puts the old limits back."""
    return threadpool_limits(limits=1, user_api="blas")
