"""The car's sensor channels as the scenario's `noise:` section configures them (issue 15).

    noise:
      enabled: true              # off: every channel exact (no noise, no bias, no RTK error)
      gnss:                      # position (+ dual-antenna heading, + Doppler velocity)
        rate_hz: 10
        latency_s: 0.1
        position_sigma_m: 0.015  # Table 4.1 X, Y
        rtk_m: 0.025             # §4.6: uniform +-rtk_m on X and Y
        heading: true
        heading_sigma_rad: 0.018 # Table 4.1 psi
        velocity: true
        velocity_sigma_mps: 0.1  # Table 4.1 vx, vy (per world axis)
        outage: {start_s: 10, duration_s: 2}   # or a list of such windows: no fix inside
      imu:                       # at the control rate
        yaw_rate_sigma_radps: 0.018     # Table 4.1 r
        accel_sigma_mps2: 0.05
        yaw_rate_bias_sigma_radps: 0.005
        accel_bias_sigma_mps2: 0.05
      wheels: {speed_sigma_mps: 0.05}

These channels exist only for `estimator: ekf`; with `estimator: none` the thesis's channels
(noise.sigma, noise.rtk_m, noise.latency_s; rcvsim.sensors) feed the controller as before.
Values not in Table 4.1 are typical automotive figures (docs/estimation.md states why); their
ranges are rcvsim.bounds's (docs/bounds.md).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from rcvsim.config import Fields, ScenarioError
from rcvsim.numbers import shown

ESTIMATORS = ("none", "ekf")
_GNSS_KEYS = ("rate_hz", "latency_s", "position_sigma_m", "rtk_m", "heading", "heading_sigma_rad",
              "velocity", "velocity_sigma_mps", "outage")
_IMU_KEYS = ("yaw_rate_sigma_radps", "accel_sigma_mps2", "yaw_rate_bias_sigma_radps", "accel_bias_sigma_mps2")
_WHEEL_KEYS = ("speed_sigma_mps",)
CHANNEL_KEYS = ("gnss", "imu", "wheels")


@dataclasses.dataclass(frozen=True)
class GnssSpec:
    rate_hz: float = 10.0
    latency_s: float = 0.1
    position_sigma_m: float = 0.015
    rtk_m: float = 0.025
    heading: bool = True
    heading_sigma_rad: float = 0.018
    velocity: bool = True
    velocity_sigma_mps: float = 0.1
    outages_s: tuple[tuple[float, float], ...] = ()   # (start, end) windows without a fix

    def in_outage(self, time_s: float) -> bool:
        return any(start <= time_s < end for start, end in self.outages_s)


@dataclasses.dataclass(frozen=True)
class ImuSpec:
    yaw_rate_sigma_radps: float = 0.018
    accel_sigma_mps2: float = 0.05
    # Turn-on biases: drawn once a run from N(0, sigma), constant over the run.
    yaw_rate_bias_sigma_radps: float = 0.005
    accel_bias_sigma_mps2: float = 0.05


@dataclasses.dataclass(frozen=True)
class WheelSpeedSpec:
    speed_sigma_mps: float = 0.05


@dataclasses.dataclass(frozen=True)
class ChannelSpec:
    """The estimator's sensor channels; `enabled` is noise.enabled (off: exact channels)."""

    enabled: bool = False
    gnss: GnssSpec = GnssSpec()
    imu: ImuSpec = ImuSpec()
    wheels: WheelSpeedSpec = WheelSpeedSpec()


def parse_channels(noise: Fields, *, enabled: bool) -> ChannelSpec:
    """noise.gnss, noise.imu and noise.wheels of an already opened `noise:` section."""
    g = noise.section("gnss", accepted=_GNSS_KEYS, default={})
    defaults = GnssSpec()
    # The ranges of these values are rcvsim.bounds's (docs/bounds.md), checked on the parsed scenario;
    # only the RTK's uniform draw needs a bound here (beyond ~1e308 it overflows).
    gnss = GnssSpec(
        rate_hz=g.number("rate_hz", defaults.rate_hz, positive=True),
        latency_s=g.number("latency_s", defaults.latency_s, minimum=0.0),
        position_sigma_m=g.number("position_sigma_m", defaults.position_sigma_m, minimum=0.0),
        rtk_m=g.number("rtk_m", defaults.rtk_m, minimum=0.0, maximum=1000.0),
        heading=g.boolean("heading", defaults.heading),
        heading_sigma_rad=g.number("heading_sigma_rad", defaults.heading_sigma_rad, minimum=0.0),
        velocity=g.boolean("velocity", defaults.velocity),
        velocity_sigma_mps=g.number("velocity_sigma_mps", defaults.velocity_sigma_mps, minimum=0.0),
        outages_s=_outages(g.raw("outage", []), where=g.at("outage")))
    i = noise.section("imu", accepted=_IMU_KEYS, default={})
    imu_defaults = ImuSpec()
    imu = ImuSpec(**{key: i.number(key, getattr(imu_defaults, key), minimum=0.0) for key in _IMU_KEYS})
    w = noise.section("wheels", accepted=_WHEEL_KEYS, default={})
    wheels = WheelSpeedSpec(speed_sigma_mps=w.number("speed_sigma_mps", WheelSpeedSpec().speed_sigma_mps,
                                                     minimum=0.0))
    return ChannelSpec(enabled=enabled, gnss=gnss, imu=imu, wheels=wheels)


def _outages(raw: Any, *, where: str) -> tuple[tuple[float, float], ...]:
    windows = [raw] if isinstance(raw, dict) else raw
    if not isinstance(windows, list):
        raise ScenarioError(f"{where}: expected {{start_s, duration_s}} or a list of them")
    out = []
    for n, window in enumerate(windows):
        at = f"{where}[{n}]" if isinstance(raw, list) else where
        f = Fields(window, at, accepted=("start_s", "duration_s"))
        start = f.number("start_s", minimum=0.0)
        if start == 0.0:
            # The EKF starts from the fix of step 0 (the car at rest, the receiver locked); a
            # window from 0 takes it away and leaves the filter nothing to start from.
            raise ScenarioError(f"{f.at('start_s')}: must be > 0: the filter starts from the first fix, at t = 0 "
                                f"(an outage from the start leaves it none), got 0")
        duration = f.number("duration_s", positive=True)
        out.append((start, start + duration))
    return tuple(out)


def parse_estimator(raw: Any) -> str:
    if not isinstance(raw, str) or raw not in ESTIMATORS:
        raise ScenarioError(f"estimator: unknown {shown(raw)}; accepted: {', '.join(ESTIMATORS)}")
    return raw


__all__ = ["ChannelSpec", "GnssSpec", "ImuSpec", "WheelSpeedSpec", "parse_channels", "parse_estimator",
           "ESTIMATORS"]
