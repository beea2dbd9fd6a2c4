"""Slow acceptance of recorded roads: default tunings on tracks they were not chosen on, and the
thesis's downhill u-turn made feasible by the speed profile (`make test-slow`)."""

from __future__ import annotations

import pytest

from mpc.baselines import BASELINE_NAMES
from rcvsim.inputs.scenario import load_scenario
from rcvsim.paths.track_generator import CHECK_TRACKS, DEVIATION_LIMIT_M, LOGGER_TRACKS, scenario_text, write_track
from rcvsim.pipeline.session import simulate

pytestmark = pytest.mark.slow

MPCS = ("kinematic-2ws", "dynamic-2ws", "kinematic-4ws", "dynamic-4ws")


@pytest.mark.parametrize("plant", ["bicycle", "mujoco"])
@pytest.mark.parametrize("speed_mps", [5.0, 10.0])
@pytest.mark.parametrize("track", CHECK_TRACKS[:2], ids=lambda s: s.name)
def test_default_tunings_hold_on_tracks_they_were_not_chosen_on(tmp_path, track, speed_mps, plant):
    csv_path = write_track(track, tmp_path / f"{track.name}.csv")
    source = tmp_path / f"{track.name}.yaml"
    source.write_text(scenario_text(track, csv_name=csv_path.name, speed_mps=speed_mps))
    scenario = load_scenario(str(source))
    for controller in MPCS:
        m = simulate(scenario=scenario, controller=controller, plant=plant).metrics
        assert m["status"] == "completed" and not m["left_lane"], (controller, m["status"])
        assert m["max_deviation_m"] <= DEVIATION_LIMIT_M[plant], (controller, m["max_deviation_m"])


@pytest.mark.parametrize("plant", ["bicycle", "mujoco"])
@pytest.mark.parametrize("speed_mps", [5.0, 10.0])
@pytest.mark.parametrize("track", LOGGER_TRACKS, ids=lambda s: s.name)
def test_every_controller_completes_on_recordings_as_loggers_write_them(tmp_path, track, speed_mps, plant):
    """Issue 21's acceptance: on logger-fault recordings (radius >= 10 m) every MPC and both
    baselines complete in their lane on both plants at 5 and 10 m/s with the defaults; MPC ε
    within the plant's limit."""
    csv_path = write_track(track, tmp_path / f"{track.name}.csv")
    source = tmp_path / f"{track.name}.yaml"
    source.write_text(scenario_text(track, csv_name=csv_path.name, speed_mps=speed_mps))
    scenario = load_scenario(str(source))
    for controller in (*MPCS, *BASELINE_NAMES):
        m = simulate(scenario=scenario, controller=controller, plant=plant).metrics
        assert m["status"] == "completed" and not m["left_lane"], (controller, m["status"], m["status_reason"])
        if controller in MPCS:
            assert m["max_deviation_m"] <= DEVIATION_LIMIT_M[plant], (controller, m["max_deviation_m"])


def test_downhill_uturn_with_the_limit_profile_completes_on_mujoco():
    scenario = load_scenario("downhill_uturn", overrides=["speed_profile.kind=limit"])
    m = simulate(scenario=scenario, controller="dynamic-4ws", plant="mujoco").metrics
    assert m["status"] == "completed" and m["max_deviation_m"] <= 0.3
    assert m["beyond_friction_limit"] and not m["profile_beyond_friction_limit"]
    thesis = simulate(scenario=load_scenario("downhill_uturn"), controller="dynamic-4ws", plant="mujoco").metrics
    assert thesis["status"] == "off_road" and thesis["beyond_friction_limit"]
