"""The condensed QP (mpc.condensed) and its solver backends (mpc.solvers).

Prediction matrices against stepping the error model forward; the QP cost against the cost
summed directly; the constraint rows against the input and rate limits; and the known answer
of docs/design.md: unconstrained, with Hc = Hp and a DARE terminal cost, the MPC's first move is the
LQR gain's and its optimal cost is the LQR cost.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

from mpc.condensed import QpBuilder, build_qp, condense_prediction, constraint_matrix
from mpc.models import make_model
from mpc.solvers import OsqpBackend, OsqpSettings, QpStatus, UnknownSolverError, make_backend

TS_S = 0.03


def _random_ltv(rng: np.random.Generator, *, hp: int, nz: int, nu: int):
    """Random A_i near identity (so 24 steps do not blow up) and random B_i."""
    a = np.eye(nz) + 0.15 * rng.standard_normal((hp, nz, nz))
    b = rng.standard_normal((hp, nz, nu))
    return a, b


def _step_forward(a, b, z0, u_seq, *, hc):
    """z(i+1) = A_i z(i) + B_i u(min(i, hc-1)); returns [z(1); ...; z(hp)] as (hp, nz)."""
    z, out = z0, []
    for i in range(len(a)):
        z = a[i] @ z + b[i] @ u_seq[min(i, hc - 1)]
        out.append(z)
    return np.array(out)


@pytest.mark.parametrize("hp,hc", [(24, 19), (10, 1), (7, 7), (5, 4)])
def test_condensed_prediction_equals_stepping_the_model(hp, hc, rng):
    nz, nu = 6, 3
    a, b = _random_ltv(rng, hp=hp, nz=nz, nu=nu)
    phi, gamma = condense_prediction(a, b, hc=hc)
    assert phi.shape == (hp * nz, nz) and gamma.shape == (hp * nz, hc * nu)
    for _ in range(5):
        z0 = rng.standard_normal(nz)
        u_seq = rng.standard_normal((hc, nu))
        stepped = _step_forward(a, b, z0, u_seq, hc=hc)
        condensed = (phi @ z0 + gamma @ u_seq.ravel()).reshape(hp, nz)
        scale = np.max(np.abs(stepped))
        np.testing.assert_allclose(condensed, stepped, rtol=1e-10, atol=1e-10 * scale)


def test_condense_prediction_rejects_bad_hc(rng):
    a, b = _random_ltv(rng, hp=5, nz=4, nu=2)
    with pytest.raises(ValueError, match=r"^hc: must satisfy 1 <= hc <= hp \(5\), got 6$"):
        condense_prediction(a, b, hc=6)
    with pytest.raises(ValueError, match=r"^hc: must satisfy 1 <= hc <= hp \(5\), got 0$"):
        condense_prediction(a, b, hc=0)


def _direct_cost(a, b, z0, u_seq, *, hc, q, p, r):
    """sum_{i=1}^{hp-1} z'Qz + z(hp)' P z(hp) + sum_j u'Ru, summed step by step."""
    z = _step_forward(a, b, z0, u_seq, hc=hc)
    cost = sum(zi @ (q * zi) for zi in z[:-1]) + z[-1] @ (p * z[-1])
    return cost + sum(uj @ (r * uj) for uj in u_seq)


def _bounds_kwargs(nu):
    return dict(u_ref=np.zeros((1, nu)), u_prev=np.zeros(nu), u_min=-np.ones(nu), u_max=np.ones(nu),
                rate_min_per_step=-np.ones(nu), rate_max_per_step=np.ones(nu))


