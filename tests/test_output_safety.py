"""Output that survives: run directories stay under runs/, signals during writing are deferred,
a full disk or a vanished directory is one line naming the file, no temporary file is left."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

import rcvsim.pipeline.session
import rcvsim.util.files
from mpc.solvers.osqp_backend import _sigint_held
from rcvsim.cli import main
from rcvsim.pipeline.session import run_name_slug

REPO = Path(__file__).resolve().parent.parent
SHORT = ["--plant", "bicycle", "--quiet", "--set", "duration_s=0.6"]
FILES = {"metrics.json", "trace.csv", "summary.png", "fig4_05_path.png", "fig4_06_lateral_acceleration.png",
         "fig4_07_deviation.png", "fig4_08_ax.png", "fig4_09_steering.png", "fig4_10_vx.png",
         "fig4_11_heading.png", "fig4_12_vy.png", "fig4_13_yaw_rate.png"}


def _files(run_dir: Path) -> set[str]:
    return {p.name for p in run_dir.iterdir()}


@pytest.mark.parametrize(("name", "slug"), [
    ("../../../x", "x"), ("/etc/passwd", "etc_passwd"), ("uturn", "uturn"), ("a b/c", "a_b_c"),
    ("..", "scenario"), ("-rf", "rf"), ("x" * 100, "x" * 64), ("é/..", "scenario")])
def test_run_names_are_safe_slugs(name, slug):
    assert run_name_slug(name) == slug


@pytest.mark.parametrize("name", ["../../../escaped",
                                  pytest.param("/tmp/absolute_escape", marks=pytest.mark.slow)])
def test_scenario_name_cannot_place_the_run_outside_runs(tmp_path, monkeypatch, capsys, name):
    work = tmp_path / "a" / "b" / "c"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    assert main(["run", "uturn", *SHORT, "--set", f"name={name}"]) == 0
    (run_dir,) = (work / "runs").iterdir()
    assert run_dir.name.startswith(f"{run_name_slug(name)}-dynamic-4ws-bicycle-")
    assert _files(run_dir) == FILES
    assert sorted(p.name for p in tmp_path.rglob("*escape*")) == [run_dir.name]
    assert not Path("/tmp/absolute_escape").exists()


def _signal_while_writing(monkeypatch, signals: list[signal.Signals], at: str = "trace.csv"):
    """Send `signals` to this process while `at` is being written."""
    original = rcvsim.util.files.write_bytes_atomic

    def write(path, data):
        if Path(path).name == at:
            for sig in signals:
                os.kill(os.getpid(), sig)
        original(path, data)

    monkeypatch.setattr(rcvsim.util.files, "write_bytes_atomic", write)


@pytest.mark.parametrize(("signals", "code"), [
    ([signal.SIGTERM], 143), pytest.param([signal.SIGINT], 130, marks=pytest.mark.slow),
    ([signal.SIGINT, signal.SIGINT], 130)])
def test_signals_while_writing_are_deferred_until_every_file_is_complete(tmp_path, monkeypatch, capsys,
                                                                          signals, code):
    before = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM))
    _signal_while_writing(monkeypatch, signals)
    out = tmp_path / "run"
    assert main(["run", "uturn", *SHORT, "--out", str(out)]) == code
    err = capsys.readouterr().err
    assert err == (f"error: interrupted by {signals[0].name} after the run; its files are complete in {out}/\n")
    assert _files(out) == FILES                                   # no temporary file either
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "timeout" and metrics["steps"] == 20
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_sigterm_during_start_up_is_one_line_and_exit_143(tmp_path, monkeypatch, capsys):
    original = rcvsim.pipeline.session.build_world

    def build(**kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        return original(**kwargs)

    monkeypatch.setattr(rcvsim.pipeline.session, "build_world", build)
    out = tmp_path / "run"
    assert main(["run", "uturn", *SHORT, "--out", str(out)]) == 143
    assert capsys.readouterr().err == "error: interrupted by SIGTERM during start-up; nothing was written\n"
    assert not out.exists()


def _wait_for_handler(pid: int, signum: int, *, timeout_s: float = 60.0) -> None:
    """Until process pid catches signum (Linux: its SigCgt mask in /proc), so a signal sent
    next meets rcvsim's handler, not the default action of an interpreter still starting up
    (a fixed 0.15 s sleep was too short on a loaded machine). Elsewhere: a 0.15 s sleep."""
    status = Path(f"/proc/{pid}/status")
    if not status.exists():
        time.sleep(0.15)
        return
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            caught = next(int(line.split()[1], 16) for line in status.read_text().splitlines()
                          if line.startswith("SigCgt:"))
        except (OSError, StopIteration):
            caught = 0
        if caught & (1 << (signum - 1)):
            return
        time.sleep(0.002)
    raise AssertionError(f"process {pid} installed no handler for signal {signum} within {timeout_s:g} s")


def test_sigterm_while_importing_is_one_line_and_exit_143(tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "rcvsim", "run", "uturn", *SHORT, "--out", str(tmp_path / "r")],
                            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _wait_for_handler(proc.pid, signal.SIGTERM)   # then python is importing numpy/scipy/mujoco
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143
    assert err.decode() == "error: interrupted by SIGTERM during start-up; nothing was written\n"


def _fail_replace(monkeypatch, name: str, code: int) -> None:
    original = os.replace

    def replace(src, dst):
        if Path(dst).name == name:
            raise OSError(code, os.strerror(code))
        original(src, dst)

    monkeypatch.setattr(rcvsim.util.files.os, "replace", replace)


def test_full_disk_is_one_line_naming_the_file_and_leaves_no_temporary(tmp_path, monkeypatch, capsys):
    _fail_replace(monkeypatch, "fig4_08_ax.png", errno.ENOSPC)
    out = tmp_path / "run"
    assert main(["run", "uturn", *SHORT, "--out", str(out)]) == 1
    assert capsys.readouterr().err == (f"error: {out}/fig4_08_ax.png: not written (No space left on device); "
                                       f"metrics.json not written: the run directory is incomplete\n")
    assert _files(out) == {"trace.csv", "summary.png", "fig4_05_path.png", "fig4_06_lateral_acceleration.png",
                           "fig4_07_deviation.png"}


@pytest.mark.slow
def test_full_tmpfs_is_one_line(tmp_path, capsys):
    """The same on a real 200 kB file system (needs root and tmpfs; skipped otherwise)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(disk)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        out = disk / "run"
        assert main(["run", "uturn", *SHORT, "--set", "duration_s=20", "--out", str(out)]) == 1
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "not written (No space left on device); metrics.json not written" in err
        assert "metrics.json" not in _files(out) and not [n for n in _files(out) if n.startswith(".")]
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def test_run_directory_deleted_during_the_run(tmp_path, monkeypatch, capsys):
    original = rcvsim.pipeline.session.World.run
    out = tmp_path / "run"

    def run_then_delete(self, **kwargs):
        result = original(self, **kwargs)
        shutil.rmtree(out)
        return result

    monkeypatch.setattr(rcvsim.pipeline.session.World, "run", run_then_delete)
    assert main(["run", "uturn", *SHORT, "--out", str(out)]) == 1
    assert capsys.readouterr().err == (f"error: {out}: the run directory vanished during the run; trace.csv and "
                                       f"metrics.json were not written\n")
    assert not out.exists()


