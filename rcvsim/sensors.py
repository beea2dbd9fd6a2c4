"""Sensor noise of thesis Table 4.1 plus the network-RTK position error (§4.6).

Each measured state field gets zero-mean Gaussian noise with the scenario's sigma; X and Y
also get a uniformly distributed error within +-rtk_m. The generator comes from the run's seed.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mpc.types import VehicleState
from rcvsim.scenario import NoiseSpec


class Sensors:
    def __init__(self, noise: NoiseSpec, *, rng: np.random.Generator) -> None:
        self._noise = noise
        self._rng = rng

    def measure(self, state: VehicleState) -> VehicleState:
        if not self._noise.enabled:
            return state
        sigma = self._noise.sigma
        names = ("x_m", "y_m", "yaw_rad", "vx_mps", "vy_mps", "yaw_rate_radps")
        draws = self._rng.normal(0.0, [sigma[n] for n in names])
        rtk = self._rng.uniform(-self._noise.rtk_m, self._noise.rtk_m, size=2)
        noisy = {n: getattr(state, n) + d for n, d in zip(names, draws)}
        noisy["x_m"] += rtk[0]
        noisy["y_m"] += rtk[1]
        return dataclasses.replace(state, **noisy)