def _random_qp(rng, *, hp: int, hc: int, unweighted: int, zeros: float = 0.0):
    """A random LTV error model (nz 6, nu 3; that share of A's entries zero), weights with the
    last `unweighted` states unweighted, z0, and build_qp's QP of it: (a, b, z0, q, p, r, qp)."""
    nz, nu = 6, 3
    a, b = _random_ltv(rng, hp=hp, nz=nz, nu=nu)
    a[rng.uniform(size=a.shape) < zeros] = 0.0
    q, p, r = rng.uniform(0.1, 10.0, nz), rng.uniform(0.1, 10.0, nz), rng.uniform(0.1, 10.0, nu)
    q[nz - unweighted:], p[nz - unweighted:] = 0.0, 0.0
    z0 = rng.standard_normal(nz)
    kw = _bounds_kwargs(nu)
    kw["u_ref"] = np.zeros((hp, nu))
    return a, b, z0, q, p, r, build_qp(a=a, b=b, z0_error=z0, hc=hc, q_diag=q, p_diag=p, r_diag=r, **kw)


@pytest.mark.parametrize("hp,hc,unweighted", [(12, 8, 0), (40, 35, 0), (60, 26, 0), (60, 55, 2), (12, 8, 2)])
def test_qp_cost_equals_the_summed_cost(hp, hc, unweighted, rng):
    """1/2 U'HU + f'U + J(0) == J(U) for random U, with Q on steps 1..hp-1 and P on step hp;
    the last `unweighted` states carry no weight (a lag model's states)."""
    nu = 3
    a, b, z0, q, p, r, qp = _random_qp(rng, hp=hp, hc=hc, unweighted=unweighted)
    np.testing.assert_allclose(qp.hessian, qp.hessian.T, rtol=0, atol=1e-12 * np.abs(qp.hessian).max())
    zero_cost = _direct_cost(a, b, z0, np.zeros((hc, nu)), hc=hc, q=q, p=p, r=r)
    for _ in range(5):
        u_seq = rng.standard_normal((hc, nu))
        x = u_seq.ravel()
        direct = _direct_cost(a, b, z0, u_seq, hc=hc, q=q, p=p, r=r)
        assert 0.5 * x @ qp.hessian @ x + qp.gradient @ x + zero_cost == pytest.approx(direct, rel=1e-10)


def _numpy_qp(a, b, z0, *, hc, q, p, r):
    """Phi, Gamma, H and f in plain numpy from their definitions: Gamma's columns are the
    model stepped forward from each unit input error, H = 2 (Gamma' W Gamma + Rbar); and the
    scales of H and f that rounding may move, below."""
    hp, nz, nu = b.shape
    n = hc * nu

    def condensed(a, b):
        phi = np.stack([_step_forward(a, 0.0 * b, e, np.zeros((hc, nu)), hc=hc).ravel() for e in np.eye(nz)], axis=1)
        gamma = np.stack([_step_forward(a, b, np.zeros(nz), e.reshape(hc, nu), hc=hc).ravel() for e in np.eye(n)],
                         axis=1)
        return phi, gamma

    phi, gamma = condensed(a, b)
    weights = np.concatenate([np.tile(q, hp - 1), p])
    hessian = 2.0 * (gamma.T @ (weights[:, None] * gamma) + np.diag(np.tile(r, hc)))
    gradient = 2.0 * gamma.T @ (weights * (phi @ z0))
    # What rounding may move an entry by, in whatever order and grouping the products are
    # summed: a few hundred eps of the sum of the |terms| of all its products, which is the
    # same definitions evaluated with |A|, |B|, |z0|.
    phi_abs, gamma_abs = condensed(np.abs(a), np.abs(b))
    scale_h = 2.0 * (gamma_abs.T @ (weights[:, None] * gamma_abs) + np.diag(np.tile(r, hc)))
    scale_f = 2.0 * gamma_abs.T @ (weights * (phi_abs @ np.abs(z0)))
    return phi, gamma, hessian, gradient, scale_h, scale_f


@pytest.mark.parametrize("hp,hc,unweighted,zeros", [(24, 19, 0, 0.0), (60, 55, 0, 0.0), (10, 1, 0, 0.0),
                                                    (7, 7, 0, 0.0), (12, 8, 2, 0.0), (2, 1, 0, 0.0), (1, 1, 0, 0.0),
                                                    (24, 19, 0, 0.6), (12, 8, 2, 0.6)])
