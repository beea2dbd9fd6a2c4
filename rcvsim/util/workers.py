"""Worker processes of rcvsim (a sweep's local pool): how a pool is started
and stopped, and what a worker sets first.

Standard library only, so a worker's set-up runs before numpy or any BLAS is loaded: on a
machine with N cores, N workers with N BLAS threads each would oversubscribe it N-fold.
"""

from __future__ import annotations

import concurrent.futures as futures
import multiprocessing
import os
import signal

# Every BLAS/OpenMP runtime numpy, scipy, OSQP or MuJoCo may load reads one of these.
BLAS_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
            "BLIS_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1"}


def prepare_worker(*, parent_pid: int | None) -> None:
    """SIGINT stays blocked in every thread: Ctrl-C on a terminal reaches the whole process
    group, and the parent decides what an interruption does (it kills the workers; no C
    library's own handler, e.g. OSQP's, may turn it into a wrong result). SIGTERM and SIGKILL
    end a worker at once. parent_pid: the worker ends when that process is gone
    (rcvsim.util.orphans: a SIGKILLed parent runs no clean-up of its own)."""
    if parent_pid is not None:
        from rcvsim.util.orphans import die_with_parent

        die_with_parent(parent_pid=parent_pid)
    os.environ.update(BLAS_ENV)
    signal.pthread_sigmask(signal.SIG_SETMASK, {signal.SIGINT})
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def start_pool(*, workers: int, initializer, initargs: tuple = (),
               started: int | None = None) -> futures.ProcessPoolExecutor:
    """A spawn process pool of up to `workers` processes, `started` of them (default all) started
    now: each runs `initializer` as it starts, e.g. its imports, while the caller goes on with
    its own set-up; the executor starts the others as items come while none is idle.

    spawn: a fresh interpreter per worker, so no lock or thread state of the parent (BLAS pools,
    the signal watcher) is copied half-way as with fork. Started from the calling thread, which
    must live as long as the workers (rcvsim.util.orphans), with SIGINT and SIGTERM unblocked:
    the children inherit the mask, and under `python -m rcvsim` the main thread blocks both
    (rcvsim.util.signals), so a kill or Ray's shutdown would not reach them."""
    pool = futures.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                       initializer=initializer, initargs=initargs)
    mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGINT, signal.SIGTERM))
    try:
        # The executor starts a worker for each item submitted while none is idle, up to its
        # max_workers: these items start `started` of them now.
        for _ in range(workers if started is None else min(started, workers)):
            pool.submit(os.getpid)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    return pool


def stop_pool(pool: futures.ProcessPoolExecutor) -> None:
    """Stop a pool at once, its running items abandoned; idempotent. SIGKILLs this process's
    multiprocessing children (the workers block SIGINT, prepare_worker; they hold no files
    between items): an idle worker's own exit, its interpreter's teardown, took 0.4-0.65 s."""
    pool.shutdown(wait=False, cancel_futures=True)
    for process in multiprocessing.active_children():
        process.kill()
    for process in multiprocessing.active_children():
        process.join(timeout=5)
    # Its workers gone, the executor's manager thread ends at once: waiting for it here keeps
    # the interpreter's exit hook from waking it through a pipe it is closing (issue 24 campaign:
    # an "OSError: Bad file descriptor" traceback after a spec refused with the pool started).
    pool.shutdown(wait=True)
