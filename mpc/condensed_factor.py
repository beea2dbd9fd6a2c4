"""A factor of the condensed Hessian and its inverse in O(Hp^2), by a Riccati recursion.

The condensed QP of mpc.condensed has H = 2 (Gamma' W Gamma + Rbar). A dual active-set solver
wants its least-distance form (mpc.solvers.daqp_backend): a matrix G = F^-1 with F'F = H, and
any such F serves, triangular or not. Cholesky of H and inverting the factor cost O(n^3) in
n = hc nu (LAPACK: ~0.25 ms at Hp 60, as much as the rest of the step). The cost's stage
structure gives one in O(Hp^2):

With z~(0) = 0, the backward Riccati recursion over the stages writes the cost as
sum_j e_j' Lam_j e_j with e_j = u~(j) + K_j z~(j) (Lam_j = C_j' C_j, C_j upper triangular), so
F0 U = [C_j e_j] is a factor of H / 2, block lower triangular with C_j on its diagonal. Its
inverse is the closed loop: given y_j = C_j e_j, u~(j) = C_j^-1 y_j - K_j z~(j) and
z~(j+1) = A_j z~(j) + B_j u~(j), so G0's block (i, j) is -K_i Phi_cl(i, j+1) B_j C_j^-1 below
the diagonal (Phi_cl the products of A_t - B_t K_t) and C_i^-1 on it; G = G0 / sqrt(2). The
columns Phi_cl(i, .) B C^-1 are carried forward a stage at a time, as mpc.condensed carries
Gamma: O(hc^2 nz (nz + nu)) in all, over the non-zero entries of A_i and B_i (the Jacobians
are mostly zeros: dynamic bicycle 12-15 of 36 and 5 of 18).

The inputs are held after the control horizon (u~(j) = u~(hc-1) for j >= hc-1): the last
block acts on stages hc-1..hp-1, whose cost is a quadratic form in (z~(hc-1), u~(hc-1)) summed
backwards over those stages first. The closed loop is stable where the open loop need not be
(a Riccati gain), so the products stay as well scaled as H: G' H G = I to ~1e-13 at Hp 24 and
~1e-11 at Hp 60 on the bench's QPs (condition of H ~1e3-1e6).
"""

from __future__ import annotations

import math

import numpy as np

from mpc.compiled import kernel, step

_ROOT = math.sqrt(2.0)              # G = G0 / sqrt(2): H is twice the cost's Hessian
_HALF_ROOT = 1.0 / _ROOT


