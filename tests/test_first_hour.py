"""What a new user meets in the first hour (issue 28): the headline run tells its story, the
summary figure shows where the car went wrong, and messages point at the cause."""

from __future__ import annotations

import numpy as np
import pytest

import rcvsim
from rcvsim.cli import _print_summary, friction_finding
from rcvsim.review.plots import summary_figure

HEADLINE_FINDING = (
    "this is the expected finding, not a fault: at a constant 13.89 m/s this path needs 10.46 m/s² of lateral "
    "acceleration, more than any tyre on this road gives (μg = 8.83 m/s²), and the MPC's bicycle model with its "
    "linear tyres cannot know it; --set speed_profile.kind=limit slows the car where the path asks more than the "
    "tyres give and completes the run")


@pytest.fixture(scope="module")
def headline():
    """`python -m rcvsim run downhill_uturn`: MuJoCo, the thesis's constant 50 km/h, off the road."""
    scenario = rcvsim.load_scenario("downhill_uturn")
    world = rcvsim.build_world(scenario)
    return scenario, world, world.run()


def test_the_headline_run_says_it_is_the_finding_and_what_completes_it(headline, capsys):
    scenario, world, result = headline
    assert result.status == "off_road"
    _print_summary(result.metrics, scenario=scenario, controller="dynamic-4ws", plant="mujoco")
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("downhill_uturn · dynamic-4ws · mujoco: off_road (left the road at ")
    assert lines[1] == "  " + HEADLINE_FINDING


def test_the_headline_figure_zooms_on_where_the_car_left_the_road(headline):
    scenario, world, result = headline
    fig = summary_figure(result.trace, scenario=scenario, controller="dynamic-4ws", plant="mujoco",
                         metrics=result.metrics, path_xy=world.road.centreline.points_xy)
    path_ax, deviation_ax, accel_ax, steer_ax = fig.axes[:4]
    x_end, y_end = result.trace.column("x_m")[-1], result.trace.column("y_m")[-1]
    (x0, x1), (y0, y1) = path_ax.get_xlim(), path_ax.get_ylim()
    assert x0 < x_end < x1 and y0 < y_end < y1
    assert x1 - x0 < 80.0          # the whole run spans 230 m: zoomed on the u-turn
    labels = [t.get_text() for t in path_ax.get_legend().get_texts()]
    # The times are the run's own (the car slides at the grip limit there, so a rounding change
    # in the QP moves them by ~0.1 s): lane first, then the road, both in the u-turn (19-22 s).
    time_s = result.trace.column("time_s")
    lane_s = time_s[min(int(np.searchsorted(time_s, result.metrics["left_lane_time_s"])), len(time_s) - 1)]
    road_s = time_s[-1]
    assert 19.0 < lane_s < road_s < 22.0
    assert labels == ["path (centre line)", "paved edge (±3.5 m)", "[X, Y] driven",
                      f"left its lane (t = {lane_s:.2f} s)", f"left the road (t = {road_s:.2f} s)"]
    assert [t.get_text() for t in accel_ax.get_legend().get_texts()] == [
        "true ay", "v̇y (thesis 'ay')", "±1.47 m/s² thesis comfort bound", "±μg 8.83 m/s² (tyre grip)"]
    assert [t.get_text() for t in steer_ax.get_legend().get_texts()] == [
        "δf", "δf ref", "δr", "ax command (right axis)"]
    assert [t.get_text() for t in deviation_ax.get_legend().get_texts()] == [
        "ε (distance to the path)", "lane limit 2.65 m"]
    assert fig._suptitle.get_text().splitlines()[1] == (
        "at a constant 13.89 m/s the path needs 10.46 m/s² lateral, beyond μg 8.83 m/s² "
        "(--set speed_profile.kind=limit slows the car)")


