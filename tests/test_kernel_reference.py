"""The prediction models' compiled kernels against an independent numpy reference.

tests/reference_models.py writes f (or the discrete step) and the Jacobians of each model from
its equations, by hand; here each model and variant is compared with it at 1000 random states
(seeded numpy Generator): the kinematic bicycle (numpy, no kernel; 2WS, 4WS), the dynamic
bicycle of eq 4.2 (mpc.dynamic_kernels; 2WS, 4WS x heading from r or as printed x mass m or
m + mj; f with slope and bank, the continuous Jacobians, and the discrete ones at Ts 0.03 and
0.05 s, one Euler step or sub-steps), the lag-aware dynamic bicycle (mpc.lag_kernels; step and
Jacobians) and the lag-aware kinematic bicycle (step and Jacobians, through the compiled mean
factor), each 2WS and 4WS at Ts 0.03 and 0.05 s.

Each for two cars: the RCV of assets/rcv/params.yaml, and ALTERED_VEHICLE / ALTERED_LAG below,
whose constants all differ (the RCV's Cf = Cr would hide a kernel that swapped them).

The states: |vx| 0.5-30 m/s (15 % of them 0.5-2 m/s, 20 % in reverse; the RCV's kinematic lag
model to 45 m/s, past its critical-speed cap at 36.7 m/s), heading over +-2 turns, X, Y within
500 m, vy +-3 m/s, yaw rate +-1.5 rad/s, steering commands and servo angles +-0.3 rad (the limit
is 0.24), slip states +-0.2 rad, ax +-5 m/s^2, grade and bank +-0.15 rad.

"Agree to 1e-12 relative" (issue #25) means here:

* a Jacobian, row by row (a row is the gradient of one equation): the largest difference in
  the row of [A B] is at most 1e-12 of the row's largest reference entry. Single entries cannot
  be held to 1e-12 of themselves: several are sums of terms that nearly cancel (the yaw row's
  lf Cf cos(df) dFf/dvx - lr Cr cos(dr) dFr/dvx, the kinematic lag model's heading row's dk/dvx
  against (r - k) dg/dvx), where two correct double-precision evaluations of different but
  equivalent expressions differ by ~1e-16 of the terms, 1e-11 to 1e-9 of the sum (measured: up
  to 8e-12 in the dynamic bicycle, 1e-9 in the kinematic lag model). Measured row-wise worst
  over these tests: 4.9e-15 (dynamic bicycle), 2.9e-14 (lag dynamic), 1.4e-14 (lag kinematic);
  with eight other sets of seeds at most 6.3e-15, 3.4e-14 and 1.5e-14.
* f and the steps, entry by entry: |kernel - reference| <= 1e-12 max(1, |reference|), 1 in the
  entry's SI unit (1 m/s^2, 1 rad, ...): an entry near zero is a sum of terms of ~1-300 whose
  rounding is ~1e-16 of them. Measured worst: 1.8e-15 (dynamic bicycle), 4.7e-15 (lag
  dynamic), 7.1e-15 (lag kinematic); with the other seeds at most 2.7e-15, 9.3e-15 and 1.4e-14.

Below 0.1 m/s the lag models' kernels lose digits (up to 1.5e-9 row-wise below 0.013 m/s; see
test_below_half_a_metre_per_second_the_lag_models_differ_only_by_the_kernels_mean_factor): their
mean factor g = (1 - e^-x) / x is a three-term series below x = 1e-3 and a closed form with
cancellation above it; its error bound is derived and checked in
test_the_kernels_mean_factor_is_within_its_derived_error_bound.

The bicycle plant (rcvsim.plants.bicycle) integrates DynamicBicycle.derivatives (4WS, mass
m + mj, heading from r or as printed) and solves its low-speed equilibrium with
DynamicBicycle.continuous_jacobians: the same kernels, in exactly the variants checked here. So
an error in eq 4.2's kernel, which the plant and the MPC would share and which no closed-loop
run would therefore show, fails these tests.
"""

from __future__ import annotations

import decimal
import math

import numpy as np
import pytest
import reference_models as ref

import mpc.lag_kernels
from mpc.kinematic_lag import LaggedKinematicBicycle
from mpc.lag_model import LaggedDynamicBicycle
from mpc.models import DynamicBicycle, KinematicBicycle
from mpc.params import LagParams, load_lag_params, load_vehicle_params
from mpc.types import RoadFeel

