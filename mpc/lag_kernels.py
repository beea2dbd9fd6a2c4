"""The lag-aware dynamic bicycle's Jacobians (mpc.lag_model), compiled.

A = d step / dz and B = d step / du of mpc.lag_model.LaggedDynamicBicycle.step for a batch of
linearisation points, and the first-order lag's mean factor both lag models use. numpy gives
the sines, cosines, slip directions (atan2) and exponentials, a kernel the rest, each entry
the expression of the numpy code it replaced, operation for operation (see mpc.compiled).
"""

from __future__ import annotations

import collections

import numpy as np

from mpc.compiled import kernel, step
from mpc.dynamic_kernels import flat_points, position_rows

# Below this step-over-time-constant x the mean factor (1 - e^-x) / x loses its digits to
# cancellation: its series is used there.
SERIES_BELOW = 1e-3

# Order of the constants array (LaggedDynamicBicycle._jacobian_constants).
CONSTANT_NAMES = ("mass_kg", "cornering_stiffness_front_npr", "cornering_stiffness_rear_npr", "lf_m", "lr_m",
                  "yaw_inertia_kgm2", "drag_slope_nspm", "servo_factor", "servo_mean_weight",
                  "relaxation_length_m")
# Each constant's index in that array, by name (module-level ints: numba compiles them in as literals).
_MASS = CONSTANT_NAMES.index("mass_kg")
_CF = CONSTANT_NAMES.index("cornering_stiffness_front_npr")
_CR = CONSTANT_NAMES.index("cornering_stiffness_rear_npr")
_LF = CONSTANT_NAMES.index("lf_m")
_LR = CONSTANT_NAMES.index("lr_m")
_JZ = CONSTANT_NAMES.index("yaw_inertia_kgm2")
_DRAG_SLOPE = CONSTANT_NAMES.index("drag_slope_nspm")
_SERVO_FACTOR = CONSTANT_NAMES.index("servo_factor")
_SERVO_MEAN_WEIGHT = CONSTANT_NAMES.index("servo_mean_weight")
_RELAXATION_LENGTH = CONSTANT_NAMES.index("relaxation_length_m")


@kernel
def mean_factor(x, expm1_of_minus_x, decay):
    """(g, dg/dx) of g = (1 - e^-x) / x, from expm1(-x) and e^-x."""
    if x < SERIES_BELOW:
        return 1.0 - x / 2.0 + x * x / 6.0, -0.5 + x / 3.0 - x * x / 8.0
    return -expm1_of_minus_x / x, (decay * (1.0 + x) - 1.0) / (x * x)


@kernel
def mean_factors(x, expm1_of_minus_x, decay, mean, d_mean):
    """mean_factor over flat arrays; writes mean and d_mean."""
    for k in range(x.shape[0]):
        mean[k], d_mean[k] = mean_factor(x[k], expm1_of_minus_x[k], decay[k])


@kernel
def _sign(value):
    """np.sign of one float: 0.0 for +-0.0, NaN for NaN."""
    if value > 0.0:
        return 1.0
    if value < 0.0:
        return -1.0
    return 0.0 if value == 0.0 else value


@kernel
def _prepare(z, lf, lr, i_df, four_wheel_steering, ts_s, sigma, work):
    """Fill work (7, n) from z (n, nz): the servo angles' and yaw's rows, the slip directions'
    numerators and denominator, and -x = -Ts |vx| / sigma."""
    for k in range(z.shape[0]):
        vx, vy, r = z[k, 0], z[k, 4], z[k, 5]
        work[0, k] = z[k, 1]
        work[1, k] = z[k, i_df]
        work[2, k] = z[k, 7] if four_wheel_steering else 0.0
        work[3, k] = vy + lf * r
        work[4, k] = vy - lr * r
        work[5, k] = vx
        work[6, k] = -(ts_s * abs(vx) / sigma)


# One axle at one linearisation point (a namedtuple: numba passes it as a struct). w: the slip
# direction's numerator vy + lever r; inv_n: 1 / (vx^2 + w^2); kin: the kinematic slip (slip
# direction minus the mean steering angle over the step); force: the tyre force at the mean
# slip; rate_vx, rate_vy, rate_r: d(vx, vy, r)' / d mean slip; i_slip, i_steer, i_cmd: the
# columns of its slip state, servo angle and steering command (-1 on a 2WS car's rear axle).
_Axle = collections.namedtuple("_Axle", ("lever", "sin_steer", "cos_steer", "w", "inv_n", "kin", "alpha", "force",
                                         "rate_vx", "rate_vy", "rate_r", "i_slip", "i_steer", "i_cmd"))

