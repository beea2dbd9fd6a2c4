"""Signals at every moment of `run`'s start-up (issue 24): recorded, never raised inside an
import or a library, and honoured at the next safe point with the documented line and exit."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import rcvsim.pipeline.session
from rcvsim.cli import main
from rcvsim.util.signals import PendingSignal

REPO = Path(__file__).resolve().parent.parent
SHORT = ("--plant", "bicycle", "--quiet", "--set", "duration_s=0.5")
STARTUP_LINE = "error: interrupted by {} during start-up; nothing was written\n"
ENDED_LINE = "error: interrupted by {} as the command ended; its output is complete\n"


def test_a_signal_a_library_would_swallow_is_not_lost(tmp_path, monkeypatch, capsys):
    """trimesh imports its optional modules under `except BaseException`: a signal raised inside
    such an import was swallowed (14 of 108 runs ended `completed`) or broke the import."""
    original = rcvsim.pipeline.session.build_world

    def build(**kwargs):
        try:                          # a library's guarded import
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)
        except BaseException:  # noqa: BLE001 - what the library does
            pass
        return original(**kwargs)

    monkeypatch.setattr(rcvsim.pipeline.session, "build_world", build)
    out = tmp_path / "run"
    assert main(["run", "sturn", *SHORT, "--out", str(out)]) == 143
    assert capsys.readouterr().err == STARTUP_LINE.format("SIGTERM")
    assert not out.exists()


@pytest.mark.parametrize("command", [["run", "sturn", *SHORT], ["list"]])
def test_a_signal_during_the_imports_ends_any_command_with_one_line(tmp_path, capsys, command):
    pending = PendingSignal()
    pending.record(signal.SIGINT, None)          # as python -m rcvsim's handler while importing
    before = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM))
    assert main(command + (["--out", str(tmp_path / "r")] if command[0] == "run" else []), pending=pending) == 130
    assert capsys.readouterr().err == STARTUP_LINE.format("SIGINT")
    assert not (tmp_path / "r").exists()
    signal.signal(signal.SIGINT, before[0])
    signal.signal(signal.SIGTERM, before[1])


@pytest.mark.parametrize("delay_s", [0.8, 2.0, 3.5])
def test_sigterm_at_any_moment_gives_a_documented_outcome(tmp_path, delay_s):
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "rcvsim", "run", "sturn", *SHORT[:3], "--out", str(out)],
                            env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay_s)
    # On a quiet machine the short run may be over before the last delay: then the signal meets
    # no process and the run's own outcome stands (on a loaded one it lands mid-run).
    ended_before = proc.poll() is not None
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    # A signal that meets a process already past its end (its files written, the interpreter
    # exiting, or a zombie not yet reaped) cannot change its outcome: it is gone within moments.
    # A lost signal, the bug this guards, let a run go on for seconds after it.
    ended_before = ended_before or time.monotonic() - sent < 0.3
    assert "Traceback" not in err
    metrics = out / "metrics.json"
    status = json.loads(metrics.read_text())["status"] if metrics.exists() else None
    # -SIGTERM: the signal came before Python ran rcvsim's first line (interpreter start-up and
    # site's .pth files: 0.3-0.5 s on a loaded machine), the default action, as docs/cli.md says.
    outcomes = {(143, STARTUP_LINE.format("SIGTERM"), None), (0, "", "interrupted"), (-signal.SIGTERM, "", None)}
    if status is not None and err.startswith("error: interrupted by SIGTERM after the run"):
        outcomes.add((143, err, status))                   # while the files were written
    if status is not None:
        # As the command ended (after its last look at the signals), then during the interpreter's
        # shutdown, where the default action ends it (rcvsim/__main__.py).
        outcomes |= {(143, ENDED_LINE.format("SIGTERM"), status), (-signal.SIGTERM, "", status)}
    if ended_before:
        outcomes.add((0, "", "completed"))
    assert (proc.returncode, err, status) in outcomes, (proc.returncode, err, status)
