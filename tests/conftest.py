"""Shared fixtures for the foundation tests (MPC, bicycle plant, scenarios, CLI)."""

from __future__ import annotations

import numpy as np
import pytest

from mpc.params import VehicleParams, load_vehicle_params
from rcvsim.path import Projection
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