@kernel
def inverse_factor_by_stages(a, b, weights, r_diag, z0, inverse, linear):
    """Write G (n, n), n = hc nu, with G^-T G^-1 = H = 2 (Gamma' W Gamma + Rbar) of
    mpc.condensed, and linear = G' f for its f = 2 Gamma' W Phi z0 (the least-distance
    problem's linear term); True, or False where A or B is not finite or a stage's Lam_j is
    not positive definite (G is then not to be used).

    G' f without H or f: the recursion's completed squares hold for any z~(0), so the cost is
    |F0 U + c|^2 + const with c_j = C_j K_j z_j (z_j = A_{j-1} ... A_0 z0, the states the
    zero input error leaves), f = 2 F0' c and G' f = sqrt(2) c, O(hc nz (nz + nu)).

    a (hp, nz, nz), b (hp, nz, nu): the error model; weights (hp, nz): the diagonal W_i of the
    state after stage i (q, the last p); r_diag (nu,): R's diagonal (one input block's).
    The products run over the non-zero entries of A_i and B_i (as (row, column) pairs: an
    integer division a use cost as much as the product); with A and B finite, a zero entry
    would add only +-0.
    """
    hp, nz, nu = b.shape
    hc = inverse.shape[0] // nu
    a_entries, a_counts = np.empty((hp, nz * nz, 2), dtype=np.int64), np.empty(hp, dtype=np.int64)
    b_entries, b_counts = np.empty((hp, nz * nu, 2), dtype=np.int64), np.empty(hp, dtype=np.int64)
    for i in range(hp):
        a_counts[i] = _nonzeros(a[i], a_entries[i])
        b_counts[i] = _nonzeros(b[i], b_entries[i])
        if a_counts[i] < 0 or b_counts[i] < 0:
            return False
    gains = np.empty((hc, nu, nz))        # K_j
    roots = np.empty((hc, nu, nu))        # C_j^-1 / sqrt(2), upper triangular
    factors = np.empty((hc, nu, nu))      # sqrt(2) C_j
    cost = np.empty((nz, nz))             # S: the cost-to-go of the state before a stage
    if not _held_block(a, b, a_entries, a_counts, b_entries, b_counts, weights, r_diag, hc, cost,
                       gains[hc - 1], roots[hc - 1], factors[hc - 1]):
        return False
    pa, pb = np.empty((nz, nz)), np.empty((nz, nu))
    lam, cross = np.empty((nu, nu)), np.empty((nu, nz))
    low, inv = np.empty((nu, nu)), np.empty((nu, nu))
    for j in range(hc - 2, -1, -1):
        for k in range(nz):
            cost[k, k] += weights[j, k]            # P = S_{j+1} + W_j
        _times(cost, a[j], a_entries[j], a_counts[j], pa)
        _times(cost, b[j], b_entries[j], b_counts[j], pb)
        for r in range(nu):
            for c in range(nu):
                lam[r, c] = r_diag[r] if r == c else 0.0
            for c in range(nz):
                cross[r, c] = 0.0
        for e in range(b_counts[j]):               # lam = R + B' P B
            k, r = b_entries[j, e, 0], b_entries[j, e, 1]
            factor = b[j, k, r]
            for c in range(nu):
                lam[r, c] += factor * pb[k, c]
        for e in range(a_counts[j]):               # cross = B' P A = (P B)' A
            k, c = a_entries[j, e, 0], a_entries[j, e, 1]
            factor = a[j, k, c]
            for r in range(nu):
                cross[r, c] += pb[k, r] * factor
        if not _gain(lam, cross, gains[j], roots[j], factors[j], low, inv):
            return False
        for r in range(nz):                        # S_j = A' P A - cross' K
            for c in range(nz):
                total = 0.0
                for k in range(nu):
                    total -= cross[k, r] * gains[j, k, c]
                cost[r, c] = total
        for e in range(a_counts[j]):
            k, r = a_entries[j, e, 0], a_entries[j, e, 1]
            factor = a[j, k, r]
            for c in range(nz):
                cost[r, c] += factor * pa[k, c]
        _symmetric(cost)
    _closed_loop_columns(a, b, a_entries, a_counts, b_entries, b_counts, gains, roots, inverse)
    _linear_term(a, a_entries, a_counts, gains, factors, z0, linear)
    return True


@kernel
def _linear_term(a, a_entries, a_counts, gains, factors, z0, linear):
    """linear_j = sqrt(2) C_j K_j z_j with z_{j+1} = A_j z_j from z0 (inverse_factor_by_stages)."""
    hc, nu, nz = gains.shape
    state, stepped, gained = z0.copy(), np.empty(nz), np.empty(nu)
    for j in range(hc):
        for r in range(nu):
            total = 0.0
            for k in range(nz):
                total += gains[j, r, k] * state[k]
            gained[r] = total
        for r in range(nu):
            total = 0.0
            for k in range(r, nu):
                total += factors[j, r, k] * gained[k]
            linear[j * nu + r] = total
        for r in range(nz):
            stepped[r] = 0.0
        for e in range(a_counts[j]):
            r, k = a_entries[j, e, 0], a_entries[j, e, 1]
            stepped[r] += a[j, r, k] * state[k]
        for r in range(nz):
            state[r] = stepped[r]