STATES = 1000
RTOL = 1e-12
EPS = np.finfo(float).eps       # 2.2e-16, one ulp of 1.0


# The RCV has Cf = Cr, so a kernel that took one for the other would agree with the reference
# on it; the second car has every constant distinct, understeers (Cf lf < Cr lr: no
# critical-speed cap in the kinematic lag model) and has other lags. Its kinematic lag model's
# yaw time constant T(v) (mpc.kinematic_lag) falls through zero at 43.5 m/s (an understeering
# car's first moment T_yaw = t/d - b/n goes negative at high speed: the zero b s of G(s) wins),
# where x = Ts / T < 0 makes the model meaningless; so its states stop at 30 m/s.
ALTERED_VEHICLE = dict(mass_kg=750.0, unsprung_mass_kg=30.0, yaw_inertia_kgm2=1400.0,
                       cornering_stiffness_front_npr=45000.0, cornering_stiffness_rear_npr=60000.0, lf_m=1.0,
                       lr_m=1.1, rolling_resistance_coeff=0.02, frontal_area_m2=2.0, drag_coefficient=0.9,
                       air_density_kgpm3=1.2, gravity_mps2=9.80665)
ALTERED_LAG = LagParams(steer_servo_time_constant_s=0.05, lateral_relaxation_length_m=0.6)


@pytest.fixture(scope="module", params=["rcv", "altered"])
def vehicle(request):
    return request.param


@pytest.fixture(scope="module")
def params(vehicle):
    """This module's vehicles: assets/rcv/params.yaml's, and ALTERED_VEHICLE."""
    rcv = load_vehicle_params()
    return rcv if vehicle == "rcv" else rcv.replace(**ALTERED_VEHICLE)


@pytest.fixture(scope="module")
def lag(vehicle):
    return load_lag_params() if vehicle == "rcv" else ALTERED_LAG


def _speeds(rng: np.random.Generator, *, low: float = 0.5, high: float = 30.0) -> np.ndarray:
    """|vx| in [low, high], 15 % of them in [low, 2] (the sub-stepped, strongly damped range),
    20 % in reverse."""
    speed = rng.uniform(low, high, STATES)
    slow = rng.random(STATES) < 0.15
    speed[slow] = rng.uniform(low, min(2.0, high), slow.sum())
    return np.where(rng.random(STATES) < 0.2, -speed, speed)


def _inputs(rng: np.random.Generator, four_wheel_steering: bool) -> np.ndarray:
    steer = rng.uniform(-0.3, 0.3, (STATES, 2 if four_wheel_steering else 1))
    return np.column_stack([rng.uniform(-5.0, 5.0, STATES), steer])


def _vehicle_states(rng: np.random.Generator, speeds: np.ndarray, nz: int) -> np.ndarray:
    """vx, heading, X, Y in the first four columns, the rest uniform in +-0.3."""
    z = rng.uniform(-0.3, 0.3, (STATES, nz))
    z[:, 0] = speeds
    z[:, 1] = rng.uniform(-4.0 * math.pi, 4.0 * math.pi, STATES)
    z[:, 2:4] = rng.uniform(-500.0, 500.0, (STATES, 2))
    return z


def _dynamic_states(rng, speeds, nz: int, *, slip_columns=()) -> np.ndarray:
    z = _vehicle_states(rng, speeds, nz)
    z[:, 4] = rng.uniform(-3.0, 3.0, STATES)
    z[:, 5] = rng.uniform(-1.5, 1.5, STATES)
    for column in slip_columns:
        z[:, column] = rng.uniform(-0.2, 0.2, STATES)
    return z


def row_error(kernel: np.ndarray, reference: np.ndarray) -> float:
    """Largest |kernel - reference| of each row over the row's largest |reference| (an all-zero
    reference row must be matched exactly), over all states and rows; kernel, reference
    (n, rows, columns)."""
    assert kernel.shape == reference.shape
    difference = np.max(np.abs(kernel - reference), axis=-1)
    scale = np.max(np.abs(reference), axis=-1)
    assert np.all(np.isfinite(kernel)) and np.all(np.isfinite(reference))
    assert np.all(difference[scale == 0.0] == 0.0)
    return float(np.max(difference[scale > 0.0] / scale[scale > 0.0]))


