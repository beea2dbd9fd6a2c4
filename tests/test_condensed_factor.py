"""mpc.condensed_factor (G with G^-T G^-1 = H by stages) against numpy's Cholesky of the dense
condensed Hessian, and the DAQP backend given it against the backend factoring H itself.

The reference: H from numpy's Gamma' W Gamma + Rbar (Gamma by stepping the model), and the
factor with the same shape as the kernel's, F = Jb R Jb with Jb the block reversal and R
numpy's Cholesky factor of Jb H Jb (upper): block lower triangular with upper triangular
diagonal blocks of positive diagonal, which makes it unique; G_ref = F^-1.

Tolerances: a backward-stable factorisation of H (Cholesky, the Riccati recursion) has a
relative error ~ n eps cond(H) in the factor and its inverse (first order, constant 1);
measured here 100-1000x below that.
"""

from __future__ import annotations

import numpy as np
import pytest

from mpc.condensed import QpBuilder, constraint_matrix
from mpc.condensed_factor import inverse_factor_by_stages
from mpc.solvers import make_backend

EPS = np.finfo(float).eps


def _ltv(rng, *, hp, nz, nu, zeros=0.6):
    """A_i near identity with most off-diagonal entries zero (as the Jacobians), B_i random
    with zeros too."""
    a = 0.15 * rng.standard_normal((hp, nz, nz)) * (rng.random((hp, nz, nz)) > zeros) + np.eye(nz)
    b = rng.standard_normal((hp, nz, nu)) * (rng.random((hp, nz, nu)) > zeros / 2)
    return a, b


def _dense_hessian_gradient(a, b, weights, r_diag, z0, *, hc):
    """H = 2 (Gamma' W Gamma + Rbar) and f = 2 Gamma' W Phi z0 in numpy, Gamma and Phi by
    stepping z(i+1) = A_i z(i) + B_i u(min(i, hc-1))."""
    hp, nz, nu = b.shape
    n = hc * nu
    gamma, free = np.zeros((hp, nz, n)), np.zeros((hp, nz))
    block, state = np.zeros((nz, n)), z0
    for i in range(hp):
        block, state = a[i] @ block, a[i] @ state
        j = min(i, hc - 1)
        block[:, j * nu:(j + 1) * nu] += b[i]
        gamma[i], free[i] = block, state
    gamma, weight = gamma.reshape(hp * nz, n), np.diag(weights.ravel())
    return (2.0 * (gamma.T @ weight @ gamma + np.diag(np.tile(r_diag, hc))),
            2.0 * gamma.T @ weight @ free.ravel())


def _reference_inverse_factor(hessian, *, nu):
    n = hessian.shape[0]
    order = np.arange(n).reshape(-1, nu)[::-1].ravel()          # Jb: the blocks reversed
    upper = np.linalg.cholesky(hessian[np.ix_(order, order)]).T
    factor = np.empty_like(upper)
    factor[np.ix_(order, order)] = upper
    return np.linalg.inv(factor)


@pytest.mark.parametrize("hp,hc,nz,nu", [(24, 19, 6, 3), (10, 1, 4, 2), (7, 7, 6, 3), (5, 4, 3, 2), (40, 35, 6, 3)])
def test_inverse_factor_is_numpys_cholesky_of_the_dense_hessian(hp, hc, nz, nu, rng):
    a, b = _ltv(rng, hp=hp, nz=nz, nu=nu)
    weights = rng.uniform(0.1, 10.0, (hp, nz))
    r_diag = rng.uniform(0.1, 10.0, nu)
    z0 = rng.standard_normal(nz)
    inverse, linear = np.full((hc * nu, hc * nu), np.nan), np.full(hc * nu, np.nan)
    assert inverse_factor_by_stages(a, b, weights, r_diag, z0, inverse, linear)
    hessian, gradient = _dense_hessian_gradient(a, b, weights, r_diag, z0, hc=hc)
    n, cond = hc * nu, np.linalg.cond(hessian)
    tolerance = n * EPS * cond
    assert np.abs(inverse.T @ hessian @ inverse - np.eye(n)).max() <= tolerance
    reference = _reference_inverse_factor(hessian, nu=nu)
    assert np.abs(inverse - reference).max() <= tolerance * np.abs(reference).max()
    # G' f from the stages against numpy's product with the dense f: the factor's relative
    # error, carried through |G'| |f|.
    assert np.all(np.abs(linear - reference.T @ gradient) <= tolerance * (np.abs(reference.T) @ np.abs(gradient)))
    for i in range(hc):      # block lower triangular, exactly: the blocks right of the diagonal are zeros
        rows = inverse[i * nu:(i + 1) * nu]
        assert not rows[:, (i + 1) * nu:].any()
        assert not np.tril(rows[:, i * nu:(i + 1) * nu], -1).any()


