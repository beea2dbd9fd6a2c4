"""Claim 5 and Table 4.4 with delays, on the bicycle plant (slow: ~30 s; `make test-slow`).

Pins what docs/reproduction.md reports from tools/real_vehicle_delays.py: at the thesis's Hp 5
a sensor latency of ~0.17 s makes the 15 kph run oscillate while the 10 kph run stays on the
path (claim 5's first half), longer horizons with the thesis's weights oscillate at smaller
latencies instead of removing it (its second half does not reproduce), and predicting through
the known delay removes most of it.
"""

from __future__ import annotations

import pytest
from tool_modules import load_tool

pytestmark = pytest.mark.slow

study = load_tool("real_vehicle_delays")


def _run(speed: str, hp: int, latency_s: float, *, dead_time_s: float = 0.0, compensation: str = "none") -> dict:
    return study.measure(speed=speed, hp=hp, delay=study.Delay("test", latency_s, dead_time_s, compensation),
                         plant="bicycle")


def test_without_delay_hp5_follows_the_path_at_both_speeds():
    for speed in ("10 kph", "15 kph"):
        row = _run(speed, 5, 0.0)
        assert row["status"] == "completed" and row["eps_m"] < 0.15 and row["osc_mrad"] < 20


def test_hp5_oscillates_at_15_kph_but_not_at_10_kph_with_a_0_17_s_latency():
    """docs/real_vehicle_delays.md: 15 kph ε 1.86 m, 268 mrad at 0.22 Hz; 10 kph ε 0.07 m, 4 mrad."""
    fast, slow = _run("15 kph", 5, 0.17), _run("10 kph", 5, 0.17)
    assert fast["eps_m"] > 1.0 and fast["osc_mrad"] > 100
    assert slow["eps_m"] < 0.15 and slow["osc_mrad"] < 20
    assert fast["eps_m"] / slow["eps_m"] > 10        # Table 4.4's 2.4 is not what a latency gives


def test_longer_horizons_oscillate_at_a_smaller_latency():
    """0.10 s at 15 kph (docs/real_vehicle_delays.md): Hp 5 17 mrad (ε 0.08 m), Hp 10 271 mrad
    (ε 2.10 m), Hp 20 157 mrad (ε 0.51 m)."""
    osc = {hp: _run("15 kph", hp, 0.10)["osc_mrad"] for hp in (5, 10, 20)}
    assert osc[10] > 3 * osc[5] and osc[20] > 3 * osc[5]


def test_compensating_the_car_delay_removes_most_of_the_long_horizon_oscillation():
    """GNSS 0.10 s + actuator 0.05 s, Hp 20 at 15 kph (docs/real_vehicle_delays.md): ε 0.92 -> 0.18 m,
    osc 220 -> 70 mrad."""
    plain = _run("15 kph", 20, 0.10, dead_time_s=0.05)
    compensated = _run("15 kph", 20, 0.10, dead_time_s=0.05, compensation="predict")
    assert compensated["eps_m"] < 0.5 * plain["eps_m"]
    assert compensated["osc_mrad"] < 0.5 * plain["osc_mrad"]
