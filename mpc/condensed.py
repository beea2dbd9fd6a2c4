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

from mpc.compiled import kernel, step
from mpc.condensed_factor import inverse_factor_by_stages

# The dense matrices of one step (Phi, Gamma, H and the solver's working copies of H's size)
# must fit in this many bytes; checked before any of them is allocated.
QP_BYTES_MAX = 512 << 20


def condensed_qp_bytes(*, hp: int, hc: int, nz: int, nu: int) -> int:
    """Estimated peak bytes of one step's condensed QP: QpBuilder's Phi (hp nz, nz) and Gamma
    (hp nz, hc nu), H plus the backend's arrays of its size (DAQP's factor, its inverse and the
    constraint rows; OSQP's index arrays of H's upper triangle; ~4 x (hc nu)^2), all 8-byte numbers."""
    n = hc * nu
    return 8 * (hp * nz * nz + hp * nz * n + 4 * n * n)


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


@dataclasses.dataclass(frozen=True)
class LeastDistanceQp:
    """CondensedQp's problem as a least-distance solver takes it: inverse_factor G (n, n) with
    G^-T G^-1 = H, linear = G' f (n,), and the same lower/upper (2n,) for the rows [I; D]."""

    inverse_factor: np.ndarray
    linear: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


def condense_prediction(a: np.ndarray, b: np.ndarray, *, hc: int) -> tuple[np.ndarray, np.ndarray]:
    """Phi (hp*nz, nz) and Gamma (hp*nz, hc*nu) from A (hp, nz, nz) and B (hp, nz, nu)."""
    hp, nz, nu = b.shape
    if not 1 <= hc <= hp:
        raise ValueError(f"hc: must satisfy 1 <= hc <= hp ({hp}), got {hc}")
    phi, gamma = np.empty((hp, nz, nz)), np.zeros((hp, nz, hc * nu))
    entries, counts = np.empty((hp, nz * nz), dtype=np.int64), np.empty(hp, dtype=np.int64)
    _propagate(np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float), entries, counts, phi,
               gamma)
    return phi.reshape(hp * nz, nz), gamma.reshape(hp * nz, hc * nu)


@step
def _pattern(a, b, entries, counts):
    """The entries of each A_i the products use, as flat indices r nz + k in row-major order:
    entries[i, :counts[i]]. With A and B finite, only the non-zero ones: a zero entry adds
    +-0 to a sum, which moves no sum (but the sign of a zero one), and the Jacobians are
    mostly zeros (dynamic bicycle: 12-15 of 36). With a non-finite entry anywhere, every
    entry, so NaN and inf spread through the products as they do in numpy's."""
    hp, nz, nu = b.shape
    finite = True
    for i in range(hp):
        for r in range(nz):
            for k in range(nz):
                finite = finite and np.isfinite(a[i, r, k])
            for c in range(nu):
                finite = finite and np.isfinite(b[i, r, c])
    for i in range(hp):
        count = 0
        for r in range(nz):
            for k in range(nz):
                if not finite or a[i, r, k] != 0.0:
                    entries[i, count] = r * nz + k
                    count += 1
        counts[i] = count


