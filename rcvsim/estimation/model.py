"""The filter's vehicle model: planar kinematics with side slip, driven by the IMU.

State s (10,): x, y [m], psi [rad] (world pose of the CoG), vx, vy [m/s] (body frame; vy free, the
side slip a no-slip kinematic bicycle would force to lr r), r [rad/s], the IMU biases b_r [rad/s],
b_ax, b_ay [m/s^2], and k_w, the wheels' common longitudinal slip (a driven tyre turns faster than
it rolls: ~0.5-1 % under 2 m/s^2 on the MuJoCo car's tyres), a random walk. No tyre model: the
accelerometer drives the velocities (v̇x = ax - b_ax + r vy, v̇y = ay - b_ay - r vx, the planar
rigid-body kinematics), the yaw rate is a random walk that the gyro and the heading observe. One
step of dt: the velocities by Euler, the pose at the interval's midpoint (heading psi + r dt/2,
velocity half-way), which keeps the position's discretisation error at O(dt^3) per step.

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


def propagate_with_jacobians(s: np.ndarray, *, ax_mps2: float, ay_mps2: float, dt_s: float,
                             horizontal: tuple[float, float] = (1.0, 1.0),
                             gyro_end_radps: float | None = None,
                             midpoint: bool = True,
                             lead_s: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of dt_s with the accelerometer's mean specific force over the step (gravity
    removed): the state propagated (10,), d propagate / d s (10, 10) and d propagate / d (ax, ay,
    gyro) (10, 3), which share the step's accelerations and midpoint (the filter needs all three
    every step). horizontal: (cos grade, cos bank): vx and vy run along the road's slope, x and y
    are horizontal (a GNSS fix's), so the pose moves by vx cos(grade) and vy cos(bank).

    The yaw rate over the step: with gyro_end_radps (the gyro's reading at the step's end) the
    mean of the state's r and the bias-corrected reading, as a strapdown integrator turns by the
    rates it measured over the interval; without it r (the step's start: the rotation the step
    ends with is then missing, O(r_dot dt^2) per step in psi and in the r x v terms).

    midpoint False: the pose by forward Euler from the step's start (heading, velocity and yaw
    rate of the start), as a discrete plant that moves that way (the bicycle: one Euler step a
    control period) does; the velocities' r x v terms still take the step's mean yaw rate.

    lead_s: how far the plant's pose runs ahead of the rates' trapezoid. A plant integrated by
    semi-implicit Euler sub-steps of h (MuJoCo: each sub-step moves the pose with its end
    velocity) moves by the trapezoid plus h/2 times the step's change of the world velocity and
    of the yaw rate (the sum over the sub-steps, exactly); the pose gets lead_s times those
    changes (integrator_lead)."""
    cx, cy = horizontal
    psi, vx, vy = s[PSI], s[VX], s[VY]
    if gyro_end_radps is None:
        rm, w_r, w_b, w_g = s[R], 1.0, 0.0, 0.0
    else:
        rm, w_r, w_b, w_g = 0.5 * (s[R] + gyro_end_radps - s[B_R]), 0.5, -0.5, 0.5
    ax = ax_mps2 - s[B_AX] + rm * vy
    ay = ay_mps2 - s[B_AY] - rm * vx
    h = 0.5 if midpoint else 0.0
    psi_m = psi + h * dt_s * rm
    vx_m, vy_m = vx + h * dt_s * ax, vy + h * dt_s * ay
    c, sn = math.cos(psi_m), math.sin(psi_m)
    # The horizontal velocity's body components; cx = cy = 1 (a flat road) leaves every number as
    # it was without them.
    hx_m, hy_m = cx * vx_m, cy * vy_m
    out = s.copy()
    out[X] += dt_s * (hx_m * c - hy_m * sn)
    out[Y] += dt_s * (hx_m * sn + hy_m * c)
    out[PSI] = psi + dt_s * (rm if midpoint else s[R])
    out[VX] = vx + dt_s * ax
    out[VY] = vy + dt_s * ay

    # Derivatives over the state and, in the last entry, over the step's yaw rate rm.
    n = STATE_SIZE
    m = n + 1
    d_ax = np.zeros(m)
    d_ax[n], d_ax[VY], d_ax[B_AX] = vy, rm, -1.0
    d_ay = np.zeros(m)
    d_ay[n], d_ay[VX], d_ay[B_AY] = -vx, -rm, -1.0
    d_vx_m = h * dt_s * d_ax
    d_vx_m[VX] += 1.0
    d_vy_m = h * dt_s * d_ay
    d_vy_m[VY] += 1.0
    d_psi_m = np.zeros(m)
    d_psi_m[PSI], d_psi_m[n] = 1.0, h * dt_s
    ext = np.eye(n, m)
    ext[X] += dt_s * (cx * c * d_vx_m - cy * sn * d_vy_m - (hx_m * sn + hy_m * c) * d_psi_m)
    ext[Y] += dt_s * (cx * sn * d_vx_m + cy * c * d_vy_m + (hx_m * c - hy_m * sn) * d_psi_m)
    if midpoint:
        ext[PSI, n] += dt_s
    ext[VX] += dt_s * d_ax
    ext[VY] += dt_s * d_ay
    lead_in = np.zeros((n, 2))
    if lead_s:
        lead_in = integrator_lead(out, ext, s0=s, d_ax=d_ax, d_ay=d_ay, dt_s=dt_s, rm=rm, horizontal=horizontal,
                                  gyro=gyro_end_radps is not None, lead_s=lead_s)
    jac = ext[:, :n].copy()
    jac[:, R] += w_r * ext[:, n]
    jac[:, B_R] += w_b * ext[:, n]
    if not midpoint:
        jac[PSI, R] += dt_s

    # How the accelerometer's and the gyro's noise enter.
    half = h * dt_s * dt_s
    input_jac = np.zeros((n, 3))
    input_jac[X, :2] = half * cx * c, -half * cy * sn
    input_jac[Y, :2] = half * cx * sn, half * cy * c
    input_jac[VX, 0] = dt_s
    input_jac[VY, 1] = dt_s
    input_jac[:, :2] += lead_in
    input_jac[:, 2] = w_g * ext[:, n]
    return out, jac, input_jac


