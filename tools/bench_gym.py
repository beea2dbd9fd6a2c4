"""Step overhead of the Gymnasium env (rcvsim.gym) over the plain closed loop (BENCHMARKS.md).

The same controller drives the same scenario on the MuJoCo plant twice: as `World.run` does,
and as a policy through `gymnasium.make("rcvsim/PathFollowing-v0")` (ExpertPolicy, with
Gymnasium's default wrappers). Both time only the loop (set-up excluded) in process CPU time
(on a shared machine wall time varies by more than the effect); the env's extra is the
observation, the reward, the action's checks and the wrappers. Cases alternate, REPEATS times;
the fastest of each is compared (the least disturbed), the medians are printed too.

    OMP_NUM_THREADS=1 python tools/bench_gym.py [--controller pure-pursuit] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium

import rcvsim
from rcvsim.gym import ENV_ID, ExpertPolicy


def plain_s_per_step(scenario, controller: str) -> float:
    world = rcvsim.build_world(scenario, controller=controller, plant="mujoco")
    start = time.process_time()
    result = world.run()
    return (time.process_time() - start) / len(result.trace)


def env_s_per_step(scenario, controller: str) -> float:
    env = gymnasium.make(ENV_ID, scenario=scenario, plant="mujoco", steering=controller.rpartition("-")[2]
                         if controller.endswith("ws") else "2ws")
    expert = ExpertPolicy(env, controller=controller)
    start = time.process_time()
    _, info = env.reset(seed=scenario.seed)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(expert(info))
        steps += 1
        if terminated or truncated:
            break
    elapsed = time.process_time() - start
    env.close()
    return elapsed / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="sturn")
    parser.add_argument("--controller", default="pure-pursuit")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    scenario = rcvsim.load_scenario(args.scenario)
    plain, env = [], []
    for _ in range(args.repeats):
        plain.append(plain_s_per_step(scenario, args.controller))
        env.append(env_s_per_step(scenario, args.controller))
    p, e = min(plain), min(env)
    pm, em = statistics.median(plain), statistics.median(env)
    print(f"{args.scenario} {args.controller} mujoco: fastest plain {1e3 * p:.3f} ms/step, env {1e3 * e:.3f} "
          f"ms/step, overhead {100 * (e - p) / p:+.1f} %; medians {1e3 * pm:.3f} / {1e3 * em:.3f} ms, "
          f"{100 * (em - pm) / pm:+.1f} % (runs: plain {[round(1e3 * v, 3) for v in plain]}, "
          f"env {[round(1e3 * v, 3) for v in env]})")


if __name__ == "__main__":
    main()
