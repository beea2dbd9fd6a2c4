"""The reference's residual under the prediction model, in the QP's error model
(MpcConfig.reference_residual).

The QP (mpc.condensed) predicts the error z~ = z - z_r by z~(i+1) = A_i z~(i) + B_i u~(i), the
model's Jacobians at the reference rows: the thesis's error model, which takes the reference for
a trajectory of the model. It is not one. Its rows are the path's points with, on each row's
curvature, the heading and side slip (mpc.side_slip), yaw rate and steering of a steady turn,
and the lag states of steady steering (mpc.lag_model); where the curvature changes, at a corner's
entry and exit, the model cannot take them at once (its side slip and yaw rate build up over the
yaw inertia and the lags), and even in a steady turn the kinematic steering reference is not the
dynamic model's. The model stepped from row i under reference input i ends at f(z_r(i), u_r(i)),
not at z_r(i + 1), and the error model leaves the residual d_i = f(z_r(i), u_r(i)) - z_r(i + 1)
out: the QP predicts that the reference's inputs keep the car on the reference, whatever its
model says. A more accurate model then buys little: on the MuJoCo car the identified model with
the lag model predicts the horizon 85 % better than the thesis's (model error), but the plans
only 12 % better, and on the check track hairpin-r10-s24 at 10 m/s dynamic-2ws cut the hairpin's
entry by 0.076 m against the thesis model's 0.063 m (docs/identified_gap.md).

"across_path" adds the residual, z~(i+1) = A_i z~(i) + B_i u~(i) + d_i, so that the QP predicts
with its model (to first order about the reference), except along the path: the rows are
spaced at the measured speed (mpc.reference, "interpolated") while their speed column holds the
speed profile's, so along the path the reference is not meant to be a trajectory (it starts
again at the car's projection every period, and the speed is the speed weight's to track).
Charged with that residual too, the MPC held the car at its current speed (hairpin-r10-s24,
dynamic-2ws with the identified model: mean speed 5.6 against 7.0 m/s). So the residual's speed
and its position along the row's chord (from row i to row i + 1) are left out; its position
across the chord, heading, lateral speed, yaw rate and lag states are kept. For the same reason
the model is stepped at the speed the rows are laid out at (their chord's part along the row's
heading, over Ts: a forward-Euler step's vx exactly), not at their speed column: in a start
from rest that is the profile's top speed, at which the model's side slip and yaw respond as
at speed, and the excess of its step along the path leaked across it wherever a row's heading
is not quite its chord's (on the tuning tracks mixed-r12-s3 and chicane-r12-s2 at 10 m/s,
MuJoCo, dynamic-2ws: max ε at the start 0.051 -> 0.047 and 0.0545 -> 0.0528 m, the other rows
as they were).

With the residual the free response (no input error) is Phi z~(0) + D, D_i = A_i D_(i-1) +
d_i (free_response); mpc.condensed.QpBuilder takes D as `drift`.
"""

from __future__ import annotations

import numpy as np

# MpcConfig.reference_residual's choices: "none" the thesis's error model.
REFERENCE_RESIDUALS = ("none", "across_path")
# A chord shorter than this (a reference at rest) has no direction: the row's heading serves.
_CHORD_SHORTEST_M = 1e-9


def across_path_residual(model, states: np.ndarray, inputs: np.ndarray, *, ts_s: float) -> np.ndarray:
    """d (hp, nz) of the module docstring for the reference rows `states` (hp + 1, nz) and inputs
    (hp, nu): the model's step from each row, at its chord's speed, under its input less the
    next row, without the speed and the position along the chord. The step is the model's own
    (sub-steps included), without the road's feel, as the MPC linearises."""
    names = model.state_names
    ix, iy, ipsi, ivx = (names.index(n) for n in ("x_m", "y_m", "yaw_rad", "vx_mps"))
    chord = states[1:, [ix, iy]] - states[:-1, [ix, iy]]
    length = np.hypot(chord[:, 0], chord[:, 1])
    rows = states[:-1].copy()
    rows[:, ivx] = (chord[:, 0] * np.cos(states[:-1, ipsi]) + chord[:, 1] * np.sin(states[:-1, ipsi])) / ts_s
    residual = model.step(rows, inputs, ts_s=ts_s) - states[1:]
    at_rest = length < _CHORD_SHORTEST_M
    heading = states[1:, ipsi]
    along_x = np.where(at_rest, np.cos(heading), chord[:, 0] / np.where(at_rest, 1.0, length))
    along_y = np.where(at_rest, np.sin(heading), chord[:, 1] / np.where(at_rest, 1.0, length))
    along = residual[:, ix] * along_x + residual[:, iy] * along_y
    residual[:, ix] -= along * along_x
    residual[:, iy] -= along * along_y
    residual[:, ivx] = 0.0
    return residual


def free_response(a: np.ndarray, residual: np.ndarray) -> np.ndarray:
    """D (hp, nz): the error model's states after each stage from z~(0) = 0 with no input error,
    D_i = A_i D_(i-1) + d_i (a (hp, nz, nz), residual d (hp, nz))."""
    out = np.empty_like(residual, dtype=float)
    state = np.zeros(residual.shape[1])
    for i in range(residual.shape[0]):
        state = a[i] @ state + residual[i]
        out[i] = state
    return out


__all__ = ["REFERENCE_RESIDUALS", "across_path_residual", "free_response"]
