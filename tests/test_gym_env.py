"""The Gymnasium environment (rcvsim.gym): Gymnasium's own checker on both plants, a vector
env, seeded determinism, a random policy, and the MPC as a policy giving the same run as
`rcvsim.run`."""

from __future__ import annotations

import math

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import rcvsim  # noqa: E402
from rcvsim.gym import (  # noqa: E402
    ENV_ID,
    SPLIT_PARTS,
    ExpertPolicy,
    PathFollowingEnv,
    PathFollowingVectorEnv,
    ProportionalPolicy,
    RewardWeights,
    measure_env_speed,
)
from rcvsim.review.video import VideoUnavailable  # noqa: E402

# 20 m straight then a 15 m arc of radius 30 m: a few seconds of driving.
SHORT = ("path.segments=[{type: straight, length_m: 20}, {type: arc, radius_m: 30, angle_rad: 0.5}]",)
NOISY = SHORT + ("noise.enabled=true", "noise.latency_s=0.03")


# By design: actions in physical units (RescaleAction normalises them), unbounded features.
@pytest.mark.filterwarnings("ignore:.*For Box action spaces, we recommend using a symmetric")
@pytest.mark.filterwarnings("ignore:.*A Box observation space m..imum value is")
@pytest.mark.parametrize("plant", ["bicycle", "mujoco"])
def test_gymnasium_env_checker_passes(plant):
    from gymnasium.utils.env_checker import check_env

    # The render check on one plant (test_rgb_array_render_draws_the_car renders both).
    render = {"render_mode": "rgb_array", "render_size_px": (32, 24)} if plant == "bicycle" else {}
    env = gymnasium.make(ENV_ID, scenario="sturn", plant=plant, overrides=SHORT, **render)
    try:
        check_env(env.unwrapped)
    except VideoUnavailable as exc:     # a machine without OpenGL
        pytest.skip(str(exc))
    finally:
        env.close()


def test_spaces_follow_the_vehicle_limits():
    env = PathFollowingEnv(scenario="sturn", plant="bicycle", steering="4ws", overrides=SHORT, preview_points=5)
    params = env.world.params
    assert env.action_space.shape == (3,)
    np.testing.assert_array_equal(env.action_space.high, np.float32([env.scenario.baselines.ax_max_mps2,
                                                                      params.steer_max_rad, params.steer_max_rad]))
    assert env.observation_space.shape == (7 + 2 * 5,)
    obs, info = env.reset(seed=0)
    # At rest on the path's start: no errors; curvature at 0, 6, 12, 18 m on the straight, at
    # 24 m on the left arc of radius 30 m; the top speed ahead.
    np.testing.assert_array_equal(obs[:11], 0.0)
    assert obs[11] == pytest.approx(1.0 / 30.0, rel=1e-6)
    np.testing.assert_allclose(obs[12:], env.scenario.speed_mps, rtol=1e-6)


def _episode(env, seed: int, steps: int):
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append(np.append(obs, reward))
        if terminated or truncated:
            break
    return out


def test_the_same_seed_gives_the_same_episode():
    env = gymnasium.make(ENV_ID, scenario="sturn", plant="mujoco", overrides=NOISY)
    first, second = _episode(env, 7, 40), _episode(env, 7, 40)
    other = _episode(env, 8, 40)
    assert len(first) == len(second) == 41
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[5], other[5])   # the noise differs with the seed
    env.close()


def test_a_random_policy_runs_to_the_end_of_an_episode():
    env = gymnasium.make(ENV_ID, scenario="sturn", plant="bicycle", overrides=SHORT + ("duration_s=3",))
    env.action_space.seed(1)
    env.reset(seed=1)
    steps, total = 0, 0.0
    while True:
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
        total += reward
        if terminated or truncated:
            break
    assert truncated and info["status"] == "timeout" and steps == 100
    assert math.isfinite(total)
    assert env.unwrapped.result().metrics["steps"] == steps


