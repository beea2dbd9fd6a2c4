"""How a small sweep scales from one local worker to two: the wall time of the whole command
`python -m rcvsim sweep SPEC --workers N` (start-up, the rows, the table and its figures), the
worker counts interleaved so a change in the machine's load falls on both alike.

The spec is written into a temporary folder: `runs` rows of one scenario (an axis of seeds, so
every row does the same work), by default the s-turn on the bicycle plant run to the end of its
path (26.5 s simulated, a fraction of a second a row), the kind of sweep where the fixed costs of
the workers (their interpreter, imports, compiled kernels, exit) decide whether a second worker
pays.

Beside each pair of sweeps, the machine's own scaling: a loop of pure Python in one process, then
in two at once (2x on two free cores). On a virtual machine whose second core the host shares
with other guests it is less, and no sweep can scale better than it. The sweep's ratio is judged
beside it, not replaced by it.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path as FilePath

from rcvsim.util.config import ScenarioError
from rcvsim.util.locations import child_pythonpath
from rcvsim.util.workers import BLAS_ENV


def scaling_spec(*, runs: int, scenario: str = "sturn", plant: str = "bicycle",
                 duration_s: float | None = None) -> str:
    """The sweep spec (YAML text) that measure_sweep_scaling runs: `runs` seeds of one scenario."""
    if runs < 1:
        raise ScenarioError(f"runs: must be >= 1, got {runs}")
    base = "" if duration_s is None else f"set: {{duration_s: {float(duration_s)!r}}}\n"
    return (f"scenario: {scenario}\nplant: {plant}\n{base}"
            f"axes:\n  seed: {{start: 0, stop: {runs - 1}, step: 1}}\nmetrics: [max_deviation_m]\n")


def measure_sweep_scaling(*, runs: int = 18, repeats: int = 3, workers: tuple[int, int] = (1, 2),
                          scenario: str = "sturn", plant: str = "bicycle", duration_s: float | None = None,
                          timeout_s: float = 600.0) -> dict:
    """Run the spec `repeats` times with each worker count in turn (1, 2, 1, 2, ...); return
    {"runs", "repeats", "workers", "spec", "wall_s": {n: [seconds, ...]}, "median_s": {n: s},
    "speedup": median of the first count / median of the second, "machine_wall_s": {1: [s, ...],
    2: [s, ...]} of MACHINE_LOOP in one process and in two at once after each pair,
    "machine_speedup": 2 x the median of one / the median of two, "load_average": the 1-minute
    load before and after}. A sweep that fails raises RuntimeError with its stderr."""
    if repeats < 1:
        raise ScenarioError(f"repeats: must be >= 1, got {repeats}")
    spec_text = scaling_spec(runs=runs, scenario=scenario, plant=plant, duration_s=duration_s)
    env = dict(os.environ, **BLAS_ENV, PYTHONPATH=child_pythonpath(os.environ.get("PYTHONPATH")))
    wall: dict[int, list[float]] = {n: [] for n in workers}
    machine: dict[int, list[float]] = {1: [], 2: []}
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="rcvsim-scaling-") as tmp:
        spec = FilePath(tmp) / "scaling.yaml"
        spec.write_text(spec_text)
        for repeat in range(repeats):
            for n in workers:
                wall[n].append(_sweep_wall_s(spec, out=FilePath(tmp) / f"out-{n}-{repeat}", workers=n,
                                             env=env, timeout_s=timeout_s))
            for copies in machine:
                machine[copies].append(_loops_wall_s(copies=copies, env=env, timeout_s=timeout_s))
    medians = {n: statistics.median(times) for n, times in wall.items()}
    first, second = workers
    machine_medians = {copies: statistics.median(times) for copies, times in machine.items()}
    return {"runs": runs, "repeats": repeats, "workers": list(workers), "spec": spec_text, "wall_s": wall,
            "median_s": medians, "speedup": medians[first] / medians[second],
            "machine_wall_s": machine, "machine_speedup": 2.0 * machine_medians[1] / machine_medians[2],
            "load_average": [load_before, os.getloadavg()[0]]}


def _sweep_wall_s(spec: FilePath, *, out: FilePath, workers: int, env: dict, timeout_s: float) -> float:
    """Seconds of one `python -m rcvsim sweep` as a user runs it (a fresh interpreter)."""
    command = [sys.executable, "-m", "rcvsim", "sweep", str(spec), "--out", str(out), "--workers", str(workers),
               "--quiet"]
    start = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=timeout_s)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"sweep --workers {workers} failed ({done.returncode}): {done.stderr.strip()[-500:]}")
    return seconds


# ~0.3 s of one core: long enough that the interpreters' start (~0.02 s) is a small part of it.
MACHINE_LOOP = "total = 0\nfor i in range(4_000_000):\n    total += i\n"


def _loops_wall_s(*, copies: int, env: dict, timeout_s: float) -> float:
    """Seconds from starting `copies` interpreters running MACHINE_LOOP at once to the last's end."""
    start = time.perf_counter()
    processes = [subprocess.Popen([sys.executable, "-c", MACHINE_LOOP], env=env) for _ in range(copies)]
    _wait_all(processes, timeout_s=timeout_s)
    return time.perf_counter() - start


def _wait_all(processes: Sequence[subprocess.Popen], *, timeout_s: float) -> None:
    try:
        for process in processes:
            if process.wait(timeout=timeout_s) != 0:
                raise RuntimeError(f"the machine's scaling loop failed ({process.returncode})")
    finally:
        for process in processes:
            if process.poll() is None:
                process.kill()
                process.wait()