# The steps that write into a_k, b_k are straight-line code (see mpc.compiled.step): whether an
# axle is steered is decided by _fill, which calls _steered_axle_rows for the steered ones.


@step
def _axle(stiffness, lever, sin_steer, cos_steer, vx, w, slip_direction, steer, cmd, alpha, c, mean, m, jz,
          i_slip, i_steer, i_cmd):
    """One axle's _Axle; lever: lf front, -lr rear; c: the servo angle's weight in the mean
    steering angle over the step; mean: the slip's mean factor; m, jz: mass and yaw inertia."""
    inv_n = 1.0 / (vx ** 2 + w ** 2)
    kin = slip_direction - (c * steer + (1.0 - c) * cmd)
    force = -stiffness * (kin + mean * (alpha - kin))
    return _Axle(lever, sin_steer, cos_steer, w, inv_n, kin, alpha, force, stiffness * sin_steer / m,
                 -stiffness * cos_steer / m, -lever * stiffness * cos_steer / jz, i_slip, i_steer, i_cmd)


@step
def _body_rows(a_k, b_k, vx, vy, r, sin_yaw, cos_yaw, m, drag_k):
    """The vehicle rows' (0-5) continuous-time partials that involve no tyre: drag, the
    centripetal terms, heading and position, and the acceleration command."""
    a_k[0, 0] = -(drag_k * abs(vx)) / m
    a_k[0, 4] = r
    a_k[0, 5] = vy
    a_k[1, 5] = 1.0
    position_rows(a_k, vx, vy, sin_yaw, cos_yaw)
    a_k[4, 0] = -r
    a_k[4, 5] = -vx
    b_k[0, 0] = 1.0


@step
def _add_chain(a_k, col, axle, partial):
    """Add to the rows vx, vy, r of column col: d rate / d mean slip times partial, the mean
    slip's derivative by that column's state."""
    a_k[0, col] += axle.rate_vx * partial
    a_k[4, col] += axle.rate_vy * partial
    a_k[5, col] += axle.rate_r * partial


@step
def _axle_rows(a_k, axle, vx, mean, d_mean, decay, d_decay):
    """The axle's partials by vx, vy, r and its slip state: the vehicle rows' through its mean
    slip (continuous-time), and its slip's row alpha+ = (1 - E) kin + E alpha, E = decay."""
    keep = 1.0 - mean
    d_vy = keep * vx * axle.inv_n
    _add_chain(a_k, 0, axle, -keep * axle.w * axle.inv_n + (axle.alpha - axle.kin) * d_mean)
    _add_chain(a_k, 4, axle, d_vy)
    _add_chain(a_k, 5, axle, axle.lever * d_vy)
    _add_chain(a_k, axle.i_slip, axle, mean)
    relax = 1.0 - decay
    row = axle.i_slip
    a_k[row, 0] = -relax * axle.w * axle.inv_n + (axle.alpha - axle.kin) * d_decay
    a_k[row, 4] = relax * vx * axle.inv_n
    a_k[row, 5] = relax * axle.lever * vx * axle.inv_n
    a_k[row, row] = decay


@step
def _steered_axle_rows(a_k, b_k, axle, m, jz, c, servo, mean, decay):
    """A steered axle's partials by its servo angle and command: the vehicle rows' (the force
    turning with the wheel, continuous-time, then through the mean slip), the servo's row
    delta+ = a delta + (1 - a) command (a = servo) and the slip's row."""
    i_steer, i_cmd, keep = axle.i_steer, axle.i_cmd, 1.0 - mean
    a_k[0, i_steer] = -axle.force * axle.cos_steer / m
    a_k[4, i_steer] = -axle.force * axle.sin_steer / m
    a_k[5, i_steer] = -axle.lever * axle.force * axle.sin_steer / jz
    _add_chain(a_k, i_steer, axle, -keep * c)
    keep_cmd = -keep * (1.0 - c)
    b_k[0, i_cmd] = axle.rate_vx * keep_cmd
    b_k[4, i_cmd] = axle.rate_vy * keep_cmd
    b_k[5, i_cmd] = axle.rate_r * keep_cmd
    a_k[i_steer, i_steer] = servo
    b_k[i_steer, i_cmd] = 1.0 - servo
    relax = 1.0 - decay
    a_k[axle.i_slip, i_steer] = -relax * c
    b_k[axle.i_slip, i_cmd] = -relax * (1.0 - c)


