"""A run's figures drawn by figure workers (rcvsim.review.run_figures, `python -m rcvsim run`):
the same files as drawn in the command's own process, failures reported as there."""

from __future__ import annotations

import concurrent.futures
import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import build_world
from rcvsim.review import run_figures
from rcvsim.review.run_figures import RoadFacts, RunFigureData, ScenarioFacts, draw_jobs, run_figure_jobs
from rcvsim.util.files import OutputError
from rcvsim.util.locations import child_pythonpath
from rcvsim.util.workers import WorkerPool

REPO = Path(__file__).resolve().parents[1]
FIGURES = ["summary.png", "fig4_*.png"]


@pytest.fixture(scope="module")
def run():
    scenario = load_scenario("uturn", overrides=["duration_s=1.5"])
    world = build_world(scenario=scenario, controller="dynamic-4ws", plant="bicycle")
    return world.run(seed=None), scenario, world.road.centreline.points_xy


@pytest.fixture(scope="module")
def pool():
    pool = WorkerPool(workers=2, initializer=run_figures.start_figure_worker, preload=run_figures.PRELOAD)
    yield pool.executor
    pool.stop()


def _data(run, run_dir: Path) -> RunFigureData:
    result, scenario, path_xy = run
    run_dir.mkdir()
    facts = ScenarioFacts(name=scenario.name, speed_mps=scenario.speed_mps,
                          road=RoadFacts(width_m=scenario.road.width_m))
    return RunFigureData(trace=result.trace.finished(), run_dir=run_dir, scenario=facts, controller="dynamic-4ws",
                         plant="bicycle", metrics=dict(result.metrics, status=result.status), path_xy=path_xy)


def _bytes(run_dir: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(run_dir.iterdir())}


def test_workers_draw_the_same_files_as_the_command_itself(run, pool, tmp_path):
    """Bit for bit: the same drawing code on the same data on one machine."""
    here, there = _data(run, tmp_path / "here"), _data(run, tmp_path / "there")
    assert draw_jobs(run_figure_jobs(here)) == (FIGURES, [])
    assert draw_jobs(run_figure_jobs(there), executor=pool) == (FIGURES, [])
    assert len(_bytes(here.run_dir)) == 10 and _bytes(here.run_dir) == _bytes(there.run_dir)


def test_a_job_the_pool_cannot_take_is_drawn_by_the_command(run, tmp_path):
    closed = concurrent.futures.ThreadPoolExecutor(max_workers=1)
    closed.shutdown()
    data = _data(run, tmp_path / "run")
    assert draw_jobs(run_figure_jobs(data), executor=closed) == (FIGURES, [])
    assert len(_bytes(data.run_dir)) == 10


def test_a_figure_that_cannot_be_drawn_is_a_note_from_a_worker(run, pool, tmp_path):
    data = _data(run, tmp_path / "run")
    broken = dataclasses.replace(data, path_xy=[1.0, 2.0, 3.0])    # not (N, 2): both writers refuse it
    written, notes = draw_jobs(run_figure_jobs(broken), executor=pool)
    assert written == [] and len(notes) == 2
    assert notes[0].startswith("summary.png: not drawn (") and notes[1].startswith("fig4_*.png: not drawn (")


def test_a_file_that_cannot_be_written_is_raised_once_every_job_has_ended(run, pool, tmp_path):
    data = _data(run, tmp_path / "run")
    (data.run_dir / "fig4_08_ax.png").mkdir()         # os.replace onto a directory fails
    with pytest.raises(OutputError, match=r"fig4_08_ax.png: not written \("):
        draw_jobs(run_figure_jobs(data), executor=pool)
    names = {p.name for p in data.run_dir.iterdir()}
    assert not [n for n in names if n.endswith(".tmp")]
    assert len(names) == 10        # the other nine figures, and the directory in the way


def test_python_m_rcvsim_run_writes_the_figures_main_writes(tmp_path):
    args = ["run", "uturn", "--plant", "bicycle", "--quiet", "--set", "duration_s=0.6"]
    env = dict(os.environ, PYTHONPATH=child_pythonpath(os.environ.get("PYTHONPATH")))
    done = subprocess.run([sys.executable, "-m", "rcvsim", *args, "--out", str(tmp_path / "m")], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and done.stderr == ""
    from rcvsim.cli import main

    assert main([*args, "--out", str(tmp_path / "main")]) == 0
    png = {name: data for name, data in _bytes(tmp_path / "main").items() if name.endswith(".png")}
    assert len(png) == 10 and {n: d for n, d in _bytes(tmp_path / "m").items() if n.endswith(".png")} == png


def test_figure_workers_only_where_a_core_is_free(monkeypatch):
    """On a busy machine the pool's processes cost more than they save: no pool."""
    import rcvsim.cli

    monkeypatch.setattr(rcvsim.cli.os, "sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.setattr(rcvsim.cli.os, "getloadavg", lambda: (2.1, 0.0, 0.0))
    assert rcvsim.cli._figure_pool() is None
    monkeypatch.setattr(rcvsim.cli.os, "sched_getaffinity", lambda pid: {0})
    monkeypatch.setattr(rcvsim.cli.os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert rcvsim.cli._figure_pool() is None
    monkeypatch.setattr(rcvsim.cli.os, "sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.setattr(rcvsim.cli.os, "getloadavg", lambda: (1.9, 0.0, 0.0))
    pool = rcvsim.cli._figure_pool()
    try:
        assert isinstance(pool, WorkerPool)
    finally:
        pool.stop()
