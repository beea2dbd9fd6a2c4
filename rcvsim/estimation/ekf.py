"""The extended Kalman filter between the car's sensors and the controllers.

Per control step k: propagate the state with the accelerometer (rcvsim.estimation.model), then
update sequentially with step k's measurements: GNSS position, heading and velocity first (so a
heading is fixed before the heading-dependent velocity is used), then the gyro and the four
wheel speeds. Updates use the Joseph form, which keeps P symmetric and positive with the tiny
variances of exact channels.

GNSS latency by buffering and re-propagating: each step's prior, accelerometer input and
measurements are kept for the last latency + 2 steps. A fix sampled at step j < k is added to
step j's measurements and the filter is run again from step j's prior to step k: the result is
the estimate the filter would have had with the fix on time. A fix older than the buffer is
dropped (counted in `stale_fixes`).

Noise: R of each channel is its configured variance (GNSS position: sigma^2 plus the RTK
uniform's rtk^2/3) plus what its measurement model leaves out: nothing for GNSS and the gyro,
which measure states; the wheel-speed model's error for the wheels. With noise off the sensor
variances are 0, floored at R_FLOOR so each update stays a division by a positive number; GNSS
and gyro updates then take their readings whole.
The road (issue 23): the filter looks up the map's grade and bank at its own pose before each
step's propagation (`surface`, the road the run drives; kept with the step, so re-propagation
after a late fix uses the same numbers). vx and vy run along the road, GNSS positions and
velocities are horizontal: the model projects with cos(grade) and cos(bank) (model.propagate).
With the `real` IMU it also takes gravity out of the specific force with the map's attitude
(channels.road_up_body), and the lever arm's terms with its own yaw rate (the tangential term
from the change of its posterior yaw rate over the step before); the body's roll and pitch on the
suspension as gains on the road-frame specific force (EkfTuning.body_roll_gain, body_pitch_gain,
by plant: PLANT_TUNING), what they leave as accelerometer noise (body_attitude_sigma_rad).
With the real IMU the biases walk: Q adds the configured walk densities.
NIS: each update's innovation' S^-1 innovation, kept per step and kind (Estimate.nis).

Q: the accelerometer's noise through the input Jacobian, a random walk on the yaw rate (the
model has no steering dynamics), slow random walks on the biases, and small model-error noises
on position, heading and velocity (EkfTuning).
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from mpc.types import VehicleState
from rcvsim.estimation import model
from rcvsim.estimation.channels import GnssFix, Readings, road_up_body
from rcvsim.estimation.config import ChannelSpec

R_FLOOR = 1e-14
# Without a dual antenna the filter starts with this heading uncertainty (a compass-grade guess).
INITIAL_HEADING_SIGMA_RAD = 0.1
# Side slip at rest is zero, known to this standard deviation.
INITIAL_VY_SIGMA_MPS = 0.01


@dataclasses.dataclass(frozen=True)
class EkfTuning:
    """The filter's own noise model: what it assumes beyond the sensors' configured noise.

    Densities are white-noise spectral densities (a random walk of density q grows by
    q sqrt(t)); each field's unit and where its value was measured are beside it. The plant
    picks the body gains and the propagation form (PLANT_TUNING, by plant name).
    """

    # Yaw acceleration as white noise [rad/s^2 per sqrt(Hz)]. The s-turn at 50 kph needs ~0.13 rad/s^2
    # from its curvature ramps; the dynamic MPCs' corrections on the MuJoCo car more. Tuned on
    # sturn_noisy (seeds 1-3, 7; docs/estimation.md): 0.05 fits dynamic-2ws (NEES of r ~1 a dof)
    # but is overconfident with dynamic-4ws (~2.5), 0.3 and more leave the gyro unfiltered.
    yaw_accel_density: float = 0.1
    # Bias instability [unit/s per sqrt(Hz)] as a fraction of the turn-on bias sigma: the bias
    # may drift by ~this share of its spread in a second.
    bias_drift_fraction: float = 0.01
    # What the model leaves out (chassis roll and pitch moving the GNSS antenna and the IMU, the
    # discretisation) as white noise on the position [m per sqrt(s)] and velocity
    # [m/s per sqrt(s)]. Never zero: with exact channels it keeps P well above R_FLOOR, so each
    # update takes the measurement whole.
    position_density: float = 0.001
    velocity_density: float = 0.005
    # The wheels' slip k_w: its spread at the start and how fast it changes [1 per sqrt(s)]
    # (it follows the drive force).
    wheel_slip_sigma: float = 0.01
    wheel_slip_density: float = 0.002
    # What the wheel-speed model leaves out, whatever the sensor's noise: the model has one slip
    # k_w for all four wheels, but each wheel slips by its own load and drive force. Measured on
    # the MuJoCo car (sturn, noise off, dynamic-4ws): a wheel against the model with the common
    # slip fitted, rms 0.0145 m/s = 0.14 % of its speed (p99 0.35 %); below 1 m/s at most
    # 0.007 m/s. As a sigma [m/s] plus a share of the measured speed. Never zero: with noise off
    # four exact wheels contradicted each other and the GNSS by this much, P collapsed, and the
    # filter lost the car (vx error rms 583 m/s on the s-turn).
    wheel_model_sigma_mps: float = 0.005
    wheel_model_speed_fraction: float = 0.0015
    # The heading's model error [rad per sqrt(s)]. Set when the filter turned psi by the gyro's
    # rate at the start of each period and the chassis by its mean rate over it: 2.3e-4 rad rms
    # a 0.03 s step on the MuJoCo car (the same run), i.e. 1.3e-3 rad/sqrt(s). With the gyro's
    # mean rate and the integrator lead the one-step error is ~1e-5 rad (`python
    # tools/noise_off_gap.py --one-step`), so this is now generous; it is kept because the study
    # tables were made with it. With noise off it keeps P of psi above zero, so a GNSS heading
    # fix still corrects psi.
    heading_density: float = 0.0013
    # The real IMU only: the chassis's roll and pitch on its suspension, which the map's attitude
    # leaves out, as a spread of the attitude [rad]: g times it is added to the accelerometer's
    # noise. See docs/estimation.md "The real IMU" for the MuJoCo car's.
    body_attitude_sigma_rad: float = 0.002
    # The chassis's pitch and roll on its suspension as g times the angle per unit of the specific
    # force in the road's frame (the accelerometer reads (1 + gain) times it). Measured on the
    # MuJoCo car (sturn, noise off, dynamic-4ws, real IMU): the reading less the lever arm and
    # the road-frame specific force (kinematic acceleration plus the map's gravity), fitted on
    # the latter: 0.038 and 0.033, residuals 0.007 and 0.001 m/s^2 rms (the x one with a
    # 0.03 m/s^2 offset the ax bias takes). On banked_sturn the same fit gives 0.039 and 0.037,
    # residuals 0.009 and 0.006 m/s^2; a gain on the kinematic part alone left 0.015 and 0.013.
    # A plant without a suspension (the bicycle) has 0: Estimation takes them by plant (PLANT_TUNING).
    body_pitch_gain: float = 0.0
    body_roll_gain: float = 0.0
    # Whether the plant's vx, vy run along the road's slope (a 3D body: MuJoCo) or are already
    # horizontal (the bicycle integrates its pose with them on any road, eq 4.1-4.3).
    along_slope_velocity: bool = False
    # How the plant moves its pose within a control period: True, continuously (the filter takes
    # the step's midpoint, model.propagate); False, by one forward Euler step from the period's
    # start, which the bicycle plant does (its pose error against a midpoint filter, 1-2 mm a
    # step in a 4 m/s^2 turn, was the noise-off run's epsilon 0.0051 -> 0.0149 m).
    midpoint_propagation: bool = True
    # How far the plant's pose runs ahead of the trapezoid of its rates [s] (model.propagate's
    # lead_s): half the physics sub-step of a plant integrated by semi-implicit Euler sub-steps
    # (MuJoCo), 0 for the bicycle. Set from the plant (Estimation: the plant's integrator_lead_s).
    # Measured on the MuJoCo car (sturn, noise off, dynamic-4ws with the lag model, 20 s;
    # tools/noise_off_gap.py --one-step): the filter's one-step pose error from the true state,
    # 1.1e-4 m and 5.3e-6 rad rms without it, 1.1e-5 m and 7.6e-7 rad with it; it was most of the
    # noise-off run's epsilon above the estimator-free run's (docs/estimation.md, "Noise off").
    integrator_lead_s: float = 0.0


# What the filter knows of each plant's car (EkfTuning's fields); a plant not named: the defaults.
PLANT_TUNING = {"mujoco": {"body_pitch_gain": 0.038, "body_roll_gain": 0.033, "along_slope_velocity": True},
                "bicycle": {"midpoint_propagation": False}}


@dataclasses.dataclass(frozen=True)
class Estimate:
    """The filter's output at one step: the state the controllers get, with covariance."""

    state: VehicleState
    covariance: np.ndarray          # (6, 6) over x, y, psi, vx, vy, r (model.OUTPUT order)
    full_state: np.ndarray          # (10,), biases and wheel slip included (rcvsim.estimation.model)
    full_covariance: np.ndarray     # (10, 10)
    # NIS of this step's updates by kind (gyro, wheel: the four summed) with their dof; the
    # GNSS kinds are those of the fix delivered at this step (sampled earlier), if any.
    nis: dict = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class _Step:
    k: int
    accel: tuple[float, float]      # the accelerometer's input into this step
    gyro: float                     # the gyro's reading at this step (the end of the interval)
    # In update order: the GNSS fix sampled at this step first (at most one: one epoch a step),
    # position, heading, velocity, so the heading is fixed before the heading-dependent velocity
    # is used; then the gyro and the wheels.
    measurements: list
    # The map's (cos grade, cos bank) and up axis in body axes at the pose this step starts from.
    horizontal: tuple[float, float] = (1.0, 1.0)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    nis: dict = dataclasses.field(default_factory=dict)   # kind -> (sum of NIS, dof), latest filtering
    prior: np.ndarray | None = None   # None: not propagated yet (the newest step, see Ekf.step)
    prior_cov: np.ndarray | None = None
    post: np.ndarray | None = None
    post_cov: np.ndarray | None = None


