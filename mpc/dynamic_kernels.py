"""The dynamic bicycle's derivatives and Jacobians (eq 4.2 with linear tyres), compiled.

f(z, u) of mpc.models.DynamicBicycle.derivatives, its d f / dz and d f / du, or the one-step
Euler discretisation I + Ts df/dz, Ts df/du, for a batch of points. numpy gives the sines,
cosines, tangents and slip directions (atan2), a kernel the rest (see mpc.compiled for why the
split keeps the results to the bit).
"""

from __future__ import annotations

import numpy as np

from mpc.compiled import kernel, step

# Rows of the work array: the angles whose sin/cos/tan are taken, then the slip directions'
# numerators (vy + lf r, vy - lr r), then vx (their common denominator).
_ANGLES = slice(0, 3)        # yaw, delta_f, delta_r
_NUMERATORS = slice(3, 5)
_VX = 5
_ROWS = 6

# Order of the constants array (DynamicBicycle._jacobian_constants).
CONSTANT_NAMES = ("mass_kg", "cornering_stiffness_front_npr", "cornering_stiffness_rear_npr", "lf_m", "lr_m",
                  "yaw_inertia_kgm2", "drag_slope_nspm", "wheelbase_m", "drag_force_nps2pm2", "rolling_force_n")
# Each constant's index in that array, by name (module-level ints: numba compiles them in as literals).
_MASS = CONSTANT_NAMES.index("mass_kg")
_CF = CONSTANT_NAMES.index("cornering_stiffness_front_npr")
_CR = CONSTANT_NAMES.index("cornering_stiffness_rear_npr")
_LF = CONSTANT_NAMES.index("lf_m")
_LR = CONSTANT_NAMES.index("lr_m")
_JZ = CONSTANT_NAMES.index("yaw_inertia_kgm2")
_DRAG_SLOPE = CONSTANT_NAMES.index("drag_slope_nspm")
_WHEELBASE = CONSTANT_NAMES.index("wheelbase_m")
_DRAG_FORCE = CONSTANT_NAMES.index("drag_force_nps2pm2")
_ROLLING_FORCE = CONSTANT_NAMES.index("rolling_force_n")


@kernel
def _prepare(z, u, lf, lr, four_wheel_steering, work):
    """Fill work (6, n) from z (n, 6), u (n, nu); return min |vx| (the sub-step count's speed)."""
    lowest = np.inf
    for k in range(z.shape[0]):
        vx, vy, r = z[k, 0], z[k, 4], z[k, 5]
        work[0, k] = z[k, 1]
        work[1, k] = u[k, 1]
        work[2, k] = u[k, 2] if four_wheel_steering else 0.0
        work[3, k] = vy + lf * r
        work[4, k] = vy - lr * r
        work[5, k] = vx
        # As np.min: a NaN speed is the minimum, and stays it.
        if not np.isnan(lowest) and not abs(vx) >= lowest:
            lowest = abs(vx)
    return lowest


@kernel
def position_rows(a_k, vx, vy, sin_yaw, cos_yaw):
    """The rows of X and Y (2, 3) in a_k: d(vx cos psi - vy sin psi, vx sin psi + vy cos psi) /
    d(vx, psi, vy); the other entries of those rows are left as they are."""
    a_k[2, 0] = cos_yaw
    a_k[2, 1] = -vx * sin_yaw - vy * cos_yaw
    a_k[2, 4] = -sin_yaw
    a_k[3, 0] = sin_yaw
    a_k[3, 1] = vx * cos_yaw - vy * sin_yaw
    a_k[3, 4] = cos_yaw


@step
def _force_partials(stiffness, lever, vx, w):
    """d F / d(vx, vy, r) of one axle's tyre force F = -C (atan2(w, vx) - delta), w = vy + lever r
    (lever: lf front, -lr rear)."""
    n = vx ** 2 + w ** 2
    return stiffness * w / n, -stiffness * vx / n, -stiffness * lever * vx / n


@step
def _tyre_rows(a_k, vx, vy, yaw_rate, front, rear, sf, sr, cosf, cosr, m, lf, lr, jz, drag_k):
    """The rows of vx, vy and r (0, 4, 5), columns vx, vy, r (the tyres' share, drag and the
    centripetal terms); front, rear: _force_partials; sf, cosf (sr, cosr): the sine and cosine
    of the front (rear) steering angle."""
    dff_dvx, dff_dvy, dff_dr = front
    dfr_dvx, dfr_dvy, dfr_dr = rear
    a_k[0, 0] = (-sf * dff_dvx - sr * dfr_dvx - drag_k * abs(vx)) / m
    a_k[0, 4] = (-sf * dff_dvy - sr * dfr_dvy) / m + yaw_rate
    a_k[0, 5] = (-sf * dff_dr - sr * dfr_dr) / m + vy
    a_k[4, 0] = (cosf * dff_dvx + cosr * dfr_dvx) / m - yaw_rate
    a_k[4, 4] = (cosf * dff_dvy + cosr * dfr_dvy) / m
    a_k[4, 5] = (cosf * dff_dr + cosr * dfr_dr) / m - vx
    a_k[5, 0] = (lf * cosf * dff_dvx - lr * cosr * dfr_dvx) / jz
    a_k[5, 4] = (lf * cosf * dff_dvy - lr * cosr * dfr_dvy) / jz
    a_k[5, 5] = (lf * cosf * dff_dr - lr * cosr * dfr_dr) / jz


