"""A road the testbed was not tuned for: recorded tracks, the speed profile, defaults, outcomes.

Each defect of issue 8 has a test here (or in test_path_csv.py for the import itself).
"""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

from rcvsim.cli import main
from rcvsim.inputs.scenario import load_scenario
from rcvsim.loop.metrics import lane_metrics
from rcvsim.loop.trace import Trace
from rcvsim.paths.path import Arc, Straight, build_path
from rcvsim.paths.speed_profile import limit_profile
from rcvsim.paths.track_generator import TrackSpec, record, scenario_text, write_track
from rcvsim.pipeline.session import build_world, simulate
from rcvsim.road.surface import InclinedPlane
from rcvsim.util.config import ScenarioError

HAIRPIN = TrackSpec(shape="hairpin", seed=1, radius_m=12.0, sample_spacing_m=0.1, noise_m=0.025)


def _track_scenario(tmp_path: pathlib.Path, spec: TrackSpec = HAIRPIN, *, speed_mps: float = 10.0,
                    extra: str = "") -> pathlib.Path:
    csv_path = write_track(spec, tmp_path / f"{spec.name}.csv")
    source = tmp_path / f"{spec.name}.yaml"
    source.write_text(scenario_text(spec, csv_name=csv_path.name, speed_mps=speed_mps, extra=extra))
    return source


# --- the speed profile -------------------------------------------------------------------------

def _arc_course(radius_m: float = 20.0):
    return build_path([Straight(60.0), Arc(radius_m, math.pi), Straight(60.0)], spacing_m=0.05)


def test_limit_profile_holds_the_lateral_limit_in_a_steady_arc_and_the_ramps_between():
    path = _arc_course()
    profile = limit_profile(path, top_speed_mps=15.0, lateral_accel_max_mps2=4.0, accel_max_mps2=1.5,
                            decel_max_mps2=2.0, jerk_max_mps3=math.inf, gravity_mps2=9.81)
    on_arc = (path.s_m > 70.0) & (path.s_m < 60.0 + 20.0 * math.pi - 10.0)
    # Mid-arc: v = sqrt(a_lat R) = sqrt(80) = 8.94 m/s; never more than the cap anywhere.
    assert profile.speed_mps[on_arc] == pytest.approx(math.sqrt(4.0 * 20.0), rel=1e-6)
    assert np.max(profile.speed_mps ** 2 * np.abs(path.curvature_1pm)) <= 4.0 + 1e-9
    assert profile.speed_mps[0] == pytest.approx(15.0) and profile.speed_mps[-1] == pytest.approx(15.0)
    # Between: |v dv/ds| within the braking and speeding-up limits (2 % for the gradient stencil).
    assert np.min(profile.accel_mps2) >= -2.0 * 1.02 and np.max(profile.accel_mps2) <= 1.5 * 1.02
    assert np.min(profile.accel_mps2) < -1.9 and np.max(profile.accel_mps2) > 1.4


def test_limit_profile_counts_bank_and_grade():
    path = _arc_course()
    flat = limit_profile(path, top_speed_mps=15.0, lateral_accel_max_mps2=4.0, accel_max_mps2=1.5,
                         decel_max_mps2=2.0, jerk_max_mps3=math.inf, gravity_mps2=9.81)
    # A plane falling 10 % toward +Y: in the left u-turn (centre at +Y) the bank leans into the
    # curve where the car heads east... and grade costs the braking going downhill.
    tilted = limit_profile(path, top_speed_mps=15.0, lateral_accel_max_mps2=4.0, accel_max_mps2=1.5,
                           decel_max_mps2=2.0, jerk_max_mps3=math.inf, gravity_mps2=9.81,
                           surface=InclinedPlane(grade=0.10, downhill_heading_rad=0.0))
    # Downhill along +X before the turn: braking has 2.0 - g sin(atan 0.1) = 1.02 m/s² left, so
    # the car must start braking earlier (lower speed further from the curve).
    before = (path.s_m > 20.0) & (path.s_m < 60.0)
    assert np.all(tilted.speed_mps[before] <= flat.speed_mps[before] + 1e-9)
    assert np.min(tilted.accel_mps2[path.s_m < 60.0]) >= -(2.0 - 9.81 * math.sin(math.atan(0.1))) * 1.02


