"""`rcvsim sweep`: spec expansion, one-line errors, identical tables on every engine and worker
count, failing rows recorded, and a sweep killed with SIGTERM finished by a restart."""

from __future__ import annotations

import csv
import io
import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rcvsim.cli import main
from rcvsim.estimation.consistency import ESTIMATION_METRIC_NAMES
from rcvsim.inputs.scenario import load_scenario
from rcvsim.studies.sweep.engines import LocalPool
from rcvsim.studies.sweep.run import SweepProgress, run_sweep
from rcvsim.studies.sweep.spec import METRIC_NAMES, load_sweep_spec
from rcvsim.studies.sweep.worker import run_row
from rcvsim.util.config import ScenarioError
from rcvsim.util.locations import child_pythonpath

REPO = Path(__file__).resolve().parent.parent
# One second of the noisy s-turn on the bicycle: ~0.1 s a row. speed -1 is rejected by the
# scenario, so 4 of the 8 rows are errors; the seeds make the others differ.
SMALL_SPEC = """\
scenario: sturn_noisy
plant: bicycle
set: {duration_s: 5.0}
axes:
  controller: [kinematic-2ws, dynamic-4ws]
  seed: [3, 17]
  speed_mps: [-1.0, 12.0]
metrics: [max_deviation_m, max_abs_ay_mps2]
"""


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _table(out: Path) -> list[dict]:
    """results.csv without the machine's wall time."""
    with open(out / "results.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        assert float(row.pop("wall_time_s")) > 0
    return rows


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[Path, list[dict], dict]:
    """The small sweep on one local worker: (spec file, table, run_sweep's report)."""
    root = tmp_path_factory.mktemp("sweep")
    spec_path = _write(root / "small.yaml", SMALL_SPEC)
    report = run_sweep(load_sweep_spec(spec_path), out_dir=root / "one", workers=1)
    return spec_path, _table(root / "one"), report


def test_the_table_has_a_column_per_axis_and_metric_and_records_rejected_rows(reference):
    _, table, _ = reference
    assert list(table[0]) == ["index", "controller", "seed", "speed_mps", "status", "max_deviation_m",
                              "max_abs_ay_mps2", "left_lane", "error"]
    assert [r["index"] for r in table] == [str(i) for i in range(8)]
    # The last axis varies fastest.
    assert [(r["controller"], r["seed"], r["speed_mps"]) for r in table[:3]] == [
        ("kinematic-2ws", "3", "-1.0"), ("kinematic-2ws", "3", "12.0"), ("kinematic-2ws", "17", "-1.0")]
    for row in table:
        if row["speed_mps"] == "-1.0":
            assert row["status"] == "error"
            assert row["error"] == "--set speed_mps=-1.0: speed_mps: must be > 0, got -1.0"
            assert row["max_deviation_m"] == ""
        else:
            assert row["status"] == "timeout" and row["error"] == ""     # 5 s: the run is cut short
            assert 0 < float(row["max_deviation_m"]) < 0.1
    # The noise seed matters: the same controller and speed give other numbers with another seed.
    assert table[1]["max_abs_ay_mps2"] != table[3]["max_abs_ay_mps2"]


def test_listed_metric_names_are_in_a_real_runs_metrics(reference):
    _, _, report = reference
    ran = [r for r in report["rows"] if r["status"] != "error"]
    missing = [m for m in METRIC_NAMES if m not in ran[0]["metrics"]]
    assert missing == []


def test_summary_groups_over_seeds(reference, tmp_path):
    spec_path, table, _ = reference
    out = spec_path.parent / "one"
    with open(out / "summary.csv", newline="") as handle:
        summary = list(csv.DictReader(handle))
    assert [(g["controller"], g["speed_mps"], g["runs"]) for g in summary] == [
        ("kinematic-2ws", "-1.0", "2"), ("kinematic-2ws", "12.0", "2"),
        ("dynamic-4ws", "-1.0", "2"), ("dynamic-4ws", "12.0", "2")]
    group = summary[1]
    values = [float(r["max_deviation_m"]) for r in table if r["controller"] == "kinematic-2ws"
              and r["speed_mps"] == "12.0"]
    mean = sum(values) / 2
    assert float(group["max_deviation_m_mean"]) == pytest.approx(mean, rel=1e-12)
    assert float(group["max_deviation_m_std"]) == pytest.approx(abs(values[0] - values[1]) / 2 ** 0.5, rel=1e-9)
    assert float(group["max_deviation_m_min"]) == min(values)
    assert (group["error_share"], summary[0]["error_share"]) == ("0.0", "1.0")
    # A column per status: these short runs time out, and say so (issue 28: they showed 0 % everywhere).
    assert group["timeout_share"] == "1.0"
    markdown = (out / "summary.md").read_text()
    assert ("| controller | speed_mps | runs | completed | left lane | off road | diverged | timeout | stalled | "
            "interrupted | controller failed | error | max_deviation_m |") in markdown
    assert "| kinematic-2ws | 12 | 2 | 0 % | 0 % | 0 % | 0 % | 100 % | 0 % | 0 % | 0 % | 0 % |" in markdown
    assert "| kinematic-2ws | -1 | 2 | 0 % | 0 % | 0 % | 0 % | 0 % | 0 % | 0 % | 0 % | 100 % |" in markdown
    assert (out / "max_deviation_m_vs_speed_mps.png").stat().st_size > 1000


def test_two_workers_give_the_same_table(reference, tmp_path):
    spec_path, table, _ = reference
    run_sweep(load_sweep_spec(spec_path), out_dir=tmp_path / "two", workers=2)
    assert _table(tmp_path / "two") == table


def test_ray_gives_the_same_table(reference, tmp_path):
    pytest.importorskip("ray", reason="Ray is not installed (pip install -e '.[ray]')")
    spec_path, table, _ = reference
    run_sweep(load_sweep_spec(spec_path), out_dir=tmp_path / "ray", workers=2, engine="ray")
    assert _table(tmp_path / "ray") == table


def test_resume_trusts_no_row_file_it_cannot_read_as_a_row_of_this_sweep(reference, tmp_path):
    """Row files holding [], null, no status or metrics: null used to stop the restart with an
    AttributeError or KeyError (issue 24); they are run again and the table is the same."""
    import shutil

    spec_path, table, _ = reference
    out = tmp_path / "tampered"
    shutil.copytree(spec_path.parent / "one", out)
    rows = sorted((out / "rows").glob("*.json"))
    for path, text in zip(rows, ("[]", "null", '{"index": 2}', None)):
        if text is None:
            record = json.loads(path.read_text())
            path.write_text(json.dumps({**record, "metrics": None}))
        else:
            path.write_text(text)
    report = run_sweep(load_sweep_spec(spec_path), out_dir=out, workers=1)
    assert report["ran"] == 4 and _table(out) == table


def test_resume_refuses_a_state_file_or_row_that_is_not_one(reference, tmp_path):
    import shutil

    spec_path, _, _ = reference
    spec = load_sweep_spec(spec_path)
    out = tmp_path / "bad_state"
    shutil.copytree(spec_path.parent / "one", out)
    (out / "sweep.json").write_text("[]")
    with pytest.raises(ScenarioError, match=r"sweep.json is not a sweep's state \(a JSON object\); use another --out$"):
        run_sweep(spec, out_dir=out, workers=1)
    out = tmp_path / "dir_row"
    shutil.copytree(spec_path.parent / "one", out)
    (out / "rows" / "000000.json").unlink()
    (out / "rows" / "000000.json").mkdir()
    with pytest.raises(ScenarioError, match=r"rows/000000.json is not a regular file; remove it \(the row runs "
                                            r"again\) or use another --out$"):
        run_sweep(spec, out_dir=out, workers=1)


def test_sigterm_midway_then_restart_runs_only_the_missing_rows(reference, tmp_path):
    spec_path, table, _ = reference
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "rcvsim", "sweep", str(spec_path), "--out", str(out), "--workers", "1"]
    proc = subprocess.Popen(command, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.monotonic() + 60
    # The four error rows take milliseconds; stop once a simulated row is in too.
    while len(list((out / "rows").glob("*.json"))) < 5 if (out / "rows").is_dir() else True:
        assert time.monotonic() < deadline and proc.poll() is None, "the sweep ended before it could be stopped"
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 143, stderr
    assert stderr == (f"error: interrupted by SIGTERM; the finished rows are in {out}/rows/, "
                      f"the same command runs the rest\n")
    kept = {p.name: p.read_bytes() for p in (out / "rows").glob("*.json")}
    assert 5 <= len(kept) < 8 and not (out / "results.csv").exists()
    assert not list(out.glob("**/.*.tmp"))              # no half-written row file
    done = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0] == f"small.yaml: 8 rows ({8 - len(kept)} run now): 4 error, 4 timeout"
    assert {name: (out / "rows" / name).read_bytes() for name in kept} == kept   # not run again
    assert _table(out) == table


