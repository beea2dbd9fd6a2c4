"""MujocoPlant: the Plant protocol, observations, outcomes (off_road / diverged) and errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.types import Command, VehicleState
from rcvsim.paths.path import Arc, Straight, build_path
from rcvsim.plants.base import PlantObservation, PlantStatus
from rcvsim.plants.mujoco import model as mjmodel
from rcvsim.plants.mujoco.actuation import ActuationError
from rcvsim.plants.mujoco.params import load_mujoco_params
from rcvsim.plants.mujoco.plant import MujocoPlant, MujocoPlantError
from rcvsim.road.road import Road
from rcvsim.road.surface import FlatSurface, InclinedPlane, PathProfileSurface

TS = 0.03


def straight_road(*, surface=None, width_m=400.0, shoulder_m=1.5, friction=0.9, length_m=800.0):
    return Road(centreline=build_path([Straight(length_m)], start_xy_m=(-0.5 * length_m, 0.0), spacing_m=1.0),
                surface=surface if surface is not None else FlatSurface(), width_m=width_m,
                shoulder_m=shoulder_m, friction=friction)


@pytest.fixture
def plant(params):
    return MujocoPlant(road=straight_road(), params=params, visual_road=False)


def test_reset_places_car_at_requested_state(params):
    surface = InclinedPlane(grade=0.10, downhill_heading_rad=0.3)
    plant = MujocoPlant(road=straight_road(surface=surface), params=params, visual_road=False)
    assert plant.name == "mujoco"
    start = VehicleState(x_m=3.0, y_m=-2.0, yaw_rad=1.0, vx_mps=5.0, vy_mps=0.0, yaw_rate_radps=0.1)
    obs = plant.reset(initial_state=start)
    assert isinstance(obs, PlantObservation)
    assert obs.time_s == 0.0 and obs.status is PlantStatus.OK
    assert obs.state.x_m == pytest.approx(3.0, abs=1e-9)
    assert obs.state.y_m == pytest.approx(-2.0, abs=1e-9)
    assert obs.state.yaw_rad == pytest.approx(1.0, abs=2e-3)
    assert obs.state.vx_mps == pytest.approx(5.0, abs=1e-6)
    assert obs.state.yaw_rate_radps == pytest.approx(0.1, abs=1e-6)
    feel = surface.feel(x_m=3.0, y_m=-2.0, yaw_rad=obs.state.yaw_rad)
    assert (obs.grade_rad, obs.bank_rad) == (feel.grade_rad, feel.bank_rad)
    # Settled: every wheel on the road, carrying roughly its static share.
    assert [w.name for w in obs.wheels] == list(mjmodel.CORNERS)
    assert all(w.in_contact for w in obs.wheels)
    assert sum(w.normal_load_n for w in obs.wheels) == pytest.approx(
        params.mass_kg * params.gravity_mps2 * math.cos(math.atan(0.10)), rel=0.03)
    # The plant makes every wheel-road force itself (ray-cast tyre spring and tyre model):
    # MuJoCo has no wheel contacts, so neither its Coulomb friction nor seam edges act.
    assert plant.data.ncon == 0


def test_advance_holds_time_and_reports_applied_command(plant, params):
    plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 10.0))
    for _ in range(100):
        obs = plant.advance(Command(1.0, 0.05, -0.05), duration_s=TS)
    assert obs.time_s == pytest.approx(3.0, abs=1e-9)
    assert obs.applied.ax_mps2 == pytest.approx(1.0, rel=1e-9)
    assert obs.applied.steer_front_rad == pytest.approx(0.05, abs=1e-3)
    assert obs.applied.steer_rear_rad == pytest.approx(-0.05, abs=1e-3)
    # 7 sub-steps of 5 ms do not divide 0.031 s: the plant keeps the average exact.
    for _ in range(10):
        obs = plant.advance(Command(0.0, 0.0), duration_s=0.031)
    assert obs.time_s == pytest.approx(3.31, abs=0.5 * load_mujoco_params().timestep_s)
    # The motor torque limit caps ax: 4 x 300 N m / 0.3 m / 600 kg.
    obs = plant.advance(Command(20.0, 0.0), duration_s=TS)
    limit = 4 * load_mujoco_params().motor_torque_max_nm / params.wheel_radius_m / params.mass_kg
    assert obs.applied.ax_mps2 == pytest.approx(limit)


def test_vy_dot_is_ay_minus_yaw_rate_times_vx(plant):
    plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 10.0))
    obs = None
    for _ in range(20):
        obs = plant.advance(Command(0.0, 0.1), duration_s=TS)
    s = obs.state
    assert obs.vy_dot_mps2 == pytest.approx(obs.ay_mps2 - s.yaw_rate_radps * s.vx_mps, abs=1e-12)


def test_wheel_poses_and_model_views(plant, params):
    plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 0.0))
    poses = plant.wheel_poses()
    assert [p.name for p in poses] == list(mjmodel.CORNERS)
    for pose in poses:
        assert pose.position_m.shape == (3,) and pose.rotation.shape == (3, 3)
        np.testing.assert_allclose(pose.rotation @ pose.rotation.T, np.eye(3), atol=1e-9)
        # At rest on level ground the wheel centre is ~one radius up (contact compliance: mm).
        assert pose.position_m[2] == pytest.approx(params.wheel_radius_m, abs=0.01)
    assert poses[0].position_m[0] - poses[2].position_m[0] == pytest.approx(params.wheelbase_m, abs=1e-3)
    assert plant.model.nu == 8 and plant.data.qpos.shape == (plant.model.nq,)
    with pytest.raises(AttributeError):
        plant.model = None  # read-only


def test_tyre_forces_balance_the_car_in_a_steady_turn(plant, params):
    # Steady turn at constant speed: the horizontal tyre forces sum to m * ay (centripetal)
    # up to drag, and act at the contact points ~one radius below the wheel centres.
    obs = plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 8.0))
    for _ in range(200):
        obs = plant.advance(Command(0.6 * (8.0 - obs.state.vx_mps), 0.05), duration_s=TS)
    forces = plant.tyre_forces()
    assert [f.name for f in forces] == list(mjmodel.CORNERS)
    total = sum(f.force_n for f in forces)
    rot = plant.data.xmat[plant.model.body(mjmodel.CHASSIS_BODY).id].reshape(3, 3)
    lateral = float(total @ rot[:, 1])
    assert lateral == pytest.approx(params.mass_kg * obs.ay_mps2, rel=0.05)
    for force, pose in zip(forces, plant.wheel_poses()):
        assert pose.position_m[2] - force.point_m[2] == pytest.approx(params.wheel_radius_m, abs=0.01)


def test_leaving_the_road_ends_with_off_road(params):
    road = straight_road(width_m=3.0, shoulder_m=0.5)
    plant = MujocoPlant(road=road, params=params, visual_road=False)
    plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 8.0))
    for _ in range(200):
        obs = plant.advance(Command(0.0, 0.15), duration_s=TS)
        if obs.status is not PlantStatus.OK:
            break
    assert obs.status is PlantStatus.OFF_ROAD
    assert obs.status_reason.startswith("left the road at")
    assert abs(obs.state.y_m) > 1.5  # it got past the paved half width + shoulder (2 m) within 0.1 s
    # Ended: further advances do not step and return the same outcome.
    again = plant.advance(Command(0.0, 0.0), duration_s=TS)
    assert again == obs


def test_wheel_without_contact_for_half_a_second_is_off_road(plant):
    plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 0.0))
    plant.data.qpos[2] += 3.0  # drop the car from 3 m: ~0.75 s in the air
    obs = None
    for _ in range(40):
        obs = plant.advance(Command(0.0, 0.0), duration_s=TS)
        if obs.status is not PlantStatus.OK:
            break
    assert obs.status is PlantStatus.OFF_ROAD
    assert "without contact for" in obs.status_reason
    assert 0.5 <= obs.time_s <= 0.6


def test_rollover_is_off_road(plant):
    plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 0.0))
    # Roll the body by 90 degrees about x (on its side, 1 m up).
    plant.data.qpos[2] = 1.0
    plant.data.qpos[3:7] = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]
    obs = plant.advance(Command(0.0, 0.0), duration_s=TS)
    assert obs.status is PlantStatus.OFF_ROAD
    assert obs.status_reason.startswith("rollover: roll 9")


def test_non_finite_state_is_diverged_not_an_exception(plant, tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)  # MuJoCo's default handler would log to ./MUJOCO_LOG.TXT
    plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 5.0))
    before = plant.advance(Command(0.0, 0.0), duration_s=TS)
    plant.data.qvel[0] = float("nan")
    obs = plant.advance(Command(0.0, 0.0), duration_s=TS)
    assert obs.status is PlantStatus.DIVERGED
    assert obs.status_reason.startswith("MuJoCo warning mjWARN_BADQVEL")
    assert obs.state == before.state  # the last good state, not MuJoCo's reset
    assert plant.advance(Command(0.0, 0.0), duration_s=TS).status is PlantStatus.DIVERGED
    # A reset recovers.
    assert plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 0.0)).status is PlantStatus.OK
    # The warning reached the status, not the terminal or a log file in the user's directory.
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert "WARNING" not in capfd.readouterr().out


def test_same_inputs_give_identical_results(params):
    results = []
    for _ in range(2):
        plant = MujocoPlant(road=straight_road(), params=params, visual_road=False)
        plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 6.0))
        rng = np.random.default_rng(11)
        for _ in range(30):
            obs = plant.advance(Command(rng.uniform(-2, 2), rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)),
                                duration_s=TS)
        results.append(obs)
    assert results[0] == results[1]


def test_bad_arguments_raise_one_line_errors(plant, params):
    with pytest.raises(MujocoPlantError, match=r"^advance\(\) called before reset\(\)$"):
        plant.advance(Command(0.0, 0.0), duration_s=TS)
    plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 0.0))
    with pytest.raises(MujocoPlantError, match=r"^duration_s: must be a positive finite number, got -1.0$"):
        plant.advance(Command(0.0, 0.0), duration_s=-1.0)
    with pytest.raises(ActuationError, match=r"^command.steer_front_rad: must be finite, got nan$"):
        plant.advance(Command(0.0, float("nan")), duration_s=TS)
    with pytest.raises(MujocoPlantError, match=r"^initial_state.vx_mps: must be finite, got inf$"):
        plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, float("inf")))
    with pytest.raises(MujocoPlantError, match=r"^friction: must be in \(0, 2\], got -0.5$"):
        MujocoPlant(road=straight_road(), params=params, friction=-0.5, visual_road=False)
    with pytest.raises(MujocoPlantError, match=r"^timestep_s: must be in \(0, 0.01\] s, got 0.05$"):
        MujocoPlant(road=straight_road(), params=params, timestep_s=0.05, visual_road=False)


def test_banked_curve_on_prism_chain_road_drives_cleanly(params):
    # A 60 m radius left curve with 5 % superelevation: a non-planar road (prism chain).
    path = build_path([Straight(20.0), Arc(radius_m=60.0, angle_rad=1.0), Straight(20.0)], spacing_m=0.1)
    surface = PathProfileSurface(path=path, grade_profile=[(0.0, 0.0)],
                                 cross_slope_profile=[(0.0, 0.0), (20.0, 0.05), (80.0, 0.05), (100.0, 0.0)])
    road = Road(centreline=path, surface=surface, width_m=7.0, shoulder_m=1.5)
    plant = MujocoPlant(road=road, params=params, visual_road=False)
    # Start 5 m in: the prism chain ends at s = 0, under the rear axle of a car whose CoG is there.
    obs = plant.reset(initial_state=VehicleState(5.0, 0.0, 0.0, 8.0))
    max_bank, contacts, samples = 0.0, 0, 0
    loads, load_steps = [], []
    for _ in range(int(13.0 / TS)):
        s = obs.state
        proj = path.project(s.x_m, s.y_m)
        heading_error = math.remainder(float(path.heading_at(proj.s_m)) - s.yaw_rad, 2 * math.pi)
        # Feed-forward curvature plus a simple lateral/heading correction.
        delta = (params.wheelbase_m * float(path.curvature_at(proj.s_m)) + 0.5 * heading_error
                 - 0.1 * proj.lateral_offset_m)
        obs = plant.advance(Command(0.5 * (8.0 - s.vx_mps), delta), duration_s=TS)
        assert obs.status is PlantStatus.OK, obs.status_reason
        max_bank = max(max_bank, obs.bank_rad)
        contacts += sum(w.in_contact for w in obs.wheels)
        samples += 4
        now = [w.normal_load_n for w in obs.wheels]
        if loads:
            load_steps.append(max(abs(a - b) for a, b in zip(now, loads)))
        loads = now
        if proj.s_m > path.length_m - 10.0:
            break
    assert proj.s_m > path.length_m - 10.0  # it got round the curve
    assert max_bank == pytest.approx(math.atan(0.05), abs=0.005)
    # Wheels ray-cast the continuous surface mesh, not the prism hulls (whose tops step by up
    # to ~1 mm at seams and, as MuJoCo contacts, kicked a wheel off the road for a sub-step
    # about every seam): every wheel touches the road at every step, and no wheel's load jumps
    # by more than 10 % of its static share (~1.5 kN) between two 0.03 s steps.
    assert contacts == samples
    assert max(load_steps) < 150.0
    assert plant.data.warning.number.tolist() == [0] * len(plant.data.warning.number)


def test_make_mujoco_plant_reads_scenario_options(params):
    from rcvsim.plants.mujoco.plant import make_mujoco_plant
    from rcvsim.util.config import ScenarioError

    plant = make_mujoco_plant(road=straight_road(friction=0.9), params=params,
                              options={"timestep_s": 0.004, "friction": 0.5, "visual_road": False},
                              where="test.yaml: plant.mujoco")
    assert plant.model.opt.timestep == 0.004 and plant.friction == 0.5
    with pytest.raises(ScenarioError,
                       match=r"^test.yaml: plant.mujoco.tyres: unknown key; "
                             r"accepted: timestep_s, friction, visual_road$"):
        make_mujoco_plant(road=straight_road(), params=params, options={"tyres": 1}, where="test.yaml: plant.mujoco")


def test_reset_forgets_the_previous_command(plant):
    plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 5.0))
    plant.advance(Command(2.0, 0.2, -0.2), duration_s=1.0)
    obs = plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 5.0))
    assert obs.applied.steer_front_rad == pytest.approx(0.0, abs=1e-6)
    assert obs.applied.steer_rear_rad == pytest.approx(0.0, abs=1e-6)
    assert obs.applied.ax_mps2 == 0.0
    assert obs.state.yaw_rad == pytest.approx(0.0, abs=1e-6)


def test_car_starts_on_a_prism_chain_road_with_all_wheels_down():
    """banked_sturn is not planar: the road is a prism chain. The car starts at the path's first
    point, its rear axle 0.9 m before it; all four wheels must touch the road from the start."""
    from rcvsim.inputs.scenario import load_scenario
    from rcvsim.pipeline.session import simulate

    scenario = load_scenario("banked_sturn", overrides=["duration_s=3"])
    result = simulate(scenario=scenario, controller="dynamic-4ws", plant="mujoco")
    assert result.status == "timeout", result.status_reason
    loads = np.array(result.trace.wheel_rows)[:, :, 2]
    assert np.all(loads > 500.0)


def test_observed_pose_is_the_integral_of_the_observed_velocities(plant):
    """Pose and velocities describe the same instant. MuJoCo's semi-implicit Euler moves qpos by
    dt * qvel(t + dt) each sub-step, so from the exact reset pose the observed pose at t is the
    trapezoidal integral of the observed velocities (world X, Y rates and yaw rate, sampled every
    0.03 s) plus dt/2 (v(t) - v(0)). At 13.89 m/s in a gentle turn (delta 0.01, r ~0.08 rad/s)
    the quadrature error is ~1e-7 m a period; a pose one 5 ms sub-step old is 69 mm behind and
    r dt = 4e-4 rad off in yaw."""
    dt = load_mujoco_params().timestep_s
    obs = plant.reset(initial_state=VehicleState(0.0, 0.0, 0.0, 13.89))

    def rates(o):
        s = o.state
        c, si = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        return np.array([s.vx_mps * c - s.vy_mps * si, s.vx_mps * si + s.vy_mps * c, s.yaw_rate_radps])

    pose = np.array([obs.state.x_m, obs.state.y_m, obs.state.yaw_rad])
    first = previous = rates(obs)
    worst_m = worst_rad = 0.0
    for _ in range(100):
        obs = plant.advance(Command(0.75, 0.01), duration_s=TS)   # ax ~ drag + rolling resistance
        current = rates(obs)
        pose = pose + 0.5 * TS * (previous + current)
        previous = current
        expected = pose + 0.5 * dt * (current - first)
        worst_m = max(worst_m, math.hypot(obs.state.x_m - expected[0], obs.state.y_m - expected[1]))
        worst_rad = max(worst_rad, abs(obs.state.yaw_rad - expected[2]))
    assert obs.state.vx_mps == pytest.approx(13.89, abs=0.1)
    assert obs.state.yaw_rate_radps > 0.05   # it is turning, so yaw and sideslip are exercised
    assert worst_m <= 1e-3
    assert worst_rad <= 5e-5
