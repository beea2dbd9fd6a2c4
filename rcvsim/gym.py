"""A Gymnasium environment: path following on the testbed's roads, plants and sensors.

Importing this module registers `rcvsim/PathFollowing-v0`:

    import gymnasium, rcvsim.gym
    env = gymnasium.make("rcvsim/PathFollowing-v0", scenario="sturn", plant="mujoco")

It drives the World that `rcvsim.run` builds (same path, road, speed profile, plant) through
the runner's own ClosedLoop: each env.step is one ClosedLoop.period, the period `rcvsim.run`
repeats (same sensors, dead time, trace, end conditions), so an episode is a run: the agent's
action takes the place of the controller's step.

Action (physical units, float32 Box within the vehicle's limits): [ax_mps2, steer_front_rad]
(steering="2ws") or [ax_mps2, steer_front_rad, steer_rear_rad] ("4ws"); |ax| <= the scenario's
mpc.ax_max_mps2, |steer| <= steer_max_rad. Every action passes the plug-in contract
(rcvsim.loop.plugins): the steering change is also clipped to steer_rate_max_radps * ts_s per
period, and a non-finite action brakes the car to a stop (`controller_failed`). For actions in
[-1, 1]: gymnasium.wrappers.RescaleAction(env, -1.0, 1.0).

Observation (float32, 7 + 2 N values, N = preview_points), from the *measured* state (the
scenario's sensor noise and latency) relative to the path point closest to it:
    [0] lateral error e_m (> 0 left of the path)   [1] heading error (yaw - path heading) rad
    [2] vx_mps  [3] vy_mps  [4] yaw_rate_radps      [5] applied front, [6] rear steering rad
    [7 : 7+N]  path curvature 1/m at d_i = i * preview_m / N ahead (i = 0 .. N-1)
    [7+N : 7+2N] the speed profile's reference speed m/s at the same points

Reward per period, after the action is held for ts_s (the true state):
    r = ds / (v_top ts) - w_deviation (eps / 1 m)^2 - w_lateral (ay / (mu g))^2
        - w_steer_rate (d steer_front / (steer_rate_max ts))^2
ds the progress along the path, eps the distance to it, ay the true lateral acceleration; an
episode that ends off_road, diverged or controller_failed also gets -w_failure.

terminated: the run's end statuses completed, off_road, diverged, controller_failed, stalled
(10 s without progress while the reference asks to move; no failure penalty: the lost progress
reward is the cost);
truncated: the scenario's duration_s (status timeout). info: status, status_reason (at the
end), time_s, s_m, deviation_m, measured (the VehicleState a controller would get; what
ExpertPolicy uses). reset(seed=s) seeds the sensor noise with s (None: a seed drawn from the
env's generator), so the same seed gives the same episode. The episode's trace and metrics:
env.unwrapped.result(). render_mode="rgb_array": env.render() returns the car's current
frame from MuJoCo's renderer (chase camera, both plants; render_size_px=(width, height)).

Vectorised: gymnasium.make_vec(ENV_ID, num_envs=n, **the env's keyword arguments) gives a
PathFollowingVectorEnv: the copies stepped in turn in this process, with what SyncVectorEnv
("sync") gives step for step (next-step autoreset; reset(seed=s) seeds copy i with s + i, so
copy i's episode is the single env's with that seed) for ~11 us a copy less (SyncVectorEnv's
generic batching, copying and per-copy wrappers; BENCHMARKS.md). The copies' physics is not
batched (one MuJoCo model each, a Python step of the bicycle each). vectorization_mode="async"
runs one process a copy: it pays only with idle cores and a step long against the pipe's round
trip (BENCHMARKS.md: on a busy 2-core machine it did not).

Speed: measure_env_speed(plant=..., steps=..., seed=...) drives episodes with
ProportionalPolicy (no controller cost) and splits the step into physics, projection, the
loop's bookkeeping, the action contract, observation, reward, info and the wrappers.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from mpc.types import Command, VehicleState
from rcvsim.api import build_world, load_scenario
from rcvsim.inputs.bounds import PREVIEW_M_MAX, PREVIEW_POINTS_MAX, REWARD_WEIGHT_MAX
from rcvsim.inputs.scenario import Scenario
from rcvsim.loop.controllers import make_controller
from rcvsim.loop.runner import ClosedLoop, RunResult
from rcvsim.review.video import frame_size_px
from rcvsim.util.numbers import shown

ENV_ID = "rcvsim/PathFollowing-v0"
STEERINGS = ("2ws", "4ws")
FAILED_STATUSES = ("off_road", "diverged", "controller_failed")
_BASE_FEATURES = 7
# The measured pose is projected within this arc length of the true pose's foot.
_MEASURED_WINDOW_M = 5.0


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """The reward's weights (module docstring): each a number in [0, REWARD_WEIGHT_MAX]."""

    deviation: float = 1.0
    lateral: float = 0.1
    steer_rate: float = 0.01
    failure: float = 100.0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= REWARD_WEIGHT_MAX:
                raise ValueError(f"reward_weights.{field.name}: must be a number in [0, {REWARD_WEIGHT_MAX:g}], "
                                 f"got {value!r}")


