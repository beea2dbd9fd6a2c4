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

from mpc.compiled import kernel

# The dense matrices of one step (Phi, Gamma and its weighted copy, H and the solver's copy of
# its pattern) must fit in this many bytes; checked before any of them is allocated.
QP_BYTES_MAX = 512 << 20


def condensed_qp_bytes(*, hp: int, hc: int, nz: int, nu: int) -> int:
    """Estimated peak bytes of one step's condensed QP: QpBuilder's propagation buffer
    (hp (nz + nu), nz + hc nu) and [A B] (hp nz, nz + nu), Phi (hp nz, nz), Gamma and its
    weighted copy and a working row block (3 x (hp nz, hc nu)), H plus the backend's index
    arrays of its upper triangle (~4 x (hc nu)^2), all 8-byte numbers."""
    n = hc * nu
    return 8 * (hp * (nz + nu) * (nz + n) + hp * nz * (nz + nu) + hp * nz * nz + 3 * hp * nz * n + 4 * n * n)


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


# Stages of Gamma's rows taken together in one product of H (see _hessian_chunks), from a
# control horizon of HESSIAN_CHUNK_MIN_HC on; below it one product over all rows costs less
# (measured on one core, dynamic 4WS: the H, f and bounds step at Hp 24 / Hc 19 40.7 us in one
# product, 43.4 in chunks; Hp 32: 90 -> 76 us, Hp 48: 258 -> 198, Hp 60: 514 -> 345).
HESSIAN_CHUNK_STAGES = 8
HESSIAN_CHUNK_MIN_HC = 25