def entry_error(kernel: np.ndarray, reference: np.ndarray) -> float:
    """Largest |kernel - reference| / max(1, |reference|) over all entries."""
    assert kernel.shape == reference.shape
    assert np.all(np.isfinite(kernel)) and np.all(np.isfinite(reference))
    return float(np.max(np.abs(kernel - reference) / np.maximum(1.0, np.abs(reference))))


def _jacobians(a_k, b_k, a_r, b_r):
    """[A B] of the kernel and of the reference, side by side (n, nz, nz + nu)."""
    return np.concatenate([a_k, b_k], axis=-1), np.concatenate([a_r, b_r], axis=-1)


@pytest.mark.parametrize("four_ws", [False, True], ids=["2ws", "4ws"])
def test_kinematic_bicycle_matches_the_reference(params, four_ws):
    rng = np.random.default_rng(250 + four_ws)
    model = KinematicBicycle(params=params, four_wheel_steering=four_ws)
    car = ref.car_of(params)
    z, u = _vehicle_states(rng, _speeds(rng), 4), _inputs(rng, four_ws)
    assert entry_error(model.derivatives(z, u), ref.kinematic_f(z, u, car=car, four_wheel_steering=four_ws)) <= RTOL
    a_c, b_c = ref.kinematic_jacobians(z, u, car=car, four_wheel_steering=four_ws)
    for ts_s in (0.03, 0.05):
        assert row_error(*_jacobians(*model.jacobians(z, u, ts_s=ts_s), *ref.euler(a_c, b_c, ts_s=ts_s))) <= RTOL


DYNAMIC_VARIANTS = [(four_ws, printed, thesis_mass) for four_ws in (False, True) for printed in (False, True)
                    for thesis_mass in (False, True)]


@pytest.mark.parametrize("four_ws, printed_heading, thesis_mass", DYNAMIC_VARIANTS,
                         ids=[f"{'4ws' if f else '2ws'}-{'printed' if p else 'corrected'}-{'m+mj' if t else 'm'}"
                              for f, p, t in DYNAMIC_VARIANTS])
def test_dynamic_bicycle_kernels_match_the_reference(params, four_ws, printed_heading, thesis_mass):
    """mpc.dynamic_kernels: f with the road's slope and bank forces, the continuous Jacobians
    (what the bicycle plant's Newton steps use), and the discrete ones the MPC uses, one
    point at a time, so each takes the kernel's one-step Euler or the sub-stepped branch by its
    own speed, and as one batch above 5 m/s (the kernel's batched one-step branch)."""
    rng = np.random.default_rng(2500 + 4 * four_ws + 2 * printed_heading + thesis_mass)
    mass = params.thesis_mass_kg if thesis_mass else None
    model = DynamicBicycle(params=params, four_wheel_steering=four_ws, mass_kg=mass, printed_heading=printed_heading)
    car = ref.car_of(params, mass_kg=mass)
    variant = dict(car=car, four_wheel_steering=four_ws, printed_heading=printed_heading)
    z, u = _dynamic_states(rng, _speeds(rng), 6), _inputs(rng, four_ws)
    grade, bank = rng.uniform(-0.15, 0.15, 2)
    f_kernel = model.derivatives(z, u, feel=RoadFeel(grade_rad=grade, bank_rad=bank))
    assert entry_error(f_kernel, ref.dynamic_f(z, u, grade_rad=grade, bank_rad=bank, **variant)) <= RTOL
    a_c, b_c = ref.dynamic_jacobians(z, u, **variant)
    assert row_error(*_jacobians(*model.continuous_jacobians(z, u), a_c, b_c)) <= RTOL
    for ts_s in (0.03, 0.05):
        substeps = ref.dynamic_substeps(z[:, 0], car=car, ts_s=ts_s)
        assert (substeps == 1).sum() > 500 and (substeps > 1).sum() > 100      # both branches, many times
        a_k, b_k = np.empty_like(a_c), np.empty_like(b_c)
        for k in range(STATES):
            a_k[k], b_k[k] = model.jacobians(z[k], u[k], ts_s=ts_s)
        a_d, b_d = ref.euler_substeps(a_c, b_c, ts_s=ts_s, substeps=substeps)
        assert row_error(*_jacobians(a_k, b_k, a_d, b_d)) <= RTOL
        fast = substeps == 1
        a_fast, b_fast = model.jacobians(z[fast], u[fast], ts_s=ts_s)
        assert row_error(*_jacobians(a_fast, b_fast, *ref.euler(a_c[fast], b_c[fast], ts_s=ts_s))) <= RTOL


