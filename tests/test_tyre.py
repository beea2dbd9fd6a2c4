"""The combined-slip Magic Formula tyre with relaxation dynamics (rcvsim.plants.mujoco.tyre)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rcvsim.plants.mujoco.model import corner_layouts
from rcvsim.plants.mujoco.params import load_mujoco_params
from rcvsim.plants.mujoco.tyre import TyreInputError, TyreModel, rolling_resistance_torque_nm

MU = 0.9


@pytest.fixture(scope="module")
def mj():
    return load_mujoco_params()


@pytest.fixture
def tyre(params, mj):
    loads = [c.static_load_n for c in corner_layouts(params, mj)]
    stiffness = [0.5 * params.cornering_stiffness_front_npr] * 2 + [0.5 * params.cornering_stiffness_rear_npr] * 2
    return TyreModel(params=mj.tyre, nominal_load_n=loads, cornering_stiffness_npr=stiffness,
                     wheel_radius_m=params.wheel_radius_m,
                     wheel_spin_inertia_kgm2=mj.wheel_spin_inertia_kgm2, gravity_mps2=params.gravity_mps2)


def test_each_axle_has_thesis_cornering_stiffness_at_static_load(tyre, params):
    # Finite-difference slope of Fy at zero slip, summed over the two wheels of an axle.
    h = 1e-5
    for wheels, expected in (((0, 1), params.cornering_stiffness_front_npr),
                             ((2, 3), params.cornering_stiffness_rear_npr)):
        slope = 0.0
        for w in wheels:
            fz = tyre.nominal_load_n[w]
            fy_plus = tyre.steady_force(w, slip_ratio=0.0, tan_slip_angle=h, normal_load_n=fz, road_friction=MU)[1]
            fy_minus = tyre.steady_force(w, slip_ratio=0.0, tan_slip_angle=-h, normal_load_n=fz, road_friction=MU)[1]
            slope += (fy_plus - fy_minus) / (2 * h)
        assert slope == pytest.approx(expected, rel=1e-4)


def test_longitudinal_slip_stiffness_is_per_load_times_load(tyre, mj):
    h = 1e-6
    fz = tyre.nominal_load_n[2]
    fx = tyre.steady_force(2, slip_ratio=h, tan_slip_angle=0.0, normal_load_n=fz, road_friction=MU)[0]
    assert fx / h == pytest.approx(mj.tyre.longitudinal_stiffness_per_load * fz, rel=1e-4)


def test_peak_force_is_mu_fz_and_friction_circle_holds(tyre):
    fz = tyre.nominal_load_n[0]
    kappas = np.linspace(-1.0, 1.0, 41)
    alphas = np.linspace(-0.6, 0.6, 41)
    peak = 0.0
    for kappa in kappas:
        for alpha in alphas:
            fx, fy = tyre.steady_force(0, slip_ratio=kappa, tan_slip_angle=alpha, normal_load_n=fz, road_friction=MU)
            magnitude = math.hypot(fx, fy)
            assert magnitude <= MU * fz * (1 + 1e-12)
            peak = max(peak, magnitude)
    assert peak == pytest.approx(MU * fz, rel=0.01)
    # Pure lateral: the maximum over slip angle is mu Fz (at nominal load mu is unscaled).
    pure = max(abs(tyre.steady_force(0, slip_ratio=0.0, tan_slip_angle=a, normal_load_n=fz, road_friction=MU)[1])
               for a in np.linspace(0.0, 0.6, 6001))
    assert pure == pytest.approx(MU * fz, rel=1e-5)


def test_combined_slip_reduces_lateral_force(tyre):
    fz = tyre.nominal_load_n[0]
    alpha = 0.08
    fy_pure = tyre.steady_force(0, slip_ratio=0.0, tan_slip_angle=alpha, normal_load_n=fz, road_friction=MU)[1]
    fy_braking = tyre.steady_force(0, slip_ratio=-0.1, tan_slip_angle=alpha, normal_load_n=fz, road_friction=MU)[1]
    assert 0.0 < fy_braking < 0.8 * fy_pure


def test_load_sensitivity_is_sublinear(tyre):
    fz0 = tyre.nominal_load_n[0]
    c0 = tyre.cornering_stiffness_npr(0, fz0)
    c2 = tyre.cornering_stiffness_npr(0, 2 * fz0)
    assert c0 < c2 < 2 * c0
    assert tyre.friction_coefficient(0, 2 * fz0, MU) < MU < tyre.friction_coefficient(0, 0.5 * fz0, MU)


def test_relaxation_is_first_order_lag_at_speed(tyre, mj):
    # Constant lateral slip velocity at constant speed: tan(alpha) -> -vy/vx with time constant sigma/vx.
    speed, vy, dt = 10.0, -0.5, 0.005
    sigma = mj.tyre.lateral_relaxation_length_m
    fz = tyre.nominal_load_n[0]
    for k in range(1, 41):
        tyre.step_wheel(0, vx_mps=speed, vy_mps=vy, rolling_speed_mps=speed, normal_load_n=fz,
                        in_contact=True, road_friction=MU, dt_s=dt)
        expected = -vy / speed * (1.0 - math.exp(-k * dt * speed / sigma))
        assert math.tan(tyre.slip_angle_rad[0]) == pytest.approx(expected, rel=1e-9)


def test_standstill_tyre_is_a_spring_and_sliding_does_not_wind_up(tyre, mj):
    fz = tyre.nominal_load_n[0]
    # 1 mm of lateral creep at standstill: force = C_alpha / sigma * deflection (damping off: v = 0 after).
    tyre.step_wheel(0, vx_mps=0.0, vy_mps=-0.1, rolling_speed_mps=0.0, normal_load_n=fz,
                    in_contact=True, road_friction=MU, dt_s=0.01)
    fx, fy = tyre.step_wheel(0, vx_mps=0.0, vy_mps=0.0, rolling_speed_mps=0.0, normal_load_n=fz,
                             in_contact=True, road_friction=MU, dt_s=0.01)
    sigma = mj.tyre.lateral_relaxation_length_m
    assert fy == pytest.approx(
        tyre.steady_force(0, slip_ratio=0.0, tan_slip_angle=1e-3 / sigma, normal_load_n=fz, road_friction=MU)[1],
        rel=1e-12)
    # ~linear spring C_alpha / sigma (the Magic Formula curvature costs 0.1 % at this slip)
    assert fy == pytest.approx(tyre.cornering_stiffness0_npr[0] / sigma * 1e-3, rel=2e-3)
    assert fx == 0.0
    # Sliding far: the deflection is capped at max_normalised_slip peak slips.
    for _ in range(200):
        tyre.step_wheel(0, vx_mps=0.0, vy_mps=-1.0, rolling_speed_mps=0.0, normal_load_n=fz,
                        in_contact=True, road_friction=MU, dt_s=0.01)
    _, alpha_pk = tyre._peak_slips(0, fz, MU)
    assert tyre.deflection_y_m[0] / mj.tyre.lateral_relaxation_length_m == pytest.approx(
        mj.tyre.max_normalised_slip * alpha_pk, rel=1e-9)
    assert tyre.saturated[0]


def test_airborne_tyre_makes_no_force_and_relaxes(tyre):
    tyre.step_wheel(1, vx_mps=5.0, vy_mps=1.0, rolling_speed_mps=4.0, normal_load_n=1000.0,
                    in_contact=True, road_friction=MU, dt_s=0.005)
    forces = tyre.step_wheel(1, vx_mps=5.0, vy_mps=1.0, rolling_speed_mps=4.0, normal_load_n=1000.0,
                             in_contact=False, road_friction=MU, dt_s=0.005)
    assert forces == (0.0, 0.0)
    assert not tyre.saturated[1]
    # The deflection decays (it does not snap to zero when a wheel skips for one sub-step).
    before = tyre.deflection_y_m[1]
    for _ in range(100):
        tyre.step_wheel(1, vx_mps=5.0, vy_mps=1.0, rolling_speed_mps=4.0, normal_load_n=0.0,
                        in_contact=False, road_friction=MU, dt_s=0.005)
    # 0.5 s at 5 m/s over sigma_y = 0.4 m: exp(-6.25) ~ 0.002
    assert 0.0 < abs(tyre.deflection_y_m[1]) < 3e-3 * abs(before)


def test_rolling_resistance_torque_opposes_rolling(params):
    kwargs = dict(normal_load_n=1500.0, coefficient=params.rolling_resistance_coeff,
                  wheel_radius_m=params.wheel_radius_m, blend_mps=0.1)
    full = params.rolling_resistance_coeff * 1500.0 * params.wheel_radius_m
    assert rolling_resistance_torque_nm(rolling_speed_mps=5.0, **kwargs) == pytest.approx(-full)
    assert rolling_resistance_torque_nm(rolling_speed_mps=-5.0, **kwargs) == pytest.approx(full)
    assert rolling_resistance_torque_nm(rolling_speed_mps=0.0, **kwargs) == 0.0


def test_bad_calibration_is_rejected(mj):
    with pytest.raises(TyreInputError, match="nominal_load_n: must be finite and positive"):
        TyreModel(params=mj.tyre, nominal_load_n=[0.0], cornering_stiffness_npr=[1.0],
                  wheel_radius_m=0.3, wheel_spin_inertia_kgm2=0.6, gravity_mps2=9.81)
    with pytest.raises(TyreInputError, match="equal non-zero length"):
        TyreModel(params=mj.tyre, nominal_load_n=[1.0, 2.0], cornering_stiffness_npr=[1.0],
                  wheel_radius_m=0.3, wheel_spin_inertia_kgm2=0.6, gravity_mps2=9.81)


@pytest.mark.parametrize("load_n", [0.5, 900.0, 1500.0, 2600.0])
@pytest.mark.parametrize("wheel", [0, 3])
def test_step_wheel_forces_are_the_steady_forces_of_its_slips(tyre, wheel, load_n):
    """step_wheel and steady_force call the same compiled formulas, but step_wheel reaches the
    normalised slips from the deflections (u / (sigma kappa_pk)) and steady_force from the slips
    it reports (kappa / kappa_pk): at speed, with no low-speed damping, the step's force is the
    steady force of its slips, equal to rounding (1e-12), at a floored load (0.5 N < 1e-3 Fz0) too."""
    rng = np.random.default_rng(wheel)
    for _ in range(20):
        tyre.reset()
        vx = rng.uniform(5.0, 20.0)
        fx, fy = tyre.step_wheel(wheel, vx_mps=vx, vy_mps=rng.uniform(-0.4, 0.4),
                                 rolling_speed_mps=vx * (1.0 + rng.uniform(-0.05, 0.05)),
                                 normal_load_n=load_n, in_contact=True, road_friction=MU, dt_s=0.005)
        steady = tyre.steady_force(wheel, slip_ratio=tyre.slip_ratio[wheel],
                                   tan_slip_angle=math.tan(tyre.slip_angle_rad[wheel]),
                                   normal_load_n=load_n, road_friction=MU)
        assert (fx, fy) == pytest.approx(steady, rel=1e-12, abs=1e-12 * load_n)
        assert fx != 0.0 and fy != 0.0
