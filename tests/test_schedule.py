"""Weights scheduled by speed (mpc.schedule): interpolation, validation with one-line errors
naming the breakpoint, the YAML form in a tuning, and the controller using the weights at the
measured speed (its QP equals one built with those weights fixed)."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from mpc.condensed import QpBuilder
from mpc.controller import ConfigError, MpcConfig
from mpc.schedule import Breakpoint, ScheduleError, WeightSchedule, schedule_from_mapping
from rcvsim.inputs.scenario import load_scenario
from rcvsim.util.config import ScenarioError

Q, R = (1.0, 30.0, 10.0, 10.0), (1.0, 20.0)
SCHEDULE = WeightSchedule(breakpoints=(Breakpoint(speed_mps=2.0, q=(1.0, 30.0, 100.0, 100.0)),
                                       Breakpoint(speed_mps=6.0),
                                       Breakpoint(speed_mps=10.0),
                                       Breakpoint(speed_mps=20.0, q=(1.0, 100.0, 10.0, 10.0), r=(1.0, 100.0))))


def test_weights_are_held_beyond_and_linear_between_breakpoints():
    tables = SCHEDULE.tables(q=Q, p=None, r=R)
    for speed, q_expected, r_expected in ((0.0, (1, 30, 100, 100), (1, 20)), (2.0, (1, 30, 100, 100), (1, 20)),
                                          (4.0, (1, 30, 55, 55), (1, 20)), (8.0, Q, R),
                                          (15.0, (1, 65, 10, 10), (1, 60)), (30.0, (1, 100, 10, 10), (1, 100))):
        q, p, r = tables.at(speed)
        np.testing.assert_allclose(q, q_expected, rtol=1e-12)
        np.testing.assert_allclose(p, q_expected, rtol=1e-12)    # p = q when the tuning gives no p
        np.testing.assert_allclose(r, r_expected, rtol=1e-12)
    np.testing.assert_allclose(tables.at(-15.0)[0], tables.at(15.0)[0], rtol=0)   # |vx|: reversing alike


def test_a_tuning_p_is_kept_where_a_breakpoint_gives_none():
    tables = SCHEDULE.tables(q=Q, p=(2.0, 2.0, 2.0, 2.0), r=R)
    np.testing.assert_allclose(tables.at(2.0)[1], (2, 2, 2, 2), rtol=0)


@pytest.mark.parametrize("entries,message", [
    ([], "s: expected a list of breakpoints {speed_mps, q, p, r}, got []"),
    ([{"speed_mps": 5}, {"speed_mps": 5}], "s[1].speed_mps: must be above the previous breakpoint's (5 m/s), got 5"),
    ([{"speed_mps": -1}], "s[0].speed_mps: must be a number in [0, 60] m/s, got -1"),
    ([{"speed_mps": 3, "q": [1, 0, 1, 1]}], "s[0].q: weights must be positive numbers, got [1, 0, 1, 1]"),
    ([{"speed_mps": 3, "w": [1]}], "s[0].w: unknown key; accepted: speed_mps, q, p, r"),
    ([{"q": [1, 1, 1, 1]}], "s[0].speed_mps: missing"),
    ([3], "s[0]: expected a mapping {speed_mps, q, p, r}, got 3"),
])
def test_bad_schedules_fail_with_one_line_naming_the_breakpoint(entries, message):
    with pytest.raises(ScheduleError) as info:
        schedule_from_mapping(entries, where="s")
    assert str(info.value) == message


def test_config_checks_the_schedule_weight_counts():
    bad = WeightSchedule(breakpoints=(Breakpoint(speed_mps=5.0, r=(1.0, 2.0, 3.0)),))
    with pytest.raises(ConfigError, match=r"^controller.schedule\[0\].r: expected 2 weights, got 3$"):
        MpcConfig(q=Q, r=R, schedule=bad)


BASE = {
    "name": "tiny",
    "path": {"spacing_m": 0.1, "segments": [{"type": "straight", "length_m": 50.0}]},
    "speed_mps": 5.0,
    "duration_s": 5.0,
    "controllers": {"kinematic-2ws": {"q": [1, 30, 10, 10], "r": [1, 20], "steer_rate_max_radps": 0.8,
                                      "schedule": [{"speed_mps": 2, "q": [1, 30, 100, 100]},
                                                   {"speed_mps": 10}]}},
}


def _scenario(tmp_path: Path, change=None):
    data = copy.deepcopy(BASE)
    if change is not None:
        change(data["controllers"]["kinematic-2ws"])
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return load_scenario(str(path))


def test_a_tuning_schedule_reaches_the_config(tmp_path):
    config = _scenario(tmp_path).controller_config("kinematic-2ws")
    assert [bp.speed_mps for bp in config.schedule.breakpoints] == [2.0, 10.0]
    assert config.schedule.breakpoints[0].q == (1.0, 30.0, 100.0, 100.0)


@pytest.mark.parametrize("change,message", [
    (lambda t: t.update(schedule=[{"speed_mps": 10}, {"speed_mps": 2}]),
     "tiny.yaml: controllers.kinematic-2ws.schedule[1].speed_mps: must be above the previous breakpoint's "
     "(10 m/s), got 2"),
    (lambda t: t.update(schedule=[{"speed_mps": 2, "q": [1, 1, 1]}]),
     "tiny.yaml: controllers.kinematic-2ws.schedule[0].q: expected 4 weights, got 3"),
    (lambda t: t.update(schedule="fast"),
     "tiny.yaml: controllers.kinematic-2ws.schedule: expected a list of breakpoints {speed_mps, q, p, r}, "
     "got 'fast'"),
    (lambda t: t.update(rear_steer_reference="counter_phase"),
     "tiny.yaml: controllers.kinematic-2ws.rear_steer_reference: only used by the 4WS MPCs"),
])
def test_bad_schedule_in_a_scenario_is_one_line_naming_the_field(change, message, tmp_path):
    with pytest.raises(ScenarioError) as info:
        _scenario(tmp_path, change)
    assert str(info.value) == message


def test_default_tunings_schedule_the_kinematic_mpcs_and_counter_steer_the_rear(tmp_path):
    scenario = _scenario(tmp_path)
    for name in ("kinematic-4ws", "dynamic-4ws"):
        assert scenario.controller_config(name).rear_steer_reference == "counter_phase"
    assert scenario.controller_config("kinematic-4ws").schedule is not None


def test_stated_mpc_rear_steer_reference_wins_over_the_default_tuning(tmp_path):
    data = copy.deepcopy(BASE)
    data["mpc"] = {"rear_steer_reference": "zero"}
    path = tmp_path / "zero.yaml"
    path.write_text(yaml.safe_dump(data))
    assert load_scenario(str(path)).controller_config("dynamic-4ws").rear_steer_reference == "zero"


def test_set_weights_gives_the_qp_of_a_builder_made_with_those_weights(rng):
    hp, hc, nz, nu = 6, 4, 4, 2
    a = np.eye(nz) + 0.05 * rng.standard_normal((hp, nz, nz))
    b = 0.1 * rng.standard_normal((hp, nz, nu))
    limits = dict(u_min=-np.ones(nu), u_max=np.ones(nu), rate_min_per_step=-np.ones(nu),
                  rate_max_per_step=np.ones(nu))
    q2, r2 = np.array([1.0, 65.0, 10.0, 10.0]), np.array([1.0, 60.0])
    moved = QpBuilder(hp=hp, hc=hc, q_diag=np.ones(nz), p_diag=np.ones(nz), r_diag=np.ones(nu), **limits)
    moved.set_weights(q_diag=q2, p_diag=2 * q2, r_diag=r2)
    fresh = QpBuilder(hp=hp, hc=hc, q_diag=q2, p_diag=2 * q2, r_diag=r2, **limits)
    args = dict(a=a, b=b, z0_error=rng.standard_normal(nz), u_ref=np.zeros((hp, nu)), u_prev=np.zeros(nu))
    first = moved.build(**args)
    h, g = first.hessian.copy(), first.gradient.copy()
    second = fresh.build(**args)
    # The same products in the same order: equal to the bit on one machine.
    np.testing.assert_array_equal(h, second.hessian)
    np.testing.assert_array_equal(g, second.gradient)


def test_a_scheduled_controller_steers_as_one_tuned_with_the_weights_at_its_speed(params):
    from mpc.controller import MpcController
    from mpc.reference import ReferencePath
    from mpc.types import VehicleState

    x = np.arange(0.0, 400.0, 0.05)
    path = ReferencePath.from_points(np.stack([x, np.zeros_like(x)], axis=-1), spacing_m=0.05)
    speed = 15.0
    q, _, r = SCHEDULE.tables(q=Q, p=None, r=R).at(speed)
    wide = dict(steer_rate_max_radps=100.0, ax_rate_max_mps3=100.0)   # no limit active: the weights decide
    scheduled = MpcController(model="kinematic", steering="2ws", params=params, path=path, speed_mps=speed,
                              config=MpcConfig(q=Q, r=R, solver="daqp", schedule=SCHEDULE, **wide))
    fixed = MpcController(model="kinematic", steering="2ws", params=params, path=path, speed_mps=speed,
                          config=MpcConfig(q=tuple(q), r=tuple(r), solver="daqp", **wide))
    unscheduled = MpcController(model="kinematic", steering="2ws", params=params, path=path, speed_mps=speed,
                                config=MpcConfig(q=Q, r=R, solver="daqp", **wide))
    state = VehicleState(x_m=20.0, y_m=0.05, yaw_rad=0.005, vx_mps=speed)
    steer = [c.step(state, time_s=0.0).command.steer_front_rad for c in (scheduled, fixed, unscheduled)]
    # DAQP solves exactly; the weights at 15 m/s differ from Q, R by a factor 2-3, so the fixed
    # tuning's command differs by far more than the interpolation's rounding (1e-12 relative).
    assert steer[0] == pytest.approx(steer[1], rel=1e-9, abs=1e-12)
    assert abs(steer[0] - steer[2]) > 1e-3
