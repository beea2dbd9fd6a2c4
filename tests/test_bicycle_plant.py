"""The thesis's simulator as a plant (rcvsim.plants.bicycle) against analytic references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.models import DynamicBicycle
from mpc.types import Command, RoadFeel, VehicleState
from rcvsim.paths.path import Straight, build_path
from rcvsim.plants.base import PlantStatus
from rcvsim.plants.bicycle import BicyclePlant
from rcvsim.road.road import Road
from rcvsim.road.surface import FlatSurface, InclinedPlane

TS_S = 0.03


def _fit_circle(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Least-squares circle (Kasa): returns centre x, centre y, radius."""
    a = np.stack([2 * x, 2 * y, np.ones_like(x)], axis=-1)
    (cx, cy, c), *_ = np.linalg.lstsq(a, x ** 2 + y ** 2, rcond=None)
    return cx, cy, math.sqrt(c + cx ** 2 + cy ** 2)


def _drive(plant: BicyclePlant, *, command_for, duration_s: float):
    """Hold command_for(observation) for each control period; return the observations."""
    obs = plant.reset(initial_state=command_for.initial)
    out = [obs]
    for _ in range(int(round(duration_s / TS_S))):
        obs = plant.advance(command_for(obs), duration_s=TS_S)
        out.append(obs)
    return out


class _HoldSpeed:
    """Constant steering; ax cancels the longitudinal forces at the current state (resistance,
    the tyre forces' -F sin(delta) and r vy) plus a gentle pull toward the target speed."""

    def __init__(self, *, plant: BicyclePlant, params, speed_mps, steer_front_rad, steer_rear_rad=0.0):
        self._model = DynamicBicycle(params=params, four_wheel_steering=True, mass_kg=plant.mass_kg)
        self._speed = speed_mps
        self._steer = (steer_front_rad, steer_rear_rad)
        self.initial = VehicleState(x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=speed_mps)

    def __call__(self, obs) -> Command:
        s = obs.state
        z = np.array([s.vx_mps, s.yaw_rad, s.x_m, s.y_m, s.vy_mps, s.yaw_rate_radps])
        coast = self._model.derivatives(z, np.array([0.0, *self._steer]))[0]
        return Command(ax_mps2=float(-coast + 1.0 * (self._speed - s.vx_mps)),
                       steer_front_rad=self._steer[0], steer_rear_rad=self._steer[1])