def test_a_row_that_raises_is_an_error_row(monkeypatch, reference):
    spec_path, _, _ = reference
    combination = load_sweep_spec(spec_path).combinations()[1]

    def explode(_, *, run_root):
        raise RuntimeError("solver\nexploded")
    monkeypatch.setattr("rcvsim.studies.sweep.worker._simulate", explode)
    row = run_row(combination)
    assert (row["index"], row["status"], row["error"], row["metrics"]) == (
        1, "error", "RuntimeError: solver exploded", {})


def test_workers_run_blas_on_one_thread(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "4")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "4")
    with LocalPool(workers=1) as pool:
        seen = pool.executor.submit(os.getenv, "OMP_NUM_THREADS").result(), \
            pool.executor.submit(os.getenv, "OPENBLAS_NUM_THREADS").result()
    assert seen == ("1", "1")
    assert os.environ["OMP_NUM_THREADS"] == "4"      # the caller's own environment is left as it was


def test_generated_axes(tmp_path):
    spec = load_sweep_spec(_write(tmp_path / "s.yaml", """\
scenario: sturn
plant: bicycle
axes:
  mpc.hp: {start: 10, stop: 30, step: 10}
  speed_mps: {start: 0.1, stop: 0.35, step: 0.1}
  road.friction: {linspace: [0.5, 1.0, 6]}
  noise.sigma.x_m: {uniform: [0.01, 0.02], n: 3, seed: 4}
  seed: {integers: [0, 99], n: 2, seed: 1}
metrics: [max_deviation_m]
"""))
    axes = dict(spec.axes)
    assert axes["mpc.hp"] == (10, 20, 30)
    assert axes["speed_mps"] == (0.1, 0.2, 0.3)
    assert axes["road.friction"] == (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    draws = axes["noise.sigma.x_m"]
    assert len(draws) == 3 and all(0.01 <= v < 0.02 for v in draws)
    assert draws == dict(load_sweep_spec(tmp_path / "s.yaml").axes)["noise.sigma.x_m"]   # seeded
    assert len(set(axes["seed"])) == 2 and all(0 <= s <= 99 for s in axes["seed"])
    assert spec.group_by == ("mpc.hp", "speed_mps", "road.friction", "noise.sigma.x_m")
    combos = spec.combinations()
    assert len(combos) == 3 * 3 * 6 * 3 * 2
    assert combos[0].overrides == ("mpc.hp=10", "speed_mps=0.1", "road.friction=0.5",
                                   f"noise.sigma.x_m={draws[0]!r}")
    # No controller axis: the scenario's default (its first tuning), as `run` picks it.
    assert (combos[0].controller, combos[0].plant, combos[0].seed) == (
        load_scenario("sturn").default_controller, "bicycle", axes["seed"][0])


@pytest.mark.parametrize("body,expected", [
    ("scenario: sturn\naxes: {speed_mps: [8]}\nmetrics: [max_deviation_m]\nworkers: 2\n",
     "s.yaml: workers: unknown key; accepted: scenario, plant, controller, set, axes, metrics, group_by, figures, "
     "write_runs"),
    ("scenario: sturn\naxes: {speed_mps: [8]}\nmetrics: [max_dev]\n",
     "s.yaml: metrics[0]: unknown metric 'max_dev'; accepted: " + ", ".join(METRIC_NAMES + ESTIMATION_METRIC_NAMES)),
    ("scenario: sturn\naxes: {speed_mps: {start: 8, stop: 4, step: 1}}\nmetrics: [max_deviation_m]\n",
     "s.yaml: axes.speed_mps.step: must step from start towards stop, got 1"),
    ("scenario: sturn\naxes: {controller: [lqr]}\nmetrics: [max_deviation_m]\n",
     "s.yaml: axes.controller[0]: unknown 'lqr'; accepted: kinematic-2ws, dynamic-2ws, kinematic-4ws, "
     "dynamic-4ws, pure-pursuit, stanley or MODULE:NAME / FILE.py:NAME for a plug-in"),
    ("scenario: sturn\naxes: {seed: [1, 1]}\nmetrics: [max_deviation_m]\n",
     "s.yaml: axes.seed: 1 is listed twice"),
    ("scenario: sturn\nset: {speed_mps: -3}\naxes: {seed: [1]}\nmetrics: [max_deviation_m]\n",
     "s.yaml: --set speed_mps=-3: speed_mps: must be > 0, got -3"),
    ("scenario: nosuch.yaml\naxes: {seed: [1]}\nmetrics: [max_deviation_m]\n",
     "s.yaml: {dir}/nosuch.yaml: scenario file not found"),
    # Generated axes that overflowed or tried to allocate terabytes (issue 24).
    ("scenario: sturn\naxes: {speed_mps: {start: 0, stop: 1, step: 1.0e-320}}\nmetrics: [max_deviation_m]\n",
     "s.yaml: axes.speed_mps: more than 10000 values (inf steps)"),
    ("scenario: sturn\naxes: {speed_mps: {linspace: [-1.0e+308, 1.0e+308, 3]}}\nmetrics: [max_deviation_m]\n",
     "s.yaml: axes.speed_mps.linspace[0]: must be >= -1e+12, got -1e+308"),
    ("scenario: sturn\naxes: {speed_mps: {uniform: [1, 1.0e+308], n: 3, seed: 1}}\nmetrics: [max_deviation_m]\n",
     "s.yaml: axes.speed_mps.uniform[1]: must be <= 1e+12, got 1e+308"),
    ("scenario: sturn\naxes: {seed: {integers: [0, 1000000000000], n: 3, seed: 1}}\nmetrics: [max_deviation_m]\n",
     "s.yaml: axes.seed.integers: spans 1000000000001 integers; at most 1000000 (they are drawn from a list "
     "held in memory)"),
], ids=["unknown-key", "unknown-metric", "bad-range", "bad-controller", "duplicate", "bad-base", "no-scenario",
        "tiny-step", "huge-linspace", "huge-uniform", "huge-integers"])
def test_bad_spec_is_one_line_and_exit_2(body, expected, tmp_path, capsys):
    spec = _write(tmp_path / "s.yaml", body)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    line = f"error: {expected.format(dir=tmp_path)}"
    assert err == (line if len(line) <= 300 else line[:299] + "…") + "\n"     # the CLI's line limit
    assert not (tmp_path / "out").exists()


def test_a_changed_spec_is_refused_on_restart(tmp_path, capsys):
    out = tmp_path / "out"
    first = "scenario: sturn\nplant: bicycle\nset: {duration_s: 0.1}\naxes: {seed: [1]}\nmetrics: [steps]\n"
    spec = _write(tmp_path / "s.yaml", first)
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert capsys.readouterr() == ("", "")      # --quiet
    _write(spec, first.replace("[1]", "[1, 2]"))
    assert main(["sweep", str(spec), "--out", str(out), "--workers", "1"]) == 2
    assert capsys.readouterr().err == (f"error: --out {out}: holds a sweep of another spec (its scenario, "
                                       f"set or axes differ); use another --out\n")


def test_a_changed_data_file_or_plug_in_is_refused_on_restart(tmp_path, capsys):
    """Issue 24: a restart after the scenario's CSV changed mixed rows of two inputs in one table."""
    import math

    out = tmp_path / "out"
    _write(tmp_path / "drive.csv", "x,y\n" + "".join(f"{0.5 * i},{2.0 * math.sin(0.01 * i)}\n" for i in range(120)))
    _write(tmp_path / "road.yaml", "path: {csv: {file: drive.csv, columns: xy}}\nspeed_mps: 5\n")
    _write(tmp_path / "ctl.py", (REPO / "examples" / "my_controller.py").read_text())
    spec = _write(tmp_path / "s.yaml", "scenario: road.yaml\nplant: bicycle\nset: {duration_s: 0.1}\n"
                                       "controller: ctl.py:Controller\naxes: {seed: [1]}\nmetrics: [steps]\n")
    command = ["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet"]
    cwd = os.getcwd()
    os.chdir(tmp_path)       # the plug-in file is relative to the working directory
    try:
        assert main(command) == 0
        inputs = json.loads((out / "sweep.json").read_text())["inputs"]
        assert sorted(Path(p).name for p in inputs) == ["ctl.py", "drive.csv"]
        assert main(command) == 0                  # unchanged: the restart reuses the row
        with open(tmp_path / "drive.csv", "a") as handle:
            handle.write("60.5,0.2\n")
        assert main(command) == 2
        assert capsys.readouterr().err == (f"error: --out {out}: {(tmp_path / 'drive.csv').resolve()} changed since "
                                           f"this sweep began (its content hash differs); restore it, or use another "
                                           f"--out for the new content\n")
        state = json.loads((out / "sweep.json").read_text())
        del state["inputs"]
        (out / "sweep.json").write_text(json.dumps(state))
        assert main(command) == 2
        assert capsys.readouterr().err == (f"error: --out {out}: sweep.json records no input hashes (a sweep begun "
                                           f"by an older rcvsim); use another --out\n")
    finally:
        os.chdir(cwd)


def test_a_restart_writes_nothing_through_a_symbolic_link_in_out(tmp_path, capsys):
    """Issue 24: a runs/000000 replaced by a link to a folder outside --out was written through."""
    out, outside = tmp_path / "out", tmp_path / "outside"
    outside.mkdir()
    spec = _write(tmp_path / "s.yaml", "scenario: sturn\nplant: bicycle\ncontroller: pure-pursuit\n"
                                       "set: {duration_s: 0.1}\naxes: {seed: [1, 2]}\nmetrics: [steps]\n"
                                       "write_runs: true\n")
    command = ["sweep", str(spec), "--out", str(out), "--workers", "1", "--quiet"]
    assert main(command) == 0
    (out / "rows" / "000000.json").unlink()
    for f in (out / "runs" / "000000").iterdir():
        f.unlink()
    (out / "runs" / "000000").rmdir()
    (out / "runs" / "000000").symlink_to(outside, target_is_directory=True)
    assert main(command) == 0
    assert list(outside.iterdir()) == [] and (out / "runs" / "000000" / "metrics.json").is_file()
    assert not (out / "runs" / "000000").is_symlink()
    (out / "runs").rename(tmp_path / "runs_before")
    (out / "runs").symlink_to(outside, target_is_directory=True)
    assert main(command) == 2
    assert capsys.readouterr().err == (f"error: --out {out}: runs is a symbolic link; a sweep writes only inside "
                                       f"--out (replace it by a directory, or use another --out)\n")
    assert list(outside.iterdir()) == []


def test_progress_on_a_terminal_only():
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True
    state = {"done": 3, "failed": 1, "running": 2, "total": 8, "left_s": 12.4}
    shown, hidden = Terminal(), io.StringIO()
    for stream in (shown, hidden):
        bar = SweepProgress(enabled=True, stream=stream)
        bar.update(state)
        bar.close()
    assert shown.getvalue() == "\rsweep: 3/8 done, 1 failed, 2 running, ~12 s left   \n"
    assert hidden.getvalue() == ""


def test_write_runs_gives_each_run_the_directory_of_run(tmp_path):
    import json

    spec = load_sweep_spec(_write(tmp_path / "s.yaml", """\
scenario: sturn
plant: bicycle
set: {duration_s: 0.5}
axes: {speed_mps: [-1.0, 10.0]}
metrics: [max_deviation_m]
write_runs: true
"""))
    assert spec.write_runs
    rows = [run_row(c, str(tmp_path / "runs")) for c in spec.combinations()]   # as a worker runs them
    assert [r["status"] for r in rows] == ["error", "timeout"]
    run_dir = tmp_path / "runs" / "000001"
    assert json.loads((run_dir / "metrics.json").read_text()) == rows[1]["metrics"]
    assert (run_dir / "trace.csv").is_file()
    assert not (tmp_path / "runs" / "000000").exists()      # the rejected row ran nothing


def test_a_lost_worker_stops_the_sweep_and_a_restart_finishes_it(reference, tmp_path):
    from rcvsim.studies.sweep.engines import EngineError

    spec_path, table, _ = reference
    spec = load_sweep_spec(spec_path)

    def kill_a_worker(state: dict) -> None:
        if state["done"] == 2:
            multiprocessing.active_children()[0].kill()
    with pytest.raises(EngineError, match=r"^a worker process died while running row \d \(killed, or out of memory\)$"):
        run_sweep(spec, out_dir=tmp_path / "lost", workers=1, progress=kill_a_worker)
    kept = len(list((tmp_path / "lost" / "rows").glob("*.json")))
    assert 2 <= kept < 8
    assert run_sweep(spec, out_dir=tmp_path / "lost", workers=1)["ran"] == 8 - kept
    assert _table(tmp_path / "lost") == table


@pytest.mark.parametrize("args,expected", [
    (("--address", "127.0.0.1:6379"), "error: --address: only with --engine ray"),
    (("--workers", "0"), "error: rcvsim sweep: argument --workers: must lie in 1..240, got 0"),
    (("--engine", "dask"), "error: rcvsim sweep: argument --engine: invalid choice: 'dask' "
                           "(choose from 'local', 'ray')"),
], ids=["address-without-ray", "no-workers", "bad-engine"])
def test_bad_sweep_flags_are_one_line_and_exit_2(args, expected, tmp_path, capsys):
    spec = _write(tmp_path / "s.yaml", "scenario: sturn\naxes: {seed: [1]}\nmetrics: [steps]\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out"), *args]) == 2
    assert capsys.readouterr().err == expected + "\n"
    assert not (tmp_path / "out").exists()


