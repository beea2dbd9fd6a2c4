"""The compiled kernels (mpc.compiled): their settings, and numpy's semantics where the
arithmetic has no number to give. Their values are checked against an independent numpy
reference written from the equations in test_kernel_reference (tests/reference_models.py), and
against finite differences in test_models, test_lag_model and test_kinematic_lag."""

from __future__ import annotations

import numba
import numpy as np
import pytest

import mpc.condensed
import mpc.condensed_factor
import mpc.controller
import mpc.dynamic_kernels
import mpc.lag_kernels
import mpc.reference_kernels
import mpc.side_slip
import mpc.solvers.daqp_backend
import mpc.solvers.factor
import rcvsim.studies.identify.fit
import rcvsim.studies.identify.yaw_roll
from mpc.lag_model import LaggedDynamicBicycle, exponential_factors
from mpc.models import DynamicBicycle
from mpc.params import load_lag_params, load_vehicle_params

KERNEL_MODULES = (mpc.condensed, mpc.condensed_factor, mpc.dynamic_kernels, mpc.lag_kernels, mpc.reference_kernels,
                  mpc.side_slip, mpc.solvers.daqp_backend, mpc.solvers.factor, mpc.controller,
                  rcvsim.studies.identify.fit, rcvsim.studies.identify.yaw_roll)


def _kernels():
    return [(module.__name__, name, value) for module in KERNEL_MODULES for name, value in vars(module).items()
            if hasattr(value, "targetoptions")]


def test_every_kernel_is_cached_with_numpy_errors_and_no_fastmath():
    kernels = _kernels()
    assert len(kernels) >= 15
    for module, name, kernel in kernels:
        options = kernel.targetoptions
        assert kernel.stats.cache_path is not None, (module, name)
        assert options.get("error_model") == "numpy", (module, name)
        assert not options.get("fastmath"), (module, name)


@pytest.mark.parametrize("four_wheel_steering", [False, True])
def test_jacobians_at_rest_are_nan_where_numpy_divides_zero_by_zero(four_wheel_steering):
    """At vx = vy = r = 0 the slip partials are 0/0: NaN, as numpy gives, not an exception;
    the kinematic rows need no division and stay numbers."""
    params = load_vehicle_params()
    dynamic = DynamicBicycle(params=params, four_wheel_steering=four_wheel_steering)
    lagged = LaggedDynamicBicycle(params=params, lag=load_lag_params(), four_wheel_steering=four_wheel_steering)
    with np.errstate(all="ignore"):
        cases = [(dynamic.continuous_jacobians(np.zeros((3, 6)), np.zeros((3, len(dynamic.input_names)))), 1.0),
                 (lagged.jacobians(np.zeros((3, len(lagged.state_names))), np.zeros((3, len(lagged.input_names))),
                                   ts_s=0.03), 0.03)]
    for (a, b), x_per_vx in cases:
        assert a.shape[0] == 3 and b.shape[0] == 3
        assert np.isnan(a[:, 0, 0]).all()
        np.testing.assert_array_equal(a[:, 2, 0], np.full(3, x_per_vx))


def test_single_and_batched_points_give_the_same_bits():
    params = load_vehicle_params()
    model = DynamicBicycle(params=params, four_wheel_steering=True)
    rng = np.random.default_rng(5)
    z = rng.normal(size=(7, 6)) + np.array([12.0, 0, 0, 0, 0, 0])
    u = rng.normal(size=(7, 3)) * 0.05
    a, b = model.jacobians(z, u, ts_s=0.03)
    for k in range(7):
        a_k, b_k = model.jacobians(z[k], u[k], ts_s=0.03)
        assert a_k.shape == (6, 6) and b_k.shape == (6, 3)
        assert np.array_equal(a_k, a[k]) and np.array_equal(b_k, b[k])


