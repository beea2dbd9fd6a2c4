"""The filter's vehicle model: planar kinematics with side slip, driven by the IMU.

State s (10,): x, y [m], psi [rad] (world pose of the CoG), vx, vy [m/s] (body frame; vy free,
the side slip a no-slip kinematic bicycle would force to lr r), r [rad/s], the IMU biases
b_r [rad/s], b_ax, b_ay [m/s^2], and k_w, the wheels' common longitudinal slip (a driven tyre
turns faster than it rolls: ~0.5-1 % under 2 m/s^2 on the MuJoCo car's tyres), a random walk. No tyre model: the accelerometer drives the velocities
(v̇x = ax - b_ax + r vy, v̇y = ay - b_ay - r vx, the planar rigid-body kinematics), the yaw rate is a
random walk that the gyro and the heading observe. One step of dt: the velocities by Euler,
the pose at the interval's midpoint (heading psi + r dt/2, velocity half-way), which keeps the
position's discretisation error at O(dt^3) per step.

Measurements (each h(s) with its Jacobian H (m, 10)): GNSS position (x, y) at the CoG, GNSS
heading psi, GNSS velocity in the world frame, the gyro r + b_r, and each wheel's speed
(1 + k_w) times its rolling speed: the CoG velocity carried to the wheel centre and projected
on the wheel's heading (steering angle from the steering-angle sensor, taken as exact).
"""

from __future__ import annotations

import math

import numpy as np

X, Y, PSI, VX, VY, R, B_R, B_AX, B_AY, K_W = range(10)
STATE_SIZE = 10
OUTPUT = (X, Y, PSI, VX, VY, R)   # what the controllers get
STATE_NAMES = ("x_m", "y_m", "yaw_rad", "vx_mps", "vy_mps", "yaw_rate_radps",
               "yaw_rate_bias_radps", "ax_bias_mps2", "ay_bias_mps2", "wheel_slip")


def propagate_with_jacobians(s: np.ndarray, *, ax_mps2: float, ay_mps2: float,
                             dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of dt_s with the accelerometer's mean specific force over the step: the state
    propagated (10,), d propagate / d s (10, 10) and d propagate / d (ax, ay) (10, 2), which share
    the step's accelerations and midpoint (the filter needs all three every step)."""
    psi, vx, vy, r = s[PSI], s[VX], s[VY], s[R]
    ax = ax_mps2 - s[B_AX] + r * vy
    ay = ay_mps2 - s[B_AY] - r * vx
    psi_m = psi + 0.5 * dt_s * r
    vx_m, vy_m = vx + 0.5 * dt_s * ax, vy + 0.5 * dt_s * ay
    c, sn = math.cos(psi_m), math.sin(psi_m)
    out = s.copy()
    out[X] += dt_s * (vx_m * c - vy_m * sn)
    out[Y] += dt_s * (vx_m * sn + vy_m * c)
    out[PSI] = psi + dt_s * r
    out[VX] = vx + dt_s * ax
    out[VY] = vy + dt_s * ay

    n = STATE_SIZE
    # Rows of d(ax)/ds and d(ay)/ds (the accelerations of the step).
    d_ax = np.zeros(n)
    d_ax[R], d_ax[VY], d_ax[B_AX] = vy, r, -1.0
    d_ay = np.zeros(n)
    d_ay[R], d_ay[VX], d_ay[B_AY] = -vx, -r, -1.0
    d_vx_m = 0.5 * dt_s * d_ax
    d_vx_m[VX] += 1.0
    d_vy_m = 0.5 * dt_s * d_ay
    d_vy_m[VY] += 1.0
    d_psi_m = np.zeros(n)
    d_psi_m[PSI], d_psi_m[R] = 1.0, 0.5 * dt_s
    jac = np.eye(n)
    jac[X] += dt_s * (c * d_vx_m - sn * d_vy_m - (vx_m * sn + vy_m * c) * d_psi_m)
    jac[Y] += dt_s * (sn * d_vx_m + c * d_vy_m + (vx_m * c - vy_m * sn) * d_psi_m)
    jac[PSI, R] += dt_s
    jac[VX] += dt_s * d_ax
    jac[VY] += dt_s * d_ay

    # How the accelerometer's noise enters.
    half = 0.5 * dt_s * dt_s
    input_jac = np.zeros((n, 2))
    input_jac[X] = half * c, -half * sn
    input_jac[Y] = half * sn, half * c
    input_jac[VX, 0] = dt_s
    input_jac[VY, 1] = dt_s
    return out, jac, input_jac


def propagate(s: np.ndarray, *, ax_mps2: float, ay_mps2: float, dt_s: float) -> np.ndarray:
    """s (10,) one step of dt_s on, with the accelerometer's mean specific force over the step."""
    return propagate_with_jacobians(s, ax_mps2=ax_mps2, ay_mps2=ay_mps2, dt_s=dt_s)[0]


def propagate_jacobian(s: np.ndarray, *, ax_mps2: float, ay_mps2: float, dt_s: float) -> np.ndarray:
    """d propagate / d s, (10, 10)."""
    return propagate_with_jacobians(s, ax_mps2=ax_mps2, ay_mps2=ay_mps2, dt_s=dt_s)[1]


def input_jacobian(s: np.ndarray, *, dt_s: float) -> np.ndarray:
    """d propagate / d (ax, ay) of the accelerometer, (10, 2): how its noise enters (the same
    for any specific force)."""
    return propagate_with_jacobians(s, ax_mps2=0.0, ay_mps2=0.0, dt_s=dt_s)[2]


def position(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h = np.zeros((2, STATE_SIZE))
    h[0, X] = h[1, Y] = 1.0
    return s[[X, Y]].copy(), h


def heading(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h = np.zeros((1, STATE_SIZE))
    h[0, PSI] = 1.0
    return s[[PSI]].copy(), h


def world_velocity(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    psi, vx, vy = s[PSI], s[VX], s[VY]
    c, sn = math.cos(psi), math.sin(psi)
    value = np.array([vx * c - vy * sn, vx * sn + vy * c])
    h = np.zeros((2, STATE_SIZE))
    h[0, PSI], h[0, VX], h[0, VY] = -value[1], c, -sn
    h[1, PSI], h[1, VX], h[1, VY] = value[0], sn, c
    return value, h


def gyro(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h = np.zeros((1, STATE_SIZE))
    h[0, R] = h[0, B_R] = 1.0
    return np.array([s[R] + s[B_R]]), h


def wheel_speed(s: np.ndarray, *, x_m: float, y_m: float, steer_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Speed of a wheel at (x_m, y_m) from the CoG (body frame) steered by steer_rad: its rolling
    speed times 1 + k_w."""
    vx, vy, r = s[VX], s[VY], s[R]
    c, sn = math.cos(steer_rad), math.sin(steer_rad)
    rolling = c * (vx - r * y_m) + sn * (vy + r * x_m)
    scale = 1.0 + s[K_W]
    h = np.zeros((1, STATE_SIZE))
    h[0, VX], h[0, VY], h[0, R] = scale * c, scale * sn, scale * (-c * y_m + sn * x_m)
    h[0, K_W] = rolling
    return np.array([scale * rolling]), h


def wheel_positions_m(*, lf_m: float, lr_m: float, track_width_m: float) -> tuple[tuple[float, float], ...]:
    """Wheel centres from the CoG in the body frame, order FL, FR, RL, RR."""
    half = 0.5 * track_width_m
    return ((lf_m, half), (lf_m, -half), (-lr_m, half), (-lr_m, -half))
