"""The car's sensors for the estimator: GNSS, IMU and wheel speeds (configured in noise:, see
rcvsim.estimation.config).

Sampling: the plant is read once a control period, so every channel samples at control steps.
The IMU and the wheel-speed sensors sample every step. The gyro reads the yaw rate of that
instant; the accelerometer, like a real IMU's delta-velocity output, the mean body-frame
specific force over the period that just ended (from the change of vx and vy and the yaw rate
at both ends; gravity compensated: a flat-road IMU). Wheel speeds: the MuJoCo wheels' spin
times the nominal radius, or on a plant without wheels (the bicycle) the CoG velocity carried to
each wheel and projected on its heading (rcvsim.estimation.model.wheel_speed).
A GNSS epoch is the first step at or after each tick of rate_hz (so the mean rate is exact);
its fix (position, dual-antenna heading, Doppler velocity: horizontal, world frame; a 3D body's
vx, vy projected by the cosines of the plant's grade and bank) reaches the
filter latency_s later, at the first step at or after that time, tagged with the step it was
sampled at. No epoch inside an outage window. At step 0 the car stands still, so the first
epoch's fix is handed over at once (the receiver has had it for longer than its latency).

The `real` IMU (noise.imu.model, issue 23) reads instead the specific force at its mounting
point: the same mean kinematic acceleration of the CoG, plus the lever arm's terms (centripetal
-r^2 l and tangential r_dot x l, planar: the yaw rate's), plus g times the world's up axis in body
axes, averaged over both ends of the step (specific_force_mps2). The up axis is the plant's own
(MuJoCo: the chassis's attitude, suspension roll and pitch included) or, for a plant whose body
lies in the road (the bicycle), the road's from grade and bank (road_up_body). Its biases start
at the turn-on draw and walk: each step after the first adds N(0, walk^2 dt) to each.

Errors: Gaussian with the channel's sigma, the GNSS position also uniform within +-rtk_m, the IMU's
turn-on biases drawn once at the start. Draw order is fixed: the biases, then per step the gyro, the
accelerometer (2), the wheels (4), and at an epoch position (2), RTK (2), heading, velocity (2), so
a seed gives the same run every time; the `real` IMU draws its three bias steps first in each step
after the first (the ideal IMU draws nothing more, so its runs stay as they were). With
noise.enabled false nothing is drawn and every channel is exact.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mpc.delay import WHOLE_TOLERANCE, periods_spanned
from mpc.types import VehicleState
from rcvsim.estimation import model
from rcvsim.estimation.config import ChannelSpec


@dataclasses.dataclass(frozen=True)
class GnssFix:
    """One GNSS epoch: sampled at control step sample_step, delivered latency later.

    position_m: world (X, Y) of the antenna [m]; heading_rad: dual-antenna heading, None
    without one; velocity_mps: world (vX, vY) [m/s], None when the velocity is not used.
    """

    sample_step: int
    position_m: tuple[float, float]
    heading_rad: float | None          # None: no dual antenna
    velocity_mps: tuple[float, float] | None   # world frame; None: not used


@dataclasses.dataclass(frozen=True)
class Readings:
    """What the sensors hand over at one control step."""

    step: int
    yaw_rate_radps: float
    ax_mps2: float                      # mean over the step that just ended (0 at step 0)
    ay_mps2: float
    wheel_speeds_mps: tuple[float, ...]   # FL, FR, RL, RR
    steer_front_rad: float
    steer_rear_rad: float
    fixes: tuple[GnssFix, ...] = ()     # delivered at this step (sampled earlier)


def road_up_body(*, grade_rad: float, bank_rad: float) -> tuple[float, float, float]:
    """The world's up axis in body axes for a body lying in the road (rcvsim's RoadFeel signs:
    grade > 0 rises ahead, bank > 0 falls to the left): (sin grade, -sin bank cos grade,
    cos bank cos grade), the road's pitch then roll."""
    cg = math.cos(grade_rad)
    return (math.sin(grade_rad), -math.sin(bank_rad) * cg, math.cos(bank_rad) * cg)


