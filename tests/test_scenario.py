"""Scenario loading (rcvsim.inputs.scenario): exact error messages for bad keys, values and files;
the registered scenarios carry the thesis's settings (docs/design.md table); --set overrides."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from mpc.params import ParameterError, VehicleParams, load_params_file, load_vehicle_params
from rcvsim.inputs.scenario import (
    CONTROLLER_NAMES,
    DEFAULT_CONTROLLER,
    SCENARIO_DIR,
    default_tunings,
    load_scenario,
    scenario_names,
)
from rcvsim.util.config import ScenarioError

BASE = {
    "name": "tiny",
    "path": {"spacing_m": 0.1, "segments": [{"type": "straight", "length_m": 50.0}]},
    "speed_mps": 5.0,
    "duration_s": 5.0,
    "controllers": {"kinematic-2ws": {"q": [1, 100, 100, 100], "r": [1, 1], "steer_rate_max_radps": 0.12}},
}


def _write(tmp_path: Path, name: str, change=None) -> Path:
    data = copy.deepcopy(BASE)
    if change is not None:
        change(data)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _message(path: Path, **kwargs) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path), **kwargs)
    return str(info.value)


def test_base_scenario_loads(tmp_path):
    scenario = load_scenario(str(_write(tmp_path, "tiny")))
    assert scenario.name == "tiny" and scenario.speed_mps == 5.0
    config = scenario.controller_config("kinematic-2ws")
    assert config.q == (1.0, 100.0, 100.0, 100.0) and config.p is None
    assert (config.ts_s, config.hp, config.hc) == (0.03, 24, 19)   # thesis defaults
    assert (config.ax_max_mps2, config.ax_rate_max_mps3, config.steer_max_rad) == (2.45, 0.9, 0.24)


BAD = [
    pytest.param("badkey", lambda d: d.update(speed=5),
                 "badkey.yaml: speed: unknown key; accepted: name, description, path, surface, road, "
                 "speed_mps, seed, noise, duration_s, equations, start, mpc, controllers, baselines, plant, notes, "
                 "speed_profile, estimator, controller_deadline",
                 id="unknown-top-key"),
    pytest.param("nested", lambda d: d["controllers"]["kinematic-2ws"].update(qq=[1]),
                 "nested.yaml: controllers.kinematic-2ws.qq: unknown key; accepted: q, r, p, "
                 "steer_rate_max_radps, rear_steer_rate_max_radps, hp, hc, ts_s, ax_rate_max_mps3, "
                 "kinematic_point, reference_side_slip, actuator_model, rear_steer_reference, "
                 "rear_counter_phase_fade_mps, reference_side_slip_fade_mps, schedule, steer_rate_by_speed",
                 id="unknown-tuning-key"),
    pytest.param("ratetable", lambda d: d["controllers"]["kinematic-2ws"].update(steer_rate_by_speed=[[0, -0.8]]),
                 "ratetable.yaml: controllers.kinematic-2ws.steer_rate_by_speed: expected a list of [speed_mps, "
                 "rate_radps] pairs, speed_mps >= 0 increasing, rates > 0, got [[0, -0.8]]", id="tuning-rate-table"),
    pytest.param("negative", lambda d: d.update(speed_mps=-3),
                 "negative.yaml: speed_mps: must be > 0, got -3", id="negative-speed"),
    pytest.param("text", lambda d: d.update(speed_mps="fast"),
                 "text.yaml: speed_mps: expected a number, got 'fast'", id="text-speed"),
    pytest.param("weight", lambda d: d["controllers"]["kinematic-2ws"].update(q=[1, 0, 100, 100]),
                 "weight.yaml: controllers.kinematic-2ws.q[1]: must be > 0, got 0", id="zero-weight"),
    pytest.param("count", lambda d: d["controllers"]["kinematic-2ws"].update(q=[1, 100, 100]),
                 "count.yaml: controllers.kinematic-2ws.q: expected 4 weights, got 3", id="weight-count"),
    pytest.param("segment", lambda d: d["path"]["segments"].append({"type": "spiral"}),
                 "segment.yaml: path.segments[1].type: unknown 'spiral'; accepted: straight, arc, clothoid",
                 id="segment-type"),
    pytest.param("controller", lambda d: d["controllers"].update({"magic-2ws": {}}),
                 "controller.yaml: controllers.magic-2ws: unknown controller; accepted: kinematic-2ws, "
                 "dynamic-2ws, kinematic-4ws, dynamic-4ws", id="controller-name"),
    pytest.param("surface", lambda d: d.update(surface={"type": "moon"}),
                 "surface.yaml: surface.type: unknown 'moon'; accepted: flat, inclined_plane, profile, opendrive",
                 id="surface-type"),
    pytest.param("twopaths", lambda d: d["path"].update(uturn={"steer_fraction": 0.4}),
                 "twopaths.yaml: path: needs exactly one of uturn, segments, csv, opendrive", id="two-path-kinds"),
    pytest.param("fraction", lambda d: d.update(path={"uturn": {"steer_fraction": 1.5, "lead_in_m": 10,
                                                                "lead_out_m": 10}}),
                 "fraction.yaml: path.uturn.steer_fraction: must be <= 1, got 1.5", id="steer-fraction"),
    pytest.param("equations", lambda d: d.update(equations="thesis"),
                 "equations.yaml: equations: unknown 'thesis'; accepted: corrected, printed", id="equations"),
]


@pytest.mark.parametrize("name,change,expected", BAD)
def test_bad_scenarios_fail_with_exact_message(name, change, expected, tmp_path):
    assert _message(_write(tmp_path, name, change)) == expected


def test_missing_csv_file_fails_with_exact_message(tmp_path):
    path = _write(tmp_path, "csv", lambda d: d.update(path={"spacing_m": 0.1, "csv": {"file": "nope.csv"}}))
    assert _message(path) == f"csv.yaml: path.csv.file: nope.csv not found (relative to {tmp_path})"


def test_present_csv_file_loads(tmp_path):
    (tmp_path / "track.csv").write_text("x_m,y_m\n0,0\n10,0\n20,1\n30,3\n")
    path = _write(tmp_path, "csv", lambda d: d.update(path={"spacing_m": 0.1, "csv": {"file": "track.csv"}}))
    scenario = load_scenario(str(path))
    assert scenario.path.kind == "csv" and scenario.path.csv_file == (tmp_path / "track.csv").resolve()


def test_missing_scenario_file_and_name(tmp_path):
    assert _message(tmp_path / "absent.yaml") == f"{tmp_path / 'absent.yaml'}: scenario file not found"
    assert _message(Path("nosuch")) == (
        "scenario: unknown 'nosuch'; accepted: " + ", ".join(scenario_names()) + " or a path to a .yaml file")


def test_invalid_yaml_names_the_line(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\nspeed_mps: [1, 2\nduration_s: 3\n")
    assert _message(path) == ("broken.yaml: not valid YAML at line 3, column 11: expected ',' or ']', but got ':' "
                              "(while parsing a flow sequence that starts at line 2)")


@pytest.mark.parametrize("text,expected", [
    ("name: x\n\tspeed_mps: 3\n",
     "t.yaml: not valid YAML at line 2, column 1: a tab, which YAML does not allow here (indent with spaces)"),
    # A quote never closed: the parser stops past the last line; the message says where it began.
    ('name: x\nspeed_mps: "13\n', "t.yaml: not valid YAML at the end of the file: found unexpected end of stream "
                                  "(while scanning a quoted scalar that starts at line 2)"),
    ("", "t.yaml: expected a mapping at the top level (keys such as name, path, speed_mps; see scenarios/sturn.yaml), "
         "got an empty file"),
])
def test_yaml_errors_keep_the_parsers_reason_and_the_right_line(text, expected, tmp_path):
    (tmp_path / "t.yaml").write_text(text)
    assert _message(tmp_path / "t.yaml") == expected


def test_an_existing_file_is_read_as_a_file_not_taken_for_a_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("prose.txt").write_text("We drive the s-turn.\nThen: we stop.\n")
    assert _message(Path("prose.txt")) == ("prose.txt: not valid YAML at line 2, column 5: mapping values are not "
                                           "allowed here; a scenario file is YAML (see scenarios/sturn.yaml)")
    Path("words.txt").write_text("just words\n")
    assert _message(Path("words.txt")) == ("words.txt: expected a mapping at the top level (keys such as name, path, "
                                           "speed_mps; see scenarios/sturn.yaml), got text")
    Path("mine").write_text((SCENARIO_DIR / "sturn.yaml").read_text())
    assert load_scenario("mine").name == "sturn"        # a file without a suffix is read too


def test_common_horizon_error_names_the_mpc_section(tmp_path):
    path = _write(tmp_path, "hc", lambda d: d.update(mpc={"hp": 10, "hc": 12}))
    assert _message(path).startswith("hc.yaml: mpc.hc: ")


def test_cli_help_example_override_loads():
    scenario = load_scenario("sturn", overrides=["mpc.hp=10"])
    config = scenario.controller_config("dynamic-4ws")
    assert config.hp == 10 and config.hc <= 10


def test_overrides_apply_to_the_raw_yaml(tmp_path):
    path = _write(tmp_path, "tiny")
    scenario = load_scenario(str(path), overrides=["speed_mps=8", "mpc.hp=10", "mpc.hc=10",
                                                   "controllers.kinematic-2ws.r=[2, 3]"])
    config = scenario.controller_config("kinematic-2ws")
    assert scenario.speed_mps == 8.0 and (config.hp, config.hc) == (10, 10) and config.r == (2.0, 3.0)
    assert BASE["speed_mps"] == 5.0   # the raw data of the file is not mutated


@pytest.mark.parametrize("override,expected", [
    ("speed", "--set speed: expected KEY=VALUE, e.g. speed_mps=8"),
    ("=3", "--set =3: empty key"),
    ("speed_mps=[1", "--set speed_mps=[1: value is not valid YAML (expected ',' or ']', but got '<stream end>')"),
    ("speed_mps=\t8", "--set speed_mps=\t8: value is not valid YAML (a tab, which YAML does not allow here "
                      "(indent with spaces))"),
    ("speed_mps.x=3", "--set speed_mps.x=3: speed_mps is not a mapping"),
    # A value an override put there is the override's mistake, not the file's (issue 28).
    ("duration_s=abc", "--set duration_s=abc: duration_s: expected a number, got 'abc'"),
    ("mpc.kinematic_point=front",
     "--set mpc.kinematic_point=front: mpc.kinematic_point: unknown 'front'; accepted: cog, rear_axle"),
    ("mpc={hp: 0}", "--set mpc={hp: 0}: mpc.hp: must be >= 1, got 0"),
    ("mpc.reference_step=ceil",
     "--set mpc.reference_step=ceil: mpc.reference_step: unknown 'ceil'; accepted: thesis, interpolated"),
    ("mpc.prediction_side_slip=tyres",
     "--set mpc.prediction_side_slip=tyres: mpc.prediction_side_slip: unknown 'tyres'; accepted: none, steady"),
    ("mpc.reference_residual=all",
     "--set mpc.reference_residual=all: mpc.reference_residual: unknown 'all'; accepted: none, across_path"),
    ("nosuch_key=1", "--set nosuch_key=1: nosuch_key: unknown key; accepted: name, description, path, surface, road, "
                     "speed_mps, seed, noise, duration_s, equations, start, mpc, controllers, baselines, plant, notes, "
                     "speed_profile, estimator, controller_deadline"),
])
def test_bad_overrides_fail_with_exact_message(override, expected, tmp_path):
    assert _message(_write(tmp_path, "tiny"), overrides=[override]) == expected


def test_controllers_the_scenario_does_not_tune_take_the_default_tuning(tmp_path):
    scenario = load_scenario(str(_write(tmp_path, "tiny")))
    defaults = default_tunings()
    config = scenario.controller_config("dynamic-4ws")
    assert config.q == tuple(defaults["dynamic-4ws"]["q"]) and config.r == tuple(defaults["dynamic-4ws"]["r"])
    # The vehicle's own steering rate, not the thesis's 50 kph 0.12 rad/s.
    assert config.steer_rate_max_radps == load_vehicle_params().steer_rate_max_radps
    assert (scenario.tuning_source("dynamic-4ws"), scenario.tuning_source("kinematic-2ws"),
            scenario.tuning_source("stanley")) == ("default", "scenario", "baselines")
    assert scenario.default_controller == "kinematic-2ws"      # the first one the scenario tunes
    with pytest.raises(ScenarioError, match=r"^controller: unknown 'pid'; accepted: "):
        scenario.controller_config("pid")


def test_a_scenario_with_only_a_path_and_a_speed_runs_every_controller(tmp_path):
    source = tmp_path / "bare.yaml"
    source.write_text("path: {segments: [{type: straight, length_m: 20}]}\nspeed_mps: 5\n")
    scenario = load_scenario(str(source))
    assert set(scenario.controllers) == set(CONTROLLER_NAMES)
    assert scenario.default_tuned == frozenset(CONTROLLER_NAMES)
    assert scenario.default_controller == DEFAULT_CONTROLLER
    assert scenario.speed_profile.kind == "constant"


# --- the registered scenarios carry the thesis's settings ------------------------------------

# docs/design.md "Thesis tests": (q, r, steering rate limit) per test and controller.
K, D = (1, 100, 100, 100), (1, 100, 100, 100, 10, 0.1)
THESIS_TUNINGS = {
    "uturn": {"kinematic-2ws": ((1, 2000, 100, 100), (1, 1), 0.15),
              "dynamic-2ws": ((1, 2000, 100, 100, 10, 0.1), (1, 1), 0.14),
              "kinematic-4ws": ((1, 500, 100, 100), (1, 1, 10000), 0.18),
              "dynamic-4ws": ((1, 2000, 100, 100, 10, 0.1), (1, 1, 10000), 0.21)},
    "sturn": {"kinematic-2ws": (K, (1, 1), 0.12), "dynamic-2ws": (D, (1, 1), 0.12),
              "kinematic-4ws": (K, (1, 1, 1), 0.12), "dynamic-4ws": (D, (1, 1, 1), 0.12)},
    "sturn_noisy": {"kinematic-2ws": (K, (1, 1), 0.11), "dynamic-2ws": (D, (1, 1), 0.10),
                    "kinematic-4ws": (K, (1, 1, 1000), 0.10), "dynamic-4ws": (D, (1, 1, 1), 0.12)},
    "downhill_uturn": {"kinematic-2ws": (K, (1, 1), 0.12), "dynamic-2ws": (D, (1, 1), 0.12),
                       "kinematic-4ws": (K, (1, 1, 1), 0.12), "dynamic-4ws": (D, (1, 1, 1), 0.12)},
}


def test_every_registered_scenario_loads():
    names = scenario_names()
    assert set(names) >= {"uturn", "uturn_clothoid", "sturn", "sturn_noisy", "downhill_uturn",
                          "rcv_track_10kph", "rcv_track_15kph"}
    for name in names:
        scenario = load_scenario(name)
        assert scenario.description and scenario.controllers


@pytest.mark.parametrize("scenario_name", list(THESIS_TUNINGS))
def test_thesis_scenarios_use_the_thesis_settings(scenario_name):
    scenario = load_scenario(scenario_name)
    assert scenario.speed_mps == pytest.approx(13.89)
    assert set(scenario.controllers) == set(CONTROLLER_NAMES)
    assert scenario.noise.enabled == (scenario_name == "sturn_noisy")
    if scenario_name == "uturn":
        assert scenario.path.uturn["steer_fraction"] == 0.45 and scenario.path.uturn["transition_m"] == 0.0
    for name, (q, r, rate) in THESIS_TUNINGS[scenario_name].items():
        config = scenario.controller_config(name)
        assert (config.q, config.r, config.p) == (q, r, None), name
        assert config.steer_rate_max_radps == rate, name
        assert (config.ts_s, config.hp, config.hc) == (0.03, 24, 19), name
        assert (config.ax_max_mps2, config.ax_rate_max_mps3, config.steer_max_rad) == (2.45, 0.9, 0.24), name


@pytest.mark.parametrize("scenario_name,speed", [("rcv_track_10kph", 2.778), ("rcv_track_15kph", 4.167)])
def test_real_vehicle_scenarios_use_section_4_7_settings(scenario_name, speed):
    scenario = load_scenario(scenario_name)
    config = scenario.controller_config("kinematic-2ws")
    assert scenario.speed_mps == pytest.approx(speed, abs=1e-3)
    assert (config.ts_s, config.hp, config.hc) == (0.05, 5, 4)
    assert config.q == (1, 1, 5, 5) and config.r == (1, 1) and config.steer_rate_max_radps == 0.48
    assert scenario.start_lateral_offset_m == 3.0


def test_sturn_noisy_uses_table_4_1_noise():
    noise = load_scenario("sturn_noisy").noise
    assert noise.enabled and noise.rtk_m == 0.025
    assert dict(noise.sigma) == {"vx_mps": 0.1, "yaw_rad": 0.018, "x_m": 0.015, "y_m": 0.015,
                                 "vy_mps": 0.1, "yaw_rate_radps": 0.018}


# --- the vehicle parameter file (mpc.params), the other YAML the runs read ---------------------

def test_parameter_file_is_table_3_1(params):
    """Table 3.1 values; the bicycle plant's mass is m + mj = 625 kg as printed in eq 4.2."""
    assert (params.mass_kg, params.unsprung_mass_kg, params.yaw_inertia_kgm2) == (600.0, 25.0, 1181.0)
    assert (params.cornering_stiffness_front_npr, params.cornering_stiffness_rear_npr) == (50000.0, 50000.0)
    assert (params.lf_m, params.lr_m, params.wheelbase_m, params.thesis_mass_kg) == (1.1, 0.9, 2.0, 625.0)
    assert (params.rolling_resistance_coeff, params.frontal_area_m2, params.drag_coefficient) == (0.0175, 2.25, 1.3)
    assert (params.steer_max_rad, params.steer_rate_max_radps) == (0.24, 0.8)


