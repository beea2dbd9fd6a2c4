"""A plain numpy reference of the MPC's prediction models, for tests/test_kernel_reference.py.

Written from the equations, not from the kernels (mpc.dynamic_kernels, mpc.lag_kernels) or the
models' numpy code: the kinematic bicycle (eq 4.1), the dynamic bicycle (eq 4.2 with linear
tyres and the road forces of eq 4.8-4.11, with the corrections of docs/design.md, or with the
printed heading relation), the lag-aware dynamic bicycle (mpc.lag_model's module docstring)
and the lag-aware kinematic bicycle (mpc.kinematic_lag's module docstring). One line per
equation, and every Jacobian differentiated by hand: each model's partials are built as
gradient rows (n, n_states + n_inputs) of its intermediate quantities (slip angles, tyre
forces, the steady yaw rate), chained the way the equations chain, not entry by entry as the
kernels fill them. Nothing here is a finite difference; the test module checks these
Jacobians against central differences of this module's own f as well.

The lag models take `mean_factor_of(x) -> (g, dg/dx)`: by default this module's full-precision
mean_factor; tests/test_kernel_reference.py passes the kernel's own below 0.5 m/s to show that it
is the only difference there.

Conventions (as the models'): states and inputs ordered as mpc.models / mpc.lag_model /
mpc.kinematic_lag order them, angles in rad, SI units, positive rear steering turns the wheel
left. Every function takes flat batches: z (n, nz), u (n, nu); Jacobians are (n, nz, nz) and
(n, nz, nu).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mpc.kinematic_lag import SPEED_CAP_FRACTION
from mpc.models import MIN_LINEARISATION_SPEED_MPS
from mpc.params import LagParams, VehicleParams


@dataclasses.dataclass(frozen=True)
class Car:
    """The numbers the equations use, by their symbols (SI units)."""

    m: float         # mass the model divides by (m, or m + mj for the printed eq 4.2)
    jz: float        # yaw inertia about the CoG
    cf: float        # front axle cornering stiffness, N/rad
    cr: float        # rear axle cornering stiffness, N/rad
    lf: float        # CoG to front axle
    lr: float        # CoG to rear axle
    rho: float       # air density
    cd: float        # drag coefficient
    area: float      # frontal area
    fr: float        # rolling resistance coefficient
    g: float         # gravity

    @property
    def wheelbase(self) -> float:
        return self.lf + self.lr


def car_of(params: VehicleParams, *, mass_kg: float | None = None) -> Car:
    """The symbols of `params`; mass_kg overrides the mass (the printed eq 4.2's m + mj)."""
    return Car(m=params.mass_kg if mass_kg is None else mass_kg, jz=params.yaw_inertia_kgm2,
               cf=params.cornering_stiffness_front_npr, cr=params.cornering_stiffness_rear_npr,
               lf=params.lf_m, lr=params.lr_m, rho=params.air_density_kgpm3, cd=params.drag_coefficient,
               area=params.frontal_area_m2, fr=params.rolling_resistance_coeff, g=params.gravity_mps2)


def _columns(n: int, width: int) -> np.ndarray:
    return np.zeros((n, width))


def _unit(n: int, width: int, index: int) -> np.ndarray:
    """Gradient rows (n, width) of a variable that is column `index` itself."""
    out = _columns(n, width)
    out[:, index] = 1.0
    return out


def _split(jacobian: np.ndarray, nz: int) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of a Jacobian (n, rows, nz + nu) with respect to [z, u]."""
    return jacobian[:, :, :nz], jacobian[:, :, nz:]


def euler(a_c: np.ndarray, b_c: np.ndarray, *, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
    """One forward-Euler step's Jacobians from the continuous ones: I + Ts A, Ts B."""
    return np.eye(a_c.shape[-1]) + ts_s * a_c, ts_s * b_c


def euler_substeps(a_c: np.ndarray, b_c: np.ndarray, *, ts_s: float, substeps: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """n Euler steps of h = Ts / n with the linearisation point held: z_(i+1) = z_i + h (A z_i +
    B u), so d z_n / d z_0 = (I + h A)^n and d z_n / d u = sum over i < n of (I + h A)^i h B.
    a_c (n, nz, nz), b_c (n, nz, nu), substeps (n,) ints >= 1."""
    nz = a_c.shape[-1]
    a_out, b_out = np.empty_like(a_c), np.empty_like(b_c)
    for k, count in enumerate(substeps):
        h = ts_s / count
        one_step = np.eye(nz) + h * a_c[k]
        power, total = np.eye(nz), np.zeros_like(b_c[k])
        for _ in range(int(count)):
            total = total + power @ (h * b_c[k])
            power = power @ one_step
        a_out[k], b_out[k] = power, total
    return a_out, b_out


# --- Kinematic bicycle, eq 4.1: z = [vx, psi, X, Y], u = [ax, delta_f (, delta_r)] -----------

def kinematic_f(z: np.ndarray, u: np.ndarray, *, car: Car, four_wheel_steering: bool) -> np.ndarray:
    vx, psi = z[:, 0], z[:, 1]
    ax, delta_f = u[:, 0], u[:, 1]
    delta_r = u[:, 2] if four_wheel_steering else np.zeros_like(delta_f)
    vx_dot = ax                                                              # speed follows the command
    psi_dot = vx * (np.tan(delta_f) - np.tan(delta_r)) / car.wheelbase       # no-slip yaw rate
    x_dot = vx * np.cos(psi)                                                 # the point moves along psi
    y_dot = vx * np.sin(psi)
    return np.stack([vx_dot, psi_dot, x_dot, y_dot], axis=1)


def kinematic_jacobians(z: np.ndarray, u: np.ndarray, *, car: Car, four_wheel_steering: bool
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Continuous d f / dz (n, 4, 4), d f / du (n, 4, nu)."""
    n, nz, nu = len(z), 4, u.shape[1]
    width = nz + nu
    vx, psi = z[:, 0], z[:, 1]
    delta_f = u[:, 1]
    delta_r = u[:, 2] if four_wheel_steering else np.zeros_like(delta_f)
    d_vx, d_psi = _unit(n, width, 0), _unit(n, width, 1)
    d_ax, d_delta_f = _unit(n, width, nz), _unit(n, width, nz + 1)
    d_delta_r = _unit(n, width, nz + 2) if four_wheel_steering else _columns(n, width)
    tan_diff = np.tan(delta_f) - np.tan(delta_r)
    d_tan_diff = d_delta_f / np.cos(delta_f)[:, None] ** 2 - d_delta_r / np.cos(delta_r)[:, None] ** 2
    rows = [d_ax,
            (d_vx * tan_diff[:, None] + vx[:, None] * d_tan_diff) / car.wheelbase,
            d_vx * np.cos(psi)[:, None] - (vx * np.sin(psi))[:, None] * d_psi,
            d_vx * np.sin(psi)[:, None] + (vx * np.cos(psi))[:, None] * d_psi]
    return _split(np.stack(rows, axis=1), nz)


# --- Dynamic bicycle, eq 4.2: z = [vx, psi, X, Y, vy, r], u = [ax, delta_f (, delta_r)] -------

def _dynamic_quantities(z, u, *, car: Car, four_wheel_steering: bool):
    """The intermediate quantities of eq 4.2 and their gradient rows over [z, u]."""
    n, nz, nu = len(z), 6, u.shape[1]
    width = nz + nu
    vx, vy, r = z[:, 0], z[:, 4], z[:, 5]
    delta_f = u[:, 1]
    delta_r = u[:, 2] if four_wheel_steering else np.zeros_like(delta_f)
    d_vx, d_vy, d_r = _unit(n, width, 0), _unit(n, width, 4), _unit(n, width, 5)
    d_delta_f = _unit(n, width, nz + 1)
    d_delta_r = _unit(n, width, nz + 2) if four_wheel_steering else _columns(n, width)
    # Velocity of each axle across the car, and the direction of its velocity.
    w_f, w_r = vy + car.lf * r, vy - car.lr * r
    d_w_f, d_w_r = d_vy + car.lf * d_r, d_vy - car.lr * d_r
    # d atan2(w, vx) = (vx dw - w dvx) / (vx^2 + w^2)
    d_dir_f = (vx[:, None] * d_w_f - w_f[:, None] * d_vx) / (vx ** 2 + w_f ** 2)[:, None]
    d_dir_r = (vx[:, None] * d_w_r - w_r[:, None] * d_vx) / (vx ** 2 + w_r ** 2)[:, None]
    # Slip angle = velocity direction - wheel direction; linear tyre F = -C alpha.
    alpha_f = np.arctan2(w_f, vx) - delta_f
    alpha_r = np.arctan2(w_r, vx) - delta_r
    force_f, force_r = -car.cf * alpha_f, -car.cr * alpha_r
    d_force_f = -car.cf * (d_dir_f - d_delta_f)
    d_force_r = -car.cr * (d_dir_r - d_delta_r)
    return dict(vx=vx, vy=vy, r=r, delta_f=delta_f, delta_r=delta_r, force_f=force_f, force_r=force_r,
                d_vx=d_vx, d_vy=d_vy, d_r=d_r, d_delta_f=d_delta_f, d_delta_r=d_delta_r,
                d_force_f=d_force_f, d_force_r=d_force_r)


def _yaw_rate_printed(vx, delta_f, delta_r, car: Car):
    """Eq 4.2b as printed: the kinematic relation for the heading rate."""
    return vx * (np.tan(delta_f) - np.tan(delta_r)) / car.wheelbase


def dynamic_f(z: np.ndarray, u: np.ndarray, *, car: Car, four_wheel_steering: bool, printed_heading: bool,
              grade_rad: float = 0.0, bank_rad: float = 0.0) -> np.ndarray:
    """Eq 4.2 (linear tyres) with slope and bank forces (eq 4.8-4.11) and the resistances
    corrected (sign(vx), drag vx|vx|)."""
    q = _dynamic_quantities(z, u, car=car, four_wheel_steering=four_wheel_steering)
    vx, vy, r, psi, ax = q["vx"], q["vy"], q["r"], z[:, 1], u[:, 0]
    delta_f, delta_r, force_f, force_r = q["delta_f"], q["delta_r"], q["force_f"], q["force_r"]
    drag = 0.5 * car.rho * car.cd * car.area * vx * np.abs(vx)      # still air
    rolling = car.m * car.g * car.fr * np.sign(vx)
    slope = car.m * car.g * np.sin(grade_rad)                       # rising road pulls back
    bank = car.m * car.g * np.sin(bank_rad)                         # falling to the left pushes +y
    # Longitudinal balance in the body frame: tyre forces' components, resistances, plus r vy.
    vx_dot = ax + (-force_f * np.sin(delta_f) - force_r * np.sin(delta_r) - drag - rolling - slope) / car.m + r * vy
    # Heading: from the yaw-rate state (corrected), or the printed kinematic relation.
    psi_dot = _yaw_rate_printed(vx, delta_f, delta_r, car) if printed_heading else r
    # CoG velocity in the world frame.
    x_dot = vx * np.cos(psi) - vy * np.sin(psi)
    y_dot = vx * np.sin(psi) + vy * np.cos(psi)
    # Lateral balance in the body frame, minus the centripetal r vx.
    vy_dot = (force_f * np.cos(delta_f) + force_r * np.cos(delta_r) + bank) / car.m - r * vx
    # Yaw moment about the CoG.
    r_dot = (car.lf * force_f * np.cos(delta_f) - car.lr * force_r * np.cos(delta_r)) / car.jz
    return np.stack([vx_dot, psi_dot, x_dot, y_dot, vy_dot, r_dot], axis=1)


def _position_rows(vx, vy, psi, d_vx, d_vy, d_psi):
    """Gradient rows of X' = vx cos psi - vy sin psi and Y' = vx sin psi + vy cos psi."""
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
    x_row = d_vx * c - vx[:, None] * s * d_psi - d_vy * s - vy[:, None] * c * d_psi
    y_row = d_vx * s + vx[:, None] * c * d_psi + d_vy * c - vy[:, None] * s * d_psi
    return x_row, y_row


def dynamic_jacobians(z: np.ndarray, u: np.ndarray, *, car: Car, four_wheel_steering: bool,
                      printed_heading: bool) -> tuple[np.ndarray, np.ndarray]:
    """Continuous d f / dz (n, 6, 6), d f / du (n, 6, nu) of dynamic_f; the road forces are
    constant and the rolling resistance's sign(vx) has zero slope away from vx = 0."""
    nz = 6
    q = _dynamic_quantities(z, u, car=car, four_wheel_steering=four_wheel_steering)
    rows = _body_rate_rows(q, z, car=car, nz=nz)
    if printed_heading:
        delta_f, delta_r, vx = q["delta_f"], q["delta_r"], q["vx"]
        tan_diff = (np.tan(delta_f) - np.tan(delta_r))[:, None]
        d_tan_diff = q["d_delta_f"] / np.cos(delta_f)[:, None] ** 2 - q["d_delta_r"] / np.cos(delta_r)[:, None] ** 2
        psi_row = (q["d_vx"] * tan_diff + vx[:, None] * d_tan_diff) / car.wheelbase
    else:
        psi_row = q["d_r"]
    return _split(np.stack([rows["vx"], psi_row, rows["x"], rows["y"], rows["vy"], rows["r"]], axis=1), nz)


def _body_rate_rows(q: dict, z: np.ndarray, *, car: Car, nz: int) -> dict[str, np.ndarray]:
    """Gradient rows (each (n, width)) of vx', X', Y', vy', r' of eq 4.2 from the quantities and
    their gradients q; the plain and the lag-aware dynamic model share them (their heading rows
    differ)."""
    vx, vy, r, psi = q["vx"], q["vy"], q["r"], z[:, 1]
    delta_f, delta_r, force_f, force_r = q["delta_f"], q["delta_r"], q["force_f"], q["force_r"]
    d_vx, d_vy, d_r = q["d_vx"], q["d_vy"], q["d_r"]
    d_delta_f, d_delta_r, d_force_f, d_force_r = q["d_delta_f"], q["d_delta_r"], q["d_force_f"], q["d_force_r"]
    n, width = d_vx.shape
    d_psi, d_ax = _unit(n, width, 1), _unit(n, width, nz)
    sf, cf_, sr, cr_ = (np.sin(delta_f)[:, None], np.cos(delta_f)[:, None], np.sin(delta_r)[:, None],
                        np.cos(delta_r)[:, None])
    ff, fr_ = force_f[:, None], force_r[:, None]
    # d(F sin delta) = dF sin delta + F cos delta d delta; d(F cos delta) = dF cos delta - F sin delta d delta
    d_f_sin_f, d_r_sin_r = d_force_f * sf + ff * cf_ * d_delta_f, d_force_r * sr + fr_ * cr_ * d_delta_r
    d_f_cos_f, d_r_cos_r = d_force_f * cf_ - ff * sf * d_delta_f, d_force_r * cr_ - fr_ * sr * d_delta_r
    d_drag = car.rho * car.cd * car.area * np.abs(vx)[:, None] * d_vx      # d(0.5 rho cd A vx|vx|)
    x_row, y_row = _position_rows(vx, vy, psi, d_vx, d_vy, d_psi)
    return {"vx": d_ax + (-d_f_sin_f - d_r_sin_r - d_drag) / car.m + d_r * vy[:, None] + r[:, None] * d_vy,
            "x": x_row, "y": y_row,
            "vy": (d_f_cos_f + d_r_cos_r) / car.m - d_r * vx[:, None] - r[:, None] * d_vx,
            "r": (car.lf * d_f_cos_f - car.lr * d_r_cos_r) / car.jz}


def dynamic_substeps(vx: np.ndarray, *, car: Car, ts_s: float) -> np.ndarray:
    """The Euler sub-steps per period the dynamic model takes at each speed (mpc.models): the
    period split into steps no longer than the faster lateral time constant, m v / (Cf + Cr)
    or Jz v / (Cf lf^2 + Cr lr^2), with v held at MIN_LINEARISATION_SPEED_MPS below it."""
    counts = []
    for speed in np.abs(vx):
        v = max(float(speed), MIN_LINEARISATION_SPEED_MPS)
        tau = min(car.m * v / (car.cf + car.cr), car.jz * v / (car.cf * car.lf ** 2 + car.cr * car.lr ** 2))
        counts.append(max(math.ceil(ts_s / tau - 1e-9), 1))
    return np.array(counts)


# --- First-order lag over one step: E = exp(-x), mean factor g = (1 - E) / x -----------------

def mean_factor(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(g, dg/dx) of g(x) = (1 - e^-x) / x, the mean over a step of a first-order lag's
    distance to its target per unit of its start value, to full precision: for x < 0.5 their
    power series to 20 terms, g = sum (-x)^k / (k + 1)!, dg/dx = sum k (-1)^k x^(k-1) / (k + 1)!
    (truncation below 0.5^20 / 21! ~ 2e-26), above that the closed forms -expm1(-x) / x and
    (e^-x (1 + x) - 1) / x^2, whose cancellation costs ~eps / 0.09 there."""
    x = np.asarray(x, dtype=float)
    small = x < 0.5
    xs = np.where(small, x, 0.0)
    g_series, dg_series = np.zeros_like(x), np.zeros_like(x)
    for k in range(20):
        g_series += (-xs) ** k / math.factorial(k + 1)
        if k >= 1:
            dg_series += k * (-1.0) ** k * xs ** (k - 1) / math.factorial(k + 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        g_closed = -np.expm1(-x) / x
        dg_closed = (np.exp(-x) * (1.0 + x) - 1.0) / x ** 2
    return np.where(small, g_series, g_closed), np.where(small, dg_series, dg_closed)


def servo(lag: LagParams, *, ts_s: float) -> tuple[float, float]:
    """(a, c): the servo's step factor exp(-Ts / tau), exact for a command held over the step,
    and the weight of the start angle in the angle's mean over the step, the integral of
    exp(-t / tau) over the step divided by Ts: (tau / Ts)(1 - a)."""
    tau = lag.steer_servo_time_constant_s
    a = math.exp(-ts_s / tau)
    return a, tau * (1.0 - a) / ts_s


# --- Lag-aware dynamic bicycle (mpc.lag_model) -----------------------------------------------
# z = [vx, psi, X, Y, vy, r, delta_f (, delta_r), alpha_f, alpha_r], u = [ax, cmd_f (, cmd_r)]

def _lag_dynamic_quantities(z, u, *, car: Car, lag: LagParams, four_wheel_steering: bool, ts_s: float,
                            mean_factor_of):
    n, nz, nu = z.shape[0], z.shape[1], u.shape[1]
    width = nz + nu
    i_af = 8 if four_wheel_steering else 7
    vx, vy, r = z[:, 0], z[:, 4], z[:, 5]
    delta_f, alpha_f, alpha_r = z[:, 6], z[:, i_af], z[:, i_af + 1]
    cmd_f = u[:, 1]
    delta_r = z[:, 7] if four_wheel_steering else np.zeros(n)
    cmd_r = u[:, 2] if four_wheel_steering else np.zeros(n)
    d_vx, d_vy, d_r = _unit(n, width, 0), _unit(n, width, 4), _unit(n, width, 5)
    d_delta_f, d_alpha_f, d_alpha_r = _unit(n, width, 6), _unit(n, width, i_af), _unit(n, width, i_af + 1)
    d_cmd_f = _unit(n, width, nz + 1)
    d_delta_r = _unit(n, width, 7) if four_wheel_steering else _columns(n, width)
    d_cmd_r = _unit(n, width, nz + 2) if four_wheel_steering else _columns(n, width)
    a_servo, c = servo(lag, ts_s=ts_s)
    # The servo angle's mean over the step.
    mean_delta_f, mean_delta_r = c * delta_f + (1.0 - c) * cmd_f, c * delta_r + (1.0 - c) * cmd_r
    d_mean_delta_f, d_mean_delta_r = c * d_delta_f + (1.0 - c) * d_cmd_f, c * d_delta_r + (1.0 - c) * d_cmd_r
    # Kinematic slip: the axle velocity's direction (vehicle motion held) less the mean angle.
    w_f, w_r = vy + car.lf * r, vy - car.lr * r
    d_w_f, d_w_r = d_vy + car.lf * d_r, d_vy - car.lr * d_r
    kin_f = np.arctan2(w_f, vx) - mean_delta_f
    kin_r = np.arctan2(w_r, vx) - mean_delta_r
    d_kin_f = (vx[:, None] * d_w_f - w_f[:, None] * d_vx) / (vx ** 2 + w_f ** 2)[:, None] - d_mean_delta_f
    d_kin_r = (vx[:, None] * d_w_r - w_r[:, None] * d_vx) / (vx ** 2 + w_r ** 2)[:, None] - d_mean_delta_r
    # Relaxation over the step: x = Ts |vx| / sigma, E = exp(-x), mean factor g(x).
    sigma = lag.lateral_relaxation_length_m
    x = ts_s * np.abs(vx) / sigma
    d_x = (ts_s / sigma * np.sign(vx))[:, None] * d_vx
    decay = np.exp(-x)
    d_decay = -decay[:, None] * d_x
    g, dg_dx = mean_factor_of(x)
    d_g = dg_dx[:, None] * d_x
    # Slip's mean over the step, k + g (alpha - k), and the force F = -C of it.
    slip_f = kin_f + g * (alpha_f - kin_f)
    slip_r = kin_r + g * (alpha_r - kin_r)
    d_slip_f = d_kin_f + d_g * (alpha_f - kin_f)[:, None] + g[:, None] * (d_alpha_f - d_kin_f)
    d_slip_r = d_kin_r + d_g * (alpha_r - kin_r)[:, None] + g[:, None] * (d_alpha_r - d_kin_r)
    return dict(vx=vx, vy=vy, r=r, delta_f=delta_f, delta_r=delta_r, cmd_f=cmd_f, cmd_r=cmd_r,
                alpha_f=alpha_f, alpha_r=alpha_r, a_servo=a_servo, kin_f=kin_f, kin_r=kin_r, decay=decay,
                force_f=-car.cf * slip_f, force_r=-car.cr * slip_r,
                d_force_f=-car.cf * d_slip_f, d_force_r=-car.cr * d_slip_r, d_kin_f=d_kin_f, d_kin_r=d_kin_r,
                d_decay=d_decay, d_vx=d_vx, d_vy=d_vy, d_r=d_r, d_delta_f=d_delta_f, d_delta_r=d_delta_r,
                d_alpha_f=d_alpha_f, d_alpha_r=d_alpha_r, d_cmd_f=d_cmd_f, d_cmd_r=d_cmd_r)


def lag_dynamic_step(z: np.ndarray, u: np.ndarray, *, car: Car, lag: LagParams, four_wheel_steering: bool,
                     ts_s: float, grade_rad: float = 0.0, bank_rad: float = 0.0,
                     mean_factor_of=mean_factor) -> np.ndarray:
    """z(k+1): Euler of eq 4.2 (heading from r) with the forces of the slips' means and the
    force directions of the servo angles at the step's start; the servo and slip exactly."""
    q = _lag_dynamic_quantities(z, u, car=car, lag=lag, four_wheel_steering=four_wheel_steering, ts_s=ts_s,
                                mean_factor_of=mean_factor_of)
    vx, vy, r, psi, ax = q["vx"], q["vy"], q["r"], z[:, 1], u[:, 0]
    delta_f, delta_r, force_f, force_r = q["delta_f"], q["delta_r"], q["force_f"], q["force_r"]
    drag = 0.5 * car.rho * car.cd * car.area * vx * np.abs(vx)
    rolling = car.m * car.g * car.fr * np.sign(vx)
    slope, bank = car.m * car.g * np.sin(grade_rad), car.m * car.g * np.sin(bank_rad)
    vx_dot = ax + (-force_f * np.sin(delta_f) - force_r * np.sin(delta_r) - drag - rolling - slope) / car.m + r * vy
    x_dot = vx * np.cos(psi) - vy * np.sin(psi)
    y_dot = vx * np.sin(psi) + vy * np.cos(psi)
    vy_dot = (force_f * np.cos(delta_f) + force_r * np.cos(delta_r) + bank) / car.m - r * vx
    r_dot = (car.lf * force_f * np.cos(delta_f) - car.lr * force_r * np.cos(delta_r)) / car.jz
    physical = z[:, :6] + ts_s * np.stack([vx_dot, r, x_dot, y_dot, vy_dot, r_dot], axis=1)
    a_servo = q["a_servo"]
    servo_rows = [a_servo * delta_f + (1.0 - a_servo) * q["cmd_f"]]          # delta+ = a delta + (1 - a) cmd
    if four_wheel_steering:
        servo_rows.append(a_servo * delta_r + (1.0 - a_servo) * q["cmd_r"])
    decay, kin_f, kin_r = q["decay"], q["kin_f"], q["kin_r"]
    # Slip relaxes exactly towards the kinematic slip: alpha+ = k + E (alpha - k).
    slip_rows = [kin_f + decay * (q["alpha_f"] - kin_f), kin_r + decay * (q["alpha_r"] - kin_r)]
    return np.concatenate([physical, np.stack(servo_rows + slip_rows, axis=1)], axis=1)


def lag_dynamic_jacobians(z: np.ndarray, u: np.ndarray, *, car: Car, lag: LagParams, four_wheel_steering: bool,
                          ts_s: float, mean_factor_of=mean_factor) -> tuple[np.ndarray, np.ndarray]:
    """d step / dz (n, nz, nz), d step / du (n, nz, nu) of lag_dynamic_step."""
    nz = z.shape[1]
    q = _lag_dynamic_quantities(z, u, car=car, lag=lag, four_wheel_steering=four_wheel_steering, ts_s=ts_s,
                                mean_factor_of=mean_factor_of)
    rows = _body_rate_rows(q, z, car=car, nz=nz)
    d_delta_f, d_delta_r, width = q["d_delta_f"], q["d_delta_r"], q["d_vx"].shape[1]
    rates = np.stack([rows["vx"], q["d_r"], rows["x"], rows["y"], rows["vy"], rows["r"]], axis=1)
    physical = np.eye(6, width) + ts_s * rates       # z(k+1) = z + Ts f: I in the first six columns
    a_servo = q["a_servo"]
    servo_rows = [a_servo * d_delta_f + (1.0 - a_servo) * q["d_cmd_f"]]
    if four_wheel_steering:
        servo_rows.append(a_servo * d_delta_r + (1.0 - a_servo) * q["d_cmd_r"])
    decay, d_decay = q["decay"][:, None], q["d_decay"]
    slip_rows = []
    for kin, d_kin, alpha, d_alpha in ((q["kin_f"], q["d_kin_f"], q["alpha_f"], q["d_alpha_f"]),
                                       (q["kin_r"], q["d_kin_r"], q["alpha_r"], q["d_alpha_r"])):
        # d(k + E (alpha - k)) = dk + dE (alpha - k) + E (d alpha - dk)
        slip_rows.append(d_kin + d_decay * (alpha - kin)[:, None] + decay * (d_alpha - d_kin))
    jacobian = np.concatenate([physical, np.stack(servo_rows + slip_rows, axis=1)], axis=1)
    return _split(jacobian, nz)


# --- Lag-aware kinematic bicycle (mpc.kinematic_lag) -----------------------------------------
# z = [vx, psi, X, Y, delta_f (, delta_r), r], u = [ax, cmd_f (, cmd_r)]

def _transfer_coefficients(car: Car, v):
    """The linear dynamic bicycle's steering-to-yaw-rate G(s) = (b s + n) / (s^2 + t s + d) at
    speed v > 0 (mpc.kinematic_lag's docstring): (t, d, n, b) and their derivatives in v."""
    cs, cd_, cq = car.cf + car.cr, car.cf * car.lf - car.cr * car.lr, car.cf * car.lf ** 2 + car.cr * car.lr ** 2
    big_l = car.wheelbase
    t = (cs * car.jz + cq * car.m) / (car.m * car.jz * v)
    d = (car.cf * car.cr * big_l ** 2 / (car.m * v ** 2) - cd_) / car.jz
    n = car.cf * car.cr * big_l / (car.m * car.jz * v)
    b = car.cf * car.lf / car.jz
    dt, dd, dn = -t / v, -2.0 * car.cf * car.cr * big_l ** 2 / (car.m * car.jz * v ** 3), -n / v
    return t, d, n, b, dt, dd, dn


def _critical_speed_cap(car: Car) -> float:
    """SPEED_CAP_FRACTION of an oversteering car's critical speed sqrt(Cf Cr L^2 / (m Cd)),
    Cd = Cf lf - Cr lr > 0 (inf for an understeering car)."""
    cd_ = car.cf * car.lf - car.cr * car.lr
    return SPEED_CAP_FRACTION * math.sqrt(car.cf * car.cr * car.wheelbase ** 2 / (car.m * cd_)) if cd_ > 0 else np.inf


def yaw_response(car: Car, lag: LagParams, vx: np.ndarray):
    """(T, dT/dvx, G, dG/dvx): the yaw rate's time constant T = T_yaw + sigma / |vx| with
    T_yaw = t/d - b/n the first moment of G(s)'s impulse response, and the steady gain per unit
    of (tan df - tan dr) / L, G = L n / d (at 0 rad/s); both from the transfer function's
    coefficients at |vx| held at the cap above it, G signed with vx."""
    speed = np.abs(vx)
    cap = _critical_speed_cap(car)
    held = speed > cap
    v = np.minimum(speed, cap)
    t, d, n, b, dt, dd, dn = _transfer_coefficients(car, v)
    t_yaw = t / d - b / n
    d_t_yaw = np.where(held, 0.0, (dt * d - t * dd) / d ** 2 + b * dn / n ** 2)
    sigma = lag.lateral_relaxation_length_m
    time_constant = t_yaw + sigma / speed
    d_time_constant = np.sign(vx) * (d_t_yaw - sigma / speed ** 2)
    # G at the held speed v, scaled to vx: G = vx (L n / d) / v.
    gain_per_speed = car.wheelbase * n / (d * v)
    d_gain_per_speed = np.where(held, 0.0, car.wheelbase * (dn * d * v - n * (dd * v + d)) / (d * v) ** 2)
    gain = vx * gain_per_speed
    d_gain = gain_per_speed + speed * d_gain_per_speed
    return time_constant, d_time_constant, gain, d_gain


def _lag_kinematic_quantities(z, u, *, car: Car, lag: LagParams, four_wheel_steering: bool, ts_s: float,
                              mean_factor_of):
    n, nz, nu = z.shape[0], z.shape[1], u.shape[1]
    width = nz + nu
    i_r = 6 if four_wheel_steering else 5
    vx, r, delta_f, cmd_f = z[:, 0], z[:, i_r], z[:, 4], u[:, 1]
    delta_r = z[:, 5] if four_wheel_steering else np.zeros(n)
    cmd_r = u[:, 2] if four_wheel_steering else np.zeros(n)
    d_vx, d_r = _unit(n, width, 0), _unit(n, width, i_r)
    d_delta_f, d_cmd_f = _unit(n, width, 4), _unit(n, width, nz + 1)
    d_delta_r = _unit(n, width, 5) if four_wheel_steering else _columns(n, width)
    d_cmd_r = _unit(n, width, nz + 2) if four_wheel_steering else _columns(n, width)
    a_servo, c = servo(lag, ts_s=ts_s)
    mean_f, mean_r = c * delta_f + (1.0 - c) * cmd_f, c * delta_r + (1.0 - c) * cmd_r
    d_mean_f, d_mean_r = c * d_delta_f + (1.0 - c) * d_cmd_f, c * d_delta_r + (1.0 - c) * d_cmd_r
    time_constant, d_time_constant, gain, d_gain = yaw_response(car, lag, vx)
    # Steady yaw rate of the mean servo angles: k = G (tan mean_f - tan mean_r) / L.
    tan_diff = np.tan(mean_f) - np.tan(mean_r)
    d_tan_diff = d_mean_f / np.cos(mean_f)[:, None] ** 2 - d_mean_r / np.cos(mean_r)[:, None] ** 2
    steady = gain * tan_diff / car.wheelbase
    d_steady = (d_gain[:, None] * d_vx * tan_diff[:, None] + gain[:, None] * d_tan_diff) / car.wheelbase
    # x = Ts / T, E = exp(-x), g = (1 - E) / x.
    x = ts_s / time_constant
    d_x = (-ts_s * d_time_constant / time_constant ** 2)[:, None] * d_vx
    decay = np.exp(-x)
    d_decay = -decay[:, None] * d_x
    g, dg_dx = mean_factor_of(x)
    d_g = dg_dx[:, None] * d_x
    return dict(vx=vx, r=r, delta_f=delta_f, delta_r=delta_r, cmd_f=cmd_f, cmd_r=cmd_r, a_servo=a_servo,
                steady=steady, d_steady=d_steady, decay=decay, d_decay=d_decay, g=g, d_g=d_g, d_vx=d_vx, d_r=d_r,
                d_delta_f=d_delta_f, d_delta_r=d_delta_r, d_cmd_f=d_cmd_f, d_cmd_r=d_cmd_r)


def lag_kinematic_step(z: np.ndarray, u: np.ndarray, *, car: Car, lag: LagParams, four_wheel_steering: bool,
                       ts_s: float, mean_factor_of=mean_factor) -> np.ndarray:
    q = _lag_kinematic_quantities(z, u, car=car, lag=lag, four_wheel_steering=four_wheel_steering, ts_s=ts_s,
                                  mean_factor_of=mean_factor_of)
    vx, psi, r, steady, decay, g = q["vx"], z[:, 1], q["r"], q["steady"], q["decay"], q["g"]
    a_servo = q["a_servo"]
    rows = [vx + ts_s * u[:, 0],                                   # speed: Euler of ax
            psi + ts_s * (steady + g * (r - steady)),              # heading from the yaw rate's mean
            z[:, 2] + ts_s * vx * np.cos(psi),                     # the point moves along psi
            z[:, 3] + ts_s * vx * np.sin(psi),
            a_servo * q["delta_f"] + (1.0 - a_servo) * q["cmd_f"]]  # servo, exact
    if four_wheel_steering:
        rows.append(a_servo * q["delta_r"] + (1.0 - a_servo) * q["cmd_r"])
    rows.append(steady + decay * (r - steady))                     # yaw rate: r+ = k + E (r - k)
    return np.stack(rows, axis=1)


def lag_kinematic_jacobians(z: np.ndarray, u: np.ndarray, *, car: Car, lag: LagParams, four_wheel_steering: bool,
                            ts_s: float, mean_factor_of=mean_factor) -> tuple[np.ndarray, np.ndarray]:
    nz = z.shape[1]
    q = _lag_kinematic_quantities(z, u, car=car, lag=lag, four_wheel_steering=four_wheel_steering, ts_s=ts_s,
                                  mean_factor_of=mean_factor_of)
    vx, psi, r, steady, decay, g = q["vx"], z[:, 1], q["r"], q["steady"], q["decay"], q["g"]
    d_vx, d_r, d_steady, d_decay, d_g = q["d_vx"], q["d_r"], q["d_steady"], q["d_decay"], q["d_g"]
    n, width = d_vx.shape
    d_psi, d_x_pos, d_y_pos, d_ax = (_unit(n, width, 1), _unit(n, width, 2), _unit(n, width, 3),
                                     _unit(n, width, nz))
    a_servo = q["a_servo"]
    rows = [d_vx + ts_s * d_ax,
            # d(psi + Ts (k + g (r - k))) = d psi + Ts (dk + dg (r - k) + g (dr - dk))
            d_psi + ts_s * (d_steady + d_g * (r - steady)[:, None] + g[:, None] * (d_r - d_steady)),
            d_x_pos + ts_s * (d_vx * np.cos(psi)[:, None] - (vx * np.sin(psi))[:, None] * d_psi),
            d_y_pos + ts_s * (d_vx * np.sin(psi)[:, None] + (vx * np.cos(psi))[:, None] * d_psi),
            a_servo * q["d_delta_f"] + (1.0 - a_servo) * q["d_cmd_f"]]
    if four_wheel_steering:
        rows.append(a_servo * q["d_delta_r"] + (1.0 - a_servo) * q["d_cmd_r"])
    rows.append(d_steady + d_decay * (r - steady)[:, None] + decay[:, None] * (d_r - d_steady))
    return _split(np.stack(rows, axis=1), nz)


def linear_lateral_state_space(params: VehicleParams, *, speed_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """(A (2, 2), B (2, 2)) of the linear dynamic bicycle (eq 4.2, small angles) in the states
    (vy, r) and the inputs (front, rear steering angle) at a constant speed."""
    p = params
    cf, cr, lf, lr, m, jz = (p.cornering_stiffness_front_npr, p.cornering_stiffness_rear_npr, p.lf_m, p.lr_m,
                             p.mass_kg, p.yaw_inertia_kgm2)
    v = speed_mps
    a = np.array([[-(cf + cr) / (m * v), -(cf * lf - cr * lr) / (m * v) - v],
                  [-(cf * lf - cr * lr) / (jz * v), -(cf * lf ** 2 + cr * lr ** 2) / (jz * v)]])
    b = np.array([[cf / m, cr / m], [cf * lf / jz, -cr * lr / jz]])
    return a, b