def test_a_baseline_off_the_road_is_not_said_to_have_a_bicycle_model():
    metrics = {"beyond_friction_limit": True, "status": "off_road", "required_lateral_accel_mps2": 10.46,
               "friction_limit_mps2": 8.83}
    assert friction_finding(metrics, speed_mps=13.89, plant="mujoco", controller="stanley") == (
        "this is the expected finding, not a fault: at a constant 13.89 m/s this path needs 10.46 m/s² of lateral "
        "acceleration, more than any tyre on this road gives (μg = 8.83 m/s²), and the controller holds the speed "
        "anyway; --set speed_profile.kind=limit slows the car where the path asks more than the tyres give and "
        "completes the run")


@pytest.mark.parametrize("metrics,plant,expected", [
    ({"beyond_friction_limit": False, "status": "off_road"}, "mujoco", ""),
    ({"beyond_friction_limit": True, "speed_profile": "limit", "status": "off_road"}, "mujoco", ""),
    ({"beyond_friction_limit": True, "status": "completed", "left_lane": False, "required_lateral_accel_mps2": 10.46,
      "friction_limit_mps2": 8.83}, "bicycle",
     "note: at a constant 13.89 m/s this path needs 10.46 m/s² of lateral acceleration, more than any tyre on this "
     "road gives (μg = 8.83 m/s²); the bicycle plant's linear tyres give it anyway, the MuJoCo car's do not "
     "(--plant mujoco shows it, --set speed_profile.kind=limit avoids it)"),
])
def test_the_friction_line_only_where_the_constant_speed_is_beyond_the_tyres(metrics, plant, expected):
    assert friction_finding(metrics, speed_mps=13.89, plant=plant) == expected


def test_a_mistyped_set_key_is_blamed_on_the_set(tmp_path, capsys):
    from rcvsim.cli import main

    assert main(["run", "sturn", "--plant", "bicycle", "--set", "speed_mp=8", "--out", str(tmp_path / "r")]) == 2
    assert capsys.readouterr().err == (
        "error: --set speed_mp=8: speed_mp: unknown key; accepted: name, description, path, surface, road, "
        "speed_mps, seed, noise, duration_s, equations, start, mpc, controllers, baselines, plant, notes, "
        "speed_profile, estimator, controller_deadline\n")


def test_road_says_what_it_wrote(tmp_path, capsys):
    from rcvsim.cli import main

    mesh, centreline = tmp_path / "road.obj", tmp_path / "centre.csv"
    assert main(["road", "sturn", "--out", str(mesh), "--centreline", str(centreline)]) == 0
    lines = capsys.readouterr().out.splitlines()
    size = lambda p: f"{p.stat().st_size / 1e6:.1f} MB"   # noqa: E731 - both are over 100 kB
    assert lines == [
        "sturn: centre line 305.0 m, 30501 points",
        f"  wrote {centreline} ({size(centreline)}; one row per path point: s, x, y, z, heading, curvature, "
        f"grade, bank)",
        "sturn: road 305.0 m long, 7 m paved + 1.5 m shoulders; 14467 vertices, 20096 faces; MuJoCo collides with "
        "one exact tilted plane",
        f"  wrote {mesh} ({size(mesh)}, OBJ mesh of the paved road and shoulders)"]


@pytest.mark.parametrize("platform,renderer,expected", [
    ("egl", "llvmpipe (LLVM 15.0.6, 256 bits)",
     "--video: rendering in software (MUJOCO_GL=egl, llvmpipe (LLVM 15.0.6, 256 bits)): expect the run at "
     "~0.2-0.5x real time; a smaller --video-size or --video-fps is faster"),
    ("osmesa", "", "--video: rendering in software (MUJOCO_GL=osmesa): expect the run at ~0.2-0.5x real time; "
                   "a smaller --video-size or --video-fps is faster"),
    ("egl", "NVIDIA GeForce RTX 3060/PCIe/SSE2", ""),
])
def test_software_rendering_is_recognised(platform, renderer, expected):
    from rcvsim.review.video import software_rendering_note

    assert software_rendering_note(platform, renderer) == expected


