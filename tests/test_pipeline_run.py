"""rcvsim.pipeline.run: the one run-and-write path of `rcvsim run`, a sweep row and the API."""

from __future__ import annotations

import json

import pytest

from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.run import run_and_write
from rcvsim.pipeline.session import build_world

SHORT = ("duration_s=0.3",)


def _world():
    scenario = load_scenario("sturn", overrides=SHORT)
    return build_world(scenario=scenario, controller="dynamic-4ws", plant="bicycle")


def test_without_a_directory_nothing_is_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run = run_and_write(world=_world(), run_dir=None, overwrite=False)
    assert (run.run_dir, run.written, list(tmp_path.iterdir())) == (None, (), [])
    assert run.result.metrics["steps"] > 0


def test_the_hooks_bracket_the_run_and_metrics_json_names_what_ran(tmp_path):
    calls = []
    run = run_and_write(world=_world(), run_dir=tmp_path / "run", overwrite=False, seed=7,
                        before_run=lambda observers: calls.append(("before", tuple(observers))),
                        after_run=lambda: calls.append(("after",)))
    assert calls == [("before", ()), ("after",)]
    assert run.written[0] == "metrics.json" and "trace.csv" in run.written
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert (metrics["controller"], metrics["plant"], metrics["seed"]) == ("dynamic-4ws", "bicycle", 7)


def test_a_run_abandoned_before_it_starts_leaves_no_directory(tmp_path):
    world, ended, closed = _world(), [], []
    original_close = world.close

    def close():
        closed.append(True)
        original_close()
    world.close = close

    def refuse(observers):
        raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        run_and_write(world=world, run_dir=tmp_path / "run", overwrite=False, before_run=refuse,
                      after_run=lambda: ended.append(True))
    assert not (tmp_path / "run").exists()
    assert ended == [True] and closed


def test_a_non_empty_directory_is_refused_before_the_run(tmp_path):
    from rcvsim.util.config import ScenarioError

    (tmp_path / "old.txt").write_text("x")
    started = []
    with pytest.raises(ScenarioError, match="directory exists and is not empty"):
        run_and_write(world=_world(), run_dir=tmp_path, overwrite=False, before_run=started.append)
    assert started == [] and [p.name for p in tmp_path.iterdir()] == ["old.txt"]
