"""The benchmark's measuring parts: the step split adds up, and the backends (and cvxpy, when
installed) agree on the same QPs to their tolerances. No timing is asserted."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from mpc.solvers import installed_solvers
from rcvsim.studies.bench import PARTS, compare_backends, recorded_states, replay, whole_step
from rcvsim.studies.bench_report import render_markdown


def test_replayed_step_parts_and_the_backends_on_the_same_problems():
    states = recorded_states(duration_s=1.5)
    assert len(states) == 50
    problems: list = []
    r = replay(controller="dynamic-4ws", solver="daqp", states=states, capture=problems)
    assert r["steps"] == 50 and r["fallbacks"] == 0 and len(problems) == 50
    # DAQP's QP is built by stages (mpc.condensed_factor): no Phi, Gamma to condense.
    assert r["condense_median_ms"] == 0.0
    assert all(r[f"{part}_median_ms"] > 0.0 for part in PARTS if part != "condense") and r["rest_median_ms"] > 0.0
    assert sum(r[f"{part}_median_ms"] for part in PARTS) <= r["step_p99_ms"]
    h, f, lower, upper = problems[-1]
    assert h.shape == (57, 57) and f.shape == (57,) and lower.shape == upper.shape == (114,)
    bare = whole_step(controller="dynamic-4ws", solver="daqp", states=states)
    assert bare["steps"] == 50 and bare["fallbacks"] == 0 and bare["step_p99_ms"] >= bare["step_median_ms"] > 0.0

    out = compare_backends(problems=problems, states=states, hc=19, nu=3, cvxpy_steps=2, repeats=2)
    assert out["pairs_compared"] == 50 and out["osqp_unsolved"] == out["daqp_unsolved"] == 0
    # OSQP stops at eps 1e-5 (scaled); DAQP is exact: their first inputs agree to ~1e-4.
    assert out["max_abs_du0_osqp_vs_daqp"] < 1e-3
    assert out["backends"] == [*installed_solvers(), "daqp_cold", *(["proxqp_warm"] if "proxqp" in out["backends"]
                                                                  else [])]
    # Exact solvers (quadprog, DAQP from the empty active set) agree with DAQP to rounding
    # (~1e-12 measured, H's condition ~1e4); ProxQP stops at residuals and gap 1e-9 (~1e-8).
    tolerance = {"daqp_cold": 1e-9, "quadprog": 1e-9, "proxqp": 1e-6, "proxqp_warm": 1e-6}
    # Warm-started ProxQP is measured, not relied on: on these QPs it reached its iteration cap
    # on 0 of 50 on one commit and 41 of 50 on the next (H rounded differently), so its unsolved
    # count is reported, and only the answers it gives are compared.
    for name in out["backends"]:
        assert out[f"{name}_solve_p95_ms"] >= out[f"{name}_solve_median_ms"] > 0.0
        assert out[f"{name}_unsolved"] == 0 or name == "proxqp_warm"
        if name in tolerance:
            pairs = 50 - out[f"{name}_unsolved"]
            assert out[f"{name}_pairs_vs_daqp"] == pairs and out[f"max_abs_du0_{name}_vs_daqp"] < tolerance[name]
    table = render_markdown({"backends_same_problems": out}, command="bench")
    assert all(f"| {name} | {out[f'{name}_solve_median_ms']:.3f} |" in table for name in out["backends"])
    if importlib.util.find_spec("cvxpy") is None:
        assert out["cvxpy"] is None
    else:
        c = out["cvxpy"]
        assert c["steps"] == 2 and c["max_abs_du0_compiled_vs_daqp"] < 1e-3 and c["max_abs_du0_rebuilt_vs_daqp"] < 1e-3
        # Each speedup is the median of the rounds' ratios, rcvsim's step timed in each round.
        rounds = c["rounds_ms"]
        assert c["repeats"] == 2 and all(len(rounds[key]) == 2 for key in ("rcvsim", "compiled", "rebuilt"))
        assert np.isclose(c["speedup_vs_rebuilt"], np.median(np.divide(rounds["rebuilt"], rounds["rcvsim"])))
        assert np.isclose(c["rcvsim_step_median_ms"], np.median(rounds["rcvsim"]))
        assert f"{c['speedup_vs_rebuilt']:.0f}x faster" in table


def test_opendrive_import_section_builds_the_road_it_times():
    from rcvsim.studies.bench import opendrive_import

    out = opendrive_import(length_km=0.5)
    # 500 m at 0.01 m spacing, the lane centre of a road that curves both ways: about as long.
    assert abs(out["path_points"] - 50_001) < 500
    parts = ("read_and_lane_path_s", "surface_and_speed_profile_s", "mujoco_road_s")
    assert all(out[p] > 0.0 for p in parts) and sum(out[p] for p in parts) <= out["total_s"]


def test_closed_loop_rows_repeat_each_case_and_report_the_median_and_range(monkeypatch):
    import rcvsim.studies.bench as bench

    factors = iter([10.0, 20.0, 30.0, 12.0, 18.0, 40.0])
    calls = []

    def once(*case):
        calls.append(case)
        return {"status": "completed", "simulated_time_s": 1.0, "wall_time_s": 0.1, "realtime_factor": next(factors),
                "step_median_ms": 0.2, "step_p95_ms": 0.3, "qp_median_ms": 0.1}

    monkeypatch.setattr(bench, "_closed_loop_once", once)
    rows = bench.closed_loop_rows(plants=("bicycle",), quick=False, repeats=3)
    # Two bicycle cases, taken in turn: A B A B A B.
    assert [c[3] for c in calls] == ["osqp", "daqp"] * 3
    # A ran at 10, 30, 18x; B at 20, 12, 40x.
    assert [row["realtime_factor"] for row in rows] == [18.0, 20.0]
    assert (rows[0]["realtime_factor_min"], rows[0]["realtime_factor_max"]) == (10.0, 30.0)
    assert (rows[1]["realtime_factor_min"], rows[1]["realtime_factor_max"]) == (12.0, 40.0)
    assert rows[1]["speed_vs_baseline"] == 20.0 / 18.0 and rows[0]["repeats"] == 3


def test_a_lag_case_is_compared_with_its_plain_run_repeat_by_repeat(monkeypatch):
    import rcvsim.studies.bench as bench

    steps = iter([0.2, 0.24, 0.4, 0.44, 0.2, 0.26])     # plain, lag, plain, lag, ... (mujoco, daqp)
    monkeypatch.setattr(bench, "CASES", (("downhill_uturn", "dynamic-4ws", "mujoco", "daqp", "none"),
                                         ("downhill_uturn", "dynamic-4ws", "mujoco", "daqp", "lag")))

    def once(*case):
        return {"status": "off_road", "simulated_time_s": 1.0, "wall_time_s": 0.1, "realtime_factor": 30.0,
                "step_median_ms": next(steps), "step_p95_ms": 0.5, "qp_median_ms": 0.1}

    monkeypatch.setattr(bench, "_closed_loop_once", once)
    plain, lag = bench.closed_loop_rows(plants=("mujoco",), quick=False, repeats=3)
    # Ratios 1.2, 1.1, 1.3: median 1.2 (the ratio of the medians would be 0.26 / 0.2 = 1.3).
    assert abs(lag["step_vs_plain"] - 1.2) < 1e-12 and "step_vs_plain" not in plain


def test_the_cvxpy_ratios_time_rcvsims_step_bare(monkeypatch):
    """rcvsim's side of the cvxpy ratios is whole_step's, round by round (replay's part timers
    would add ~5 % to it); each speedup the median of the rounds' ratios."""
    pytest.importorskip("cvxpy")
    import rcvsim.studies.bench as bench

    class Qps:
        solver_name = "OSQP"

        def __init__(self, cp, a) -> None:
            pass

        def round(self, problems):
            return [0.004], [0.005], [None], [None], 0

    steps = iter([0.05, 0.04])
    monkeypatch.setattr(bench, "_CvxpyQps", Qps)
    monkeypatch.setattr(bench, "replay", lambda **_: pytest.fail("the part timers are not part of the step"))
    monkeypatch.setattr(bench, "whole_step", lambda **_: {"step_median_ms": next(steps)})
    c = bench._cvxpy_section(problems=[None], states=[None], a=np.zeros((2, 1)), daqp=[None], nu=1,
                             repeats=2)["cvxpy"]
    assert c["rounds_ms"]["rcvsim"] == [0.05, 0.04] and c["rcvsim_step_median_ms"] == 0.045
    assert np.isclose(c["speedup_vs_rebuilt"], np.median([5.0 / 0.05, 5.0 / 0.04]))


