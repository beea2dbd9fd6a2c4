"""Regenerate docs/four_wheel_steering.md: 2WS against 4WS per radius and speed, and the 2-25 m/s envelope.

Issue 22 with the default tunings (assets/rcv/tuning.yaml), on generated tracks the defaults
were not chosen on (rcvsim.paths.track_generator URBAN_CHECK, URBAN_WIDE_CHECK, HIGHWAY_CHECK and
the CHECK_TRACKS' random-r10-s23), both plants:

* Corners: urban courses of 90-degree corners at R 8-12 m, 10-14 m and 12-16 m at 4 and 6 m/s,
  and wide corners (R 30-34 m) at 10 m/s and the highway at 20 m/s, where the rear axle cannot
  help: each model's 2WS and 4WS MPC, max ε, the 4WS's gain, its rear steering (max and rms)
  and the share of the run the front steering sits at its limit.
* Envelope: all four MPCs on a highway of R 200-400 m at 15, 20 and 25 m/s and on a check track
  (random-r10-s23) at 2, 5, 10 and 15 m/s: completed in the lane, max ε, and the steering
  oscillation after the first curve (the largest sinusoid of δf - δf_ref in OSC_BAND_HZ,
  rcvsim.review.oscillation).

Usage: python tools/four_wheel_steering.py [--out docs/four_wheel_steering.md] [--plants bicycle mujoco]
       [--workers 2]
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import pathlib
import shlex
import sys
import tempfile

import numpy as np

from rcvsim.inputs.scenario import CONTROLLER_NAMES, load_scenario
from rcvsim.paths.track_generator import (
    CHECK_TRACKS,
    HIGHWAY_CHECK,
    URBAN_CHECK,
    URBAN_WIDE_CHECK,
    first_bend_end_m,
    scenario_text,
    write_track,
)
from rcvsim.review.oscillation import STEERING_OSC_BAND_HZ, STEERING_OSC_LIMIT_RAD, dominant_oscillation
from rcvsim.util.files import write_text_atomic
from rcvsim.util.provenance import provenance, provenance_line

OSC_BAND_HZ = STEERING_OSC_BAND_HZ
OSC_LIMIT_RAD = STEERING_OSC_LIMIT_RAD
# The acceptance of issue 22: each 4WS MPC's max ε at least this share below its 2WS twin's on
# the R 8-12 m corners.
GAIN_MIN = 0.25
RANDOM_CHECK = next(t for t in CHECK_TRACKS if t.shape == "random")
CORNERS = [(spec, speed) for spec in URBAN_CHECK for speed in (4.0, 6.0)]
TIGHT_RADIUS_M = 8.0   # the smallest urban course's radius: its corners are R 8-12 m
CALM = [(URBAN_WIDE_CHECK, 10.0), (HIGHWAY_CHECK[0], 20.0)]
ENVELOPE = ([(HIGHWAY_CHECK[0], v) for v in (15.0, 20.0, 25.0)] + [(HIGHWAY_CHECK[1], 25.0)]
            + [(RANDOM_CHECK, v) for v in (2.0, 5.0, 10.0, 15.0)])


def _run_one(job: dict) -> dict:
    from rcvsim.pipeline.session import simulate

    scenario = load_scenario(job["scenario"])
    result = simulate(scenario=scenario, controller=job["controller"], plant=job["plant"])
    trace, m = result.trace, result.metrics
    ts_s = scenario.controller_config(job["controller"]).ts_s
    after = trace.column("path_s_m") > job["first_bend_end_m"]
    error = trace.column("cmd_steer_front_rad") - trace.column("ref_steer_front_rad")
    _, osc = dominant_oscillation(error[after], ts_s=ts_s, band_hz=OSC_BAND_HZ) if np.any(after) else (0, math.nan)
    rear = trace.column("cmd_steer_rear_rad")
    front = trace.column("cmd_steer_front_rad")
    return {**{k: job[k] for k in ("part", "track", "radius_m", "controller", "plant", "speed")},
            "status": m["status"], "left_lane": bool(m["left_lane"]), "max_deviation_m": m["max_deviation_m"],
            "rms_deviation_m": m["rms_deviation_m"], "max_abs_ay_mps2": m["max_abs_ay_mps2"],
            "osc_rad": osc, "rear_max_rad": float(np.max(np.abs(rear))),
            "rear_rms_rad": float(np.sqrt(np.mean(rear ** 2))),
            "front_at_limit_share": float(np.mean(np.abs(front) >= 0.24 - 1e-6))}


def _radii(spec) -> str:
    """The track's range of corner radii [m] (rcvsim.paths.track_generator: urban r to r + 4, highway r to 2 r)."""
    high = {"urban": spec.radius_m + 4.0, "highway": 2.0 * spec.radius_m}.get(spec.shape, spec.radius_m)
    return f"{spec.radius_m:g}-{high:g}"


