"""Issue 22 with the default tunings, on generated tracks they were not chosen on
(rcvsim.paths.track_generator URBAN_CHECK, HIGHWAY_CHECK):

* 4WS that earns its axle: on an urban course of 90-degree corners at R 8-12 m at 5 m/s each
  4WS MPC's max ε is at least 25 % below its 2WS twin's, with the rear steering within 0.24 rad.
* The kinematic MPCs at 25 m/s on a highway of R 200-400 m complete in their lane with no
  steering oscillation above 0.02 rad after the first curve (they cycled and left the lane
  from 17-21 m/s on before the speed schedule).
* A kinematic MPC whose reference asks more than its model holds to is warned of in one line.

Bicycle plant here; the MuJoCo runs are marked slow. The measured values are in
docs/four_wheel_steering.md; the margins below are wide against the solver tolerance
(OSQP eps 1e-5 moves ε by < 1 mm): the gains measured are 60-90 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from rcvsim.inputs.scenario import load_scenario
from rcvsim.paths.track_generator import HIGHWAY_CHECK, URBAN_CHECK, first_bend_end_m, scenario_text, write_track
from rcvsim.pipeline.session import model_validity_warnings, simulate
from rcvsim.review.oscillation import STEERING_OSC_BAND_HZ as OSC_BAND_HZ
from rcvsim.review.oscillation import STEERING_OSC_LIMIT_RAD as OSC_LIMIT_RAD
from rcvsim.review.oscillation import dominant_oscillation

GAIN_MIN = 0.25      # issue 22: the 4WS MPC's max ε at least 25 % below its 2WS twin's

STEER_MAX_RAD = 0.24


def _scenario(spec, speed_mps, tmp_path):
    csv_path = write_track(spec, tmp_path / f"{spec.name}.csv")
    path = tmp_path / f"{spec.name}.yaml"
    path.write_text(scenario_text(spec, csv_name=csv_path.name, speed_mps=speed_mps))
    return load_scenario(str(path))


def _corner_gain(plant, model, tmp_path):
    scenario = _scenario(URBAN_CHECK[0], 5.0, tmp_path)
    two, four = (simulate(scenario=scenario, controller=f"{model}-{s}", plant=plant) for s in ("2ws", "4ws"))
    for result in (two, four):
        assert result.status == "completed" and not result.metrics["left_lane"]
    rear = four.trace.column("cmd_steer_rear_rad")
    assert np.max(np.abs(rear)) <= STEER_MAX_RAD
    assert np.max(np.abs(rear)) > 0.05        # it steers: the corner needs ~0.05 rad of it
    return 1.0 - four.metrics["max_deviation_m"] / two.metrics["max_deviation_m"]


@pytest.mark.parametrize("model", ["kinematic", "dynamic"])
def test_4ws_beats_2ws_in_tight_corners_on_the_bicycle_plant(model, tmp_path):
    assert _corner_gain("bicycle", model, tmp_path) >= GAIN_MIN


@pytest.mark.slow
@pytest.mark.parametrize("model", ["kinematic", "dynamic"])
def test_4ws_beats_2ws_in_tight_corners_on_mujoco(model, tmp_path):
    assert _corner_gain("mujoco", model, tmp_path) >= GAIN_MIN


def _highway(plant, controller, tmp_path):
    spec = HIGHWAY_CHECK[0]
    scenario = _scenario(spec, 25.0, tmp_path)
    result = simulate(scenario=scenario, controller=controller, plant=plant)
    assert result.status == "completed" and not result.metrics["left_lane"]
    trace = result.trace
    after = trace.column("path_s_m") > first_bend_end_m(spec)
    error = trace.column("cmd_steer_front_rad") - trace.column("ref_steer_front_rad")
    _, amplitude = dominant_oscillation(error[after], ts_s=scenario.controller_config(controller).ts_s,
                                        band_hz=OSC_BAND_HZ)
    assert amplitude <= OSC_LIMIT_RAD
    assert float(np.max(trace.column("vx_mps"))) > 23.0     # it really drove fast


def test_kinematic_2ws_holds_25_mps_on_a_highway_on_the_bicycle_plant(tmp_path):
    _highway("bicycle", "kinematic-2ws", tmp_path)


@pytest.mark.slow
def test_kinematic_4ws_holds_25_mps_on_a_highway_on_the_bicycle_plant(tmp_path):
    _highway("bicycle", "kinematic-4ws", tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["kinematic-2ws", "dynamic-2ws", "kinematic-4ws", "dynamic-4ws"])
def test_every_mpc_holds_25_mps_on_a_highway_on_mujoco(controller, tmp_path):
    _highway("mujoco", controller, tmp_path)


def test_a_kinematic_mpc_beyond_its_model_is_warned_of_in_one_line():
    from mpc.params import load_vehicle_params
    from rcvsim.inputs.scenario import load_scenario as load
    from rcvsim.loop.world import make_path
    from rcvsim.paths.speed_profile import constant_profile

    scenario = load("uturn")          # R 18.4 m at 13.89 m/s, constant speed: 10.5 m/s²
    params = load_vehicle_params()
    path = make_path(scenario, params)
    profile = constant_profile(path, speed_mps=scenario.speed_mps)
    warned = model_validity_warnings(controller="kinematic-2ws", path=path, profile=profile,
                                     friction=0.9, gravity_mps2=9.81)
    assert len(warned) == 1 and "\n" not in warned[0]
    assert "holds to ay 4.4 m/s²" in warned[0] and "to 9.0 m/s" in warned[0]
    assert model_validity_warnings(controller="dynamic-2ws", path=path, profile=profile, friction=0.9,
                                   gravity_mps2=9.81) == []
    slow = constant_profile(path, speed_mps=8.0)
    assert model_validity_warnings(controller="kinematic-2ws", path=path, profile=slow, friction=0.9,
                                   gravity_mps2=9.81) == []