def test_controllers_follow_the_profile_not_the_top_speed(tmp_path):
    """The issue's measurement: with a constant reference the car entered the 12 m hairpin at
    10.8-11.1 m/s, needing ~10 m/s² where mu g is 8.8."""
    scenario = load_scenario(str(_track_scenario(tmp_path)))
    result = simulate(scenario=scenario, controller="dynamic-2ws", plant="bicycle")
    trace, m = result.trace, result.metrics
    assert m["status"] == "completed" and m["speed_profile"] == "limit"
    in_hairpin = np.abs(np.interp(trace.column("path_s_m"), *_curvature_of(tmp_path))) > 0.07
    assert np.max(trace.column("vx_mps")[in_hairpin]) < 7.6       # the profile: 7.1 m/s
    assert np.max(np.abs(trace.column("ay_mps2")[in_hairpin])) < 0.6 * 8.83
    assert m["profile_required_lateral_accel_mps2"] <= m["profile_lateral_accel_max_mps2"] + 1e-6
    # The friction budget reads the conditioned curvature: 10 m/s on R 12 m is 8.33 m/s²
    # (the issue measured 24.3 from the noisy curvature).
    assert m["required_lateral_accel_mps2"] == pytest.approx(100.0 / 12.0, rel=0.12)


def _curvature_of(tmp_path):
    scenario = load_scenario(str(_track_scenario(tmp_path)))
    world = build_world(scenario=scenario, controller="pure-pursuit", plant="bicycle")
    return world.path.s_m, world.path.curvature_1pm


# --- defaults off the thesis's paths ------------------------------------------------------------

