"""The command line (rcvsim.cli): exit codes, one-line errors, run-directory outputs,
determinism. A few cases go through `python -m rcvsim` in a subprocess (the real entry point,
stderr without traceback); the rest call rcvsim.cli.main in-process, which is faster."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rcvsim.cli import main
from rcvsim.inputs.scenario import scenario_names
from rcvsim.loop.trace import COLUMNS, read_trace_csv

REPO = Path(__file__).resolve().parent.parent
# Metrics that measure the machine, not the simulation.
TIMING_KEYS = {"solve_time_ms", "qp_solve_time_ms", "realtime_factor", "wall_time_s", "deadline_misses",
               "worst_step_time_s"}


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rcvsim", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


def test_list_exits_0_and_lists_every_scenario():
    done = _cli("list", cwd=REPO)
    assert done.returncode == 0, done.stderr
    listed = [line.split()[0] for line in done.stdout.splitlines() if line.startswith("  ")]
    for name in scenario_names():
        assert name in listed
    for name in ("kinematic-2ws", "dynamic-2ws", "kinematic-4ws", "dynamic-4ws", "bicycle"):
        assert name in listed
    assert done.stderr == ""


@pytest.mark.parametrize("args,expected", [
    (("run", "nosuch", "--plant", "bicycle"),
     "error: scenario: unknown 'nosuch'; accepted: " + ", ".join(scenario_names()) + " or a path to a .yaml file"),
    (("run", "sturn", "--plant", "bicycle", "--set", "speed"),
     "error: --set speed: expected KEY=VALUE, e.g. speed_mps=8"),
    (("run", "sturn", "--plant", "bicycle", "--controller", "pid"),
     "error: rcvsim run: argument --controller: invalid choice: 'pid' (choose from 'kinematic-2ws', "
     "'dynamic-2ws', 'kinematic-4ws', 'dynamic-4ws', 'pure-pursuit', 'stanley', "
     "or MODULE:NAME / FILE.py:NAME for a plug-in)"),
], ids=["bad-scenario", "bad-set", "bad-controller"])
def test_bad_input_exits_2_with_one_line_and_no_traceback(args, expected, tmp_path):
    done = _cli(*args, "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr == expected + "\n"
    assert "Traceback" not in done.stderr and done.stdout == ""
    assert not (tmp_path / "run").exists()        # nothing was written for bad input


@pytest.mark.parametrize("args,expected", [
    (["--set", "speed_mps=-1"], "error: --set speed_mps=-1: speed_mps: must be > 0, got -1"),
    (["--set", "mpc.solver=cvx"],
     "error: --set mpc.solver=cvx: mpc.solver: unknown 'cvx'; accepted: osqp, daqp, quadprog, proxqp"),
    (["--seed", "x"], "error: rcvsim run: argument --seed: invalid int value: 'x'"),
    (["--plant", "lego"], "error: rcvsim run: argument --plant: invalid choice: 'lego' "
                          "(choose from 'bicycle', 'mujoco')"),
    (["--controller", "dynamic-4ws", "--set", "controllers={kinematic-2ws: {q: [1, 1, 1], r: [1, 1], "
      "steer_rate_max_radps: 0.1}}"],
     "error: --set controllers={kinematic-2ws: {q: [1, 1, 1], r: [1, 1], steer_…: "
     "controllers.kinematic-2ws.q: expected 4 weights, got 3"),
    # An mpc error (the MpcConfig's ConfigError) whose line names the scenario's place.
    (["--set", "controllers.kinematic-2ws.schedule=[{speed_mps: 1, q: [1, 2]}]"],
     "error: --set controllers.kinematic-2ws.schedule=[{speed_mps: 1, q: [1, 2]…: "
     "controllers.kinematic-2ws.schedule[0].q: expected 4 weights, got 2"),
    (["--set", "start.lateral_offset_m=-5"],
     "error: --set start.lateral_offset_m=-5: start.lateral_offset_m: must put the car on the road, |offset| < 5 m "
     "(road.width_m / 2 + road.shoulder_m), got -5"),
])
def test_bad_values_exit_2_in_process(args, expected, tmp_path, capsys):
    # A repeated --plant overrides the first, so "--plant lego" is what argparse checks.
    argv = ["run", "sturn", "--plant", "bicycle", "--out", str(tmp_path / "run"), "--quiet", *args]
    assert main(argv) == 2
    assert capsys.readouterr().err == expected + "\n"
    assert not (tmp_path / "run").exists()


def test_negative_seed_exits_2(tmp_path, capsys):
    argv = ["run", "sturn_noisy", "--plant", "bicycle", "--seed", "-1", "--out", str(tmp_path / "run"), "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "seed" in err


def test_bad_path_found_while_building_exits_2(tmp_path, capsys):
    argv = ["run", "sturn", "--plant", "bicycle", "--out", str(tmp_path / "run"), "--quiet",
            "--set", "path.segments=[{type: arc, radius_m: 10.0, angle_rad: 0.0}]"]
    assert main(argv) == 2
    assert capsys.readouterr().err == ("error: --set path.segments=[{type: arc, radius_m: 10.0, angle_rad: 0.0}]: "
                                       "path: segments[0].angle_rad: must be non-zero, got 0.0\n")


def test_bad_path_found_while_building_leaves_no_run_directory(tmp_path):
    argv = ["run", "sturn", "--plant", "bicycle", "--out", str(tmp_path / "run"), "--quiet",
            "--set", "path.segments=[{type: arc, radius_m: 10.0, angle_rad: 0.0}]"]
    assert main(argv) == 2
    assert not (tmp_path / "run").exists()


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """`run sturn --plant bicycle --set duration_s=2 --out DIR`, once for the module."""
    out = tmp_path_factory.mktemp("cli") / "sturn-run"
    code = main(["run", "sturn", "--plant", "bicycle", "--set", "duration_s=2", "--out", str(out), "--quiet"])
    return code, out


def test_short_run_writes_metrics_trace_and_plot(short_run):
    code, out = short_run
    assert code == 0
    figures = ["fig4_05_path.png", "fig4_06_lateral_acceleration.png", "fig4_07_deviation.png",
               "fig4_08_ax.png", "fig4_09_steering.png", "fig4_10_vx.png", "fig4_11_heading.png",
               "fig4_12_vy.png", "fig4_13_yaw_rate.png"]
    assert sorted(p.name for p in out.iterdir()) == figures + ["metrics.json", "summary.png", "trace.csv"]
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("max_deviation_m", "rms_deviation_m", "max_abs_ay_mps2", "max_abs_vy_dot_mps2",
                "max_abs_lat_jerk_mps3", "completed", "status", "realtime_factor", "qp_failures"):
        assert key in metrics, key
    assert set(metrics["solve_time_ms"]) == {"median", "p95", "max"}
    solve_time_ms = metrics["solve_time_ms"]
    assert 0.0 < solve_time_ms["median"] <= solve_time_ms["p95"] <= solve_time_ms["max"]
    assert metrics["status"] == "timeout" and metrics["completed"] is False   # 2 s cannot finish the s-turn
    assert (metrics["scenario"], metrics["plant"]) == ("sturn", "bicycle")
    assert metrics["simulated_time_s"] == pytest.approx(2.0, abs=0.031)
    trace = read_trace_csv(out / "trace.csv")
    assert set(trace) == set(COLUMNS)
    assert len(trace["time_s"]) == metrics["steps"] == 67           # ceil(2 / 0.03)
    np.testing.assert_allclose(np.diff(trace["time_s"]), 0.03, rtol=1e-6)
    assert metrics["max_deviation_m"] == pytest.approx(float(np.max(np.abs(trace["deviation_m"]))), rel=1e-6)
    assert trace["vx_mps"][-1] > 1.0                               # it drove off from rest
    assert (out / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_that_ends_at_reset_still_writes_metrics_and_trace(tmp_path, capsys, monkeypatch):
    # A plant that reports off_road before the first step (as MuJoCo does for a start pose it
    # cannot settle in): exit 0, metrics, an empty trace and the summary plot written, no thesis
    # figures, a warning.
    from rcvsim.road.road import Road

    real_locate = Road.locate
    monkeypatch.setattr(Road, "locate", lambda self, x, y, **kw: (False, real_locate(self, x, y, **kw)[1]))
    out = tmp_path / "run"
    assert main(["run", "sturn", "--plant", "bicycle", "--out", str(out), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ("warning: no figures: the run ended before its first step "
                            "(off_road: CoG left the road)\n")
    assert "sturn · dynamic-4ws · bicycle: off_road (CoG left the road)" in captured.out
    assert "  controller step      none (the run ended before its first step)\n" in captured.out
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "summary.png", "trace.csv"]
    assert json.loads((out / "metrics.json").read_text())["steps"] == 0


def test_out_into_non_empty_dir_needs_overwrite(short_run, capsys):
    _, out = short_run
    before = (out / "metrics.json").read_bytes()
    assert main(["run", "sturn", "--plant", "bicycle", "--set", "duration_s=0.1", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err == f"error: --out {out}: directory exists and is not empty (pass --overwrite to reuse it)\n"
    assert (out / "metrics.json").read_bytes() == before
    assert main(["run", "sturn", "--plant", "bicycle", "--set", "duration_s=0.1", "--out", str(out), "--quiet",
                 "--overwrite"]) == 0
    assert json.loads((out / "metrics.json").read_text())["steps"] == 4


def test_run_accepts_a_scenario_file_path(tmp_path, capsys):
    scenario = tmp_path / "mine.yaml"
    scenario.write_text("name: mine\n"
                        "path: {spacing_m: 0.05, segments: [{type: straight, length_m: 30.0}]}\n"
                        "speed_mps: 5.0\nduration_s: 30.0\n"
                        "controllers: {kinematic-2ws: {q: [1, 100, 100, 100], r: [1, 1], "
                        "steer_rate_max_radps: 0.12}}\n")
    out = tmp_path / "run"
    assert main(["run", str(scenario), "--plant", "bicycle", "--out", str(out), "--quiet"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert (metrics["scenario"], metrics["controller"]) == ("mine", "kinematic-2ws")
    # From rest to the end of a 30 m straight: completed, long before the 30 s limit.
    assert metrics["status"] == "completed" and metrics["completed"] is True
    assert metrics["simulated_time_s"] < 15.0 and metrics["max_deviation_m"] < 1e-6
    summary = capsys.readouterr().out
    assert "mine · kinematic-2ws · bicycle: completed" in summary
    assert f"median {metrics['solve_time_ms']['median']:.2f} ms" in summary   # step time in the summary


def test_out_onto_a_file_exits_2(tmp_path, capsys):
    target = tmp_path / "taken"
    target.write_text("not a run\n")
    assert main(["run", "sturn", "--plant", "bicycle", "--out", str(target), "--quiet"]) == 2
    assert capsys.readouterr().err == f"error: --out {target}: exists and is not a directory\n"
    assert target.read_text() == "not a run\n"


def _noisy_metrics(tmp_path: Path, tag: str, *extra: str) -> dict:
    out = tmp_path / tag
    assert main(["run", "sturn_noisy", "--plant", "bicycle", "--set", "duration_s=2", "--out", str(out),
                 "--quiet", *extra]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    return {k: v for k, v in metrics.items() if k not in TIMING_KEYS}, read_trace_csv(out / "trace.csv")


def test_same_seed_is_deterministic_and_seeds_differ(tmp_path):
    first, trace_a = _noisy_metrics(tmp_path, "a")
    second, trace_b = _noisy_metrics(tmp_path, "b")
    assert first == second
    for column in ("meas_x_m", "meas_y_m", "cmd_steer_front_rad", "x_m", "y_m"):
        np.testing.assert_array_equal(trace_a[column], trace_b[column])
    assert first["seed"] == 7                                        # the scenario's own seed
    other, trace_c = _noisy_metrics(tmp_path, "c", "--seed", "8")
    assert other["seed"] == 8
    assert other["max_deviation_m"] != first["max_deviation_m"]
    assert not np.array_equal(trace_a["meas_x_m"], trace_c["meas_x_m"])
    # The true state does not see the noise before the controller reacts to it: same start.
    assert trace_a["x_m"][0] == trace_c["x_m"][0]


def _interrupt_run(tmp_path: Path, sig: signal.Signals) -> tuple[int, Path]:
    """Start a long run (0.25 m/s around the u-turn for 1000 s simulated: 33 333 steps, ~7 s of
    wall time at ~150x real time, so a machine several times faster still gets the signal
    mid-run), send `sig` once the loop is running, return the exit code and the run directory.
    daqp is used because OSQP installs its own SIGINT handler while it solves."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "rcvsim", "run", "uturn", "--plant", "bicycle", "--quiet",
                             "--set", "speed_mps=0.25", "--set", "duration_s=1000", "--set", "mpc.solver=daqp",
                             "--out", str(out)], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 30.0
        while not out.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.5)
        proc.send_signal(sig)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, out


