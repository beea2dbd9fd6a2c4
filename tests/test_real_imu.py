"""The real IMU of issue 23 (noise.imu.model: real) and the filter on 3D roads: the specific
force against analytic cases, the biases' random walk, the filter's consistency on a short
bicycle run (the noise-off pin on both plants is in tests/test_estimation.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.types import VehicleState
from rcvsim.estimation import ekf, model
from rcvsim.estimation.channels import CarSensors, road_up_body, specific_force_mps2
from rcvsim.estimation.config import REAL_IMU, ChannelSpec, ImuSpec
from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import simulate

TS_S = 0.03
G = 9.81
WHEELS = model.wheel_positions_m(lf_m=1.1, lr_m=0.9, track_width_m=1.5)
# The sensors' arithmetic is a handful of float operations on O(10) numbers.
FLOAT_TOLERANCE = 1e-12


def _sensors(imu: ImuSpec, *, enabled: bool = False, seed: int = 1) -> CarSensors:
    return CarSensors(ChannelSpec(enabled=enabled, imu=imu), rng=np.random.default_rng(seed), ts_s=TS_S,
                      wheel_positions_m=WHEELS, wheel_radius_m=0.3, gravity_mps2=G)


@pytest.mark.parametrize("grade_rad,bank_rad", [(0.1, 0.0), (0.0, -0.06), (-0.0997, 0.04)])
def test_a_car_at_rest_on_a_grade_and_bank_reads_the_components_of_g(grade_rad, bank_rad):
    """At rest the accelerometer reads the ground's push, +g along the world's up axis: on a road
    rising ahead by theta, g sin(theta) forward; on one falling to the left by phi, g sin(phi)
    cos(theta) to the right (-y)."""
    sensors = _sensors(REAL_IMU)
    rest = VehicleState(x_m=0.0, y_m=0.0, yaw_rad=0.3, vx_mps=0.0, vy_mps=0.0, yaw_rate_radps=0.0)
    for _ in range(3):
        r = sensors.read(rest, steer_front_rad=0.0, steer_rear_rad=0.0, grade_rad=grade_rad, bank_rad=bank_rad)
        assert r.ax_mps2 == pytest.approx(G * math.sin(grade_rad), abs=FLOAT_TOLERANCE)
        assert r.ay_mps2 == pytest.approx(-G * math.sin(bank_rad) * math.cos(grade_rad), abs=FLOAT_TOLERANCE)
    up = road_up_body(grade_rad=grade_rad, bank_rad=bank_rad)
    assert math.fsum(u * u for u in up) == pytest.approx(1.0, abs=FLOAT_TOLERANCE)   # a unit vector


def test_a_steady_turn_reads_v_times_r_plus_the_lever_arm_term():
    """Flat road, vx = 12 m/s, r = 0.25 rad/s, no side slip: the CoG accelerates v r = 3 m/s^2 to
    the left; an IMU 0.4 m ahead and 0.1 m left of it also feels -r^2 l (0.025 and 0.00625 m/s^2
    towards the centre of rotation's axis through the CoG)."""
    v, r = 12.0, 0.25
    lever = (0.4, 0.1)
    sensors = _sensors(ImuSpec(model="real", lever_arm_m=lever))
    psi = 0.0
    for _k in range(5):
        state = VehicleState(x_m=0.0, y_m=0.0, yaw_rad=psi, vx_mps=v, vy_mps=0.0, yaw_rate_radps=r)
        reading = sensors.read(state, steer_front_rad=0.0, steer_rear_rad=0.0)
        psi += r * TS_S
    assert reading.ax_mps2 == pytest.approx(-r * r * lever[0], abs=1e-9)
    assert reading.ay_mps2 == pytest.approx(v * r - r * r * lever[1], abs=1e-9)
    # The same by the function, and with a yaw acceleration its tangential term alpha x l.
    fx, fy = specific_force_mps2(accel_cog_mps2=(0.0, v * r), up_body=(0.0, 0.0, 1.0), yaw_rate_radps=r,
                                 yaw_accel_radps2=0.5, lever_arm_m=lever, gravity_mps2=G)
    assert fx == pytest.approx(-r * r * lever[0] - 0.5 * lever[1], abs=FLOAT_TOLERANCE)
    assert fy == pytest.approx(v * r - r * r * lever[1] + 0.5 * lever[0], abs=FLOAT_TOLERANCE)


def test_the_ideal_imu_reads_no_gravity():
    sensors = _sensors(ImuSpec())
    rest = VehicleState(x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0, yaw_rate_radps=0.0)
    for _ in range(2):
        r = sensors.read(rest, steer_front_rad=0.0, steer_rear_rad=0.0, grade_rad=0.1, bank_rad=0.05)
        assert r.ax_mps2 == 0.0 and r.ay_mps2 == 0.0


def test_the_biases_walk_with_the_configured_density():
    """Each step adds N(0, walk^2 dt) to each bias: over 4000 steps the increments' sample
    variance is within 4 standard errors (sqrt(2 / 4000) = 2.2 % each) of walk^2 dt, and
    their mean is near zero."""
    imu = ImuSpec(model="real", yaw_rate_bias_walk_radps_per_sqrt_s=0.01, accel_bias_walk_mps2_per_sqrt_s=0.2)
    sensors = _sensors(imu, enabled=True, seed=3)
    state = VehicleState(x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=5.0, vy_mps=0.0, yaw_rate_radps=0.0)
    biases = []
    n = 4000
    for _ in range(n + 1):
        sensors.read(state, steer_front_rad=0.0, steer_rear_rad=0.0)
        biases.append(sensors.biases)
    steps = np.diff(np.array(biases), axis=0)
    expected = np.array([0.01, 0.2, 0.2]) ** 2 * TS_S
    variance = steps.var(axis=0, ddof=1)
    np.testing.assert_allclose(variance / expected, 1.0, atol=4.0 * math.sqrt(2.0 / n))
    assert np.all(np.abs(steps.mean(axis=0)) < 4.0 * np.sqrt(expected / n))


def test_real_imu_keys_parse_and_short_form():
    scenario = load_scenario("sturn_noisy", overrides=["estimator=ekf", "noise.imu=real"])
    assert scenario.noise.channels.imu == REAL_IMU
    scenario = load_scenario("sturn_noisy", overrides=["estimator=ekf", "noise.imu={model: real, lever_arm_m: [0, 0]}"])
    assert scenario.noise.channels.imu.lever_arm_m == (0.0, 0.0)
    assert scenario.noise.channels.imu.accel_bias_sigma_mps2 == REAL_IMU.accel_bias_sigma_mps2


def test_the_filter_with_the_map_is_consistent_on_a_bicycle_run_where_the_planar_one_breaks(monkeypatch):
    """banked_sturn's first 20 s on the bicycle (the flat straight, then the 4 % rise and the
    superelevated first curve), noise on, the real IMU, seed 5 (no tuning seed). With the map's
    grade and bank the filter takes gravity out of the specific force: average NEES 4.66 over
    the 667 steps (a consistent filter's is 6; one run's steps are correlated, so its mean
    spreads far wider than the band of 667 independent values, [5.6, 6.5]), the GNSS position's
    NIS 1.99 (2 dof), the heading 5.5x better than the raw GNSS heading. The same filter on a flat
    map (the planar filter of issue 15) reads the road's g components as acceleration: NEES
    1675, NIS 26.3, heading 0.30x. Bounds: the chi-square spread of one run's mean, and for the
    planar filter a factor ~1.5 below its numbers."""
    scenario = load_scenario("banked_sturn", overrides=["estimator=ekf", "noise.enabled=true", "noise.imu=real",
                                                        "duration_s=20"])
    result = simulate(scenario=scenario, controller="dynamic-4ws", plant="bicycle", seed=5)
    m = result.metrics
    assert 2.0 < m["nees_mean"] < 10.0, m["nees_mean"]
    assert 1.5 < m["nis_position_mean"] < 2.5, m["nis_position_mean"]
    low, high = m["nis_position_mean_band"]
    assert low < 2.0 < high and m["nis_position_dof"] == 2
    assert m["heading_error_ratio"] > 4.0
    flat = ((1.0, 1.0), (0.0, 0.0, 1.0))
    monkeypatch.setattr(ekf.Ekf, "_road", lambda self, s: flat)
    planar = simulate(scenario=scenario, controller="dynamic-4ws", plant="bicycle", seed=5).metrics
    assert planar["nees_mean"] > 1000.0 and planar["nis_position_mean"] > 15.0
    assert planar["heading_error_ratio"] < 0.5
