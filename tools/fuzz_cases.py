"""The cases of tools/fuzz_campaign.py: seeded families of malformed inputs, one per surface.

A Case is the argv after `python -m rcvsim` (or after `python` when `python` is set), the files
its directory holds before it runs ({dir}: that directory, {out}: DIR/out, the only place it may
write) and what it must give: "reject" (exit 2, one line) or "any" (a valid run or a clean
refusal: the input is odd but may be valid). Every number, name and choice comes from one seed.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
UTURN = (REPO / "scenarios" / "uturn.yaml").read_text()
HILL_XODR = (REPO / "scenarios" / "data" / "opendrive_hill.xodr").read_text()
MARKER = "ZQXMARKER"  # written in files' bodies: it must never come back in a message
PLUGIN_EXIT = 37  # the exit code plug-ins ask for: it must never be the CLI's
RUN = ("--plant", "bicycle", "--quiet", "--out", "{out}", "--set", "duration_s=0.3")
UTURN_LINE = "  uturn: {steer_fraction: 0.45, lead_in_m: 150.0, lead_out_m: 60.0}\n"


@dataclasses.dataclass(frozen=True)
class Case:
    surface: str
    label: str
    argv: tuple[str, ...]
    files: tuple[tuple[str, Any], ...] = ()
    expect: str = "reject"
    python: bool = False
    timeout_s: float = 0.0
    user: str = ""  # run as this user (the read-only cases: root writes through any mode)


def _run(surface: str, label: str, *extra: str, files=(), expect="reject", scenario="uturn", timeout_s=0.0) -> Case:
    return Case(surface, label, ("run", scenario, *RUN, *extra), tuple(files), expect, timeout_s=timeout_s)


def _sets(surface: str, pairs, *, expect="reject") -> list[Case]:
    return [_run(surface, f"--set {p}", "--set", p, expect=expect) for p in pairs]


# ---- scenario YAML fields (--set), the new sections included --------------------------------------

BAD_NUMBERS = (".nan", ".inf", "-.inf", "1e308", "-1e308", "abc", "[1]", "{a: 1}", "true", "~", "1e400")
NUMBER_KEYS = (
    "speed_mps",
    "duration_s",
    "path.spacing_m",
    "road.width_m",
    "road.shoulder_m",
    "road.friction",
    "mpc.ts_s",
    "mpc.ax_max_mps2",
    "mpc.ax_rate_max_mps3",
    "mpc.steer_max_rad",
    "mpc.osqp_eps",
    "mpc.command_filter_hz",
    "mpc.stop_hold_speed_mps",
    "mpc.safety_cutoff_m",
    "mpc.steer_offset_time_constant_s",
    "start.heading_offset_rad",
    "start.lateral_offset_m",
    "noise.rtk_m",
    "noise.sigma.x_m",
    "baselines.lookahead_time_s",
    "baselines.lookahead_min_m",
    "baselines.stanley_gain",
    "baselines.stanley_softening_mps",
    "baselines.speed_gain_1ps",
    "baselines.steer_rate_max_radps",
    "controller_deadline.budget_periods",
    "controller_deadline.hard_limit_s",
    "speed_profile.lateral_accel_max_mps2",
    "speed_profile.accel_max_mps2",
    "speed_profile.decel_max_mps2",
    "plant.bicycle.step_s",
    "plant.mujoco.timestep_s",
    "controllers.dynamic-4ws.steer_rate_max_radps",
    "controllers.dynamic-4ws.rear_counter_phase_fade_mps",
    "controllers.dynamic-4ws.ts_s",
)
INTEGER_KEYS = ("mpc.hp", "mpc.hc", "mpc.failure_streak_max", "seed", "controllers.dynamic-4ws.hp")
BAD_INTEGERS = ("1.5", "-1", "0", "10**9", "99999999999999999999999", ".nan", "abc", "[1]", "true")
CHOICE_KEYS = (
    "estimator",
    "mpc.solver",
    "mpc.reference_step",
    "mpc.kinematic_point",
    "mpc.actuator_model",
    "mpc.delay_compensation",
    "speed_profile.kind",
    "noise.imu.model",
    "plant.default",
    "controllers.dynamic-4ws.schedule",
    "mpc.model",
    "equations",
)
BOOL_KEYS = (
    "noise.enabled",
    "controller_deadline.enabled",
    "mpc.osqp_polish",
    "noise.gnss.heading",
    "noise.gnss.velocity",
    "plant.mujoco.visual_road",
    "mpc.steer_rate_by_speed",
)


def scenario_cases(rng: np.random.Generator) -> list[Case]:
    cases = []
    for key in NUMBER_KEYS:
        for value in rng.choice(BAD_NUMBERS, size=6, replace=False):
            cases += _sets("scenario", [f"{key}={value}"])
    for key in INTEGER_KEYS:
        for value in rng.choice(BAD_INTEGERS, size=4, replace=False):
            # numpy seeds from any integer >= 0: a huge seed is a seed
            expect = "any" if (key == "seed" and value in ("0", "10**9", "99999999999999999999999")) else "reject"
            cases += _sets("scenario", [f"{key}={value}"], expect=expect)
    for key in CHOICE_KEYS:
        for value in ("bogus", "1", "[a]", "''", "\u00e9\u00e9"):
            cases += _sets("scenario", [f"{key}={value}"])
    for key in BOOL_KEYS:
        for value in ("2", "'yes please'", "[true]", ".nan"):
            cases += _sets("scenario", [f"{key}={value}"])
    cases += _sets(
        "scenario",
        [
            "controllers=null",
            "controllers={}",
            "controller_deadline=5",
            "controller_deadline.bogus=1",
            "controller_deadline.hard_limit_s=0.001",
            "controller_deadline.budget_periods=0",
            "controller_deadline.budget_periods=1001",
            "controller_deadline.hard_limit_s=3601",
            "mpc.hc=25",
            "mpc.failure_streak_max=25",
            "path.segments=[]",
            "path.segments=[{type: arc}]",
            "path.segments=[{type: straight, length_m: .nan}]",
            "surface={type: inclined_plane, grade: 5}",
            "surface={type: profile, grade: [[0, .nan]]}",
            "surface={type: profile, bank: [[0, 9]]}",
            "surface={type: opendrive}",
            "road.friction=0",
            "speed_mps=0",
            "duration_s=0",
            "path.start={x_m: 1e7}",
            "path.start.heading_rad=1e9",
            "start.heading_offset_rad=4",
            "baselines.lookahead_time_s=1e30",
            "mpc.osqp_eps=0",
            "mpc.osqp_eps=1e9",
            "mpc.command_filter_hz=-1",
            "mpc.command_filter_hz=1e12",
            "mpc.stop_hold_speed_mps=1e9",
            "mpc.safety_cutoff_m=-1",
            "mpc.steer_offset_time_constant_s=-1",
            "mpc.steer_offset_time_constant_s=1e300",
            "plant.mujoco.friction=-1",
            "plant.mujoco.friction=1e300",
            "controllers.dynamic-4ws.rear_counter_phase_fade_mps=-1",
            "controllers.dynamic-4ws.schedule=[{speed_mps: .nan}]",
            "controllers.dynamic-4ws.schedule=5",
            "controllers.dynamic-4ws.q=[1, 1, 1]",
            "controllers.dynamic-4ws.p=[.inf, 1, 1, 1, 1, 1]",
            "mpc.model={file: /etc/passwd}",
            "mpc.model=/etc/passwd",
            "mpc.model=/dev/zero",
        ],
    )
    return cases


# ---- estimator and noise options ------------------------------------------------------------------


def estimator_cases(rng: np.random.Generator) -> list[Case]:
    ekf = ("--set", "estimator=ekf", "--set", "noise.enabled=true")
    pairs = []
    for key in ("rate_hz", "latency_s", "position_sigma_m", "rtk_m", "heading_sigma_rad", "velocity_sigma_mps"):
        for value in rng.choice(("-1", ".nan", ".inf", "1e9", "abc", "[1]", "0"), size=4, replace=False):
            if key == "rate_hz" or value != "0":
                pairs.append(f"noise.gnss.{key}={value}")
    for key in (
        "yaw_rate_sigma_radps",
        "accel_sigma_mps2",
        "yaw_rate_bias_sigma_radps",
        "accel_bias_sigma_mps2",
        "yaw_rate_bias_walk_radps_per_sqrt_s",
        "accel_bias_walk_mps2_per_sqrt_s",
    ):
        for value in ("-1", ".nan", "1e9", "abc"):
            pairs.append(f"noise.imu.{key}={value}")
    pairs += [f"noise.wheels.speed_sigma_mps={v}" for v in ("-1", ".nan", "1e9", "abc")]
    pairs += [
        "noise.gnss.outage={start_s: 0, duration_s: 0.2}",
        "noise.gnss.outage={start_s: 0, duration_s: 1e9}",
        "noise.gnss.outage={start_s: -1, duration_s: 1}",
        "noise.gnss.outage={start_s: .nan, duration_s: 1}",
        "noise.gnss.outage={start_s: 0.1, duration_s: -1}",
        "noise.gnss.outage={start_s: 0.1, duration_s: .inf}",
        "noise.gnss.outage=[{start_s: 0.1}]",
        "noise.gnss.outage=5",
        "noise.gnss.outage=[5]",
        "noise.gnss.outage={start_s: 0.1, duration_s: 1, x: 1}",
        "noise.gnss.outage=[" + ", ".join(f"{{start_s: {i}, duration_s: 0.5}}" for i in range(1, 2000)) + "]",
        "noise.imu=bogus",
        "noise.imu=5",
        "noise.imu={model: real, lever_arm_m: [1]}",
        "noise.imu={model: real, lever_arm_m: [.nan, 0]}",
        "noise.imu={model: real, lever_arm_m: [1e9, 0]}",
        "noise.imu={model: real, lever_arm_m: abc}",
        "noise.imu={lever_arm_m: [0.1, 0]}",
        "noise.gnss=5",
        "noise.gnss.bogus=1",
        "noise.wheels=[1]",
        "noise.gnss.rate_hz=1e-9",
        "noise.gnss.latency_s=10",
        "noise.gnss.rate_hz=0.001",
    ]
    cases = [_run("estimator", f"ekf --set {p}", *ekf, "--set", p) for p in pairs]
    cases += [_run("estimator", f"estimator={v}", "--set", f"estimator={v}") for v in ("EKF", "ukf", "[ekf]", "5")]
    cases.append(_run("estimator", "ekf without noise", "--set", "estimator=ekf", expect="any"))
    return cases


# ---- CLI flags ------------------------------------------------------------------------------------


def flag_cases(rng: np.random.Generator) -> list[Case]:
    c = []
    base = ("run", "uturn", "--plant", "bicycle", "--quiet", "--set", "duration_s=0.3")
    for flags in (
        ["--seed", "-1"],
        ["--seed", "1.5"],
        ["--seed", "abc"],
        ["--seed", ""],
        ["--seed", "1e3"],
        ["--seed", "nan"],
        ["--controller", ""],
        ["--controller", "bogus"],
        ["--controller", ":"],
        ["--controller", "a:b:c"],
        ["--controller", "os:system"],
        ["--controller", "math:pi"],
        ["--controller", "json:loads"],
        ["--controller", "rcvsim:run"],
        ["--plant", "x"],
        ["--video-size", "0x0"],
        ["--video-size", "100000x100000"],
        ["--video-size", "-5x10"],
        ["--video-size", "nanxnan"],
        ["--video-fps", "-1"],
        ["--video-fps", "nan"],
        ["--video-fps", "1e9"],
        ["--video-fps", "inf"],
        ["--set", "=1"],
        ["--set", "a"],
        ["--set", "speed_mps"],
        ["--set", "speed_mps=" + "9" * 5000],
        ["--rerun-connect", "not a url"],
        ["--video-size", "640x"],
        ["--video-fps", "0.0001"],
    ):
        c.append(Case("flags", " ".join(flags)[:80], (*base, "--out", "{out}", *flags)))
    for out in (
        "{dir}/file.txt",
        "{dir}/loop",
        "{dir}/\u00e9\u00e8 dir/x",
        "{dir}/" + "x" * 300,
        "{dir}/file.txt/sub",
        "/proc/self/x",
        "/dev/null",
        "{dir}/nonempty",
    ):
        files = (
            ("file.txt", "x"),
            ("loop", ("symlink", "loop")),
            ("ro", ("dir",)),
            ("ro", ("chmod", 0o500)),
            ("nonempty/a", "x"),
        )
        expect = "any" if "\u00e9" in out else "reject"
        c.append(Case("flags", f"--out {out[-40:]}", (*base, "--out", out), files, expect))
    c.append(
        Case(
            "flags",
            "no --out writes runs/",
            ("run", "uturn", "--plant", "bicycle", "--quiet", "--set", "duration_s=0.3", "--seed", "-5"),
        )
    )
    for argv in (
        ["sweep"],
        ["sweep", "s.yaml"],
        ["sweep", "s.yaml", "--out", "{out}", "--workers", "0"],
        ["sweep", "s.yaml", "--out", "{out}", "--workers", "-3"],
        ["sweep", "s.yaml", "--out", "{out}", "--workers", "abc"],
        ["sweep", "s.yaml", "--out", "{out}", "--workers", "100000"],
        ["sweep", "s.yaml", "--out", "{out}", "--engine", "dask"],
        ["sweep", "s.yaml", "--out", "{out}", "--address", "ray://nowhere:1"],
        ["reproduce", "--workers", "0", "--out", "{out}"],
        ["reproduce", "--workers", "-1", "--out", "{out}"],
        ["road", "uturn", "--out", "{out}/x.bogus"],
        ["road", "uturn", "--out", "{out}"],
        ["road", "uturn", "--centreline", "{dir}"],
        ["road", "uturn", "--centreline", "{dir}/loop"],
        ["road", "uturn", "--out", "{out}/x.obj", "--set", "road.width_m=1e9"],
        ["gap", "uturn", "--controller", "pure-pursuit", "--out", "{out}"],
        ["identify", "--out", "{out}"],
        ["identify", "{dir}/nothing", "--out", "{out}"],
        ["identify", "{dir}/bad.csv", "--out", "{out}"],
        ["identify", "{dir}", "--out", "{out}"],
        ["identify", "--plant", "bicycle", "--manoeuvres", "{dir}/bad.yaml", "--out", "{out}"],
        ["identify", "--plant", "bicycle", "--manoeuvres", "{dir}/loop", "--out", "{out}"],
        ["identify", "{dir}/bad.csv", "--check", "{dir}/loop", "--out", "{out}"],
        ["bench", "--plant", "x"],
        ["list", "extra"],
        ["run", "--help-me"],
    ):
        files = (
            ("s.yaml", _sweep_spec()),
            ("loop", ("symlink", "loop")),
            ("bad.csv", f"t,x\n1,{MARKER}\n"),
            ("bad.yaml", f"manoeuvres: 5\n# {MARKER}\n"),
        )
        c.append(Case("flags", " ".join(argv)[:80], tuple(argv), files))
    return c


# ---- file-system tricks ---------------------------------------------------------------------------


def filesystem_cases(rng: np.random.Generator) -> list[Case]:
    secret = f"root:x:0:0:{MARKER}:/root:/bin/bash\n"
    files = [
        ("loop.yaml", ("symlink", "loop.yaml")),
        ("a.yaml", ("symlink", "b.yaml")),
        ("b.yaml", ("symlink", "a.yaml")),
        ("dir.yaml", ("dir",)),
        ("fifo.yaml", ("fifo",)),
        ("secret.yaml", secret),
        ("dangling.yaml", ("symlink", "nope")),
        ("noread.yaml", UTURN),
        ("noread.yaml", ("chmod", 0)),
        ("\u00e9\u00e8.yaml", UTURN),
        ("sp ace.yaml", UTURN),
        ("nl\nname.yaml", UTURN),
    ]
    c = []
    for target in (
        "loop.yaml",
        "a.yaml",
        "dir.yaml",
        "fifo.yaml",
        "secret.yaml",
        "dangling.yaml",
        "/dev/zero",
        "/dev/urandom",
        "/proc/self/environ",
        "/etc/shadow",
        "/etc/passwd",
        "/proc/self/mem",
        "/",
        "x" * 5000 + ".yaml",
        "{dir}",
        "\udcff.yaml",
    ):
        expect = "reject"
        c.append(
            Case("files", f"scenario {target[:40]!r}", ("run", target, *RUN), tuple(files), expect, timeout_s=30.0)
        )
    for target in ("\u00e9\u00e8.yaml", "sp ace.yaml", "nl\nname.yaml"):
        c.append(Case("files", f"scenario {target!r}", ("run", target, *RUN), tuple(files), "any"))
    # A data file a scenario reads, through each trick: CSV, OpenDRIVE and model files.
    for kind, section in (("csv", "csv: {file: '%s', columns: xy}"), ("xodr", "opendrive: {file: '%s', road: 1}")):
        for target in (
            "loop.x",
            "dir.x",
            "fifo.x",
            "/dev/zero",
            "/dev/urandom",
            "/proc/self/environ",
            "/etc/shadow",
            "secret.x",
            "dangling.x",
            "noread.x",
            "/",
            "a\u00e9.x",
            "x" * 300,
        ):
            scen = UTURN.replace(UTURN_LINE, "  " + section % target + "\n")
            fs = [
                ("s.yaml", scen),
                ("loop.x", ("symlink", "loop.x")),
                ("dir.x", ("dir",)),
                ("fifo.x", ("fifo",)),
                ("secret.x", secret + f"{MARKER},{MARKER}\n" * 3),
                ("dangling.x", ("symlink", "nope")),
                ("noread.x", "x,y\n0,0\n"),
                ("noread.x", ("chmod", 0)),
                ("a\u00e9.x", secret),
            ]
            c.append(Case("files", f"{kind} file {target[:40]!r}", ("run", "s.yaml", *RUN), tuple(fs), timeout_s=30.0))
    # --out through tricks.
    for out, fs in (
        # (--out through a link to a folder is where the user points it; a read-only folder is
        # writable to root: "other user" below)
        ("loop", [("loop", ("symlink", "loop"))]),
        ("fifo", [("fifo", ("fifo",))]),
    ):
        c.append(
            Case(
                "files",
                f"--out {out}",
                (
                    "run",
                    "uturn",
                    "--plant",
                    "bicycle",
                    "--quiet",
                    "--set",
                    "duration_s=0.3",
                    "--out",
                    f"{{dir}}/{out}/run",
                ),
                tuple(fs),
            )
        )
    # As a user other than the install's owner (root writes through any mode bits): a read-only
    # install, a read-only --out parent, an unreadable scenario and data file.
    for label, argv, fs, expect in (
        ("other user, read-only install", ("run", "uturn", *RUN), (), "any"),
        (
            "other user, read-only --out",
            ("run", "uturn", "--plant", "bicycle", "--quiet", "--set", "duration_s=0.3", "--out", "{dir}/ro/run"),
            (("ro", ("dir",)), ("ro", ("chmod", 0o555))),
            "reject",
        ),
        (
            "other user, unreadable scenario",
            ("run", "s.yaml", *RUN),
            (("s.yaml", UTURN), ("s.yaml", ("chmod", 0))),
            "reject",
        ),
        (
            "other user, unreadable csv",
            ("run", "s.yaml", *RUN),
            (("s.yaml", _csv_scenario("t.csv", "xy")), ("t.csv", "x,y\n0,0\n"), ("t.csv", ("chmod", 0))),
            "reject",
        ),
        (
            "other user, sweep",
            ("sweep", "spec.yaml", "--out", "{out}", "--workers", "1", "--quiet"),
            (("spec.yaml", _sweep_spec()),),
            "any",
        ),
    ):
        c.append(Case("files", label, argv, fs, expect, user="65534", timeout_s=120.0))
    return c


# ---- CSV recordings and column mappings -----------------------------------------------------------


def _csv_scenario(target: str, columns: str, extra: str = "") -> str:
    return UTURN.replace(UTURN_LINE, f"  csv: {{file: '{target}', columns: {columns}{extra}}}\n")


def csv_cases(rng: np.random.Generator) -> list[Case]:
    xs = np.arange(0.0, 60.0, 0.5)
    good = "".join(f"{t:.2f},{x:.3f},{0.01 * np.sin(x):.4f}\n" for t, x in zip(xs / 10.0, xs))
    order = rng.permutation(len(xs))
    shuffled = "".join(f"{xs[i] / 10:.2f},{xs[i]:.3f},{0.0:.4f}\n" for i in order)
    bodies = {
        "shuffled_time": "t,x,y\n" + shuffled,
        "repeated_time": "t,x,y\n" + good.replace("0.10,", "0.00,"),
        "nan_time": "t,x,y\n" + good.replace("0.20,", "nan,"),
        "inf_time": "t,x,y\n" + good.replace("0.20,", "inf,"),
        "huge_time": "t,x,y\n" + good.replace("0.20,", "1e308,"),
        "text_time": "t,x,y\n" + good.replace("0.20,", "abc,"),
        "neg_time": "t,x,y\n" + good.replace("0.20,", "-5,"),
        "marker_body": "t,x,y\n" + good + f"1,2,3,{MARKER}\n",
        "marker_header": f"{MARKER}:{MARKER}\n" + good,
        "two_points_30m": "t,x,y\n0,0,0\n1,30,0\n",
        "crlf": "t,x,y\r\n" + good.replace("\n", "\r\n"),
        "semicolon": "t;x;y\n" + good.replace(",", ";"),
        "bom": "\ufefft,x,y\n" + good,
        "quoted": '"t","x","y"\n' + good,
        "extra_cols": "t,x,y,z\n" + good,
        "blank_lines": "t,x,y\n" + good.replace("\n", "\n\n"),
        "dup_header": "t,x,x\n" + good,
        "many_cols": ",".join(f"c{i}" for i in range(5000)) + "\n1\n",
        "one_col": "x\n1\n2\n",
        "long_header": "x" * 100000 + "\n1\n",
        "nul_header": "t,x\x00,y\n" + good,
        "tabs": "t\tx\ty\n" + good,
        "huge_coord": "t,x,y\n" + good.replace("1.000,", "1e300,"),
        "neg_zero": "t,x,y\n" + good.replace("0.000", "-0.0"),
        "latlon_header_xy": "t,lat,lon\n" + good,
        "heading_nan": "t,x,y,h\n" + good.replace("\n", ",nan\n"),
        "heading_huge": "t,x,y,h\n" + good.replace("\n", ",1e300\n"),
        "zigzag": "t,x,y\n" + "".join(f"{i},{(i % 2) * 5},{i}\n" for i in range(100)),
    }
    mappings = {
        "xy": "xy",
        "txy": "{x: x, y: y, time: t}",
        "heading": "{x: x, y: y, heading: h}",
        "latlon": "{lat: lat, lon: lon}",
        "latlon_time": "{lat: lat, lon: lon, time: t}",
        "heading_deg": "{x: x, y: y, heading: h, heading_unit: deg}",
    }
    c = []
    for name, body in bodies.items():
        for mapping in ("txy", "xy", "heading") if name.startswith(("heading", "nan", "shuf")) else ("txy",):
            expect = (
                "any"
                if name in ("crlf", "bom", "quoted", "extra_cols", "two_points_30m", "neg_zero", "blank_lines")
                else "reject"
            )
            if name in ("shuffled_time", "repeated_time", "neg_time", "marker_body", "zigzag"):
                expect = "any"  # a time column orders the fixes and drops repeats (docs/recorded_roads.md)
            if name.startswith("heading") and mapping != "heading":
                expect = "any"
            if (
                name in ("nan_time", "inf_time", "huge_time", "neg_time", "text_time", "repeated_time")
                and mapping == "xy"
            ):
                expect = "any"
            files = (("t.csv", body), ("s.yaml", _csv_scenario("t.csv", mappings[mapping])))
            c.append(Case("csv", f"{name} {mapping}", ("run", "s.yaml", *RUN), files, expect))
    bad_maps = (
        "{x: x}",
        "{y: y}",
        "{x: x, y: x}",
        "{x: 1, y: 2}",
        "{x: x, y: y, time: nope}",
        "{x: x, y: y, z: nope}",
        "{x: x, y: y, heading: h, heading_unit: grad}",
        "{x: x, y: y, heading: h, heading_convention: south}",
        "{x: x, y: y, heading_unit: deg}",
        "{x: x, y: y, time: t, time: t}",
        "{x: '', y: y}",
        "{x: [x], y: y}",
        "{x: x, y: y, lat: lat}",
        "{lat: lat}",
        "{x: x, y: y, bogus: 1}",
        "5",
        "[x, y]",
        "xyz",
        "{x: x, y: y, time: x}",
        "{x: " + "a" * 5000 + ", y: y}",
        f"{{x: {MARKER}, y: y}}",
    )
    for mapping in bad_maps:
        files = (("t.csv", "t,x,y,h\n" + good.replace("\n", ",0\n")), ("s.yaml", _csv_scenario("t.csv", mapping)))
        c.append(Case("csv", f"columns {mapping[:50]}", ("run", "s.yaml", *RUN), files))
    for extra in (
        ", conditioning: thesis, heading_window: 0",
        ", conditioning: thesis, heading_window: 1e9",
        ", conditioning: thesis, heading_window: 2",
        ", noise_m: .nan",
        ", noise_m: 1e300",
        ", closed: 5",
        ", conditioning: thesis, heading_window: .nan",
        ", bogus: 1",
    ):
        files = (("t.csv", "t,x,y\n" + good), ("s.yaml", _csv_scenario("t.csv", "txy", extra)))
        c.append(Case("csv", f"options {extra}", ("run", "s.yaml", *RUN), files))
    lat = "".join(f"{59 + i * 1e-5:.7f},{18:.7f}\n" for i in range(200))
    for name, body in (
        ("lat91", "lat,lon\n91,18\n91.1,18\n"),
        ("lon_nan", "lat,lon\n59,nan\n59,18\n"),
        ("lat_text", "lat,lon\n59,abc\n"),
        ("lat_pole", "lat,lon\n" + lat.replace("59.", "89.9")),
        ("lon_wrap", "lat,lon\n59,179.9999\n59,-179.9999\n59,-179.9998\n"),
        ("lat_huge", "lat,lon\n1e300,18\n"),
        ("lat_ok_marker", "lat,lon\n" + lat + f"59,{MARKER}\n"),
    ):
        files = (("t.csv", body), ("s.yaml", _csv_scenario("t.csv", "latlon")))
        expect = "any" if name in ("lat_pole", "lon_wrap") else "reject"
        c.append(Case("csv", f"latlon {name}", ("run", "s.yaml", *RUN), files, expect))
    return c


# ---- OpenDRIVE ------------------------------------------------------------------------------------


def _xodr_case(label: str, text: str | bytes, *, expect="reject", road="1", lane="") -> Case:
    lane_part = f", lane: {lane}" if lane else ""
    scen = UTURN.replace(UTURN_LINE, f"  opendrive: {{file: road.xodr, road: {road}{lane_part}}}\n")
    return Case(
        "opendrive",
        label,
        ("run", "s.yaml", *RUN),
        (("road.xodr", text), ("s.yaml", scen), ("secret.txt", f"{MARKER}\n")),
        expect,
        timeout_s=60.0,
    )


def opendrive_cases(rng: np.random.Generator) -> list[Case]:
    c = []
    first_geometry = '<geometry s="0.0" x="0.0" y="0.0" hdg="0.0" length="150.0"><line/></geometry>'
    assert first_geometry in HILL_XODR
    for attr in ("s", "x", "y", "hdg", "length"):
        for value in ("nan", "inf", "-inf", "1e300", "-1e300", "abc", "", "0x10", "1e9", "1_0", " 1", "-150"):
            text = HILL_XODR.replace(
                first_geometry,
                first_geometry.replace(f' {attr}="{"150.0" if attr == "length" else "0.0"}"', f' {attr}="{value}"'),
                1,
            )
            ok_values = ("1_0", " 1") if attr in ("x", "y", "hdg") else ()
            c.append(_xodr_case(f"geometry {attr}={value!r}", text, expect="any" if value in ok_values else "reject"))
    shapes = [
        '<arc curvature="nan"/>',
        '<arc curvature="1e300"/>',
        '<arc curvature="11"/>',
        "<arc/>",
        '<spiral curvStart="0" curvEnd="1e300"/>',
        '<spiral curvStart="nan" curvEnd="0"/>',
        "<spiral/>",
        '<poly3 a="0" b="0" c="0" d="1e300"/>',
        '<poly3 a="0" b="0" c="0" d="nan"/>',
        '<poly3 a="0"/>',
        '<paramPoly3 aU="0" bU="0" cU="0" dU="0" aV="0" bV="0" cV="0" dV="0"/>',
        '<paramPoly3 aU="0" bU="1" cU="0" dU="0" aV="0" bV="0" cV="0" dV="0" pRange="bogus"/>',
        '<paramPoly3 aU="0" bU="1e300" cU="0" dU="0" aV="0" bV="0" cV="0" dV="0"/>',
        '<paramPoly3 aU="0" bU="1" cU="0" dU="0" aV="0" bV="0" cV="0" dV="nan" pRange="normalized"/>',
        "<bogus/>",
        "",
        "<line/><line/>",
        "<line>text</line>",
    ]
    for shape in shapes:
        c.append(_xodr_case(f"shape {shape}", HILL_XODR.replace("<line/>", shape, 1)))
    width = '<width sOffset="0.0" a="3.5" b="0.0" c="0.0" d="0.0"/>'
    for value in (
        'a="1e6"',
        'a="nan"',
        'a="-3"',
        'b="1e300"',
        'd="1e-300"',
        'sOffset="-5"',
        'sOffset="nan"',
        'a="abc"',
    ):
        key = value.split("=")[0]
        new = width.replace(f'{key}="{"0.0" if key != "a" else "3.5"}"', value, 1)
        c.append(
            _xodr_case(
                f"width {value}", HILL_XODR.replace(width, new), expect="any" if value == 'd="1e-300"' else "reject"
            )
        )
    elevation = '<elevation s="0.0" a="0.0" b="0.0" c="0.0" d="0.0"/>'
    for value in ('a="1e300"', 'b="100"', 'b="nan"', 'c="1e9"', 's="nan"', 's="-1"', 's="1e9"', 'a="abc"'):
        key = value.split("=")[0]
        c.append(
            _xodr_case(
                f"elevation {value}", HILL_XODR.replace(elevation, elevation.replace(f'{key}="0.0"', value, 1), 1)
            )
        )
    superelevation = '<superelevation s="0.0" a="0.0" b="0.0" c="0.0" d="0.0"/>'
    for value in ('a="1.5"', 'a="1e300"', 'a="nan"', 'b="inf"', 's="abc"'):
        key = value.split("=")[0]
        c.append(
            _xodr_case(
                f"superelevation {value}",
                HILL_XODR.replace(superelevation, superelevation.replace(f'{key}="0.0"', value, 1), 1),
            )
        )
    for extra in (
        '<laneOffset s="0" a="1e6" b="0" c="0" d="0"/>',
        '<laneOffset s="0" a="nan" b="0" c="0" d="0"/>',
        '<laneOffset s="0"/>',
    ):
        c.append(_xodr_case(f"laneOffset {extra[:50]}", HILL_XODR.replace("<lanes>", "<lanes>" + extra, 1)))
    structure = {
        "empty": "",
        "not_xml": "hello",
        "binary": bytes(range(256)),
        "truncated": HILL_XODR[: len(HILL_XODR) // 2],
        "no_road": HILL_XODR.split("<road")[0] + "</OpenDRIVE>",
        "no_planview": HILL_XODR.replace("<planView>", "<x>").replace("</planView>", "</x>"),
        "empty_planview": HILL_XODR.split("<planView>")[0]
        + "<planView></planView>"
        + HILL_XODR.split("</planView>")[1],
        "no_lanes": HILL_XODR.replace("<lanes>", "<x>").replace("</lanes>", "</x>"),
        "no_right_lanes": HILL_XODR.replace("<right>", "<x>").replace("</right>", "</x>"),
        "wrong_root": HILL_XODR.replace("OpenDRIVE>", "Closed>"),
        "entity_bomb": '<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol">'
        + "".join(f'<!ENTITY lol{i} "{("&lol" + (str(i - 1) if i > 1 else "") + ";") * 10}">' for i in range(1, 10))
        + ']>\n<OpenDRIVE><header name="&lol9;"/></OpenDRIVE>',
        "external_entity": '<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY x SYSTEM "file://{dir}/secret.txt">]>\n'
        + HILL_XODR.split("\n", 1)[1].replace('name="rcvsim example"', 'name="&x;"'),
        "external_entity_id": '<?xml version="1.0"?>\n<!DOCTYPE r [<!ENTITY x SYSTEM "secret.txt">]>\n'
        + HILL_XODR.split("\n", 1)[1].replace('id="1"', 'id="&x;"'),
        "deep": "<OpenDRIVE>" + "<a>" * 100000 + "</a>" * 100000 + "</OpenDRIVE>",
        "latin1": HILL_XODR.replace('name="rcvsim example"', 'name="caf\xe9"').encode("latin-1"),
        "marker_comment": HILL_XODR.replace("<planView>", f"<planView><!-- {MARKER} -->"),
        "marker_bad_attr": HILL_XODR.replace(' length="150.0"><line/>', f' length="{MARKER}"><line/>'),
        "huge_file": HILL_XODR.replace("<lanes>", "<lanes><!--" + "x" * (60 << 20) + "-->"),
        "gap_in_s": HILL_XODR.replace('s="150.0" x="150.0"', 's="170.0" x="150.0"'),
        "jump_in_xy": HILL_XODR.replace('s="150.0" x="150.0"', 's="150.0" x="250.0"'),
        "road_length_nan": HILL_XODR.replace('length="340.0"', 'length="nan"'),
        "dup_road": HILL_XODR.replace(
            "</OpenDRIVE>", HILL_XODR.split("<OpenDRIVE>")[1].split("<header")[1].split("/>", 1)[1]
        ),
    }
    for name, text in structure.items():
        expect = "any" if name in ("latin1", "marker_comment", "road_length_nan") else "reject"
        c.append(
            _xodr_case(
                f"structure {name}", text.replace("{dir}", "{dir}") if isinstance(text, str) else text, expect=expect
            )
        )
    for road, lane in (
        ("2", ""),
        ("abc", ""),
        ("1", "5"),
        ("1", "0"),
        ("1", "1.5"),
        ("1", "abc"),
        ("1", "-2"),
        ("[1]", ""),
        ("1e300", ""),
        ("1", "99999999999999999999"),
    ):
        # lane 0: the reference line; [1]: a chain of one road
        expect = "any" if lane in ("-2", "0") or road == "[1]" else "reject"
        c.append(_xodr_case(f"road {road} lane {lane}", HILL_XODR, road=road, lane=lane, expect=expect))
    # Many records: each a short line, a count the budget may refuse but must not hang on.
    for n in (20000,):
        records = "".join(
            f'<geometry s="{i * 0.5}" x="{i * 0.5}" y="0" hdg="0" length="0.5"><line/></geometry>' for i in range(n)
        )
        text = HILL_XODR.split("<planView>")[0] + f"<planView>{records}</planView>" + HILL_XODR.split("</planView>")[1]
        c.append(_xodr_case(f"{n} records", text.replace('length="340.0"', f'length="{n * 0.5}"'), expect="any"))
    return c


# ---- sweeps and resume ----------------------------------------------------------------------------


def _sweep_spec(**overrides: str) -> str:
    fields = {
        "scenario": "uturn",
        "plant": "bicycle",
        "set": "{duration_s: 0.3}",
        "axes": "{seed: [1, 2]}",
        "metrics": "[max_deviation_m]",
    }
    fields.update(overrides)
    return "".join(f"{k}: {v}\n" for k, v in fields.items() if v is not None)


def sweep_cases(rng: np.random.Generator) -> list[Case]:
    specs = []
    for axis in (
        "{range: [1, 2]}",
        "{start: 0, stop: 1, step: 1e-320}",
        "{start: 0, stop: 1e308, step: 1}",
        "{start: 0, stop: 10, step: 0}",
        "{start: 0, stop: 10, step: -1}",
        "{start: .nan, stop: 1, step: 1}",
        "{start: 0, stop: .inf, step: 1}",
        "{start: 0, stop: 10}",
        "{start: 0, stop: 10, step: 1, x: 1}",
        "{linspace: [-1e308, 1e308, 3]}",
        "{linspace: [0, 1, 0]}",
        "{linspace: [0, 1, -1]}",
        "{linspace: [0, 1, 1.5]}",
        "{linspace: [0, 1, 1e9]}",
        "{linspace: [0, 1]}",
        "{linspace: [.nan, 1, 3]}",
        "{linspace: 5}",
        "{uniform: [-1e308, 1e308], n: 3, seed: 1}",
        "{uniform: [0, 1], n: 0, seed: 1}",
        "{uniform: [0, 1], n: 3}",
        "{uniform: [0, 1], n: 3, seed: -1}",
        "{uniform: [1, 0], n: 3, seed: 1}",
        "{uniform: [0, .inf], n: 3, seed: 1}",
        "{uniform: [0, 1], n: 1e9, seed: 1}",
        "{integers: [0, 1000000000000], n: 3, seed: 1}",
        "{integers: [0, 1e30], n: 3, seed: 1}",
        "{integers: [5, 1], n: 3, seed: 1}",
        "{integers: [0.5, 3], n: 3, seed: 1}",
        "{integers: [0, 10], n: 3, seed: 99999999999999999999999}",
        "{integers: [0, 10], n: 3, seed: abc}",
        "[]",
        "5",
        "abc",
        "~",
        "[1, 1]",
        "[" + ", ".join(str(i) for i in range(20000)) + "]",
        "{}",
    ):
        specs.append((f"axes seed {axis[:50]}", _sweep_spec(axes=f"{{seed: {axis}}}")))
    for axis in (
        "{speed_mps: [1e308]}",
        "{speed_mps: [.nan]}",
        "{speed_mps: [abc]}",
        "{speed_mps: [-1]}",
        "{controller: [bogus]}",
        "{controller: [/etc/passwd:X]}",
        "{plant: [bogus]}",
        "{plant: [1]}",
        "{bogus.key: [1]}",
        "{'bad key': [1]}",
        "{'': [1]}",
        "{mpc.hp: [0]}",
        "{mpc.hp: [1.5]}",
        "{road.friction: {linspace: [0, 1e12, 3]}}",
        "{seed: [1], speed_mps: [5], road.friction: [0.5]}",
        "{seed: {start: 0, stop: 999, step: 1}, speed_mps: {linspace: [1, 10, 200]}}",
        "{duration_s: [1e9]}",
        "{path.csv.file: [/etc/shadow]}",
        "{estimator: [ukf]}",
        "{controller_deadline.hard_limit_s: [0]}",
        "{noise.gnss.outage: [{start_s: 0, duration_s: 1}]}",
    ):
        specs.append((f"axes {axis[:60]}", _sweep_spec(axes=axis)))
    for field, value in (
        ("scenario", "nope"),
        ("scenario", "/etc/passwd"),
        ("scenario", "loop.yaml"),
        ("scenario", "dir"),
        ("scenario", "fifo.yaml"),
        ("scenario", "/dev/zero"),
        ("scenario", "5"),
        ("scenario", None),
        ("scenario", "secret.yaml"),
        ("plant", "bogus"),
        ("plant", "[bicycle]"),
        ("set", "5"),
        ("set", "{speed_mps: abc}"),
        ("set", "{bogus: 1}"),
        ("set", "[a=1]"),
        ("set", "{duration_s: 1e308}"),
        ("metrics", "[bogus]"),
        ("metrics", "[]"),
        ("metrics", "5"),
        ("metrics", None),
        ("axes", None),
        ("axes", "{}"),
        ("axes", "[seed]"),
        ("group_by", "[bogus]"),
        ("group_by", "5"),
        ("figures", "[{metric: bogus, x: seed}]"),
        ("figures", "[{metric: max_deviation_m, x: bogus}]"),
        ("figures", "5"),
        ("figures", "[5]"),
        ("figures", "[{metric: max_deviation_m, x: seed, y: seed}]"),
        ("write_runs", "maybe"),
        ("write_runs", "5"),
        ("controller", "bogus"),
        ("controller", "evil.py:C"),
        ("bogus", "1"),
        ("controller", "noexit.py:C"),
    ):
        specs.append((f"{field}: {value}", _sweep_spec(**{field: value})))
    specs += [
        ("empty spec", ""),
        ("list spec", "[1, 2]\n"),
        ("binary spec", "\xff\xfe"),
        ("marker spec", f"{MARKER}: {MARKER}\n"),
        ("duplicate key", _sweep_spec() + "plant: bicycle\n"),
    ]
    common = (
        ("loop.yaml", ("symlink", "loop.yaml")),
        ("dir", ("dir",)),
        ("fifo.yaml", ("fifo",)),
        ("secret.yaml", f"root:x:0:0:{MARKER}\n"),
        ("evil.py", _plugin_source(init="import sys; sys.exit(37)")),
        ("noexit.py", _plugin_source(step="raise SystemExit(37)")),
    )
    cases = [
        Case(
            "sweep",
            label,
            ("sweep", "spec.yaml", "--out", "{out}", "--workers", "1", "--quiet"),
            (("spec.yaml", text), *common),
            "any" if "seed: 9999" in label else "reject",  # numpy draws from any seed >= 0
            timeout_s=90.0,
        )
        for label, text in specs
    ]
    for spec_path in ("loop.yaml", "dir", "fifo.yaml", "/dev/zero", "secret.yaml", "nope.yaml"):
        cases.append(
            Case(
                "sweep",
                f"spec file {spec_path}",
                ("sweep", spec_path, "--out", "{out}", "--quiet"),
                common,
                timeout_s=30.0,
            )
        )
    return cases


def _base_sweep(scratch: Path) -> Path:
    """A finished two-row sweep (with write_runs) that the resume cases copy and damage."""
    base = scratch / "base_sweep"
    if (base / "out" / "sweep.json").exists():
        return base
    base.mkdir(parents=True, exist_ok=True)
    (base / "spec.yaml").write_text(_sweep_spec(write_runs="true"))
    subprocess.run(
        [sys.executable, "-m", "rcvsim", "sweep", "spec.yaml", "--out", "out", "--workers", "1", "--quiet"],
        cwd=base,
        check=True,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )
    return base


def resume_cases(rng: np.random.Generator, *, scratch: Path) -> list[Case]:
    base = _base_sweep(scratch)
    rows = sorted(p.name for p in (base / "out" / "rows").iterdir())
    row = f"out/rows/{rows[0]}"
    good_row = (base / "out" / rows[0] if False else base / row).read_text()
    damage: list[tuple[str, list[tuple[str, Any]], str]] = []
    for text in (
        "[]",
        "null",
        "{}",
        "5",
        '"x"',
        "{",
        "",
        f'{{"{MARKER}": 1}}',
        '{"status": "completed"}',
        good_row.replace('"metrics": {', '"metrics": null, "x": {', 1),
        good_row.replace("max_deviation_m", "bogus"),
        good_row.replace('"status"', '"stat"'),
        good_row[:-10],
        "\xff\xfe",
        good_row.replace("1", "1e400", 1),
        good_row.replace(":", ': NaN, "z":', 1),
    ):
        damage.append((f"row {text[:40]!r}", [(row, text)], "any"))
    damage += [
        ("row is dir", [(row, ("dir",))], "any"),
        ("row is loop", [(row, ("symlink", rows[0]))], "any"),
        (
            "row link outside",
            [("outside", ("dir",)), ("outside/r.json", good_row), (row, ("symlink", "../../outside/r.json"))],
            "any",
        ),
        ("runs link outside", [("outside", ("dir",)), ("out/runs/000000", ("symlink", "../../outside"))], "any"),
        ("runs dir link outside", [("outside", ("dir",)), ("out/runs", ("symlink", "../outside"))], "any"),
        ("rows dir link", [("outside", ("dir",)), ("out/rows", ("symlink", "../outside"))], "any"),
        ("rows is file", [("out/rows", "x")], "any"),
        ("rows ro", [("out/rows", ("chmod", 0o500))], "any"),
    ]
    for text in ("[]", "null", "5", "{", "", '{"spec_hash": 5}', f'{{"{MARKER}": 1}}', "\xff"):
        damage.append((f"sweep.json {text[:30]!r}", [("out/sweep.json", text)], "any"))
    damage += [
        ("sweep.json is dir", [("out/sweep.json", ("dir",))], "any"),
        ("sweep.json loop", [("out/sweep.json", ("symlink", "sweep.json"))], "any"),
        ("spec changed", [("spec.yaml", _sweep_spec(write_runs="true", axes="{seed: [1, 3]}"))], "any"),
        ("spec metric changed", [("spec.yaml", _sweep_spec(write_runs="true", metrics="[rms_deviation_m]"))], "any"),
        ("out ro (root: writable)", [("out", ("chmod", 0o500))], "any"),
        ("lock held", [("out/.lock", "12345\n")], "any"),
    ]
    cases = []
    for label, files, expect in damage:
        setup: list[tuple[str, Any]] = [
            ("spec.yaml", (base / "spec.yaml").read_text()),
            ("out", ("copytree", str(base / "out"))),
        ]
        for name, content in files:
            if not (isinstance(content, tuple) and content[0] == "chmod"):
                setup.append((name, ("rmtree",)))
            setup.append((name, content))
        cases.append(
            Case(
                "resume",
                label,
                ("sweep", "spec.yaml", "--out", "{out}", "--workers", "1", "--quiet"),
                tuple(setup),
                expect,
                timeout_s=90.0,
            )
        )
    return cases


# ---- plug-in controllers --------------------------------------------------------------------------


def _plugin_source(
    *,
    init: str = "pass",
    step: str = "return Command(ax_mps2=0.0, steer_front_rad=0.0)",
    reset: str = "pass",
    top: str = "",
    name: str = "'fz'",
) -> str:
    return (
        f"from mpc.types import Command\nfrom mpc.controller import ControllerStep\nimport numpy as np\n"
        f"import sys, os, time\n{top}\n"
        f"class C:\n    name = {name}\n    calls = 0\n"
        f"    def __init__(self, **kw):\n        {init}\n"
        f"    def reset(self):\n        {reset}\n"
        f"    def step(self, measured, *, time_s):\n        C.calls += 1\n        {step}\n"
    )


def _late(body: str) -> str:
    """`body` only after the start pose's probe and a few periods."""
    return f"if C.calls > 3:\n            {body}\n        return Command(ax_mps2=0.0, steer_front_rad=0.0)"