def _check_interrupted_run(code: int, out: Path) -> None:
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["completed"] is False
    trace = read_trace_csv(out / "trace.csv")
    assert 0 < len(trace["time_s"]) == metrics["steps"] < 33_333     # stopped before its end
    assert (out / "summary.png").is_file()


def test_sigint_stops_the_run_and_keeps_valid_outputs(tmp_path):
    _check_interrupted_run(*_interrupt_run(tmp_path, signal.SIGINT))


def test_sigterm_stops_the_run_and_keeps_valid_outputs(tmp_path):
    _check_interrupted_run(*_interrupt_run(tmp_path, signal.SIGTERM))


def test_run_with_rerun_and_video_writes_both(tmp_path):
    import imageio_ffmpeg

    out = tmp_path / "run"
    argv = ["run", "sturn", "--plant", "bicycle", "--out", str(out), "--quiet", "--set", "duration_s=1",
            "--rerun", "--video", "--video-fps", "10", "--video-size", "320x240"]
    assert main(argv) == 0
    assert (out / "run.rrd").stat().st_size > 0
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(out / "run.mp4"))
    simulated_s = json.loads((out / "metrics.json").read_text())["simulated_time_s"]
    assert simulated_s == pytest.approx(1.02)       # 34 control steps of 0.03 s
    assert frames == math.ceil(simulated_s * 10 - 1e-9)