def test_exponential_factors_use_the_series_below_its_threshold():
    """g = (1 - e^-x) / x and dg/dx: the series below SERIES_BELOW, the closed form above,
    continuous across it to 1e-9 and exact at x -> 0 (g -> 1, dg/dx -> -1/2)."""
    edge = mpc.lag_kernels.SERIES_BELOW
    x = np.array([0.0, edge * (1 - 1e-9), edge * (1 + 1e-9), 0.5])
    decay, d_decay, mean, d_mean = exponential_factors(x, dx_dvx=np.ones(4))
    np.testing.assert_array_equal(decay, np.exp(-x))
    np.testing.assert_array_equal(d_decay, -np.exp(-x))
    assert mean[0] == 1.0 and d_mean[0] == -0.5
    assert abs(mean[1] - mean[2]) < 1e-9 and abs(d_mean[1] - d_mean[2]) < 1e-9
    assert mean[3] == pytest.approx((1 - np.exp(-0.5)) / 0.5, rel=1e-15)
    assert d_mean[3] == pytest.approx((np.exp(-0.5) * 1.5 - 1) / 0.25, rel=1e-12)


def _same_bits(x, y) -> bool:
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    return x.shape == y.shape and bool(np.all((x.view(np.uint64) == y.view(np.uint64)) | (np.isnan(x) & np.isnan(y))))


def test_clip_is_numpys_maximum_and_minimum_to_the_bit():
    """Signed zeros and NaN included: numpy's maximum gives the second of two equal zeros."""
    rng = np.random.default_rng(11)
    values = np.concatenate([rng.normal(size=300), [0.0, -0.0, np.nan, np.inf, -np.inf, 0.5]])
    for _ in range(300):
        u, u_prev, u_max, rate = (rng.choice(values, size=3) for _ in range(4))
        expected = np.minimum(np.maximum(u, np.maximum(-u_max, u_prev - rate)), np.minimum(u_max, u_prev + rate))
        assert _same_bits(mpc.controller.clip_to_limits(u, u_prev=u_prev, u_max=u_max, rate_max_per_step=rate),
                          expected)


def test_closest_index_is_numpys_argmin_first_minimum_and_first_nan():
    rng = np.random.default_rng(12)
    points = np.round(rng.normal(size=(200, 2)), 1)          # rounded: many ties
    for x, y in rng.normal(size=(100, 2)):
        d2 = (points[:, 0] - x) ** 2 + (points[:, 1] - y) ** 2
        assert mpc.reference_kernels.closest_index(points, x, y, -1, 8) == int(np.argmin(d2))
    points[[50, 70]] = np.nan
    assert mpc.reference_kernels.closest_index(points, 0.0, 0.0, -1, 8) == 50


