"""Where sweep rows run: a local process pool or Ray. An engine only decides that; every row is
rcvsim.studies.sweep.worker.run_row, and results come back to the caller's `on_result` in the parent
process (which alone writes files), in completion order.

On an interruption (KeyboardInterrupt in the parent: Ctrl-C, or SIGTERM as the sweep command
maps it) the running rows are abandoned: local workers are killed, Ray tasks cancelled. Their
rows were never written, so a restart runs them again.

The local engine's fork server starts before the rows are known when the caller gives a
LocalPool (the sweep command starts one first thing): it imports what a row runs while the
parent still reads the spec, the workers are its forks, and the parent kills them, idle, once
every row is in (a worker's own exit, its interpreter's teardown, took 0.4-0.65 s).
"""

from __future__ import annotations

import concurrent.futures as futures
import os
import signal
import threading
from collections.abc import Callable, Hashable, Iterable, Sequence
from typing import TYPE_CHECKING, Protocol

from rcvsim.studies.sweep.worker import import_row_modules, run_row
from rcvsim.util.locations import child_pythonpath
from rcvsim.util.workers import BLAS_ENV, WorkerPool

if TYPE_CHECKING:   # the sweep command imports this module before its workers start: nothing heavy
    from rcvsim.studies.sweep.spec import Combination

ENGINES = ("local", "ray")
# How long the parent waits for a result before it looks at signals and progress again: the
# main thread must not block in a lock, where a signal handed over by rcvsim.util.signals' watcher
# thread would wait for the next result.
POLL_S = 0.2
# What the local pool's fork server imports before it forks a worker.
PRELOAD = "rcvsim.studies.sweep.preload"


class EngineError(Exception):
    """The engine lost rows (a worker died, Ray is missing or unreachable); one line."""


OnResult = Callable[[dict], None]
Task = Callable[..., dict]


def run_rows(engine: str, combinations: Sequence[Combination], *, workers: int, on_result: OnResult,
             address: str | None = None, run_root: str | None = None, task: Task = run_row,
             pool: LocalPool | None = None) -> None:
    """run_root: passed to every task call (where run directories go; None: none written).

    task: what runs one item, task(item, run_root) -> dict, a module-level function (workers
    import it); items have an `index`. Sweeps run run_row; `reproduce` its table cells.
    pool: the local engine's workers, already started (LocalPool); None: started here."""
    if not combinations:
        return
    if engine == "local":
        pool = pool or LocalPool(workers=min(workers, len(combinations)))
        _drive(_Pool(pool, task, run_root), combinations, workers=workers, on_result=on_result)
        pool.close()
    elif engine == "ray":
        _run_ray(combinations, workers=workers, on_result=on_result, address=address, run_root=run_root,
                 task=task)
    else:
        raise ValueError(f"engine: unknown {engine!r}; accepted: {', '.join(ENGINES)}")


class _Backend(Protocol):
    """What differs between the engines: how one item is submitted and waited for."""

    def submit(self, item: Combination) -> Hashable:
        """Start one item; returns its handle."""

    def wait(self, handles: list) -> Iterable:
        """The handles finished within POLL_S (maybe none)."""

    def result(self, handle, item: Combination) -> dict:
        """A finished item's row; EngineError when the engine lost it."""

    def abandon(self, handles: list) -> None:
        """Stop the running items (an interruption or a lost row ends the loop)."""


def _drive(backend: _Backend, combinations: Sequence[Combination], *, workers: int, on_result: OnResult) -> None:
    """The one engine loop: keep a few items per worker submitted (the rest wait here), hand
    each finished row to on_result (several finished at once: in index order), and on any
    exception (KeyboardInterrupt included) abandon what is still running."""
    queue = list(reversed(combinations))
    window = 2 * workers            # a few queued rows per worker; the rest wait in the parent
    pending: dict = {}
    try:
        while queue or pending:
            while queue and len(pending) < window:
                combination = queue.pop()
                pending[backend.submit(combination)] = combination
            for handle in sorted(backend.wait(list(pending)), key=lambda h: pending[h].index):
                on_result(backend.result(handle, pending.pop(handle)))
    except BaseException:
        backend.abandon(list(pending))
        raise