def test_bad_video_size_exits_2(tmp_path, capsys):
    argv = ["run", "sturn", "--plant", "bicycle", "--out", str(tmp_path / "run"), "--video-size", "10x10"]
    assert main(argv) == 2
    assert capsys.readouterr().err == (
        "error: rcvsim run: argument --video-size: width and height must lie in 16..4096 pixels, got '10x10'\n")
    assert not (tmp_path / "run").exists()


def test_deviation_after_capture_ignores_the_initial_offset():
    from rcvsim.loop.metrics import max_deviation_after_capture_m

    # ts 1 s, so capture needs 2 consecutive samples below 0.1 m: the first crossing (0.05 at
    # index 3) is not yet captured; from index 5 on it is, and the later 0.3 counts.
    deviation = np.array([3.0, 2.0, 1.0, 0.05, 0.6, 0.09, 0.05, 0.3, 0.08])
    assert max_deviation_after_capture_m(deviation, ts_s=1.0) == 0.3
    assert np.isnan(max_deviation_after_capture_m(np.array([3.0, 0.05, 1.0, 0.05]), ts_s=1.0))


def test_bad_rerun_address_exits_2_and_writes_nothing(tmp_path, capsys):
    argv = ["run", "sturn", "--plant", "bicycle", "--out", str(tmp_path / "run"), "--quiet",
            "--rerun", "--rerun-connect", "bad addr"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith('error: --rerun-connect: invalid endpoint "bad addr"') and err.count("\n") == 1
    assert not (tmp_path / "run").exists()


def test_unknown_mujoco_gl_exits_2_without_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "rcvsim", "run", "sturn", "--plant", "mujoco", "--quiet",
                           "--out", str(tmp_path / "run")], capture_output=True, text=True,
                          env={**__import__("os").environ, "MUJOCO_GL": "nonesuch"})
    assert proc.returncode == 2
    assert proc.stderr == ("error: MUJOCO_GL: invalid value for environment variable MUJOCO_GL: nonesuch; "
                           "unset it or use egl or osmesa\n")


