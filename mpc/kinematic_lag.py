"""Kinematic bicycle with steering-servo lag and a first-order yaw-rate response.

The plain kinematic bicycle (mpc.models.KinematicBicycle) turns a steering angle into the yaw
rate vx tan(delta) / L at once. A real car does not: its servo follows the command with a
first-order lag (tau), and its yaw rate builds up through the side-slip and yaw dynamics of the
tyres. On the MuJoCo car at 13.89 m/s the two together are ~0.25 s of lag, which the plain
kinematic MPC, planning for an instant response, feeds back as a growing ~0.5-1 Hz
steering / yaw-rate oscillation on the s-turn (it leaves the road by t = 20 s).

This model keeps the kinematic bicycle's geometry (no slip at the reference point: X, Y move
along the heading) and adds, with every number from params.yaml:

* servo: delta+ = a delta + (1 - a) delta_cmd, a = exp(-Ts / tau), exact for a command held
  over the step (tau = mujoco.steer_servo_time_constant_s, as mpc.lag_model);
* yaw rate: dr/dt = (k - r) / T(vx) towards the steady-state yaw rate
  k = G(vx) (tan df - tan dr) / L of the servo angles, so r+ = k + E (r - k), E = exp(-Ts / T),
  with k from the servo angle's mean over the step (c delta + (1 - c) delta_cmd,
  c = (tau / Ts)(1 - a));
* heading from the yaw rate's mean over the step, psi+ = psi + Ts (k + g (r - k)),
  g = (1 - E) / x, x = Ts / T (the start value would add another ~Ts/2 of delay, see
  mpc.lag_model); vx and X, Y as in the kinematic bicycle.

Gain and time constant come from the linear dynamic bicycle (eq 4.2: mass m, yaw inertia Jz,
axle stiffnesses Cf, Cr at lf, lr, L = lf + lr), not from a fit. Its steering-to-yaw-rate
transfer function is G(s) = (b s + n) / (s^2 + t s + d) with

    t = (Cs Jz + Cq m) / (m Jz v),   d = (Cf Cr L^2 / (m v^2) - Cd) / Jz,
    n = Cf Cr L / (m Jz v),          b = Cf lf / Jz,
    Cs = Cf + Cr,  Cd = Cf lf - Cr lr,  Cq = Cf lf^2 + Cr lr^2.

Steady state: G(0) = v / (L + Ku v^2) with the understeer gradient Ku = -m Cd / (Cf Cr L), so
G(v) = v / (1 + Ku v^2 / L) (v at small angles, the kinematic gain times the understeer
factor). The RCV (lf > lr, Cf = Cr) oversteers: Ku = -0.0012 s^2/m, 1.13x the kinematic yaw
rate at 13.89 m/s, which the MuJoCo car shows in the s-turn's arcs (1.1-1.2x). Leaving the
factor out keeps the s-turn noise-free but not with the EKF's estimate: kinematic-2ws leaves
the road on sturn_noisy seeds 20-22 (with it, it completes).

Time constant: the first-order lag with the same mean delay (the first moment of the impulse
response, -G'(0) / G(0)) has T_yaw(v) = t / d - b / n = v (Cs Jz + Cq m) / (Cf Cr L^2 -
Cd m v^2) - m lf v / (Cr L). The tyres' relaxation length sigma lags the front force by
sigma / v more (mpc.lag_model), and mean delays of lags in series add: T(v) = T_yaw(v) +
sigma / v. For the RCV (params.yaml) that is 0.189 + 0.029 = 0.218 s at 13.89 m/s and
0.124 + 0.040 s at 10 m/s.

Both formulas hold below an oversteering car's critical speed sqrt(Cf Cr L^2 / (Cd m)) (40.8
m/s for the RCV), where the gain grows without bound; above SPEED_CAP_FRACTION of it, T_yaw
and the understeer factor are held at their values there.

State (``state_names``): the kinematic bicycle's four [vx, psi, X, Y] (measured, weighted by
the tuning: ``n_physical`` = 4), then the actual steering angle of each steered axle (delta_f,
and delta_r for 4WS), then the model's yaw rate r, and with ``side_slip`` the lag q of the
point's lateral speed w = c r + q (LaggedKinematicBicycle.lateral_speed_lag).

Side slip (``side_slip``, MpcConfig.prediction_side_slip): the point moves sideways at the
linear bicycle's lateral speed, steady w_r r + vx delta_r (lateral_speed_coefficients), but in
a transient as the linear bicycle's rear tyre lets it, w = c r + q with c = Jz / (m lf) - b and
q a first-order lag with T_w = m lf vx / (Cr L) (exact for the linear bicycle given r). The
steady slip at once, as before, had the wrong sign at the ~1.6 Hz of the delayed loop's cycle
above 11.7 m/s: the CoG's vy starts into the turn (the front force) and only later goes
outward. Measured with the thesis-tuned kinematic-2ws, real delays (0.10 s latency, 0.05 s dead
time) and their compensation, on MuJoCo sturn (13.89 m/s, 1e-3 m off): steady at once off the
road (yaw-rate cycle growing to +-0.7 rad/s), with the lag 0.006 m (no slip: 0.079 m). On the
recorded MuJoCo run the lag's w from the measured yaw rate has correlation 0.92 with vy (the
steady slip at once 0.39). KinematicLagStateEstimator supplies the last
ones from the commands, not from the car's yaw-rate sensor: r here is the state of a first-order
stand-in for the car's second-order yaw / side-slip response, and the measured yaw rate is not
that state (it carries the fast mode and the zero the equivalent lag averages out). Set from the
measurement (measured with the kinematic gain G = v), the thesis-tuned kinematic-2ws MPC on the
MuJoCo s-turn keeps a ~1 Hz steering cycle (rms steering rate 0.083 rad/s, max deviation
0.095 m); with the model's own r it does not (0.032 rad/s, 0.008 m; with G as above 0.022 rad/s,
0.008 m; the lag-aware dynamic-2ws MPC: 0.014 rad/s, 0.011 m).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mpc.lag_model import LagStates, exponential_factors, servo_coefficients, servo_state_names
from mpc.models import KINEMATIC_STATES, KinematicPoint, SteeredBicycle
from mpc.params import LagParams, VehicleParams
from mpc.side_slip import understeer_term

# Fraction of the critical speed above which T_yaw and the understeer factor are held (module docstring).
SPEED_CAP_FRACTION = 0.9


def yaw_time_constant_s(params: VehicleParams, lag: LagParams, speed_mps):
    """(T, dT/dv): the yaw-rate response's time constant at speed_mps (any shape) and its
    derivative, T = T_yaw(|v|) + sigma / |v| (module docstring); T is inf at v = 0."""
    p = params
    cf, cr, lf, lr = p.cornering_stiffness_front_npr, p.cornering_stiffness_rear_npr, p.lf_m, p.lr_m
    m, jz, wheelbase = p.mass_kg, p.yaw_inertia_kgm2, p.wheelbase_m
    big_p = (cf + cr) * jz + (cf * lf ** 2 + cr * lr ** 2) * m
    big_q = cf * cr * wheelbase ** 2
    big_r = (cf * lf - cr * lr) * m
    s = m * lf / (cr * wheelbase)
    speed = np.abs(np.asarray(speed_mps, dtype=float))
    sign = np.sign(np.asarray(speed_mps, dtype=float))
    if big_r > 0.0:
        cap = SPEED_CAP_FRACTION * math.sqrt(big_q / big_r)
        held = speed > cap
        v = np.minimum(speed, cap)
    else:
        held = np.zeros(speed.shape, dtype=bool)
        v = speed
    denom = big_q - big_r * v * v
    t_yaw = v * big_p / denom - s * v
    d_t_yaw = np.where(held, 0.0, big_p * (big_q + big_r * v * v) / denom ** 2 - s)
    sigma = lag.lateral_relaxation_length_m
    with np.errstate(divide="ignore", invalid="ignore"):
        relax = sigma / speed
        slope = np.where(speed > 0.0, sign * (d_t_yaw - sigma / speed ** 2), 0.0)
    return t_yaw + relax, slope


def steady_yaw_gain(params: VehicleParams, speed_mps):
    """(G, dG/dv): the steady-state yaw rate per unit (tan df - tan dr) / L at speed_mps (any
    shape), G = v / (1 + Ku v^2 / L), and its derivative (module docstring)."""
    p = params
    cf, cr = p.cornering_stiffness_front_npr, p.cornering_stiffness_rear_npr
    understeer = -p.mass_kg * (cf * p.lf_m - cr * p.lr_m) / (cf * cr * p.wheelbase_m)
    v = np.asarray(speed_mps, dtype=float)
    speed = np.abs(v)
    held = np.zeros(speed.shape, dtype=bool)
    if understeer < 0.0:
        cap = SPEED_CAP_FRACTION * math.sqrt(p.wheelbase_m / -understeer)
        held = speed > cap
        speed = np.minimum(speed, cap)
    factor = 1.0 / (1.0 + understeer * speed * speed / p.wheelbase_m)
    d_factor = np.where(held, 0.0, -2.0 * understeer * speed / p.wheelbase_m * factor * factor)
    return v * factor, factor + v * np.sign(v) * d_factor


@dataclasses.dataclass(frozen=True)
class LaggedKinematicBicycle(KinematicPoint, SteeredBicycle):
    """KinematicBicycle plus servo and yaw-rate states; see the module docstring. Its measured
    states (state_vector) are the kinematic bicycle's; the lag states come from
    KinematicLagStateEstimator."""

    params: VehicleParams
    lag: LagParams
    four_wheel_steering: bool = False
    point_behind_cog_m: float = 0.0
    # True: the point moves at the linear bicycle's side slip of the model's yaw rate (steady:
    # lateral_speed_coefficients; in a transient: lateral_speed_lag, one more state), not along
    # the heading (MpcConfig.reference_side_slip or prediction_side_slip "steady"). Of a 4WS
    # car's rear axle that is first of all its rear wheels' direction, vx delta_r sideways, which
    # the plain geometry leaves out.
    side_slip: bool = False

    kind = "kinematic"

    def lateral_speed_coefficients(self, vx: np.ndarray):
        """(w_r, dw_r/dvx, w_d): with side_slip, the point's lateral speed w = w_r r + w_d vx
        delta_r in the body frame. The linear bicycle in steady cornering (mpc.side_slip) has
        vy = vx beta = (lr - m lf vx^2 / (Cr L)) kappa vx + vx delta_r at the CoG, kappa = r / vx;
        b behind it, w = vy - b r: w_r = lr - b - m lf vx^2 / (Cr L). At the rear axle (b = lr)
        that is vx delta_r - m lf vx^2 r / (Cr L): the rear wheels' direction and their tyres'
        slip angle m lf vx r / (Cr L), which vanishes with speed."""
        p = self.params
        term = understeer_term(p, p.mass_kg)
        return (p.lr_m - self.point_behind_cog_m - term * vx * vx, -2.0 * term * vx,
                1.0 if self.four_wheel_steering else 0.0)

    @property
    def transient_lateral_coefficient_m(self) -> float:
        """c = Jz / (m lf) - b: the point's lateral speed per unit yaw rate at the first instant of
        a steering change (the transfer function w / r at high frequency), before the rear tyre's
        force has built (lateral_speed_lag). Positive: in a transient the point first moves into
        the turn, whatever the steady slip's sign; zero at the front axle's centre of percussion."""
        p = self.params
        return p.yaw_inertia_kgm2 / (p.mass_kg * p.lf_m) - self.point_behind_cog_m

    def _slip_response(self, vx: np.ndarray, ts_s: float):
        """(E, dE/dvx, g, dg/dvx) of the lateral speed's lag, time constant T_w = m lf |vx| /
        (Cr L) (lateral_speed_lag); at rest T_w = 0: E = g = 0, the steady slip at once."""
        term = understeer_term(self.params, self.params.mass_kg)
        speed = np.abs(np.asarray(vx, dtype=float))
        moving = speed > 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(moving, ts_s / (term * np.where(moving, speed, 1.0)), 1.0)
            dx_dvx = np.where(moving, -x / np.where(moving, vx, 1.0), 0.0)
        factors = exponential_factors(x, dx_dvx=dx_dvx)
        return tuple(np.where(moving, f, 0.0) for f in factors)

    def lateral_speed_lag(self, z: np.ndarray, ts_s: float):
        """(w, q+, and their derivatives by (vx, r, delta_r, q)) of the point's lateral speed over
        a step, w = c r + q (c: transient_lateral_coefficient_m, q: the state lateral_speed_lag_mps).

        The linear bicycle's rear axle moves sideways at w_ra = vx (delta_r - Fr / Cr) (its slip
        angle), and the two equations of motion give the rear force from the CoG's lateral
        acceleration and the yaw acceleration, Fr = (m lf (vy' + vx r) - Jz r') / L. With vy =
        w_ra + lr r that is, exactly and for any inputs (2WS or 4WS),

            T_w w_ra' + w_ra = vx delta_r - m lf vx^2 r / (Cr L) + vx (Jz - m lf lr) r' / (Cr L),

        T_w = m lf vx / (Cr L): the steady slip (lateral_speed_coefficients) through a first-order
        lag, plus a term in r' that, written as w = c r + q, leaves q a first-order lag of
        (w_r - c) r + w_d vx delta_r with T_w and no derivative (at the point b behind the CoG,
        w = w_ra + (lr - b) r). So in a transient the point first moves with c r, into the turn,
        and only after T_w (0.09 s at 13.89 m/s) at its steady slip, outward above 11.7 m/s. The
        steady slip at once (the model before, its limit T_w -> 0) has the wrong sign there at the
        ~1.6 Hz of a delayed loop's cycle; see the module docstring. Over the step q's target is
        held from the step's start, q+ exact for it, w from q's mean over the step."""
        vx, r = z[..., 0], z[..., self._i_r]
        delta_r = z[..., 5] if self.four_wheel_steering else np.zeros_like(vx)
        q = z[..., self._i_r + 1]
        w_r, dw_r, w_d = self.lateral_speed_coefficients(vx)
        c = self.transient_lateral_coefficient_m
        target = (w_r - c) * r + w_d * vx * delta_r
        d_target = (dw_r * r + w_d * delta_r, w_r - c, w_d * vx)   # by vx, r, delta_r
        decay, d_decay, mean, d_mean = self._slip_response(vx, ts_s)
        lateral = c * r + target + mean * (q - target)
        q_next = target + decay * (q - target)
        d_lateral = ((1.0 - mean) * d_target[0] + d_mean * (q - target), c + (1.0 - mean) * d_target[1],
                     (1.0 - mean) * d_target[2], mean)
        d_q_next = ((1.0 - decay) * d_target[0] + d_decay * (q - target), (1.0 - decay) * d_target[1],
                    (1.0 - decay) * d_target[2], decay)
        return lateral, q_next, d_lateral, d_q_next

    @property
    def state_names(self) -> tuple[str, ...]:
        slip = ("lateral_speed_lag_mps",) if self.side_slip else ()
        return (KINEMATIC_STATES + servo_state_names(four_wheel_steering=self.four_wheel_steering)
                + ("yaw_rate_radps",) + slip)

    @property
    def n_physical(self) -> int:
        """Number of leading states that carry the kinematic tuning's weights."""
        return len(KINEMATIC_STATES)

    @property
    def _i_r(self) -> int:
        return 6 if self.four_wheel_steering else 5

    def _response(self, vx: np.ndarray, ts_s: float):
        """(E, dE/dvx, g, dg/dvx): the yaw rate's step factor exp(-x) and mean factor
        (1 - E) / x with x = Ts / T(vx), and their derivatives."""
        t, d_t = yaw_time_constant_s(self.params, self.lag, vx)
        with np.errstate(divide="ignore", invalid="ignore"):
            x = ts_s / t
            dx_dvx = np.where(np.isfinite(t), -ts_s * d_t / (t * t), 0.0)
        return exponential_factors(x, dx_dvx=dx_dvx)

    def _unpack(self, z: np.ndarray, u: np.ndarray):
        vx, yaw, r = z[..., 0], z[..., 1], z[..., self._i_r]
        delta_f, cmd_f = z[..., 4], u[..., 1]
        if self.four_wheel_steering:
            delta_r, cmd_r = z[..., 5], u[..., 2]
        else:
            delta_r = cmd_r = np.zeros_like(delta_f)
        return vx, yaw, r, delta_f, delta_r, cmd_f, cmd_r

    def step(self, z: np.ndarray, u: np.ndarray, *, ts_s: float) -> np.ndarray:
        """z(k+1) from z(k) (..., nz) and u(k) (..., nu)."""
        vx, yaw, r, delta_f, delta_r, cmd_f, cmd_r = self._unpack(z, u)
        a, c = servo_coefficients(self.lag, ts_s=ts_s)
        decay, _, mean, _ = self._response(vx, ts_s)
        gain, _ = steady_yaw_gain(self.params, vx)
        steady = gain * (np.tan(c * delta_f + (1.0 - c) * cmd_f)
                         - np.tan(c * delta_r + (1.0 - c) * cmd_r)) / self.params.wheelbase_m
        if self.side_slip:
            lateral, q_next, _, _ = self.lateral_speed_lag(z, ts_s)
            x_next = z[..., 2] + ts_s * (vx * np.cos(yaw) - lateral * np.sin(yaw))
            y_next = z[..., 3] + ts_s * (vx * np.sin(yaw) + lateral * np.cos(yaw))
        else:
            x_next, y_next = z[..., 2] + ts_s * vx * np.cos(yaw), z[..., 3] + ts_s * vx * np.sin(yaw)
        columns = [vx + ts_s * u[..., 0], yaw + ts_s * (steady + mean * (r - steady)), x_next, y_next,
                   a * delta_f + (1.0 - a) * cmd_f]
        if self.four_wheel_steering:
            columns.append(a * delta_r + (1.0 - a) * cmd_r)
        columns.append(steady + decay * (r - steady))
        if self.side_slip:
            columns.append(q_next)
        return np.stack(columns, axis=-1)

    def _side_slip_rows(self, a: np.ndarray, z: np.ndarray, *, ts_s: float) -> None:
        """In place: with side_slip, the X, Y rows of A (the point's velocity (vx, w) in the body
        frame turned by the heading) and the lateral speed lag's row (lateral_speed_lag)."""
        vx, yaw = z[..., 0], z[..., 1]
        lateral, _, d_lateral, d_q_next = self.lateral_speed_lag(z, ts_s)
        cos, sin = np.cos(yaw), np.sin(yaw)
        i_r, i_q = self._i_r, self._i_r + 1
        a[..., 2, 0] = ts_s * (cos - d_lateral[0] * sin)
        a[..., 2, 1] = -ts_s * (vx * sin + lateral * cos)
        a[..., 3, 0] = ts_s * (sin + d_lateral[0] * cos)
        a[..., 3, 1] = ts_s * (vx * cos - lateral * sin)
        columns = ((i_r, 1), (i_q, 3)) + (((5, 2),) if self.four_wheel_steering else ())
        for column, which in columns:
            a[..., 2, column] = -ts_s * d_lateral[which] * sin
            a[..., 3, column] = ts_s * d_lateral[which] * cos
            a[..., i_q, column] = d_q_next[which]
        a[..., i_q, 0] = d_q_next[0]

    def jacobians(self, z: np.ndarray, u: np.ndarray, *, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
        """A = d step / dz, shape (..., nz, nz); B = d step / du, shape (..., nz, nu)."""
        vx, yaw, r, delta_f, delta_r, cmd_f, cmd_r = self._unpack(z, u)
        wheelbase = self.params.wheelbase_m
        servo, c = servo_coefficients(self.lag, ts_s=ts_s)
        decay, d_decay, mean, d_mean = self._response(vx, ts_s)
        mean_f = c * delta_f + (1.0 - c) * cmd_f
        mean_r = c * delta_r + (1.0 - c) * cmd_r
        tan_diff = np.tan(mean_f) - np.tan(mean_r)
        gain, d_gain = steady_yaw_gain(self.params, vx)
        steady = gain * tan_diff / wheelbase
        # d steady / d (vx, front servo angle mean, rear servo angle mean)
        dk_dvx = d_gain * tan_diff / wheelbase
        dk_df = gain / (wheelbase * np.cos(mean_f) ** 2)
        dk_dr = -gain / (wheelbase * np.cos(mean_r) ** 2)
        nz, nu = len(self.state_names), len(self.input_names)
        i_r = self._i_r
        batch = z.shape[:-1]
        a = np.zeros(batch + (nz, nz))
        b = np.zeros(batch + (nz, nu))
        a[..., 0, 0] = 1.0
        b[..., 0, 0] = ts_s
        if self.side_slip:
            self._side_slip_rows(a, z, ts_s=ts_s)
        else:
            a[..., 2, 0] = ts_s * np.cos(yaw)
            a[..., 2, 1] = -ts_s * vx * np.sin(yaw)
            a[..., 3, 0] = ts_s * np.sin(yaw)
            a[..., 3, 1] = ts_s * vx * np.cos(yaw)
        a[..., 2, 2] = a[..., 3, 3] = 1.0
        a[..., 4, 4] = servo
        b[..., 4, 1] = 1.0 - servo
        if self.four_wheel_steering:
            a[..., 5, 5] = servo
            b[..., 5, 2] = 1.0 - servo
        # Heading (through the yaw rate's mean, factor g) and yaw rate (factor E) rows.
        for row, factor, d_factor, scale in ((1, mean, d_mean, ts_s), (i_r, decay, d_decay, 1.0)):
            keep = scale * (1.0 - factor)
            a[..., row, 0] = keep * dk_dvx + scale * (r - steady) * d_factor
            a[..., row, i_r] = scale * factor
            a[..., row, 4] = keep * dk_df * c
            b[..., row, 1] = keep * dk_df * (1.0 - c)
            if self.four_wheel_steering:
                a[..., row, 5] = keep * dk_dr * c
                b[..., row, 2] = keep * dk_dr * (1.0 - c)
        a[..., 1, 1] = 1.0
        return a, b


    def reference_states(self, states: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """Augmented references (hp + 1, nz) from the kinematic references (hp + 1, 4), (hp, nu).

        Each row's lag states are their steady state under that row's inputs: the servo at the
        steering reference, the yaw rate at G(vx) (tan df - tan dr) / L (the last row takes the
        last inputs), with side_slip the lateral speed lag at (w_r - c) r + w_d vx delta_r.
        """
        n, n_steer = len(states), inputs.shape[1] - 1
        out = np.empty((n, len(self.state_names)))
        out[:, :4] = states
        out[:-1, 4:4 + n_steer] = inputs[:, 1:]
        out[-1, 4:4 + n_steer] = inputs[-1, 1:]
        rear = out[:, 5] if self.four_wheel_steering else 0.0
        gain, _ = steady_yaw_gain(self.params, states[:, 0])
        out[:, self._i_r] = gain * (np.tan(out[:, 4]) - np.tan(rear)) / self.params.wheelbase_m
        if self.side_slip:
            w_r, _, w_d = self.lateral_speed_coefficients(states[:, 0])
            out[:, -1] = ((w_r - self.transient_lateral_coefficient_m) * out[:, self._i_r]
                          + w_d * states[:, 0] * rear)
        return out


class KinematicLagStateEstimator(LagStates):
    """What the kinematic lag MPC knows of its lag states: it runs the model's servo and
    yaw-rate rows on the commands the controller itself issued and the measured speed, from rest
    (straight ahead, no yaw rate, like the car at reset). So after each step, `advance` moves the
    estimate one control period on."""

    def advance(self, measured: np.ndarray, command: np.ndarray) -> None:
        """Move the estimate on by one control period in which `command` (nu,) was applied: the
        model's own step from the augmented state (its lag rows use only vx of the measured)."""
        z = self._model.step(self.augmented(measured), np.asarray(command, dtype=float), ts_s=self._ts_s)
        self._lag_states = z[self._model.n_physical:]


__all__ = ["KinematicLagStateEstimator", "LaggedKinematicBicycle", "SPEED_CAP_FRACTION", "steady_yaw_gain",
           "yaw_time_constant_s"]