@pytest.mark.parametrize("change,expected", [
    (lambda v: v.update(masss=1.0), "vehicle.masss: unknown parameter; accepted: mass_kg, unsprung_mass_kg, "
     "yaw_inertia_kgm2, cornering_stiffness_front_npr, cornering_stiffness_rear_npr, lf_m, lr_m, "
     "rolling_resistance_coeff, frontal_area_m2, drag_coefficient, steer_max_rad, steer_rate_max_radps, "
     "air_density_kgpm3, gravity_mps2, track_width_m, cog_height_m, wheel_radius_m, width_m"),
    (lambda v: v.pop("lf_m"), "vehicle.lf_m: missing parameter"),
    (lambda v: v.update(lf_m=-1.0), "vehicle.lf_m: must be a positive finite number, got -1.0"),
    (lambda v: v.update(lf_m=True), "vehicle.lf_m: expected a number, got True"),
], ids=["unknown", "missing", "negative", "bool"])
def test_bad_vehicle_parameters_fail_with_exact_message(change, expected):
    vehicle = dict(load_params_file()["vehicle"])
    change(vehicle)
    with pytest.raises(ParameterError) as info:
        VehicleParams.from_mapping(vehicle)
    assert str(info.value) == expected


def test_bad_parameter_files_fail_with_exact_message(tmp_path):
    with pytest.raises(ParameterError) as info:
        load_vehicle_params(tmp_path / "absent.yaml")
    assert str(info.value) == f"{tmp_path / 'absent.yaml'}: cannot read parameter file (No such file or directory)"
    no_section = tmp_path / "novehicle.yaml"
    no_section.write_text("mujoco: {}\n")
    with pytest.raises(ParameterError) as info:
        load_vehicle_params(no_section)
    assert str(info.value) == f"{no_section}: missing section 'vehicle'"