def _hessian_chunks(*, hp: int, hc: int, nz: int, nu: int, costed_rows: np.ndarray,
                    chunk_stages: int | None) -> list[tuple[int, int, int]]:
    """(first row, end row, columns) of the row chunks of the costed Gamma whose products make H.

    The first chunk holds the stages from hc - 1 on (every input block, the full width) and
    starts H; the others hold chunk_stages earlier stages each and reach only the input
    blocks up to their last stage's. Row numbers count the costed rows (costed_rows: their
    indices among the hp nz rows).
    """
    def first_row(stage: int) -> int:
        return int(np.searchsorted(costed_rows, stage * nz))

    n_rows, n = len(costed_rows), hc * nu
    if chunk_stages is None:
        return [(0, n_rows, n)]
    chunks = [(first_row(hc - 1), n_rows, n)]
    stop = hc - 1
    while stop > 0:
        start = max(stop - chunk_stages, 0)
        chunks.append((first_row(start), first_row(stop), stop * nu))   # stage stop - 1 reaches block stop - 1
        stop = start
    return chunks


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
    One call of QpBuilder; a controller keeps one QpBuilder and calls its build every step.
    """
    hp, nz, nu = b.shape
    if not 1 <= hc <= hp:
        raise ValueError(f"hc: must satisfy 1 <= hc <= hp ({hp}), got {hc}")
    builder = QpBuilder(hp=hp, hc=hc, q_diag=q_diag, p_diag=p_diag, r_diag=r_diag, u_min=u_min, u_max=u_max,
                        rate_min_per_step=rate_min_per_step, rate_max_per_step=rate_max_per_step)
    return builder.build(a=a, b=b, z0_error=z0_error, u_ref=u_ref, u_prev=u_prev)


@kernel
def _input_error_bounds(u_ref, u_prev, u_min, u_max, rate_min, rate_max, bound_lo, bound_hi, rate_lo, rate_hi):
    """The bounds on the input errors u~(j) = u(j) - u_r(j), (hc, nu) each: u_min - u_r(j) and
    u_max - u_r(j), and the rate limits less u_r(j) - u_r(j-1), with u_r(-1) = u_prev."""
    for j in range(bound_lo.shape[0]):
        for i in range(bound_lo.shape[1]):
            bound_lo[j, i] = u_min[i] - u_ref[j, i]
            bound_hi[j, i] = u_max[i] - u_ref[j, i]
            step = u_ref[j, i] - (u_prev[i] if j == 0 else u_ref[j - 1, i])
            rate_lo[j, i] = rate_min[i] - step
            rate_hi[j, i] = rate_max[i] - step


class QpBuilder:
    """build_qp for one controller: what does not change between steps (the weights, the
    rows that carry cost, the R diagonal, the input limits) is computed once, and every array
    of a step is written into buffers allocated once.

    The arrays of the CondensedQp returned by build are those buffers: they hold until the
    next call of build (the controller uses them within the step; backends copy what they keep).
    q_diag, p_diag (nz,), r_diag (nu,); u_min, u_max, rate_*_per_step (nu,), rates times Ts.
    """

    def __init__(self, *, hp: int, hc: int, q_diag: np.ndarray, p_diag: np.ndarray, r_diag: np.ndarray,
                 u_min: np.ndarray, u_max: np.ndarray, rate_min_per_step: np.ndarray,
                 rate_max_per_step: np.ndarray) -> None:
        q_diag, p_diag, r_diag = (np.asarray(v, dtype=float) for v in (q_diag, p_diag, r_diag))
        nz, nu = len(q_diag), len(r_diag)
        n = hc * nu
        self._hp, self._hc, self._nz, self._nu = hp, hc, nz, nu
        weights = np.concatenate([np.tile(q_diag, hp - 1), p_diag])
        # Rows of states without weight (e.g. a lag model's augmented states) add nothing to the cost.
        self._costed = None if np.all(weights != 0.0) else np.flatnonzero(weights)
        costed_weights = weights if self._costed is None else weights[self._costed]
        self._weights = costed_weights[:, None]
        costed_rows = np.arange(hp * nz) if self._costed is None else self._costed
        self._hessian_chunks = _hessian_chunks(
            hp=hp, hc=hc, nz=nz, nu=nu, costed_rows=costed_rows,
            chunk_stages=HESSIAN_CHUNK_STAGES if hc >= HESSIAN_CHUNK_MIN_HC else None)
        self._r_term = 2.0 * np.tile(r_diag, hc)
        self._u_min, self._u_max = np.asarray(u_min, dtype=float), np.asarray(u_max, dtype=float)
        self._rate_min = np.array(rate_min_per_step, dtype=float)
        self._rate_max = np.array(rate_max_per_step, dtype=float)
        # Stage i's row block [Phi_i  Gamma_i] is [A_i  B_i] @ [[Phi_{i-1}  Gamma_{i-1}]; S_i],
        # S_i (nu, nz + n) the constant selector of the input block B_i acts on (min(i, hc-1)):
        # one matmul a stage, B included. Block i-1 carries S_i in its last nu rows.
        self._ab = np.empty((hp, nz, nz + nu))
        self._stacked = np.zeros((hp, nz + nu, nz + n))
        for i in range(1, hp):
            block = nz + min(i, hc - 1) * nu
            self._stacked[i - 1, nz:, block:block + nu] = np.eye(nu)
        self._stages = list(zip(self._ab[1:], self._stacked[:-1], self._stacked[1:, :nz]))
        self._phi_blocks = np.empty((hp, nz, nz))
        self._gamma_blocks = np.empty((hp, nz, n))
        self._weighted_gamma = np.empty((len(costed_weights), n))
        self._hessian = np.empty((n, n))
        self._hessian_diagonal = self._hessian.reshape(-1)[:: n + 1]   # a view: H's diagonal
        self._lower = np.empty(2 * n)
        self._upper = np.empty(2 * n)
        # Views made once: the bound rows by input step; indexing costs as much as a 6 x 6
        # product here.
        self._bound_rows = (self._lower[:n].reshape(hc, nu), self._upper[:n].reshape(hc, nu),
                            self._lower[n:].reshape(hc, nu), self._upper[n:].reshape(hc, nu))
        self._phi = self._phi_blocks.reshape(hp * nz, nz)
        self._gamma = self._gamma_blocks.reshape(hp * nz, n)

    def set_rate_limits(self, *, rate_min_per_step: np.ndarray, rate_max_per_step: np.ndarray) -> None:
        """New rate limits (nu,) for the following builds (a rate limit scheduled by speed)."""
        self._rate_min[...] = rate_min_per_step
        self._rate_max[...] = rate_max_per_step

    def set_weights(self, *, q_diag: np.ndarray, p_diag: np.ndarray, r_diag: np.ndarray) -> None:
        """Replace the weights (a speed schedule, mpc.schedule) for the following builds.

        q_diag, p_diag (nz,), r_diag (nu,), with zeros exactly where the builder's first
        weights had them (the costed rows are fixed when the builder is made)."""
        weights = np.concatenate([np.tile(np.asarray(q_diag, dtype=float), self._hp - 1),
                                  np.asarray(p_diag, dtype=float)])
        costed = weights if self._costed is None else weights[self._costed]
        if len(costed) != len(self._weights) or not np.all(costed != 0.0):
            raise ValueError("set_weights: the weights must be zero exactly where the first ones were")
        self._weights[:, 0] = costed
        self._r_term[:] = 2.0 * np.tile(np.asarray(r_diag, dtype=float), self._hc)

    def build(self, *, a: np.ndarray, b: np.ndarray, z0_error: np.ndarray, u_ref: np.ndarray,
              u_prev: np.ndarray) -> CondensedQp:
        """This step's QP from a (hp, nz, nz), b (hp, nz, nu), z0_error (nz,), u_ref (hp, nu), u_prev (nu,)."""
        phi, gamma = self.propagate(a=a, b=b)
        return self.assemble(phi=phi, gamma=gamma, z0_error=z0_error, u_ref=u_ref, u_prev=u_prev)

    def propagate(self, *, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Phi (hp*nz, nz) and Gamma (hp*nz, hc*nu), views of this builder's buffer."""
        hp, nz, nu = self._hp, self._nz, self._nu
        if a.shape != (hp, nz, nz) or b.shape != (hp, nz, nu):
            raise ValueError(f"a, b: expected shapes {(hp, nz, nz)}, {(hp, nz, nu)}, got {a.shape}, {b.shape}")
        stacked, ab = self._stacked, self._ab
        ab[:, :, :nz] = a
        ab[:, :, nz:] = b
        stacked[0, :nz, :nz] = a[0]
        stacked[0, :nz, nz:nz + nu] = b[0]
        # Row block i depends on inputs 0..min(i, hc-1) only; the later columns are a @ 0 = 0.
        for ab_i, previous, here in self._stages:
            np.matmul(ab_i, previous, out=here)
        self._phi_blocks[...] = stacked[:, :nz, :nz]
        self._gamma_blocks[...] = stacked[:, :nz, nz:]
        return self._phi, self._gamma

    def assemble(self, *, phi: np.ndarray, gamma: np.ndarray, z0_error: np.ndarray, u_ref: np.ndarray,
                 u_prev: np.ndarray) -> CondensedQp:
        """H, f and the bounds from propagate's Phi, Gamma; z0_error (nz,), u_ref (hp, nu), u_prev (nu,)."""
        if self._costed is None:
            cost_gamma, cost_phi = gamma, phi
        else:
            cost_gamma, cost_phi = gamma.take(self._costed, axis=0), phi.take(self._costed, axis=0)
        weighted_gamma = np.multiply(self._weights, cost_gamma, out=self._weighted_gamma)
        hessian = self._hessian
        # Gamma is block lower triangular: the rows of stage i reach input blocks 0..min(i, hc-1)
        # only, so each chunk of rows adds to the top-left corner of H its columns span.
        (full_from, _, _), *partial = self._hessian_chunks
        np.matmul(cost_gamma[full_from:].T, weighted_gamma[full_from:], out=hessian)
        for start, stop, width in partial:
            hessian[:width, :width] += cost_gamma[start:stop, :width].T @ weighted_gamma[start:stop, :width]
        hessian *= 2.0
        self._hessian_diagonal += self._r_term
        gradient = 2.0 * (weighted_gamma.T @ (cost_phi @ z0_error))

        _input_error_bounds(u_ref, u_prev, self._u_min, self._u_max, self._rate_min, self._rate_max,
                            *self._bound_rows)
        return CondensedQp(hessian=hessian, gradient=gradient, lower=self._lower, upper=self._upper, phi=phi,
                           gamma=gamma)