def test_make_vec_async_steps_two_copies():
    envs = gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode="async", scenario="sturn", plant="bicycle",
                              overrides=SHORT)
    try:
        obs, _ = envs.reset(seed=[3, 4])
        assert obs.shape == (2, 27)
        for _ in range(5):
            obs, reward, terminated, truncated, _ = envs.step(np.array([[1.0, 0.01], [1.0, -0.01]]))
        assert obs.shape == (2, 27) and reward.shape == (2,)
        assert obs[0, 2] > 0.0 and obs[0, 0] > 0.0 > obs[1, 0]    # both moving, steered apart
    finally:
        envs.close()


def test_make_vec_sync_copy_i_is_the_env_seeded_seed_plus_i():
    overrides = NOISY + ("duration_s=0.5",)     # 17 periods: the copies end and are reset
    envs = gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", scenario="sturn", plant="bicycle",
                              overrides=overrides)
    singles = [gymnasium.make(ENV_ID, scenario="sturn", plant="bicycle", overrides=overrides) for _ in range(2)]
    rng = np.random.default_rng(0)
    actions = np.column_stack([rng.uniform(0.5, 2.0, 20), rng.uniform(-0.05, 0.05, 20)])
    obs, _ = envs.reset(seed=5)
    for i, single in enumerate(singles):
        np.testing.assert_array_equal(obs[i], single.reset(seed=5 + i)[0])
    ended = [False, False]
    for action in actions:
        obs, reward, terminated, truncated, _ = envs.step(np.stack([action, -action]))
        for i, single in enumerate(singles):
            if ended[i]:
                continue     # the vector env resets this copy on this step (next-step autoreset)
            expected = single.step(action * (1 - 2 * i))
            np.testing.assert_array_equal(obs[i], expected[0])
            assert (reward[i], terminated[i], truncated[i]) == expected[1:4]
            ended[i] = expected[2] or expected[3]
    assert ended == [True, True]
    envs.close()
    for single in singles:
        single.close()


def test_the_vector_entry_point_gives_what_sync_vector_env_gives():
    overrides = NOISY + ("duration_s=0.5",)     # 17 periods: the copies end and are reset
    ours = gymnasium.make_vec(ENV_ID, num_envs=3, scenario="sturn", plant="bicycle", overrides=overrides)
    sync = gymnasium.make_vec(ENV_ID, num_envs=3, vectorization_mode="sync", scenario="sturn", plant="bicycle",
                              overrides=overrides)
    assert isinstance(ours.unwrapped, PathFollowingVectorEnv)
    assert ours.observation_space == sync.observation_space and ours.action_space == sync.action_space
    rng = np.random.default_rng(1)
    outputs = [(ours.reset(seed=9), sync.reset(seed=9))]
    for _ in range(40):     # past two episode ends and resets of every copy
        actions = np.column_stack([rng.uniform(0.5, 2.0, 3), rng.uniform(-0.05, 0.05, 3)])
        outputs.append((ours.step(actions), sync.step(actions)))
    for mine, theirs in outputs:
        for a, b in zip(mine[:-1], theirs[:-1]):     # observations, rewards, terminated, truncated
            assert a.dtype == b.dtype
            np.testing.assert_array_equal(a, b)
        assert mine[-1].keys() == theirs[-1].keys()
        for key, value in mine[-1].items():
            assert value.dtype == theirs[-1][key].dtype, key
            np.testing.assert_array_equal(value, theirs[-1][key], err_msg=key)
    assert any(step[0][2].any() or step[0][3].any() for step in outputs[1:])
    ours.close()
    sync.close()
    with pytest.raises(ValueError, match=r"^num_envs: must be an integer >= 1, got 0$"):
        PathFollowingVectorEnv(num_envs=0, plant="bicycle")