@step
def _nonzeros(matrix, entries):
    """The (row, column) pairs of matrix's non-zero entries into entries, in row-major order;
    their count, or -1 where an entry is not finite."""
    count = 0
    for r in range(matrix.shape[0]):
        for c in range(matrix.shape[1]):
            value = matrix[r, c]
            if not np.isfinite(value):
                return -1
            if value != 0.0:
                entries[count, 0] = r
                entries[count, 1] = c
                count += 1
    return count


@step
def _times(cost, matrix, entries, count, out):
    """out = cost @ matrix over matrix's entries ((row, column) pairs)."""
    for r in range(out.shape[0]):
        for c in range(out.shape[1]):
            out[r, c] = 0.0
    for e in range(count):
        k, c = entries[e, 0], entries[e, 1]
        factor = matrix[k, c]
        for r in range(out.shape[0]):
            out[r, c] += cost[r, k] * factor


@step
def _symmetric(matrix):
    """matrix = (matrix + matrix') / 2: a sum of products of a symmetric one, kept symmetric."""
    for r in range(matrix.shape[0]):
        for c in range(r):
            mean = 0.5 * (matrix[r, c] + matrix[c, r])
            matrix[r, c] = mean
            matrix[c, r] = mean


@kernel
def _held_block(a, b, a_entries, a_counts, b_entries, b_counts, weights, r_diag, hc, cost, gain, root,
                stage_factor):
    """The last input block, held over stages hc-1..hp-1: their cost as a quadratic form
    [z; u]' [[Qzz, Qzu], [Qzu', Quu]] [z; u] in the state before stage hc-1 and the held input
    (summed backwards: [z; u] -> [A_i z + B_i u; u]), then its gain and root (_gain) from
    Lam = Quu + R (stage_factor: _gain's factor), and cost = S_{hc-1} = Qzz - Qzu K. False where
    Lam is not positive definite."""
    hp, nz, nu = b.shape
    qzz, qzu, quu = np.zeros((nz, nz)), np.zeros((nz, nu)), np.zeros((nu, nu))
    t_zz, t_zu = np.empty((nz, nz)), np.empty((nz, nu))
    for i in range(hp - 1, hc - 2, -1):
        for k in range(nz):
            qzz[k, k] += weights[i, k]
        _times(qzz, a[i], a_entries[i], a_counts[i], t_zz)        # Qzz A
        _times(qzz, b[i], b_entries[i], b_counts[i], t_zu)        # Qzz B
        for e in range(b_counts[i]):               # Quu += B' Qzz B + B' Qzu + Qzu' B
            k, r = b_entries[i, e, 0], b_entries[i, e, 1]
            factor = b[i, k, r]
            for c in range(nu):
                quu[r, c] += factor * (t_zu[k, c] + qzu[k, c])
                quu[c, r] += qzu[k, c] * factor
        for r in range(nz):
            for c in range(nu):
                t_zu[r, c] += qzu[r, c]            # Qzz B + Qzu
            for c in range(nz):
                qzz[r, c] = 0.0
            for c in range(nu):
                qzu[r, c] = 0.0
        for e in range(a_counts[i]):               # Qzz = A' Qzz A, Qzu = A' (Qzz B + Qzu)
            k, r = a_entries[i, e, 0], a_entries[i, e, 1]
            factor = a[i, k, r]
            for c in range(nz):
                qzz[r, c] += factor * t_zz[k, c]
            for c in range(nu):
                qzu[r, c] += factor * t_zu[k, c]
        _symmetric(qzz)
        _symmetric(quu)
    lam, cross = np.empty((nu, nu)), np.empty((nu, nz))
    for r in range(nu):
        for c in range(nu):
            lam[r, c] = quu[r, c] + (r_diag[r] if r == c else 0.0)
        for c in range(nz):
            cross[r, c] = qzu[c, r]
    if not _gain(lam, cross, gain, root, stage_factor, np.empty((nu, nu)), np.empty((nu, nu))):
        return False
    for r in range(nz):
        for c in range(nz):
            total = qzz[r, c]
            for k in range(nu):
                total -= cross[k, r] * gain[k, c]
            cost[r, c] = total
    _symmetric(cost)
    return True