@step
def _steering_column(b_k, col, stiffness, lever, sin_steer, cos_steer, force, m, jz):
    """The rows of vx, vy and r by one axle's steering angle (column col of b_k); lever: lf
    front, -lr rear; force: the axle's tyre force."""
    b_k[0, col] = (-stiffness * sin_steer - force * cos_steer) / m
    turn = stiffness * cos_steer - force * sin_steer
    b_k[4, col] = turn / m
    b_k[5, col] = lever * turn / jz


@kernel
def _fill(z, u, sines, cosines, tangents, slip_directions, constants, four_wheel_steering, printed_heading,
          ts_s, a, b):
    """a (n, 6, 6), b (n, 6, nu): the continuous Jacobians, or I + Ts a, Ts b if ts_s > 0.

    Each entry is DynamicBicycle's expression, operation for operation (the tyre force
    F = -C (atan2(w, vx) - delta) and its partials through w = vy +- l r and vx).
    """
    m, cf, cr, lf, lr, jz = (constants[_MASS], constants[_CF], constants[_CR], constants[_LF], constants[_LR],
                             constants[_JZ])
    drag_k, wheelbase = constants[_DRAG_SLOPE], constants[_WHEELBASE]
    a[...] = 0.0
    b[...] = 0.0
    for k in range(z.shape[0]):
        vx, vy, yaw_rate = z[k, 0], z[k, 4], z[k, 5]
        sin_yaw, sf, sr = sines[0, k], sines[1, k], sines[2, k]
        cos_yaw, cosf, cosr = cosines[0, k], cosines[1, k], cosines[2, k]
        force_f = -cf * (slip_directions[0, k] - u[k, 1])
        force_r = -cr * (slip_directions[1, k] - (u[k, 2] if four_wheel_steering else 0.0))
        a_k, b_k = a[k], b[k]
        front = _force_partials(cf, lf, vx, vy + lf * yaw_rate)
        rear = _force_partials(cr, -lr, vx, vy - lr * yaw_rate)
        _tyre_rows(a_k, vx, vy, yaw_rate, front, rear, sf, sr, cosf, cosr, m, lf, lr, jz, drag_k)
        if printed_heading:
            a_k[1, 0] = (tangents[0, k] - tangents[1, k]) / wheelbase
            b_k[1, 1] = vx / (wheelbase * cosf ** 2)
        else:
            a_k[1, 5] = 1.0
        position_rows(a_k, vx, vy, sin_yaw, cos_yaw)
        b_k[0, 0] = 1.0
        _steering_column(b_k, 1, cf, lf, sf, cosf, force_f, m, jz)
        if four_wheel_steering:
            _steering_column(b_k, 2, cr, -lr, sr, cosr, force_r, m, jz)
            if printed_heading:
                b_k[1, 2] = -vx / (wheelbase * cosr ** 2)
        if ts_s > 0.0:
            # numpy's a * ts + I adds 0.0 off the diagonal too, which turns -0.0 into 0.0.
            for i in range(a_k.shape[0]):
                for j in range(a_k.shape[1]):
                    a_k[i, j] = a_k[i, j] * ts_s + (1.0 if i == j else 0.0)
                for j in range(b_k.shape[1]):
                    b_k[i, j] *= ts_s


@kernel
def _fill_derivatives(z, u, sines, cosines, tangents, slip_directions, constants, slope_n, bank_n,
                      four_wheel_steering, printed_heading, out):
    """out (n, 6): f(z, u) with the road's slope and bank forces, DynamicBicycle.derivatives'
    expressions operation for operation."""
    m, cf, cr, lf, lr, jz = (constants[_MASS], constants[_CF], constants[_CR], constants[_LF], constants[_LR],
                             constants[_JZ])
    wheelbase, drag_k, rolling_k = constants[_WHEELBASE], constants[_DRAG_FORCE], constants[_ROLLING_FORCE]
    for k in range(z.shape[0]):
        vx, vy, yaw_rate = z[k, 0], z[k, 4], z[k, 5]
        force_f = -cf * (slip_directions[0, k] - u[k, 1])
        force_r = -cr * (slip_directions[1, k] - (u[k, 2] if four_wheel_steering else 0.0))
        sin_yaw, sf, sr = sines[0, k], sines[1, k], sines[2, k]
        cos_yaw, cosf, cosr = cosines[0, k], cosines[1, k], cosines[2, k]
        sign = 1.0 if vx > 0.0 else (-1.0 if vx < 0.0 else (0.0 if vx == 0.0 else vx))   # np.sign
        resistance = drag_k * vx * abs(vx) + rolling_k * sign
        out[k, 0] = u[k, 0] + (-force_f * sf - force_r * sr - resistance - slope_n) / m + yaw_rate * vy
        if printed_heading:
            out[k, 1] = vx * (tangents[0, k] - tangents[1, k]) / wheelbase
        else:
            out[k, 1] = yaw_rate
        out[k, 2] = vx * cos_yaw - vy * sin_yaw
        out[k, 3] = vx * sin_yaw + vy * cos_yaw
        out[k, 4] = (force_f * cosf + force_r * cosr + bank_n) / m - yaw_rate * vx
        out[k, 5] = (lf * force_f * cosf - lr * force_r * cosr) / jz