def specific_force_mps2(*, accel_cog_mps2: tuple[float, float], up_body: tuple[float, float, float],
                        yaw_rate_radps: float, yaw_accel_radps2: float, lever_arm_m: tuple[float, float],
                        gravity_mps2: float) -> tuple[float, float]:
    """(fx, fy) [m/s^2], what an accelerometer at lever_arm_m (body x, y from the CoG) reads: the
    CoG's kinematic acceleration in body axes accel_cog_mps2 (v_dot - r vy, vy_dot + r vx), the
    rigid body's w x (w x l) + alpha x l with w = r about the body's z axis, and g times the
    world's up axis (a resting accelerometer reads +g upwards)."""
    lx, ly = lever_arm_m
    r2 = yaw_rate_radps * yaw_rate_radps
    fx = accel_cog_mps2[0] - r2 * lx - yaw_accel_radps2 * ly + gravity_mps2 * up_body[0]
    fy = accel_cog_mps2[1] - r2 * ly + yaw_accel_radps2 * lx + gravity_mps2 * up_body[1]
    return fx, fy


class CarSensors:
    """The car's sensor channels of a run with the EKF: GNSS, IMU (ideal or real) and the four
    wheel speeds, with their noise, turn-on biases and bias walks drawn from rng.

    `read(state, ...)` turns the true VehicleState of a control step into its Readings;
    GNSS fixes are held back latency_steps periods and dropped in outages. biases: the
    yaw-rate [rad/s] and accelerometer x, y [m/s^2] biases as they stand.
    """

    def __init__(self, channels: ChannelSpec, *, rng: np.random.Generator, ts_s: float,
                 wheel_positions_m: tuple[tuple[float, float], ...], wheel_radius_m: float,
                 gravity_mps2: float = 9.81) -> None:
        self._spec = channels
        self._gravity_mps2 = gravity_mps2
        self._previous_up: tuple[float, float, float] | None = None
        self._rng = rng
        self._ts_s = ts_s
        self._wheels = wheel_positions_m
        self._radius_m = wheel_radius_m
        imu = channels.imu
        if channels.enabled:
            draws = rng.normal(0.0, [imu.yaw_rate_bias_sigma_radps, imu.accel_bias_sigma_mps2,
                                     imu.accel_bias_sigma_mps2])
            self.biases = (float(draws[0]), float(draws[1]), float(draws[2]))
        else:
            self.biases = (0.0, 0.0, 0.0)   # yaw rate [rad/s], ax, ay [m/s^2]
        self.latency_steps = periods_spanned(delay_s=channels.gnss.latency_s, ts_s=ts_s)
        self._pending: list[tuple[int, GnssFix]] = []
        self._previous: VehicleState | None = None
        self._step = 0

    def read(self, state: VehicleState, *, steer_front_rad: float, steer_rear_rad: float,
             spins_radps: tuple[float, ...] = (), grade_rad: float = 0.0, bank_rad: float = 0.0,
             up_body: tuple[float, float, float] | None = None) -> Readings:
        """The readings of the true `state` at this step; spins_radps: the wheels' spin rates
        (FL, FR, RL, RR), empty for a plant without wheels; grade, bank and up_body: the
        plant's (PlantObservation), read by the `real` IMU only."""
        k, spec, rng = self._step, self._spec, self._rng
        on = spec.enabled
        imu = spec.imu
        previous = self._previous
        if imu.real:
            up = up_body if up_body is not None else road_up_body(grade_rad=grade_rad, bank_rad=bank_rad)
            if on and previous is not None:
                # The bias instability: one random-walk step a period, before this step's noise.
                walk = rng.normal(0.0, [imu.yaw_rate_bias_walk_radps_per_sqrt_s, imu.accel_bias_walk_mps2_per_sqrt_s,
                                        imu.accel_bias_walk_mps2_per_sqrt_s]) * math.sqrt(self._ts_s)
                self.biases = tuple(float(b + w) for b, w in zip(self.biases, walk))
        if previous is None:
            ax = ay = 0.0
            if imu.real:
                # At rest at step 0: gravity alone.
                ax, ay = self._gravity_mps2 * up[0], self._gravity_mps2 * up[1]
        else:
            dt = self._ts_s
            ax = ((state.vx_mps - previous.vx_mps) / dt
                  - 0.5 * (state.yaw_rate_radps * state.vy_mps + previous.yaw_rate_radps * previous.vy_mps))
            ay = ((state.vy_mps - previous.vy_mps) / dt
                  + 0.5 * (state.yaw_rate_radps * state.vx_mps + previous.yaw_rate_radps * previous.vx_mps))
            if imu.real:
                before = self._previous_up
                mean_up = tuple(0.5 * (a + b) for a, b in zip(up, before))
                mean_r2 = 0.5 * (state.yaw_rate_radps ** 2 + previous.yaw_rate_radps ** 2)
                ax, ay = specific_force_mps2(
                    accel_cog_mps2=(ax, ay), up_body=mean_up, yaw_rate_radps=math.sqrt(mean_r2),
                    yaw_accel_radps2=(state.yaw_rate_radps - previous.yaw_rate_radps) / dt,
                    lever_arm_m=imu.lever_arm_m, gravity_mps2=self._gravity_mps2)
        if imu.real:
            self._previous_up = up
        gyro = state.yaw_rate_radps
        if spins_radps and all(math.isfinite(w) for w in spins_radps):
            wheels = [w * self._radius_m for w in spins_radps]
        else:
            s = _state_vector(state)
            steers = (steer_front_rad, steer_front_rad, steer_rear_rad, steer_rear_rad)
            wheels = [float(model.wheel_speed(s, x_m=x, y_m=y, steer_rad=d)[0][0])
                      for (x, y), d in zip(self._wheels, steers)]
        if on:
            bias_r, bias_ax, bias_ay = self.biases
            gyro += bias_r + rng.normal(0.0, imu.yaw_rate_sigma_radps)
            noise = rng.normal(0.0, imu.accel_sigma_mps2, size=2)
            ax += bias_ax + noise[0]
            ay += bias_ay + noise[1]
            wheels = list(np.asarray(wheels) + rng.normal(0.0, spec.wheels.speed_sigma_mps, size=4))
        fixes = []
        if self._epoch(k) and not spec.gnss.in_outage(k * self._ts_s):
            # A 3D body's vx, vy run along the road (its up axis given); a planar plant's are horizontal.
            slope = (grade_rad, bank_rad) if up_body is not None else (0.0, 0.0)
            fix = self._fix(state, k, slope=slope)
            if k == 0:
                fixes.append(fix)
            else:
                self._pending.append((k + self.latency_steps, fix))
        due = [fix for at, fix in self._pending if at <= k]
        self._pending = [(at, fix) for at, fix in self._pending if at > k]
        self._previous = state
        self._step += 1
        return Readings(step=k, yaw_rate_radps=float(gyro), ax_mps2=float(ax), ay_mps2=float(ay),
                        wheel_speeds_mps=tuple(float(w) for w in wheels), steer_front_rad=steer_front_rad,
                        steer_rear_rad=steer_rear_rad, fixes=tuple(fixes + due))

    def _epoch(self, k: int) -> bool:
        if k == 0:
            return True
        rate_ts = self._spec.gnss.rate_hz * self._ts_s
        return math.floor(k * rate_ts + WHOLE_TOLERANCE) > math.floor((k - 1) * rate_ts + WHOLE_TOLERANCE)

    def _fix(self, state: VehicleState, k: int, *, slope: tuple[float, float]) -> GnssFix:
        """slope: (grade, bank) the body's velocity is tilted by; the Doppler velocity is horizontal."""
        g = self._spec.gnss
        x, y, psi = state.x_m, state.y_m, state.yaw_rad
        c, s = math.cos(psi), math.sin(psi)
        hx = state.vx_mps * math.cos(slope[0]) if slope[0] else state.vx_mps
        hy = state.vy_mps * math.cos(slope[1]) if slope[1] else state.vy_mps
        vel = [hx * c - hy * s, hx * s + hy * c]
        if self._spec.enabled:
            rng = self._rng
            noise = rng.normal(0.0, g.position_sigma_m, size=2)
            rtk = rng.uniform(-g.rtk_m, g.rtk_m, size=2)
            x += noise[0] + rtk[0]
            y += noise[1] + rtk[1]
            psi += rng.normal(0.0, g.heading_sigma_rad)
            v_noise = rng.normal(0.0, g.velocity_sigma_mps, size=2)
            vel = [vel[0] + v_noise[0], vel[1] + v_noise[1]]
        return GnssFix(sample_step=k, position_m=(float(x), float(y)),
                       heading_rad=float(psi) if g.heading else None,
                       velocity_mps=(float(vel[0]), float(vel[1])) if g.velocity else None)


def _state_vector(state: VehicleState) -> np.ndarray:
    s = np.zeros(model.STATE_SIZE)
    s[:6] = (state.x_m, state.y_m, state.yaw_rad, state.vx_mps, state.vy_mps, state.yaw_rate_radps)
    return s
