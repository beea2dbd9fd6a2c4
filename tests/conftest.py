"""Shared fixtures for the foundation tests (MPC, bicycle plant, scenarios, CLI)."""

from __future__ import annotations

import numpy as np
import pytest

from mpc.params import LagParams, VehicleParams, load_lag_params, load_vehicle_params
from rcvsim.paths.path import Projection
from rcvsim.road.surface import FlatSurface


class OpenRoad:
    """A road with no edges: only what BicyclePlant asks of a road (surface + locate)."""

    def __init__(self, surface=None) -> None:
        self.surface = surface if surface is not None else FlatSurface()

    def locate(self, x_m: float, y_m: float, *, hint_index: int | None = None) -> tuple[bool, Projection]:
        return True, Projection(index=0, s_m=0.0, lateral_offset_m=0.0, distance_m=0.0)


@pytest.fixture(scope="session")
def params() -> VehicleParams:
    """The RCV parameters of assets/rcv/params.yaml (Table 3.1 plus stated assumptions)."""
    return load_vehicle_params()


@pytest.fixture(scope="session")
def lag() -> LagParams:
    """The lag model's servo and tyre-relaxation values of assets/rcv (mpc.params.load_lag_params)."""
    return load_lag_params()


def _write_small_model_file(path, **discretisation):
    """A model file (rcvsim.inputs.model_file) of the RCV's mass with stiffnesses, inertia and
    lags a little off the thesis's, as `rcvsim identify` would write one; returns path."""
    from rcvsim.inputs.model_file import write_vehicle_model

    write_vehicle_model(path, vehicle={"mass_kg": 600.0, "cornering_stiffness_front_npr": 49000.0,
                                       "cornering_stiffness_rear_npr": 50000.0, "yaw_inertia_kgm2": 990.0},
                        actuator={"steer_lag_front_s": 0.05, "steer_lag_rear_s": 0.05, "dead_time_front_s": 0.0,
                                  "dead_time_rear_s": 0.0, "relaxation_length_m": 0.4},
                        uncertainty={}, fit={}, **discretisation)
    return path


@pytest.fixture(scope="session")
def write_small_model_file():
    """write_small_model_file(path, **discretisation) -> path (_write_small_model_file)."""
    return _write_small_model_file


@pytest.fixture
def rng() -> np.random.Generator:
    """A fixed-seed generator, fresh per test, so each test's random draws are reproducible."""
    return np.random.default_rng(20150601)


@pytest.fixture
def make_open_road():
    """Factory: make_open_road(surface=None) -> an edgeless road on `surface` (flat by default)."""
    return OpenRoad


def _central_difference(fun, x: np.ndarray) -> np.ndarray:
    """d fun / d x by central differences, shape (len(fun(x)), len(x)); steps 1e-6 relative."""
    columns = []
    for j in range(len(x)):
        h = 1e-6 * max(1.0, abs(x[j]))
        e = np.zeros_like(x)
        e[j] = h
        columns.append((fun(x + e) - fun(x - e)) / (2.0 * h))
    return np.stack(columns, axis=-1)


@pytest.fixture(scope="session")
def central_difference():
    """central_difference(fun, x) -> d fun / d x, the finite-difference reference for Jacobians."""
    return _central_difference


# Numbers recorded on another machine (docs/*.json) are compared to this relative tolerance.
# The runs are deterministic on one machine; across CPUs, OpenBLAS picks another kernel and the
# products round differently in the last bit. Through DAQP (exact) and a closed loop of ~1000
# periods that moves the committed metrics by 2e-12 to 6e-12 relative (measured on five kernels
# against a recording from an Intel Xeon); 1e-9 leaves over 100x. Strings, booleans and
# integers (statuses, searched indices) must be equal.
RECORDED_RTOL = 1e-9


def _assert_recorded_row(actual: dict, expected: dict, *, rtol: float | None = None) -> None:
    rtol = RECORDED_RTOL if rtol is None else rtol
    assert set(actual) == set(expected), sorted(set(actual) ^ set(expected))
    for key, want in expected.items():
        got = actual[key]
        if isinstance(want, float) and not isinstance(got, bool) and isinstance(got, (int, float)):
            assert got == pytest.approx(want, rel=rtol, abs=0.0), (key, got, want)
        else:
            assert got == want, (key, got, want)


@pytest.fixture
def assert_recorded_row():
    """assert_recorded_row(actual, expected, *, rtol=None): a result row equals one recorded on
    another machine, floats to rtol (None: RECORDED_RTOL), everything else exactly."""
    return _assert_recorded_row


def _processes(where) -> list[tuple[int, str]]:
    """(pid, command) of the live processes whose /proc/PID/stat fields satisfy where(pgrp, ppid)."""
    import os
    from pathlib import Path

    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            stat = (entry / "stat").read_text()
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        # Fields after the command name (which may hold spaces) in parentheses: state ppid pgrp.
        state, ppid, pgrp = stat[stat.rindex(")") + 2:].split()[:3]
        if state != "Z" and where(int(pgrp), int(ppid)):
            found.append((int(entry.name), command))
    return found


@pytest.fixture
def processes_in_group():
    """processes_in_group(pgid) -> [(pid, command)] of the live processes in that process group."""
    return lambda pgid: _processes(lambda pgrp, ppid: pgrp == pgid)


def _ancestors() -> set[int]:
    import os

    pids, pid = set(), os.getppid()
    while pid > 1 and pid not in pids:
        pids.add(pid)
        try:
            stat = open(f"/proc/{pid}/stat").read()
        except OSError:
            break
        pid = int(stat[stat.rindex(")") + 2:].split()[1])
    return pids


@pytest.fixture(scope="session", autouse=True)
def no_process_outlives_the_suite():
    """The suite's own children must be gone when it ends: a process in pytest's process group
    (tests start subprocesses in it unless they give them a session of their own) whose parent
    is pytest, or init (an orphan: its parent, a test's child, ended without it), was left
    behind by a test. It is killed and reported. Pytest's ancestors and the other commands of
    its pipeline share the group but have other parents; multiprocessing's resource tracker and
    the local pool's fork server are pytest's children by design and end when pytest does (at
    the end of their pipes), but a worker forked by the server (its child) is a stray."""
    import os
    import signal
    import time

    yield
    ancestors, group, pytest_pid = _ancestors(), os.getpgrp(), os.getpid()

    def strays():
        pytest_children = _processes(lambda pgrp, ppid: pgrp == group and ppid == pytest_pid)
        servers = {pid for pid, cmd in pytest_children if "multiprocessing.forkserver" in cmd}
        orphans = _processes(lambda pgrp, ppid: pgrp == group and ppid == 1)
        # A fork server's workers are forks of it (the same command line): known by their parent.
        workers = _processes(lambda pgrp, ppid: ppid in servers)
        return [(pid, cmd) for pid, cmd in pytest_children + orphans
                if pid not in ancestors and not (pid in servers or "multiprocessing.resource_tracker" in cmd)] + workers

    deadline = time.monotonic() + 5.0   # a child that is exiting gets a moment to finish
    while strays() and time.monotonic() < deadline:
        time.sleep(0.1)
    left = strays()
    for pid, _ in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert left == [], f"processes the tests started are still running: {left}"