def test_compiled_condensing_equals_the_numpy_definitions(hp, hc, unweighted, zeros, rng):
    """mpc.condensed's kernels (Phi, Gamma by stages; H, f by the backward recursion over the
    cost-to-go) against _numpy_qp. Tolerance: both sum the same products in other orders and
    groupings (the recursion through P_i = W_i + A' P_{i+1} A, ~hp nz terms a product chain),
    so an entry may differ by a few hundred roundings of the sum of its |terms|; 1e-13 of
    that sum (~450 eps) bounds it. A changed formula moves entries by their own size.
    `zeros`: that share of A's entries set to zero, as in the Jacobians (the kernels skip them)."""
    a, b, z0, q, p, r, qp = _random_qp(rng, hp=hp, hc=hc, unweighted=unweighted, zeros=zeros)
    phi, gamma, hessian, gradient, scale_h, scale_f = _numpy_qp(a, b, z0, hc=hc, q=q, p=p, r=r)
    np.testing.assert_allclose(qp.phi, phi, rtol=0, atol=1e-13 * np.abs(phi).max())
    np.testing.assert_allclose(qp.gamma, gamma, rtol=0, atol=1e-13 * np.abs(gamma).max())
    assert np.all(np.abs(qp.hessian - hessian) <= 1e-13 * scale_h)
    assert np.all(np.abs(qp.gradient - gradient) <= 1e-13 * scale_f)
    np.testing.assert_array_equal(qp.hessian, qp.hessian.T)   # mirrored: symmetric to the bit


@pytest.mark.parametrize("hp,hc", [(24, 19), (10, 1), (7, 7)])
def test_predicted_states_are_the_reference_plus_phi_z0_plus_gamma_x(hp, hc, rng):
    """QpBuilder.predict (the error model stepped by a kernel) against reference + Phi z0 +
    Gamma x in plain numpy (_numpy_qp). Tolerance: the same terms summed in another grouping
    (stage by stage against whole rows of Gamma), so 1e-13 of the sum of the |terms| (~450
    eps) bounds the difference; a wrong stage or input block moves entries by their size."""
    nz, nu = 6, 3
    a, b = _random_ltv(rng, hp=hp, nz=nz, nu=nu)
    z0, x = rng.standard_normal(nz), rng.standard_normal(hc * nu)
    reference = rng.standard_normal((hp + 1, nz))
    limits = {key: value for key, value in _bounds_kwargs(nu).items() if key not in ("u_ref", "u_prev")}
    builder = QpBuilder(hp=hp, hc=hc, q_diag=np.ones(nz), p_diag=np.ones(nz), r_diag=np.ones(nu), **limits)
    builder.build(a=a, b=b, z0_error=z0, u_ref=np.zeros((hp, nu)), u_prev=np.zeros(nu))
    out = np.full((hp + 1, nz), 7.0)
    builder.predict(z0_error=z0, x=x, reference_states=reference, out=out)
    phi, gamma, *_ = _numpy_qp(a, b, z0, hc=hc, q=np.ones(nz), p=np.ones(nz), r=np.ones(nu))
    expected = reference[1:] + (phi @ z0 + gamma @ x).reshape(hp, nz)
    scale = np.abs(reference[1:]) + (np.abs(phi) @ np.abs(z0) + np.abs(gamma) @ np.abs(x)).reshape(hp, nz)
    assert np.all(np.abs(out[1:] - expected) <= 1e-13 * scale)
    np.testing.assert_array_equal(out[0], 7.0)