def test_step_parts_report_the_median_of_their_rounds(monkeypatch):
    import rcvsim.studies.bench as bench

    medians = iter([0.3, 0.2, 0.9] * 8)   # three rounds of the 8 MPC/backend pairs, one at a time

    def replay(*, controller, solver, states):
        return {"step_median_ms": next(medians), "step_p95_ms": 1.0, "step_p99_ms": 1.0, "steps": 5,
                "fallbacks": 0, **{f"{part}_median_ms": 0.01 for part in (*bench.PARTS, "rest")}}

    monkeypatch.setattr(bench, "replay", replay)
    out = bench.step_parts(states=[], repeats=3)
    assert len(out) == 8 and all(r["repeats"] == 3 and r["steps"] == 5 for r in out.values())
    # Round by round, pair by pair: pair k gets values k, k + 8, k + 16 of the sequence.
    sequence = [0.3, 0.2, 0.9] * 8
    for k, r in enumerate(out.values()):
        assert r["step_median_ms"] == float(np.median(sequence[k::8]))


def test_the_closed_loop_output_labels_its_columns(monkeypatch, capsys):
    import rcvsim.studies.bench as bench

    def once(*case):
        return {"status": "completed", "simulated_time_s": 1.0, "wall_time_s": 0.1, "realtime_factor": 10.0,
                "step_median_ms": 0.2, "step_p95_ms": 0.3, "qp_median_ms": 0.1}

    monkeypatch.setattr(bench, "_closed_loop_once", once)
    bench.closed_loop_rows(plants=("bicycle",), quick=True)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == ("closed loop, each case a whole run (once): scenario · controller · plant · QP solver · "
                        "actuator model (none: the plain prediction model, lag: mpc.actuator_model lag); speed as "
                        "the real-time factor (simulated s per wall-clock s) and as a multiple of the first case's "
                        "(\"x baseline\")")
    assert lines[1] == ("  downhill_uturn · dynamic-4ws · bicycle · osqp · none: 10.0x real time, step median 0.20 ms "
                        "(QP 0.10 ms), p95 0.30 ms, 1.00x baseline, run completed")