class _ActionPort:
    """The env's controller: it returns the action the agent set (the World needs one)."""

    name = "gym-agent"

    def __init__(self) -> None:
        self.command = Command(0.0, 0.0, 0.0)

    def reset(self) -> None:
        self.command = Command(0.0, 0.0, 0.0)

    def step(self, measured: VehicleState, *, time_s: float) -> Command:
        return self.command


class PathFollowingEnv(gymnasium.Env):
    """See the module docstring. scenario: a name, YAML path or Scenario; overrides: `--set`
    strings; preview_points N >= 1 over preview_m > 0 metres ahead."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, *, scenario: str | Scenario = "sturn", plant: str = "mujoco", steering: str = "2ws",
                 overrides: Sequence[str] = (), preview_points: int = 10, preview_m: float = 30.0,
                 reward_weights: RewardWeights = RewardWeights(), render_mode: str | None = None,
                 render_size_px: tuple[int, int] = (640, 480)) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode: unknown {render_mode!r}; accepted: None, "
                             f"{', '.join(self.metadata['render_modes'])}")
        self.render_mode = render_mode
        self._render_size_px = frame_size_px(render_size_px, name="render_size_px")   # before anything is built
        self._renderer = None
        if steering not in STEERINGS:
            raise ValueError(f"steering: unknown {steering!r}; accepted: {', '.join(STEERINGS)}")
        if isinstance(preview_points, bool) or not isinstance(preview_points, int) \
                or not 1 <= preview_points <= PREVIEW_POINTS_MAX:
            raise ValueError(f"preview_points: must be an integer in [1, {PREVIEW_POINTS_MAX}], got {preview_points!r}")
        if isinstance(preview_m, bool) or not (isinstance(preview_m, (int, float)) and math.isfinite(preview_m)
                                               and 0.0 < preview_m <= PREVIEW_M_MAX):
            raise ValueError(f"preview_m: must be a number in (0, {PREVIEW_M_MAX:g}] m, got {preview_m!r}")
        if not isinstance(reward_weights, RewardWeights):
            raise ValueError(f"reward_weights: expected a RewardWeights, got {type(reward_weights).__name__} "
                             f"(RewardWeights(deviation=..., lateral=..., steer_rate=..., failure=...))")
        if not isinstance(scenario, (str, os.PathLike, Scenario)):
            raise ValueError(f"scenario: expected a name, a YAML path or a Scenario, got {type(scenario).__name__}")
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario, overrides=overrides)
        self._port = _ActionPort()
        self.world = build_world(self.scenario, controller=self._port, plant=plant)
        self._controller = self.world.controller      # the plug-in contract around the port
        self._steering = steering
        self._weights = reward_weights
        cfg = self._controller.config
        self._ts_s = cfg.ts_s
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / cfg.ts_s))}   # one frame a period
        n_u = 2 if steering == "2ws" else 3
        high = np.array([cfg.ax_max_mps2] + [cfg.steer_max_rad] * (n_u - 1), dtype=np.float32)
        self.action_space = spaces.Box(low=-high, high=high, dtype=np.float32)
        n_obs = _BASE_FEATURES + 2 * preview_points
        self.observation_space = spaces.Box(low=-np.inf, high=np.inf, shape=(n_obs,), dtype=np.float32)
        path = self.world.path
        self._preview_steps = np.round(np.arange(preview_points) * (preview_m / preview_points)
                                       / path.spacing_m).astype(int)
        self._preview_table = _preview_table(path=path, speed_mps=self.world.speed_profile.speed_mps,
                                             pad=int(self._preview_steps[-1]))
        self._heading_rad = path.heading_rad.tolist()     # floats: one is read a step
        self._lateral_scale_mps2 = self.scenario.road.friction * self.world.params.gravity_mps2
        self._loop: ClosedLoop | None = None
        self._ended = False
        self._last_steer_rad = 0.0
        self._spin_rad = 0.0

    # ---- Gymnasium interface -----------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            # Gymnasium's own check raises its gymnasium.error.Error; this is the env's one line.
            raise ValueError(f"seed: must be None or an integer >= 0, got {shown(seed)}")
        super().reset(seed=seed)
        noise_seed = seed if seed is not None else int(self.np_random.integers(2 ** 31))
        self._loop = ClosedLoop(scenario=self.scenario, plant=self.world.plant, road=self.world.road,
                                params=self.world.params, ts_s=self._ts_s, seed=noise_seed)
        self._controller.reset()
        self._last_steer_rad = 0.0
        self._spin_rad = 0.0
        self._ended = self._loop.begin()
        if self._ended:
            self._loop.measure()   # the observation (the run itself ends unmeasured)
        return self._observe(), self._info()

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._loop is None or self._ended:
            raise RuntimeError("step() called before reset() or after the episode ended")
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action: expected shape {self.action_space.shape}, got {np.shape(action)}")
        loop = self._loop
        self._port.command = Command(ax_mps2=float(a[0]), steer_front_rad=float(a[1]),
                                     steer_rear_rad=float(a[2]) if len(a) > 2 else 0.0)
        s_before = loop.projection.s_m
        # The run's own period, with the plug-in contract around the port as its controller.
        self._ended = loop.period(self._controller)
        step = loop.last_step
        # Only the time limit ends a run `timeout` (every other end sets its own status).
        truncated = self._ended and loop.status == "timeout"
        terminated = self._ended and not truncated
        if self._ended:
            true = loop.observation.state
            # The run ends unprojected at its time limit and unmeasured at any end.
            if truncated and math.isfinite(true.x_m) and math.isfinite(true.y_m):
                loop.projection = loop.path.project(true.x_m, true.y_m, hint_index=loop.projection.index)
            loop.measure()
        self._spin_rad += loop.observation.state.vx_mps * self._ts_s / self.world.params.wheel_radius_m
        reward = self._reward(progress_m=loop.projection.s_m - s_before,
                              steer_change_rad=step.command.steer_front_rad - self._last_steer_rad)
        self._last_steer_rad = step.command.steer_front_rad
        if terminated and loop.status in FAILED_STATUSES:
            reward -= self._weights.failure
        return self._observe(), float(reward), terminated, truncated, self._info()

    def render(self) -> np.ndarray | None:
        """render_mode "rgb_array": the car now, (height, width, 3) uint8, from MuJoCo's renderer
        with the chase camera (rcvsim.review.video.FrameRenderer; both plants)."""
        if self.render_mode is None or self._loop is None:
            return None
        if self._renderer is None:
            from rcvsim.review.video import FrameRenderer

            width, height = self._render_size_px
            self._renderer = FrameRenderer(road=self.world.road, params=self.world.params,
                                           width_px=width, height_px=height)
        loop = self._loop
        return self._renderer.frame(loop.observation, self.world.plant, t_s=loop.time_s,
                                    spin_rad=self._spin_rad)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.world.plant.close()

    # ---- the episode as a run -----------------------------------------------------------------

    def result(self) -> RunResult:
        """The episode so far as `rcvsim.run` reports it (trace, metrics, status)."""
        loop = self._loop
        if loop is None:
            raise RuntimeError("result() called before reset()")
        metrics = loop.metrics(wall_time_s=math.nan)
        return RunResult(trace=loop.trace, metrics=metrics, status=loop.status, status_reason=loop.reason)

    @property
    def measured(self) -> VehicleState:
        return self._loop.measured

    # ---- internals ------------------------------------------------------------------------------

    def _observe(self) -> np.ndarray:
        loop = self._loop
        path = self.world.path
        m = loop.measured
        if m is loop.observation.state:       # no noise or latency: the runner's projection is it
            foot = loop.projection
        elif math.isfinite(m.x_m) and math.isfinite(m.y_m):
            # Noise and latency move the measured pose centimetres to metres from the true one.
            foot = path.project(m.x_m, m.y_m, hint_index=loop.projection.index, window_m=_MEASURED_WINDOW_M)
        else:
            foot = None
        applied = loop.observation.applied
        if foot is not None:
            index = foot.index
            errors = (foot.lateral_offset_m, math.remainder(m.yaw_rad - self._heading_rad[index], 2.0 * math.pi))
        else:
            index, errors = loop.projection.index, (0.0, 0.0)
        base = (*errors, m.vx_mps, m.vy_mps, m.yaw_rate_radps, applied.steer_front_rad, applied.steer_rear_rad)
        if not all(map(math.isfinite, base)):
            # A diverged plant's last state may be non-finite; the episode has ended then.
            base = tuple(v if math.isfinite(v) else 0.0 for v in base)
        obs = np.empty(self.observation_space.shape, dtype=np.float32)
        obs[:_BASE_FEATURES] = base
        # The preview's rows past the path's end repeat its last point (the table's padding).
        obs[_BASE_FEATURES:] = self._preview_table.take(index + self._preview_steps, axis=1).ravel()
        return obs

    def _reward(self, *, progress_m: float, steer_change_rad: float) -> float:
        w = self._weights
        loop = self._loop
        deviation = loop.projection.distance_m
        ay = loop.observation.ay_mps2
        rate_step = self._controller.config.steer_rate_max_radps * self._ts_s
        reward = (progress_m / (self.scenario.speed_mps * self._ts_s) - w.deviation * deviation ** 2
                  - w.lateral * (ay / self._lateral_scale_mps2) ** 2
                  - w.steer_rate * (steer_change_rad / rate_step) ** 2)
        return reward if math.isfinite(reward) else -w.failure

    def _info(self) -> dict[str, Any]:
        loop = self._loop
        info = {"time_s": loop.time_s, "s_m": loop.projection.s_m, "deviation_m": loop.projection.distance_m,
                "measured": loop.measured}
        if self._ended:
            info.update(status=loop.status, status_reason=loop.reason)
        return info


def _preview_table(*, path, speed_mps: np.ndarray, pad: int) -> np.ndarray:
    """(2, points + pad) float32: the path's curvature and the reference speed at each point,
    the last point repeated pad times, so that every preview index index + steps is a column."""
    rows = np.vstack([path.curvature_1pm, np.asarray(speed_mps, dtype=float)])
    return np.pad(rows, ((0, 0), (0, pad)), mode="edge").astype(np.float32)


class ExpertPolicy:
    """A built-in controller (e.g. the thesis's MPC) as a policy on a PathFollowingEnv: it sees
    what it sees in `rcvsim.run` (info["measured"], info["time_s"]) and returns the env's
    action. Call reset() with every env.reset()."""

    def __init__(self, env: gymnasium.Env, *, controller: str = "dynamic-2ws") -> None:
        base: PathFollowingEnv = env.unwrapped
        world = base.world
        self.controller = make_controller(controller, scenario=base.scenario, params=world.params, path=world.path,
                                          speed_profile=world.speed_profile)
        if self.controller.config.ts_s != base._ts_s:
            raise ValueError(f"controller {controller}: its ts_s {self.controller.config.ts_s:g} s is not the "
                             f"env's control period {base._ts_s:g} s")
        self._rear = base.action_space.shape[0] == 3
        self.reset()

    def reset(self) -> None:
        self.controller.reset()

    def __call__(self, info: dict) -> np.ndarray:
        command = self.controller.step(info["measured"], time_s=info["time_s"]).command
        values = [command.ax_mps2, command.steer_front_rad] + ([command.steer_rear_rad] if self._rear else [])
        return np.array(values, dtype=float)


class PathFollowingVectorEnv(gymnasium.vector.VectorEnv):
    """num_envs PathFollowingEnvs (each with the keyword arguments given) stepped in turn in this
    process: gymnasium.make_vec(ENV_ID, num_envs=n) (vectorization_mode "vector_entry_point",
    the default for this env). It gives what "sync" (SyncVectorEnv) gives, step for step: batched
    observations, rewards, flags and Gymnasium's vector infos (a "_key" mask for each key), the
    next-step autoreset (the step after a copy's episode ends resets it, reward 0), copy i
    seeded s + i by reset(seed=s), but without SyncVectorEnv's generic batching and copying
    and the per-copy wrappers (BENCHMARKS.md)."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, *, num_envs: int = 1, **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs: must be an integer >= 1, got {num_envs!r}")
        self.envs = [PathFollowingEnv(**kwargs) for _ in range(num_envs)]
        self.num_envs = num_envs
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self._ended = np.zeros(num_envs, dtype=bool)

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict | None = None) -> tuple[np.ndarray, dict]:
        seeds = ([None] * self.num_envs if seed is None else [seed + i for i in range(self.num_envs)]
                 if isinstance(seed, int) else list(seed))
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seeds)}")
        obs = np.empty((self.num_envs, *self.single_observation_space.shape), dtype=np.float32)
        infos: dict[str, Any] = {}
        for i, (env, copy_seed) in enumerate(zip(self.envs, seeds)):
            obs[i], info = env.reset(seed=copy_seed, options=options)
            infos = self._add_info(infos, info, i)
        self._ended[:] = False
        return obs, infos

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        actions = np.asarray(actions)
        n = self.num_envs
        obs = np.empty((n, *self.single_observation_space.shape), dtype=np.float32)
        rewards = np.zeros(n)
        terminated, truncated = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        infos: dict[str, Any] = {}
        for i, env in enumerate(self.envs):
            if self._ended[i]:
                obs[i], info = env.reset()
            else:
                obs[i], rewards[i], terminated[i], truncated[i], info = env.step(actions[i])
            infos = self._add_info(infos, info, i)
        self._ended = terminated | truncated
        return obs, rewards, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()