def test_the_proportional_policy_completes_a_short_course():
    env = gymnasium.make(ENV_ID, scenario="sturn", plant="bicycle", overrides=SHORT)
    policy = ProportionalPolicy(env)
    obs, _ = env.reset(seed=0)
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break
    assert info["status"] == "completed"
    assert env.unwrapped.result().metrics["max_deviation_m"] < 0.3
    env.close()


def test_measure_env_speed_reports_steps_and_every_part_of_the_step():
    scenario = rcvsim.load_scenario("sturn", overrides=SHORT)
    speed = measure_env_speed(plant="bicycle", steps=400, seed=2, scenario=scenario)
    assert speed["plant"] == "bicycle" and speed["scenario"] == "sturn" and speed["steps"] == 400
    # SHORT takes ~180 periods from rest (ax <= 2.45 m/s^2): the 400 steps end episodes and reset.
    assert speed["episodes"] >= 2 and speed["statuses"].get("completed", 0) >= 1
    assert speed["steps_per_s"] > 0.0 and speed["cpu_steps_per_s"] > 0.0 and speed["reset_ms"] > 0.0
    assert set(speed["split_us"]) == set(SPLIT_PARTS)
    assert all(math.isfinite(v) and v >= 0.0 for v in speed["split_us"].values())
    assert speed["split_us"]["physics"] > 0.0 and speed["split_us"]["observation"] > 0.0
    assert set(speed["split_share"]) == set(SPLIT_PARTS)
    assert sum(speed["split_share"].values()) == pytest.approx(1.0, rel=1e-9)    # float sums of 9 shares
    with pytest.raises(ValueError, match=r"^steps: must be an integer >= 1, got 0$"):
        measure_env_speed(plant="bicycle", steps=0, seed=0)


@pytest.mark.parametrize("plant,controller,overrides", [
    ("bicycle", "dynamic-2ws", NOISY + ("duration_s=4",)),
    ("mujoco", "kinematic-4ws", SHORT + ("duration_s=1.5",)),
])
def test_the_mpc_as_a_policy_drives_the_run_rcvsim_run_drives(plant, controller, overrides):
    steering = controller.rpartition("-")[2]
    env = gymnasium.make(ENV_ID, scenario="sturn", plant=plant, steering=steering, overrides=overrides)
    expert = ExpertPolicy(env, controller=controller)
    scenario = env.unwrapped.scenario
    _, info = env.reset(seed=scenario.seed)
    while True:
        _, _, terminated, truncated, info = env.step(expert(info))
        if terminated or truncated:
            break
    ours = env.unwrapped.result()
    theirs = rcvsim.run(scenario, controller=controller, plant=plant)
    assert ours.status == theirs.status
    for name in ("x_m", "y_m", "vx_mps", "cmd_steer_front_rad", "cmd_steer_rear_rad", "meas_y_m"):
        np.testing.assert_array_equal(ours.trace.column(name), theirs.trace.column(name), err_msg=name)
    for key in ("max_deviation_m", "rms_deviation_m", "max_abs_ay_mps2", "max_abs_lat_jerk_mps3", "steps"):
        assert ours.metrics[key] == theirs.metrics[key], key
    env.close()


def test_rescale_action_maps_the_unit_box_onto_the_vehicle_limits():
    env = gymnasium.wrappers.RescaleAction(
        gymnasium.make(ENV_ID, scenario="sturn", plant="bicycle", overrides=SHORT),
        np.float32(-1.0), np.float32(1.0))   # float32 bounds like the env's, so the wrapper does not cast
    env.reset(seed=0)
    env.step(np.array([1.0, -1.0], dtype=np.float32))
    trace = env.unwrapped.result().trace
    # ax at its limit; the steering toward -steer_max, one period's rate limit at a time.
    assert trace.column("cmd_ax_mps2")[0] == pytest.approx(env.unwrapped.scenario.baselines.ax_max_mps2)
    params = env.unwrapped.world.params
    assert trace.column("cmd_steer_front_rad")[0] == pytest.approx(
        -params.steer_rate_max_radps * env.unwrapped.scenario.baselines.ts_s)


