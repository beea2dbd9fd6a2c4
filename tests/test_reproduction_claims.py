"""The thesis's claims on the bicycle plant, from a full `reproduce` run (slow: ~45 s).

Run with `make test-slow`. Pins what docs/reproduction.md reports, so a change to the MPC,
the plant or a scenario that moves the reproduction shows up here.
"""

from __future__ import annotations

import pytest

from rcvsim.studies.reproduce import run_reproduction

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    rows = run_reproduction(plant="bicycle", out_dir=tmp_path_factory.mktemp("rep"), quiet=True)
    return {(r["test"], r["controller"]): r for r in rows}


def test_every_cell_completes_except_the_noisy_dynamic_2ws(table):
    failed = {key for key, row in table.items() if row["status"] != "completed"}
    assert failed <= {("sturn_noisy", "dynamic-2ws")}


@pytest.mark.parametrize("controller", ["dynamic-2ws", "kinematic-4ws", "dynamic-4ws"])
def test_sharpest_radius_within_10_percent(table, controller):
    row = table[("uturn_search", controller)]
    assert row["radius_m"] == pytest.approx(row["thesis_radius_m"], rel=0.10)


def test_kinematic_2ws_turns_sharper_than_the_thesis(table):
    """Its v̇y at the thesis's p is 1.31 against 1.46, so the limit binds later: p 0.48, R 17.3 m
    (-6.3 %). Pinned so a change that moves it shows up."""
    row = table[("uturn_search", "kinematic-2ws")]
    assert 0.85 * row["thesis_radius_m"] < row["radius_m"] < row["thesis_radius_m"]


def test_claim_2_four_wheel_steering_turns_sharper(table):
    radius = {c: table[("uturn_search", c)]["radius_m"] for c in
              ("kinematic-2ws", "dynamic-2ws", "kinematic-4ws", "dynamic-4ws")}
    assert radius["kinematic-4ws"] < radius["kinematic-2ws"]
    assert radius["dynamic-4ws"] < radius["dynamic-2ws"]


def test_claim_1_dynamic_turns_sharper_with_4ws(table):
    assert table[("uturn_search", "dynamic-4ws")]["radius_m"] < table[("uturn_search", "kinematic-4ws")]["radius_m"]


@pytest.mark.parametrize("steering", ["2ws", "4ws"])
def test_claim_3_dynamic_deviates_less_without_disturbances(table, steering):
    for test in ("sturn", "downhill_uturn"):
        assert (table[(test, f"dynamic-{steering}")]["max_deviation_m"]
                < table[(test, f"kinematic-{steering}")]["max_deviation_m"])


@pytest.mark.parametrize("steering", ["2ws", "4ws"])
def test_claim_4_kinematic_deviates_less_with_sensor_noise(table, steering):
    assert (table[("sturn_noisy", f"kinematic-{steering}")]["max_deviation_m"]
            < table[("sturn_noisy", f"dynamic-{steering}")]["max_deviation_m"])


def test_uturn_vy_dot_matches_the_thesis_where_the_geometry_is_given(table):
    for controller in ("kinematic-2ws", "dynamic-2ws", "kinematic-4ws", "dynamic-4ws"):
        row = table[("uturn_search", controller)]
        assert row["max_abs_vy_dot_mps2"] == pytest.approx(row["thesis_ay_mps2"], rel=0.30)


def test_true_lateral_acceleration_is_far_above_the_thesis_ay(table):
    """The lateral-acceleration finding: a 50 kph u-turn of ~18 m needs ~10 m/s², not 1.5."""
    row = table[("uturn_search", "kinematic-2ws")]
    assert row["max_abs_ay_mps2"] > 9.0 > 1.5 > row["max_abs_vy_dot_mps2"]


@pytest.mark.parametrize("controller", ["dynamic-2ws", "dynamic-4ws"])
def test_dynamic_mpcs_match_the_thesis_at_its_p(table, controller):
    """At the thesis's own p the dynamic MPCs reproduce Tables 4.2/4.3 within 0.03 m and 0.05 m/s²."""
    row = table[("uturn_search", controller)]
    assert row["thesis_p_max_deviation_m"] == pytest.approx(row["thesis_deviation_m"], abs=0.03)
    assert row["thesis_p_max_abs_vy_dot_mps2"] == pytest.approx(row["thesis_ay_mps2"], abs=0.05)


@pytest.mark.parametrize("controller", ["kinematic-2ws", "kinematic-4ws"])
def test_kinematic_mpcs_have_less_vy_dot_than_the_thesis_at_its_p(table, controller):
    """The unexplained gap of docs/reproduction.md: 10-18 % less v̇y at the thesis's p, at an ε
    within 0.05 m of the thesis's. Pinned so a change that closes (or widens) it shows up."""
    row = table[("uturn_search", controller)]
    assert row["thesis_p_max_deviation_m"] == pytest.approx(row["thesis_deviation_m"], abs=0.05)
    assert 0.80 * row["thesis_ay_mps2"] < row["thesis_p_max_abs_vy_dot_mps2"] < 0.92 * row["thesis_ay_mps2"]