class ProportionalPolicy:
    """A fixed policy on the observation alone, cheap enough that a loop driven by it measures
    the env: steering = wheelbase x curvature (the kinematic feed-forward) - lateral_gain_radpm
    e - heading_gain x heading error, ax = speed_gain_ps (v_ref - vx), both clipped to the
    action space (rear steering 0). Its defaults complete sturn on both plants (max deviation
    ~0.07 m on MuJoCo), well inside the steering rate limit of 0.12 rad/s."""

    def __init__(self, env: gymnasium.Env, *, lateral_gain_radpm: float = 0.05, heading_gain: float = 1.0,
                 speed_gain_ps: float = 1.0) -> None:
        base: PathFollowingEnv = env.unwrapped
        self._wheelbase_m = base.world.params.wheelbase_m
        self._speed_at = _BASE_FEATURES + (base.observation_space.shape[0] - _BASE_FEATURES) // 2
        self._gains = (lateral_gain_radpm, heading_gain, speed_gain_ps)
        self._low, self._high = base.action_space.low, base.action_space.high

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        k_lateral, k_heading, k_speed = self._gains
        action = np.zeros(self._low.shape, dtype=np.float32)
        action[0] = k_speed * (observation[self._speed_at] - observation[2])
        action[1] = (self._wheelbase_m * observation[_BASE_FEATURES] - k_lateral * observation[0]
                     - k_heading * observation[1])
        return np.clip(action, self._low, self._high)