@kernel
def _gain(lam, cross, gain, root, factor, low, inv):
    """Lam = L L' (Cholesky, L lower): root = L^-T / sqrt(2) and factor = sqrt(2) L' (upper
    triangular; C = L' is the stage's factor), gain = Lam^-1 cross (nu, nz). False where Lam is not positive definite or
    not finite (a pivot not > 0). low, inv (nu, nu): scratch for L and L^-1 (an allocation a
    stage cost as much as the stage's arithmetic)."""
    nu, nz = cross.shape
    for r in range(nu):
        for c in range(nu):
            low[r, c] = 0.0
            inv[r, c] = 0.0
    for c in range(nu):
        pivot = lam[c, c]
        for k in range(c):
            pivot -= low[c, k] * low[c, k]
        if not pivot > 0.0 or not np.isfinite(pivot):
            return False
        low[c, c] = math.sqrt(pivot)
        for r in range(c + 1, nu):
            total = lam[r, c]
            for k in range(c):
                total -= low[r, k] * low[c, k]
            low[r, c] = total / low[c, c]
                                              # L^-1, lower, by forward substitution
    for c in range(nu):
        inv[c, c] = 1.0 / low[c, c]
        for r in range(c + 1, nu):
            total = 0.0
            for k in range(c, r):
                total -= low[r, k] * inv[k, c]
            inv[r, c] = total / low[r, r]
    for r in range(nu):
        for c in range(nu):
            root[r, c] = inv[c, r] * _HALF_ROOT
            factor[r, c] = low[c, r] * _ROOT
    for c in range(nz):
        for r in range(nu):                   # L^-1 cross
            total = 0.0
            for k in range(r + 1):
                total += inv[r, k] * cross[k, c]
            gain[r, c] = total
        for r in range(nu):                   # L^-T (L^-1 cross): row r reads rows k >= r, not yet rewritten
            total = 0.0
            for k in range(r, nu):
                total += inv[k, r] * gain[k, c]
            gain[r, c] = total
    return True


@kernel
def _closed_loop_columns(a, b, a_entries, a_counts, b_entries, b_counts, gains, roots, inverse):
    """G's row blocks in order: block i = [-K_i X_i, root_i, 0] with X_i (nz, i nu) the columns
    Phi_cl(i, j+1) B_j root_j, j < i, carried forward by X_{i+1} = [A_i X_i + B_i (-K_i X_i),
    B_i root_i] (-K_i X_i is block i's first columns), a row at a time (unit stride)."""
    hc, nu, nz = gains.shape
    n = hc * nu
    columns, carried = np.zeros((nz, n)), np.zeros((nz, n))
    for i in range(hc):
        reach = i * nu
        block = inverse[reach:reach + nu]
        for r in range(nu):
            row = block[r]
            for c in range(n):
                row[c] = 0.0
            for k in range(nz):
                factor, source = -gains[i, r, k], columns[k]
                for c in range(reach):
                    row[c] += factor * source[c]
            for c in range(nu):
                row[reach + c] = roots[i, r, c]
        if i == hc - 1:
            break
        for r in range(nz):
            row = carried[r]
            for c in range(reach + nu):
                row[c] = 0.0
        for e in range(a_counts[i]):
            r, k = a_entries[i, e, 0], a_entries[i, e, 1]
            factor, row, source = a[i, r, k], carried[r], columns[k]
            for c in range(reach):
                row[c] += factor * source[c]
        for e in range(b_counts[i]):           # B_i [-K_i X_i, root_i]: block i's rows, to reach + nu
            r, k = b_entries[i, e, 0], b_entries[i, e, 1]
            factor, row, source = b[i, r, k], carried[r], block[k]
            for c in range(reach + nu):
                row[c] += factor * source[c]
        columns, carried = carried, columns
