"""The linear bicycle's lateral motion over one step, for the kinematic lag model's side slip.

Eq 4.2 at small angles in the states x = (vy, r) (CoG lateral speed, yaw rate) at a speed vx:

    m (vy' + vx r) = Ff + Fr,   Jz r' = lf Ff - lr Fr,
    Ff = Cf (tan df - (vy + lf r) / vx),   Fr = Cr (tan dr - (vy - lr r) / vx),

i.e. x' = A x + B u with u = (tan df, tan dr) (tan: its steady state is the kinematic bicycle's
at low speed, vy = vx (lr tan df + lf tan dr) / L, r = vx (tan df - tan dr) / L). In reverse
the same motion mirrored: |vx| in A and sign(vx) u, so the steady yaw rate is G(vx) (tan df -
tan dr) / L with the signed G of mpc.kinematic_lag.steady_yaw_gain.

One step of Ts is backward Euler, x+ = x + Ts (A x+ + B u): stable and monotone at any speed
(its modes' time constants, ~m |vx| / (Cf + Cr), fall below the step at low speed, where forward
Euler diverges, rcvsim.plants.bicycle), and there x+ is the quasi-steady state -A^-1 B u, the
kinematic bicycle's; at vx = 0 it is 0. Multiplied through by |vx| it is written without 1/vx:
(|vx| I - Ts Â) x+ = |vx| (x + Ts B u), Â = |vx| A.
"""

from __future__ import annotations

import numpy as np

from mpc.params import VehicleParams


def _scaled_state_matrix(params: VehicleParams, speed: np.ndarray):
    """(Â, dÂ/d|vx|), each (..., 2, 2): Â = |vx| A, whose only speed is the centripetal -vx^2."""
    p = params
    cf, cr, lf, lr = p.cornering_stiffness_front_npr, p.cornering_stiffness_rear_npr, p.lf_m, p.lr_m
    m, jz = p.mass_kg, p.yaw_inertia_kgm2
    a = np.empty(speed.shape + (2, 2))
    a[..., 0, 0] = -(cf + cr) / m
    a[..., 0, 1] = -(cf * lf - cr * lr) / m - speed * speed
    a[..., 1, 0] = -(cf * lf - cr * lr) / jz
    a[..., 1, 1] = -(cf * lf ** 2 + cr * lr ** 2) / jz
    d_a = np.zeros_like(a)
    d_a[..., 0, 1] = -2.0 * speed
    return a, d_a


def input_matrix(params: VehicleParams) -> np.ndarray:
    """B (2, 2): (vy', r') per unit (tan df, tan dr)."""
    p = params
    return np.array([[p.cornering_stiffness_front_npr / p.mass_kg, p.cornering_stiffness_rear_npr / p.mass_kg],
                     [p.cornering_stiffness_front_npr * p.lf_m / p.yaw_inertia_kgm2,
                      -p.cornering_stiffness_rear_npr * p.lr_m / p.yaw_inertia_kgm2]])


def _solve(d: np.ndarray, y: np.ndarray) -> np.ndarray:
    """d^-1 y for batches of 2 x 2 d (..., 2, 2) and y (..., 2, k), by the adjugate."""
    det = d[..., 0, 0] * d[..., 1, 1] - d[..., 0, 1] * d[..., 1, 0]
    out = np.empty(np.broadcast_shapes(d.shape[:-2], y.shape[:-2]) + y.shape[-2:])
    out[..., 0, :] = (d[..., 1, 1, None] * y[..., 0, :] - d[..., 0, 1, None] * y[..., 1, :]) / det[..., None]
    out[..., 1, :] = (d[..., 0, 0, None] * y[..., 1, :] - d[..., 1, 0, None] * y[..., 0, :]) / det[..., None]
    return out


def implicit_lateral_step(params: VehicleParams, *, vx: np.ndarray, x: np.ndarray, steer_tan: np.ndarray,
                          ts_s: float):
    """(x+, dx+/dvx, dx+/dx, dx+/du): one backward-Euler step (module docstring) of x (..., 2)
    = (vy, r) under u = steer_tan (..., 2) = (tan df, tan dr) held over it, at vx (...).
    Shapes (..., 2), (..., 2), (..., 2, 2), (..., 2, 2). The derivative by vx is that of the
    signed speed away from 0 (|vx| has a kink there)."""
    vx = np.asarray(vx, dtype=float)
    speed, sign = np.abs(vx), np.sign(vx)
    a_hat, d_a_hat = _scaled_state_matrix(params, speed)
    b = input_matrix(params)
    eye = np.eye(2)
    d = speed[..., None, None] * eye - ts_s * a_hat
    bu = np.einsum("ij,...j->...i", b, steer_tan) * sign[..., None]
    y = speed[..., None] * (x + ts_s * bu)
    x_next = _solve(d, y[..., None])[..., 0]
    # d/d|vx| of d^-1 y: d^-1 (dy - dd x+), dd = I - Ts dÂ, dy = x + Ts B u.
    d_d = eye - ts_s * d_a_hat
    rhs = (x + ts_s * bu) - np.einsum("...ij,...j->...i", d_d, x_next)
    d_x_next_dvx = _solve(d, rhs[..., None])[..., 0] * sign[..., None]
    d_x = _solve(d, speed[..., None, None] * np.broadcast_to(eye, d.shape))
    d_u = _solve(d, (ts_s * speed * sign)[..., None, None] * np.broadcast_to(b, d.shape))
    return x_next, d_x_next_dvx, d_x, d_u


__all__ = ["implicit_lateral_step", "input_matrix"]