def _oversteers(params) -> bool:
    return params.cornering_stiffness_front_npr * params.lf_m > params.cornering_stiffness_rear_npr * params.lr_m


def _lag_case(kind: str, params, lag, four_ws: bool):
    """(model, reference step, reference Jacobians, slip columns, highest speed: past the
    critical-speed cap (36.7 m/s for the RCV) where the kinematic lag model has one)."""
    if kind == "dynamic":
        model = LaggedDynamicBicycle(params=params, lag=lag, four_wheel_steering=four_ws)
        n_slip_from = 8 if four_ws else 7
        return model, ref.lag_dynamic_step, ref.lag_dynamic_jacobians, (n_slip_from, n_slip_from + 1), 30.0
    model = LaggedKinematicBicycle(params=params, lag=lag, four_wheel_steering=four_ws)
    return model, ref.lag_kinematic_step, ref.lag_kinematic_jacobians, (), 45.0 if _oversteers(params) else 30.0


def _lag_states(rng, model, kind: str, speeds: np.ndarray, slip_columns) -> np.ndarray:
    nz = len(model.state_names)
    if kind == "dynamic":
        return _dynamic_states(rng, speeds, nz, slip_columns=slip_columns)
    z = _vehicle_states(rng, speeds, nz)
    z[:, -1] = rng.uniform(-1.5, 1.5, STATES)            # the model's yaw rate
    return z


LAG_VARIANTS = [(kind, four_ws, ts_s) for kind in ("dynamic", "kinematic") for four_ws in (False, True)
                for ts_s in (0.03, 0.05)]


@pytest.mark.parametrize("kind, four_ws, ts_s", LAG_VARIANTS,
                         ids=[f"{k}-{'4ws' if f else '2ws'}-{t}" for k, f, t in LAG_VARIANTS])
def test_lag_model_kernels_match_the_reference(params, lag, kind, four_ws, ts_s):
    rng = np.random.default_rng(25000 + 100 * (kind == "kinematic") + 10 * four_ws + int(ts_s * 100))
    model, step, jacobians, slip_columns, highest = _lag_case(kind, params, lag, four_ws)
    z = _lag_states(rng, model, kind, _speeds(rng, high=highest), slip_columns)
    u = _inputs(rng, four_ws)
    reference = dict(car=ref.car_of(params), lag=lag, four_wheel_steering=four_ws, ts_s=ts_s)
    assert entry_error(model.step(z, u, ts_s=ts_s), step(z, u, **reference)) <= RTOL
    assert row_error(*_jacobians(*model.jacobians(z, u, ts_s=ts_s), *jacobians(z, u, **reference))) <= RTOL