def _windowed_argmin(points, x, y, last, window):
    """The windowed search as numpy code (what the kernel replaced)."""
    index = last
    while True:
        lo, hi = max(index - window // 4, 0), min(index + window, len(points))
        found = lo + int(np.argmin((points[lo:hi, 0] - x) ** 2 + (points[lo:hi, 1] - y) ** 2))
        if found == hi - 1 and hi < len(points):
            index = found
            continue
        return found


def test_the_window_search_slides_and_picks_as_the_numpy_search_did():
    """A noisy recorded hairpin (legs 3 m apart, 1 cm points) and points around it, off it and
    far from it, from hints anywhere: the index the numpy window search gives."""
    rng = np.random.default_rng(14)
    s = np.arange(0.0, 60.0, 0.01)
    leg = np.where(s < 25.0, s, np.where(s < 25.0 + np.pi * 1.5, 25.0, 25.0 - (s - 25.0 - np.pi * 1.5)))
    angle = np.clip((s - 25.0) / 1.5, 0.0, np.pi)
    points = np.column_stack([np.where(s < 25.0, s, np.where(angle < np.pi, 25.0 + 1.5 * np.sin(angle), leg)),
                              np.where(s < 25.0, 0.0, 1.5 - 1.5 * np.cos(angle))])
    points += rng.normal(0.0, 0.01, points.shape)
    for _ in range(400):
        last = int(rng.integers(0, len(points)))
        x, y = points[last] + rng.normal(0.0, rng.choice([0.05, 1.0, 5.0, 50.0]), 2)
        window = int(rng.choice([4, 40, 1000]))
        expected = _windowed_argmin(points, x, y, last, window)
        assert mpc.reference_kernels.closest_index(points, x, y, last, window) == expected


def test_sampled_indices_are_numpys_cast_and_clip():
    """mpc.reference_kernels.sample_indices against the numpy expression it replaced, exactly
    (integers): fractional, negative, NaN and past-the-end positions. (Not beyond 2^63: there
    numpy's cast is the CPU's, INT64_MIN on x86-64 and INT64_MAX on ARM.)"""
    cases = [(3.7, 0.45), (0.0, 1.0), (-2.3, 0.5), (95.2, 1.5), (np.nan, 1.0), (2.0, np.inf), (-0.4, 0.1)]
    for s0, step in cases:
        out = np.empty(25, dtype=np.int64)
        mpc.reference_kernels.sample_indices(s0, step, 99, out)
        with np.errstate(invalid="ignore"):
            expected = np.clip((s0 + step * np.arange(25)).astype(np.int64), 0, 99)
        np.testing.assert_array_equal(out, expected, err_msg=f"{s0}, {step}")


def test_daqp_rows_and_warm_start_are_numpys():
    rng = np.random.default_rng(13)
    inverse, lag = rng.normal(size=(12, 12)), 3
    rows, free, lower, upper = np.empty((24, 12)), np.empty(12), np.empty(24), np.empty(24)
    mpc.solvers.daqp_backend._least_distance_problem(inverse, lag, np.zeros(12), np.zeros(24), np.zeros(24), rows,
                                                     free, lower, upper)
    expected = np.vstack([inverse, inverse[:lag], inverse[lag:] - inverse[:-lag]])
    assert _same_bits(rows, expected)
    lam = np.array([1e-300, -1e-300, 0.0, -0.0, np.nan, 2.0, -3.0])
    sense = np.full(7, 9, dtype=np.int32)
    mpc.solvers.daqp_backend._active_set(lam, sense)
    assert sense.tolist() == np.where(lam > 0.0, 1, np.where(lam < 0.0, 3, 0)).tolist()


def _sum_bound(matrix, vector):
    """The rounding of a sum of n products summed in order against numpy's (BLAS: in blocks,
    with FMA): each entry may differ by the rounding of the partial sums, at most
    n eps sum_k |a_k b_k| (the standard bound for recursive summation)."""
    return matrix.shape[1] * np.finfo(float).eps * (np.abs(matrix) @ np.abs(vector))


def test_daqp_least_distance_problem_and_solution_are_numpys_products_to_rounding():
    """The least-distance problem (mpc.solvers.daqp_backend) against numpy: G' f, the
    unconstrained optimum -G (G' f) and the shifted bounds, and x = G w + free, for a G
    neither triangular nor C-ordered (LAPACK's R^-1 is Fortran-ordered). Tolerance: _sum_bound
    for each product; the bounds less the shift, one subtraction each (half an ulp of the
    result) on top of the shift's own (one subtraction of two entries of free)."""
    rng = np.random.default_rng(17)
    n, lag = 12, 3
    inverse, gradient, w = rng.normal(size=(n, n)), rng.normal(size=n), rng.normal(size=n)
    lower, upper = -rng.uniform(1, 2, 2 * n), rng.uniform(1, 2, 2 * n)
    linear = np.empty(n)
    mpc.solvers.daqp_backend._transposed_times(np.asfortranarray(inverse), gradient, linear)
    assert np.all(np.abs(linear - inverse.T @ gradient) <= _sum_bound(inverse.T, gradient))
    rows, free, shifted_lower, shifted_upper = np.empty((2 * n, n)), np.empty(n), np.empty(2 * n), np.empty(2 * n)
    mpc.solvers.daqp_backend._least_distance_problem(np.asfortranarray(inverse), lag, linear, lower, upper, rows,
                                                     free, shifted_lower, shifted_upper)
    assert _same_bits(rows, np.vstack([inverse, inverse[:lag], inverse[lag:] - inverse[:-lag]]))
    assert np.all(np.abs(free + inverse @ linear) <= _sum_bound(inverse, linear))
    shift = np.vstack([np.eye(n), np.eye(n) - np.eye(n, k=-lag)]) @ free
    for bound, shifted in ((lower, shifted_lower), (upper, shifted_upper)):
        exact = bound - shift
        assert np.all(np.abs(shifted - exact) <= np.finfo(float).eps * (np.abs(exact) + np.abs(shift)))
    x = np.empty(n)
    mpc.solvers.daqp_backend._times_plus(inverse, w, free, x)
    assert np.all(np.abs(x - (inverse @ w + free)) <= _sum_bound(inverse, w) + np.finfo(float).eps * np.abs(x))
    # The solved step's one call: _times_plus and _active_set, the same bits.
    lam, sense, fused = rng.normal(size=2 * n), np.full(2 * n, 9, dtype=np.int32), np.empty(n)
    lam[::5] = 0.0
    mpc.solvers.daqp_backend._solution_and_active_set(inverse, w, free, lam, fused, sense)
    expected_sense = np.full(2 * n, 9, dtype=np.int32)
    mpc.solvers.daqp_backend._active_set(lam, expected_sense)
    assert _same_bits(fused, x) and sense.tolist() == expected_sense.tolist()


def test_all_finite_is_numpys():
    from mpc.solvers.solution import all_finite

    for x in ([], [1.0, -0.0], [1.0, np.nan], [np.inf, 0.0], [-np.inf], [1e308, 1e308]):
        x = np.array(x, dtype=float)
        assert all_finite(x) == bool(np.isfinite(x).all()), x


def _interpreted(monkeypatch) -> int:
    """Replace every compiled kernel, wherever mpc and rcvsim modules hold one, by its Python
    source (numba's py_func): the same code run by the interpreter, in IEEE doubles."""
    import sys

    from numba.core.registry import CPUDispatcher

    replaced = 0
    for name, module in list(sys.modules.items()):
        if module is None or not name.startswith(("mpc.", "rcvsim.")):
            continue
        for attribute, value in list(vars(module).items()):
            if isinstance(value, CPUDispatcher):
                monkeypatch.setattr(module, attribute, value.py_func)
                replaced += 1
    return replaced


def _trace_bits(scenario: str, controller: str, plant: str, overrides: list[str]) -> dict[str, np.ndarray]:
    from rcvsim.inputs.scenario import load_scenario
    from rcvsim.pipeline.session import simulate

    result = simulate(scenario=load_scenario(scenario, overrides=overrides), controller=controller, plant=plant)
    return {name: np.asarray(column) for name, column in result.trace.arrays().items()
            if np.asarray(column).dtype.kind == "f" and not name.endswith("time_ms")}


@pytest.mark.parametrize("controller, overrides", [
    ("dynamic-4ws", ["duration_s=1.5"]),
    ("dynamic-2ws", ["duration_s=1.5", "mpc.actuator_model=lag"]),
    ("kinematic-4ws", ["duration_s=1.5", "mpc.actuator_model=lag"]),
    ("dynamic-4ws", ["duration_s=1.5", "equations=printed", "speed_mps=3"]),
])
def test_compiled_runs_equal_the_kernels_python_source_to_the_bit(monkeypatch, controller, overrides):
    """The compiler neither reorders nor fuses an operation (no fastmath, no FMA contraction):
    a run whose kernels are interpreted from their source gives the same trace, bit for bit."""
    compiled = _trace_bits("sturn", controller, "bicycle", overrides)
    assert _interpreted(monkeypatch) >= 15
    interpreted = _trace_bits("sturn", controller, "bicycle", overrides)
    assert compiled.keys() == interpreted.keys() and len(compiled["x_m"]) > 40
    for name, values in compiled.items():
        assert _same_bits(values, interpreted[name]), name


def test_one_input_broadcasts_over_a_batch_of_states_as_in_numpy():
    params = load_vehicle_params()
    rng = np.random.default_rng(15)
    for model in (DynamicBicycle(params=params, four_wheel_steering=True),
                  LaggedDynamicBicycle(params=params, lag=load_lag_params(), four_wheel_steering=True)):
        nz = len(model.state_names)
        z = rng.normal(size=(5, nz)) + np.eye(nz)[0] * 12.0
        u = rng.normal(size=3) * 0.05
        a, b = model.jacobians(z, u, ts_s=0.03)
        a_each, b_each = model.jacobians(z, np.tile(u, (5, 1)), ts_s=0.03)
        assert a.shape == (5, nz, nz) and np.array_equal(a, a_each) and np.array_equal(b, b_each)
    dynamic = DynamicBicycle(params=params, four_wheel_steering=True)
    z = rng.normal(size=(4, 6)) + np.eye(6)[0] * 12.0
    assert np.array_equal(dynamic.derivatives(z, np.zeros(3)), dynamic.derivatives(z, np.zeros((4, 3))))


def test_without_a_writable_cache_folder_the_kernels_compile_uncached_and_say_so_once(monkeypatch, capsys):
    """A read-only install (another user's, a read-only home) made numba refuse to cache:
    RuntimeError: cannot cache function ...: no locator available (issue 24)."""
    import mpc.compiled as compiled

    def refuse(function):
        raise RuntimeError(f"cannot cache function {function.__name__!r}: no locator available for file 'x.py'")

    monkeypatch.setattr(compiled, "_cached", refuse)
    monkeypatch.setattr(compiled, "_said_uncached", [])
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")     # the fallback sets it: undone after the test

    def twice(x):
        return 2.0 * x

    def thrice(x):
        return 3.0 * x

    assert compiled.kernel(twice)(1.5) == 3.0 and compiled.kernel(thrice)(1.5) == 4.5
    assert capsys.readouterr().err == ("note: no writable cache folder for the compiled MPC kernels (set "
                                       "NUMBA_CACHE_DIR to one); they are compiled anew in each process\n")


def test_without_a_cache_folder_the_kernels_cache_in_a_temporary_folder_of_the_users_own(monkeypatch, capsys,
                                                                                         tmp_path):
    """Where only the temporary directory is writable (issue 24 campaign: a user without a
    writable home got the note above on every command, a second line beside each error)."""
    import os

    import mpc.compiled as compiled

    def locate(function):
        if not numba.config.CACHE_DIR:
            raise RuntimeError(f"cannot cache function {function.__name__!r}: no locator available for file 'x.py'")
        return numba.njit(cache=False)(function)

    monkeypatch.setattr(compiled, "_cached", locate)
    monkeypatch.setattr(compiled, "_said_uncached", [])
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")
    monkeypatch.setattr(compiled.tempfile, "gettempdir", lambda: str(tmp_path))

    def twice(x):
        return 2.0 * x

    assert compiled.kernel(twice)(1.5) == 3.0 and capsys.readouterr().err == ""
    folder = tmp_path / f"mpc-numba-cache-{os.getuid()}"
    assert numba.config.CACHE_DIR == str(folder) and folder.stat().st_mode & 0o777 == 0o700
    # A folder others may write into is not used: numba loads pickled code from its cache.
    numba.config.CACHE_DIR = ""
    folder.chmod(0o777)
    assert compiled.kernel(twice)(1.5) == 3.0 and numba.config.CACHE_DIR == ""
    assert capsys.readouterr().err.startswith("note: no writable cache folder")