def plugin_cases(rng: np.random.Generator) -> list[Case]:
    cmd = "Command(ax_mps2=0.0, steer_front_rad=0.0)"
    ok = f"solver_status='ok', solve_time_s=0.001, step_time_s=0.001, command={cmd}"
    steps = {
        "returns None": "return None",
        "returns str": "return 'x'",
        "returns dict": "return {'ax_mps2': 0}",
        "returns tuple": "return (0.0, 0.0)",
        "returns nan": "return Command(ax_mps2=float('nan'), steer_front_rad=0.0)",
        "returns inf": "return Command(ax_mps2=0.0, steer_front_rad=float('inf'))",
        "returns huge": "return Command(ax_mps2=1e308, steer_front_rad=-1e308)",
        "returns str fields": "return Command(ax_mps2='a', steer_front_rad=0.0)",
        "returns array fields": "return Command(ax_mps2=np.ones(3), steer_front_rad=0.0)",
        "returns complex": "return Command(ax_mps2=1j, steer_front_rad=0.0)",
        "step_time str": f"return ControllerStep({ok.replace('step_time_s=0.001', 'step_time_s=chr(120)')})",
        "solve_time None": f"return ControllerStep({ok.replace('solve_time_s=0.001', 'solve_time_s=None')})",
        "solve_time nan": f"return ControllerStep({ok.replace('solve_time_s=0.001', 'solve_time_s=float(chr(110)+chr(97)+chr(110))')})",  # noqa: E501
        "solve_time -1": f"return ControllerStep({ok.replace('solve_time_s=0.001', 'solve_time_s=-1.0')})",
        "solve_time 1e308": f"return ControllerStep({ok.replace('solve_time_s=0.001', 'solve_time_s=1e308')})",
        "status int": f"return ControllerStep({ok.replace(chr(39) + 'ok' + chr(39), '5')})",
        "status long": f"return ControllerStep({ok.replace(chr(39) + 'ok' + chr(39), repr('x' * 100000))})",
        "status newline": f"return ControllerStep({ok.replace(chr(39) + 'ok' + chr(39), repr('a' + chr(10) + 'b'))})",
        "command None": f"return ControllerStep({ok.replace('command=' + cmd, 'command=None')})",
        "predicted wrong shape": f"return ControllerStep({ok}, predicted_states=np.ones((3, 2, 2)), state_names=('x',))",  # noqa: E501
        "predicted str": f"return ControllerStep({ok}, predicted_states='abc')",
        "predicted nan": f"return ControllerStep({ok}, predicted_states=np.full((5, 2), np.nan), state_names=('x_m', 'y_m'))",  # noqa: E501
        "predicted huge": f"return ControllerStep({ok}, predicted_states=np.zeros((100000, 50)))",
        "reference wrong shape": f"return ControllerStep({ok}, reference_states=np.ones(7), state_names=('x_m',))",
        "reference_inputs str": f"return ControllerStep({ok}, reference_inputs='abc')",
        "state_names int": f"return ControllerStep({ok}, state_names=5, predicted_states=np.ones((2, 1)))",
        "state_names mismatch": f"return ControllerStep({ok}, state_names=('a', 'b', 'c'), predicted_states=np.ones((2, 1)))",  # noqa: E501
        "qp_iterations str": f"return ControllerStep({ok}, qp_iterations='x')",
        "qp_iterations huge": f"return ControllerStep({ok}, qp_iterations=10**400)",
        "reference_index -5": f"return ControllerStep({ok}, reference_index=-5)",
        "reference_index huge": f"return ControllerStep({ok}, reference_index=10**12)",
        "reference_index str": f"return ControllerStep({ok}, reference_index='x')",
        "fallback str": f"return ControllerStep({ok}, fallback='no')",
        "stopping str": f"return ControllerStep({ok}, stopping='x', failure_reason=5)",
        "failure_reason marker": f"return ControllerStep({ok}, stopping=True, failure_reason=open('m.txt').read())",
        "sys.exit step": "sys.exit(37)",
        "SystemExit step": "raise SystemExit(37)",
        "KeyboardInterrupt step": "raise KeyboardInterrupt",
        "GeneratorExit step": "raise GeneratorExit",
        "os._exit step": "os._exit(37)",
        "BaseException step": "raise BaseException('x')",
        "MemoryError step": "raise MemoryError",
        "RecursionError step": "return self.step(measured, time_s=time_s)",
        "sleep forever step": "time.sleep(10**6)",
        "busy loop step": "\n        while True: pass",
        "kill self": "os.kill(os.getpid(), 9)",
        "SIGTERM self": "os.kill(os.getpid(), 15)",
        "close stdout": "os.close(1); os.close(2); return " + cmd,
        "print lots": "print('x' * 10**7); return " + cmd,
        "exception marker": "raise ValueError(open('m.txt').read())",
        "exception long": "raise ValueError('y' * 10**6)",
        "exception newline": "raise ValueError('a\\nb\\nc')",
        "exception unprintable": "raise ValueError('\\x00\\x1b[31m')",
        "mutate measured": "measured.__dict__.clear(); return " + cmd,
    }
    cases = []
    files = lambda src: (("p.py", src), ("m.txt", f"{MARKER}\n"))  # noqa: E731
    def plugin_run(label: str, source: str, *, expect: str, timeout_s: float,
                   setting: str | None = "controller_deadline.hard_limit_s=2") -> Case:
        sets = ("--set", setting) if setting else ()
        return _run("plugin", label, "--controller", "p.py:C", *sets, files=files(source), expect=expect,
                    timeout_s=timeout_s)

    for label, body in steps.items():
        for when in ("at once", "late"):
            if when == "late" and label.startswith(("returns None", "predicted huge", "print lots", "status long")):
                continue
            step = body if when == "at once" else _late(body.replace("\n        ", "\n            "))
            cases.append(plugin_run(f"step {label} {when}", _plugin_source(step=step), expect="any",
                                    timeout_s=60.0))
    for label, init in (
        ("init sys.exit", "sys.exit(37)"),
        ("init raises", "raise RuntimeError(open('m.txt').read())"),
        ("init KeyboardInterrupt", "raise KeyboardInterrupt"),
        ("init sleeps", "time.sleep(10**6)"),
        ("init os._exit", "os._exit(37)"),
        ("init MemoryError", "raise MemoryError"),
    ):
        cases.append(plugin_run(label, _plugin_source(init=init), expect="reject",
                                timeout_s=120.0))  # loading and constructing get at least 60 s (CONSTRUCT_LIMIT_MIN_S)
    for label, reset in (
        ("reset sys.exit", "sys.exit(37)"),
        ("reset sleeps", "time.sleep(10**6)"),
        ("reset KeyboardInterrupt", "raise KeyboardInterrupt"),
        ("reset os._exit", "os._exit(37)"),
    ):
        cases.append(plugin_run(label, _plugin_source(reset=reset), expect="any",
                                timeout_s=60.0))
    for label, top in (
        ("import sys.exit", "sys.exit(37)"),
        ("import raises", "raise ImportError(open('m.txt').read())"),
        ("import sleeps", "time.sleep(10**6)"),
        ("import os._exit", "os._exit(37)"),
        ("import KeyboardInterrupt", "raise KeyboardInterrupt"),
        ("import syntax", "def ("),
        ("import writes outside (its own doing)", "open('../fz_outside_marker', 'w').write('x')"),
    ):
        cases.append(plugin_run(label, _plugin_source(top=top), expect="any" if "outside" in label else "reject",
                                timeout_s=120.0))
    for label, name in (
        ("name int", "5"),
        ("name slash", "'../../evil'"),
        ("name nul", "'a\\x00b'"),
        ("name long", "'n' * 10000"),
        ("name newline", "'a\\nb'"),
        ("name None", "None"),
    ):
        cases.append(plugin_run(label, _plugin_source(name=name), expect="any",
                                timeout_s=60.0, setting=None))
    specs = (
        "p.py:Nope",
        "p.py:",
        "p.py:1x",
        "nope.py:C",
        "/etc/passwd:C",
        "m.txt:C",
        "dir.py:C",
        "loop.py:C",
        "fifo.py:C",
        "p.py:np",
        "p.py:sys",
        "p.py:Command",
        "os.path:join",
        "notamodule_zz:C",
        "..:C",
        "p.py:C:D",
        "\u00e9.py:C",
        "/dev/zero:C",
        "p.py:time",
        "mpc:C",
    )
    for spec in specs:
        fs = files(_plugin_source()) + (
            ("dir.py", ("dir",)),
            ("loop.py", ("symlink", "loop.py")),
            ("fifo.py", ("fifo",)),
            ("\u00e9.py", _plugin_source(top="sys.exit(37)")),
        )
        cases.append(_run("plugin", f"spec {spec}", "--controller", spec, files=fs, timeout_s=30.0))
    cases.append(plugin_run("deadline off sleeps", _plugin_source(step=_late("return " + cmd)), expect="any",
                            timeout_s=60.0, setting="controller_deadline.enabled=false"))
    return cases


