"""Issue 23's noise-off item measured over a set of runs: ε with `estimator: ekf` against the
run without it, noise off, runs k = 1..N with speed_mps perturbed by k · 3e-14 relative
(rcvsim.studies.noise_off says why); prints each set's mean, spread and the ratio of the means.

    python tools/noise_off_gap.py [--plant mujoco] [--duration-s 20] [--runs 8] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse

import numpy as np

from rcvsim.studies.noise_off import max_deviations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", default="mujoco")
    parser.add_argument("--duration-s", type=float, default=20.0)
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    means = {}
    for estimator in ("none", "ekf"):
        eps = np.array(max_deviations(plant=args.plant, estimator=estimator, runs=args.runs,
                                      duration_s=args.duration_s, overrides=tuple(args.overrides)))
        means[estimator] = eps.mean()
        spread = eps.std(ddof=1) if len(eps) > 1 else 0.0
        print(f"estimator {estimator}: mean {eps.mean():.5f} m, sd {spread:.5f}, "
              f"min {eps.min():.5f}, max {eps.max():.5f} ({len(eps)} runs)")
    print(f"ratio of the means (ekf / none): {means['ekf'] / means['none']:.4f}")


if __name__ == "__main__":
    main()