_DYNAMIC_TUNING = {"q": [1, 100, 100, 100, 10, 0.1], "r": [1, 1, 1], "steer_rate_max_radps": 0.12}


def test_actuator_model_defaults_to_none_and_lag_applies_to_every_mpc(tmp_path):
    path = _write(tmp_path, "lag", lambda d: d["controllers"].update({"dynamic-4ws": dict(_DYNAMIC_TUNING)}))
    plain = load_scenario(str(path))
    assert {plain.controller_config(n).actuator_model for n in ("kinematic-2ws", "dynamic-4ws")} == {"none"}
    lagged = load_scenario(str(path), overrides=["mpc.actuator_model=lag"])
    # The kinematic MPCs take it too (mpc.kinematic_lag).
    assert lagged.controller_config("kinematic-2ws").actuator_model == "lag"
    assert lagged.controller_config("dynamic-4ws").actuator_model == "lag"
    one = load_scenario(str(path), overrides=["controllers.dynamic-4ws.actuator_model=lag"])
    assert one.controller_config("dynamic-4ws").actuator_model == "lag"
    # Every registered scenario keeps the thesis's models in its own tunings; the default
    # tunings (assets/rcv/tuning.yaml) predict the lags, unless mpc.actuator_model is stated.
    for name in scenario_names():
        scenario = load_scenario(name)
        own = [n for n in scenario.controllers if scenario.tuning_source(n) == "scenario"]
        assert {scenario.controller_config(n).actuator_model for n in own} <= {"none"}
        assert {scenario.controller_config(n).actuator_model for n in scenario.controllers
                if n not in own} <= {"lag"}
    assert plain.controller_config("dynamic-2ws").actuator_model == "lag"       # a default tuning
    assert load_scenario(str(path), overrides=["mpc.actuator_model=none"]).controller_config(
        "dynamic-2ws").actuator_model == "none"
    # ... and combines with delay compensation (the lag states are predicted through the delay).
    compensated = load_scenario(str(path), overrides=["mpc.delay_compensation=predict"])
    assert compensated.controller_config("dynamic-2ws").actuator_model == "lag"
    assert compensated.controller_config("dynamic-2ws").delay_compensation == "predict"