class Ekf:
    """The extended Kalman filter of the module docstring, one control step at a time.

    State (10,) in rcvsim.estimation.model's order: x, y [m, world], psi [rad], vx, vy [m/s,
    body, along the road's slope on a 3D body], r [rad/s], the yaw-rate bias [rad/s], the
    accelerometer's x and y biases [m/s^2] and the wheels' common slip k_w [1]; P (10, 10).
    `step(readings)` takes step k's Readings (accelerometer, gyro, wheel speeds, and GNSS fixes
    that may have been sampled up to latency_steps earlier) and returns the Estimate: the
    VehicleState the controllers get with its (6, 6) covariance over x, y, psi, vx, vy, r, the
    full state and covariance, and the step's NIS by kind. The first step's state is made from
    its readings. `stale_fixes` counts fixes older than the buffer (dropped).

    channels: which sensors and their noise (rcvsim.estimation.config); ts_s: the control
    period [s]; wheel_positions_m: (x, y) of each wheel in body axes [m], order FL, FR, RL, RR.
    """

    def __init__(self, channels: ChannelSpec, *, ts_s: float, wheel_positions_m: tuple[tuple[float, float], ...],
                 latency_steps: int, tuning: EkfTuning = EkfTuning(), surface=None,
                 gravity_mps2: float = 9.81) -> None:
        """surface: the road's (rcvsim.road.surface: feel(x_m, y_m, yaw_rad)), None for a flat road."""
        self._spec = channels
        self._surface = surface
        self._gravity_mps2 = gravity_mps2
        self._real = channels.imu.real
        self._ts_s = ts_s
        self._wheels = wheel_positions_m
        self._tuning = tuning
        self._steps: collections.deque[_Step] = collections.deque(maxlen=latency_steps + 2)
        self.stale_fixes = 0
        on = channels.enabled
        g, imu, w = channels.gnss, channels.imu, channels.wheels

        def var(sigma: float) -> float:
            return max(sigma * sigma, R_FLOOR) if on else R_FLOOR

        self._r_position = var(g.position_sigma_m) + (g.rtk_m ** 2 / 3.0 if on else 0.0)
        self._r_heading = var(g.heading_sigma_rad)
        self._r_velocity = var(g.velocity_sigma_mps)
        self._r_gyro = var(imu.yaw_rate_sigma_radps)
        self._gyro_input_var = imu.yaw_rate_sigma_radps ** 2 if on else 0.0
        self._r_wheel = var(w.speed_sigma_mps)
        self._accel_var = imu.accel_sigma_mps2 ** 2 if on else 0.0
        if self._real:
            self._accel_var += (gravity_mps2 * tuning.body_attitude_sigma_rad) ** 2
        bias_sigma = (imu.yaw_rate_bias_sigma_radps, imu.accel_bias_sigma_mps2, imu.accel_bias_sigma_mps2)
        self._bias_var = np.array([s * s for s in bias_sigma]) if on else np.zeros(3)
        drift = tuning.bias_drift_fraction
        # The constant part of Q, all on its diagonal (each entry from one source): the model
        # error, the yaw rate's and the biases' random walks.
        self._q_diagonal = np.zeros(model.STATE_SIZE)
        self._q_diagonal[[model.X, model.Y]] = tuning.position_density ** 2 * ts_s
        self._q_diagonal[[model.VX, model.VY]] = tuning.velocity_density ** 2 * ts_s
        self._q_diagonal[model.R] = tuning.yaw_accel_density ** 2 * ts_s
        self._q_diagonal[model.PSI] = tuning.heading_density ** 2 * ts_s
        self._q_diagonal[model.B_R:model.K_W] = self._bias_var * drift * drift * ts_s
        if on:
            walks = (imu.yaw_rate_bias_walk_radps_per_sqrt_s, imu.accel_bias_walk_mps2_per_sqrt_s,
                     imu.accel_bias_walk_mps2_per_sqrt_s)
            self._q_diagonal[model.B_R:model.K_W] += np.array([w * w for w in walks]) * ts_s
        self._q_diagonal[model.K_W] = tuning.wheel_slip_density ** 2 * ts_s

    def step(self, readings: Readings) -> Estimate:
        accel = (readings.ax_mps2, readings.ay_mps2)
        if not self._steps:
            prior, prior_cov = self._initial(readings)
            # The initial state is made from this step's readings.
            current = _Step(k=readings.step, accel=accel, gyro=readings.yaw_rate_radps, measurements=[],
                            prior=prior, prior_cov=prior_cov)
            current.horizontal, current.up = self._road(prior)
        else:
            # Its prior comes in _refilter, once, from the posterior before it as it stands
            # after a late fix has been filtered in.
            current = _Step(k=readings.step, accel=accel, gyro=readings.yaw_rate_radps,
                            measurements=self._imu_measurements(readings))
            current.horizontal, current.up = self._road(self._steps[-1].post)
        self._steps.append(current)
        first = len(self._steps) - 1
        for fix in readings.fixes:
            if fix.sample_step == readings.step and len(self._steps) == 1:
                continue   # the initial fix, already in the initial state
            index = fix.sample_step - self._steps[0].k
            if index < 0:
                self.stale_fixes += 1
                continue
            self._steps[index].measurements[:0] = self._gnss_measurements(fix, self._steps[index].horizontal)
            first = min(first, index)
        self._refilter(first)
        nis = {kind: value for kind, value in current.nis.items() if kind in ("gyro", "wheel")}
        for fix in readings.fixes:
            index = fix.sample_step - self._steps[0].k
            if 0 <= index < len(self._steps):
                nis.update({kind: value for kind, value in self._steps[index].nis.items()
                            if kind in ("position", "heading", "velocity")})
        return self._estimate(current, nis)

    def _road(self, s: np.ndarray) -> tuple[tuple[float, float], tuple[float, float, float]]:
        """The map's (cos grade, cos bank) and up axis in body axes at the pose of s."""
        if self._surface is None:
            return (1.0, 1.0), (0.0, 0.0, 1.0)
        feel = self._surface.feel(x_m=float(s[model.X]), y_m=float(s[model.Y]), yaw_rad=float(s[model.PSI]))
        horizontal = ((math.cos(feel.grade_rad), math.cos(feel.bank_rad)) if self._tuning.along_slope_velocity
                      else (1.0, 1.0))
        return (horizontal,
                road_up_body(grade_rad=feel.grade_rad, bank_rad=feel.bank_rad))

    # -- the filter ------------------------------------------------------------------------

    def _refilter(self, first: int) -> None:
        steps = self._steps
        for i in range(first, len(steps)):
            step = steps[i]
            if i > first or step.prior is None:
                before = steps[i - 1]
                # The yaw acceleration of the step before (the lever arm's tangential term).
                yaw_accel = ((before.post[model.R] - steps[i - 2].post[model.R]) / self._ts_s
                             if i >= 2 and steps[i - 2].post is not None else 0.0)
                step.prior, step.prior_cov = self._propagate(before.post, before.post_cov, step,
                                                             yaw_accel_radps2=yaw_accel)
            s, p = step.prior.copy(), step.prior_cov.copy()
            step.nis = {}
            for kind, z, h_of, r in step.measurements:
                s, p, nis = _update(s, p, z=z, h_of=h_of, r=r, angle=kind == "heading")
                total, dof = step.nis.get(kind, (0.0, 0))
                step.nis[kind] = (total + nis, dof + len(z))
            step.post, step.post_cov = s, p

    def _propagate(self, s: np.ndarray, p: np.ndarray, step: _Step, *,
                   yaw_accel_radps2: float) -> tuple[np.ndarray, np.ndarray]:
        dt = self._ts_s
        ax, ay = step.accel
        if self._real:
            # The CoG's kinematic acceleration from the specific force at the IMU: gravity by the
            # map's attitude, the lever arm's terms by the filter's yaw rate (the biases: model).
            g = self._gravity_mps2
            lx, ly = self._spec.imu.lever_arm_m
            r = float(s[model.R])
            ax += r * r * lx + yaw_accel_radps2 * ly
            ay += r * r * ly - yaw_accel_radps2 * lx
            # The body's pitch and roll on the suspension follow the specific force in the road's
            # frame (the load transfer: the bank's and grade's g components as much as the
            # acceleration), and add their own g components in proportion to it.
            t = self._tuning
            ax = ax / (1.0 + t.body_pitch_gain) - g * step.up[0]
            ay = ay / (1.0 + t.body_roll_gain) - g * step.up[1]
        out, jac, g = model.propagate_with_jacobians(s, ax_mps2=ax, ay_mps2=ay, dt_s=dt, horizontal=step.horizontal,
                                                     gyro_end_radps=step.gyro,
                                                     midpoint=self._tuning.midpoint_propagation,
                                                     lead_s=self._tuning.integrator_lead_s)
        accel_in = g[:, :2]
        q = self._accel_var * (accel_in @ accel_in.T) + self._gyro_input_var * np.outer(g[:, 2], g[:, 2])
        q[np.diag_indices(model.STATE_SIZE)] += self._q_diagonal
        cov = jac @ p @ jac.T + q
        return out, 0.5 * (cov + cov.T)

    def _initial(self, readings: Readings) -> tuple[np.ndarray, np.ndarray]:
        """From the first readings: the car stands still at step 0."""
        fix = next((f for f in readings.fixes if f.sample_step == readings.step), None)
        if fix is None:
            raise ValueError("the first readings carry no GNSS fix: the filter cannot start")
        s = np.zeros(model.STATE_SIZE)
        var = np.zeros(model.STATE_SIZE)
        s[model.X], s[model.Y] = fix.position_m
        var[model.X] = var[model.Y] = self._r_position
        if fix.heading_rad is not None:
            s[model.PSI], var[model.PSI] = fix.heading_rad, self._r_heading
        else:
            var[model.PSI] = INITIAL_HEADING_SIGMA_RAD ** 2
        s[model.VX] = float(np.mean(readings.wheel_speeds_mps))
        var[model.VX] = self._wheel_variance(float(np.mean(readings.wheel_speeds_mps))) / len(readings.wheel_speeds_mps)
        var[model.VY] = INITIAL_VY_SIGMA_MPS ** 2 if self._spec.enabled else 0.0
        s[model.R] = readings.yaw_rate_radps
        var[model.R] = self._r_gyro + self._bias_var[0]
        var[model.B_R:model.K_W] = self._bias_var
        var[model.K_W] = self._tuning.wheel_slip_sigma ** 2
        cov = np.diag(var)
        cov[model.R, model.B_R] = cov[model.B_R, model.R] = -self._bias_var[0]   # r = gyro - bias
        return s, cov

    # -- measurements ------------------------------------------------------------------------

    def _gnss_measurements(self, fix: GnssFix, horizontal: tuple[float, float]) -> list:
        out = [("position", np.array(fix.position_m), model.position, self._r_position * np.eye(2))]
        if fix.heading_rad is not None:
            out.append(("heading", np.array([fix.heading_rad]), model.heading, np.array([[self._r_heading]])))
        if fix.velocity_mps is not None:
            def velocity(s, horizontal=horizontal):
                return model.world_velocity(s, horizontal=horizontal)
            out.append(("velocity", np.array(fix.velocity_mps), velocity, self._r_velocity * np.eye(2)))
        return out

    def _imu_measurements(self, readings: Readings) -> list:
        out = [("gyro", np.array([readings.yaw_rate_radps]), model.gyro, np.array([[self._r_gyro]]))]
        steers = (readings.steer_front_rad, readings.steer_front_rad, readings.steer_rear_rad,
                  readings.steer_rear_rad)
        for (x, y), steer, speed in zip(self._wheels, steers, readings.wheel_speeds_mps):
            def h_of(s, x=x, y=y, steer=steer):
                return model.wheel_speed(s, x_m=x, y_m=y, steer_rad=steer)
            out.append(("wheel", np.array([speed]), h_of, np.array([[self._wheel_variance(speed)]])))
        return out

    def _wheel_variance(self, speed_mps: float) -> float:
        """The sensor's variance plus the wheel-speed model's own error at this speed."""
        t = self._tuning
        model_sigma = t.wheel_model_sigma_mps + t.wheel_model_speed_fraction * abs(speed_mps)
        return self._r_wheel + model_sigma * model_sigma

    def _estimate(self, step: _Step, nis: dict) -> Estimate:
        s, p = step.post, step.post_cov
        idx = list(model.OUTPUT)
        state = VehicleState(x_m=float(s[model.X]), y_m=float(s[model.Y]), yaw_rad=float(s[model.PSI]),
                             vx_mps=float(s[model.VX]), vy_mps=float(s[model.VY]),
                             yaw_rate_radps=float(s[model.R]))
        return Estimate(state=state, covariance=p[np.ix_(idx, idx)].copy(), full_state=s.copy(),
                        full_covariance=p.copy(), nis=nis)


def _update(s: np.ndarray, p: np.ndarray, *, z: np.ndarray, h_of, r: np.ndarray,
            angle: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """The Joseph-form update: (state, covariance, NIS of the innovation)."""
    predicted, h = h_of(s)
    innovation = z - predicted
    if angle:
        innovation = np.array([math.remainder(float(v), 2.0 * math.pi) for v in innovation])
    ph = p @ h.T
    cov = h @ ph + r
    gain = np.linalg.solve(cov, ph.T).T
    nis = float(innovation @ np.linalg.solve(cov, innovation))
    s = s + gain @ innovation
    a = np.eye(len(s)) - gain @ h
    p = a @ p @ a.T + gain @ r @ gain.T
    return s, 0.5 * (p + p.T), nis