def test_a_non_finite_jacobian_fails_the_qp_as_numpy_products_would(rng):
    """The kernels skip A's zero entries only while A and B are finite: with a NaN in one A_i
    (a Jacobian at rest, 0/0), 0 * NaN is NaN in their products as in numpy's, so the NaN
    spreads through Gamma's later rows (within where stepping the model with numpy makes it
    NaN: an input block's first stage is B_i itself, not A_i 0 + B_i), H carries NaN and the
    QP fails, as the numpy definitions' H would make it."""
    hp, hc, nz, nu = 12, 8, 6, 3
    a, b = _random_ltv(rng, hp=hp, nz=nz, nu=nu)
    a[rng.uniform(size=a.shape) < 0.6] = 0.0
    a[4, 4, 0] = np.nan
    kw = _bounds_kwargs(nu)
    kw["u_ref"] = np.zeros((hp, nu))
    ones = np.ones(nz)
    with np.errstate(invalid="ignore"):
        qp = build_qp(a=a, b=b, z0_error=rng.standard_normal(nz), hc=hc, q_diag=ones, p_diag=ones,
                      r_diag=np.ones(nu), **kw)
        _, gamma, hessian, *_ = _numpy_qp(a, b, np.zeros(nz), hc=hc, q=ones, p=ones, r=np.ones(nu))
    nan = np.isnan(qp.gamma)
    assert np.all(np.isnan(gamma)[nan]) and nan[5 * nz:].sum() > nan.size // 4   # from stage 5 on, widely
    assert np.isnan(qp.hessian).any() and np.isnan(hessian).any()
    solution = make_backend("daqp", constraint_matrix(hc=hc, nu=nu)).solve(qp.hessian, qp.gradient, qp.lower,
                                                                           qp.upper)
    assert not solution.ok


def test_constraint_rows_are_the_input_and_rate_limits(rng):
    """[I; D] x against lower/upper is exactly u_min <= u <= u_max and dmin <= u(j)-u(j-1) <= dmax
    for the absolute inputs u = x + u_ref, with u(-1) = u_prev."""
    hp, hc, nz, nu = 8, 5, 4, 2
    a, b = _random_ltv(rng, hp=hp, nz=nz, nu=nu)
    u_ref = rng.uniform(-0.1, 0.1, (hp, nu))
    u_prev = np.array([0.5, -0.05])
    u_min, u_max = np.array([-2.45, -0.24]), np.array([2.45, 0.24])
    rate_min, rate_max = np.array([-0.027, -0.0045]), np.array([0.027, 0.0045])
    qp = build_qp(a=a, b=b, z0_error=np.zeros(nz), hc=hc, q_diag=np.ones(nz), p_diag=np.ones(nz),
                  r_diag=np.ones(nu), u_ref=u_ref, u_prev=u_prev, u_min=u_min, u_max=u_max,
                  rate_min_per_step=rate_min, rate_max_per_step=rate_max)
    rows = constraint_matrix(hc=hc, nu=nu)
    assert rows.shape == (2 * hc * nu, hc * nu)
    u_abs = rng.uniform(-3.0, 3.0, (hc, nu))
    x = (u_abs - u_ref[:hc]).ravel()
    ax = rows @ x
    rates = np.diff(np.vstack([u_prev, u_abs]), axis=0)
    expected_lower_slack = np.concatenate([(u_abs - u_min).ravel(), (rates - rate_min).ravel()])
    expected_upper_slack = np.concatenate([(u_max - u_abs).ravel(), (rate_max - rates).ravel()])
    np.testing.assert_allclose(ax - qp.lower, expected_lower_slack, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qp.upper - ax, expected_upper_slack, rtol=0, atol=1e-12)


# --- the LQR known answer --------------------------------------------------------------------

CASES = [
    pytest.param("kinematic", False, (1, 2000, 100, 100), (1, 1), id="kinematic-2ws"),
    pytest.param("kinematic", True, (1, 500, 100, 100), (1, 1, 10000), id="kinematic-4ws"),
    pytest.param("dynamic", False, (1, 2000, 100, 100, 10, 0.1), (1, 1), id="dynamic-2ws"),
    pytest.param("dynamic", True, (1, 2000, 100, 100, 10, 0.1), (1, 1, 10000), id="dynamic-4ws"),
]
HP = 24
VX_MPS = 13.89
UNBOUNDED = 1e9


def _straight_line_model(kind, four_ws, params):
    """A, B of the model linearised on a straight reference along +X at constant speed."""
    model = make_model(kind, params=params, four_wheel_steering=four_ws)
    nz, nu = len(model.state_names), len(model.input_names)
    z_ref = np.zeros(nz)
    z_ref[0] = VX_MPS
    a, b = model.jacobians(z_ref, np.zeros(nu), ts_s=TS_S)
    return a, b


