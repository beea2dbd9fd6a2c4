"""The Gymnasium env's speed (rcvsim.gym.measure_env_speed, BENCHMARKS.md): env steps/s on
both plants with a cheap fixed policy, resets included, and the step split by part.

Each repeat measures every plant once, alternating, so a load change on the shared machine
hits both; the medians of the repeats are printed, then each repeat's steps/s.

    OMP_NUM_THREADS=1 python tools/bench_gym.py [--plants bicycle mujoco] [--steps 1000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics

from rcvsim.gym import SPLIT_PARTS, measure_env_speed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="sturn")
    parser.add_argument("--plants", nargs="+", default=["bicycle", "mujoco"])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    runs = {plant: [] for plant in args.plants}
    for repeat in range(args.repeats):
        for plant in args.plants:
            runs[plant].append(measure_env_speed(plant=plant, steps=args.steps, seed=repeat, scenario=args.scenario))
    for plant, results in runs.items():
        wall = statistics.median(r["steps_per_s"] for r in results)
        cpu = statistics.median(r["cpu_steps_per_s"] for r in results)
        # The shares are steadier than the wall-time split under load; scaled to the CPU step time.
        split = {part: 1e6 / cpu * statistics.median(r["split_share"][part] for r in results) for part in SPLIT_PARTS}
        shown = ", ".join(f"{part} {value:.1f}" for part, value in split.items())
        print(
            f"{args.scenario} {plant}: {wall:.0f} steps/s wall, {cpu:.0f} CPU (median of {len(results)}: "
            f"{[round(r['steps_per_s']) for r in results]}); CPU us a step (median shares): {shown}; "
            f"statuses {results[0]['statuses']}"
        )


if __name__ == "__main__":
    main()
