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
references take the heading only; its point moves at the same slip of its own yaw rate, reached
through the rear tyre's build-up, mpc.kinematic_lag.LaggedKinematicBicycle.side_slip, which
MpcConfig.prediction_side_slip asks
for without the references' change). It is largest in tight
corners at low speed (lr kappa: 0.09 rad on R 10 m at rest) and changes sign above
sqrt(lr Cr L / (m lf)) (11.7 m/s for the RCV). Above that the tyre term, which grows as vx^2,
dominates (3.2 m x kappa at 25 m/s): there it cost more than it gave on the highways, so the
default tunings fade it out with speed (MpcConfig.reference_side_slip_fade_mps,
assets/rcv/tuning.yaml).
"""

from __future__ import annotations

import numpy as np

from mpc.compiled import kernel
from mpc.params import VehicleParams

REFERENCE_SIDE_SLIPS = ("none", "steady")
# MpcConfig.prediction_side_slip's choices: the same two, for the kinematic lag model's point.
PREDICTION_SIDE_SLIPS = REFERENCE_SIDE_SLIPS


def understeer_term(params: VehicleParams, mass_kg: float) -> float:
    """m lf / (Cr L), the factor of vx^2 kappa in beta (and of vx r in the rear axle's slip,
    mpc.kinematic_lag.LaggedKinematicBicycle.lateral_speed_coefficients)."""
    return mass_kg * params.lf_m / (params.cornering_stiffness_rear_npr * params.wheelbase_m)


def steady_side_slip_rad(*, params: VehicleParams, mass_kg: float, vx_mps: np.ndarray, curvature_1pm: np.ndarray,
                         rear_steer_rad: np.ndarray | float = 0.0) -> np.ndarray:
    """beta (any shape, like vx_mps) of the module docstring; rear_steer_rad the rear axle's
    steering (0 for 2WS)."""
    term = understeer_term(params, mass_kg)
    vx = np.asarray(vx_mps, dtype=float)
    return (params.lr_m - term * vx * vx) * np.asarray(curvature_1pm, dtype=float) + rear_steer_rad


def with_side_slip(states: np.ndarray, inputs: np.ndarray, *, params: VehicleParams, mass_kg: float,
                   dynamic: bool, fade_mps: tuple[float, float] | None = None,
                   speed_column: int = 0) -> np.ndarray | None:
    """References (hp + 1, nz) with the steady side slip (module docstring), a new array: the
    heading less beta, and for a dynamic model (states [vx, psi, X, Y, vy, r, ...]) vy = vx beta.
    Each row's kappa = (tan delta_f - tan delta_r) / L and delta_r come from the reference inputs
    (hp, nu; the last row takes the last input's; delta_r = 0 for 2WS). fade_mps (full, none):
    each row's beta in full up to its |states[:, speed_column]| = full, scaled linearly to none
    by none (MpcConfig.reference_side_slip_fade_mps; the row's own speed, at which its beta is
    evaluated, not the measured one: in a start from rest the reference already asks the top
    speed, where beta's tyre term is large); None: in full. None is returned where no
    row takes any (the references stand). tan is numpy's, the rest one compiled call
    (mpc.compiled: ~15 small numpy calls, ~15 us a step, before)."""
    full_mps, none_mps = (0.0, 0.0) if fade_mps is None else fade_mps
    out = np.empty_like(states, dtype=float)
    taken = _with_side_slip(np.asarray(states, dtype=float), inputs, np.tan(inputs[:, 1:]), params.lr_m,
                            understeer_term(params, mass_kg), params.wheelbase_m, fade_mps is not None,
                            float(full_mps), float(none_mps), speed_column, dynamic, out)
    return out if taken else None


@kernel
def _with_side_slip(states, inputs, tangents, lr_m, understeer_term, wheelbase_m, faded, full_mps, none_mps,
                    speed_column, dynamic, out):
    """with_side_slip's rows into out, each in the order of its numpy expression (the share
    np.clip's, NaN kept); whether any row's share is > 0."""
    last = inputs.shape[0] - 1
    four_wheel_steering = tangents.shape[1] > 1
    taken = False
    for k in range(states.shape[0]):
        i = k if k < last else last
        rear = inputs[i, 2] if four_wheel_steering else 0.0
        tangent_rear = tangents[i, 1] if four_wheel_steering else 0.0
        curvature = (tangents[i, 0] - tangent_rear) / wheelbase_m
        vx = states[k, 0]
        share = 1.0
        if faded:
            share = (none_mps - abs(states[k, speed_column])) / (none_mps - full_mps)
            if share < 0.0:
                share = 0.0
            elif share > 1.0:
                share = 1.0
        taken = taken or share > 0.0
        beta = ((lr_m - understeer_term * vx * vx) * curvature + rear) * share
        for j in range(states.shape[1]):
            out[k, j] = states[k, j]
        out[k, 1] = states[k, 1] - beta
        if dynamic:
            out[k, 4] = vx * beta
    return taken


__all__ = ["PREDICTION_SIDE_SLIPS", "REFERENCE_SIDE_SLIPS", "steady_side_slip_rad", "understeer_term",
           "with_side_slip"]
