"""The commands of short closed-loop runs stay those recorded before the controller step was
optimised (issue 11): tests/data/pinned_commands.npz, written by tools/record_pinned_commands.py.

DAQP is an active-set solver: the same QP to rounding gives the same active set and the same
solution, up to where its tolerances decide (a constraint within primal_tol 1e-6 of its bound
counts as satisfied). The backend now factors H with LAPACK and hands DAQP the least-distance
problem (mpc.solvers.DaqpBackend) instead of letting DAQP factor H: rounding-level changes,
which moved the commands by <= 2e-12 a period except at one period of the u-turn's start from
rest (2.2e-8), so they must agree to 1e-7. OSQP stops at its tolerance (eps 1e-5
scaled), so a rounding-level change of H or f can move its answer by up to ~1e-5 a step.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path as FilePath

import numpy as np
import pytest

ROOT = FilePath(__file__).resolve().parents[1]
PINNED = np.load(ROOT / "tests" / "data" / "pinned_commands.npz")
TOLERANCE = {"daqp": 1e-7, "osqp": 1e-5}


def _recorder():
    spec = importlib.util.spec_from_file_location("record_pinned_commands",
                                                  ROOT / "tools" / "record_pinned_commands.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


RECORDER = _recorder()


@pytest.mark.parametrize("solver", RECORDER.SOLVERS)
@pytest.mark.parametrize("case", sorted(RECORDER.CASES))
def test_commands_match_the_recording(case, solver):
    expected = PINNED[f"{case}__{solver}"]
    assert expected.shape == (RECORDER.STEPS, 3)
    commands = RECORDER.record(case, solver)
    assert commands.shape == expected.shape
    np.testing.assert_allclose(commands, expected, rtol=0.0, atol=TOLERANCE[solver])


def test_the_default_backend_is_daqp_for_configs_and_scenarios():
    """DAQP is the default (issue 11: exact, faster, and it solved the hard QPs OSQP gave up on);
    a scenario that names no solver gets the same backend as a bare MpcConfig."""
    from mpc.controller import MpcConfig
    from rcvsim.scenario import load_scenario

    assert MpcConfig(q=(1.0,) * 4, r=(1.0,) * 2).solver == "daqp"
    scenario = load_scenario("sturn")
    assert {scenario.controller_config(name).solver for name in ("kinematic-2ws", "dynamic-4ws")} == {"daqp"}
    assert load_scenario("sturn", overrides=["mpc.solver=osqp"]).controller_config("dynamic-4ws").solver == "osqp"