def _transcendentals(z2: np.ndarray, u2: np.ndarray, *, constants: np.ndarray, four_wheel_steering: bool,
                     printed_heading: bool):
    """(min |vx|, sines, cosines, tangents, slip directions) of flat z (n, 6), u (n, nu): the
    numpy part of the derivatives and Jacobians."""
    work = np.empty((_ROWS, len(z2)))
    lowest_speed = _prepare(z2, u2, constants[_LF], constants[_LR], four_wheel_steering, work)
    angles = work[_ANGLES]
    sines, cosines = np.sin(angles), np.cos(angles)
    tangents = np.tan(angles[1:]) if printed_heading else sines
    return lowest_speed, sines, cosines, tangents, np.arctan2(work[_NUMERATORS], work[_VX])


def flat_points(z: np.ndarray, u: np.ndarray) -> tuple[tuple[int, ...], np.ndarray, np.ndarray]:
    """(batch, z (n, nz), u (n, nu)): z (..., nz) and u (..., nu) broadcast against each other
    over their batch dimensions and flattened, as the kernels take them."""
    batch = z.shape[:-1]
    if len(batch) == 1 and u.shape[:-1] == batch:   # the MPC's horizon: already flat (a reshape costs ~0.15 us)
        return batch, z, u
    if u.shape[:-1] != batch:
        batch = np.broadcast_shapes(batch, u.shape[:-1])
        z, u = np.broadcast_to(z, batch + z.shape[-1:]), np.broadcast_to(u, batch + u.shape[-1:])
    return batch, z.reshape(-1, z.shape[-1]), u.reshape(-1, u.shape[-1])


def dynamic_derivatives(z: np.ndarray, u: np.ndarray, *, constants: np.ndarray, four_wheel_steering: bool,
                        printed_heading: bool, slope_n: float, bank_n: float) -> np.ndarray:
    """f(z, u), shape of z and u broadcast (..., 6); slope_n, bank_n: the road's forces."""
    batch, z2, u2 = flat_points(z, u)
    _, sines, cosines, tangents, slip_directions = _transcendentals(
        z2, u2, constants=constants, four_wheel_steering=four_wheel_steering, printed_heading=printed_heading)
    out = np.empty((len(z2), 6))
    _fill_derivatives(z2, u2, sines, cosines, tangents, slip_directions, constants, float(slope_n), float(bank_n),
                      four_wheel_steering, printed_heading, out)
    return out.reshape(batch + (6,))


def dynamic_jacobians(z: np.ndarray, u: np.ndarray, *, constants: np.ndarray, four_wheel_steering: bool,
                      printed_heading: bool, ts_s: float | None = None,
                      substeps_of=None) -> tuple[np.ndarray, np.ndarray, bool]:
    """(A, B, discretised) at z (..., 6), u (..., nu); A (..., 6, 6), B (..., 6, nu).

    ts_s None: the continuous Jacobians. Otherwise the one-step Euler I + Ts A, Ts B, unless
    substeps_of(min |vx|, ts_s=ts_s) says more than one sub-step: then the continuous ones are returned
    and discretised is False (the caller sub-steps them).
    constants: CONSTANT_NAMES' values.
    """
    nu = u.shape[-1]
    batch, z2, u2 = flat_points(z, u)
    n = len(z2)
    lowest_speed, sines, cosines, tangents, slip_directions = _transcendentals(
        z2, u2, constants=constants, four_wheel_steering=four_wheel_steering, printed_heading=printed_heading)
    discretised = ts_s is not None and substeps_of(lowest_speed, ts_s=ts_s) == 1
    a, b = np.empty((n, 6, 6)), np.empty((n, 6, nu))
    _fill(z2, u2, sines, cosines, tangents, slip_directions, constants, four_wheel_steering, printed_heading,
          ts_s if discretised else 0.0, a, b)
    if len(batch) == 1:   # the MPC's horizon: already in shape (a reshape costs ~0.2 us)
        return a, b, discretised
    return a.reshape(batch + (6, 6)), b.reshape(batch + (6, nu)), discretised
