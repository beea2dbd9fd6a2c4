"""Write synthetic GNSS recordings of test tracks (rcvsim.paths.track_generator) with a scenario each.

Hairpins (R 10-15 m), chicanes, S-bends, closed loops, mixed courses and seeded random chains;
lat/lon or X/Y; sampling 0.1-0.5 m; noise 1-5 cm; seeded, so the same arguments write the same
files. Each CSV gets a minimal scenario beside it (path and top speed only, speed_profile
limit), runnable with `python -m rcvsim run OUT/NAME.yaml`.

Logger faults (issue 21; off by default): --jitter F (spacing x (1 +- F)), --gaps N --gap-m G,
--repeats N, --swaps N, --outliers F (share of fixes jumping --outlier-m), --stationary N
(fixes at the start), --grade G (an altitude column, grade +-G), --noise-unstated (the
scenario leaves noise_m to be estimated).

Usage: python tools/make_test_tracks.py --out DIR [--shape hairpin ...] [--seed N ...]
       [--radius-m R] [--sampling-m S] [--noise-m N] [--format latlon|xy] [--speed-mps V]
       [fault options]
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from rcvsim.paths.track_generator import FORMATS, SHAPES, TrackError, TrackSpec, scenario_text, write_track


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, required=True, help="folder for the CSV and YAML files")
    parser.add_argument("--shape", nargs="+", default=list(SHAPES), choices=SHAPES)
    parser.add_argument("--seed", nargs="+", type=int, default=[0])
    parser.add_argument("--radius-m", type=float, default=12.0, help="tightest turn radius (default 12)")
    parser.add_argument("--sampling-m", type=float, default=0.1, help="distance between samples (default 0.1)")
    parser.add_argument("--noise-m", type=float, default=0.025, help="noise std per coordinate (default 0.025)")
    parser.add_argument("--format", default="latlon", choices=FORMATS)
    parser.add_argument("--speed-mps", type=float, default=10.0, help="top speed of the scenarios (default 10)")
    parser.add_argument("--jitter", type=float, default=0.0)
    parser.add_argument("--gaps", type=int, default=0)
    parser.add_argument("--gap-m", type=float, default=5.0)
    parser.add_argument("--repeats", type=int, default=0)
    parser.add_argument("--swaps", type=int, default=0)
    parser.add_argument("--outliers", type=float, default=0.0)
    parser.add_argument("--outlier-m", type=float, default=4.0)
    parser.add_argument("--stationary", type=int, default=0)
    parser.add_argument("--grade", type=float, default=0.0)
    parser.add_argument("--noise-unstated", action="store_true")
    args = parser.parse_args(argv)
    for shape in args.shape:
        for seed in args.seed:
            try:
                spec = TrackSpec(
                    shape=shape,
                    seed=seed,
                    radius_m=args.radius_m,
                    sample_spacing_m=args.sampling_m,
                    noise_m=args.noise_m,
                    fmt=args.format,
                    jitter=args.jitter,
                    gaps=args.gaps,
                    gap_m=args.gap_m if args.gaps else 0.0,
                    repeats=args.repeats,
                    swaps=args.swaps,
                    outlier_fraction=args.outliers,
                    outlier_m=args.outlier_m,
                    stationary_fixes=args.stationary,
                    grade_max=args.grade,
                    noise_stated=not args.noise_unstated,
                )
            except TrackError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 2
            csv_path = write_track(spec, args.out / f"{spec.name}.csv")
            (args.out / f"{spec.name}.yaml").write_text(
                scenario_text(spec, csv_name=csv_path.name, speed_mps=args.speed_mps)
            )
            print(f"wrote {csv_path} and {spec.name}.yaml")
    return 0


if __name__ == "__main__":
    sys.exit(main())