def _full_p_qp(a, b, *, q, p_full, r, z0):
    """H, f and the constant of 1/2 U'HU + f'U + c for Hc = Hp with a full terminal matrix P."""
    hp = HP
    phi, gamma = condense_prediction(np.repeat(a[None], hp, 0), np.repeat(b[None], hp, 0), hc=hp)
    qbar = scipy.linalg.block_diag(*([np.diag(q)] * (hp - 1) + [p_full]))
    hessian = 2.0 * (gamma.T @ qbar @ gamma + np.kron(np.eye(hp), np.diag(r)))
    gradient = 2.0 * gamma.T @ qbar @ phi @ z0
    constant = z0 @ phi.T @ qbar @ phi @ z0
    return hessian, gradient, constant


def _lqr(a, b, q, r):
    p_full = scipy.linalg.solve_discrete_are(a, b, np.diag(q), np.diag(r))
    gain = np.linalg.solve(np.diag(r) + b.T @ p_full @ b, b.T @ p_full @ a)
    return p_full, gain


@pytest.mark.parametrize("kind,four_ws,q,r", CASES)
def test_unconstrained_mpc_with_dare_terminal_cost_is_lqr(kind, four_ws, q, r, params, rng):
    """daqp (exact active-set): first move == -K z0 (rtol 1e-6) and cost == z0'(P - Q)z0
    (the LQR value minus the unweighted stage 0)."""
    a, b = _straight_line_model(kind, four_ws, params)
    q, r = np.asarray(q, float), np.asarray(r, float)
    p_full, gain = _lqr(a, b, q, r)
    nz, nu = b.shape
    backend = make_backend("daqp", constraint_matrix(hc=HP, nu=nu))
    n = HP * nu
    for _ in range(3):
        # A small error: 5 cm lateral, 0.01 rad heading, 0.1 m/s speed (and some slip if dynamic).
        z0 = np.array([0.1, 0.01, 0.02, 0.05, 0.02, 0.01])[:nz] * rng.uniform(-1.0, 1.0, nz)
        hessian, gradient, constant = _full_p_qp(a, b, q=q, p_full=p_full, r=r, z0=z0)
        sol = backend.solve(hessian, gradient, -UNBOUNDED * np.ones(2 * n), UNBOUNDED * np.ones(2 * n))
        assert sol.status is QpStatus.SOLVED and sol.ok
        np.testing.assert_allclose(sol.x[:nu], -gain @ z0, rtol=1e-6, atol=1e-12)
        # Every later move is the same gain on the predicted state (Riccati is stationary).
        z1 = a @ z0 + b @ sol.x[:nu]
        np.testing.assert_allclose(sol.x[nu:2 * nu], -gain @ z1, rtol=1e-6, atol=1e-12)
        cost = 0.5 * sol.x @ hessian @ sol.x + gradient @ sol.x + constant
        assert cost == pytest.approx(z0 @ (p_full - np.diag(q)) @ z0, rel=1e-6)