@pytest.mark.parametrize("speed_mps,steer_front,steer_rear", [
    (10.0, 0.03, 0.0),
    (15.0, 0.03, 0.0),
    (15.0, 0.02, -0.01),     # counter-phase 4WS: the linear model uses delta_f - delta_r
    (20.0, 0.015, 0.005),    # in-phase rear steering
])
def test_dynamic_regime_holds_the_linear_steady_state_circle(speed_mps, steer_front, steer_rear, params,
                                                             make_open_road):
    """Above 5 m/s: driven radius == vx / r_ss with r_ss = vx (df - dr) / (L + K vx^2),
    K = m/L (lr/Cf - lf/Cr), within 2 % (small angles, ay <= 4 m/s^2: linear tyre range)."""
    plant = BicyclePlant(params=params, road=make_open_road())
    m, L = plant.mass_kg, params.wheelbase_m
    cf, cr = params.cornering_stiffness_front_npr, params.cornering_stiffness_rear_npr
    k_us = m / L * (params.lr_m / cf - params.lf_m / cr)
    r_ss = speed_mps * (steer_front - steer_rear) / (L + k_us * speed_mps ** 2)
    expected_radius = speed_mps / r_ss
    hold = _HoldSpeed(plant=plant, params=params, speed_mps=speed_mps, steer_front_rad=steer_front,
                      steer_rear_rad=steer_rear)
    observations = _drive(plant, command_for=hold, duration_s=30.0)
    assert all(o.status is PlantStatus.OK for o in observations)
    settled = observations[len(observations) // 3:]          # after 10 s of transient
    vx = np.array([o.state.vx_mps for o in settled])
    assert np.max(np.abs(vx - speed_mps)) < 0.01
    x = np.array([o.state.x_m for o in settled])
    y = np.array([o.state.y_m for o in settled])
    _, _, radius = _fit_circle(x, y)
    assert radius == pytest.approx(expected_radius, rel=0.02)
    # The steady yaw rate agrees too, and differs from the kinematic one (K != 0 matters).
    yaw_rate = np.mean([o.state.yaw_rate_radps for o in settled])
    assert yaw_rate == pytest.approx(r_ss, rel=0.02)
    kinematic = speed_mps * (math.tan(steer_front) - math.tan(steer_rear)) / L
    assert abs(yaw_rate - kinematic) > 0.03 * kinematic
    # True lateral acceleration is vx r; the thesis's v_y dot is ~0 in steady state.
    assert settled[-1].ay_mps2 == pytest.approx(speed_mps * yaw_rate, rel=0.02)
    assert abs(settled[-1].vy_dot_mps2) < 0.01


@pytest.mark.parametrize("steer_front,steer_rear", [(0.2, 0.0), (0.1, -0.1), (0.15, 0.05)])
def test_low_speed_regime_holds_the_lateral_equilibrium(steer_front, steer_rear, params, make_open_road):
    """Below 5 m/s vy and r sit where the dynamic model's v̇y and ṙ vanish (residual < 1e-9:
    Newton converged), vx is held (no resistance in eq 4.1), and the CoG drives a circle of
    radius V / r, V = |(vx, vy)|, within 0.5 % (forward Euler adds only ~(r dt)^2 / 24)."""
    plant = BicyclePlant(params=params, road=make_open_road())
    speed = 3.0
    u = np.array([0.0, steer_front, steer_rear])
    obs = plant.reset(initial_state=VehicleState(x_m=5.0, y_m=-2.0, yaw_rad=0.7, vx_mps=speed))
    model = DynamicBicycle(params=params, four_wheel_steering=True, mass_kg=plant.mass_kg)
    xs, ys = [], []
    for _ in range(400):
        obs = plant.advance(Command(0.0, steer_front, steer_rear), duration_s=TS_S)
        xs.append(obs.state.x_m)
        ys.append(obs.state.y_m)
        s = obs.state
        z = np.array([s.vx_mps, s.yaw_rad, s.x_m, s.y_m, s.vy_mps, s.yaw_rate_radps])
        assert np.max(np.abs(model.derivatives(z, u)[4:])) < 1e-9
    assert obs.state.vx_mps == pytest.approx(speed, rel=1e-12)
    _, _, radius = _fit_circle(np.array(xs), np.array(ys))
    expected = math.hypot(speed, obs.state.vy_mps) / obs.state.yaw_rate_radps
    assert radius == pytest.approx(expected, rel=0.005)
    assert obs.ay_mps2 == pytest.approx(speed * obs.state.yaw_rate_radps, rel=1e-9)


@pytest.mark.parametrize("steer_front,steer_rear", [(0.2, 0.0), (0.1, -0.1)])
def test_low_speed_regime_tends_to_the_kinematic_bicycle_at_the_cog(steer_front, steer_rear, params,
                                                                    make_open_road):
    """At 1 m/s the tyres carry only m vx r (~60 N), so the equilibrium is the kinematic
    bicycle at the CoG: r = vx (tan df - tan dr) / L and vy = vx (lr tan df + lf tan dr) / L,
    within 1 % (the slip the tyres need, m vx^2 lf / (L Cr) relative to lr, is 0.7 %)."""
    plant = BicyclePlant(params=params, road=make_open_road())
    speed, L = 1.0, params.wheelbase_m
    plant.reset(initial_state=VehicleState(x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=speed))
    obs = plant.advance(Command(0.0, steer_front, steer_rear), duration_s=TS_S)
    tf, tr = math.tan(steer_front), math.tan(steer_rear)
    assert obs.state.yaw_rate_radps == pytest.approx(speed * (tf - tr) / L, rel=0.01)
    vy_kinematic = speed * (params.lr_m * tf + params.lf_m * tr) / L
    assert obs.state.vy_mps == pytest.approx(vy_kinematic, rel=0.01, abs=1e-3)


def test_low_speed_equilibrium_holds_the_car_on_a_bank(params, make_open_road):
    """2.2 % bank falling to the left, wheels straight, 3 m/s: the equilibrium includes the bank
    force (residual of v̇y and ṙ with that road feel < 1e-9), so the car slips downhill (vy > 0)
    as the linear steady-state bicycle with a side force Fb = m g sin(bank) at the CoG does:
    r = vx K Fb / m / (L + K vx^2), K = m / L (lr / Cf - lf / Cr), rear force
    Fr = lf (m vx r - Fb) / L, vy = -vx Fr / Cr + lr r; within 1 % (slip angles ~1e-3 rad)."""
    road = make_open_road(InclinedPlane(grade=0.022, downhill_heading_rad=math.pi / 2))
    plant = BicyclePlant(params=params, road=road)
    reset = plant.reset(initial_state=VehicleState(x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=3.0))
    assert reset.bank_rad > 0.0
    obs = plant.advance(Command(0.0, 0.0, 0.0), duration_s=TS_S)
    s = obs.state
    z = np.array([s.vx_mps, s.yaw_rad, s.x_m, s.y_m, s.vy_mps, s.yaw_rate_radps])
    model = DynamicBicycle(params=params, four_wheel_steering=True, mass_kg=plant.mass_kg)
    feel = RoadFeel(grade_rad=reset.grade_rad, bank_rad=reset.bank_rad)
    assert np.max(np.abs(model.derivatives(z, np.zeros(3), feel=feel)[4:])) < 1e-9
    bank_n = plant.mass_kg * params.gravity_mps2 * math.sin(reset.bank_rad)
    m, L, vx = plant.mass_kg, params.wheelbase_m, 3.0
    cf, cr = params.cornering_stiffness_front_npr, params.cornering_stiffness_rear_npr
    k_us = m / L * (params.lr_m / cf - params.lf_m / cr)
    yaw_rate = vx * k_us * bank_n / m / (L + k_us * vx ** 2)
    rear_force = params.lf_m * (m * vx * yaw_rate - bank_n) / L
    assert s.yaw_rate_radps == pytest.approx(yaw_rate, rel=0.01)
    assert s.vy_mps == pytest.approx(-vx * rear_force / cr + params.lr_m * yaw_rate, rel=0.01)
    assert s.vy_mps > 0.0


def test_printed_heading_drives_the_kinematic_radius_at_speed(params, make_open_road):
    """printed_heading=True (the thesis's eq 4.2b as printed) moves X, Y with the kinematic
    heading, so even at 15 m/s the path radius is ~L / tan(delta), not vx / r_ss: the 6 %
    discrepancy the corrected plant removes."""
    speed, steer = 15.0, 0.03
    plant = BicyclePlant(params=params, road=make_open_road(), printed_heading=True)
    hold = _HoldSpeed(plant=plant, params=params, speed_mps=speed, steer_front_rad=steer)
    settled = _drive(plant, command_for=hold, duration_s=30.0)[300:]
    _, _, radius = _fit_circle(np.array([o.state.x_m for o in settled]), np.array([o.state.y_m for o in settled]))
    kinematic_radius = params.wheelbase_m / math.tan(steer)
    assert radius == pytest.approx(kinematic_radius, rel=0.01)


def test_coast_down_and_grade_acceleration(params, make_open_road):
    """Straight, ax = 0, dynamic regime: dvx/dt = -(drag + rolling)/m - g sin(grade). Driving
    downhill on a 10 % plane the grade term accelerates the car."""
    m, g = params.thesis_mass_kg, params.gravity_mps2
    drag_k = 0.5 * params.air_density_kgpm3 * params.drag_coefficient * params.frontal_area_m2
    final_speed = {}
    for grade, heading in ((0.0, 0.0), (0.10, 0.0), (0.10, math.pi)):
        road = make_open_road(InclinedPlane(grade=grade, downhill_heading_rad=0.0))
        plant = BicyclePlant(params=params, road=road, step_s=0.01)
        plant.reset(initial_state=VehicleState(x_m=0.0, y_m=0.0, yaw_rad=heading, vx_mps=12.0))
        vx, dt, n = 12.0, 0.01, 100
        felt = -math.atan(grade) if heading == 0.0 else math.atan(grade)
        # Reference: the same forward-Euler recursion at the plant's 0.01 s step.
        for _ in range(n):
            vx += dt * (-(drag_k * vx * vx + m * g * params.rolling_resistance_coeff) / m - g * math.sin(felt))
        obs = plant.advance(Command(0.0, 0.0, 0.0), duration_s=n * dt)
        assert obs.state.vx_mps == pytest.approx(vx, rel=1e-12)
        assert abs(obs.state.y_m) < 1e-9 and abs(obs.state.vy_mps) < 1e-12
        assert obs.grade_rad == pytest.approx(felt, rel=1e-12)
        final_speed[grade, heading] = obs.state.vx_mps
    # Level: resistance slows the car; downhill 10 % (g sin 5.7 deg = 0.98 m/s^2 > 0.58 m/s^2 of
    # resistance at 12 m/s) speeds it up; uphill slows it more than level.
    assert final_speed[0.10, 0.0] > 12.0 > final_speed[0.0, 0.0] > final_speed[0.10, math.pi]


def _through_5_mps(plant: BicyclePlant, *, start_mps: float, ax_mps2: float, steer) -> np.ndarray:
    """Hold the steering for 1 s at ax = 0, then apply ax_mps2 for 4 s; rows (vx, vy, r, v̇y, ay)
    of the observations while 4 < vx < 6 m/s (the switch at 5 m/s and a second either side)."""
    plant.reset(initial_state=VehicleState(x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=start_mps))
    rows = []
    for k in range(int(round(5.0 / TS_S))):
        obs = plant.advance(Command(0.0 if k * TS_S < 1.0 else ax_mps2, *steer), duration_s=TS_S)
        assert obs.status is PlantStatus.OK
        s = obs.state
        rows.append((s.vx_mps, s.vy_mps, s.yaw_rate_radps, obs.vy_dot_mps2, obs.ay_mps2))
    rows = np.array(rows)
    window = (rows[:, 0] > 4.0) & (rows[:, 0] < 6.0)
    assert window[0] == window[-1] == False      # noqa: E712 -- the window lies inside the run
    return rows[window]


@pytest.mark.parametrize("step_s", [None, 0.01], ids=["step-Ts", "step-0.01"])
@pytest.mark.parametrize("steer", [(0.2, 0.0), (0.1, -0.1)], ids=["2ws", "counter-phase"])
@pytest.mark.parametrize("start_mps,ax_mps2", [(3.0, 1.0), (7.0, -1.0)], ids=["accelerating", "braking"])
def test_handover_at_5_mps_keeps_vy_r_and_ay_continuous(start_mps, ax_mps2, steer, step_s, params,
                                                        make_open_road):
    """Through the switch, both ways, with the steering held: the lateral state only drifts with
    the speed. Below 5 m/s v̇y is that quasi-steady drift, ax d(vy_ss)/d(vx) (<= 0.09 m/s² here);
    above, the dynamic state starts at its equilibrium (v̇y = 0) and then trails the moving
    equilibrium by its ~0.03 s time constant, so at the switch v̇y and ay step by about that
    drift, and switching down vy steps by the trailing offset (0.006 m/s braking with
    counter-phase steering). Bounds, each ~2x what is seen: |v̇y| <= 0.3 m/s²; per 0.03 s step
    |Δvy| <= 0.01 m/s, |Δr| <= 0.015 rad/s (r ~ 0.5 rad/s changes by ax r / vx dt = 0.003) and
    |Δay| <= 0.2 m/s² (ay = vx r changes by ~2 ax r dt = 0.03). Starting the dynamic model from
    vy = 0 at the switch, as the plant did, made vy jump by 0.18 m/s in one step here
    (|v̇y| 5.9 m/s², ay 1.26 -> 7.18 m/s²)."""
    plant = BicyclePlant(params=params, road=make_open_road(), step_s=step_s)
    rows = _through_5_mps(plant, start_mps=start_mps, ax_mps2=ax_mps2, steer=steer)
    vx, vy, r, vy_dot, ay = rows.T
    assert np.max(np.abs(vy_dot)) <= 0.3
    assert np.max(np.abs(np.diff(vy))) <= 0.01
    assert np.max(np.abs(np.diff(r))) <= 0.015
    assert np.max(np.abs(np.diff(ay))) <= 0.2
    assert np.all(np.abs(ay - vx * r) <= 0.3)         # ay = v̇y + r vx


def test_divergence_is_a_status_not_an_exception(params, make_open_road):
    plant = BicyclePlant(params=params, road=make_open_road())
    plant.reset(initial_state=VehicleState(x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=10.0))
    obs = plant.advance(Command(float("nan"), 0.0, 0.0), duration_s=TS_S)
    assert obs.status is PlantStatus.DIVERGED and obs.status_reason == "non-finite state"


def test_bad_step_is_rejected(params, make_open_road):
    with pytest.raises(ValueError, match=r"^plant\.step_s: must be a positive number, got 0$"):
        BicyclePlant(params=params, road=make_open_road(), step_s=0)


def test_leaving_the_road_is_a_status(params):
    """On a real 7 m road (+1.5 m shoulders) along a straight: steering hard left at 10 m/s
    reports OFF_ROAD once the CoG is more than 5 m from the centre line, not before."""
    road = Road(centreline=build_path([Straight(length_m=200.0)], spacing_m=0.1), surface=FlatSurface())
    plant = BicyclePlant(params=params, road=road)
    obs = plant.reset(initial_state=VehicleState(x_m=10.0, y_m=0.0, yaw_rad=0.0, vx_mps=10.0))
    assert obs.status is PlantStatus.OK
    for _ in range(200):
        obs = plant.advance(Command(0.0, 0.1, 0.0), duration_s=TS_S)
        if obs.status is not PlantStatus.OK:
            break
        assert obs.state.y_m <= 5.0 + 1e-9
    assert obs.status is PlantStatus.OFF_ROAD and obs.status_reason == "CoG left the road"
    assert 5.0 < obs.state.y_m < 5.0 + 10.0 * TS_S