@pytest.mark.parametrize(("args", "expected"), [
    (["--video", "/nonexistent/x.mp4"], "error: --video: directory '/nonexistent' does not exist\n"),
    (["--rerun", "/nonexistent/x.rrd"], "error: --rerun: directory '/nonexistent' does not exist\n"),
    (["--rerun", "x.txt"], "error: --rerun: must end in .rrd, got 'x.txt'\n"),
    (["--video", "x.avi"], "error: --video: must end in .mp4, got 'x.avi'\n"),
    (["--video", "--video-size", "641x480"], "error: --video-size: must be even (H.264 yuv420p), got 641\n"),
    (["--video-fps", "0"], "error: rcvsim run: argument --video-fps: must lie in 1..240, got 0\n"),
])
def test_bad_review_arguments_name_the_flag(tmp_path, capsys, args, expected):
    argv = ["run", "sturn", "--plant", "bicycle", "--out", str(tmp_path / "run"), "--quiet", *args]
    assert main(argv) == 2
    assert capsys.readouterr().err == expected
    assert not (tmp_path / "run").exists()


def test_reproduce_into_an_uncreatable_directory_fails_before_simulating(capsys):
    assert main(["reproduce", "--plant", "bicycle", "--out", "/proc/rcvsim-x", "--quiet"]) == 2
    assert capsys.readouterr().err == (
        "error: --out /proc/rcvsim-x: cannot create directory (No such file or directory)\n")


