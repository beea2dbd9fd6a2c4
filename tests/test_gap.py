"""rcvsim.studies.gap's verdicts and attributions (issue 22 item 6), on made-up rows, and the reading of
downhill_uturn, whose hairpin needs 10.46 m/s² at 13.89 m/s against μg = 8.83 m/s²."""

from __future__ import annotations

import pytest

from rcvsim.inputs.scenario import load_scenario
from rcvsim.studies.gap import (
    AT_LIMIT_SHARE,
    SAME_PATH_M,
    VARIANTS,
    effects,
    has_delay,
    path_verdict,
    reading,
    run_friction_verdict,
)

_METRIC_VALUES = {"max_deviation_m": 0.05, "rms_deviation_m": 0.01, "max_deviation_after_capture_m": 0.05,
                  "max_abs_ay_mps2": 5.0, "rms_steer_rate_front_radps": 0.02, "rms_steer_rate_rear_radps": None}


def _row(plant, variant, *, covered_m, status="completed", eps=0.05, ay=5.0, friction="within"):
    return {"controller": "dynamic-2ws", "plant": plant, "variant": variant, "status": status,
            "status_reason": "", **_METRIC_VALUES, "max_deviation_m": eps, "max_abs_ay_mps2": ay,
            "friction": friction, "path_covered_m": covered_m, "simulated_time_s": 30.0}


def test_run_friction_verdicts():
    assert run_friction_verdict(5.0, friction_limit_mps2=8.83) == "within"
    assert run_friction_verdict(AT_LIMIT_SHARE * 8.83, friction_limit_mps2=8.83) == "at the limit"
    assert run_friction_verdict(10.5, friction_limit_mps2=8.83) == "beyond"
    assert run_friction_verdict(float("nan"), friction_limit_mps2=8.83) == "n/a"


def test_path_verdict_uses_the_profiles_demand_when_there_is_one():
    budget = {"required_lateral_accel_mps2": 10.46, "friction_limit_mps2": 8.83}
    assert path_verdict(budget, speed_mps=13.89)["beyond_friction"] is True
    profiled = {**budget, "speed_profile": "limit", "profile_required_lateral_accel_mps2": 4.4}
    verdict = path_verdict(profiled, speed_mps=13.89)
    assert verdict["speed_profile"] and not verdict["beyond_friction"]
    assert verdict["required_at_top_speed_mps2"] == 10.46


def test_effects_only_between_runs_on_the_same_path():
    rows = [_row("bicycle", "plain", covered_m=337.3), _row("mujoco", "plain", covered_m=337.3 - SAME_PATH_M / 2),
            _row("bicycle", "lag", covered_m=337.3), _row("mujoco", "lag", covered_m=249.3, status="off_road")]
    by_change = {e["change"]: e for e in effects(rows)}
    assert by_change["plant bicycle → mujoco (plain)"]["attribution"] == "model-plant gap"
    assert by_change["plant bicycle → mujoco (plain)"]["max_deviation_m"] == [0.05, 0.05]
    assert by_change["prediction plain → lag (bicycle)"]["attribution"] == "prediction"
    for change in ("plant bicycle → mujoco (lag)", "prediction plain → lag (mujoco)"):
        effect = by_change[change]
        assert not effect["comparable"] and effect["attribution"] == "not comparable"
        assert effect["max_deviation_m"] is None and effect["path_covered_m"][1] == 249.3


def test_on_a_path_beyond_friction_nothing_is_attributed_to_the_model():
    rows = [_row("bicycle", "plain", covered_m=337.3, ay=10.5, friction="beyond"),
            _row("mujoco", "plain", covered_m=337.0, eps=5.1, ay=9.0, friction="at the limit"),
            _row("bicycle", "lag", covered_m=337.3, ay=10.5, friction="beyond"),
            _row("mujoco", "lag", covered_m=249.3, status="off_road")]
    attributions = {e["change"]: e["attribution"] for e in effects(rows, path_beyond_friction=True)}
    assert "model-plant gap" not in attributions.values()
    assert attributions == {"plant bicycle → mujoco (plain)": "friction", "plant bicycle → mujoco (lag)": "friction",
                            "prediction plain → lag (bicycle)": "prediction",
                            "prediction plain → lag (mujoco)": "friction"}


def test_delay_variants_run_only_with_a_delay():
    assert {v.name for v in VARIANTS if v.needs_delay} == {"predict", "lag+predict"}
    assert not has_delay(load_scenario("sturn"))
    assert has_delay(load_scenario("sturn", overrides=["noise.actuation_delay_s=0.05"]))
    assert has_delay(load_scenario("sturn", overrides=["noise.latency_s=0.1"]))


@pytest.mark.slow
def test_gap_downhill_uturn_says_beyond_friction_and_blames_no_model(tmp_path):
    """Issue 22's acceptance, on one MPC (the statement is the path's, not an MPC's)."""
    from rcvsim.studies.gap import run_gap

    report = run_gap(scenario_name="downhill_uturn", out_dir=tmp_path, controllers=["dynamic-2ws"])
    path = report["path"]
    assert path["beyond_friction"] and path["required_lateral_accel_mps2"] == pytest.approx(10.46, abs=0.01)
    assert path["friction_limit_mps2"] == pytest.approx(8.83, abs=0.01)
    assert "the path is beyond friction" in report["reading"]
    assert "nothing is attributed to the model" in report["reading"]
    assert all(e["attribution"] != "model-plant gap" for e in report["effects"])
    text = (tmp_path / "gap.md").read_text()
    assert text.splitlines()[2] == report["reading"]


def test_reading_of_a_path_within_friction_names_the_gap():
    report = {"path": {"speed_mps": 13.89, "speed_profile": False, "required_lateral_accel_mps2": 4.0,
                       "friction_limit_mps2": 8.83, "beyond_friction": False},
              "rows": [_row("bicycle", "plain", covered_m=300.0), _row("mujoco", "plain", covered_m=300.0, eps=0.2)],
              "skipped_variants": ["predict", "lag+predict"]}
    report["effects"] = effects(report["rows"])
    text = reading(report)
    assert text.startswith("At 13.89 m/s the path needs 4.00 m/s² of lateral acceleration, 45% of μg (8.83 m/s²): "
                           "within friction")
    assert "dynamic-2ws's plant bicycle → mujoco (plain): 0.050 → 0.200 m" in text
    assert "Not run: predict, lag+predict" in text