# ---- the Gymnasium env ----------------------------------------------------------------------------

GYM_SNIPPET = """
import sys, traceback
import numpy as np
from rcvsim.util.errors import InputError
try:
    import rcvsim.gym as g
    env = g.PathFollowingEnv(scenario={scenario}, plant={plant}, overrides={overrides}{kwargs})
    env.reset(seed={seed}, options={options})
    for action in {actions}:
        if env.step(action)[2]:
            break
except (ValueError, TypeError, InputError) as exc:
    frame = traceback.extract_tb(exc.__traceback__)[-1].filename
    if "/rcvsim/" not in frame and "/mpc/" not in frame and "/gymnasium/" not in frame:
        raise
    text = str(exc)
    print("error: " + text.splitlines()[0] if text else "error: " + type(exc).__name__, file=sys.stderr)
    sys.exit(2 if text.count(chr(10)) == 0 else 3)
"""


def _gym(
    label: str,
    *,
    expect="reject",
    scenario="'uturn'",
    plant="'bicycle'",
    overrides="['duration_s=0.3']",
    kwargs="",
    seed="1",
    options="None",
    actions="[[0.0, 0.0]] * 3",
) -> Case:
    code = GYM_SNIPPET.format(
        scenario=scenario, plant=plant, overrides=overrides, kwargs=kwargs, seed=seed, options=options, actions=actions
    )
    return Case("gym", label, ("-c", code), expect=expect, python=True, timeout_s=60.0)


