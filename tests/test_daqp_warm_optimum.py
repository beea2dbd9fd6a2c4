"""The DAQP backend's warm start's own optimum (mpc.solvers.daqp_backend, its section "the warm
start's own optimum"): the compiled kernel against a numpy reference, its refusals, and the
backend against DAQP alone along sequences of QPs where the warm set is right, wrong and
degenerate.

The numpy reference solves the same equality-constrained least-distance problem, M_S w = b_S
with w = M_S' mu, by numpy's dense solve of the Gram system (LAPACK's LU, not the kernel's
Cholesky). Both are backward stable, so their x differ by ~ n eps cond(M_S M_S') relative
to the size of x and the rows (first order); the problems here have cond(M_S M_S') below 1e4
(asserted), so RTOL = 1e-9 is 1e-9 / (16 * 2.2e-16 * 1e4) ~ 30 times that bound. DAQP alone
solves the same system its own way (its rows normalised, an LDL' factor): the same bound.
"""

from __future__ import annotations

import numpy as np
import pytest

import mpc.solvers.daqp_backend as daqp_backend
from mpc.condensed import constraint_matrix
from mpc.solvers import make_backend

daqp = pytest.importorskip("daqp")

RTOL = 1e-9
N, LAG = 16, 2      # hc 8, nu 2


def _rows(inverse, lag):
    """[G; D G] as _least_distance_rows makes it (row j of D G: G's row j less row j - lag)."""
    return np.vstack([inverse, inverse[:lag], inverse[lag:] - inverse[:-lag]])


def _difference(lag, n):
    return np.eye(n) - np.eye(n, k=-lag)


def _reference(inverse, lag, linear, lower, upper, sense):
    """(optimal, x, cond): the warm set's equality solution in numpy and whether it passes the
    KKT conditions (every inactive row of [I; D] x within bounds, each multiplier's sign)."""
    n = inverse.shape[0]
    rows = _rows(inverse, lag)
    free = -inverse @ linear
    shift = np.concatenate([free, _difference(lag, n) @ free])
    active = np.flatnonzero(sense)
    bound = np.where(sense[active] == 3, lower[active], upper[active]) - shift[active]
    gram = rows[active] @ rows[active].T
    mu = np.linalg.solve(gram, bound) if len(active) else np.zeros(0)
    x = inverse @ (rows[active].T @ mu) + free
    values = np.concatenate([x, _difference(lag, n) @ x])
    inactive = sense == 0
    within = np.all((lower[inactive] <= values[inactive]) & (values[inactive] <= upper[inactive]))
    signs = np.all(np.where(sense[active] == 1, -mu > 0, -mu < 0))
    return bool(within and signs), x, (np.linalg.cond(gram) if len(active) else 1.0)


def _kernel(inverse, lag, linear, lower, upper, sense):
    """(taken, x, rows): the kernel's answer and the rows it leaves where it does not take one."""
    n = inverse.shape[0]
    work = daqp_backend._WarmWork(n, rows=2 * n)
    rows, x = np.full((2 * n, n), np.nan), np.empty(n)
    taken = daqp_backend._warm_optimum_or_problem(inverse, lag, linear, lower, upper, sense, rows, x, work.vectors,
                                                  work.squares, work.active, work.extent)
    return taken, x, rows


def _factor(rng, shape):
    """A well-conditioned G: "upper" triangular (LAPACK's R^-1: every row reaches the last
    column) or "lower" (as G by stages, block lower triangular: row i ends at column i, so the
    kernel's sums stop at each row's extent)."""
    part = np.triu if shape == "upper" else np.tril
    return part(rng.standard_normal((N, N)), 1 if shape == "upper" else -1) * 0.3 + np.diag(rng.uniform(0.5, 1.5, N))


def _optimal_problem(rng, active, signs, shape="upper"):
    """A QP whose optimal active set is `active` (row indices of [I; D]) with multipliers of
    `signs` (+1: at its upper bound, -1: at its lower one, 0: a zero multiplier at its upper
    bound): G (_factor's shape), linear, lower, upper and the sense marking that set."""
    n = N
    inverse = _factor(rng, shape)
    rows = _rows(inverse, LAG)
    lam = np.asarray(signs, dtype=float) * rng.uniform(0.5, 2.0, len(active))
    w = -rows[active].T @ lam
    free = 2.0 * rng.standard_normal(n)
    linear = np.linalg.solve(inverse, -free)
    free = -inverse @ linear
    shift = np.concatenate([free, _difference(LAG, n) @ free])
    values = rows @ w + shift
    lower, upper = values - rng.uniform(0.1, 1.0, 2 * n), values + rng.uniform(0.1, 1.0, 2 * n)
    sense = np.zeros(2 * n, dtype=np.int32)
    for r, sign in zip(active, signs):
        if sign < 0:
            lower[r], sense[r] = values[r], 3
        else:
            upper[r], sense[r] = values[r], 1
    return inverse, linear, lower, upper, sense


@pytest.mark.parametrize("shape", ["upper", "lower"])
@pytest.mark.parametrize("active, signs", [([], []), ([0], [1]), ([3, 20], [-1, 1]),
                                           ([1, 5, 9, 19, 22, 30], [1, -1, 1, -1, -1, 1])])
