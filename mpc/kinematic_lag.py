"""Kinematic bicycle with steering-servo lag and a first-order yaw-rate response.

The plain kinematic bicycle (mpc.models.KinematicBicycle) turns a steering angle into the yaw
rate vx tan(delta) / L at once. A real car does not: its servo follows the command with a
first-order lag (tau), and its yaw rate builds up through the side-slip and yaw dynamics of the
tyres. On the MuJoCo car at 13.89 m/s the two together are ~0.25 s of lag, which the plain
kinematic MPC, planning for an instant response, feeds back as a growing ~0.5-1 Hz
steering / yaw-rate oscillation on the s-turn (it leaves the road by t = 20 s).

This model keeps the kinematic bicycle's geometry (no slip at the reference point: X, Y move
along the heading; with side_slip they do not, see Side slip below) and adds, with every number
from params.yaml:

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
and delta_r for 4WS), then the model's yaw rate r, and with ``side_slip`` the lateral speed lag
q = w - c r of the point's lateral speed w (below). KinematicLagStateEstimator supplies the last
ones from the commands, not from the car's yaw-rate sensor: r here is the state of a first-order
stand-in for the car's second-order yaw / side-slip response, and the measured yaw rate is not
that state (it carries the fast mode and the zero the equivalent lag averages out). Set from the
measurement (measured with the kinematic gain G = v), the thesis-tuned kinematic-2ws MPC on the
MuJoCo s-turn keeps a ~1 Hz steering cycle (rms steering rate 0.083 rad/s, max deviation
0.095 m); with the model's own r it does not (0.032 rad/s, 0.008 m; with G as above 0.022 rad/s,
0.008 m; the lag-aware dynamic-2ws MPC: 0.014 rad/s, 0.011 m).

Side slip (``side_slip``, MpcConfig.prediction_side_slip): the point moves sideways at the
linear bicycle's lateral speed w, steady w_r r + vx delta_r (lateral_speed_coefficients). In a
transient the linear bicycle's rear axle moves at w_ra = vx (delta_r - Fr / Cr), and its
equations of motion give Fr = (m lf (vy' + vx r) - Jz r') / L, so exactly, for any inputs,

    T_w w_ra' + w_ra = vx delta_r - m lf vx^2 r / (Cr L) + vx (Jz - m lf lr) r' / (Cr L),

T_w = m lf vx / (Cr L): w = c r + q with c = Jz / (m lf) - b (transient_lateral_coefficient_m)
and q a first-order lag of (w_r - c) r + vx delta_r. So the CoG first moves into the turn with
c r (the front force) and only after T_w (0.09 s at 13.89 m/s) at its steady slip, outward above
11.7 m/s; at the ~1.6 Hz of a delayed loop's cycle the steady slip at once (the model before)
had the wrong sign. With that state the model has the linear bicycle's two lateral states, and
there its yaw rate and q step as the linear bicycle itself (mpc.lateral_bicycle, backward Euler
from the servo angles' means; heading and position from the means of the step's start and end),
not as the first-order stand-in: that stand-in's yaw rate lacks the high-frequency response the
tyre forces give (0.71 of the linear bicycle's amplitude at 1.5 Hz, 10 m/s; 0.80 at 13.89). The
tyres' relaxation (sigma / vx, 0.03-0.04 s) is not in this path.

Measured with the thesis-tuned kinematic-2ws (CoG point), real delays (0.10 s latency, 0.05 s
dead time) and their compensation on MuJoCo, 1e-3 m off the path (max deviation): steady slip
at once, first-order yaw: sturn off the road at 10-13.89 m/s (yaw-rate cycle growing to +-0.7
rad/s), downhill_uturn off; with the lag q only: sturn 13.89 m/s 0.006 m but 10-12 m/s and
downhill still off (as without any slip); as the linear bicycle: sturn 0.030 / 0.028 / 0.019 /
0.007 m at 8 / 10 / 12 / 13.89 m/s, downhill 0.097 m (the same from 0, -1e-3 and 1e-2 m).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mpc.lag_model import LagStates, exponential_factors, servo_coefficients, servo_state_names
from mpc.lateral_bicycle import implicit_lateral_step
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
class _SlipParts:
    """What LaggedKinematicBicycle._slipping's step leaves for its Jacobians (each (...,) as
    the batch, dx_* (..., 2, ·) of the linear bicycle's end state (q + k r, r))."""

    vx: np.ndarray
    lateral: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    mean_f: np.ndarray
    mean_r: np.ndarray
    dx_dvx: np.ndarray
    dx_dx: np.ndarray
    dx_du: np.ndarray


