"""Scenario bounds (rcvsim.inputs.bounds): the vehicle's limits from params.yaml, the documented
table (docs/bounds.md) equal to the code's, every row enforced with its exact message."""

from __future__ import annotations

from pathlib import Path

import pytest

from mpc.params import load_vehicle_limits
from rcvsim.inputs.bounds import bounds_markdown, scenario_bounds
from rcvsim.inputs.scenario import SCENARIO_DIR, load_scenario, scenario_names
from rcvsim.util.config import ScenarioError
from rcvsim.util.numbers import cut

DOC = Path(__file__).resolve().parent.parent / "docs" / "bounds.md"
CONTROLLER = "dynamic-4ws"   # tuned in sturn.yaml
WEIGHTS = {"q": 6, "p": 6, "r": 3}


def _message(overrides) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario("sturn", overrides=overrides)
    return str(info.value)


def test_vehicle_limits_come_from_params_yaml():
    limits = load_vehicle_limits()
    assert (limits.steer_max_rad, limits.steer_rate_max_radps) == (0.24, 0.8)
    # 4 motors x 300 N m / 0.3 m wheel / 600 kg.
    assert limits.motor_ax_max_mps2 == pytest.approx(4 * 300 / 0.3 / 600)
    assert limits.physics_timestep_s == 0.005


def test_the_documented_table_is_the_codes():
    assert DOC.read_text() == bounds_markdown()


def test_readme_links_the_table():
    assert "docs/bounds.md" in (DOC.parent.parent / "README.md").read_text()


def _yaml(value: float) -> str:
    """A float as YAML 1.1 reads it (PyYAML needs the dot and the exponent sign)."""
    return f"{value:.17e}" if isinstance(value, float) else str(value)


def _override(field: str, value: float) -> list[str]:
    """--set items that put `value` into the (table-notation) field of sturn's dynamic-4ws."""
    field = field.replace("<c>", CONTROLLER)
    if field.endswith("[i]"):
        key = field[:-3]
        values = [1.0] * WEIGHTS[key.rsplit(".", 1)[1]]
        values[0] = value
        return [f"{key}=[{', '.join(_yaml(v) for v in values)}]"]
    if field.endswith(".hc") or field.endswith("failure_streak_max"):
        # Only the hp <= 100 bound can bind: set hp to its maximum.
        hp = "mpc.hp" if field.startswith("mpc.") else f"{field.rsplit('.', 1)[0]}.hp"
        return [f"{hp}=100", f"{field}={value}"]
    if field.startswith("noise."):
        return ["noise.enabled=true", f"{field}={_yaml(value)}"]
    return [f"{field}={_yaml(value)}"]


def _blame(field: str, value: float) -> str:
    """What a bound's message starts with: the `--set` that put the value there (issue 28)."""
    return f"--set {cut(_override(field, value)[-1])}"


def _rows():
    for bound in scenario_bounds(load_vehicle_limits()).values():
        for field in bound.fields:
            yield pytest.param(bound, field, id=field)


@pytest.mark.parametrize("bound,field", list(_rows()))
def test_every_row_is_enforced_with_its_exact_message(bound, field):
    where = field.replace("<c>", CONTROLLER)
    if bound.integer:
        above = int(bound.maximum) + 1
        if where.endswith(".hc") or where.endswith("failure_streak_max"):
            # hc and the streak are bounded by hp first (the relative rows).
            message = _message(_override(field, above))
            assert message.endswith(f"<= hp (100), got {above}")
            return
        assert _message(_override(field, above)) == (
            f"{_blame(field, above)}: {where}: must be <= {bound.maximum:g} ({bound.why_max}), got {above}")
        return
    above = bound.maximum * 1.5 if bound.maximum > 0 else bound.maximum + 1.0
    where_written = where.replace("[i]", "[0]")
    assert _message(_override(field, above)) == (
        f"{_blame(field, above)}: {where_written}: must be <= {bound.maximum:g} ({bound.why_max}), got {above:g}")
    # The value at the maximum is accepted.
    load_scenario("sturn", overrides=_override(field, bound.maximum))
    if bound.minimum != 0.0:
        below = bound.minimum * 1.5 if bound.minimum < 0 else bound.minimum / 2
        reason = bound.why_max if bound.why_min == "same reason" else bound.why_min
        assert _message(_override(field, below)) == (
            f"{_blame(field, below)}: {where_written}: must be >= {bound.minimum:g} ({reason}), got {below:g}")