@kernel
def _fill(z, u, sines, cosines, slip_directions, minus_x, expm1_of_minus_x, decays, constants,
          i_df, i_af, four_wheel_steering, ts_s, a, b):
    """a (n, nz, nz), b (n, nz, nu): the one-step Jacobians (entries not written stay 0)."""
    m, cf, cr, lf, lr, jz = (constants[_MASS], constants[_CF], constants[_CR], constants[_LF], constants[_LR],
                             constants[_JZ])
    drag_k, servo, c = constants[_DRAG_SLOPE], constants[_SERVO_FACTOR], constants[_SERVO_MEAN_WEIGHT]
    dx_dvx_per_sign = ts_s / constants[_RELAXATION_LENGTH]
    i_dr, i_cmd_r = (7, 2) if four_wheel_steering else (-1, -1)
    a[...] = 0.0
    b[...] = 0.0
    for k in range(z.shape[0]):
        vx, vy, r = z[k, 0], z[k, 4], z[k, 5]
        a_k, b_k = a[k], b[k]
        # The slip's step factor E = e^-x and mean factor g(x), x = Ts |vx| / sigma, and their d / dvx.
        decay = decays[k]
        dx_dvx = dx_dvx_per_sign * _sign(vx)
        mean, d_mean_dx = mean_factor(-minus_x[k], expm1_of_minus_x[k], decay)
        d_mean, d_decay = d_mean_dx * dx_dvx, -dx_dvx * decay
        front = _axle(cf, lf, sines[1, k], cosines[1, k], vx, vy + lf * r, slip_directions[0, k], z[k, i_df],
                      u[k, 1], z[k, i_af], c, mean, m, jz, i_af, i_df, 1)
        rear = _axle(cr, -lr, sines[2, k], cosines[2, k], vx, vy - lr * r, slip_directions[1, k],
                     z[k, 7] if four_wheel_steering else 0.0, u[k, 2] if four_wheel_steering else 0.0,
                     z[k, i_af + 1], c, mean, m, jz, i_af + 1, i_dr, i_cmd_r)
        # Each entry's terms are added in the order of the expression this replaced: the body's,
        # then the front axle's, then the rear's.
        _body_rows(a_k, b_k, vx, vy, r, sines[0, k], cosines[0, k], m, drag_k)
        _axle_rows(a_k, front, vx, mean, d_mean, decay, d_decay)
        _steered_axle_rows(a_k, b_k, front, m, jz, c, servo, mean, decay)
        _axle_rows(a_k, rear, vx, mean, d_mean, decay, d_decay)
        if four_wheel_steering:
            _steered_axle_rows(a_k, b_k, rear, m, jz, c, servo, mean, decay)
        # The vehicle rows (0-5) from continuous-time partials to one Euler step: I + Ts A, Ts B
        # (here, not in a step: a step's loops over arrays it is handed cost, see mpc.compiled.step).
        for i in range(6):
            for j in range(a_k.shape[1]):
                a_k[i, j] *= ts_s
            for j in range(b_k.shape[1]):
                b_k[i, j] *= ts_s
            a_k[i, i] += 1.0


def lag_jacobians(z: np.ndarray, u: np.ndarray, *, constants: np.ndarray, i_df: int, i_af: int,
                  four_wheel_steering: bool, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A (..., nz, nz), B (..., nz, nu) at z (..., nz), u (..., nu); constants: CONSTANT_NAMES'."""
    nz, nu = z.shape[-1], u.shape[-1]
    batch, z2, u2 = flat_points(z, u)
    n = len(z2)
    work = np.empty((7, n))
    _prepare(z2, constants[_LF], constants[_LR], i_df, four_wheel_steering, ts_s, constants[_RELAXATION_LENGTH],
             work)
    angles, minus_x = work[0:3], work[6]
    sines, cosines = np.sin(angles), np.cos(angles)
    slip_directions = np.arctan2(work[3:5], work[5])
    a, b = np.empty((n, nz, nz)), np.empty((n, nz, nu))
    _fill(z2, u2, sines, cosines, slip_directions, minus_x, np.expm1(minus_x), np.exp(minus_x), constants,
          i_df, i_af, four_wheel_steering, ts_s, a, b)
    return a.reshape(batch + (nz, nz)), b.reshape(batch + (nz, nu))
