"""The steady side slip in the references (mpc.side_slip, MpcConfig.reference_side_slip): the
formula against the linear bicycle's steady state, the references it makes, and what it does
in a tight corner."""

from __future__ import annotations

import numpy as np
import pytest
import reference_models as ref

from mpc.controller import MpcConfig, MpcController
from mpc.delay import vehicle_state
from mpc.models import DynamicBicycle
from mpc.reference import ReferencePath
from mpc.side_slip import steady_side_slip_rad, with_side_slip
from mpc.types import VehicleState

TS_S = 0.05


def _linear_bicycle_steady_state(params, *, speed_mps: float, front_rad: float, rear_rad: float):
    """(vy, r) of the linear dynamic bicycle (eq 4.2, small angles) held at the two steering
    angles: -A^-1 B u of its state space in (vy, r), independent of mpc.side_slip's closed form."""
    a, b = ref.linear_lateral_state_space(params, speed_mps=speed_mps)
    return -np.linalg.solve(a, b @ np.array([front_rad, rear_rad]))


@pytest.mark.parametrize("speed_mps", [2.0, 5.0, 10.0, 13.89, 25.0])
@pytest.mark.parametrize("rear_rad", [0.0, -0.03])
def test_the_steady_side_slip_is_the_linear_bicycles(params, speed_mps, rear_rad):
    """Both sides are the same algebra of the same model: equal to rounding (rtol 1e-9 covers
    the solve's rounding at condition numbers ~1e3)."""
    vy, r = _linear_bicycle_steady_state(params, speed_mps=speed_mps, front_rad=0.05, rear_rad=rear_rad)
    beta = steady_side_slip_rad(params=params, mass_kg=params.mass_kg, vx_mps=speed_mps,
                                curvature_1pm=r / speed_mps, rear_steer_rad=rear_rad)
    np.testing.assert_allclose(beta, vy / speed_mps, rtol=1e-9, atol=1e-15)