def integrator_lead(out: np.ndarray, ext: np.ndarray, *, s0: np.ndarray, d_ax: np.ndarray, d_ay: np.ndarray,
                    dt_s: float, rm: float, horizontal: tuple[float, float], gyro: bool,
                    lead_s: float) -> np.ndarray:
    """Adds to out (in place) lead_s times the step's change of the horizontal world velocity
    (to x, y) and of the yaw rate (to psi: the bias-corrected gyro at the end less the state's r
    at the start, 2 (rm - r); nothing without the gyro), and its derivatives to ext (the rows of
    propagate_with_jacobians, over the state and the step's yaw rate rm); returns the x, y rows'
    derivatives over the accelerometer input (ax, ay), (10, 2). The end velocity and heading are
    the step's: v + dt a, psi + dt rm."""
    n = STATE_SIZE
    cx, cy = horizontal
    psi, vx, vy = s0[PSI], s0[VX], s0[VY]
    psi_e, vx_e, vy_e = psi + dt_s * rm, out[VX], out[VY]
    c0, sn0, ce, se = math.cos(psi), math.sin(psi), math.cos(psi_e), math.sin(psi_e)
    w0 = (cx * vx * c0 - cy * vy * sn0, cx * vx * sn0 + cy * vy * c0)
    we = (cx * vx_e * ce - cy * vy_e * se, cx * vx_e * se + cy * vy_e * ce)
    out[X] += lead_s * (we[0] - w0[0])
    out[Y] += lead_s * (we[1] - w0[1])
    d_vx_e, d_vy_e = dt_s * d_ax, dt_s * d_ay
    d_vx_e[VX] += 1.0
    d_vy_e[VY] += 1.0
    d_psi_e = np.zeros(n + 1)
    d_psi_e[PSI], d_psi_e[n] = 1.0, dt_s
    ext[X] += lead_s * (cx * ce * d_vx_e - cy * se * d_vy_e - we[1] * d_psi_e)
    ext[Y] += lead_s * (cx * se * d_vx_e + cy * ce * d_vy_e + we[0] * d_psi_e)
    ext[X, [VX, VY, PSI]] -= lead_s * np.array([cx * c0, -cy * sn0, -w0[1]])
    ext[Y, [VX, VY, PSI]] -= lead_s * np.array([cx * sn0, cy * c0, w0[0]])
    if gyro:
        out[PSI] += 2.0 * lead_s * (rm - s0[R])
        ext[PSI, n] += 2.0 * lead_s
        ext[PSI, R] -= 2.0 * lead_s
    lead_in = np.zeros((n, 2))
    lead_in[X] = lead_s * dt_s * np.array([cx * ce, -cy * se])
    lead_in[Y] = lead_s * dt_s * np.array([cx * se, cy * ce])
    return lead_in