def test_road_export_writes_a_mesh_and_rejects_unknown_formats(tmp_path, capsys):
    import trimesh

    out = tmp_path / "road.ply"
    assert main(["road", "banked_sturn", "--out", str(out)]) == 0
    assert "convex prisms" in capsys.readouterr().out
    mesh = trimesh.load(out)
    assert len(mesh.faces) > 1000
    # The banked s-turn's road rises 4 % and is superelevated: not flat.
    assert np.ptp(mesh.vertices[:, 2]) > 1.0
    assert main(["road", "sturn", "--out", str(tmp_path / "road.xyz")]) == 2
    assert capsys.readouterr().err == (
        f"error: --out {tmp_path / 'road.xyz'}: the suffix must be one of .obj, .ply, .stl, .glb\n")


def test_gap_with_a_bad_scenario_exits_2_with_one_line(tmp_path):
    done = _cli("gap", "nosuch", "--out", str(tmp_path / "gap"), cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr == ("error: scenario: unknown 'nosuch'; accepted: " + ", ".join(scenario_names())
                           + " or a path to a .yaml file\n")
    assert done.stdout == "" and not (tmp_path / "gap").exists()


def test_gap_writes_the_table_and_figure(tmp_path, capsys):
    out = tmp_path / "gap"
    code = main(["gap", "sturn", "--controller", "dynamic-4ws", "--controller", "kinematic-2ws",
                 "--set", "duration_s=1.5", "--quiet", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["gap.json", "gap.md", "gap.png"]
    report = json.loads((out / "gap.json").read_text())
    cells = [(r["controller"], r["plant"], r["variant"]) for r in report["rows"]]
    assert cells == [("dynamic-4ws", "bicycle", "plain"), ("dynamic-4ws", "bicycle", "lag"),
                     ("dynamic-4ws", "mujoco", "plain"), ("dynamic-4ws", "mujoco", "lag"),
                     ("kinematic-2ws", "bicycle", "plain"), ("kinematic-2ws", "bicycle", "lag"),
                     ("kinematic-2ws", "mujoco", "plain"), ("kinematic-2ws", "mujoco", "lag")]
    assert {r["status"] for r in report["rows"]} == {"timeout"}
    for row in report["rows"]:
        assert row["rms_steer_rate_front_radps"] >= 0.0 and row["max_deviation_m"] >= 0.0
        assert (row["rms_steer_rate_rear_radps"] is None) == (row["controller"] == "kinematic-2ws")
    changes = {(e["controller"], e["change"]) for e in report["effects"]}
    assert changes == {("dynamic-4ws", "plant bicycle → mujoco (plain)"),
                       ("dynamic-4ws", "plant bicycle → mujoco (lag)"),
                       ("dynamic-4ws", "prediction plain → lag (bicycle)"),
                       ("dynamic-4ws", "prediction plain → lag (mujoco)"),
                       ("kinematic-2ws", "plant bicycle → mujoco (plain)"),
                       ("kinematic-2ws", "plant bicycle → mujoco (lag)"),
                       ("kinematic-2ws", "prediction plain → lag (bicycle)"),
                       ("kinematic-2ws", "prediction plain → lag (mujoco)")}
    text = (out / "gap.md").read_text()
    assert text.startswith("# Model-plant gap: sturn\n")
    assert "| dynamic-4ws | mujoco | lag | timeout |" in text
    assert main(["gap", "sturn", "--controller", "dynamic-4ws", "--set", "duration_s=1.5", "--quiet",
                 "--out", str(out)]) == 2
    assert "directory exists and is not empty" in capsys.readouterr().err
