"""Issue 23's noise-off item measured over a set of runs: ε with `estimator: ekf` against the
run without it, noise off, runs k = 1..N with speed_mps perturbed by k · 3e-14 relative
(rcvsim.studies.noise_off says why); prints each set's mean, spread and the ratio of the means.

    python tools/noise_off_gap.py [--plant mujoco] [--duration-s 20] [--runs 8] [--set KEY=VALUE ...]

--one-step instead: the filter's one-period pose error from the true state (one EKF run's trace),
rms of x, y, psi, without the integrator lead and with --lead-s (MuJoCo's: half its 0.005 s step).
"""

from __future__ import annotations

import argparse

import numpy as np

from rcvsim.studies.noise_off import max_deviations, one_step_pose_errors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plant", default="mujoco")
    parser.add_argument("--duration-s", type=float, default=20.0)
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--one-step", action="store_true")
    parser.add_argument("--lead-s", type=float, default=0.0025)
    args = parser.parse_args()
    if args.one_step:
        for lead in (0.0, args.lead_s):
            x, y, psi = one_step_pose_errors(
                plant=args.plant, lead_s=lead, duration_s=args.duration_s, overrides=tuple(args.overrides)
            )
            print(f"lead {lead} s: one-step rms error x {x:.2e} m, y {y:.2e} m, psi {psi:.2e} rad")
        return
    means = {}
    for estimator in ("none", "ekf"):
        eps = np.array(
            max_deviations(
                plant=args.plant,
                estimator=estimator,
                runs=args.runs,
                duration_s=args.duration_s,
                overrides=tuple(args.overrides),
            )
        )
        means[estimator] = eps.mean()
        spread = eps.std(ddof=1) if len(eps) > 1 else 0.0
        print(
            f"estimator {estimator}: mean {eps.mean():.5f} m, sd {spread:.5f}, "
            f"min {eps.min():.5f}, max {eps.max():.5f} ({len(eps)} runs)"
        )
    print(f"ratio of the means (ekf / none): {means['ekf'] / means['none']:.4f}")


if __name__ == "__main__":
    main()
