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
        model: ideal             # or real; `imu: real` is short for {model: real}
        yaw_rate_sigma_radps: 0.018     # Table 4.1 r
        accel_sigma_mps2: 0.05
        yaw_rate_bias_sigma_radps: 0.005
        accel_bias_sigma_mps2: 0.05
        yaw_rate_bias_walk_radps_per_sqrt_s: 0   # real: 2e-5
        accel_bias_walk_mps2_per_sqrt_s: 0       # real: 5e-4
        lever_arm_m: [0, 0]      # the IMU from the CoG, body x, y; real: [0.4, 0.1]
      wheels: {speed_sigma_mps: 0.05}

The IMU models: `ideal` (the default, issue 15's) reads the planar kinematic specific force, as a
gravity compensated IMU at the CoG on a flat road would, with constant turn-on biases. `real`
(issue 23) reads what an automotive MEMS IMU reads: the specific force at its mounting point,
gravity included (the road's grade and bank and the body's own roll and pitch: the world's up
axis in body axes times g), the lever arm's centripetal and tangential terms, and biases that
walk (a random walk from the turn-on value). `real` changes the defaults of the other keys to
REAL_IMU's (docs/estimation.md gives each number's class of sensor); a key given still wins.

These channels exist only for `estimator: ekf`; with `estimator: none` the thesis's channels
(noise.sigma, noise.rtk_m, noise.latency_s; rcvsim.loop.sensors) feed the controller as before.
Values not in Table 4.1 are typical automotive figures (docs/estimation.md states why); their
ranges are rcvsim.inputs.bounds's (docs/bounds.md).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from rcvsim.util.config import Fields, ScenarioError
from rcvsim.util.numbers import shown

ESTIMATORS = ("none", "ekf")
_GNSS_KEYS = ("rate_hz", "latency_s", "position_sigma_m", "rtk_m", "heading", "heading_sigma_rad",
              "velocity", "velocity_sigma_mps", "outage")
_IMU_NUMBER_KEYS = ("yaw_rate_sigma_radps", "accel_sigma_mps2", "yaw_rate_bias_sigma_radps", "accel_bias_sigma_mps2",
                    "yaw_rate_bias_walk_radps_per_sqrt_s", "accel_bias_walk_mps2_per_sqrt_s")
_IMU_KEYS = ("model", *_IMU_NUMBER_KEYS, "lever_arm_m")
IMU_MODELS = ("ideal", "real")
_WHEEL_KEYS = ("speed_sigma_mps",)
CHANNEL_KEYS = ("gnss", "imu", "wheels")


@dataclasses.dataclass(frozen=True)
class GnssSpec:
    """The GNSS receiver: fix rate [Hz], latency [s], position noise sigma [m] plus a uniform
    RTK error of +-rtk_m, the optional dual-antenna heading and velocity with their sigmas,
    and outage windows [s]."""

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
    """The IMU: model "ideal" (a yaw-rate gyro and an accelerometer of the CoG's kinematic
    acceleration) or "real" (specific force at lever_arm_m, gravity included); white-noise
    sigmas, turn-on bias sigmas and bias-walk densities, each field in its unit. REAL_IMU holds
    the real model's defaults."""

    model: str = "ideal"                # IMU_MODELS
    yaw_rate_sigma_radps: float = 0.018
    accel_sigma_mps2: float = 0.05
    # Turn-on biases: drawn once a run from N(0, sigma); then a random walk of these densities
    # (the bias instability; 0: constant over the run).
    yaw_rate_bias_sigma_radps: float = 0.005
    accel_bias_sigma_mps2: float = 0.05
    yaw_rate_bias_walk_radps_per_sqrt_s: float = 0.0
    accel_bias_walk_mps2_per_sqrt_s: float = 0.0
    # Where the IMU sits from the CoG in body axes (x forward, y left) [m]; `real` only.
    lever_arm_m: tuple[float, float] = (0.0, 0.0)

    @property
    def real(self) -> bool:
        return self.model == "real"


# The `real` model's defaults, each a typical figure of its class (docs/estimation.md, "The real
# IMU"): an automotive 6-axis MEMS IMU of the ESC/airbag grade (Bosch SMI/SMG-, ST ASM330-class).
REAL_IMU = ImuSpec(
    model="real",
    # White noise at the 0.03 s control period, vehicle vibration included: the class's noise
    # density (gyro ~0.005 deg/s/sqrt(Hz), accel ~80 ug/sqrt(Hz)) gives 5e-4 rad/s and 5e-3 m/s^2
    # for a 0.03 s mean; body vibration on a road is several times that.
    yaw_rate_sigma_radps=0.003,
    accel_sigma_mps2=0.03,
    # What is left of the zero-rate / zero-g offsets after the car's standstill calibration
    # (class: +-1 deg/s and +-20-40 mg over temperature uncalibrated).
    yaw_rate_bias_sigma_radps=0.005,
    accel_bias_sigma_mps2=0.1,
    # Bias instability as a random walk (class: ~3 deg/h gyro, ~0.05 mg accel in-run, times ~10
    # for temperature drift on a warming car).
    yaw_rate_bias_walk_radps_per_sqrt_s=2e-5,
    accel_bias_walk_mps2_per_sqrt_s=5e-4,
    # An ESC/airbag unit on the tunnel, ahead of and beside the CoG.
    lever_arm_m=(0.4, 0.1),
)


@dataclasses.dataclass(frozen=True)
class WheelSpeedSpec:
    """The four wheel-speed sensors: white noise of each reading [m/s]."""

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
    # The ranges of these values are rcvsim.inputs.bounds's (docs/bounds.md), checked on the parsed scenario;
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
    imu = _imu(noise)
    w = noise.section("wheels", accepted=_WHEEL_KEYS, default={})
    wheels = WheelSpeedSpec(speed_sigma_mps=w.number("speed_sigma_mps", WheelSpeedSpec.speed_sigma_mps,
                                                     minimum=0.0))
    return ChannelSpec(enabled=enabled, gnss=gnss, imu=imu, wheels=wheels)


def _imu(noise: Fields) -> ImuSpec:
    raw = noise.raw("imu", {})
    if isinstance(raw, str):
        raw = {"model": raw}   # `imu: real`
    i = Fields(raw, noise.at("imu"), accepted=_IMU_KEYS)
    kind = i.string("model", ImuSpec.model, choices=IMU_MODELS)
    defaults = REAL_IMU if kind == "real" else ImuSpec()
    values = {key: i.number(key, getattr(defaults, key), minimum=0.0) for key in _IMU_NUMBER_KEYS}
    lever = i.numbers("lever_arm_m", defaults.lever_arm_m)
    if len(lever) != 2 or any(abs(v) > 5.0 for v in lever):
        raise ScenarioError(f"{i.at('lever_arm_m')}: expected [x, y] in metres within +-5 (the IMU's place "
                            f"on the car from the CoG), got {list(lever)}")
    if kind != "real" and any(lever):
        raise ScenarioError(f"{i.at('lever_arm_m')}: only with model: real (the ideal IMU sits at the CoG)")
    return ImuSpec(model=kind, lever_arm_m=(float(lever[0]), float(lever[1])), **values)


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


__all__ = ["ChannelSpec", "GnssSpec", "ImuSpec", "REAL_IMU", "IMU_MODELS", "WheelSpeedSpec", "parse_channels",
           "parse_estimator", "ESTIMATORS"]