def test_references_take_the_heading_less_beta_and_vy_for_a_dynamic_model(params):
    """An R 10 m arc at 5 m/s (tan delta_f = L kappa): every row's heading turns by -beta and vy
    becomes vx beta; a kinematic model's references (no vy) get the heading only."""
    rows = 4
    kappa = 0.1
    states = np.zeros((rows, 6))
    states[:, 0] = 5.0
    states[:, 1] = 0.3
    states[:, 5] = 5.0 * kappa
    inputs = np.zeros((rows - 1, 2))
    inputs[:, 1] = np.arctan(params.wheelbase_m * kappa)
    beta = float(steady_side_slip_rad(params=params, mass_kg=params.mass_kg, vx_mps=5.0, curvature_1pm=kappa))
    assert 0.07 < beta < 0.08          # lr kappa = 0.09 less the tyres' 0.016
    out = with_side_slip(states, inputs, params=params, mass_kg=params.mass_kg, dynamic=True)
    np.testing.assert_allclose(out[:, 1], 0.3 - beta, rtol=0, atol=1e-15)
    np.testing.assert_allclose(out[:, 4], 5.0 * beta, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.delete(out, [1, 4], axis=1), np.delete(states, [1, 4], axis=1))
    kinematic = with_side_slip(states[:, :4], inputs, params=params, mass_kg=params.mass_kg, dynamic=False)
    np.testing.assert_allclose(kinematic[:, 1], 0.3 - beta, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(kinematic[:, [0, 2, 3]], states[:, [0, 2, 3]])


def _numpy_side_slip(states, inputs, *, params, mass_kg, dynamic, fade_mps, speed_column):
    """with_side_slip in plain numpy (the compiled kernel's reference): the share clipped by
    np.clip, the last row taking the last input's steering; None where no row takes any."""
    if fade_mps is None:
        share = 1.0
    else:
        full, none = fade_mps
        share = np.clip((none - np.abs(states[:, speed_column])) / (none - full), 0.0, 1.0)
    if not np.any(share > 0.0):
        return None
    steer = np.vstack([inputs[:, 1:], inputs[-1:, 1:]])
    rear = steer[:, 1] if steer.shape[1] > 1 else np.zeros(len(steer))
    curvature = (np.tan(steer[:, 0]) - np.tan(rear)) / params.wheelbase_m
    vx = states[:, 0]
    beta = steady_side_slip_rad(params=params, mass_kg=mass_kg, vx_mps=vx, curvature_1pm=curvature,
                                rear_steer_rad=rear) * share
    out = np.array(states, dtype=float)
    out[:, 1] -= beta
    if dynamic:
        out[:, 4] = vx * beta
    return out


@pytest.mark.parametrize("nu", [2, 3])
@pytest.mark.parametrize("dynamic", [True, False])
@pytest.mark.parametrize("fade_mps", [None, (10.0, 15.0)])
@pytest.mark.parametrize("top_speed_mps", [20.0, 40.0])
def test_the_compiled_side_slip_is_the_numpy_expressions(params, nu, dynamic, fade_mps, top_speed_mps):
    """Random references with speeds either side of the fade (from 20 to 40 m/s no row takes
    any: None from both), NaN and signed zeros among them. Equal to the bit: the kernel does
    only IEEE + - * / and comparisons in the numpy expressions' order, and tan is numpy's on
    both sides (mpc.compiled), so nothing may round differently."""
    rng = np.random.default_rng(nu + 2 * dynamic + (fade_mps is None) * 4 + int(top_speed_mps))
    rows = 25
    states = rng.normal(size=(rows, 6 if dynamic else 4))
    states[:, 0] = rng.uniform(top_speed_mps - 20.0, top_speed_mps, rows) * rng.choice([-1.0, 1.0], rows)
    states[3, 0], states[4, 0] = 0.0, -0.0
    states[5, 1] = np.nan
    inputs = rng.uniform(-0.3, 0.3, size=(rows - 1, nu))
    inputs[2, 1:] = -0.0
    arguments = dict(params=params, mass_kg=params.mass_kg, dynamic=dynamic, fade_mps=fade_mps, speed_column=0)
    expected = _numpy_side_slip(states, inputs, **arguments)
    got = with_side_slip(states, inputs, **arguments)
    if expected is None:
        assert got is None and fade_mps is not None and top_speed_mps == 40.0
    else:
        np.testing.assert_array_equal(got, expected)
        assert np.array_equal(np.signbit(got), np.signbit(expected))
        assert got is not states


def _corner(spacing_m: float = 0.05) -> ReferencePath:
    """20 m straight, then a left arc of R 10 m over 2.5 rad (centre (20, 10))."""
    straight = np.arange(0.0, 20.0, spacing_m)
    theta = np.arange(0.0, 2.5, spacing_m / 10.0)
    arc = np.stack([20.0 + 10.0 * np.sin(theta), 10.0 * (1.0 - np.cos(theta))], axis=-1)
    return ReferencePath.from_points(np.vstack([np.stack([straight, 0 * straight], axis=-1), arc]),
                                     spacing_m=spacing_m)


def _offset_in_the_corner(params, side_slip: str) -> float:
    """Max |distance from the arc| over its last 0.6 rad (the entry's transient gone),
    dynamic-2ws with the linear dynamic bicycle as the plant at 5 m/s (the hairpin where the
    MuJoCo car sat 0.30 m inside)."""
    config = MpcConfig(q=(1, 100, 100, 100, 10, 0.1), r=(1, 1), ts_s=TS_S, hp=20, hc=15, solver="daqp",
                       reference_side_slip=side_slip)
    ctrl = MpcController(model="dynamic", steering="2ws", params=params, config=config, path=_corner(),
                         speed_mps=5.0)
    plant = DynamicBicycle(params=params)
    like = VehicleState(x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=5.0, vy_mps=0.0, yaw_rate_radps=0.0)
    z = plant.state_vector(like)
    offsets = []
    for k in range(int(42.0 / 5.0 / TS_S)):
        step = ctrl.step(vehicle_state(plant, z, like=like), time_s=k * TS_S)
        assert step.solver_status == "solved"
        c = step.command
        z = plant.step(z, np.array([c.ax_mps2, c.steer_front_rad]), ts_s=TS_S)
        angle = np.arctan2(z[2] - 20.0, 10.0 - z[3])
        if 1.8 < angle < 2.4:
            offsets.append(abs(np.hypot(z[2] - 20.0, z[3] - 10.0) - 10.0))
    assert len(offsets) > 10             # the car got into the arc's second half
    return max(offsets)


def test_in_a_tight_corner_the_steady_side_slip_takes_the_offset_away(params):
    """Measured: 0.140 m with the thesis's references (vy = 0 and the tangent heading cannot both
    hold on the arc), 0.014 m with the steady side slip, the plant's own to its small-angle
    approximation (the plant's slip angles are atan2s and its forces turn with cos delta)."""
    plain = _offset_in_the_corner(params, "none")
    steady = _offset_in_the_corner(params, "steady")
    assert plain > 0.1
    assert steady < 0.2 * plain



def _controller(params, *, speed_mps: float, **config):
    return MpcController(model="dynamic", steering="2ws", params=params, path=_corner(), speed_mps=speed_mps,
                         config=MpcConfig(q=(1, 100, 100, 100, 10, 0.1), r=(1, 1), solver="daqp", **config))


@pytest.mark.parametrize("speed_mps,share", [(2.0, 1.0), (6.0, 1.0), (9.0, 0.5), (12.0, 0.0), (20.0, 0.0)])
def test_the_fade_scales_the_side_slip_with_the_reference_speed(params, speed_mps, share):
    """reference_side_slip_fade_mps (6, 12): whole to 6 m/s, half at 9, none from 12 of the
    reference's speed, whatever the car's (here 3 m/s); the step's reference vy on the arc is
    share x the whole one's."""
    at = VehicleState(x_m=25.0, y_m=10.0 * (1 - np.cos(0.5)), yaw_rad=0.5, vx_mps=3.0, vy_mps=0.0,
                      yaw_rate_radps=0.0)
    whole = _controller(params, speed_mps=speed_mps, reference_side_slip="steady").step(at, time_s=0.0)
    faded = _controller(params, speed_mps=speed_mps, reference_side_slip="steady",
                        reference_side_slip_fade_mps=(6.0, 12.0)).step(at, time_s=0.0)
    assert abs(whole.reference_states[0, 4]) > 0.01
    np.testing.assert_allclose(faded.reference_states[0, 4], share * whole.reference_states[0, 4], rtol=1e-12,
                               atol=1e-15)


def test_a_fade_without_the_steady_side_slip_is_refused():
    from mpc.controller import ConfigError

    with pytest.raises(ConfigError, match=r"^controller\.reference_side_slip_fade_mps: only used with "
                                          r"reference_side_slip steady$"):
        MpcConfig(q=(1, 1, 1, 1), r=(1, 1), reference_side_slip_fade_mps=(10.0, 15.0))
    with pytest.raises(ConfigError, match=r"^controller\.reference_side_slip_fade_mps: expected two speeds"):
        MpcConfig(q=(1, 1, 1, 1), r=(1, 1), reference_side_slip="steady", reference_side_slip_fade_mps=(12.0, 6.0))


_MINIMAL = "name: minimal\npath:\n  segments: [{type: straight, length_m: 50.0}]\nspeed_mps: 5.0\n"


def test_the_dynamic_defaults_take_it_and_a_stated_mpc_setting_wins(tmp_path):
    from rcvsim.inputs.scenario import load_scenario

    path = tmp_path / "minimal.yaml"
    path.write_text(_MINIMAL)
    scenario = load_scenario(str(path))
    for name in ("dynamic-2ws", "dynamic-4ws"):
        config = scenario.controller_config(name)
        assert (config.reference_side_slip, config.reference_side_slip_fade_mps) == ("steady", (10.0, 15.0))
    assert scenario.controller_config("kinematic-2ws").reference_side_slip == "none"
    stated = load_scenario(str(path), overrides=["mpc.reference_side_slip=none"])
    config = stated.controller_config("dynamic-2ws")
    assert (config.reference_side_slip, config.reference_side_slip_fade_mps) == ("none", None)


@pytest.mark.slow
def test_the_check_hairpin_at_5_mps_on_mujoco(tmp_path):
    """The one miss of docs/recorded_tracks.md before the side slip: dynamic-2ws on the check
    track hairpin-r10-s24 at 5 m/s, ε 0.307 m against the MuJoCo limit of 0.3 m, steady through
    the arc (0.306-0.308 m for top speeds 4.99-5.01 m/s and start offsets up to 5 cm: not chaos).
    With the default steady side slip 0.017 m (0.0173-0.0174 m over the same set)."""
    from rcvsim.inputs.scenario import load_scenario
    from rcvsim.paths.track_generator import CHECK_TRACKS, DEVIATION_LIMIT_M, scenario_text, write_track
    from rcvsim.pipeline.session import simulate

    spec = next(s for s in CHECK_TRACKS if s.name == "hairpin-r10-s24")
    csv_path = write_track(spec, tmp_path / f"{spec.name}.csv")
    source = tmp_path / f"{spec.name}.yaml"
    source.write_text(scenario_text(spec, csv_name=csv_path.name, speed_mps=5.0))
    runs = {slip: simulate(scenario=load_scenario(str(source), overrides=[f"mpc.reference_side_slip={slip}"]),
                           controller="dynamic-2ws", plant="mujoco").metrics for slip in ("steady", "none")}
    assert runs["steady"]["status"] == "completed" and not runs["steady"]["left_lane"]
    assert runs["steady"]["max_deviation_m"] <= DEVIATION_LIMIT_M["mujoco"] / 3
    assert runs["none"]["max_deviation_m"] > 2 * DEVIATION_LIMIT_M["mujoco"] / 3