def test_a_horizon_timed_out_of_order_is_said_with_what_the_sweep_measures():
    import rcvsim.studies.bench as bench

    rows = [{"hp": hp, "step_median_ms": ms, "step_median_min_ms": low, "step_median_max_ms": high}
            for hp, ms, low, high in ((5, 0.29, 0.2, 0.31), (12, 0.23, 0.22, 0.4), (24, 0.38, 0.37, 0.39))]
    disorder = bench.out_of_order(rows)
    assert disorder == [[5, 12]]
    assert bench.out_of_order_note(rows, disorder, repeats=3) == (
        "Hp 5 timed slower than Hp 12 (0.290 > 0.230 ms): the sweep measures wall-clock step time on the same "
        "states, and at short horizons the step's fixed costs (reference, bookkeeping) outweigh what Hp adds, so "
        "the difference is within the run-to-run spread (its medians over 3 replays ranged 0.200-0.310 ms); the "
        "fit starts at Hp 12 for this reason")
    assert "(each measured once (--quick), so a load burst elsewhere moves it)" in bench.out_of_order_note(
        rows, disorder, repeats=1)
    assert bench.out_of_order([dict(r, step_median_ms=v) for r, v in zip(rows, (0.1, 0.2, 0.3))]) == []


def test_a_horizon_slower_in_every_replay_is_not_called_noise():
    import rcvsim.studies.bench as bench

    rows = [{"hp": 5, "step_median_ms": 0.5, "step_median_min_ms": 0.45, "step_median_max_ms": 0.55},
            {"hp": 12, "step_median_ms": 0.3, "step_median_min_ms": 0.28, "step_median_max_ms": 0.32}]
    assert bench.out_of_order_note(rows, [[5, 12]], repeats=3) == (
        "Hp 5 timed slower than Hp 12 (0.500 > 0.300 ms) in every replay (Hp 5 0.450-0.550 ms, Hp 12 0.280-0.320 ms): "
        "on these states the shorter horizon costs more; the fit starts at Hp 12")


def test_the_step_parts_say_what_rest_is(monkeypatch, capsys):
    import rcvsim.studies.bench as bench

    parts = {f"{p}_median_ms": 0.01 for p in (*bench.PARTS, "rest")}
    monkeypatch.setattr(bench, "replay", lambda **kwargs: {**parts, "step_median_ms": 0.1, "step_p95_ms": 0.2,
                                                           "step_p99_ms": 0.3})
    bench.step_parts(states=[], repeats=1)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == ("step parts, the states of one run replayed through each MPC: median ms of the whole step = "
                        "reference (the tracked points), linearise (Jacobians), condense (Φ, Γ), build (H, f, bounds; "
                        "DAQP's: G, G' f, bounds by stages, no Φ, Γ, H, f), solve (the QP backend), "
                        "rest (the rest of the step: the predicted states the recording "
                        "draws, the command's limits, bookkeeping)")
    assert lines[1] == ("  Hp 24 / Hc 19, kinematic-2ws · osqp: median 0.100 ms, p95 0.200, p99 0.300 = "
                        "reference 0.010, linearise 0.010, condense 0.010, build 0.010, solve 0.010, rest 0.010")


def test_the_horizon_table_lists_solvers_only_and_says_a_horizon_out_of_order():
    """A solver's "_out_of_order" pairs are not a row of the table (they broke its rendering once
    a short horizon timed slower); its note follows the table."""
    rows = [{"hp": hp, "hc": max(hp - 5, 1), "step_median_ms": ms} for hp, ms in ((5, 0.046), (8, 0.045), (12, 0.05))]
    sweep = {"controller": "dynamic-4ws", "repeats": 3, "daqp": rows, "daqp_out_of_order": [[5, 8]],
             "daqp_out_of_order_note": "Hp 5 timed slower than Hp 8", "daqp_exponent_hp12_60": 1.0}
    table = render_markdown({"horizon_sweep": sweep}, command="bench")
    assert "| daqp | 0.046 | 0.045 | 0.050 |" in table
    assert "daqp_out_of_order |" not in table
    assert "daqp: Hp 5 timed slower than Hp 8" in table