@pytest.mark.parametrize("kind,four_ws,q,r", CASES)
def test_osqp_backend_agrees_with_lqr_at_default_tolerances(kind, four_ws, q, r, params, rng):
    """OSQP (eps 1e-5, no polishing): first move within 1e-4 |K z0| + 1e-6 (measured ~3e-8)."""
    a, b = _straight_line_model(kind, four_ws, params)
    q, r = np.asarray(q, float), np.asarray(r, float)
    p_full, gain = _lqr(a, b, q, r)
    nz, nu = b.shape
    n = HP * nu
    z0 = np.array([0.1, 0.01, 0.02, 0.05, 0.02, 0.01])[:nz] * rng.uniform(-1.0, 1.0, nz)
    hessian, gradient, _ = _full_p_qp(a, b, q=q, p_full=p_full, r=r, z0=z0)
    backend = make_backend("osqp", constraint_matrix(hc=HP, nu=nu))
    sol = backend.solve(hessian, gradient, -UNBOUNDED * np.ones(2 * n), UNBOUNDED * np.ones(2 * n))
    assert sol.status is QpStatus.SOLVED
    expected = -gain @ z0
    np.testing.assert_allclose(sol.x[:nu], expected, rtol=0, atol=1e-4 * np.abs(expected).max() + 1e-6)


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_backends_respect_active_bounds(solver, rng):
    """A QP whose optimum lies outside the box: both backends return the clipped optimum
    (H diagonal, so the constrained optimum is the clipped unconstrained one)."""
    nu, hc = 2, 3
    n = nu * hc
    hessian = np.diag(rng.uniform(1.0, 3.0, n))
    gradient = -hessian @ np.array([5.0, -5.0, 0.2, -0.2, 5.0, 0.1])
    rows = constraint_matrix(hc=hc, nu=nu)
    lower = np.concatenate([-np.ones(n), -UNBOUNDED * np.ones(n)])
    upper = np.concatenate([np.ones(n), UNBOUNDED * np.ones(n)])
    sol = make_backend(solver, rows).solve(hessian, gradient, lower, upper)
    assert sol.ok
    np.testing.assert_allclose(sol.x, [1.0, -1.0, 0.2, -0.2, 1.0, 0.1], atol=1e-4)


@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_infeasible_qp_is_reported_not_solved(solver):
    """Rate rows that contradict the bounds: status is not SOLVED and ok is False."""
    nu, hc = 1, 2
    rows = constraint_matrix(hc=hc, nu=nu)
    # u(0) in [-1, 1] but u(0) - u(-1) must be >= 5: impossible.
    lower = np.array([-1.0, -1.0, 5.0, -UNBOUNDED])
    upper = np.array([1.0, 1.0, UNBOUNDED, UNBOUNDED])
    sol = make_backend(solver, rows).solve(np.eye(2), np.zeros(2), lower, upper)
    assert sol.status is QpStatus.INFEASIBLE
    assert not sol.ok


def test_daqp_with_a_general_constraint_block_matches_osqp(rng):
    """The least-distance form (mpc.solvers.DaqpBackend) with rows [I; G], G dense and not a
    difference matrix (A R^-1 by a product, not a subtraction): the same optimum as OSQP."""
    n = 6
    m = rng.standard_normal((n, n))
    hessian = m @ m.T + np.eye(n)
    gradient = rng.standard_normal(n) * 5.0
    general = rng.standard_normal((3, n))
    rows = sp.csc_matrix(np.vstack([np.eye(n), general]))
    lower = np.concatenate([-np.ones(n), -0.5 * np.ones(3)])
    upper = np.concatenate([np.ones(n), 0.5 * np.ones(3)])
    exact = make_backend("daqp", rows).solve(hessian, gradient, lower, upper)
    osqp = OsqpBackend(rows, settings=OsqpSettings(eps_abs=1e-10, eps_rel=1e-10, max_iter=100000, polishing=True))
    reference = osqp.solve(hessian, gradient, lower, upper)
    assert exact.ok and reference.ok
    np.testing.assert_allclose(exact.x, reference.x, atol=1e-7)


@pytest.mark.parametrize("hessian", [np.diag([1.0, -1.0, 1.0, 1.0]), np.diag([1.0, np.inf, 1.0, 1.0]),
                                     np.full((4, 4), np.nan)], ids=["indefinite", "inf", "nan"])
def test_daqp_gives_no_usable_solution_for_a_hessian_it_cannot_factor(hessian):
    """Neither the least-distance form nor DAQP's own setup (the retry) solves these: the
    status is an error, or "solved" with a NaN x, which the controller counts as non_finite."""
    sol = make_backend("daqp", constraint_matrix(hc=2, nu=2)).solve(hessian, np.ones(4), -np.ones(8), np.ones(8))
    assert not sol.ok
    assert sol.status is QpStatus.NUMERICAL_ERROR or not np.all(np.isfinite(sol.x))


def test_unknown_solver_message():
    with pytest.raises(UnknownSolverError, match=r"^solver: unknown 'cvx'; accepted: osqp, daqp, quadprog, proxqp$"):
        make_backend("cvx", constraint_matrix(hc=2, nu=2))