@kernel
def _propagate(a, b, entries, counts, phi, gamma):
    """Phi and Gamma by stages, in place: phi (hp, nz, nz), gamma (hp, nz, hc nu) row blocks;
    entries, counts (hp, nz^2), (hp,) are written with _pattern's entries of A, which the
    other kernels of a build take from here.

    Block i = A_i (block i-1), plus B_i on input block min(i, hc - 1). Gamma is block lower
    triangular: block i reaches input blocks 0..min(i, hc - 1) only, and only those columns
    are written (the others are zero from the buffer's allocation and stay so): ~half of
    the products a full-width one would do. Each sum runs over k in increasing order, one
    product at a time (no FMA: mpc.compiled), as the kernel's Python source does.
    """
    hp, nz, nu = b.shape
    hc = gamma.shape[2] // nu
    _pattern(a, b, entries, counts)
    for r in range(nz):
        for c in range(nz):
            phi[0, r, c] = a[0, r, c]
        for c in range(nu):
            gamma[0, r, c] = b[0, r, c]
    for i in range(1, hp):
        reach = (min(i - 1, hc - 1) + 1) * nu     # the columns block i-1 reaches
        block = min(i, hc - 1) * nu               # the first column of B_i's input block
        before, here = gamma[i - 1], gamma[i]
        for r in range(nz):
            for c in range(nz):
                phi[i, r, c] = 0.0
            for c in range(reach):
                here[r, c] = 0.0
        for e in range(counts[i]):   # row r of A_i times block i-1, a row of it at a time
            r, k = entries[i, e] // nz, entries[i, e] % nz
            factor, row, source = a[i, r, k], here[r], before[k]
            for c in range(nz):
                phi[i, r, c] += factor * phi[i - 1, k, c]
            for c in range(reach):
                row[c] += factor * source[c]
        for r in range(nz):
            if block == reach:    # a new input block: A_i times its zeros, plus B_i
                for c in range(nu):
                    here[r, block + c] = b[i, r, c]
            else:
                for c in range(nu):
                    here[r, block + c] += b[i, r, c]


@kernel
def _hessian_gradient(a, b, entries, counts, phi, gamma, weights, r_term, z0, hessian, gradient):
    """H = 2 (Gamma' W Gamma + Rbar) and f = 2 Gamma' W Phi z0 by a backward recursion, O(Hp^2).

    entries, counts: _propagate's (the entries of A the products use); weights (hp, nz): the
    diagonal W_i of the state after stage i (q, the last p); r_term (n,) = 2 Rbar's diagonal;
    H (n, n) and f (n,) are written. With G(i, j) Gamma's block (i, j)
    (the state after stage i, input block j) and P_i = sum_{t >= i} Phi(t, i)' W_t Phi(t, i)
    the cost-to-go of a state error after stage i (P_{hp-1} = W_{hp-1}, P_{i-1} = W_{i-1} +
    A_i' P_i A_i), an input block l < hc - 1 acts through B_l at stage l alone, and every
    earlier one reaches the state after stage l as G(l, j), so H's block (j, l) / 2 =
    G(l, j)' P_l B_l for j <= l: Gamma's row block l against one nz x nu product, O(l) per
    block column in place of O(hp l). The last input block is held to the horizon's end:
    V = sum_{t >= hc-1} Phi(t, hc-1)' W_t G(t, hc-1) (backwards, like P) gives its column
    G(hc-1, j)' V, and its own block is summed stage by stage. f likewise, with
    lam_i = sum_{t >= i} Phi(t, i)' W_t (Phi z0)_t. H's lower triangle is computed and mirrored
    (H is symmetric to the bit).
    """
    hp, nz, nu = b.shape
    n = gamma.shape[2]
    hc = n // nu
    last = (hc - 1) * nu
    free = np.empty((hp, nz))           # Phi z0: the state errors without input errors
    for i in range(hp):
        for r in range(nz):
            total = 0.0
            for k in range(nz):
                total += phi[i, r, k] * z0[k]
            free[i, r] = total
    cost_to_go = np.zeros((nz, nz))     # P_i
    product = np.empty((nz, nz))        # P_i A_i
    lam, lam_next = np.empty(nz), np.empty(nz)
    held, held_next = np.empty((nz, nu)), np.empty((nz, nu))   # V_i
    acting = np.empty((nz, nu))         # P_l B_l
    for k in range(nz):
        cost_to_go[k, k] = weights[hp - 1, k]
        lam[k] = weights[hp - 1, k] * free[hp - 1, k]
    for i in range(hp - 1, -1, -1):
        if i >= hc - 1:
            _held_stage(a, entries, counts, gamma, weights, free, i, last, held, held_next, hessian, gradient)
        if i == hc - 1:
            _rows_from(gamma[i], held, last, last, hessian)   # its own block: _held_stage's
        if i < hc - 1:
            for k in range(nz):
                for c in range(nu):
                    total = 0.0
                    for m in range(nz):
                        total += cost_to_go[k, m] * b[i, m, c]
                    acting[k, c] = total
            _rows_from(gamma[i], acting, i * nu, (i + 1) * nu, hessian)
            for c in range(nu):
                total = 0.0
                for k in range(nz):
                    total += b[i, k, c] * lam[k]
                gradient[i * nu + c] = total
        if i > 0:
            _cost_to_go_before(a[i], entries[i], counts[i], weights[i - 1], free[i - 1], cost_to_go, product, lam,
                               lam_next)
    for r in range(n):
        for c in range(r):
            hessian[r, c] *= 2.0
            hessian[c, r] = hessian[r, c]
        hessian[r, r] = 2.0 * hessian[r, r] + r_term[r]
        gradient[r] *= 2.0