@pytest.mark.parametrize("controller", ["kinematic-2ws", "dynamic-4ws", "pure-pursuit", "stanley"])
def test_a_scenario_with_only_path_and_speed_runs_every_controller(tmp_path, controller, capsys):
    source = tmp_path / "bare.yaml"
    source.write_text("path: {segments: [{type: straight, length_m: 25}, {type: arc, radius_m: 15, "
                      "angle_rad: 1.5}, {type: straight, length_m: 15}]}\nspeed_mps: 6\n")
    out = tmp_path / "run"
    assert main(["run", str(source), "--plant", "bicycle", "--controller", controller, "--out", str(out),
                 "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert ": completed (" in printed
    if controller in ("kinematic-2ws", "dynamic-4ws"):
        assert "tuning               default (assets/rcv/tuning.yaml" in printed
    assert (out / "metrics.json").is_file()


def test_a_noisy_path_from_rest_never_drives_backwards(tmp_path):
    """The issue's case: thesis conditioning (13 samples, noisy headings) with chord references
    drove backwards from rest (vx -2.07 m/s at t 2.1 s) and left the road behind the start."""
    mixed = TrackSpec(shape="mixed", seed=3, radius_m=12.0, sample_spacing_m=0.1, noise_m=0.025)
    source = _track_scenario(tmp_path, mixed, extra="mpc: {reference_differences: horizon}\n")
    text = source.read_text().replace("noise_m: 0.025", "conditioning: thesis, heading_window: 13")
    text = text.replace("speed_profile: {kind: limit}", "speed_profile: {kind: constant}")
    text += ("controllers:\n  dynamic-2ws: {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1], "
             "steer_rate_max_radps: 0.12}\n")
    source.write_text(text)
    scenario = load_scenario(str(source), overrides=["duration_s=4"])
    result = simulate(scenario=scenario, controller="dynamic-2ws", plant="bicycle")
    # Before, this run reached vx -2.07 m/s and ended off_road behind the start; with only the
    # no-reverse floor it stayed at rest. The chords of at least 1 m at standstill get it going.
    s = result.trace.column("path_s_m")
    assert result.metrics["min_vx_mps"] >= 0.0
    assert np.all(np.diff(s) >= -1e-9) and s[-1] > 5.0


# --- honest outcomes ----------------------------------------------------------------------------

class _Road:
    width_m = 7.0


def _trace(deviation_m):
    trace = Trace()
    from rcvsim.loop.trace import COLUMNS

    for k, d in enumerate(deviation_m):
        row = {name: 0.0 for name in COLUMNS}
        row.update(time_s=0.03 * k, deviation_m=d, vx_mps=5.0, solver_status="solved", fallback=False)
        trace.append(row, prediction_xy=np.empty((0, 2)), reference_xy=np.empty((0, 2)))
    return trace


def test_left_lane_is_reported_with_the_time_it_first_happened(params):
    # Lane: 7 m paved, 1.7 m car: |ε| may reach 3.5 - 0.85 = 2.65 m.
    inside = lane_metrics(_trace([0.1, 2.6, 0.2]), road=_Road(), params=params)
    assert inside["left_lane"] is False and inside["left_lane_time_s"] is None
    assert inside["lane_limit_m"] == pytest.approx(2.65)
    out = lane_metrics(_trace([0.1, 0.2, 2.7, 3.0, 0.1]), road=_Road(), params=params)
    assert out["left_lane"] is True and out["left_lane_time_s"] == pytest.approx(0.06)


def test_a_completed_run_that_left_its_lane_says_so(tmp_path, capsys):
    source = tmp_path / "wide.yaml"
    source.write_text("path: {segments: [{type: straight, length_m: 40}]}\nspeed_mps: 5\n"
                      "start: {lateral_offset_m: 3.0}\nroad: {width_m: 7.0, shoulder_m: 1.5}\n")
    assert main(["run", str(source), "--plant", "bicycle", "--controller", "stanley",
                 "--out", str(tmp_path / "run"), "--quiet"]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith("wide · stanley · bicycle: completed (reached the end of the path); "
                            "LEFT ITS LANE at t = 0.00 s (ε > 2.65 m)")


# --- the road mesh never raises ----------------------------------------------------------------

def test_a_shoulder_too_wide_for_the_tightest_turn_is_narrowed_with_a_warning(tmp_path):
    spec = TrackSpec(shape="hairpin", seed=3, radius_m=5.5, sample_spacing_m=0.1, noise_m=0.02)
    scenario = load_scenario(str(_track_scenario(tmp_path, spec, extra="road: {width_m: 7.0, shoulder_m: 1.5}\n")))
    world = build_world(scenario=scenario, controller="pure-pursuit", plant="mujoco")
    radius = 1.0 / np.max(np.abs(world.path.curvature_1pm))
    assert world.road.shoulder_m == pytest.approx(radius - 0.5 - 3.5)
    assert len(world.warnings) == 1 and world.warnings[0].startswith("road.shoulder_m: narrowed from 1.5 m to ")
    world.plant.close()


def test_a_paved_width_beyond_the_tightest_turn_is_one_line(tmp_path):
    spec = TrackSpec(shape="hairpin", seed=3, radius_m=5.5, sample_spacing_m=0.1, noise_m=0.02)
    scenario = load_scenario(str(_track_scenario(tmp_path, spec, extra="road: {width_m: 12.0}\n")))
    with pytest.raises(ScenarioError, match=r"^hairpin-r5\.5-s3\.yaml: road\.width_m: half the paved width "
                                            r"\(6 m\) must be less than the tightest turn radius of the path "
                                            r"\(5\.\d\d m\) minus 0\.5 m; a paved width below 9\.\d\d m fits$"):
        build_world(scenario=scenario, controller="pure-pursuit", plant="mujoco")


def test_a_turn_tighter_than_the_car_names_the_path_not_the_width(tmp_path):
    """Issue 21: MuJoCo said the width was too wide for a 0.05 m 'turn' of a folded fit."""
    source = tmp_path / "tight.yaml"
    source.write_text("path: {segments: [{type: straight, length_m: 20}, {type: arc, radius_m: 2.0, "
                      "angle_rad: 1.0}, {type: straight, length_m: 20}]}\nspeed_mps: 3\n")
    with pytest.raises(ScenarioError, match=r"^tight\.yaml: road\.width_m: half the paved width \(3\.5 m\) must be "
                                            r"less than the tightest turn radius of the path \(2\.00 m\) minus 0\.5 m; "
                                            r"the path's radius, not the width, is the cause: R 2\.00 m at s 2\d\.\d m "
                                            r"is tighter than the RCV turns \(R 4\.09 m\)$"):
        build_world(scenario=load_scenario(str(source)), controller="pure-pursuit", plant="mujoco")


def test_the_noisy_hairpin_builds_on_mujoco(tmp_path):
    """The issue's traceback: 'road half width 5.000 m must be smaller than the tightest turn
    radius 4.116 m' from the noisy curvature of a 12 m hairpin."""
    scenario = load_scenario(str(_track_scenario(tmp_path)))
    world = build_world(scenario=scenario, controller="dynamic-2ws", plant="mujoco")
    assert world.warnings == ()
    assert 1.0 / np.max(np.abs(world.path.curvature_1pm)) > 10.5
    world.plant.close()


def test_track_generator_is_seeded_and_sized():
    xy_a, truth = record(HAIRPIN)
    xy_b, _ = record(HAIRPIN)
    assert np.array_equal(xy_a, xy_b)
    step = np.hypot(*np.diff(truth.point_at(np.linspace(0, truth.length_m, len(xy_a))), axis=0).T)
    assert np.median(step) == pytest.approx(0.1, rel=0.01)
    noise = xy_a - truth.point_at(np.linspace(0, truth.length_m, len(xy_a)))
    assert np.std(noise) == pytest.approx(0.025, rel=0.1)
    assert np.max(np.abs(truth.curvature_1pm)) == pytest.approx(1 / 12.0, rel=1e-6)