def _drifting_sequence(rng, *, hc=8, nu=2, steps=100):
    """A slowly changing QP sequence with ~12 of 32 rows active, as in closed-loop MPC."""
    n = hc * nu
    m = rng.standard_normal((n, n))
    hessian = m @ m.T + n * np.eye(n)
    target = 2.0 * rng.standard_normal(n)
    lower = np.concatenate([-np.ones(n), -0.3 * np.ones(n)])
    upper = np.concatenate([np.ones(n), 0.3 * np.ones(n)])
    gradients = [-hessian @ (target * np.cos(k / 30) + 0.5 * np.sin(k / 7)) for k in range(steps)]
    return constraint_matrix(hc=hc, nu=nu), hessian, gradients, lower, upper


def test_daqp_warm_start_gives_the_cold_solution(rng):
    rows, hessian, gradients, lower, upper = _drifting_sequence(rng)
    warm = make_backend("daqp", rows)
    for gradient in gradients:
        a = warm.solve(hessian, gradient, lower, upper)
        b = make_backend("daqp", rows).solve(hessian, gradient, lower, upper)
        assert a.ok and b.ok
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-9)


def test_daqp_warm_start_saves_iterations(rng):
    """Measured on this sequence: current warm start 1399 iterations vs 1321 cold; with the
    lower-bound bit set (sense = 1 where lam > 0, 3 where lam < 0), 187."""
    rows, hessian, gradients, lower, upper = _drifting_sequence(rng)
    warm = make_backend("daqp", rows)
    warm_iterations = sum(warm.solve(hessian, g, lower, upper).iterations for g in gradients)
    cold_iterations = sum(make_backend("daqp", rows).solve(hessian, g, lower, upper).iterations for g in gradients)
    assert warm_iterations <= 0.5 * cold_iterations


@pytest.mark.parametrize("solver,tol", [("daqp", 1e-9), ("osqp", 1e-4)])
def test_backend_updates_between_solves(solver, tol, rng):
    """One backend, several QPs with different dense H and f (OSQP: update(Px=, q=, l=, u=) in
    upper-triangle CSC order): each solution equals the dense unconstrained optimum -H^-1 f
    (relative to |x|: OSQP's eps 1e-5 gives ~1e-6 here)."""
    nu, hc = 3, 6
    n = nu * hc
    backend = make_backend(solver, constraint_matrix(hc=hc, nu=nu))
    wide = UNBOUNDED * np.ones(2 * n)
    for _ in range(4):
        m = rng.standard_normal((n, n))
        hessian = m @ m.T + 0.5 * n * np.eye(n)       # dense: values in the wrong Px order would show
        gradient = rng.standard_normal(n) * 10.0
        sol = backend.solve(hessian, gradient, -wide, wide)
        assert sol.ok
        expected = np.linalg.solve(hessian, -gradient)
        np.testing.assert_allclose(sol.x, expected, rtol=0, atol=tol * np.abs(expected).max())


def test_ctrl_c_during_an_osqp_solve_reaches_python(rng):
    """A solve that cannot converge (eps 1e-300) is interrupted after 0.3 s: KeyboardInterrupt
    must reach the caller (the runner turns it into status 'interrupted')."""
    nu, hc = 3, 6
    n = nu * hc
    m = rng.standard_normal((n, n))
    hessian = m @ m.T + 1e-3 * np.eye(n)
    gradient = 100.0 * rng.standard_normal(n)
    lower = np.concatenate([-np.ones(n), -0.01 * np.ones(n)])
    backend = OsqpBackend(constraint_matrix(hc=hc, nu=nu),
                          settings=OsqpSettings(eps_abs=1e-300, eps_rel=0.0, max_iter=10**8))
    timer = threading.Timer(0.3, os.kill, args=(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        # Both the solve and the grace period lie inside pytest.raises, so the signal can
        # never escape to pytest itself.
        with pytest.raises(KeyboardInterrupt):
            backend.solve(hessian, gradient, lower, -lower)
            time.sleep(1.0)
    finally:
        timer.cancel()