@step
def _rows_from(gamma_block, acting, first, width, hessian):
    """H's rows first..first+nu-1, columns 0..width-1, halved: (acting' Gamma's row block)[:, :width],
    a row of Gamma at a time (the loop over columns runs unit-stride)."""
    nz, nu = acting.shape
    for c in range(nu):
        row = hessian[first + c]
        for j in range(width):
            row[j] = 0.0
        for k in range(nz):
            factor, source = acting[k, c], gamma_block[k]
            for j in range(width):
                row[j] += factor * source[j]


@step
def _held_stage(a, entries, counts, gamma, weights, free, i, last, held, held_next, hessian, gradient):
    """Stage i >= hc - 1 of the held last input block: V_i = W_i G(i, hc-1) + A_{i+1}' V_{i+1}
    into held, and its block of H and f summed with this stage's W_i G(i, hc-1) terms (the
    first call, i = hp - 1, starts them)."""
    hp, nz = weights.shape
    nu = held.shape[1]
    block = gamma[i]
    for k in range(nz):
        for c in range(nu):
            held_next[k, c] = weights[i, k] * block[k, last + c]
    if i < hp - 1:
        for e in range(counts[i + 1]):
            m, k = entries[i + 1, e] // nz, entries[i + 1, e] % nz
            factor = a[i + 1, m, k]
            for c in range(nu):
                held_next[k, c] += factor * held[m, c]
    for k in range(nz):
        for c in range(nu):
            held[k, c] = held_next[k, c]
    for c in range(nu):
        total = 0.0 if i == hp - 1 else gradient[last + c]
        for k in range(nz):
            total += block[k, last + c] * weights[i, k] * free[i, k]
        gradient[last + c] = total
        for d in range(c + 1):
            total = 0.0 if i == hp - 1 else hessian[last + c, last + d]
            for k in range(nz):
                total += block[k, last + c] * weights[i, k] * block[k, last + d]
            hessian[last + c, last + d] = total


@step
def _cost_to_go_before(a_i, entries_i, count, weights_before, free_before, cost_to_go, product, lam, lam_next):
    """P_{i-1} = W_{i-1} + A_i' P_i A_i and lam_{i-1} = W_{i-1} z_{i-1} + A_i' lam_i, in place,
    over the entries of A_i (entries_i[:count], _pattern).

    P is symmetric: its upper triangle is computed and mirrored; each sum in order of k."""
    nz = a_i.shape[0]
    for r in range(nz):
        lam_next[r] = 0.0
        for c in range(nz):
            product[r, c] = 0.0
    for e in range(count):          # P_i A_i, column c from A_i's entries (k, c)
        k, c = entries_i[e] // nz, entries_i[e] % nz
        factor = a_i[k, c]
        for m in range(nz):
            product[m, c] += cost_to_go[m, k] * factor
    for r in range(nz):
        for c in range(r, nz):
            cost_to_go[r, c] = 0.0
    for e in range(count):          # A_i' (P_i A_i): row r from A_i's entries (m, r)
        m, r = entries_i[e] // nz, entries_i[e] % nz
        factor = a_i[m, r]
        for c in range(r, nz):
            cost_to_go[r, c] += factor * product[m, c]
        lam_next[r] += factor * lam[m]
    for r in range(nz):
        cost_to_go[r, r] += weights_before[r]
        lam[r] = weights_before[r] * free_before[r] + lam_next[r]
        for c in range(r):
            cost_to_go[r, c] = cost_to_go[c, r]