def gym_cases(rng: np.random.Generator) -> list[Case]:
    c = []
    for value in ("0", "-1", "10**9", "1.5", "'10'", "True", "None", "float('nan')", "1001", "2**63"):
        c.append(_gym(f"preview_points={value}", kwargs=f", preview_points={value}"))
    for value in ("0", "-1", "1e20", "float('nan')", "float('inf')", "'30'", "None", "True", "1001", "1e-300"):
        c.append(
            _gym(f"preview_m={value}", kwargs=f", preview_m={value}", expect="any" if value == "1e-300" else "reject")
        )
    for value in (
        "{'deviation': 1}",
        "None",
        "5",
        "g.RewardWeights(deviation=float('nan'))",
        "g.RewardWeights(failure=-1)",
        "g.RewardWeights(lateral=float('inf'))",
        "g.RewardWeights(steer_rate='x')",
        "g.RewardWeights(deviation=1e308)",
        "g.RewardWeights(deviation=True)",
    ):
        c.append(_gym(f"reward_weights={value}", kwargs=f", reward_weights={value}"))
    for value in (
        "(0, 0)",
        "(-1, 10)",
        "(10**6, 10**6)",
        "'big'",
        "(640,)",
        "(640.5, 480)",
        "None",
        "(float('nan'), 1)",
    ):
        c.append(_gym(f"render_size_px={value}", kwargs=f", render_mode='rgb_array', render_size_px={value}"))
    for value in ("'bogus'", "5", "None"):
        c.append(
            _gym(f"render_mode={value}", kwargs=f", render_mode={value}", expect="any" if value == "None" else "reject")
        )
    for value in ("'bogus'", "5", "None", "'4WS'"):
        c.append(_gym(f"steering={value}", kwargs=f", steering={value}"))
    for value in ("'bogus'", "5", "None", "['bicycle']"):
        c.append(_gym(f"plant={value}", plant=value))
    for value in ("'nope'", "5", "None", "['uturn']", "'/etc/passwd'", "'/dev/zero'", "b'uturn'"):
        c.append(_gym(f"scenario={value}", scenario=value))
    for value in (
        "'duration_s=0.3'",
        "5",
        "None",
        "[5]",
        "['speed_mps=abc']",
        "['speed_mps=1e308']",
        "[b'x=1']",
        "{'speed_mps': 5}",
        "['duration_s=0.3', 'mpc.hp=0']",
    ):
        c.append(_gym(f"overrides={value}", overrides=value, expect="any" if value == "None" else "reject"))
    for value in ("-1", "2**70", "'x'", "1.5", "float('nan')", "[1]"):
        c.append(_gym(f"reset seed={value}", seed=value))
    for value in ("5", "'x'", "{'bogus': 1}"):
        c.append(_gym(f"reset options={value}", options=value, expect="any"))
    for value in (
        "[[float('nan'), 0.0]]",
        "[[0.0]]",
        "[[0.0, 0.0, 0.0]]",
        "[['a', 'b']]",
        "[None]",
        "[[1e308, -1e308]]",
        "[np.zeros((2, 2))]",
        "[[float('inf'), 0.0]] * 3",
        "[{'ax': 1}]",
        "[[1j, 0]]",
    ):
        expect = (
            "any" if value in ("[[float('nan'), 0.0]]", "[[1e308, -1e308]]", "[[float('inf'), 0.0]] * 3") else "reject"
        )
        c.append(_gym(f"action {value}", actions=value, expect=expect))
    c.append(_gym("valid", expect="any"))
    c.append(_gym("make_vec num_envs=0", scenario="'uturn'", kwargs=", preview_points=10**9"))
    return c


def all_cases(*, seed: int, scratch: Path) -> list[Case]:
    rng = np.random.default_rng(seed)
    return (
        scenario_cases(rng)
        + estimator_cases(rng)
        + flag_cases(rng)
        + filesystem_cases(rng)
        + csv_cases(rng)
        + opendrive_cases(rng)
        + sweep_cases(rng)
        + resume_cases(rng, scratch=scratch)
        + plugin_cases(rng)
        + gym_cases(rng)
    )
