"""Prediction models (mpc.models): analytic Jacobians against central finite differences,
plus the sign conventions of docs/design.md the Jacobians rest on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.models import DynamicBicycle, KinematicBicycle, make_model
from mpc.types import RoadFeel

TS_S = 0.03
# Jacobian entries agree to RTOL; entries that are (near) zero get ATOL instead. Central
# differences with relative steps of ~1e-6 are accurate to ~1e-9 here (truncation ~h^2 f''',
# round-off ~1e-16 |f| / h), so 1e-6 is three orders above the method's own error.
RTOL = 1e-6
ATOL = 1e-9


def _random_state(rng: np.random.Generator, nz: int) -> np.ndarray:
    """A non-trivial state: moving fast, any heading, away from the origin, side-slipping."""
    z = np.array([rng.uniform(5.0, 20.0), rng.uniform(-math.pi, math.pi),
                  rng.uniform(-50.0, 50.0), rng.uniform(-50.0, 50.0),
                  rng.uniform(-1.0, 1.0), rng.uniform(-0.6, 0.6)])
    return z[:nz]


def _random_input(rng: np.random.Generator, nu: int) -> np.ndarray:
    return np.array([rng.uniform(-2.45, 2.45), rng.uniform(-0.24, 0.24), rng.uniform(-0.24, 0.24)])[:nu]




MODELS = [
    pytest.param(dict(kind="kinematic", four_wheel_steering=False), id="kinematic-2ws"),
    pytest.param(dict(kind="kinematic", four_wheel_steering=True), id="kinematic-4ws"),
    pytest.param(dict(kind="dynamic", four_wheel_steering=False), id="dynamic-2ws"),
    pytest.param(dict(kind="dynamic", four_wheel_steering=True), id="dynamic-4ws"),
    pytest.param(dict(kind="dynamic", four_wheel_steering=False, printed_heading=True), id="dynamic-2ws-printed"),
    pytest.param(dict(kind="dynamic", four_wheel_steering=True, printed_heading=True), id="dynamic-4ws-printed"),
    pytest.param(dict(kind="dynamic", four_wheel_steering=True, mass_kg=625.0), id="dynamic-4ws-625kg"),
]


@pytest.mark.parametrize("spec", MODELS)
def test_jacobians_match_central_differences(spec, params, rng, central_difference):
    options = dict(spec)
    model = make_model(options.pop("kind"), params=params, **options)
    nz, nu = len(model.state_names), len(model.input_names)
    for _ in range(20):
        z, u = _random_state(rng, nz), _random_input(rng, nu)
        a, b = model.jacobians(z, u, ts_s=TS_S)
        assert a.shape == (nz, nz) and b.shape == (nz, nu)
        # step(z) = z + Ts f(z) (asserted below), so A - I = Ts df/dz. Differencing Ts f rather
        # than step avoids the round-off of X, Y ~ 50 m swamping increments of ~1e-4.
        np.testing.assert_array_equal(model.step(z, u, ts_s=TS_S), z + TS_S * model.derivatives(z, u))
        a_fd = central_difference(lambda zz, u=u: TS_S * model.derivatives(zz, u), z)
        b_fd = central_difference(lambda uu, z=z: TS_S * model.derivatives(z, uu), u)
        np.testing.assert_allclose(a - np.eye(nz), a_fd, rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(b, b_fd, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("four_ws", [False, True], ids=["2ws", "4ws"])
def test_dynamic_jacobians_of_continuous_dynamics_on_a_banked_slope(four_ws, params, rng, central_difference):
    """Road forces are constant in z and u: (A - I)/Ts must match d f/d z with feel applied."""
    model = DynamicBicycle(params=params, four_wheel_steering=four_ws)
    nu = len(model.input_names)
    feel = RoadFeel(grade_rad=-0.0997, bank_rad=0.05)
    for _ in range(10):
        z, u = _random_state(rng, 6), _random_input(rng, nu)
        a, b = model.jacobians(z, u, ts_s=TS_S)
        fz = central_difference(lambda zz, u=u: model.derivatives(zz, u, feel=feel), z)
        fu = central_difference(lambda uu, z=z: model.derivatives(z, uu, feel=feel), u)
        np.testing.assert_allclose((a - np.eye(6)) / TS_S, fz, rtol=RTOL, atol=ATOL / TS_S)
        np.testing.assert_allclose(b / TS_S, fu, rtol=RTOL, atol=ATOL / TS_S)


@pytest.mark.parametrize("kind", ["kinematic", "dynamic"])
def test_jacobians_accept_batches(kind, params, rng):
    """A batch of states (hp, nz) gives the same Jacobians as one state at a time."""
    model = make_model(kind, params=params, four_wheel_steering=True)
    nz = len(model.state_names)
    z = np.stack([_random_state(rng, nz) for _ in range(5)])
    u = np.stack([_random_input(rng, 3) for _ in range(5)])
    a, b = model.jacobians(z, u, ts_s=TS_S)
    assert a.shape == (5, nz, nz) and b.shape == (5, nz, 3)
    for i in range(5):
        a_i, b_i = model.jacobians(z[i], u[i], ts_s=TS_S)
        np.testing.assert_array_equal(a[i], a_i)
        np.testing.assert_array_equal(b[i], b_i)


def test_kinematic_yaw_rate_sign_convention(params):
    """docs/design.md: yaw rate = vx (tan df - tan dr) / L; counter-phase dr = -df doubles it."""
    model = KinematicBicycle(params=params, four_wheel_steering=True)
    z = np.array([10.0, 0.3, 1.0, 2.0])
    front_only = model.derivatives(z, np.array([0.0, 0.1, 0.0]))
    counter = model.derivatives(z, np.array([0.0, 0.1, -0.1]))
    expected = 10.0 * math.tan(0.1) / params.wheelbase_m
    assert front_only[1] == pytest.approx(expected, rel=1e-12)
    assert counter[1] == pytest.approx(2.0 * expected, rel=1e-12)
    assert front_only[2] == pytest.approx(10.0 * math.cos(0.3), rel=1e-12)
    assert front_only[3] == pytest.approx(10.0 * math.sin(0.3), rel=1e-12)


def test_dynamic_heading_integrates_the_yaw_rate_state(params):
    """docs/design.md correction: psi_dot = r (the state), not the kinematic vx tan(df) / L."""
    corrected = DynamicBicycle(params=params)
    printed = DynamicBicycle(params=params, printed_heading=True)
    z = np.array([12.0, 0.0, 0.0, 0.0, 0.2, 0.4])
    u = np.array([0.0, 0.1])
    assert corrected.derivatives(z, u)[1] == pytest.approx(0.4, rel=1e-12)
    assert printed.derivatives(z, u)[1] == pytest.approx(12.0 * math.tan(0.1) / params.wheelbase_m, rel=1e-12)


def test_dynamic_resistance_and_grade(params):
    """Straight, no slip: vx_dot = ax - (drag + rolling)/m - g sin(grade); vy stays 0."""
    model = DynamicBicycle(params=params)
    m, g = params.mass_kg, params.gravity_mps2
    # Only forward driving: the bicycle plant hands reversing (vx < 5 m/s) to the kinematic model.
    for vx in (8.0, 20.0):
        z = np.array([vx, 0.0, 0.0, 0.0, 0.0, 0.0])
        drag = 0.5 * params.air_density_kgpm3 * params.drag_coefficient * params.frontal_area_m2 * vx * abs(vx)
        rolling = m * g * params.rolling_resistance_coeff
        grade = -math.atan(0.1)
        f = model.derivatives(z, np.array([1.0, 0.0]), feel=RoadFeel(grade_rad=grade))
        assert f[0] == pytest.approx(1.0 - (drag + rolling) / m - g * math.sin(grade), rel=1e-12)
        assert f[4] == pytest.approx(0.0, abs=1e-12)


def test_unknown_model_kind_is_rejected(params):
    with pytest.raises(ValueError, match=r"^model kind: unknown 'magic'; accepted: kinematic, dynamic$"):
        make_model("magic", params=params, four_wheel_steering=False)


@pytest.mark.parametrize("vx_mps", [2.0, 3.0, 4.0])
def test_dynamic_model_substeps_below_the_euler_limit(vx_mps, params):
    """Forward Euler of the lateral modes is unstable at Ts = 0.03 s below ~2.2 m/s (docs/design.md);
    the prediction model sub-steps there, so its lateral block stays a contraction, and its
    Jacobians still match finite differences of its step (the linearisation point is held over
    the sub-steps, which leaves ~0.006 in A and ~0.02 in B at these speeds, mostly in the
    second-order coupling of steering into vx; exact for one sub-step)."""
    model = DynamicBicycle(params=params, four_wheel_steering=True)
    z = np.array([vx_mps, 0.3, 1.0, 2.0, 0.01 * vx_mps, 0.02 * vx_mps])
    u = np.array([0.5, 0.05, -0.02])
    ts = 0.03
    assert model.substeps(np.array(vx_mps), ts_s=ts) >= 2
    a, b = model.jacobians(z, u, ts_s=ts)
    eps = 1e-6
    fd_a = np.stack([(model.step(z + eps * e, u, ts_s=ts) - model.step(z - eps * e, u, ts_s=ts)) / (2 * eps)
                     for e in np.eye(6)], axis=1)
    fd_b = np.stack([(model.step(z, u + eps * e, ts_s=ts) - model.step(z, u - eps * e, ts_s=ts)) / (2 * eps)
                     for e in np.eye(3)], axis=1)
    assert np.max(np.abs(a - fd_a)) < 1e-2 and np.max(np.abs(b - fd_b)) < 2.5e-2
    lateral = a[np.ix_([4, 5], [4, 5])]
    assert np.max(np.abs(np.linalg.eigvals(lateral))) < 1.0
    single = np.eye(2) + ts * model.continuous_jacobians(z, u)[0][np.ix_([4, 5], [4, 5])]
    if vx_mps < 2.2:
        assert np.max(np.abs(np.linalg.eigvals(single))) > 1.0


def test_dynamic_model_keeps_one_euler_step_at_the_thesis_speeds(params):
    model = DynamicBicycle(params=params)
    assert np.all(model.substeps(np.array([5.1, 8.0, 13.89, 30.0]), ts_s=0.03) == 1)


def test_the_single_speed_substep_count_is_the_arrays(params):
    """jacobians decides "one sub-step everywhere" from the lowest speed in Python floats:
    that count is the array version's at every speed, across the 1-to-2 sub-step edge."""
    model = DynamicBicycle(params=params, four_wheel_steering=True)
    speeds = np.concatenate([np.linspace(0.0, 8.0, 2001), [0.5, 4.999, 5.0, 5.001]])
    for ts in (0.01, 0.03, 0.05):
        expected = model.substeps(speeds, ts_s=ts)
        assert [model._substeps_at(float(v), ts_s=ts) for v in speeds] == expected.tolist()
        assert expected.max() >= 2 and (ts > 0.03 or expected.min() == 1)