class _Pool:
    def __init__(self, pool: LocalPool, task: Task, run_root: str | None) -> None:
        self._pool, self._task, self._run_root = pool, task, run_root

    def submit(self, item: Combination) -> futures.Future:
        try:
            return self._pool.executor.submit(self._task, item, self._run_root)
        except futures.process.BrokenProcessPool:
            # A worker that died starting (it could not run Python, was killed) breaks the pool
            # before any row is handed to it: the same one line as a worker that dies in a row.
            raise EngineError(f"a worker process died before row {item.index} started (killed, out of "
                              f"memory, or it could not start Python)") from None

    def wait(self, handles: list) -> set:
        return futures.wait(handles, timeout=POLL_S, return_when=futures.FIRST_COMPLETED)[0]

    def result(self, handle: futures.Future, item: Combination) -> dict:
        try:
            return handle.result()
        except futures.process.BrokenProcessPool:
            raise EngineError(f"a worker process died while running row {item.index} "
                              f"(killed, or out of memory)") from None

    def abandon(self, handles: list) -> None:
        self._pool.close()


class LocalPool:
    """The local engine's process pool (rcvsim.util.workers.WorkerPool; a context manager:
    close() on leaving): its fork server starts at once and imports what a row runs
    (rcvsim.studies.sweep.preload) while the caller reads the spec; the workers are forked from
    it as rows are submitted."""

    def __init__(self, *, workers: int) -> None:
        self._pool = WorkerPool(workers=workers, initializer=import_row_modules, preload=(PRELOAD,))
        self.executor = self._pool.executor

    def close(self) -> None:
        """Stop the workers (rcvsim.util.workers.WorkerPool.stop); idempotent."""
        self._pool.stop()

    def __enter__(self) -> LocalPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Ray:
    def __init__(self, ray, task: Task, run_root: str | None) -> None:
        self._ray, self._run_root = ray, run_root
        self._remote = ray.remote(num_cpus=1, max_retries=0)(task)

    def submit(self, item: Combination):
        return self._remote.remote(item, self._run_root)

    def wait(self, handles: list) -> list:
        return self._ray.wait(handles, num_returns=1, timeout=POLL_S)[0]

    def result(self, handle, item: Combination) -> dict:
        try:
            return self._ray.get(handle)
        except self._ray.exceptions.RayError as exc:
            raise EngineError(f"Ray lost row {item.index} ({type(exc).__name__})") from None

    def abandon(self, handles: list) -> None:
        for ref in handles:
            self._ray.cancel(ref, force=True)


def _run_ray(combinations: Sequence[Combination], *, workers: int, on_result: OnResult,
             address: str | None, run_root: str | None, task: Task) -> None:
    try:
        import ray
    except ImportError:
        raise EngineError("--engine ray: Ray is not installed (pip install -e '.[ray]')") from None
    env = dict(BLAS_ENV)
    # A local Ray starts its workers from this interpreter; they must import this rcvsim, also
    # when it is not installed (a checkout on PYTHONPATH). A cluster needs rcvsim installed.
    env["PYTHONPATH"] = child_pythonpath(os.environ.get("PYTHONPATH"))
    # ray.init installs its own C-level SIGTERM handler (it logs a stack and exits 1); the
    # caller's handlers come back afterwards, so SIGTERM stops a Ray sweep as a local one.
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
                 log_to_driver=False, configure_logging=False, runtime_env={"env_vars": env})
    except Exception as exc:  # noqa: BLE001 - Ray raises several kinds for a missing cluster
        raise EngineError(f"--engine ray: cannot start or reach Ray ({' '.join(str(exc).split())[:200]})") from None
    finally:
        if threading.current_thread() is threading.main_thread():
            for sig, handler in handlers.items():
                if handler is not None:
                    signal.signal(sig, handler)
    try:
        _drive(_Ray(ray, task, run_root), combinations, workers=workers, on_result=on_result)
    finally:
        ray.shutdown()