# The parts of an env step measure_env_speed times, each without the timed parts inside it.
SPLIT_PARTS = ("physics", "projection", "loop", "contract", "observation", "reward", "info", "env_step",
               "wrappers")


def measure_env_speed(*, plant: str, steps: int = 1000, seed: int = 0, scenario: str | Scenario = "sturn") -> dict:
    """The env's speed as a learner sees it: episodes of `scenario` on `plant` through
    gymnasium.make (its default wrappers), driven by ProportionalPolicy (no controller cost),
    `steps` env steps in all, resets included (episode k has seed seed + k); after a short
    untimed warm-up (compiled kernels load on first use). Returns {"plant", "scenario", "steps",
    "episodes", "statuses" (episode end status -> count), "steps_per_s" (wall), "cpu_steps_per_s"
    (process time), "reset_ms" (mean), "split_us": {part: mean us per step}, "split_share":
    {part: its fraction of the step}}.

    The split comes from a second, instrumented pass (SPLIT_PARTS, each exclusive of the parts
    timed inside it): physics = plant.advance (without its road check's projection); projection
    = Path.project (the plant's road check, the runner's, the measured pose's); loop = the rest
    of ClosedLoop.period (sensors, trace row, stall test, dead time); contract = the plug-in
    contract's step (action checks and clipping); observation, reward, info = the env's;
    env_step = the rest of PathFollowingEnv.step; wrappers = gymnasium.make's wrappers
    (PassiveEnvChecker, OrderEnforcing). Its timers add ~0.5 us a timed call, so the split's sum
    exceeds 1e6 / steps_per_s a little. The split is wall time (a CPU-time clock costs ~0.4 us a
    reading, as much as a small part): on a loaded machine the shares times 1e6 /
    cpu_steps_per_s are the steadier figure."""
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps: must be an integer >= 1, got {steps!r}")
    env = gymnasium.make(ENV_ID, scenario=scenario, plant=plant)
    try:
        policy = ProportionalPolicy(env)
        _drive(env, policy, steps=min(steps, 50), seed=seed, split=None)     # warm-up
        wall, cpu = time.perf_counter(), time.process_time()
        statuses, resets_s = _drive(env, policy, steps=steps, seed=seed, split=None)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        split = _Split()
        _drive(env, policy, steps=steps, seed=seed, split=split)
        total_s = sum(split.totals_s.values())
    finally:
        env.close()
    return {"plant": plant, "scenario": env.unwrapped.scenario.name, "steps": steps, "episodes": len(resets_s),
            "statuses": {s: statuses.count(s) for s in sorted(set(statuses))},
            "steps_per_s": steps / wall, "cpu_steps_per_s": steps / cpu,
            "reset_ms": 1e3 * sum(resets_s) / len(resets_s),
            "split_us": {part: 1e6 * split.totals_s[part] / steps for part in SPLIT_PARTS},
            "split_share": {part: split.totals_s[part] / total_s for part in SPLIT_PARTS}}