@dataclasses.dataclass(frozen=True)
class LaggedKinematicBicycle(KinematicPoint, SteeredBicycle):
    """KinematicBicycle plus servo and yaw-rate states; see the module docstring. Its measured
    states (state_vector) are the kinematic bicycle's; the lag states come from
    KinematicLagStateEstimator."""

    params: VehicleParams
    lag: LagParams
    four_wheel_steering: bool = False
    point_behind_cog_m: float = 0.0
    # True: the point moves at the linear bicycle's side slip (steady: lateral_speed_coefficients),
    # not along the heading, and the yaw rate and the one more state, the lateral speed lag, step
    # as the linear bicycle (module docstring; MpcConfig.reference_side_slip or prediction_side_slip
    # "steady"). Of a 4WS car's rear axle that is first of all its rear wheels' direction, vx
    # delta_r sideways, which the plain geometry leaves out.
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
        a steering change (the linear bicycle's w / r at high frequency), before the rear tyre's
        force has built; the state lateral_speed_lag_mps is q = w - c r (module docstring).
        Positive: in a transient the point first moves into the turn, whatever the steady slip's
        sign; zero at the front axle's centre of percussion."""
        p = self.params
        return p.yaw_inertia_kgm2 / (p.mass_kg * p.lf_m) - self.point_behind_cog_m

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
        if self.side_slip:
            return self._slipping(z, u, ts_s=ts_s)[0]
        vx, yaw, r, delta_f, delta_r, cmd_f, cmd_r = self._unpack(z, u)
        a, c = servo_coefficients(self.lag, ts_s=ts_s)
        decay, _, mean, _ = self._response(vx, ts_s)
        gain, _ = steady_yaw_gain(self.params, vx)
        steady = gain * (np.tan(c * delta_f + (1.0 - c) * cmd_f)
                         - np.tan(c * delta_r + (1.0 - c) * cmd_r)) / self.params.wheelbase_m
        columns = [vx + ts_s * u[..., 0], yaw + ts_s * (steady + mean * (r - steady)),
                   z[..., 2] + ts_s * vx * np.cos(yaw), z[..., 3] + ts_s * vx * np.sin(yaw),
                   a * delta_f + (1.0 - a) * cmd_f]
        if self.four_wheel_steering:
            columns.append(a * delta_r + (1.0 - a) * cmd_r)
        columns.append(steady + decay * (r - steady))
        return np.stack(columns, axis=-1)

    def _slipping(self, z: np.ndarray, u: np.ndarray, *, ts_s: float):
        """(z+, the step's parts for _slipping_jacobians) with side_slip: the yaw rate and the
        lateral speed lag q = vy - (c + b) r step as the linear bicycle (mpc.lateral_bicycle,
        from the servo angles' means over the step); heading and the point's position from the
        means of the step's start and end yaw rate and lateral speed w = q + c r."""
        vx, yaw, r, delta_f, delta_r, cmd_f, cmd_r = self._unpack(z, u)
        a_servo, c_servo = servo_coefficients(self.lag, ts_s=ts_s)
        c = self.transient_lateral_coefficient_m
        k = c + self.point_behind_cog_m
        q = z[..., self._i_r + 1]
        mean_f = c_servo * delta_f + (1.0 - c_servo) * cmd_f
        mean_r = c_servo * delta_r + (1.0 - c_servo) * cmd_r
        x_start = np.stack([q + k * r, r], axis=-1)
        steer_tan = np.stack([np.tan(mean_f), np.tan(mean_r)], axis=-1)
        x_end, dx_dvx, dx_dx, dx_du = implicit_lateral_step(self.params, vx=vx, x=x_start, steer_tan=steer_tan,
                                                            ts_s=ts_s)
        r_end, q_end = x_end[..., 1], x_end[..., 0] - k * x_end[..., 1]
        yaw_rate = 0.5 * (r + r_end)
        lateral = 0.5 * (q + c * r + q_end + c * r_end)
        cos, sin = np.cos(yaw), np.sin(yaw)
        columns = [vx + ts_s * u[..., 0], yaw + ts_s * yaw_rate,
                   z[..., 2] + ts_s * (vx * cos - lateral * sin), z[..., 3] + ts_s * (vx * sin + lateral * cos),
                   a_servo * delta_f + (1.0 - a_servo) * cmd_f]
        if self.four_wheel_steering:
            columns.append(a_servo * delta_r + (1.0 - a_servo) * cmd_r)
        columns += [r_end, q_end]
        parts = _SlipParts(vx=vx, lateral=lateral, cos=cos, sin=sin, mean_f=mean_f, mean_r=mean_r,
                           dx_dvx=dx_dvx, dx_dx=dx_dx, dx_du=dx_du)
        return np.stack(columns, axis=-1), parts

    def _slipping_jacobians(self, parts: _SlipParts, *, nz: int, nu: int, ts_s: float):
        """(A, B) of _slipping's step from its parts: the chain rule through x_end (the linear
        bicycle's implicit step) into the heading, the position and the two slip states."""
        a_servo, c_servo = servo_coefficients(self.lag, ts_s=ts_s)
        c = self.transient_lateral_coefficient_m
        k = c + self.point_behind_cog_m
        i_r, p = self._i_r, parts
        # d x_end / d (z, u): through vx, x_start = (q + k r, r) and the servo means' tangents.
        d_end = np.zeros(p.vx.shape + (2, nz + nu))
        d_end[..., :, 0] = p.dx_dvx
        d_end[..., :, i_r] = k * p.dx_dx[..., :, 0] + p.dx_dx[..., :, 1]
        d_end[..., :, i_r + 1] = p.dx_dx[..., :, 0]
        axles = [(0, 4, nz + 1, p.mean_f)] + ([(1, 5, nz + 2, p.mean_r)] if self.four_wheel_steering else [])
        for column, i_delta, i_cmd, mean in axles:
            d_tan = p.dx_du[..., :, column] / np.cos(mean)[..., None] ** 2
            d_end[..., :, i_delta] = c_servo * d_tan
            d_end[..., :, i_cmd] = (1.0 - c_servo) * d_tan
        d_r_end, d_q_end = d_end[..., 1, :], d_end[..., 0, :] - k * d_end[..., 1, :]
        unit = np.eye(nz + nu)
        d_yaw_rate = 0.5 * (unit[i_r] + d_r_end)
        d_lateral = 0.5 * (unit[i_r + 1] + c * unit[i_r] + d_q_end + c * d_r_end)
        d_vx, d_yaw = unit[0], unit[1]
        cos, sin = p.cos[..., None], p.sin[..., None]
        rows = [d_vx + ts_s * np.broadcast_to(unit[nz], d_end.shape[:-2] + (nz + nu,)),
                d_yaw + ts_s * d_yaw_rate,
                unit[2] + ts_s * (cos * d_vx - (p.vx[..., None] * sin) * d_yaw - sin * d_lateral
                                  - (p.lateral[..., None] * cos) * d_yaw),
                unit[3] + ts_s * (sin * d_vx + (p.vx[..., None] * cos) * d_yaw + cos * d_lateral
                                  - (p.lateral[..., None] * sin) * d_yaw),
                a_servo * unit[4] + (1.0 - a_servo) * unit[nz + 1]]
        if self.four_wheel_steering:
            rows.append(a_servo * unit[5] + (1.0 - a_servo) * unit[nz + 2])
        rows += [d_r_end, d_q_end]
        jac = np.stack([np.broadcast_to(row, d_end.shape[:-2] + (nz + nu,)) for row in rows], axis=-2)
        return jac[..., :nz], jac[..., nz:]

    def jacobians(self, z: np.ndarray, u: np.ndarray, *, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
        """A = d step / dz, shape (..., nz, nz); B = d step / du, shape (..., nz, nu)."""
        if self.side_slip:
            _, parts = self._slipping(z, u, ts_s=ts_s)
            return self._slipping_jacobians(parts, nz=z.shape[-1], nu=u.shape[-1], ts_s=ts_s)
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
                          + w_d * states[:, 0] * np.tan(rear))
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