@pytest.mark.parametrize("override,expected", [
    ("mpc.actuator_model=servo", "--set mpc.actuator_model=servo: mpc.actuator_model: unknown 'servo'; "
                                 "accepted: none, lag"),
    ("controllers.kinematic-2ws.actuator_model=servo",
     "--set controllers.kinematic-2ws.actuator_model=servo: controllers.kinematic-2ws.actuator_model: "
     "unknown 'servo'; accepted: none, lag"),
])
def test_bad_actuator_models_fail_with_exact_message(override, expected, tmp_path):
    assert _message(_write(tmp_path, "tiny"), overrides=[override]) == expected


def test_lag_model_needs_the_corrected_equations(tmp_path):
    path = _write(tmp_path, "printed", lambda d: (d.update(equations="printed"),
                                                  d["controllers"].update({"dynamic-4ws": dict(_DYNAMIC_TUNING)})))
    assert _message(path, overrides=["mpc.actuator_model=lag"]) == (
        "--set mpc.actuator_model=lag: mpc.actuator_model: 'lag' needs the corrected equations (equations: corrected)")


def test_on_the_bicycle_plant_a_default_tuned_dynamic_mpc_predicts_no_lag(tmp_path):
    """The default tunings predict the MuJoCo car's lags; the bicycle plant has none, and there
    the lag model drove dynamic-2ws into a rate-limit cycle (rcvsim.pipeline.session._without_absent_lags)."""
    from rcvsim.pipeline.session import build_world

    path = tmp_path / "plain.yaml"
    path.write_text("path: {segments: [{type: straight, length_m: 30}]}\nspeed_mps: 5\n")
    for name, expected in (("dynamic-2ws", "none"), ("dynamic-4ws", "none"), ("kinematic-2ws", "lag")):
        world = build_world(scenario=load_scenario(str(path)), controller=name, plant="bicycle")
        assert world.controller.config.actuator_model == expected, name
    stated = build_world(scenario=load_scenario(str(path), overrides=["mpc.actuator_model=lag"]),
                         controller="dynamic-2ws", plant="bicycle")
    assert stated.controller.config.actuator_model == "lag"


def test_a_tunings_steer_rate_table_applies_and_a_stated_mpc_table_wins(tmp_path):
    table = [[15, 0.8], [25, 0.3]]
    tuned = _write(tmp_path, "tuned", lambda d: d["controllers"]["kinematic-2ws"].update(steer_rate_by_speed=table))
    assert load_scenario(str(tuned)).controllers["kinematic-2ws"].steer_rate_by_speed == ((15.0, 0.8), (25.0, 0.3))
    stated = load_scenario(str(tuned), overrides=["mpc.steer_rate_by_speed=[[0, 0.5]]"])
    assert stated.controllers["kinematic-2ws"].steer_rate_by_speed == ((0.0, 0.5),)
    assert load_scenario(str(_write(tmp_path, "plain"))).controllers["kinematic-2ws"].steer_rate_by_speed is None
