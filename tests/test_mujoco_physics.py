"""Physics of the MuJoCo RCV against analytic references (issue 3 acceptance).

Each test drives MujocoPlant with a simple open-loop or speed-hold input and compares with a
closed-form reference, with the tolerance stated in the assertion.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.types import Command, VehicleState
from rcvsim.paths.path import Straight, build_path
from rcvsim.plants.base import PlantStatus
from rcvsim.plants.mujoco import model as mjmodel
from rcvsim.plants.mujoco.params import load_mujoco_params
from rcvsim.plants.mujoco.plant import MujocoPlant
from rcvsim.road.road import Road
from rcvsim.road.surface import FlatSurface, InclinedPlane

TS = 0.03


def make_plant(params, *, surface=None, friction=0.9, width_m=400.0, length_m=800.0):
    road = Road(centreline=build_path([Straight(length_m)], start_xy_m=(-0.5 * length_m, 0.0), spacing_m=1.0),
                surface=surface if surface is not None else FlatSurface(), width_m=width_m, friction=friction)
    return MujocoPlant(road=road, params=params, visual_road=False)


def speed_hold(vx_ref, obs, gain=2.0):
    return max(-3.0, min(3.0, gain * (vx_ref - obs.state.vx_mps)))


def effective_mass_kg(params):
    # The spinning wheels add I/r^2 each to the mass being decelerated.
    return params.mass_kg + 4 * load_mujoco_params().wheel_spin_inertia_kgm2 / params.wheel_radius_m**2


def test_static_wheel_loads_split_by_lr_over_lf(params):
    plant = make_plant(params)
    plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 0.0))
    obs = plant.advance(Command(0.0, 0.0), duration_s=1.0)
    loads = [w.normal_load_n for w in obs.wheels]
    total = sum(loads)
    assert total == pytest.approx(params.mass_kg * params.gravity_mps2, rel=0.01)
    front_share = (loads[0] + loads[1]) / total
    assert front_share == pytest.approx(params.lr_m / params.wheelbase_m, rel=0.02)
    assert loads[0] == pytest.approx(loads[1], rel=1e-6) and loads[2] == pytest.approx(loads[3], rel=1e-6)


def test_steady_cornering_matches_linear_bicycle_yaw_rate_gain(params):
    # r / delta = vx / (L + K vx^2), K = m / L (lr / Cf - lf / Cr) (Cf, Cr per axle).
    delta, vx_ref = 0.03, 10.0
    plant = make_plant(params)
    obs = plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, vx_ref))
    rates, speeds, ays = [], [], []
    for _k in range(int(6.0 / TS)):
        obs = plant.advance(Command(speed_hold(vx_ref, obs), delta), duration_s=TS)
        if obs.time_s > 5.0:
            rates.append(obs.state.yaw_rate_radps)
            speeds.append(obs.state.vx_mps)
            ays.append(obs.ay_mps2)
    assert obs.status is PlantStatus.OK
    vx = float(np.mean(speeds))
    L = params.wheelbase_m
    K = params.mass_kg / L * (params.lr_m / params.cornering_stiffness_front_npr
                              - params.lf_m / params.cornering_stiffness_rear_npr)
    expected = vx * delta / (L + K * vx**2)
    assert abs(vx - vx_ref) < 0.5  # the P speed hold leaves ~0.2 m/s; the reference uses the measured vx
    assert 0.5 < float(np.mean(ays)) <= 2.0  # the linear range the test is about
    assert float(np.mean(rates)) == pytest.approx(expected, rel=0.10)
    # Steady state: true ay is yaw rate times speed (v_dot_y ~ 0) within 2 %.
    assert float(np.mean(ays)) == pytest.approx(float(np.mean(rates)) * vx, rel=0.02)


@pytest.mark.parametrize("friction", [0.9, 0.5])
def test_max_steady_lateral_acceleration_is_mu_g(params, friction):
    # Ramp steer at constant speed until the tyres saturate; smoothed over 0.3 s.
    vx_ref, ramp_s = 10.0, 20.0
    plant = make_plant(params, friction=friction)
    obs = plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, vx_ref))
    ays, saturated = [], 0
    for _k in range(int(ramp_s / TS)):
        delta = params.steer_max_rad * min(1.0, obs.time_s / ramp_s)
        obs = plant.advance(Command(speed_hold(vx_ref, obs), delta), duration_s=TS)
        ays.append(obs.ay_mps2)
        saturated = max(saturated, sum(w.saturated for w in obs.wheels))
    assert obs.status is PlantStatus.OK
    smoothed = np.convolve(ays, np.ones(10) / 10, mode="valid")
    max_ay = float(np.max(np.abs(smoothed)))
    assert max_ay == pytest.approx(friction * params.gravity_mps2, rel=0.10)
    assert saturated >= 2  # the limit was reached, not just approached


def test_coast_down_matches_drag_plus_rolling_resistance(params):
    plant = make_plant(params)
    obs = plant.reset(initial_state=VehicleState(-300.0, 0.0, 0.0, 15.0))
    obs = plant.advance(Command(0.0, 0.0), duration_s=1.0)
    v0, t0 = obs.state.vx_mps, obs.time_s
    obs = plant.advance(Command(0.0, 0.0), duration_s=2.0)
    v1, t1 = obs.state.vx_mps, obs.time_s
    measured = (v0 - v1) / (t1 - t0)
    v_mid = 0.5 * (v0 + v1)  # drag ~ v^2 is close to linear over 15 -> 14 m/s
    force = (params.mass_kg * params.gravity_mps2 * params.rolling_resistance_coeff
             + 0.5 * params.air_density_kgpm3 * params.drag_coefficient * params.frontal_area_m2 * v_mid**2)
    assert measured == pytest.approx(force / params.mass_kg, rel=0.10)
    # With the wheels' rotational inertia included the match is much closer.
    assert measured == pytest.approx(force / effective_mass_kg(params), rel=0.01)


def test_free_rolling_on_10_percent_grade(params):
    theta = math.atan(0.10)
    plant = make_plant(params, surface=InclinedPlane(grade=0.10, downhill_heading_rad=0.0))
    obs = plant.reset(initial_state=VehicleState(-300.0, 0.0, 0.0, 2.0))
    assert obs.grade_rad == pytest.approx(-theta, abs=1e-6)
    obs = plant.advance(Command(0.0, 0.0), duration_s=0.5)
    v0, t0 = obs.state.vx_mps, obs.time_s
    obs = plant.advance(Command(0.0, 0.0), duration_s=3.0)
    v1, t1 = obs.state.vx_mps, obs.time_s
    measured = (v1 - v0) / (t1 - t0)
    v_mid = 0.5 * (v0 + v1)
    force = (params.mass_kg * params.gravity_mps2
             * (math.sin(theta) - params.rolling_resistance_coeff * math.cos(theta))
             - 0.5 * params.air_density_kgpm3 * params.drag_coefficient * params.frontal_area_m2 * v_mid**2)
    assert measured == pytest.approx(force / params.mass_kg, rel=0.10)
    assert measured == pytest.approx(force / effective_mass_kg(params), rel=0.02)


def test_car_parked_on_6_percent_bank_stays_put(params):
    # Road falls to the car's left (downhill toward +y while heading +x).
    plant = make_plant(params, surface=InclinedPlane(grade=0.06, downhill_heading_rad=0.5 * math.pi))
    obs = plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 0.0))
    assert obs.bank_rad == pytest.approx(math.atan(0.06), abs=1e-6)
    start = obs.state
    obs = plant.advance(Command(0.0, 0.0), duration_s=5.0)
    drift = math.hypot(obs.state.x_m - start.x_m, obs.state.y_m - start.y_m)
    assert drift < 0.02
    assert abs(obs.state.yaw_rad - start.yaw_rad) < 1e-3
    # Gravity is excluded from ay: at rest on the bank the true lateral acceleration is ~0.
    assert abs(obs.ay_mps2) < 0.01


def test_steering_never_exceeds_angle_or_rate_limits(params):
    plant = make_plant(params)
    plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 8.0))
    dt = load_mujoco_params().timestep_s
    model, data = plant.model, plant.data
    qpos = [model.jnt_qposadr[model.joint(mjmodel.steer_joint(c)).id] for c in mjmodel.CORNERS]
    rng = np.random.default_rng(3)
    previous = data.qpos[qpos].copy()
    max_angle, max_rate = 0.0, 0.0
    command = Command(0.0, 0.0, 0.0)
    for k in range(int(4.0 / dt)):
        if k % 40 == 0:  # a new command beyond the limits every 0.2 s
            command = Command(0.0, float(rng.choice([-0.5, 0.5])), float(rng.uniform(-0.5, 0.5)))
        plant.advance(command, duration_s=dt)
        angles = data.qpos[qpos].copy()
        max_angle = max(max_angle, float(np.max(np.abs(angles))))
        max_rate = max(max_rate, float(np.max(np.abs(angles - previous))) / dt)
        previous = angles
    # The set-point never exceeds the limit; the servo (kp = 8000 N m/rad) yields ~0.1 mrad to
    # the wheels' gyroscopic moments as the body rolls, hence 1 mrad of tolerance.
    assert max_angle <= params.steer_max_rad + 1e-3
    assert max_angle > params.steer_max_rad - 0.01  # the limit was actually reached
    assert max_rate <= params.steer_rate_max_radps * 1.01
    assert max_rate > params.steer_rate_max_radps * 0.9