def test_the_optimal_warm_set_gives_numpys_equality_solution(rng, active, signs, shape):
    inverse, linear, lower, upper, sense = _optimal_problem(rng, active, signs, shape)
    optimal, expected, cond = _reference(inverse, LAG, linear, lower, upper, sense)
    assert optimal and cond < 1e4
    taken, x, rows = _kernel(inverse, LAG, linear, lower, upper, sense)
    assert taken
    np.testing.assert_allclose(x, expected, rtol=0, atol=RTOL * max(1.0, np.abs(expected).max()))
    assert np.isnan(rows).all()          # DAQP's rows not made where it is not called


def _refused(inverse, linear, lower, upper, sense):
    taken, _, rows = _kernel(inverse, LAG, linear, lower, upper, sense)
    assert not taken
    np.testing.assert_array_equal(rows, _rows(inverse, LAG))      # DAQP's problem made instead


def test_a_wrong_warm_set_is_left_to_daqp(rng):
    """A multiplier of the wrong sign (a row marked at its lower bound that the optimum holds
    at its upper), an inactive row out of its bounds (a needed row not marked), an empty set
    whose free optimum is infeasible."""
    inverse, linear, lower, upper, sense = _optimal_problem(rng, [2, 19], [1, -1])
    wrong_side = sense.copy()
    wrong_side[2] = 3
    lower[2] = upper[2]          # the row's value now both bounds: only the sign is wrong
    assert not _reference(inverse, LAG, linear, lower, upper, wrong_side)[0]
    _refused(inverse, linear, lower, upper, wrong_side)
    missing = sense.copy()
    missing[19] = 0
    _refused(inverse, linear, lower, upper, missing)
    _refused(inverse, linear, lower, upper, np.zeros_like(sense))


def test_degenerate_and_unusual_sets_are_left_to_daqp(rng):
    """A zero multiplier (its sign is rounding's), dependent rows (row j and rate row j are the
    same row for j < lag), a mark that is not 0, 1 or 3, a NaN in the bounds."""
    inverse, linear, lower, upper, sense = _optimal_problem(rng, [4, 11], [1, 0])
    _refused(inverse, linear, lower, upper, sense)
    inverse, linear, lower, upper, sense = _optimal_problem(rng, [1], [1])
    dependent = sense.copy()
    dependent[N + 1] = 1
    upper[N + 1] = upper[1]
    _refused(inverse, linear, lower, upper, dependent)
    equality = sense.copy()
    equality[1] = 5
    _refused(inverse, linear, lower, upper, equality)
    lower[7] = np.nan
    _refused(inverse, linear, lower, upper, sense)


def _daqp_alone(inverse, lag, linear, lower, upper, sense):
    """DAQP on the numpy-made least-distance problem from the same warm start: (x, next sense)."""
    n = inverse.shape[0]
    free = -inverse @ linear
    shift = np.concatenate([free, _difference(lag, n) @ free])
    warm = sense.copy()
    w, _, exitflag, info = daqp.solve(None, None, _rows(inverse, lag), upper - shift, lower - shift, warm)
    assert exitflag == 1
    lam = np.asarray(info["lam"])
    return inverse @ np.asarray(w) + free, np.where(lam > 0, 1, np.where(lam < 0, 3, 0)).astype(np.int32)


@pytest.mark.parametrize("shape", ["upper", "lower"])
def test_the_backend_answers_as_daqp_alone_along_a_sequence(rng, monkeypatch, shape):
    """As in the loop: one backend along a drifting sequence (the warm set mostly right, at
    times wrong), with some rate rows held to a single value (lower == upper) and, at times, a
    row's bound set to the last optimum's value on it (a zero multiplier, or a row exactly at
    its bound left inactive). Each x equals DAQP's from the same warm start to RTOL, and the
    next warm start is DAQP's own."""
    taken = []
    kernel = daqp_backend._warm_optimum_or_problem

    def spy(*arguments):
        taken.append(kernel(*arguments))
        return taken[-1]

    monkeypatch.setattr(daqp_backend, "_warm_optimum_or_problem", spy)
    backend = make_backend("daqp", constraint_matrix(hc=N // LAG, nu=LAG))
    base = _factor(rng, shape)
    lower = np.concatenate([-np.ones(N), -0.3 * np.ones(N)])
    upper = np.concatenate([np.ones(N), 0.3 * np.ones(N)])
    lower[N + 9] = upper[N + 9] = 0.1
    lower[N + 14] = upper[N + 14] = -0.05
    target = 3.0 * rng.standard_normal(N)
    x = None
    for k in range(120):
        inverse = base * (1.0 + 0.01 * np.sin(k / 5))
        free = target * np.cos(k / 25) + 0.8 * np.sin(k / 6 + np.arange(N))
        linear = np.linalg.solve(inverse, -free)
        step_lower, step_upper = lower.copy(), upper.copy()
        if k % 10 == 5 and x is not None:
            step_upper[3] = x[3]             # the last optimum's value: weakly active, or exactly met
        sense = backend._sense.copy()
        expected, expected_sense = _daqp_alone(inverse, LAG, linear, step_lower, step_upper, sense)
        solution = backend.solve_least_distance(inverse_factor=inverse, linear=linear, lower=step_lower,
                                                upper=step_upper)
        assert solution.ok
        x = solution.x
        np.testing.assert_allclose(x, expected, rtol=0, atol=RTOL * max(1.0, np.abs(expected).max()))
        np.testing.assert_array_equal(backend._sense, expected_sense)
    assert 20 < sum(taken) < len(taken) - 20       # both ways taken, often