def test_integer_draws_need_integer_bounds(tmp_path):
    spec = _write(tmp_path / "s.yaml", "scenario: sturn\naxes: {seed: {integers: [0, 9.5], n: 2, seed: 1}}\n"
                                       "metrics: [steps]\n")
    with pytest.raises(ScenarioError) as error:
        load_sweep_spec(spec)
    assert str(error.value) == "s.yaml: axes.seed.integers[1]: expected an integer, got 9.5"


def test_a_plug_in_controller_is_an_axis_value_like_a_built_in(tmp_path):
    """A sweep runs a user's controller (issue 13) by its MODULE:NAME / FILE.py:NAME spec; a spec
    that cannot be loaded is refused before any row runs."""
    example = REPO / "examples" / "my_controller.py"
    spec_path = _write(tmp_path / "plugin.yaml", f"""\
scenario: sturn
plant: bicycle
set: {{duration_s: 1.0}}
axes:
  controller: [pure-pursuit, '{example}:Controller']
metrics: [max_deviation_m]
""")
    run_sweep(load_sweep_spec(spec_path), out_dir=tmp_path / "out", workers=1)
    rows = _table(tmp_path / "out")
    assert [row["status"] for row in rows] == ["timeout", "timeout"]
    assert rows[1]["controller"] == f"{example}:Controller" and rows[1]["error"] == ""
    bad = _write(tmp_path / "bad.yaml", spec_path.read_text().replace(":Controller", ":Missing"))
    with pytest.raises(ScenarioError,
                       match=r"^bad\.yaml: axes\.controller\[1\]: controller .*: .* has no attribute 'Missing'$"):
        load_sweep_spec(bad)