def test_figure_that_cannot_be_drawn_is_a_warning_not_a_lost_run(tmp_path, monkeypatch, capsys):
    import rcvsim.review.figures
    import rcvsim.review.plots

    def overflowing(*args, **kwargs):
        raise ValueError("Axis limits cannot be NaN or Inf")

    monkeypatch.setattr(rcvsim.review.plots, "write_summary_plot", overflowing)
    monkeypatch.setattr(rcvsim.review.figures, "write_thesis_figures", overflowing)
    out = tmp_path / "run"
    assert main(["run", "uturn", *SHORT, "--out", str(out)]) == 0
    assert capsys.readouterr().err == (
        "warning: summary.png: not drawn (ValueError: Axis limits cannot be NaN or Inf)\n"
        "warning: fig4_*.png: not drawn (ValueError: Axis limits cannot be NaN or Inf)\n")
    assert _files(out) == {"metrics.json", "trace.csv"}


def test_long_out_name_is_one_line_and_creates_nothing(tmp_path, capsys):
    out = tmp_path / "new" / ("x" * 300)
    assert main(["run", "uturn", *SHORT, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: --out {tmp_path}/new/") and err.endswith(
        "…: cannot create directory (File name too long)\n")
    assert not (tmp_path / "new").exists()


def test_atomic_writes_leave_the_previous_file_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "metrics.json"
    rcvsim.util.files.write_json_atomic(target, {"a": 1})
    _fail_replace(monkeypatch, "metrics.json", errno.EIO)
    with pytest.raises(rcvsim.util.files.OutputError, match=r"metrics.json: not written \(Input/output error\)$"):
        rcvsim.util.files.write_json_atomic(target, {"a": 2})
    assert json.loads(target.read_text()) == {"a": 1} and _files(tmp_path) == {"metrics.json"}


def test_a_published_file_is_on_the_disk_before_its_rename_and_the_rename_after(tmp_path, monkeypatch):
    """Durability: without the fsyncs a power loss can leave a renamed but empty metrics.json
    (the rename may reach the disk before the data)."""
    events = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append(("fsync", "dir" if os.path.isdir(f"/proc/self/fd/{fd}") else "file"))
        real_fsync(fd)

    def replace(src, dst):
        events.append(("replace", Path(dst).name))
        real_replace(src, dst)

    monkeypatch.setattr(rcvsim.util.files.os, "fsync", fsync)
    monkeypatch.setattr(rcvsim.util.files.os, "replace", replace)
    rcvsim.util.files.write_json_atomic(tmp_path / "metrics.json", {"a": 1})
    assert events == [("fsync", "file"), ("replace", "metrics.json"), ("fsync", "dir")]
    assert json.loads((tmp_path / "metrics.json").read_text()) == {"a": 1}


def test_a_failed_publish_leaves_no_partial_file(tmp_path, monkeypatch):
    """A recording's or video's finish publishes its partial file; when the rename fails the
    partial file goes too, and the error is the caller's to report."""
    partial, target = tmp_path / ".video.mp4.partial", tmp_path / "video.mp4"
    partial.write_bytes(b"frames")
    _fail_replace(monkeypatch, "video.mp4", errno.ENOSPC)
    with pytest.raises(OSError, match="No space left"):
        rcvsim.util.files.publish(partial, target)
    assert _files(tmp_path) == set()


def test_sigint_is_held_during_an_osqp_solve():
    """OSQP swallows SIGINT and prints 'Solver interrupted'; blocked during the solve, the
    signal reaches Python's handler only after it."""
    seen = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))
    try:
        with _sigint_held():
            # Directed at this thread: other threads of the test process do not block SIGINT.
            signal.pthread_kill(threading.get_ident(), signal.SIGINT)
            time.sleep(0.01)
            assert seen == []
        time.sleep(0.01)
        assert seen == [signal.SIGINT]
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.mark.slow
def test_sigint_during_an_osqp_run_prints_nothing_on_stdout_under_quiet(tmp_path):
    """With two BLAS/OpenMP threads and a horizon whose solves fill much of each step, a
    process-directed SIGINT reaches OSQP's own handler through a thread that does not block
    it (6 of 8 runs printed 'Solver interrupted' with only the solving thread masked)."""
    out = tmp_path / "run"
    env = dict(os.environ, OMP_NUM_THREADS="2", OPENBLAS_NUM_THREADS="2")
    proc = subprocess.Popen([sys.executable, "-m", "rcvsim", "run", "uturn", "--plant", "bicycle", "--quiet",
                             "--set", "speed_mps=2", "--set", "duration_s=600", "--set", "mpc.hp=60",
                             "--set", "mpc.hc=60", "--out", str(out)],
                            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 30.0
        while not out.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        timer = threading.Timer(0.03, proc.send_signal, args=(signal.SIGINT,))   # a second Ctrl-C
        timer.start()
        stdout, stderr = proc.communicate(timeout=60)
        timer.join()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert "Solver interrupted" not in stdout.decode() and "Traceback" not in stderr.decode()
    assert json.loads((out / "metrics.json").read_text())["status"] == "interrupted"
    assert proc.returncode in (0, 130)     # 130 when the second Ctrl-C came while writing


@pytest.mark.slow
def test_recording_that_cannot_be_moved_in_place_leaves_no_partial_file(tmp_path, monkeypatch, capsys):
    import rcvsim.review.recording

    original = os.replace

    def replace(src, dst):
        if Path(dst).name == "run.rrd":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(src), None, str(dst))
        original(src, dst)

    monkeypatch.setattr(rcvsim.util.files.os, "replace", replace)
    out = tmp_path / "run"
    assert main(["run", "uturn", *SHORT, "--rerun", "--out", str(out)]) == 1
    assert capsys.readouterr().err == (f"error: {out}/run.rrd: not written (No space left on device); "
                                       f"metrics.json not written: the run directory is incomplete\n")
    assert _files(out) == FILES - {"metrics.json"}


def test_two_sigints_mid_run_end_it_interrupted_without_a_traceback(tmp_path, monkeypatch, capsys):
    """The second Ctrl-C, right after the first, is only recorded: the run ends `interrupted`
    at the next step and its files are written (exit 0)."""
    import rcvsim.loop.runner

    class InterruptedSensors(rcvsim.loop.runner.Sensors):
        calls = 0

        def measure(self, state):
            InterruptedSensors.calls += 1
            if InterruptedSensors.calls == 5:
                os.kill(os.getpid(), signal.SIGINT)
                os.kill(os.getpid(), signal.SIGINT)
            return super().measure(state)

    monkeypatch.setattr(rcvsim.loop.runner, "Sensors", InterruptedSensors)
    out = tmp_path / "run"
    assert main(["run", "uturn", *SHORT, "--out", str(out)]) == 0
    assert capsys.readouterr().err == ""
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "interrupted" and metrics["steps"] == 5
    assert _files(out) == FILES