def test_inverse_factor_refuses_what_is_not_finite_or_not_positive_definite(rng):
    hp, hc, nz, nu = 8, 5, 4, 2
    a, b = _ltv(rng, hp=hp, nz=nz, nu=nu)
    weights, r_diag, z0 = np.ones((hp, nz)), np.ones(nu), np.ones(nz)
    inverse, linear = np.empty((hc * nu, hc * nu)), np.empty(hc * nu)
    for array, where in ((a, (3, 1, 2)), (b, (6, 0, 1))):
        for bad in (np.nan, np.inf):
            spoilt = array.copy()
            spoilt[where] = bad
            args = (spoilt, b) if array is a else (a, spoilt)
            assert not inverse_factor_by_stages(*args, weights, r_diag, z0, inverse, linear)
    # An input that moves nothing and costs nothing: H singular.
    assert not inverse_factor_by_stages(a, np.zeros_like(b), weights, np.array([1.0, 0.0]), z0, inverse, linear)


@pytest.mark.parametrize("hp,hc", [(24, 19), (12, 7), (6, 1)])
def test_daqp_given_the_factor_solves_as_it_does_from_the_hessian(hp, hc, rng):
    """The same QPs through two DAQP backends, one handed QpBuilder.least_distance's G and G' f
    and one factoring build's H (LAPACK): the same bounds, the same active sets, and answers
    to the rounding of two exact solutions of the same equality-constrained problem,
    n eps cond(H) |x| (DAQP stops on the active set, not on a tolerance of x)."""
    nz, nu = 6, 3
    q, p, r = rng.uniform(0.1, 10.0, nz), rng.uniform(0.1, 10.0, nz), rng.uniform(0.1, 10.0, nu)
    limits = dict(u_min=-np.full(nu, 0.3), u_max=np.full(nu, 0.3), rate_min_per_step=-np.full(nu, 0.05),
                  rate_max_per_step=np.full(nu, 0.05))
    builder = QpBuilder(hp=hp, hc=hc, q_diag=q, p_diag=p, r_diag=r, **limits)
    given, own = (make_backend("daqp", constraint_matrix(hc=hc, nu=nu)) for _ in range(2))
    active = 0
    for _ in range(20):
        a, b = _ltv(rng, hp=hp, nz=nz, nu=nu)
        arguments = dict(a=a, b=b, z0_error=rng.standard_normal(nz), u_ref=0.1 * rng.standard_normal((hp, nu)),
                         u_prev=0.1 * rng.standard_normal(nu))
        problem = builder.least_distance(**arguments)
        assert problem is not None
        first = given.solve_least_distance(inverse_factor=problem.inverse_factor, linear=problem.linear,
                                           lower=problem.lower.copy(), upper=problem.upper.copy())
        bounds = problem.lower.copy(), problem.upper.copy()
        qp = builder.build(**arguments)
        assert np.array_equal(qp.lower, bounds[0]) and np.array_equal(qp.upper, bounds[1])
        second = own.solve(qp.hessian, qp.gradient, qp.lower, qp.upper)
        assert first.ok and second.ok
        np.testing.assert_array_equal(given._sense, own._sense)
        active += int(np.count_nonzero(given._sense))
        tolerance = hc * nu * EPS * np.linalg.cond(qp.hessian) * np.abs(second.x).max()
        assert np.abs(first.x - second.x).max() <= tolerance
    assert active > 0       # the limits bind: the warm starts and shifted bounds are exercised
