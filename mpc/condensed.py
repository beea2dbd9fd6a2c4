"""The condensed QP of thesis §2.3 (eq 2.11-2.22) for an LTV error model.

Decision variables are the input errors U = [u~(0), ..., u~(Hc-1)] (u~ = u - u_r). The error
model z~(i+1) = A_i z~(i) + B_i u~(min(i, Hc-1)) is condensed to Z = Phi z~(0) + Gamma U,
i.e. after the control horizon the input error is held at its last value. The cost

    sum_{i=1}^{Hp-1} z~(i)' Q z~(i) + z~(Hp)' P z~(Hp) + sum_{j=0}^{Hc-1} u~(j)' R u~(j)

becomes 1/2 U' H U + f' U with H = 2 (Gamma' Qbar Gamma + Rbar), f = 2 Gamma' Qbar Phi z~(0).
Constraints (eq 2.8, 2.20-2.21) act on the absolute inputs: bounds u_min <= u(j) <= u_max and
rates dmin Ts <= u(j) - u(j-1) <= dmax Ts with u(-1) the input applied last period. The
constraint matrix [I; D] (D bidiagonal) is constant; only its bounds change per step.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp

# The dense matrices of one step (Phi, Gamma and its weighted copy, H and the solver's copy of
# its pattern) must fit in this many bytes; checked before any of them is allocated.
QP_BYTES_MAX = 512 << 20


def condensed_qp_bytes(*, hp: int, hc: int, nz: int, nu: int) -> int:
    """Estimated peak bytes of one step's condensed QP: Phi (hp nz, nz), Gamma and its weighted
    copy and a working row block (3 x (hp nz, hc nu)), H plus the backend's index arrays of its
    upper triangle (~4 x (hc nu)^2), all 8-byte numbers."""
    n = hc * nu
    return 8 * (hp * nz * nz + 3 * hp * nz * n + 4 * n * n)


@dataclasses.dataclass(frozen=True)
class CondensedQp:
    """One step's QP: minimise 1/2 x' hessian x + gradient' x  s.t.  lower <= A x <= upper.

    hessian: (n, n) dense symmetric, gradient: (n,), lower/upper: (2n,) for the rows [I; D].
    phi: (hp*nz, nz), gamma: (hp*nz, n) — the prediction Z = phi z0 + gamma U.
    """

    hessian: np.ndarray
    gradient: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    phi: np.ndarray
    gamma: np.ndarray


def condense_prediction(a: np.ndarray, b: np.ndarray, *, hc: int) -> tuple[np.ndarray, np.ndarray]:
    """Phi (hp*nz, nz) and Gamma (hp*nz, hc*nu) from A (hp, nz, nz) and B (hp, nz, nu)."""
    hp, nz, nu = b.shape
    if not 1 <= hc <= hp:
        raise ValueError(f"hc: must satisfy 1 <= hc <= hp ({hp}), got {hc}")
    phi = np.empty((hp, nz, nz))
    gamma = np.zeros((hp, nz, hc * nu))
    phi[0] = a[0]
    gamma[0, :, :nu] = b[0]
    for i in range(1, hp):
        np.matmul(a[i], phi[i - 1], out=phi[i])
        j = min(i, hc - 1)
        # Row block i depends on inputs 0..j only; the later columns stay zero.
        width = (j + 1) * nu
        gamma[i, :, :width] = a[i] @ gamma[i - 1, :, :width]
        gamma[i, :, j * nu:width] += b[i]
    return phi.reshape(hp * nz, nz), gamma.reshape(hp * nz, hc * nu)


def rate_matrix(*, hc: int, nu: int) -> sp.csc_matrix:
    """D of eq 2.21 as differences: row j gives u~(j) - u~(j-1), row 0 gives u~(0)."""
    n = hc * nu
    return sp.csc_matrix(sp.eye(n) - sp.eye(n, k=-nu))


def constraint_matrix(*, hc: int, nu: int) -> sp.csc_matrix:
    """[I; D]: input bounds then input rates, shape (2 hc nu, hc nu)."""
    return sp.csc_matrix(sp.vstack([sp.eye(hc * nu), rate_matrix(hc=hc, nu=nu)]))


def build_qp(*, a: np.ndarray, b: np.ndarray, z0_error: np.ndarray, hc: int,
             q_diag: np.ndarray, p_diag: np.ndarray, r_diag: np.ndarray,
             u_ref: np.ndarray, u_prev: np.ndarray, u_min: np.ndarray, u_max: np.ndarray,
             rate_min_per_step: np.ndarray, rate_max_per_step: np.ndarray) -> CondensedQp:
    """Assemble H, f and the bounds.

    a (hp, nz, nz), b (hp, nz, nu), z0_error (nz,), u_ref (hp, nu) input references;
    u_prev, u_min, u_max, rate_*_per_step: (nu,) — rates already multiplied by Ts.
    """
    hp, nz, nu = b.shape
    phi, gamma = condense_prediction(a, b, hc=hc)
    weights = np.concatenate([np.tile(q_diag, hp - 1), p_diag])
    # Rows of states without weight (e.g. a lag model's augmented states) add nothing to the cost.
    if np.all(weights != 0.0):
        weighted_gamma = weights[:, None] * gamma
        cost_gamma, cost_phi = gamma, phi
    else:
        costed = np.flatnonzero(weights)
        cost_gamma, cost_phi = gamma.take(costed, axis=0), phi.take(costed, axis=0)
        weighted_gamma = weights[costed, None] * cost_gamma
    hessian = 2.0 * (cost_gamma.T @ weighted_gamma)
    hessian[np.diag_indices_from(hessian)] += 2.0 * np.tile(r_diag, hc)
    gradient = 2.0 * (weighted_gamma.T @ (cost_phi @ z0_error))

    ref = u_ref[:hc]
    bound_lo = (u_min - ref).ravel()
    bound_hi = (u_max - ref).ravel()
    ref_step = np.diff(np.vstack([u_prev, ref]), axis=0)   # u_r(j) - u_r(j-1); u_r(-1) = u_prev
    rate_lo = (rate_min_per_step - ref_step).ravel()
    rate_hi = (rate_max_per_step - ref_step).ravel()
    return CondensedQp(hessian=hessian, gradient=gradient,
                       lower=np.concatenate([bound_lo, rate_lo]),
                       upper=np.concatenate([bound_hi, rate_hi]),
                       phi=phi, gamma=gamma)
