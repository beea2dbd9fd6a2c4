"""Worker processes of rcvsim (a sweep's local pool): how a pool is started
and stopped, and what a worker sets first.

Standard library only, so a worker's set-up runs before numpy or any BLAS is loaded: on a
machine with N cores, N workers with N BLAS threads each would oversubscribe it N-fold.
"""

from __future__ import annotations

import atexit
import concurrent.futures as futures
import contextlib
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Iterator
from multiprocessing import forkserver

# Every BLAS/OpenMP runtime numpy, scipy, OSQP or MuJoCo may load reads one of these.
BLAS_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
            "BLIS_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1"}
# In the environment a WorkerPool starts its fork server with, and nowhere else: the mark that
# the process importing a preload module is that server (end_without_teardown).
FORK_SERVER_MARK = "RCVSIM_FORK_SERVER"


def prepare_worker(*, lifeline=None) -> None:
    """SIGINT stays blocked in every thread: Ctrl-C on a terminal reaches the whole process
    group, and the parent decides what an interruption does (it kills the workers; no C
    library's own handler, e.g. OSQP's, may turn it into a wrong result). SIGTERM and SIGKILL
    end a worker at once. lifeline: the read end of a pipe whose writer only the parent holds;
    the worker ends when it closes (rcvsim.util.orphans: a SIGKILLed parent runs no clean-up)."""
    if lifeline is not None:
        from rcvsim.util.orphans import die_when_closed

        die_when_closed(reader=lifeline)
    os.environ.update(BLAS_ENV)
    signal.pthread_sigmask(signal.SIG_SETMASK, {signal.SIGINT})
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class WorkerPool:
    """A process pool of up to `workers` processes forked from multiprocessing's fork server,
    which starts at once and imports `preload` (with the BLAS thread counts set) while the
    caller goes on with its own set-up. The executor (`executor`) starts a worker for each item
    submitted while none is idle; each runs prepare_worker, then initializer(*initargs). A fork
    of an interpreter that has done the imports costs milliseconds, where a spawned interpreter
    paid them again in every worker (0.3-0.4 s: on a 2-core machine, the second worker's share
    of a short sweep).

    The fork server is a fresh interpreter (spawned) and single-threaded, so no lock or thread
    state of the caller (BLAS pools, the signal watcher) is copied half-way into a worker as a
    fork of the caller would. It starts with SIGINT and SIGTERM unblocked: children inherit the
    mask, and under `python -m rcvsim` the main thread blocks both (rcvsim.util.signals).
    multiprocessing keeps one server a process: a later pool reuses it and the first's imports,
    and it lives, idle, until the process ends (as multiprocessing's resource tracker does).

    The workers are the server's children, not the caller's: each watches a lifeline pipe to
    the caller (prepare_worker) to end with it."""

    def __init__(self, *, workers: int, initializer: Callable[..., None], initargs: tuple = (),
                 preload: tuple[str, ...] = ()) -> None:
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(list(preload))
        mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, (signal.SIGINT, signal.SIGTERM))
        try:
            # The server imports numpy with the BLAS counts (its forks inherit them) and the mark.
            with _environment({**BLAS_ENV, FORK_SERVER_MARK: "1"}):
                forkserver.ensure_running()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        self._lifeline_reader, self._lifeline = context.Pipe(duplex=False)
        self.executor = futures.ProcessPoolExecutor(
            max_workers=workers, mp_context=context, initializer=_start_worker,
            initargs=(self._lifeline_reader, initializer, initargs))

    def stop(self) -> None:
        """Stop the pool at once, its running items abandoned; idempotent. SIGKILLs this
        process's multiprocessing children (the workers block SIGINT, prepare_worker; they hold
        no files between items): an idle worker's own exit, its interpreter's teardown, took
        0.4-0.65 s."""
        self.executor.shutdown(wait=False, cancel_futures=True)
        for process in multiprocessing.active_children():
            process.kill()
        for process in multiprocessing.active_children():
            process.join(timeout=5)
        # Its workers gone, the executor's manager thread ends at once: waiting for it here keeps
        # the interpreter's exit hook from waking it through a pipe it is closing (issue 24 campaign:
        # an "OSError: Bad file descriptor" traceback after a spec refused with the pool started).
        self.executor.shutdown(wait=True)
        self._lifeline.close()
        self._lifeline_reader.close()


def end_without_teardown() -> None:
    """Called by a fork server's preload (rcvsim.studies.sweep.preload, rcvsim.review.figure_server):
    once its caller is gone, the server ends at once (os._exit) instead of tearing its interpreter
    down, ~0.05 s with the preload frozen, during which it still held the caller's stdout and
    stderr (inherited): a reader of them (a pipe, `$(...)`, bench timing a whole sweep command)
    waited for it. The server writes no file and holds nothing to release; the caller ends its
    workers (WorkerPool.stop), which end by os._exit as multiprocessing's children do.

    Only in a server WorkerPool started (FORK_SERVER_MARK set): anywhere else (a test importing
    every module) nothing. The mark is removed, so the server's forks do not inherit it."""
    if os.environ.pop(FORK_SERVER_MARK, None) == "1":
        atexit.register(_exit_at_once)


def _exit_at_once() -> None:
    for stream in (sys.stdout, sys.stderr):
        # A closed or broken stream (its reader gone) must not keep the server from ending.
        with contextlib.suppress(OSError, ValueError, AttributeError):
            stream.flush()
    os._exit(0)


def _start_worker(lifeline, initializer: Callable[..., None], initargs: tuple) -> None:
    prepare_worker(lifeline=lifeline)
    initializer(*initargs)


@contextlib.contextmanager
def _environment(values: dict[str, str]) -> Iterator[None]:
    """os.environ with `values` set, for a child started inside; restored afterwards."""
    saved = {name: os.environ.get(name) for name in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