def test_a_sigkilled_sweeps_workers_end_and_the_same_command_finishes_it(reference, tmp_path, processes_in_group):
    spec_path, table, _ = reference
    out = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "rcvsim", "sweep", str(spec_path), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(command, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while len(list((out / "rows").glob("*.json"))) < 5 if (out / "rows").is_dir() else True:
            assert time.monotonic() < deadline and proc.poll() is None, "the sweep ended before it could be killed"
            time.sleep(0.02)
        assert len(processes_in_group(proc.pid)) > 1          # its workers are running
        proc.kill()
        proc.communicate()
        killed = time.monotonic()
        while processes_in_group(proc.pid) and time.monotonic() - killed < 5.0:
            time.sleep(0.05)
        assert processes_in_group(proc.pid) == [], "a worker outlived its SIGKILLed sweep by 5 s"
    finally:
        proc.kill()
        proc.wait()
    done = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert _table(out) == table


def test_a_second_sweep_into_a_held_out_is_one_line_and_exit_2(reference, tmp_path, capsys):
    from rcvsim.util.out_lock import lock_out

    spec_path, _, _ = reference
    out = tmp_path / "held"
    out.mkdir()
    with lock_out(out, what="sweep"):         # as another sweep holds it
        assert main(["sweep", str(spec_path), "--out", str(out), "--quiet"]) == 2
        assert capsys.readouterr().err == (f"error: --out {out}: another rcvsim command is writing into it; wait "
                                           f"for it to end or use another --out\n")
        assert list(out.iterdir()) == []
        run_out = tmp_path / "run"
        run_out.mkdir()
        with lock_out(run_out, what="run"):
            assert main(["run", "sturn", "--plant", "bicycle", "--quiet", "--set", "duration_s=0.5",
                         "--overwrite", "--out", str(run_out)]) == 2
        assert capsys.readouterr().err == (f"error: --out {run_out}: another rcvsim command is writing into it; "
                                           f"wait for it to end or use another --out\n")
        assert run_out.is_dir() and list(run_out.iterdir()) == []
    assert main(["sweep", str(spec_path), "--out", str(out), "--quiet"]) == 0     # free again


def test_a_pool_broken_before_a_row_starts_is_one_line():
    """A worker that dies as it starts (issue 24 campaign: a user who could not run the pool's
    Python) broke the pool before submit returned: a BrokenProcessPool traceback, now one line."""
    import types
    from concurrent.futures.process import BrokenProcessPool

    from rcvsim.studies.sweep.engines import EngineError, _Pool

    class BrokenExecutor:
        def submit(self, *args):
            raise BrokenProcessPool("A child process terminated abruptly")

    broken = types.SimpleNamespace(executor=BrokenExecutor())
    with pytest.raises(EngineError, match=r"^a worker process died before row 3 started \(killed, out of memory, "
                                          r"or it could not start Python\)$"):
        _Pool(broken, None, None).submit(types.SimpleNamespace(index=3))


def test_the_fork_servers_warm_up_loads_the_kernels_a_row_runs():
    """What the preload runs before any worker is forked (rcvsim.studies.sweep.worker.warm_up):
    afterwards the default controller's kernels are loaded, so a worker forked then loads none of
    them again. A fresh interpreter: this process has loaded them already."""
    code = ("from rcvsim.studies.sweep.worker import warm_up\n"
            "import mpc.condensed, mpc.reference_kernels, rcvsim.paths.path_projection\n"
            "kernels = (mpc.reference_kernels.closest_index, mpc.condensed._hessian_gradient,\n"
            "           rcvsim.paths.path_projection.project_in_window)\n"
            "assert not any(k.signatures for k in kernels)\n"
            "warm_up()\n"
            "print(all(k.signatures for k in kernels))\n")
    env = dict(os.environ, PYTHONPATH=child_pythonpath(os.environ.get("PYTHONPATH")))
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert (done.returncode, done.stdout) == (0, "True\n"), done.stderr[-2000:]


_END_WITHOUT_TEARDOWN = (
    "import atexit, os, sys\n"
    "from rcvsim.util.workers import FORK_SERVER_MARK, end_without_teardown\n"
    "atexit.register(print, 'teardown ran')\n"
    "end_without_teardown()\n"
    "print('mark' if FORK_SERVER_MARK in os.environ else 'no mark')\n"
    "raise SystemExit(3)\n"
)


@pytest.mark.parametrize("marked", [False, True])
def test_only_a_marked_fork_server_ends_without_its_teardown(marked):
    # Unmarked (a test importing every module, a preload imported by hand): the process ends as
    # it would, its exit code and atexit handlers kept. Marked (the server WorkerPool starts):
    # the mark is gone from its environment (its forks do not inherit it), what it printed is
    # flushed, and it ends at once with 0, the earlier handlers not run.
    env = {key: value for key, value in os.environ.items() if key != "RCVSIM_FORK_SERVER"}
    if marked:
        env["RCVSIM_FORK_SERVER"] = "1"
    done = subprocess.run([sys.executable, "-c", _END_WITHOUT_TEARDOWN], env=env, capture_output=True, text=True,
                          timeout=60)
    assert done.stdout.split() == (["no", "mark"] if marked else ["no", "mark", "teardown", "ran"]), done.stderr
    assert done.returncode == (0 if marked else 3)
