"""The commands of short closed-loop runs stay those recorded before the controller step was
optimised (issue 11): tests/data/pinned_commands.npz, written by tools/record_pinned_commands.py
on an Intel Xeon with DAQP. The tests must hold on any x86-64 CPU, whichever BLAS kernel
OpenBLAS picks there (or OPENBLAS_CORETYPE sets), so each tolerance is derived from what can
differ between machines.

DAQP (tolerance DAQP_ATOL_RAD). An active-set solver returns the exact solution of its final
active set; the same QP to rounding gives the same active set (a constraint within DAQP's
primal_tol 1e-6 of its bound counts as satisfied) and a solution that differs by about
cond(H) times the rounding of H and f. Measured against the recording, on an AMD EPYC with
five OpenBLAS kernels (its default, Haswell, Zen, SandyBridge, Prescott): 2.4e-12 to 3.0e-12
on the s-turn, and 5.7e-9 to 4.8e-8 on the u-turn, always at period 114, where the start from
rest leaves H ill-conditioned. 1e-6 is 20x the largest; a changed active set or a changed
model moves a command by 1e-4 or more.

OSQP stops at its tolerance, so at its default eps 1e-5 a rounding-level change of H moves its
commands by 1e-4 to 2e-3 over a closed loop (measured across the same five kernels: 5.7e-5 to
2.0e-3 from a recording made on another CPU). Its recording would pin the CPU, not the code.
Instead, OSQP is checked two ways:
* pinned through the exact answer: with eps 1e-8 and polishing (a solve of the detected active
  set's KKT system, as an active-set solver ends) its commands equal the DAQP recording within
  OSQP_POLISHED_ATOL_RAD. Measured 1e-11 on the s-turn and 1.5e-6 on the u-turn (period 114,
  as above, amplified by the KKT solve); 1e-5 leaves 7x;
* as a property at its defaults: every QP solved, every command within the vehicle's limits,
  and the closed loop within OSQP_DEFAULT_ATOL_RAD of the recording (2e-3 measured at most:
  the loop stays with the exact one, it does not drift off).
"""

from __future__ import annotations

from pathlib import Path as FilePath

import numpy as np
import pytest
from tool_modules import load_tool

ROOT = FilePath(__file__).resolve().parents[1]
PINNED = np.load(ROOT / "tests" / "data" / "pinned_commands.npz")
DAQP_ATOL_RAD = 1e-6
OSQP_POLISHED_ATOL_RAD = 1e-5
OSQP_DEFAULT_ATOL_RAD = 1e-2
# Commands may exceed a limit by OSQP's tolerance (its constraints hold to eps, scaled).
OSQP_LIMIT_SLACK = 1e-4


RECORDER = load_tool("record_pinned_commands")
CASES = sorted(RECORDER.CASES)


def _recording(case: str) -> np.ndarray:
    expected = PINNED[f"{case}__{RECORDER.RECORDED_SOLVER}"]
    assert expected.shape == (RECORDER.STEPS, 3)
    return expected


@pytest.mark.parametrize("case", CASES)
def test_daqp_commands_match_the_recording(case):
    commands, _ = RECORDER.record(case, "daqp")
    assert commands.shape == (RECORDER.STEPS, 3)
    np.testing.assert_allclose(commands, _recording(case), rtol=0.0, atol=DAQP_ATOL_RAD)


@pytest.mark.parametrize("case", CASES)
def test_polished_tight_osqp_commands_match_the_exact_recording(case):
    commands, _ = RECORDER.record(case, "osqp", overrides=("mpc.osqp_eps=1e-8", "mpc.osqp_polish=true"))
    np.testing.assert_allclose(commands, _recording(case), rtol=0.0, atol=OSQP_POLISHED_ATOL_RAD)


@pytest.mark.parametrize("case", CASES)
def test_default_osqp_solves_every_qp_within_the_limits(case, params):
    from rcvsim.inputs.scenario import load_scenario

    commands, result = RECORDER.record(case, "osqp")
    assert set(result.trace.column("solver_status")) == {"solved"}
    scenario_name, controller, overrides = RECORDER.CASES[case]
    limits = load_scenario(scenario_name, overrides=overrides).controller_config(controller)
    ax, front, rear = commands.T
    steer_max_rad = min(limits.steer_max_rad, params.steer_max_rad)
    assert np.all(np.abs(ax) <= limits.ax_max_mps2 + OSQP_LIMIT_SLACK)
    assert np.all(np.abs(np.diff(ax)) <= limits.ax_rate_max_mps3 * limits.ts_s + OSQP_LIMIT_SLACK)
    for steer in (front, rear):
        assert np.all(np.abs(steer) <= steer_max_rad + OSQP_LIMIT_SLACK)
    assert np.all(np.abs(np.diff(front)) <= limits.steer_rate_max_radps * limits.ts_s + OSQP_LIMIT_SLACK)
    np.testing.assert_allclose(commands, _recording(case), rtol=0.0, atol=OSQP_DEFAULT_ATOL_RAD)


def test_the_default_backend_is_daqp_for_configs_and_scenarios():
    """DAQP is the default (issue 11: exact, faster, and it solved the hard QPs OSQP gave up on);
    a scenario that names no solver gets the same backend as a bare MpcConfig."""
    from mpc.controller import MpcConfig
    from rcvsim.inputs.scenario import load_scenario

    assert MpcConfig(q=(1.0,) * 4, r=(1.0,) * 2).solver == "daqp"
    scenario = load_scenario("sturn")
    assert {scenario.controller_config(name).solver for name in ("kinematic-2ws", "dynamic-4ws")} == {"daqp"}
    assert load_scenario("sturn", overrides=["mpc.solver=osqp"]).controller_config("dynamic-4ws").solver == "osqp"