@kernel
def _predicted(a, b, entries, counts, z0, x, reference, out):
    """out[i + 1] = reference[i + 1] + z~(i + 1), the error model stepped from z~(0) = z0 with
    the input errors x (hc nu,), held after hc: z~(i+1) = A_i z~(i) + B_i u~(min(i, hc-1)),
    over _propagate's entries of A. Z = Phi z0 + Gamma x row by row in O(hp nz (nz + nu))
    where the products are O(hp^2). out[0] is left as it is."""
    hp, nz, nu = b.shape
    hc = x.shape[0] // nu
    error, stepped = np.empty(nz), np.empty(nz)
    for r in range(nz):
        error[r] = z0[r]
    for i in range(hp):
        first = min(i, hc - 1) * nu
        for r in range(nz):
            stepped[r] = 0.0
        for e in range(counts[i]):
            r, k = entries[i, e] // nz, entries[i, e] % nz
            stepped[r] += a[i, r, k] * error[k]
        for r in range(nz):
            for c in range(nu):
                stepped[r] += b[i, r, c] * x[first + c]
        for r in range(nz):
            error[r] = stepped[r]
            out[i + 1, r] = reference[i + 1, r] + stepped[r]


def rate_matrix(*, hc: int, nu: int) -> np.ndarray:
    """D of eq 2.21 as differences: row j gives u~(j) - u~(j-1), row 0 gives u~(0)."""
    n = hc * nu
    return np.eye(n) - np.eye(n, k=-nu)


