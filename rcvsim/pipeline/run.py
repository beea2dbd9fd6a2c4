"""One built world run and its run directory written: the one path of `rcvsim run`, a sweep's
row (rcvsim.studies.sweep.worker) and the API's write_run_dir.

The order is the same for every caller: the directory is prepared (and locked) before
anything is simulated, so a bad --out costs no run; the recorders are made for it; the run;
then the files, metrics.json last (rcvsim.pipeline.session.write_run). What a failure leaves
behind: nothing new (an empty directory made for the run is removed, a recorder's partial file
too), and a directory another command holds is never touched.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path as FilePath
from typing import TYPE_CHECKING

from rcvsim.loop.runner import RunRecorder, RunResult
from rcvsim.pipeline.session import World, prepare_run_dir, write_run
from rcvsim.util.files import OutputError
from rcvsim.util.out_lock import lock_out

if TYPE_CHECKING:
    import concurrent.futures


@dataclasses.dataclass(frozen=True)
class WrittenRun:
    """A finished run and what was written of it."""

    result: RunResult
    run_dir: FilePath | None          # None: nothing was written (run_and_write without a directory)
    written: tuple[str, ...] = ()     # the names written, metrics.json first (write_run's order)
    # One line each, for the user: figures not drawn, the recorders' own, the controller's clipping.
    warnings: tuple[str, ...] = ()


def run_and_write(*, world: World, run_dir: FilePath | None, overwrite: bool, seed: int | None = None,
                  controller: str | None = None, lock: bool = False,
                  observers: Callable[[FilePath], Sequence[RunRecorder]] | None = None,
                  progress: Callable[[float], None] | None = None,
                  stop_requested: Callable[[], bool] | None = None,
                  before_run: Callable[[Sequence[RunRecorder]], None] | None = None,
                  after_run: Callable[[], None] | None = None,
                  figure_executor: concurrent.futures.Executor | None = None) -> WrittenRun:
    """Run `world` once and write its run directory.

    run_dir: where the files go (created; refused when non-empty unless overwrite); None runs
    without writing anything. controller: the name in the files (None: the world controller's
    own name; a sweep keeps the spec's string). seed: the sensor-noise seed (None: the
    scenario's). lock: hold rcvsim.util.out_lock on run_dir while the run and its files are
    made (`rcvsim run`; a sweep locks its whole --out instead). observers: makes the recorders
    for the prepared run_dir (they may write beside the other files); they are finished before
    metrics.json, aborted on any failure. progress, stop_requested: as for World.run.
    before_run: called with the recorders once the directory is ready, right before the run;
    it may raise to abandon the run (everything made so far is cleaned up). after_run: called
    once when the run phase is left, normally or not, before any file is written or cleaned up.
    figure_executor: draws the figures in its workers (write_run). The world is closed whatever
    happens.
    """
    made: Sequence[RunRecorder] = ()
    out_lock, owned = None, False
    try:
        if run_dir is not None:
            run_dir = prepare_run_dir(run_dir, overwrite=overwrite)
            out_lock = lock_out(run_dir, what="run") if lock else None
            owned = True
            made = _made(observers, run_dir)
        if before_run is not None:
            before_run(made)
        result = world.run(seed=seed, progress=progress, observers=made, stop_requested=stop_requested)
    except BaseException:
        if after_run is not None:
            after_run()
        world.close()       # idempotent: World.run closed it already if it got that far
        if owned:           # not a directory that could not be made, nor another command's
            _abort(made)
            _remove_if_empty(run_dir)
        if out_lock is not None:
            out_lock.release()
        raise
    if after_run is not None:
        after_run()
    if run_dir is None:
        return WrittenRun(result=result, run_dir=None)
    try:
        written, warnings = write_outputs(result, run_dir, world=world, controller=controller, seed=seed,
                                          observers=made, figure_executor=figure_executor)
    finally:
        if out_lock is not None:
            out_lock.release()
    return WrittenRun(result=result, run_dir=run_dir, written=tuple(written), warnings=tuple(warnings))


def write_outputs(result: RunResult, run_dir: FilePath, *, world: World, controller: str | None = None,
                  seed: int | None = None, observers: Sequence[RunRecorder] = (),
                  figure_executor: concurrent.futures.Executor | None = None) -> tuple[list[str], list[str]]:
    """Write a finished run of `world` into the existing run_dir (write_run's files, each
    observer finished before metrics.json); return (names written, warnings). On a failure the
    observers are aborted (no partial recording stays) and the error propagates.
    controller: the name in the files (None: the world controller's own). figure_executor: as for
    write_run."""
    controller = world.controller.name if controller is None else controller
    try:
        written, warnings = write_run(result, run_dir, scenario=world.scenario, controller=controller,
                                      plant=world.plant.name, seed=seed, path_xy=world.road.centreline.points_xy,
                                      before_metrics=[_finisher(o, result) for o in observers],
                                      figure_executor=figure_executor)
    except BaseException:
        _abort(observers)
        raise
    for observer in observers:
        warnings.extend(getattr(observer, "warnings", ()))
    clipping = getattr(world.controller, "clipping_summary", None)
    summary = clipping(len(result.trace)) if clipping is not None else ""
    if summary:
        warnings.append(f"controller {controller}: {summary}")
    return written, warnings


def _made(observers: Callable[[FilePath], Sequence[RunRecorder]] | None, run_dir: FilePath) -> tuple:
    return () if observers is None else tuple(observers(run_dir))


def _abort(observers: Sequence[RunRecorder]) -> None:
    for observer in observers:
        observer.abort()


def _finisher(observer, result: RunResult) -> Callable[[], str | None]:
    """A before-metrics writer (write_run) that closes one recorder (Rerun, video) and returns
    the name it wrote."""
    def finish() -> str | None:
        try:
            target = observer.finish(trace=result.trace, metrics=result.metrics)
        except OSError as exc:   # os.replace names the destination second
            target = exc.filename2 or exc.filename or type(observer).__name__
            raise OutputError(f"{target}: not written ({exc.strerror or exc.__class__.__name__})") from None
        return None if target is None else str(target)
    return finish


def _remove_if_empty(run_dir: FilePath) -> None:
    try:
        if run_dir.is_dir() and not any(run_dir.iterdir()):
            run_dir.rmdir()
    except OSError:
        pass
