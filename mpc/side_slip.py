"""The side slip of a cornering car in the dynamic MPCs' references (MpcConfig.reference_side_slip).

The reference generator (mpc.reference) asks the dynamic models for vy = 0 and a heading along
the path's tangent. A car that follows a curve with its CoG on the path cannot do both: its CoG
moves at a side-slip angle beta to its heading, so on the path its heading is the tangent less
beta. Asked for both, the MPC splits the difference and holds the car inside the curve: on an
R 10 m hairpin at 5 m/s the MuJoCo car's beta is 0.078 rad, its heading error -0.087 rad and
dynamic-2ws held it 0.30 m inside the path through the whole arc.

"steady" asks for the linear bicycle's steady state on each row's curvature kappa instead (eq
4.2 with vy' = r' = 0, the same model the MPC predicts with, nothing fitted): the rear axle's
force m vx r lf / L comes from its slip angle delta_r - (vy - lr r) / vx = m vx r lf / (Cr L),
so with r = vx kappa

    beta = vy / vx = lr kappa + delta_r - m lf vx^2 kappa / (Cr L),

and the references become vy = vx beta, heading = tangent - beta (a kinematic lag model's
references take the heading only; its point moves at the same slip of its own yaw rate,
mpc.kinematic_lag.LaggedKinematicBicycle.side_slip). It is largest in tight
corners at low speed (lr kappa: 0.09 rad on R 10 m at rest) and changes sign above
sqrt(lr Cr L / (m lf)) (11.7 m/s for the RCV). Above that the tyre term, which grows as vx^2,
dominates (3.2 m x kappa at 25 m/s): there it cost more than it gave on the highways, so the
default tunings fade it out with speed (MpcConfig.reference_side_slip_fade_mps,
assets/rcv/tuning.yaml).
"""

from __future__ import annotations

import numpy as np

from mpc.params import VehicleParams

REFERENCE_SIDE_SLIPS = ("none", "steady")


def steady_side_slip_rad(*, params: VehicleParams, mass_kg: float, vx_mps: np.ndarray, curvature_1pm: np.ndarray,
                         rear_steer_rad: np.ndarray | float = 0.0) -> np.ndarray:
    """beta (any shape, like vx_mps) of the module docstring; rear_steer_rad the rear axle's
    steering (0 for 2WS)."""
    p = params
    understeer_term = mass_kg * p.lf_m / (p.cornering_stiffness_rear_npr * p.wheelbase_m)
    vx = np.asarray(vx_mps, dtype=float)
    return (p.lr_m - understeer_term * vx * vx) * np.asarray(curvature_1pm, dtype=float) + rear_steer_rad


def with_side_slip(states: np.ndarray, inputs: np.ndarray, *, params: VehicleParams, mass_kg: float,
                   dynamic: bool, share: np.ndarray | float = 1.0) -> np.ndarray:
    """References (hp + 1, nz) with the steady side slip (module docstring): the heading less
    beta, and for a dynamic model (states [vx, psi, X, Y, vy, r, ...]) vy = vx beta. Each row's
    kappa = (tan delta_f - tan delta_r) / L and delta_r come from the reference inputs (hp, nu;
    the last row takes the last input's; delta_r = 0 for 2WS). share (0-1, one for all rows or
    (hp + 1,)) scales beta (the fade with speed, MpcConfig.reference_side_slip_fade_mps)."""
    steer = np.vstack([inputs[:, 1:], inputs[-1:, 1:]])
    rear = steer[:, 1] if steer.shape[1] > 1 else np.zeros(len(steer))
    curvature = (np.tan(steer[:, 0]) - np.tan(rear)) / params.wheelbase_m
    vx = states[:, 0]
    beta = steady_side_slip_rad(params=params, mass_kg=mass_kg, vx_mps=vx, curvature_1pm=curvature,
                                rear_steer_rad=rear) * share
    out = np.array(states, dtype=float)
    out[:, 1] -= beta
    if dynamic:
        out[:, 4] = vx * beta
    return out


__all__ = ["REFERENCE_SIDE_SLIPS", "steady_side_slip_rad", "with_side_slip"]
