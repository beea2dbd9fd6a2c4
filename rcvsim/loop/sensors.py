"""Sensor noise of thesis Table 4.1 plus the network-RTK position error (§4.6), and latency.

Each measured state field gets zero-mean Gaussian noise with the scenario's sigma; X and Y
also get a uniformly distributed error within +-rtk_m. The generator comes from the run's seed.

Latency: the sensors sample the true state every control period (noise is drawn at sampling,
in the same order as without latency), and each channel hands the controller the sample of
t - latency. A latency between two samples is interpolated linearly between them (heading
along the shorter arc); a whole number of periods returns a stored sample exactly. Before the
first sample is old enough the first one is returned (the car stood there before the start).
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from mpc.delay import whole_rounded_periods
from mpc.types import VehicleState
from rcvsim.inputs.scenario import NoiseSpec

CHANNELS = ("x_m", "y_m", "yaw_rad", "vx_mps", "vy_mps", "yaw_rate_radps")


class Sensors:
    """The thesis's measurement of the state (scenario `noise:`), without an estimator.

    `measure(state)` returns the VehicleState the controller sees: each channel plus Gaussian
    noise of its sigma (and a uniform RTK error of +-rtk_m on x and y) when noise is enabled,
    then delayed by its latency_s (linear interpolation between control periods when the
    latency is not whole).
    """

    def __init__(self, noise: NoiseSpec, *, rng: np.random.Generator, ts_s: float) -> None:
        self._noise = noise
        self._rng = rng
        # Whole-rounded, so float rounding never turns an exact shift into a blend.
        lags = {name: whole_rounded_periods(delay_s=noise.latency_s[name], ts_s=ts_s) for name in CHANNELS}
        self._lag_periods = lags
        self._delayed = any(lag > 0.0 for lag in lags.values())
        # Newest sample first; two beyond the longest lag so its interpolation has both ends.
        self._history: collections.deque[VehicleState] = collections.deque(
            maxlen=int(math.ceil(max(lags.values()))) + 2)

    def measure(self, state: VehicleState) -> VehicleState:
        sample = self._sample(state)
        if not self._delayed:
            return sample
        self._history.appendleft(sample)
        return VehicleState(**{name: self._delayed_value(name) for name in CHANNELS})

    def _sample(self, state: VehicleState) -> VehicleState:
        if not self._noise.enabled:
            return state
        sigma = self._noise.sigma
        draws = self._rng.normal(0.0, [sigma[n] for n in CHANNELS])
        rtk = self._rng.uniform(-self._noise.rtk_m, self._noise.rtk_m, size=2)
        noisy = {n: getattr(state, n) + d for n, d in zip(CHANNELS, draws)}
        noisy["x_m"] += rtk[0]
        noisy["y_m"] += rtk[1]
        return dataclasses.replace(state, **noisy)

    def _delayed_value(self, name: str) -> float:
        lag = self._lag_periods[name]
        whole = int(math.floor(lag))
        fraction = lag - whole
        last = len(self._history) - 1
        newer = getattr(self._history[min(whole, last)], name)
        if fraction == 0.0:
            return newer
        older = getattr(self._history[min(whole + 1, last)], name)
        step = older - newer
        if name == "yaw_rad":
            step = math.remainder(step, 2.0 * math.pi)
        return newer + fraction * step