def propagate(s: np.ndarray, *, ax_mps2: float, ay_mps2: float, dt_s: float,
              horizontal: tuple[float, float] = (1.0, 1.0), gyro_end_radps: float | None = None,
              midpoint: bool = True, lead_s: float = 0.0) -> np.ndarray:
    """s (10,) one step of dt_s on, with the accelerometer's mean specific force over the step
    (horizontal, gyro_end_radps, midpoint, lead_s: as propagate_with_jacobians)."""
    return propagate_with_jacobians(s, ax_mps2=ax_mps2, ay_mps2=ay_mps2, dt_s=dt_s, horizontal=horizontal,
                                    gyro_end_radps=gyro_end_radps, midpoint=midpoint, lead_s=lead_s)[0]


def propagate_jacobian(s: np.ndarray, *, ax_mps2: float, ay_mps2: float, dt_s: float,
                       horizontal: tuple[float, float] = (1.0, 1.0), gyro_end_radps: float | None = None,
                       midpoint: bool = True, lead_s: float = 0.0) -> np.ndarray:
    """d propagate / d s, (10, 10)."""
    return propagate_with_jacobians(s, ax_mps2=ax_mps2, ay_mps2=ay_mps2, dt_s=dt_s, horizontal=horizontal,
                                    gyro_end_radps=gyro_end_radps, midpoint=midpoint, lead_s=lead_s)[1]


def input_jacobian(s: np.ndarray, *, dt_s: float) -> np.ndarray:
    """d propagate / d (ax, ay) of the accelerometer, (10, 2): how its noise enters (the same
    for any specific force)."""
    return propagate_with_jacobians(s, ax_mps2=0.0, ay_mps2=0.0, dt_s=dt_s)[2][:, :2]


def position(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h = np.zeros((2, STATE_SIZE))
    h[0, X] = h[1, Y] = 1.0
    return s[[X, Y]].copy(), h


def heading(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h = np.zeros((1, STATE_SIZE))
    h[0, PSI] = 1.0
    return s[[PSI]].copy(), h


def world_velocity(s: np.ndarray, *, horizontal: tuple[float, float] = (1.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """The GNSS Doppler velocity: horizontal, world frame; horizontal as in propagate."""
    cx, cy = horizontal
    psi, vx, vy = s[PSI], cx * s[VX], cy * s[VY]
    c, sn = math.cos(psi), math.sin(psi)
    value = np.array([vx * c - vy * sn, vx * sn + vy * c])
    h = np.zeros((2, STATE_SIZE))
    h[0, PSI], h[0, VX], h[0, VY] = -value[1], cx * c, -cy * sn
    h[1, PSI], h[1, VX], h[1, VY] = value[0], cx * sn, cy * c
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
