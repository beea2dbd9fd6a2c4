"""The lag-aware dynamic bicycle's Jacobians (mpc.lag_model), compiled.

A = d step / dz and B = d step / du of mpc.lag_model.LaggedDynamicBicycle.step for a batch of
linearisation points, and the first-order lag's mean factor both lag models use. numpy gives
the sines, cosines, slip directions (atan2) and exponentials, a kernel the rest, each entry
the expression of the numpy code it replaced, operation for operation (see mpc.compiled).
"""

from __future__ import annotations

import numpy as np

from mpc.compiled import kernel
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


@kernel
def _fill(z, u, sines, cosines, slip_directions, minus_x, expm1_of_minus_x, decays, constants,
          i_df, i_af, four_wheel_steering, ts_s, a, b):
    """a (n, nz, nz), b (n, nz, nu): the one-step Jacobians (entries not written stay 0)."""
    m, cf, cr, lf, lr, jz = (constants[_MASS], constants[_CF], constants[_CR], constants[_LF], constants[_LR],
                             constants[_JZ])
    drag_k, servo, c = constants[_DRAG_SLOPE], constants[_SERVO_FACTOR], constants[_SERVO_MEAN_WEIGHT]
    sigma = constants[_RELAXATION_LENGTH]
    i_ar = i_af + 1
    a[...] = 0.0
    b[...] = 0.0
    front_cols = (0, 4, 5, i_af, i_df)
    rear_cols = (0, 4, 5, i_ar, 7)
    rows = (0, 4, 5)
    rates = np.empty(3)
    partials = np.empty(5)
    for k in range(z.shape[0]):
        vx, vy, r = z[k, 0], z[k, 4], z[k, 5]
        delta_f, alpha_f, alpha_r, cmd_f = z[k, i_df], z[k, i_af], z[k, i_ar], u[k, 1]
        delta_r = z[k, 7] if four_wheel_steering else 0.0
        cmd_r = u[k, 2] if four_wheel_steering else 0.0
        a_k, b_k = a[k], b[k]
        x = -minus_x[k]
        dx_dvx = ts_s / sigma * _sign(vx)
        decay = decays[k]
        mean, d_mean_dx = mean_factor(x, expm1_of_minus_x[k], decay)
        d_decay = -dx_dvx * decay
        d_mean = d_mean_dx * dx_dvx
        wf, wr = vy + lf * r, vy - lr * r
        inv_nf, inv_nr = 1.0 / (vx ** 2 + wf ** 2), 1.0 / (vx ** 2 + wr ** 2)
        kin_f = slip_directions[0, k] - (c * delta_f + (1.0 - c) * cmd_f)
        kin_r = slip_directions[1, k] - (c * delta_r + (1.0 - c) * cmd_r)
        force_f = -cf * (kin_f + mean * (alpha_f - kin_f))
        force_r = -cr * (kin_r + mean * (alpha_r - kin_r))
        sy, sf, sr = sines[0, k], sines[1, k], sines[2, k]
        cy, cosf, cosr = cosines[0, k], cosines[1, k], cosines[2, k]
        drag_slope = drag_k * abs(vx)

        # Vehicle rows, continuous-time partials (times Ts below): first the direct ones...
        a_k[0, 0] = -drag_slope / m
        a_k[0, 4] = r
        a_k[0, 5] = vy
        a_k[0, i_df] = -force_f * cosf / m
        a_k[1, 5] = 1.0
        position_rows(a_k, vx, vy, sy, cy)
        a_k[4, 0] = -r
        a_k[4, 5] = -vx
        a_k[4, i_df] = -force_f * sf / m
        a_k[5, i_df] = -lf * force_f * sf / jz
        if four_wheel_steering:
            a_k[0, 7] = -force_r * cosr / m
            a_k[4, 7] = -force_r * sr / m
            a_k[5, 7] = lr * force_r * sr / jz
        b_k[0, 0] = 1.0
        # ...then those through each axle's mean slip: d rate / d mean slip (rows vx, vy, r)
        # times d mean slip / d(vx, vy, r, slip, steering) and / d command.
        keep = 1.0 - mean
        for axle in range(2):
            if axle == 0:
                cf_sin, cf_cos, lever_cos = cf * sf, -cf * cosf, -lf * cf * cosf
                w, inv_n, lever, kin, alpha, cols, i_cmd = wf, inv_nf, lf, kin_f, alpha_f, front_cols, 1
                n_cols = 5
            else:
                cf_sin, cf_cos, lever_cos = cr * sr, -cr * cosr, lr * cr * cosr
                w, inv_n, lever, kin, alpha, cols = wr, inv_nr, -lr, kin_r, alpha_r, rear_cols
                i_cmd = 2 if four_wheel_steering else -1
                n_cols = 5 if four_wheel_steering else 4
            rates[0] = cf_sin / m
            rates[1] = cf_cos / m
            rates[2] = lever_cos / jz
            partials[0] = -keep * w * inv_n + (alpha - kin) * d_mean
            partials[1] = keep * vx * inv_n
            partials[2] = lever * partials[1]
            partials[3] = mean
            if i_cmd >= 0:
                partials[4] = -keep * c
                keep_cmd = -keep * (1.0 - c)
                b_k[0, i_cmd] = rates[0] * keep_cmd
                b_k[4, i_cmd] = rates[1] * keep_cmd
                b_k[5, i_cmd] = rates[2] * keep_cmd
            for i in range(3):
                for j in range(n_cols):
                    a_k[rows[i], cols[j]] += rates[i] * partials[j]
        for i in range(6):
            for j in range(a_k.shape[1]):
                a_k[i, j] *= ts_s
            for j in range(b_k.shape[1]):
                b_k[i, j] *= ts_s
            a_k[i, i] += 1.0

        # Servo rows, then slip rows: alpha+ = (1 - E) k + E alpha.
        relax = 1.0 - decay
        a_k[i_df, i_df] = servo
        b_k[i_df, 1] = 1.0 - servo
        if four_wheel_steering:
            a_k[7, 7] = servo
            b_k[7, 2] = 1.0 - servo
        for axle in range(2):
            if axle == 0:
                row, w, inv_n, lever, kin, alpha, i_steer, i_cmd = i_af, wf, inv_nf, lf, kin_f, alpha_f, i_df, 1
            else:
                row, w, inv_n, lever, kin, alpha = i_ar, wr, inv_nr, -lr, kin_r, alpha_r
                i_steer, i_cmd = (7, 2) if four_wheel_steering else (-1, -1)
            a_k[row, 0] = -relax * w * inv_n + (alpha - kin) * d_decay
            a_k[row, 4] = relax * vx * inv_n
            a_k[row, 5] = relax * lever * vx * inv_n
            a_k[row, row] = decay
            if i_steer >= 0:
                a_k[row, i_steer] = -relax * c
                b_k[row, i_cmd] = -relax * (1.0 - c)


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