def _holds(row: dict) -> bool:
    return (row["status"] == "completed" and not row["left_lane"]
            and not (math.isfinite(row["osc_rad"]) and row["osc_rad"] > OSC_LIMIT_RAD))


def _corner_table(rows: list[dict], cases) -> list[str]:
    lines = ["| track | R m | speed m/s | plant | model | ε max 2WS m | ε max 4WS m | 4WS gain | "
             "rear max rad | rear rms rad | front at limit 2WS / 4WS |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    by = {(r["track"], r["speed"], r["plant"], r["controller"]): r for r in rows}
    for spec, speed in cases:
        for plant in sorted({r["plant"] for r in rows}):
            for model in ("kinematic", "dynamic"):
                two, four = by[(spec.name, speed, plant, f"{model}-2ws")], by[(spec.name, speed, plant, f"{model}-4ws")]
                gain = 1.0 - four["max_deviation_m"] / two["max_deviation_m"]
                flag = "" if _holds(two) and _holds(four) else " (a run did not hold)"
                lines.append(f"| {spec.name} | {_radii(spec)} | {speed:g} | {plant} | {model} | "
                             f"{two['max_deviation_m']:.3f} | {four['max_deviation_m']:.3f} | "
                             f"{100 * gain:.0f} %{flag} | "
                             f"{four['rear_max_rad']:.3f} | {four['rear_rms_rad']:.4f} | "
                             f"{100 * two['front_at_limit_share']:.0f} % / "
                             f"{100 * four['front_at_limit_share']:.0f} % |")
    return lines


def _envelope_table(rows: list[dict]) -> list[str]:
    lines = ["| track | speed m/s | plant | controller | status | ε max m | ε rms m | max ay m/s² | "
             "osc after 1st curve mrad | holds |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        osc = f"{1e3 * r['osc_rad']:.1f}" if math.isfinite(r["osc_rad"]) else "— (too short)"
        lines.append(f"| {r['track']} | {r['speed']:g} | {r['plant']} | {r['controller']} | {r['status']}"
                     f"{' (left lane)' if r['left_lane'] else ''} | {r['max_deviation_m']:.3f} | "
                     f"{r['rms_deviation_m']:.3f} | {r['max_abs_ay_mps2']:.2f} | {osc} | "
                     f"{'yes' if _holds(r) else '**no**'} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("docs/four_wheel_steering.md"))
    parser.add_argument("--plants", nargs="+", default=["bicycle", "mujoco"], choices=["bicycle", "mujoco"])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--check", action="store_true",
                        help="exit 1 when a run misses its acceptance (without it the document records the "
                             "misses and the command succeeds, so `make docs` regenerates every document)")
    args = parser.parse_args(argv)
    parts = {"corners": CORNERS, "calm": CALM, "envelope": ENVELOPE}
    with tempfile.TemporaryDirectory(prefix="rcvsim-4ws-") as tmp:
        jobs = []
        for part, cases in parts.items():
            for spec, speed in cases:
                csv_path = write_track(spec, pathlib.Path(tmp) / f"{spec.name}.csv")
                scenario = pathlib.Path(tmp) / f"{spec.name}-{speed:g}.yaml"
                scenario.write_text(scenario_text(spec, csv_name=csv_path.name, speed_mps=speed))
                for plant in args.plants:
                    for controller in CONTROLLER_NAMES:
                        jobs.append({"part": part, "track": spec.name, "radius_m": spec.radius_m,
                                     "scenario": str(scenario), "controller": controller, "plant": plant,
                                     "speed": speed, "first_bend_end_m": first_bend_end_m(spec)})
        with concurrent.futures.ProcessPoolExecutor(max_workers=args.workers) as pool:
            rows = list(pool.map(_run_one, jobs))
    corners = [r for r in rows if r["part"] == "corners"]
    gains = []
    for r4 in (r for r in corners if r["controller"].endswith("4ws")):
        r2 = next(r for r in corners if r["track"] == r4["track"] and r["speed"] == r4["speed"]
                  and r["plant"] == r4["plant"] and r["controller"] == r4["controller"].replace("4ws", "2ws"))
        gains.append((r4["radius_m"], 1.0 - r4["max_deviation_m"] / r2["max_deviation_m"]))
    envelope = [r for r in rows if r["part"] == "envelope"]
    command = " ".join(["python tools/four_wheel_steering.py",
                        *map(shlex.quote, sys.argv[1:] if argv is None else argv)])
    corner_ok = sum(g >= GAIN_MIN for _, g in gains)
    # Issue 22's line covers the R 8-12 m course alone: its tally is given apart from the wider ones.
    tight = [g for radius_m, g in gains if radius_m <= TIGHT_RADIUS_M]
    gains = [g for _, g in gains]
    lines = ["# Four-wheel steering and the 2-25 m/s envelope (default tunings)", "",
             provenance_line(command), "",
             "Every run: the default tunings of `assets/rcv/tuning.yaml` (its header says why each choice), a "
             "generated GNSS recording (`rcvsim.paths.track_generator`) run from a scenario that gives only the "
             "path and "
             "the top speed, `speed_profile: {kind: limit}`. None of these tracks was used to choose the "
             "defaults (those were chosen on `urban-r8-s1`, `highway-r200-s1`, `highway-r200-s2` and the "
             "recorded-tracks tuning set, docs/recorded_tracks.md).", "",
             f"**Corners**: the 4WS MPC's max ε is ≥ {100 * GAIN_MIN:.0f} % below its 2WS twin's in {corner_ok} of "
             f"{len(gains)} model × plant × track × speed cases on the R 8-16 m urban courses (the smallest gain "
             f"{100 * min(gains):.0f} %, the largest {100 * max(gains):.0f} %); rear steering within its 0.24 rad "
             f"limit everywhere (max {max(r['rear_max_rad'] for r in rows):.3f} rad). On the R 8-12 m course "
             f"alone (corners at and just above the front steering's limit): {sum(g >= GAIN_MIN for g in tight)} of "
             f"{len(tight)} (the smallest gain {100 * min(tight):.0f} %). "
             f"**Envelope**: {sum(_holds(r) for r in envelope)} of {len(envelope)} runs complete in the lane with "
             f"no steering oscillation above {1e3 * OSC_LIMIT_RAD:.0f} mrad after the first curve.", "",
             "## 2WS against 4WS in tight corners", "",
             "An urban course of six 90° corners (`urban`, R from the track's radius to 4 m more), at 4 and 6 m/s. "
             "The RCV's front steering alone turns R 8.2 m at its 0.24 rad limit (L / tan 0.24). The 4WS gain "
             "is 1 − ε₄ / ε₂ of max ε. 'front at limit' is the share of the run |δf| sits at 0.24 rad.", "",
             *_corner_table(rows, CORNERS), "",
             "## Where the rear axle cannot help: wide corners, high speed", "",
             "Rear steering should stay small here (its reference is the counter-phase angle of the path's "
             "curvature, tiny at large radius, and its weight rises with speed).", "",
             *_corner_table(rows, CALM), "",
             "## Every MPC from 2 to 25 m/s", "",
             "The oscillation column is the largest sinusoid of δf − δf_ref in "
             f"{OSC_BAND_HZ[0]:g}-{OSC_BAND_HZ[1]:g} Hz "
             "after the first bend (rcvsim.review.oscillation); 'holds': completed, never left the lane, oscillation "
             f"≤ {1e3 * OSC_LIMIT_RAD:.0f} mrad. The check tracks at 2-15 m/s with every controller are in "
             "docs/recorded_tracks.md.", "",
             *_envelope_table(envelope), ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out, "\n".join(lines))
    write_text_atomic(args.out.with_suffix(".json"),
                      json.dumps({"provenance": provenance(command), "rows": rows}, indent=1))
    held = corner_ok == len(gains) and all(_holds(r) for r in envelope)
    print(f"wrote {args.out} (4WS gain >= {100 * GAIN_MIN:.0f} %: {corner_ok}/{len(gains)}; envelope holds: "
          f"{sum(_holds(r) for r in envelope)}/{len(envelope)})")
    return 1 if args.check and not held else 0


if __name__ == "__main__":
    sys.exit(main())