@pytest.mark.parametrize("override,expected", [
    ("controllers.dynamic-2ws.steer_rate_max_radps=5",
     "--set controllers.dynamic-2ws.steer_rate_max_radps=5: controllers.dynamic-2ws.steer_rate_max_radps: "
     "must be <= 0.8 (vehicle steer_rate_max_radps, params.yaml), got 5"),
    ("mpc.steer_max_rad=0.3", "--set mpc.steer_max_rad=0.3: mpc.steer_max_rad: must be <= 0.24 (vehicle "
                              "steer_max_rad, params.yaml), got 0.3"),
    ("controllers.dynamic-4ws.ts_s=5",
     "--set controllers.dynamic-4ws.ts_s=5: controllers.dynamic-4ws.ts_s: must be <= 1 (the prediction models are "
     "forward Euler; at 1 s a step spans 14 m at 50 kph), got 5"),
    ("mpc.ts_s=0.001", "--set mpc.ts_s=0.001: mpc.ts_s: must be >= 0.005 (one MuJoCo physics step, params.yaml "
                       "mujoco.timestep_s), got 0.001"),
    ("mpc.hp=200", "--set mpc.hp=200: mpc.hp: must be <= 100 (QP cost grows ~hp^3: dynamic-4ws median step 6 ms at "
                   "hp = hc = 50, 89 ms at 100, 0.5 s at 200), got 200"),
    ("mpc.ax_max_mps2=7", "--set mpc.ax_max_mps2=7: mpc.ax_max_mps2: must be <= 6.66667 (vehicle motors: "
                          "4 x 300 N m / 0.3 m / 600 kg = 6.67 m/s^2, params.yaml; also <= road.friction x g), got 7"),
    ("road.width_m=1000000", "--set road.width_m=1000000: road.width_m: must be <= 50 (twice a six-lane motorway), "
                             "got 1e+06"),
])
def test_issue_10_examples(override, expected):
    assert _message([override]) == expected


def test_ax_limit_follows_the_road_friction():
    assert _message(["road.friction=0.2", "mpc.ax_max_mps2=2.45"]) == (
        "--set mpc.ax_max_mps2=2.45: mpc.ax_max_mps2: must be <= 1.962 (road.friction 0.2 x g = 1.96 m/s^2, "
        "less than the motors give), got 2.45")
    load_scenario("sturn", overrides=["road.friction=0.3", "mpc.ax_max_mps2=2.45"])


def test_huge_weights_are_refused():
    assert _message(["controllers.dynamic-4ws.q=[1.0e+300, 1, 1, 1, 1, 1]"]).startswith(
        "--set controllers.dynamic-4ws.q=[1.0e+300, 1, 1, 1, 1, 1]: controllers.dynamic-4ws.q[0]: must be <= 1e+08 (")


def test_start_offset_is_relative_to_the_road():
    assert _message(["start.lateral_offset_m=5"]) == (
        "--set start.lateral_offset_m=5: start.lateral_offset_m: must put the car on the road, |offset| < 5 m "
        "(road.width_m / 2 + road.shoulder_m), got 5")


@pytest.mark.parametrize("name", scenario_names())
def test_every_shipped_scenario_is_within_the_bounds(name):
    assert (SCENARIO_DIR / f"{name}.yaml").is_file()
    load_scenario(name)