def test_video_says_before_the_run_when_it_renders_in_software(tmp_path, capsys, monkeypatch):
    import rcvsim.review.video as video
    from rcvsim.cli import main

    # Whatever this machine has: a software renderer as Mesa names it.
    monkeypatch.setattr(video, "_renderer_name", lambda: "llvmpipe (LLVM 15.0.6, 256 bits)")
    monkeypatch.setenv("MUJOCO_GL", "egl")
    code = main(["run", "sturn", "--plant", "bicycle", "--quiet", "--set", "duration_s=0.3", "--video",
                 "--video-size", "32x24", "--video-fps", "1", "--out", str(tmp_path / "r")])
    if code == 1:
        pytest.skip("no OpenGL platform on this machine")
    assert code == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0] == ("note: --video: rendering in software (MUJOCO_GL=egl, llvmpipe (LLVM 15.0.6, 256 bits)): "
                      "expect the run at ~0.2-0.5x real time; a smaller --video-size or --video-fps is faster")


def _readme_block(marker: str) -> str:
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "cli.md").read_text()
    found = re.search(rf"<!-- {marker} -->\n *```python\n(.*?)\n *```", text, flags=re.S)
    assert found, f"docs/cli.md: no ```python block after <!-- {marker} -->"
    import textwrap

    return textwrap.dedent(found.group(1))


def test_a_recording_is_checked_and_read_without_a_display_as_the_readme_says(tmp_path, monkeypatch, capsys):
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    from rcvsim.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["run", "sturn", "--plant", "bicycle", "--quiet", "--set", "duration_s=3", "--rerun",
                 "--out", "runs/sturn"]) == 0
    capsys.readouterr()
    rerun_cli = Path(sys.executable).parent / "rerun"
    if not rerun_cli.exists():
        rerun_cli = Path(shutil.which("rerun") or "rerun")
    verified = subprocess.run([str(rerun_cli), "rrd", "verify", "runs/sturn/run.rrd"], capture_output=True,
                              text=True, timeout=120)
    assert verified.returncode == 0 and "1 file verified without error." in verified.stdout + verified.stderr
    stats = subprocess.run([str(rerun_cli), "rrd", "stats", "runs/sturn/run.rrd"], capture_output=True, text=True,
                           timeout=120)
    assert stats.returncode == 0 and "num_chunks = " in stats.stdout
    exec(compile(_readme_block("rrd-example"), "docs/cli.md", "exec"), {"__name__": "readme_rrd"})
    out = capsys.readouterr().out.splitlines()
    assert "/info/metrics rows=1 static=True timelines=[] cols=['TextDocument:media_type', 'TextDocument:text']" in out
    assert out[-1] == "100 steps, max ε 0.000 m"     # 3 s at 30 ms on the s-turn's straight start


def test_every_field_a_plugin_gets_is_documented_in_the_docstrings_and_the_readme():
    import dataclasses
    from pathlib import Path

    from mpc.params import VehicleParams
    from mpc.types import Command, VehicleState

    readme = (Path(__file__).resolve().parent.parent / "docs" / "api.md").read_text()
    table = readme[readme.index("**What a plug-in gets**"):readme.index("What the testbed does with the command")]
    for cls in (VehicleParams, VehicleState, Command):
        for field in dataclasses.fields(cls):
            short = field.name.replace("cornering_stiffness_rear_npr", "_rear_npr")
            assert field.name in cls.__doc__, f"{cls.__name__}.{field.name}: not in its docstring"
            assert f"`{short}`" in table, f"{cls.__name__}.{field.name}: not in docs/api.md's plug-in table"
    assert "wheelbase_m" in VehicleParams.__doc__ and "`wheelbase_m`" in table


def test_a_road_the_set_made_too_wide_is_blamed_on_the_set(tmp_path, capsys):
    from rcvsim.cli import main

    assert main(["road", "uturn", "--out", str(tmp_path / "r.obj"), "--set", "road.width_m=45"]) == 2
    assert capsys.readouterr().err == (
        "error: --set road.width_m=45: road.width_m: half the paved width (22.5 m) must be less than the tightest "
        "turn radius of the path (18.45 m) minus 0.5 m; a paved width below 35.89 m fits\n")