def _kernels_mean_factor(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(g, dg/dx) by mpc.lag_kernels.mean_factor, the compiled one both lag models use."""
    x = np.ascontiguousarray(x, dtype=float)
    g, d_g = np.empty_like(x), np.empty_like(x)
    mpc.lag_kernels.mean_factors(x, np.expm1(-x), np.exp(-x), g, d_g)
    return g, d_g


@pytest.mark.parametrize("kind", ["dynamic", "kinematic"])
@pytest.mark.parametrize("four_ws", [False, True], ids=["2ws", "4ws"])
def test_below_half_a_metre_per_second_the_lag_models_differ_only_by_the_kernels_mean_factor(
        params, lag, kind, four_ws):
    """|vx| 1e-4-0.5 m/s (x = Ts |vx| / sigma 7.5e-6-0.04 in the dynamic model): the kernels
    differ from the full-precision reference by up to 1.5e-9 row-wise below 0.013 m/s (x < 1e-3,
    the series: its x^3/24 on g is large against the 1 - g ~ x / 2 the vehicle rows' steering
    columns carry), 3e-11 from there to 0.1 m/s (the closed form's cancellation in dg/dx) and
    8e-13 from 0.1 to 0.5 m/s (measured, Ts 0.03 s); by 2e-13 once the reference uses the
    kernel's g and dg/dx."""
    rng = np.random.default_rng(2525 + 2 * four_ws + (kind == "kinematic"))
    model, step, jacobians, slip_columns, _ = _lag_case(kind, params, lag, four_ws)
    speeds = np.exp(rng.uniform(math.log(1e-4), math.log(0.5), STATES)) * rng.choice([-1.0, 1.0], STATES)
    z, u = _lag_states(rng, model, kind, speeds, slip_columns), _inputs(rng, four_ws)
    reference = dict(car=ref.car_of(params), lag=lag, four_wheel_steering=four_ws, ts_s=0.03,
                     mean_factor_of=_kernels_mean_factor)
    assert entry_error(model.step(z, u, ts_s=0.03), step(z, u, **reference)) <= RTOL
    assert row_error(*_jacobians(*model.jacobians(z, u, ts_s=0.03), *jacobians(z, u, **reference))) <= RTOL


def test_the_kernels_mean_factor_is_within_its_derived_error_bound():
    """g = (1 - e^-x) / x and dg/dx as mpc.lag_kernels.mean_factor computes them, against the
    reference's 20-term series / closed form (exact to ~1e-16), at 1000 log-spaced x in
    [1e-8, 3]. The bounds, from the kernel's formulas:

    * x < 1e-3, the series 1 - x/2 + x^2/6 and -1/2 + x/3 - x^2/8: alternating series with
      falling terms, so the truncation is below the first term left out, x^3/24 and x^3/30;
      plus a few roundings of terms <= 1: 4 eps.
    * x >= 1e-3, g = -expm1(-x) / x: a few roundings, 4 eps relative. dg/dx = (e^-x (1 + x) -
      1) / x^2: e^-x (1 + x) <= 1 is rounded ~3 times (2 eps in all, the subtraction of 1 is
      exact by Sterbenz for x < 1.67), and that absolute error is divided by x^2, 4 eps / x^2
      with a margin of 2, plus 4 eps relative for the division. At x = 1e-3 that is 9e-10, at
      x = 0.04 (0.5 m/s in the dynamic lag model) 6e-13.
    """
    x = np.geomspace(1e-8, 3.0, 1000)
    g_k, d_g_k = _kernels_mean_factor(x)
    g_r, d_g_r = ref.mean_factor(x)
    series = x < mpc.lag_kernels.SERIES_BELOW
    bound_g = np.where(series, x ** 3 / 24.0 + 4 * EPS, 4 * EPS * g_r)
    bound_d_g = np.where(series, x ** 3 / 30.0 + 4 * EPS, 4 * EPS / x ** 2 + 4 * EPS * np.abs(d_g_r))
    assert np.all(np.abs(g_k - g_r) <= bound_g)
    assert np.all(np.abs(d_g_k - d_g_r) <= bound_d_g)
    # The series' truncation is real, not a bound never reached: at the threshold it is the
    # larger part of the error, x^3/24 = 4.2e-11 on g.
    edge = series & (x > 0.5 * mpc.lag_kernels.SERIES_BELOW)
    assert np.max(np.abs(g_k - g_r)[edge]) > 1e-12


def test_the_reference_mean_factor_is_exact_to_a_few_ulps():
    """The reference's g and dg/dx against the closed forms evaluated in 60-digit decimal
    arithmetic (where the cancellation of e^-x (1 + x) - 1 costs at most 16 of them), at 200
    log-spaced x in [1e-8, 3], across its switch from series to closed form at 0.5: within
    4 eps relative (a handful of roundings; the 20-term series' truncation is below 1e-25)."""
    x = np.geomspace(1e-8, 3.0, 200)
    exact_g, exact_d_g = [], []
    with decimal.localcontext() as context:
        context.prec = 60
        for value in x:
            v = decimal.Decimal(float(value))       # the double exactly
            decay = (-v).exp()
            exact_g.append(float((1 - decay) / v))
            exact_d_g.append(float((decay * (1 + v) - 1) / (v * v)))
    g, d_g = ref.mean_factor(x)
    assert np.all(np.abs(g - exact_g) <= 4 * EPS * np.abs(exact_g))
    assert np.all(np.abs(d_g - exact_d_g) <= 4 * EPS * np.abs(exact_d_g))


MODEL_CASES = (["kinematic-2ws", "kinematic-4ws"]
               + [f"dynamic-{'4ws' if f else '2ws'}-{'printed' if p else 'corrected'}" for f in (False, True)
                  for p in (False, True)]
               + [f"lag-{k}-{w}" for k in ("dynamic", "kinematic") for w in ("2ws", "4ws")])


def _reference_function_and_jacobians(case: str, params, lag):
    """(f(z, u), its hand-written (z, u) -> (A, B), nz, nu) of one reference model
    (continuous f for the plain bicycles, the discrete step at Ts 0.03 s for the lag models)."""
    four_ws = "4ws" in case
    car = ref.car_of(params)
    nu = 3 if four_ws else 2
    if case.startswith("kinematic"):
        variant = dict(car=car, four_wheel_steering=four_ws)
        return (lambda z, u: ref.kinematic_f(z, u, **variant), lambda z, u: ref.kinematic_jacobians(z, u, **variant),
                4, nu)
    if case.startswith("dynamic"):
        variant = dict(car=car, four_wheel_steering=four_ws, printed_heading="printed" in case)
        return (lambda z, u: ref.dynamic_f(z, u, **variant), lambda z, u: ref.dynamic_jacobians(z, u, **variant),
                6, nu)
    variant = dict(car=car, lag=lag, four_wheel_steering=four_ws, ts_s=0.03)
    if "dynamic" in case:
        return (lambda z, u: ref.lag_dynamic_step(z, u, **variant),
                lambda z, u: ref.lag_dynamic_jacobians(z, u, **variant), 10 if four_ws else 9, nu)
    return (lambda z, u: ref.lag_kinematic_step(z, u, **variant),
            lambda z, u: ref.lag_kinematic_jacobians(z, u, **variant), 7 if four_ws else 6, nu)


@pytest.mark.parametrize("case", MODEL_CASES)
def test_the_references_jacobians_are_the_derivatives_of_its_functions(params, lag, case):
    """The hand-written Jacobians against central differences of the reference's own f, at
    1000 random states (X, Y near the origin: the steps' X + Ts X' would otherwise round to
    ~1e-13 m, which the difference quotient turns into ~1e-7). Steps h = 1e-6 max(1, |z_j|):
    the truncation h^2/6 |f'''| is ~1e-12 x (f''' <= ~1e4 at 0.5 m/s: the tyre terms go as
    C / (m vx^3)), the rounding eps |f| / h ~ 2e-10 |f| with |f| <= ~300, so ~1e-7 in all;
    tolerance 1e-6 of the row's largest entry, or of 1."""
    f, jacobians, nz, nu = _reference_function_and_jacobians(case, params, lag)
    rng = np.random.default_rng(sum(map(ord, case)))
    z = rng.uniform(-0.3, 0.3, (STATES, nz))
    z[:, 0] = _speeds(rng, high=45.0 if case.startswith("lag-kinematic") and _oversteers(params) else 30.0)
    z[:, 1] = rng.uniform(-4.0 * math.pi, 4.0 * math.pi, STATES)
    if nz >= 6 and not case.startswith("lag-kinematic"):
        z[:, 4] = rng.uniform(-3.0, 3.0, STATES)
        z[:, 5] = rng.uniform(-1.5, 1.5, STATES)
    u = _inputs(rng, nu == 3)
    point = np.concatenate([z, u], axis=1)
    columns = []
    for j in range(nz + nu):
        h = 1e-6 * np.maximum(1.0, np.abs(point[:, j]))
        up, down = point.copy(), point.copy()
        up[:, j] += h
        down[:, j] -= h
        columns.append((f(up[:, :nz], up[:, nz:]) - f(down[:, :nz], down[:, nz:])) / (2.0 * h[:, None]))
    numeric = np.stack(columns, axis=-1)
    a, b = jacobians(z, u)
    analytic = np.concatenate([a, b], axis=-1)
    scale = np.maximum(1.0, np.max(np.abs(analytic), axis=-1, keepdims=True))
    assert np.all(np.abs(numeric - analytic) <= 1e-6 * scale)
