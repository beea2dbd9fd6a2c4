"""Defaults are stated once, on the dataclasses' fields (issue 25): the scenario parser takes
them from there, so a scenario that states nothing parses to exactly the fields' defaults, and
the `road:` section's and the baselines' defaults are those of the classes they feed."""

from __future__ import annotations

import dataclasses

from mpc.baselines import BaselineConfig
from mpc.controller import MpcConfig
from rcvsim.estimation.config import ChannelSpec
from rcvsim.inputs.deadline import DeadlineSpec
from rcvsim.inputs.scenario import NoiseSpec, PathSpec, RoadSpec, Scenario, scenario_from_mapping
from rcvsim.paths.speed_profile import SpeedProfileSpec
from rcvsim.road.road import Road

# The tuning states only what an MpcConfig needs without a default.
TUNED = {"q": [1, 100, 100, 100, 10, 0.1], "r": [1, 1], "steer_rate_max_radps": 0.5}
BARE = {"path": {"segments": [{"type": "straight", "length_m": 50.0}]}, "speed_mps": 5.0,
        "controllers": {"dynamic-2ws": TUNED}}


def _field_default(cls, name: str):
    field = next(f for f in dataclasses.fields(cls) if f.name == name)
    return field.default_factory() if field.default is dataclasses.MISSING else field.default


def test_a_bare_scenario_gets_every_mpc_default_of_mpc_config():
    config = scenario_from_mapping(BARE, source_name="bare.yaml").controllers["dynamic-2ws"]
    for field in dataclasses.fields(MpcConfig):
        if field.name in TUNED:
            continue
        assert getattr(config, field.name) == _field_default(MpcConfig, field.name), field.name


def test_a_bare_scenario_gets_the_other_sections_defaults():
    scenario = scenario_from_mapping(BARE, source_name="bare.yaml")
    assert scenario.road == RoadSpec()
    assert scenario.noise == NoiseSpec()
    assert scenario.noise.channels == ChannelSpec()
    assert scenario.speed_profile == SpeedProfileSpec()
    assert scenario.controller_deadline == DeadlineSpec()
    assert scenario.estimator == _field_default(Scenario, "estimator")
    # The baselines get the MPCs' period and limits, which are BaselineConfig's defaults too.
    assert scenario.baselines == BaselineConfig()


def test_a_bare_csv_path_gets_path_spec_defaults(tmp_path):
    (tmp_path / "track.csv").write_text("x,y\n" + "".join(f"{i},0\n" for i in range(60)))
    data = {**BARE, "path": {"csv": {"file": "track.csv"}}}
    path = scenario_from_mapping(data, source_name=str(tmp_path / "bare.yaml")).path
    for name in ("csv_columns", "csv_conditioning", "csv_noise_m", "csv_closed", "csv_refine", "heading_window"):
        assert getattr(path, name) == _field_default(PathSpec, name), name


def test_the_road_section_and_the_baselines_default_to_the_classes_they_feed():
    for name in ("width_m", "shoulder_m", "friction"):
        assert _field_default(RoadSpec, name) == _field_default(Road, name), name
    for name in ("ts_s", "ax_max_mps2", "ax_rate_max_mps3", "steer_max_rad", "steer_rate_max_radps"):
        assert _field_default(BaselineConfig, name) == _field_default(MpcConfig, name), name