def _drive(env: gymnasium.Env, policy: ProportionalPolicy, *, steps: int, seed: int,
           split: _Split | None) -> tuple[list[str], list[float]]:
    """`steps` env steps in episodes seeded seed, seed + 1, ...: (the ended episodes' statuses,
    each reset's wall time [s]); with split, each step timed by part (measure_env_speed)."""
    base: PathFollowingEnv = env.unwrapped
    statuses, resets_s = [], []
    episode = 0
    while True:
        started = time.perf_counter()
        observation, _ = env.reset(seed=seed + episode)
        resets_s.append(time.perf_counter() - started)
        episode += 1
        if split is not None:
            split.attach(env, base)
        try:
            while steps > 0:
                observation, _, terminated, truncated, info = env.step(policy(observation))
                steps -= 1
                if terminated or truncated:
                    statuses.append(info["status"])
                    break
        finally:
            if split is not None:
                split.detach()
        if steps == 0:
            return statuses, resets_s


class _Split:
    """Exclusive wall time of named methods: each timed call's time less that of the timed
    calls inside it. attach() shadows the methods on their instances, detach() removes them."""

    def __init__(self) -> None:
        self.totals_s = dict.fromkeys(SPLIT_PARTS, 0.0)
        self._inner: list[float] = []
        self._attached: list[tuple[object, str]] = []

    def attach(self, env: gymnasium.Env, base: PathFollowingEnv) -> None:
        for owner, name, part in ((env, "step", "wrappers"), (base, "step", "env_step"),
                                  (base._loop, "period", "loop"), (base.world.plant, "advance", "physics"),
                                  (base.world.path, "project", "projection"),
                                  (base._controller, "step", "contract"), (base, "_observe", "observation"),
                                  (base, "_reward", "reward"), (base, "_info", "info")):
            vars(owner)[name] = self._timed(getattr(owner, name), part)   # vars(): Path is frozen
            self._attached.append((owner, name))

    def detach(self) -> None:
        for owner, name in self._attached:
            del vars(owner)[name]
        self._attached.clear()

    def _timed(self, method, part: str):
        def timed(*args, **kwargs):
            self._inner.append(0.0)
            started = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - started
                self.totals_s[part] += elapsed - self._inner.pop()
                if self._inner:
                    self._inner[-1] += elapsed
        return timed


gymnasium.register(id=ENV_ID, entry_point="rcvsim.gym:PathFollowingEnv",
                   vector_entry_point="rcvsim.gym:PathFollowingVectorEnv")
