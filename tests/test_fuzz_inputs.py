"""Seeded fuzz of the input contract: every malformed input is exit 2, one line on stderr, no
traceback, and nothing written where --out points.

The inputs are generated from one seed across eight families: scenario fields (wrong types,
unknown keys, values beyond the budgets), scenario structure, raw files (binary, non-UTF-8,
alias bombs, recursive and undefined aliases, duplicate keys, deep nesting, huge numbers, syntax errors), `--set`
texts, path CSVs and command-line flags. Every case is malformed by construction (none is a
random mutation that might happen to be valid). They run in-process through `main(argv)` on the
bicycle plant; a handful also run as real subprocesses. Two more families: just beyond either
end of every row of the bounds table (docs/bounds.md: vehicle limits, weights, noise, road
width, start coordinates, horizons), and the recorded-road options (speed profile, CSV
conditioning, column mappings).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mpc.params import load_vehicle_limits
from rcvsim.cli import main
from rcvsim.inputs.bounds import scenario_bounds
from rcvsim.inputs.scenario import SCENARIO_DIR

SEED = 20260610
UTURN = (SCENARIO_DIR / "uturn.yaml").read_text()

# Number fields of the u-turn scenario and its sections (dotted --set keys).
NUMBER_KEYS = (
    "speed_mps", "duration_s", "path.spacing_m", "path.uturn.steer_fraction", "path.uturn.lead_in_m",
    "path.uturn.lead_out_m", "path.uturn.transition_m", "road.friction", "road.shoulder_m",
    "mpc.ts_s", "mpc.ax_max_mps2", "mpc.ax_rate_max_mps3", "mpc.steer_max_rad",
    "controllers.dynamic-4ws.steer_rate_max_radps", "noise.rtk_m", "noise.sigma.vx_mps",
    "start.heading_offset_rad", "start.lateral_offset_m", "plant.bicycle.step_s",
    "plant.bicycle.switch_speed_mps", "plant.mujoco.timestep_s", "plant.mujoco.friction",
    "baselines.lookahead_time_s", "road.width_m", "path.start.x_m",
)
INTEGER_KEYS = ("mpc.hp", "mpc.hc", "seed", "controllers.dynamic-4ws.hp")
STRING_KEYS = ("name", "description", "equations", "mpc.solver", "mpc.rear_steer_reference",
               "mpc.reference_differences", "mpc.kinematic_point", "path.uturn.turn", "plant.default")
CHOICE_KEYS = STRING_KEYS[2:]
BOOL_KEYS = ("noise.enabled", "plant.mujoco.visual_road")
LIST_KEYS = ("controllers.dynamic-4ws.q", "controllers.dynamic-4ws.r")
SECTIONS = ("path", "path.uturn", "road", "mpc", "noise", "noise.sigma", "start", "plant", "plant.bicycle",
            "plant.mujoco", "baselines", "controllers.dynamic-4ws", "")

NOT_A_NUMBER = ("abc", "'5'", "[1, 2]", "{a: 1}", "true", "no", ".nan", ".inf", "-.inf", "2001-01-01",
                "1e400", "-1e400", "9" * 400, "0x1G", "1e", "~")
NOT_AN_INTEGER = ("1.5", "abc", "[1]", "{a: 1}", "true", "1e1", ".nan", "~", "-1")
NOT_A_STRING = ("1", "[a]", "{a: b}", "true", "1.5")
NOT_A_BOOL = ("1", "'yes please'", "[true]", "{a: 1}", "2.0")
# Values beyond the budgets (docs/opendrive_roads.md, "Input rules and budgets"): each is refused before any work.
OVER_BUDGET = ("path.spacing_m=1e-9", "duration_s=1e308", "duration_s=1e7", "mpc.ts_s=1e-6",
               "mpc.ts_s=1e-7", "mpc.hp=1000000", "controllers.dynamic-4ws.hp=400000",
               "plant.mujoco.timestep_s=1e-9", "plant.bicycle.step_s=1e-9", "noise.rtk_m=1e308",
               "plant.bicycle.step_s=0.05", "path.uturn.lead_in_m=1e30", "path.uturn.transition_m=1e12",
               "path.uturn.lead_out_m=1e308")


def _set(*pairs: str) -> list[str]:
    return [item for pair in pairs for item in ("--set", pair)]


def _field_cases(rng: np.random.Generator) -> list[list[str]]:
    cases = []
    for key in NUMBER_KEYS:
        for value in rng.choice(NOT_A_NUMBER, size=4, replace=False):
            cases.append(_set(f"{key}={value}"))
    for key in INTEGER_KEYS:
        for value in rng.choice(NOT_AN_INTEGER, size=3, replace=False):
            if key == "seed" or value != "-1":
                cases.append(_set(f"{key}={value}"))
    for key in STRING_KEYS:
        cases.append(_set(f"{key}={rng.choice(NOT_A_STRING)}"))
    for key in CHOICE_KEYS:
        cases.append(_set(f"{key}=bogus_{rng.integers(1000)}"))
    for key in BOOL_KEYS:
        cases.append(_set(f"{key}={rng.choice(NOT_A_BOOL)}"))
    for key in LIST_KEYS:
        for value in ("[]", "[1, 2]", "[1, a, 2, 3, 4, 5]", "5", "{a: 1}", "[1, 1, 1, 1, 1, .nan]"):
            cases.append(_set(f"{key}={value}"))
    for section in SECTIONS:
        key = f"{section}.bogus_{rng.integers(1000)}" if section else f"bogus_{rng.integers(1000)}"
        cases.append(_set(f"{key}=1"))
        if section:
            cases.append(_set(f"{section}={rng.choice(['5', '[1, 2]', 'abc'])}"))
    cases += [_set(pair) for pair in OVER_BUDGET]
    return cases


def _structure_cases(tmp_path: Path, rng: np.random.Generator) -> list[list[str]]:
    texts = [
        "", "~\n", "[1, 2, 3]\n", "just a string\n", "42\n",
        UTURN.replace("path:\n", "path_typo:\n"),
        UTURN.replace("  uturn:", "  segments: [{type: straight, length_m: 10}]\n  uturn:"),
        UTURN.replace("controllers:", "controllers: {}\nold_controllers:"),
        UTURN + "controllers: {unknown-ctrl: {q: [1]}}\n",
        UTURN.replace("speed_mps: 13.89\n", ""),
        UTURN.replace("uturn: {", "segments: [{type: spiral}]\n  x: {"),
        UTURN.replace("  uturn:", "  segments: [{type: arc, radius_m: 1e30, angle_rad: 1}]\n  x_uturn:"),
        UTURN.replace("  uturn:", "  segments: [{type: straight, length_m: 1e30}]\n  x_uturn:"),
        UTURN.replace("  uturn:", "  segments: [{type: arc, radius_m: 1, angle_rad: 1e30}]\n  x_uturn:"),
        UTURN.replace("  uturn:", "  segments: [{type: clothoid, length_m: 100, curvature_end_1pm: 1e30}]\n  x_uturn:"),
        UTURN.replace("  uturn:", "  segments: [{type: arc, radius_m: 10, angle_rad: 0}]\n  x_uturn:"),
        UTURN.replace("  uturn:", "  segments: []\n  x_uturn:"),
        UTURN.replace("surface", "x") + "surface: {type: volcano}\n",
        UTURN + "surface: {type: profile, grade: [[0, 0.1], [0, 0.2]]}\n",
        UTURN + "surface: {type: profile, grade: 5}\n",
    ]
    cases = []
    for i, text in enumerate(texts):
        path = tmp_path / f"structure_{i}.yaml"
        path.write_text(text)
        cases.append(["run", str(path)])
    return cases


def _raw_file_cases(tmp_path: Path, rng: np.random.Generator) -> list[list[str]]:
    blobs: list[bytes] = []
    for _ in range(8):   # binary noise with at least one byte that is never UTF-8
        blob = bytearray(rng.integers(0, 256, size=int(rng.integers(16, 400)), dtype=np.uint8).tobytes())
        blob[int(rng.integers(len(blob)))] = 0xFF
        blobs.append(bytes(blob))
    text = UTURN.encode()
    for _ in range(6):   # the valid scenario with one byte that is not UTF-8 inserted
        at = int(rng.integers(len(text)))
        blobs.append(text[:at] + bytes([int(rng.choice([0xFF, 0xFE, 0xC0, 0x80]))]) + text[at:])
    blobs.append(b"\xef\xbb\xbf" + text.replace(b"speed_mps", b"speed_\xe9mps"))   # Latin-1 e-acute
    bomb = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    bomb += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 10)]
    for field in ("description", "name", "speed_mps", "controllers"):
        blobs.append((UTURN + "\n".join(bomb) + f"\n{field}_x: *a9\n").encode())
    for field in ("speed_mps", "description"):     # an anchor is valid YAML; a node holding itself is not
        blobs.append(UTURN.replace(f"{field}: ", f"{field}: &anchor [*anchor] #", 1).encode())
    blobs.append((UTURN.replace("speed_mps: 13.89", "speed_mps: &s 13.89") + "other: *s\n").encode())
    blobs.append((UTURN + "road: {width_m: 7.0}\n").encode())                    # duplicate section
    blobs.append(UTURN.replace("hp: 24,", "hp: 24, hp: 12,").encode())            # duplicate in flow
    for key in ("speed_mps", "path", "name", "mpc", "controllers"):
        line = next(ln for ln in UTURN.splitlines() if ln.startswith(f"{key}:"))
        blobs.append((UTURN + line + "\n").encode())
    for depth in (65, 200, 1000, 5000):
        opening, closing = ("[" * depth, "]" * depth) if depth % 2 else ("{a: " * depth, "}" * depth)
        blobs.append((UTURN + f"notes_x: {opening}{closing}\n").encode())
        blobs.append(("speed_mps: " + "[" * depth + "]" * depth + "\n").encode())
    for number in ("1e400", "-1e999", "9" * 400, "9" * 5000, ".inf", ".nan"):
        blobs.append(UTURN.replace("speed_mps: 13.89", f"speed_mps: {number}").encode())
        blobs.append(UTURN.replace("lead_in_m: 150.0", f"lead_in_m: {number}").encode())
    for broken in ("speed_mps: [1, 2\n", "\tspeed_mps: 1\n", "a: b: c\n", "- a\nb: 1\n", "a: 'x\n",
                   "a: !!python/object:os.system 1\n", "%YAML 9.9\n---\na: 1\n", "a: 1\n---\nb: 2\n"):
        blobs.append((UTURN + broken).encode())
    blobs.append(b"a" * (2 << 20))                                                 # over 1 MiB
    cases = []
    for i, blob in enumerate(blobs):
        path = tmp_path / f"raw_{i}.yaml"
        path.write_bytes(blob)
        cases.append(["run", str(path)])
    return cases


def _set_text_cases(rng: np.random.Generator) -> list[list[str]]:
    texts = ["speed_mps", "=5", "speed_mps..x=1", ".speed_mps=1", "speed_mps.=1", "speed_mps=[1",
             "speed_mps={a: 1, a: 2}", "speed_mps=&a [*a]", "speed_mps=*a", "speed_mps=[" * 70 + "]" * 70,
             "name.x=1", "mpc.hp.x=1", "speed_mps=1\t: x", "speed_mps=\xff", "speed_mps=a: b: c",
             "speed_mps=!!python/object/apply:os.system [ls]", "speed_mps=" + "9" * 5000,
             "controllers.dynamic-4ws=5", "controllers=[]", "controllers={}", "path.uturn=~",
             "path.csv.file=nope.csv", "path.csv={file: /dev/null}", "path.csv={file: .}",
             "x" * 2000 + "=1", "speed_mps=" + "a" * 5000]
    texts += [f"speed_mps={v}" for v in rng.choice(NOT_A_NUMBER, size=6, replace=False)]
    return [_set(text) for text in texts]


def _csv_cases(tmp_path: Path, rng: np.random.Generator) -> list[list[str]]:
    good = [f"{x:.3f},{0.0:.3f}" for x in np.arange(0.0, 200.0, 1.0)]
    bodies = {
        "empty": "", "no_header": "\n".join(good), "wrong_header": "a,b\n" + "\n".join(good),
        "text": "x,y\n0,0\n1,abc\n", "underscore": "x,y\n0,0\n2_6,1\n", "nan": "x,y\n0,0\nnan,1\n",
        "inf": "x,y\n0,0\n1,inf\n", "huge": "x,y\n0,0\n1e400,1\n", "one_point": "x,y\n0,0\n",
        "same_point": "x,y\n1,1\n1,1\n1,1\n", "far_apart": "x,y\n0,0\n1e7,0\n",
        "very_far": "x,y\n0,0\n1e300,0\n", "missing_cell": "x,y\n0,0\n1\n",
        "lat90": "lat,lon\n90,18\n89.9,18\n", "lat91": "lat,lon\n91,18\n90.5,18\n",
        "lon_bad": "lat,lon\n59,181\n59,182\n", "nul": "x,y\n0,0\n1\x00,0\n",
        "long_cell": "x,y\n0,0\n" + "1" * 100000 + "x,0\n",
    }
    cases = []
    for name, body in bodies.items():
        (tmp_path / f"{name}.csv").write_text(body)
        columns = "latlon" if name.startswith(("lat", "lon")) else "xy"
        cases.append(["run", str(_csv_scenario(tmp_path, f"{name}.csv", columns=columns))])
    (tmp_path / "binary.csv").write_bytes(b"x,y\n0,0\n\xff\xfe,1\n")
    (tmp_path / "dir.csv").mkdir()
    for target in ("binary.csv", "dir.csv", "/dev/null", "absent.csv", "x" * 300 + ".csv"):
        cases.append(["run", str(_csv_scenario(tmp_path, target, columns="xy"))])
    return cases


def _csv_scenario(tmp_path: Path, target: str, *, columns: str) -> Path:
    """The u-turn scenario with its path read from the CSV file `target`."""
    uturn_line = "  uturn: {steer_fraction: 0.45, lead_in_m: 150.0, lead_out_m: 60.0}\n"
    assert uturn_line in UTURN
    scenario = tmp_path / f"csv_{abs(hash(target)) % 10**8}_{columns}.yaml"
    scenario.write_text(UTURN.replace(uturn_line, f"  csv: {{file: '{target}', columns: {columns}}}\n"))
    return scenario


def _flag_cases(tmp_path: Path, rng: np.random.Generator) -> list[list[str]]:
    (tmp_path / "a_dir.yaml").mkdir()
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    return [
        ["run", "uturn", "--bogus"], ["run", "uturn", "--seed", "-1"], ["run", "uturn", "--seed", "abc"],
        ["run", "uturn", "--controller", "bogus"], ["run", "uturn", "--plant", "bogus"],
        ["run", "uturn", "--video-size", "1x1"], ["run", "uturn", "--video-size", "big"],
        ["run", "uturn", "--video-fps", "0"], ["run", "uturn", "--video-fps", "1e1"],
        ["run", "uturn", "--controller", "pure-pursuit", "--set", "baselines.stanley_gain=abc"],
        ["run"], ["run", "no_such_scenario"], ["run", "x" * 300], ["run", "x" * 300 + ".yaml"],
        ["run", str(tmp_path / "absent.yaml")], ["run", str(tmp_path / "a_dir.yaml")], ["run", str(fifo)],
        ["run", "/dev/null"], ["run", "/"], ["run", "a\x00b.yaml"], ["bogus-command"], [],
        ["run", "uturn", "--set"], ["reproduce", "--plant", "bogus"], ["road", "uturn", "--out", "x.txt"],
    ]


def _bound_cases(rng: np.random.Generator) -> list[list[str]]:
    """Just beyond either end of every row of the bounds table (docs/bounds.md), with the
    controller and list-element placeholders filled in."""
    limits = load_vehicle_limits()
    cases = []
    for bound in scenario_bounds(limits).values():
        for field in bound.fields:
            key = field.replace("<c>", "dynamic-4ws").replace("[i]", "")
            if key.endswith((".q", ".r", ".p")) or key.startswith("baselines.") and "steer" not in key:
                continue    # weights: the whole list is replaced below
            above = bound.maximum * (1.5 if bound.maximum > 0 else 0.5) + (1 if bound.integer else 0)
            values = [int(above) if bound.integer else above]
            if math.isfinite(bound.minimum):
                below = bound.minimum - (1 if bound.integer else max(abs(bound.minimum), 1e-3) * 0.5)
                values.append(int(below) if bound.integer else below)
            for value in values:
                if key.endswith(".hc") and value > 0:
                    continue    # hc beyond hp is its own (relative) bound, tested below
                cases.append(_set(f"{key}={value!r}"))
    for weight in ("1e9", "1e-7", "1e300"):
        cases.append(_set(f"controllers.dynamic-4ws.q=[{weight}, 100, 100, 100, 10, 0.1]"))
    cases += [_set("mpc.hc=30"), _set("mpc.failure_streak_max=30"), _set("start.lateral_offset_m=5")]
    return cases


def _recorded_road_cases(tmp_path: Path, rng: np.random.Generator) -> list[list[str]]:
    """Recorded-road options (issue 8): speed profile, CSV conditioning and column mappings."""
    rows = "\n".join(f"{x:.3f},{0.01 * math.sin(x):.3f}" for x in np.arange(0.0, 60.0, 0.2))
    (tmp_path / "track.csv").write_text("x_m,y_m\n" + rows + "\n")
    csv_line = "  uturn: {steer_fraction: 0.45, lead_in_m: 150.0, lead_out_m: 60.0}\n"
    variants = [
        "{file: track.csv, columns: xy, heading_window: 13}",          # window without thesis
        "{file: track.csv, columns: xy, conditioning: thesis, noise_m: 0.02}",
        "{file: track.csv, columns: xy, conditioning: kalman}",
        "{file: track.csv, columns: xy, noise_m: 0}", "{file: track.csv, columns: xy, noise_m: -1}",
        "{file: track.csv, columns: xy, noise_m: 99}", "{file: track.csv, columns: xy, closed: maybe}",
        "{file: track.csv, columns: {x: x_m}}", "{file: track.csv, columns: {x: x_m, lat: y_m}}",
        "{file: track.csv, columns: {x: x_m, y: nope}}", "{file: track.csv, columns: {x: x_m, y: y_m, h: 1}}",
        "{file: track.csv, columns: {x: x_m, y: y_m, heading: y_m, heading_unit: grad}}",
        "{file: track.csv, columns: {x: 5, y: y_m}}", "{file: track.csv, columns: latlon}",
        "{file: track.csv, columns: [x_m, y_m]}",
    ]
    cases = []
    for i, variant in enumerate(variants):
        scenario = tmp_path / f"recorded_{i}.yaml"
        scenario.write_text(UTURN.replace(csv_line, f"  csv: {variant}\n"))
        cases.append(["run", str(scenario)])
    for text in ("speed_profile.kind=fast", "speed_profile.lateral_accel_max_mps2=0",
                 "speed_profile.accel_max_mps2=-1", "speed_profile.decel_max_mps2=1e9",
                 "speed_profile.bogus=1", "speed_profile=5", "speed_profile.accel_max_mps2=abc",
                 "controllers.kinematic-2ws.kinematic_point=nose", "controllers.dynamic-2ws.kinematic_point=cog",
                 "controllers.kinematic-2ws.ax_rate_max_mps3=-1"):
        cases.append(_set(text))
    # --set speed_profile.lateral_accel_max_mps2=3 without kind: limit is a constant profile's option.
    cases.append(_set("speed_profile.lateral_accel_max_mps2=3"))
    return cases


def _campaign_cases(tmp_path: Path, rng: np.random.Generator) -> list[list[str]]:
    """What tools/fuzz_campaign.py found on the CLI after issue 24's first pass: accepted were a
    recording's time column of 1e308 or 1e400 (inf), a heading column of 1e300, one column mapped
    twice, a heading unit without a heading column, an OpenDRIVE record starting at s < 0, and
    sweeps whose every row was the same error row (exit 0): an axis of an unknown key, a base
    `set:` beyond the run budget; `road` told to write a file where a directory is was exit 1."""
    rows = [(0.1 * i, 0.5 * i, 0.0) for i in range(120)]
    cases = []
    for column, value in (("t", "1e308"), ("t", "1e400"), ("t", "-1.0000001e12"), ("h", "1e300"), ("h", "-1e5"),
                          ("h", "1e400")):
        at = int(rng.integers(len(rows)))
        lines = [f"{t:.2f},{x:.2f},{y:.2f},0.0" for t, x, y in rows]
        cells = lines[at].split(",")
        cells[0 if column == "t" else 3] = value
        lines[at] = ",".join(cells)
        name = f"campaign_{column}_{value}.csv"
        (tmp_path / name).write_text("t,x,y,h\n" + "\n".join(lines) + "\n")
        mapping = "{x: x, y: y, time: t}" if column == "t" else "{x: x, y: y, heading: h}"
        cases.append(["run", str(_csv_scenario(tmp_path, name, columns=mapping))])
    track = "".join(f"{t:.2f},{x:.2f},{y:.2f},0\n" for t, x, y in rows)
    (tmp_path / "campaign_track.csv").write_text("t,x,y,h\n" + track)
    for mapping in ("{x: x, y: x}", "{x: X, y: x}", "{x: x, y: y, heading: x}", "{x: x, y: y, time: y}",
                    "{x: x, y: y, heading_unit: deg}", "{x: x, y: y, heading_convention: compass}"):
        cases.append(["run", str(_csv_scenario(tmp_path, "campaign_track.csv", columns=mapping))])
    # OpenDRIVE records that start before their road or lane section (s, sOffset < 0).
    hill = (SCENARIO_DIR / "data" / "opendrive_hill.xodr").read_text()
    uturn_line = "  uturn: {steer_fraction: 0.45, lead_in_m: 150.0, lead_out_m: 60.0}\n"
    for name, old, new in (("elevation", '<elevation s="0.0"', '<elevation s="-1"'),
                           ("width", '<width sOffset="0.0"', '<width sOffset="-5"'),
                           ("superelevation", '<superelevation s="0.0"', '<superelevation s="-1e-3"')):
        (tmp_path / f"campaign_{name}.xodr").write_text(hill.replace(old, new, 1))
        scenario = tmp_path / f"campaign_{name}.yaml"
        scenario.write_text(UTURN.replace(uturn_line, f"  opendrive: {{file: campaign_{name}.xodr, road: 1}}\n"))
        cases.append(["run", str(scenario)])
    # Sweep axes that name no scenario key (a value beyond its field's range is that row's error).
    for axes in ("{bogus.key: [1]}", "{mpc.bogus: [1, 2]}", "{seed: [1], road.bogus: [true]}",
                 "{noise.gnss.bogus: [1]}", "{controller_deadline.bogus_s: [1]}"):
        spec = tmp_path / f"campaign_sweep_{len(cases)}.yaml"
        spec.write_text(f"scenario: uturn\nplant: bicycle\naxes: {axes}\nmetrics: [max_deviation_m]\n")
        cases.append(["sweep", str(spec), "--quiet"])
    # `road` writing its files where a directory is (exit 1, "not written (Is a directory)").
    (tmp_path / "campaign_dir.csv").mkdir()
    (tmp_path / "campaign_dir.obj").mkdir()
    cases += [["road", "uturn", "--centreline", str(tmp_path / "campaign_dir.csv")],
              ["road", "uturn", "--out", str(tmp_path / "campaign_dir.obj")]]
    for base in ("{duration_s: 1e308}", "{duration_s: 1e7}", "{plant.bicycle.step_s: 0.05}"):
        spec = tmp_path / f"campaign_sweep_{len(cases)}.yaml"
        spec.write_text(f"scenario: uturn\nplant: bicycle\nset: {base}\naxes: {{seed: [1, 2]}}\n"
                        f"metrics: [max_deviation_m]\n")
        cases.append(["sweep", str(spec), "--quiet"])
    return cases


def malformed_inputs(tmp_path: Path, *, seed: int) -> list[list[str]]:
    rng = np.random.default_rng(seed)
    cases = (_field_cases(rng) + _structure_cases(tmp_path, rng) + _raw_file_cases(tmp_path, rng)
             + _set_text_cases(rng) + _csv_cases(tmp_path, rng) + _flag_cases(tmp_path, rng)
             + _bound_cases(rng) + _recorded_road_cases(tmp_path, rng) + _campaign_cases(tmp_path, rng))
    return cases


def _with_run_flags(argv: list[str], out: Path) -> list[str]:
    if argv[:1] == ["sweep"]:
        return [*argv, "--out", str(out)]
    if argv[:1] != ["run"] or len(argv) < 2:
        return argv
    return argv[:2] + ["--plant", "bicycle", "--quiet", "--set", "duration_s=0.3", "--out", str(out)] + argv[2:] \
        if not any(a.startswith("duration_s=") for a in argv) else \
        argv[:2] + ["--plant", "bicycle", "--quiet", "--out", str(out)] + argv[2:]


def _check(code: int, err: str, out: Path, argv: list[str]) -> None:
    label = json.dumps(argv)[:300]
    assert code == 2, f"{label}: exit {code}, stderr {err[-600:]!r}"
    assert err.count("\n") == 1 and err.endswith("\n") and err.startswith("error: "), f"{label}: {err[-600:]!r}"
    assert len(err) <= 310, f"{label}: {len(err)} characters"
    assert "Traceback" not in err, label
    assert not out.exists(), f"{label}: {out} was created"


def _run_fuzz(tmp_path: Path, capsys, *, seed: int, minimum: int) -> None:
    cases = malformed_inputs(tmp_path, seed=seed)
    assert len(cases) >= minimum
    cwd = os.getcwd()
    os.chdir(tmp_path)   # relative outputs (e.g. `road --out x.txt`) stay in tmp_path
    try:
        for i, argv in enumerate(cases):
            out = tmp_path / f"out_{i}"
            code = main(_with_run_flags(argv, out))
            captured = capsys.readouterr()
            _check(code, captured.err, out, argv)
    finally:
        os.chdir(cwd)
    assert not list(Path(tmp_path).rglob("runs")), "a default run directory was created"


def test_fuzzed_malformed_inputs_are_one_line_exit_2(tmp_path, capsys):
    _run_fuzz(tmp_path, capsys, seed=SEED, minimum=400)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_fuzzed_malformed_inputs_more_seeds(tmp_path, capsys, seed):
    _run_fuzz(tmp_path, capsys, seed=seed, minimum=300)


@pytest.mark.parametrize("case", [
    "binary", "bomb", "deep", "over_budget",
    pytest.param("bad_flag", marks=pytest.mark.slow), pytest.param("non_utf8_set", marks=pytest.mark.slow)])
def test_fuzz_cases_as_real_subprocesses(tmp_path, case):
    """A few cases through `python -m rcvsim`: the process's stderr is the one line."""
    scenario = tmp_path / "s.yaml"
    args = ["run", str(scenario)]
    if case == "binary":
        scenario.write_bytes(bytes(range(256)) * 4)
    elif case == "bomb":
        lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
        lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 10)]
        scenario.write_text("\n".join(lines) + "\ndescription: *a9\n")
    elif case == "deep":
        scenario.write_text("name: " + "[" * 3000 + "]" * 3000 + "\n")
    elif case == "over_budget":
        args = ["run", "uturn", "--set", "duration_s=1e308"]
    elif case == "bad_flag":
        args = ["run", "uturn", "--no-such-flag"]
    else:
        args = ["run", "uturn", "--set", "speed_mps=\udcff"]
    out = tmp_path / "out"
    argv = _with_run_flags(args, out)
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "rcvsim", *argv], cwd=Path(__file__).resolve().parent.parent,
                          env=env, capture_output=True, timeout=120)
    _check(proc.returncode, proc.stderr.decode(errors="replace"), out, argv)