def constraint_matrix(*, hc: int, nu: int) -> np.ndarray:
    """[I; D]: input bounds then input rates, shape (2 hc nu, hc nu). Dense: the dense backends
    take it as it is, and OSQP makes its sparse copy (mpc.solvers.rows)."""
    return np.vstack([np.eye(hc * nu), rate_matrix(hc=hc, nu=nu)])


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
def _input_error_bounds(u_ref, u_prev, limits, lower, upper):
    """The bounds on the input errors u~(j) = u(j) - u_r(j) into lower, upper (2 hc nu,): first
    u_min - u_r(j) and u_max - u_r(j), then the rate limits less u_r(j) - u_r(j-1), with
    u_r(-1) = u_prev; limits (4, nu): the rows u_min, u_max, rate_min, rate_max. Indexed flat
    (row j nu + i): a reshape in a kernel costs ~0.07 us, as much as the loop."""
    nu = limits.shape[1]
    n = lower.shape[0] // 2
    for j in range(n // nu):
        for i in range(nu):
            at = j * nu + i
            lower[at] = limits[0, i] - u_ref[j, i]
            upper[at] = limits[1, i] - u_ref[j, i]
            step = u_ref[j, i] - (u_prev[i] if j == 0 else u_ref[j - 1, i])
            lower[n + at] = limits[2, i] - step
            upper[n + at] = limits[3, i] - step


@kernel
def _least_distance_qp(a, b, entries, counts, weights, r_diag, z0, u_ref, u_prev, limits, lower, upper, inverse,
                       linear):
    """QpBuilder.least_distance in one call: A's entries (_pattern, for predict), the bounds
    (_input_error_bounds), G and G' f (inverse_factor_by_stages, whose result it returns)."""
    _pattern(a, b, entries, counts)
    _input_error_bounds(u_ref, u_prev, limits, lower, upper)
    return inverse_factor_by_stages(a, b, weights, r_diag, z0, inverse, linear)


class QpBuilder:
    """build_qp for one controller: what does not change between steps (the weights, the
    R diagonal, the input limits) is set once, and every array of a step is written into
    buffers allocated once, by compiled kernels (mpc.compiled): Phi and Gamma by stages
    (_propagate), H and f by a backward recursion over the stages (_hessian_gradient, O(Hp^2)
    where Gamma' W Gamma is O(Hp^3)), the bounds (_input_error_bounds).

    The CondensedQp returned by build is one object whose arrays are those buffers: they hold until the
    next call of build (the controller uses them within the step; backends copy what they keep).
    least_distance gives the same QP to a least-distance solver (DAQP) without Phi, Gamma, H or
    f: G with G^-T G^-1 = H and G' f by a Riccati recursion over the stages
    (mpc.condensed_factor), O(Hp^2) where a Cholesky of H is O(n^3).
    q_diag, p_diag (nz,), r_diag (nu,); u_min, u_max, rate_*_per_step (nu,), rates times Ts.
    """

    def __init__(self, *, hp: int, hc: int, q_diag: np.ndarray, p_diag: np.ndarray, r_diag: np.ndarray,
                 u_min: np.ndarray, u_max: np.ndarray, rate_min_per_step: np.ndarray,
                 rate_max_per_step: np.ndarray) -> None:
        nz, nu = len(q_diag), len(r_diag)
        n = hc * nu
        self._hp, self._hc, self._nz, self._nu = hp, hc, nz, nu
        self._weights = np.empty((hp, nz))     # W_i of the state after stage i: q, the last p
        self._r_term = np.empty(n)
        self.set_weights(q_diag=q_diag, p_diag=p_diag, r_diag=r_diag)
        # The rows u_min, u_max, rate_min, rate_max: one array, one argument of a kernel (each
        # argument costs ~0.1 us a call).
        self._limits = np.array([u_min, u_max, rate_min_per_step, rate_max_per_step], dtype=float)
        self._entries = np.empty((hp, nz * nz), dtype=np.int64)   # the entries of A used (_pattern)
        self._counts = np.empty(hp, dtype=np.int64)
        self._phi_blocks = np.empty((hp, nz, nz))
        self._gamma_blocks = np.zeros((hp, nz, n))   # the zeros above the block diagonal stay
        self._hessian = np.empty((n, n))
        self._inverse_factor = np.empty((n, n))
        self._linear = np.empty(n)
        self._gradient = np.empty(n)
        self._lower = np.empty(2 * n)
        self._upper = np.empty(2 * n)
        self._phi = self._phi_blocks.reshape(hp * nz, nz)
        self._gamma = self._gamma_blocks.reshape(hp * nz, n)
        self._a = self._b = None    # the last propagate's A and B (assemble and predict use them)
        self._drift = None          # the last build's drift D (predict adds it), None without one
        # What build returns: the same buffers every step, so one object.
        self._qp = CondensedQp(hessian=self._hessian, gradient=self._gradient, lower=self._lower, upper=self._upper,
                               phi=self._phi, gamma=self._gamma)
        self._least_distance_qp = LeastDistanceQp(inverse_factor=self._inverse_factor, linear=self._linear,
                                                  lower=self._lower, upper=self._upper)

    def set_rate_limits(self, *, rate_min_per_step: np.ndarray, rate_max_per_step: np.ndarray) -> None:
        """New rate limits (nu,) for the following builds (a rate limit scheduled by speed)."""
        self._limits[2] = rate_min_per_step
        self._limits[3] = rate_max_per_step

    def set_weights(self, *, q_diag: np.ndarray, p_diag: np.ndarray, r_diag: np.ndarray) -> None:
        """Replace the weights (a speed schedule, mpc.schedule) for the following builds:
        q_diag, p_diag (nz,), r_diag (nu,) as the builder's first ones."""
        q_diag, p_diag, r_diag = (np.asarray(v, dtype=float) for v in (q_diag, p_diag, r_diag))
        if q_diag.shape != (self._nz,) or p_diag.shape != (self._nz,) or r_diag.shape != (self._nu,):
            raise ValueError(f"set_weights: expected q_diag, p_diag of shape ({self._nz},) and r_diag of "
                             f"shape ({self._nu},), got {q_diag.shape}, {p_diag.shape}, {r_diag.shape}")
        self._weights[:-1] = q_diag
        self._weights[-1] = p_diag
        self._r_term[:] = 2.0 * np.tile(r_diag, self._hc)
        self._r_diag = r_diag.copy()

    def build(self, *, a: np.ndarray, b: np.ndarray, z0_error: np.ndarray, u_ref: np.ndarray,
              u_prev: np.ndarray, drift: np.ndarray | None = None) -> CondensedQp:
        """This step's QP from a (hp, nz, nz), b (hp, nz, nu), z0_error (nz,), u_ref (hp, nu), u_prev (nu,).
        drift (hp, nz): an affine error model's free response D (mpc.residual), Z = Phi z0 +
        Gamma U + D: f gains 2 Gamma' W D (H does not change); None: the thesis's error model."""
        phi, gamma = self.propagate(a=a, b=b)
        qp = self.assemble(phi=phi, gamma=gamma, z0_error=z0_error, u_ref=u_ref, u_prev=u_prev)
        self._drift = drift
        if drift is not None:
            self._gradient += 2.0 * (self._gamma.T @ (self._weights.reshape(-1) * np.reshape(drift, -1)))
        return qp

    def propagate(self, *, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Phi (hp*nz, nz) and Gamma (hp*nz, hc*nu), views of this builder's buffers."""
        hp, nz, nu = self._hp, self._nz, self._nu
        if a.shape != (hp, nz, nz) or b.shape != (hp, nz, nu):
            raise ValueError(f"a, b: expected shapes {(hp, nz, nz)}, {(hp, nz, nu)}, got {a.shape}, {b.shape}")
        self._a, self._b = np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float)
        _propagate(self._a, self._b, self._entries, self._counts, self._phi_blocks, self._gamma_blocks)
        return self._phi, self._gamma

    def assemble(self, *, phi: np.ndarray, gamma: np.ndarray, z0_error: np.ndarray, u_ref: np.ndarray,
                 u_prev: np.ndarray) -> CondensedQp:
        """H, f and the bounds from propagate's Phi, Gamma (this builder's: the recursion runs on
        the A, B they were made from); z0_error (nz,), u_ref (hp, nu), u_prev (nu,)."""
        if phi is not self._phi or gamma is not self._gamma:
            raise ValueError("assemble: phi and gamma must be this builder's, from its propagate")
        _hessian_gradient(self._a, self._b, self._entries, self._counts, self._phi_blocks, self._gamma_blocks,
                          self._weights, self._r_term, np.asarray(z0_error, dtype=float), self._hessian,
                          self._gradient)
        _input_error_bounds(u_ref, u_prev, self._limits, self._lower, self._upper)
        return self._qp

    def least_distance(self, *, a: np.ndarray, b: np.ndarray, z0_error: np.ndarray, u_ref: np.ndarray,
                       u_prev: np.ndarray) -> LeastDistanceQp | None:
        """build's QP (the same arguments) in the form a least-distance solver takes, without
        Phi, Gamma, H or f: G and G' f by stages in O(Hp^2) (mpc.condensed_factor), the bounds
        as build's; one compiled call. None where the factor fails (a non-finite A or B, a
        stage not positive definite): build's QP is then the one to solve. Its arrays are this
        builder's buffers, valid until the next call; predict works after it as after build."""
        hp, nz, nu = self._hp, self._nz, self._nu
        if a.shape != (hp, nz, nz) or b.shape != (hp, nz, nu):
            raise ValueError(f"a, b: expected shapes {(hp, nz, nz)}, {(hp, nz, nu)}, got {a.shape}, {b.shape}")
        self._a, self._b = np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float)
        self._drift = None      # its linear term has none (mpc.residual: a drift's QP is build's)
        ok = _least_distance_qp(self._a, self._b, self._entries, self._counts, self._weights, self._r_diag,
                                np.asarray(z0_error, dtype=float), u_ref, u_prev, self._limits, self._lower,
                                self._upper, self._inverse_factor, self._linear)
        return self._least_distance_qp if ok else None

    def predict(self, *, z0_error: np.ndarray, x: np.ndarray, reference_states: np.ndarray, out: np.ndarray) -> None:
        """The states a solution x (hc nu,) of the last build predicts, into out[1:] (hp + 1, nz):
        reference_states[1:] plus Phi z0_error + Gamma x (by stepping the last propagate's A, B),
        plus the last build's drift D (hp, nz) where it had one; out[0] is left to the caller."""
        _predicted(self._a, self._b, self._entries, self._counts, np.asarray(z0_error, dtype=float),
                   np.asarray(x, dtype=float), reference_states, out)
        if self._drift is not None:
            out[1:] += self._drift
