"""Regenerate docs/recorded_tracks.md: every controller on generated GNSS recordings.

Tracks come from rcvsim.paths.track_generator in two sets: the "tuning" tracks the default tunings
(assets/rcv/tuning.yaml) and the speed-profile defaults were chosen on, and the "check" tracks
they were not (other shapes, radii, sampling, noise and seeds). Each track is written as a CSV
with a minimal scenario (path and top speed only, `speed_profile: {kind: limit}`), and run with
each controller on each plant at each top speed through the same code path as `rcvsim run`.

Usage: python tools/recorded_tracks.py [--out docs/recorded_tracks.md] [--plants bicycle mujoco]
       [--speeds 5 10] [--workers 2] [--set KEY=VALUE ...] [--tracks tuning check]
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import pathlib
import shlex
import sys
import tempfile
import time

from mpc.baselines import BASELINE_NAMES
from rcvsim.inputs.scenario import ALL_CONTROLLER_NAMES, CONTROLLER_NAMES, load_scenario
from rcvsim.paths.track_generator import (
    CHECK_TRACKS,
    DEVIATION_LIMIT_M,
    LOGGER_TRACKS,
    TUNING_TRACKS,
    scenario_text,
    write_track,
)
from rcvsim.util.files import write_text_atomic
from rcvsim.util.provenance import provenance, provenance_line


def _run_one(job: dict) -> dict:
    from rcvsim.pipeline.session import simulate

    scenario = load_scenario(job["scenario"], overrides=[f"speed_mps={job['speed']}", *job["overrides"]])
    start = time.perf_counter()
    result = simulate(scenario=scenario, controller=job["controller"], plant=job["plant"])
    m = result.metrics
    return {**{k: job[k] for k in ("set", "track", "controller", "plant", "speed")},
            "status": m["status"], "max_deviation_m": m["max_deviation_m"], "rms_deviation_m": m["rms_deviation_m"],
            "max_abs_ay_mps2": m["max_abs_ay_mps2"], "left_lane": m["left_lane"], "min_vx_mps": m["min_vx_mps"],
            "profile_min_speed_mps": m.get("profile_min_speed_mps"), "wall_s": time.perf_counter() - start}


def _passes(row: dict) -> bool:
    """Completed in its lane; the MPCs also within the plant's deviation limit (the baselines
    are there for comparison and only need to complete)."""
    done = row["status"] == "completed" and not row["left_lane"]
    if row["controller"] in BASELINE_NAMES:
        return done
    return done and row["max_deviation_m"] <= DEVIATION_LIMIT_M[row["plant"]]


def _table(rows: list[dict]) -> list[str]:
    lines = ["| track | controller | plant | top speed m/s | ε max m | ε rms m | max ay m/s² | slowest m/s | "
             "status | holds |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        holds = "yes" if _passes(r) else "**no**"
        lines.append(f"| {r['track']} | {r['controller']} | {r['plant']} | {r['speed']:g} | "
                     f"{r['max_deviation_m']:.3f} | "
                     f"{r['rms_deviation_m']:.3f} | {r['max_abs_ay_mps2']:.2f} | {r['profile_min_speed_mps']:.2f} | "
                     f"{r['status']}{' (left lane)' if r['left_lane'] else ''} | {holds} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("docs/recorded_tracks.md"))
    parser.add_argument("--plants", nargs="+", default=["bicycle", "mujoco"], choices=["bicycle", "mujoco"])
    parser.add_argument("--speeds", nargs="+", type=float, default=[2.0, 5.0, 10.0, 15.0])
    parser.add_argument("--controllers", nargs="+", default=list(ALL_CONTROLLER_NAMES),
                        choices=ALL_CONTROLLER_NAMES)
    parser.add_argument("--tracks", nargs="+", default=["tuning", "check", "loggers"],
                        choices=["tuning", "check", "loggers"])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--check", action="store_true",
                        help="exit 1 when a run misses its acceptance (without it the document records the "
                             "misses and the command succeeds, so `make docs` regenerates every document)")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args(argv)
    sets = {"tuning": TUNING_TRACKS, "check": CHECK_TRACKS, "loggers": LOGGER_TRACKS}
    with tempfile.TemporaryDirectory(prefix="rcvsim-tracks-") as tmp:
        jobs = []
        for set_name in args.tracks:
            for spec in sets[set_name]:
                csv_path = write_track(spec, pathlib.Path(tmp) / f"{spec.name}.csv")
                scenario = pathlib.Path(tmp) / f"{spec.name}.yaml"
                scenario.write_text(scenario_text(spec, csv_name=csv_path.name, speed_mps=args.speeds[0]))
                for plant in args.plants:
                    for speed in args.speeds:
                        for controller in args.controllers:
                            jobs.append({"set": set_name, "track": spec.name, "scenario": str(scenario),
                                         "controller": controller, "plant": plant, "speed": speed,
                                         "overrides": args.overrides})
        with concurrent.futures.ProcessPoolExecutor(max_workers=args.workers) as pool:
            rows = list(pool.map(_run_one, jobs))
    holding = sum(_passes(r) for r in rows)
    per_speed = []
    for speed in args.speeds:
        at = [r for r in rows if r["speed"] == speed]
        for group, names in (("MPCs", CONTROLLER_NAMES), ("baselines", BASELINE_NAMES)):
            sel = [r for r in at if r["controller"] in names]
            if sel:
                per_speed.append(f"{sum(_passes(r) for r in sel)}/{len(sel)} {group} at {speed:g} m/s")
    command = " ".join(["python tools/recorded_tracks.py", *map(shlex.quote, sys.argv[1:] if argv is None else argv)])
    lines = ["# Recorded tracks: every controller on GNSS recordings it was not tuned for", "",
             provenance_line(command), "",
             f"All rows below: {len(rows)} runs. Tracks are generated by `rcvsim.paths.track_generator` "
             "(`tools/make_test_tracks.py` writes them as files); each runs from a scenario that gives only "
             "the recorded path (conditioned by the default fit, the spline refined by free knots, with the track's "
             "noise where its scenario "
             "states it and estimated where not) and the top "
             "speed, with `speed_profile: {kind: limit}` and the default tunings of `assets/rcv/tuning.yaml`. "
             "The default tunings were chosen on the *tuning* tracks and are checked on the *check* tracks. "
             "'holds' means: completed, never left the lane, max ε ≤ 0.2 m on the bicycle plant and "
             "≤ 0.3 m on MuJoCo. 'slowest' is the profile's lowest speed, its start from rest aside "
             "(where the road's curves and grades hold it).", "",
             f"Overrides: {' '.join(args.overrides) or 'none'}. {holding} of {len(rows)} runs hold: "
             f"{'; '.join(per_speed)}.", ""]
    for set_name in args.tracks:
        lines += [f"## {set_name.capitalize()} tracks", ""]
        for spec in sets[set_name]:
            faults = ", ".join(f"{k} {v:g}" for k, v in (("jitter ±", spec.jitter), ("gaps", spec.gaps),
                                                          ("gap_m", spec.gap_m), ("repeats", spec.repeats),
                                                          ("swaps", spec.swaps), ("outliers", spec.outlier_fraction),
                                                          ("stationary fixes", spec.stationary_fixes),
                                                          ("grade ±", spec.grade_max)) if v)
            lines.append(f"* `{spec.name}`: {spec.shape}, tightest R {spec.radius_m:g} m, sampled every "
                         f"{spec.sample_spacing_m:g} m, noise {100 * spec.noise_m:g} cm"
                         f"{'' if spec.noise_stated else ' (not stated: estimated)'}, {spec.fmt}"
                         f"{'; ' + faults if faults else ''}")
        lines += ["", *_table([r for r in rows if r["set"] == set_name]), ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, "\n".join(lines))
    write_text_atomic(args.out.with_suffix(".json"),
                      json.dumps({"provenance": provenance(command), "rows": rows}, indent=1))
    print(f"wrote {args.out} ({holding}/{len(rows)} hold)")
    return 1 if args.check and holding < len(rows) else 0


if __name__ == "__main__":
    sys.exit(main())