@pytest.mark.slow
def test_readme_gym_example_runs(capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "api.md").read_text()
    block = re.search(r"### Gymnasium environment.*?```python\n(.*?)\n```", text, flags=re.S).group(1)
    exec(compile(block, "docs/api.md", "exec"), {"__name__": "readme_gym_example"})
    status, deviation = capsys.readouterr().out.split()
    assert status == "completed" and float(deviation) < 0.2


@pytest.mark.parametrize("plant", ["bicycle", "mujoco"])
def test_rgb_array_render_draws_the_car(plant):
    env = gymnasium.make(ENV_ID, scenario="sturn", plant=plant, overrides=SHORT, render_mode="rgb_array",
                         render_size_px=(64, 48))
    try:
        env.reset(seed=0)
        for _ in range(3):
            env.step(np.array([1.0, 0.0]))
        frame = env.render()
    except VideoUnavailable as exc:     # a machine without OpenGL
        pytest.skip(str(exc))
    finally:
        env.close()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0        # road, sky and car, not a blank buffer


@pytest.mark.parametrize("kwargs,message", [
    ({"preview_points": 10**9}, "preview_points: must be an integer in [1, 1000], got 1000000000"),
    ({"preview_points": 0}, "preview_points: must be an integer in [1, 1000], got 0"),
    ({"preview_m": 1e20}, "preview_m: must be a number in (0, 1000] m, got 1e+20"),
    ({"preview_m": float("nan")}, "preview_m: must be a number in (0, 1000] m, got nan"),
    ({"reward_weights": {"deviation": 1.0}},
     "reward_weights: expected a RewardWeights, got dict "
     "(RewardWeights(deviation=..., lateral=..., steer_rate=..., failure=...))"),
    ({"render_size_px": (0, 0)}, "render_size_px[0]: must be an integer in [16, 4096], got 0"),
    ({"render_size_px": (10**6, 480)}, "render_size_px[0]: must be an integer in [16, 4096], got 1000000"),
    ({"render_size_px": (640, -1)}, "render_size_px[1]: must be an integer in [16, 4096], got -1"),
    ({"render_size_px": (641, 480)}, "render_size_px[0]: must be even (H.264 yuv420p), got 641"),
    ({"render_size_px": "big"}, "render_size_px: expected (width, height) in pixels, got 'big'"),
    ({"render_size_px": (640,)}, "render_size_px: expected (width, height) in pixels, got (640,)"),
    ({"scenario": b"uturn"}, "scenario: expected a name, a YAML path or a Scenario, got bytes"),
])
def test_bad_env_options_are_one_line_errors_before_anything_is_built(kwargs, message):
    with pytest.raises(ValueError) as info:
        PathFollowingEnv(plant="bicycle", **kwargs)
    assert str(info.value) == message


@pytest.mark.parametrize("field,value", [("deviation", float("nan")), ("failure", -1.0), ("lateral", float("inf")),
                                         ("deviation", 1e308), ("steer_rate", 1.0000001e6)])
def test_reward_weights_must_lie_within_their_bound(field, value):
    with pytest.raises(ValueError, match=rf"^reward_weights\.{field}: must be a number in \[0, 1e\+06\], got "):
        RewardWeights(**{field: value})


@pytest.mark.parametrize("seed", [-1, 1.5, "x", [1], True, float("nan")])
def test_a_bad_reset_seed_is_the_envs_one_line(seed):
    """Gymnasium's own check raised its gymnasium.error.Error (issue 24 campaign)."""
    env = PathFollowingEnv(plant="bicycle", scenario="uturn", overrides=["duration_s=0.3"])
    with pytest.raises(ValueError, match=r"^seed: must be None or an integer >= 0, got "):
        env.reset(seed=seed)
    env.close()
