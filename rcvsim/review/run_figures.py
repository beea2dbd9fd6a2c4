"""A run directory's figures as jobs (summary.png, each fig4_*.png, estimation.png), drawn here
or by figure workers.

`rcvsim run` hands them to worker processes (rcvsim.util.workers.WorkerPool with PRELOAD): the
pool's fork server imports matplotlib and the writers while the command itself imports the
controller, builds the world and runs, and the workers draw the figures side by side: matplotlib's
import (~0.2 s) and half of the drawing (~0.3 s of ~0.6 s for the s-turn) leave the command's
critical path where a second core is free. A job is plain data (the trace's columns, the
scenario's name, speed and road width), so a worker unpickles it without importing the scenario
stack (mpc, numba).

The module imports only the standard library at the top (`rcvsim run` reads PRELOAD before its
own imports); the writers, and matplotlib, are imported when a job is drawn.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path as FilePath
from typing import TYPE_CHECKING

from rcvsim.review.figure_files import THESIS_FILES
from rcvsim.util.files import OutputError
from rcvsim.util.text import cut

if TYPE_CHECKING:
    import concurrent.futures

    import numpy as np

    from rcvsim.loop.trace import TraceColumns

# What the figure pool's fork server imports (rcvsim.review.figure_server).
PRELOAD = ("rcvsim.review.figure_server",)
# Beyond three workers the summary (a third of the drawing) decides the time.
FIGURE_WORKERS_MAX = 3
SUMMARY, THESIS, ESTIMATION = "summary.png", "fig4_*.png", "estimation.png"


@dataclasses.dataclass(frozen=True)
class ScenarioFacts:
    """What the summary shows of the scenario (its title, the paved edges, the speed)."""

    name: str
    speed_mps: float
    road: RoadFacts


@dataclasses.dataclass(frozen=True)
class RoadFacts:
    width_m: float


@dataclasses.dataclass(frozen=True)
class RunFigureData:
    """What every figure of one run is drawn from."""

    trace: TraceColumns
    run_dir: FilePath
    scenario: ScenarioFacts
    controller: str
    plant: str
    metrics: dict
    path_xy: np.ndarray | None


@dataclasses.dataclass(frozen=True)
class FigureJob:
    """One figure file (`figure`) of the group a note names (`name`: SUMMARY, THESIS, ESTIMATION)."""

    name: str
    figure: str
    data: RunFigureData


def import_figure_modules() -> None:
    """The writers, and matplotlib with them (the figure pool's fork server imports them first)."""
    import rcvsim.review.figures  # noqa: F401
    import rcvsim.review.plots  # noqa: F401


def start_figure_worker() -> None:
    """A figure worker's initializer: the writers (the fork server has them already), and the
    cyclic garbage collector off. A worker draws one run's figures and is then killed
    (WorkerPool.stop): the cycles the figures leave (their artists: ~47 000 objects, ~7 MB for
    the s-turn's ten) go with it, where the collector ran ~17 times a figure to find them."""
    import gc

    import_figure_modules()
    gc.disable()


def run_figure_jobs(data: RunFigureData) -> list[FigureJob]:
    """The summary, then the nine thesis figures and, with an estimator's columns, estimation.png
    (an empty trace: the summary only)."""
    jobs = [FigureJob(name=SUMMARY, figure=SUMMARY, data=data)]
    if len(data.trace):
        jobs += [FigureJob(name=THESIS, figure=figure, data=data) for figure in THESIS_FILES]
        if "est_x_m" in data.trace.columns:
            jobs.append(FigureJob(name=ESTIMATION, figure=ESTIMATION, data=data))
    return jobs


def draw_jobs(jobs: Sequence[FigureJob], *,
              executor: concurrent.futures.Executor | None = None) -> tuple[list[str], list[str]]:
    """Draw the jobs; return (the names of the groups drawn whole, in the jobs' order; a note a
    group not drawn). A figure that cannot be drawn is a note, never a lost run; a file that
    cannot be written is an OutputError naming it (raised once every job has ended).

    Without an executor the jobs run in order and a group stops at its first failure. With one
    they run in its workers; a job the pool itself fails (a worker killed, a job it cannot take)
    is drawn here instead."""
    if executor is None:
        notes: dict[str, str | None] = {}
        for job in jobs:
            if notes.get(job.name) is None:
                notes[job.name] = draw(job)
    else:
        notes = _drawn_by(executor, jobs)
    written = [name for name, note in notes.items() if note is None]
    return written, [note for note in notes.values() if note is not None]


def _drawn_by(executor: concurrent.futures.Executor, jobs: Sequence[FigureJob]) -> dict[str, str | None]:
    futures = []
    for job in jobs:
        try:
            futures.append(executor.submit(draw, job))
        except Exception:  # noqa: BLE001 - a pool that cannot take jobs (shut down, broken): drawn here
            futures.append(None)
    notes: dict[str, str | None] = {}
    failure: OutputError | None = None
    for job, future in zip(jobs, futures):
        try:
            note = _result(future, job)
        except OutputError as exc:     # the others still end: a worker stopped mid-write leaves a temporary file
            failure = failure or exc
            continue
        if notes.get(job.name) is None:
            notes[job.name] = note
    if failure is not None:
        raise failure
    return notes


def _result(future: concurrent.futures.Future | None, job: FigureJob) -> str | None:
    if future is not None:
        try:
            return future.result()
        except OutputError:
            raise
        except Exception:  # noqa: BLE001 - draw() returns every drawing failure: this one is the pool's
            pass
    return draw(job)


def draw(job: FigureJob) -> str | None:
    """Draw one job's figure; return None, or the note when it cannot be drawn. Numerical
    warnings while drawing (overflowing axis limits) are the failure's, not news."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            _writer(job)()
    except OutputError:
        raise
    except Exception as exc:  # noqa: BLE001 - matplotlib raises many kinds on absurd data
        return f"{job.name}: not drawn ({exc.__class__.__name__}: {cut(str(exc))})"
    return None


def _writer(job: FigureJob) -> Callable[[], object]:
    # The writers are looked up when drawn (a test may replace one).
    from rcvsim.review import figures, plots

    data = job.data
    if job.name == SUMMARY:
        return lambda: plots.write_summary_plot(
            data.trace, data.run_dir / SUMMARY, scenario=data.scenario, controller=data.controller,
            plant=data.plant, metrics=data.metrics, path_xy=data.path_xy)
    if job.name == THESIS:
        return lambda: figures.write_thesis_figures(
            data.trace, data.run_dir, scenario_name=data.scenario.name, controller=data.controller,
            plant=data.plant, path_xy=data.path_xy, names=(job.figure,))
    from rcvsim.review.estimation_figure import write_estimation_figure

    return lambda: write_estimation_figure(
        data.trace, data.run_dir / ESTIMATION,
        tag=f"{data.scenario.name} · {data.controller} · {data.plant}")
