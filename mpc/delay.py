"""Delay compensation: predict the measured state through a known delay before planning.

A measurement that is `latency` old and a command that reaches the actuators `dead time` after
it is issued leave the controller a gap of delay = latency + dead time between the state it
sees and the state its new command will act on. Over that gap the vehicle is driven by commands
already sent: counting back from the end of the gap, each command issued in the last delay
holds for one control period (the newest last), the oldest for what remains. This is the same
for any split of the delay into latency and dead time, so only the total is needed.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from mpc.types import VehicleState

# A delay within this many periods of a whole number of periods is that whole number, so float
# rounding (0.15 / 0.05 = 2.9999999999999996) never adds a period or splits one into a 1e-16 s
# piece. Shared by every delay of the testbed (sensor latency, dead time, GNSS latency).
WHOLE_TOLERANCE = 1e-9


def whole_rounded_periods(*, delay_s: float, ts_s: float) -> float:
    """delay_s / ts_s, made the whole number it is within WHOLE_TOLERANCE of."""
    periods = delay_s / ts_s
    whole = round(periods)
    return float(whole) if abs(periods - whole) < WHOLE_TOLERANCE else periods


def periods_spanned(*, delay_s: float, ts_s: float) -> int:
    """How many sent commands act within delay_s: ceil(delay_s / ts_s), float rounding aside."""
    return int(math.ceil(whole_rounded_periods(delay_s=delay_s, ts_s=ts_s)))


class CommandHistory:
    """The last `length` inputs sent, shape (nu,) each; zeros stand for those before the first."""

    def __init__(self, *, nu: int, length: int) -> None:
        self._nu = nu
        self._length = length
        self.reset()

    def reset(self) -> None:
        self._inputs = collections.deque([np.zeros(self._nu)] * self._length, maxlen=max(self._length, 1))

    def __len__(self) -> int:
        return self._length

    def push(self, u: np.ndarray) -> None:
        if self._length:
            self._inputs.append(np.array(u, dtype=float))

    def recent(self) -> np.ndarray:
        """(length, nu) inputs, oldest first."""
        return np.array(self._inputs).reshape(self._length, self._nu)


def predict_through_delay(model, z: np.ndarray, *, inputs: np.ndarray, delay_s: float, ts_s: float) -> np.ndarray:
    """z (nz,) stepped with model.step through delay_s: inputs (n, nu) oldest first, n =
    periods_spanned(delay_s, ts_s); the newest holds for the last ts_s, the oldest for
    delay_s - (n - 1) ts_s."""
    n = periods_spanned(delay_s=delay_s, ts_s=ts_s)
    if len(inputs) != n:
        raise ValueError(f"inputs: {n} commands span a delay of {delay_s:g} s at ts {ts_s:g} s, got {len(inputs)}")
    out = np.array(z, dtype=float)
    for i, u in enumerate(inputs):
        duration = delay_s - (n - 1) * ts_s if i == 0 else ts_s
        if duration > 0.0:
            out = model.step(out, u, ts_s=duration)
    return out


def vehicle_state(model, z: np.ndarray, *, like: VehicleState) -> VehicleState:
    """The VehicleState of a model state z (nz,): fields the model has come from z (a kinematic
    model's rear-axle X, Y moved back to the CoG), the others from `like`."""
    back = getattr(model, "point_behind_cog_m", 0.0)
    if back:
        z = model.moved_along_heading(z, distance_m=back)
    return dataclasses.replace(like, **{name: float(value) for name, value in zip(model.state_names, z)})
