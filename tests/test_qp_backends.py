"""The optional QP backends (mpc.solvers: quadprog, ProxQP) against reference solutions, and
the registry's names and messages.

References: QPs with a known optimum (unconstrained: -H^-1 f; a diagonal H in a box: the
clipped optimum), scipy's bounded-variable least squares for a dense H in a box (an exact
active-set method: 1/2 x'Hx + f'x = 1/2 |R x + R^-T f|^2 + const with H = R'R), DAQP (exact,
tests/test_condensed_qp.py checks it against LQR and OSQP) with rate rows active, and an
infeasible QP. A backend whose package is absent is skipped (`pip install -e '.[qp]'`).

Tolerances: quadprog is exact (a finite active-set method in double precision): its x differs
from a reference by rounding, ~n eps cond(H); with cond(H) <= ~1e2 here, 1e-10 relative to
|x|. ProxQP stops when its primal and dual residuals are below EPS_ABS = 1e-9 (on its
preconditioned problem): x is then within ~EPS_ABS / lambda_min(H) of the optimum, and
lambda_min(H) >= 1 here, so 1e-7 leaves two orders for the preconditioner's scaling.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

import mpc.solvers.registry as registry
from mpc.condensed import constraint_matrix
from mpc.solvers import ALL_SOLVERS, QpStatus, UnknownSolverError, installed_solvers, make_backend

TOLERANCE = {"quadprog": 1e-10, "proxqp": 1e-7}
PACKAGE = {"quadprog": "quadprog", "proxqp": "proxsuite"}
UNBOUNDED = 1e9


@pytest.fixture(params=["quadprog", "proxqp"])
def solver(request) -> str:
    pytest.importorskip(PACKAGE[request.param])
    return request.param


def _dense_hessian(rng, n):
    m = rng.standard_normal((n, n))
    return m @ m.T / n + np.eye(n)       # eigenvalues in [1, ~5]


def test_unconstrained_optimum_over_updates(solver, rng):
    """One backend, several dense QPs (set up once, then updated): x = -H^-1 f each time."""
    nu, hc = 3, 6
    n = nu * hc
    backend = make_backend(solver, constraint_matrix(hc=hc, nu=nu))
    wide = UNBOUNDED * np.ones(2 * n)
    for _ in range(4):
        hessian = _dense_hessian(rng, n)
        gradient = 10.0 * rng.standard_normal(n)
        sol = backend.solve(hessian, gradient, -wide, wide)
        assert sol.ok
        expected = np.linalg.solve(hessian, -gradient)
        np.testing.assert_allclose(sol.x, expected, rtol=0, atol=TOLERANCE[solver] * np.abs(expected).max())


def test_active_box_gives_the_clipped_optimum(solver, rng):
    """H diagonal: the optimum in the box is the unconstrained one clipped (rate rows infinite:
    quadprog is given no row for an infinite bound)."""
    nu, hc = 2, 3
    n = nu * hc
    hessian = np.diag(rng.uniform(1.0, 3.0, n))
    gradient = -hessian @ np.array([5.0, -5.0, 0.2, -0.2, 5.0, 0.1])
    lower = np.concatenate([-np.ones(n), np.full(n, -np.inf)])
    upper = np.concatenate([np.ones(n), np.full(n, np.inf)])
    sol = make_backend(solver, constraint_matrix(hc=hc, nu=nu)).solve(hessian, gradient, lower, upper)
    assert sol.ok
    np.testing.assert_allclose(sol.x, [1.0, -1.0, 0.2, -0.2, 1.0, 0.1], rtol=0, atol=TOLERANCE[solver] * 5.0)


def test_dense_hessian_in_a_box_matches_scipy_bounded_least_squares(solver, rng):
    nu, hc = 3, 5
    n = nu * hc
    hessian = _dense_hessian(rng, n)
    gradient = 5.0 * rng.standard_normal(n)
    factor = scipy.linalg.cholesky(hessian)                           # H = R'R
    target = -scipy.linalg.solve_triangular(factor, gradient, trans="T")
    reference = scipy.optimize.lsq_linear(factor, target, bounds=(-0.5, 0.5), method="bvls", tol=1e-14).x
    assert np.sum(np.isclose(np.abs(reference), 0.5)) >= 3             # some bounds active
    lower = np.concatenate([np.full(n, -0.5), -UNBOUNDED * np.ones(n)])
    upper = np.concatenate([np.full(n, 0.5), UNBOUNDED * np.ones(n)])
    sol = make_backend(solver, constraint_matrix(hc=hc, nu=nu)).solve(hessian, gradient, lower, upper)
    assert sol.ok
    np.testing.assert_allclose(sol.x, reference, rtol=0, atol=TOLERANCE[solver])


def test_active_rate_rows_over_a_drifting_sequence_match_daqp(solver, rng):
    """As in the loop: one backend warm-started along a slowly changing sequence with bound and
    rate rows active; each answer equals DAQP's (exact) to the backend's tolerance."""
    nu, hc = 2, 8
    n = nu * hc
    rows = constraint_matrix(hc=hc, nu=nu)
    hessian = _dense_hessian(rng, n)
    target = 2.0 * rng.standard_normal(n)
    lower = np.concatenate([-np.ones(n), -0.3 * np.ones(n)])
    upper = np.concatenate([np.ones(n), 0.3 * np.ones(n)])
    backend, daqp = make_backend(solver, rows), make_backend("daqp", rows)
    active_rates = 0
    for k in range(40):
        gradient = -hessian @ (target * np.cos(k / 30) + 0.5 * np.sin(k / 7))
        sol, exact = backend.solve(hessian, gradient, lower, upper), daqp.solve(hessian, gradient, lower, upper)
        assert sol.ok and exact.ok
        np.testing.assert_allclose(sol.x, exact.x, rtol=0, atol=TOLERANCE[solver] * max(1.0, np.abs(exact.x).max()))
        active_rates += int(np.sum(np.isclose(np.abs(rows[n:] @ exact.x), 0.3)))
    assert active_rates > 40


def test_infeasible_qp_is_not_solved(solver):
    """u(0) in [-1, 1] and u(0) - u(-1) >= 5: quadprog says infeasible; ProxQP 0.8.0 does not
    detect it and stops at its iteration cap (MAX_ITER, proxqp_backend), also not solved."""
    rows = constraint_matrix(hc=2, nu=1)
    lower = np.array([-1.0, -1.0, 5.0, -UNBOUNDED])
    upper = np.array([1.0, 1.0, UNBOUNDED, UNBOUNDED])
    sol = make_backend(solver, rows).solve(np.eye(2), np.zeros(2), lower, upper)
    assert not sol.ok and sol.x is None
    assert sol.status is (QpStatus.INFEASIBLE if solver == "quadprog" else QpStatus.MAX_ITERATIONS)


@pytest.mark.parametrize("hessian", [np.diag([1.0, -1.0, 1.0, 1.0]), np.diag([1.0, np.inf, 1.0, 1.0]),
                                     np.diag([1.0, np.nan, 1.0, 1.0])])
def test_a_hessian_that_is_not_positive_definite_is_a_numerical_error(solver, hessian):
    """Neither backend is given such an H (ProxQP would call the non-convex one solved, with a
    wrong x, and run the NaN one to its cap)."""
    sol = make_backend(solver, constraint_matrix(hc=2, nu=2)).solve(hessian, np.ones(4), -np.ones(8), np.ones(8))
    assert sol.status is QpStatus.NUMERICAL_ERROR and not sol.ok


def test_an_equality_row_is_kept(rng):
    """lower == upper on a row: quadprog takes it as an equality (meq), not two inequalities."""
    pytest.importorskip("quadprog")
    nu, hc = 1, 3
    rows = constraint_matrix(hc=hc, nu=nu)
    lower = np.array([0.4, -1.0, -1.0, -UNBOUNDED, -UNBOUNDED, -UNBOUNDED])
    upper = np.array([0.4, 1.0, 1.0, UNBOUNDED, UNBOUNDED, UNBOUNDED])
    hessian = np.diag([1.0, 2.0, 4.0])
    sol = make_backend("quadprog", rows).solve(hessian, np.array([1.0, -1.0, 2.0]), lower, upper)
    assert sol.ok
    np.testing.assert_allclose(sol.x, [0.4, 0.5, -0.5], rtol=0, atol=1e-15)


def test_installed_solvers_are_the_importable_ones():
    expected = tuple(name for name in ALL_SOLVERS if importlib.util.find_spec(registry._MODULES[name]) is not None)
    assert installed_solvers() == expected
    assert installed_solvers()[:2] == ("osqp", "daqp")


def test_a_known_solver_that_is_not_installed_says_how_to_install_it(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(registry.importlib.util, "find_spec",
                        lambda name: None if name == "proxsuite" else real(name))
    with pytest.raises(UnknownSolverError) as error:
        make_backend("proxqp", constraint_matrix(hc=2, nu=2))
    assert str(error.value) == ("solver: 'proxqp' needs the package proxsuite, which is not installed: "
                                "pip install proxsuite (pip install -e '.[qp]')")
    assert "proxqp" not in installed_solvers()


def test_a_closed_loop_through_the_backend_commands_as_through_daqp(solver):
    """The controller with mpc.solver set to the backend (the scenario field, the registry, the
    controller's retries): 3 s of downhill_uturn on the bicycle plant give DAQP's commands, to
    100x the backend's tolerance, a margin for the loop carrying one step's difference into
    the next steps' states (the loop is stable; measured: 2e-12 for both backends)."""
    from rcvsim.inputs.scenario import load_scenario  # noqa: PLC0415 - the loop, above mpc
    from rcvsim.pipeline.session import simulate  # noqa: PLC0415

    runs = {name: simulate(scenario=load_scenario("downhill_uturn", overrides=[f"mpc.solver={name}", "duration_s=3"]),
                           controller="dynamic-4ws", plant="bicycle") for name in (solver, "daqp")}
    assert runs[solver].status == runs["daqp"].status and runs[solver].metrics["qp_failures"] == 0
    for column in ("cmd_ax_mps2", "cmd_steer_front_rad", "cmd_steer_rear_rad"):
        np.testing.assert_allclose(runs[solver].trace.column(column), runs["daqp"].trace.column(column),
                                   rtol=0, atol=100 * TOLERANCE[solver])


def test_the_command_line_names_the_missing_package_in_one_line(monkeypatch, tmp_path, capsys):
    from rcvsim.cli import main  # noqa: PLC0415 - the command line, above mpc

    real = importlib.util.find_spec
    monkeypatch.setattr(registry.importlib.util, "find_spec",
                        lambda name: None if name == "quadprog" else real(name))
    assert main(["run", "sturn", "--plant", "bicycle", "--set", "mpc.solver=quadprog", "--out",
                 str(tmp_path / "run"), "--quiet"]) == 2
    error = capsys.readouterr().err.strip()
    assert "\n" not in error and error.lower().startswith("error: ")
    assert error.split(": ", 1)[1] == ("solver: 'quadprog' needs the package quadprog, which is not installed: "
                                       "pip install quadprog (pip install -e '.[qp]')")


@pytest.mark.parametrize("rows", [np.ones((1, 2)), np.vstack([np.eye(2), np.ones((1, 2))])[[1, 0, 2]]])
def test_daqp_refuses_rows_that_are_not_identity_then_general(rows):
    # The least-distance form needs A = [I; A_general] (mpc.solvers.rows.general_rows): fewer
    # rows than columns, or the identity's rows reordered, is refused when the backend is made.
    with pytest.raises(ValueError, match="daqp backend expects the constraint matrix"):
        make_backend("daqp", rows)


def test_a_sparse_constraint_matrix_gives_the_dense_ones_answer():
    import scipy.sparse as sp

    hc, nu = 3, 2
    rows = constraint_matrix(hc=hc, nu=nu)
    hessian = np.diag(np.arange(1.0, hc * nu + 1))
    gradient, lower, upper = np.linspace(-3, 3, hc * nu), -0.5 * np.ones(2 * hc * nu), 0.5 * np.ones(2 * hc * nu)
    for solver in installed_solvers():
        dense = make_backend(solver, rows).solve(hessian, gradient, lower, upper)
        sparse = make_backend(solver, sp.csc_matrix(rows)).solve(hessian, gradient, lower, upper)
        # Same matrix, same arithmetic: bit for bit (one process).
        assert dense.ok and sparse.ok and np.array_equal(dense.x, sparse.x), solver
