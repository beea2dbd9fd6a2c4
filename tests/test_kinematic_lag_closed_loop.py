"""The lag-aware kinematic MPCs on the MuJoCo car (slow: five closed-loop runs, ~12 s).

Without the servo lag and yaw response in their prediction, the thesis-tuned kinematic MPCs
fall into a growing steering / yaw-rate cycle in the s-turn's first curve and leave the road
even without noise; with mpc.kinematic_lag they follow it, and with the EKF they complete the
noisy s-turn.
"""

from __future__ import annotations

import numpy as np
import pytest

from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import simulate

pytestmark = pytest.mark.slow

TS_S = 0.03


def _run(name: str, controller: str, overrides: list[str]):
    return simulate(scenario=load_scenario(name, overrides=overrides), controller=controller, plant="mujoco")


@pytest.mark.parametrize("controller", ["kinematic-2ws", "kinematic-4ws"])
def test_sturn_is_followed_only_with_the_lag_model(controller):
    lagged = _run("sturn", controller, ["mpc.actuator_model=lag"])
    steer = lagged.trace.column("cmd_steer_front_rad")
    rms_rate = float(np.sqrt(np.mean((np.diff(steer) / TS_S) ** 2)))
    # measured: 0.008 / 0.014 m, 0.022 / 0.016 rad/s (the lag-aware dynamic-2ws: 0.011 m, 0.014)
    assert lagged.metrics["status"] == "completed"
    assert lagged.metrics["max_deviation_m"] <= 0.03 and rms_rate <= 0.04
    plain = _run("sturn", controller, ["mpc.actuator_model=none"])
    assert plain.metrics["status"] == "off_road" and plain.metrics["max_deviation_m"] >= 2.0


def test_noisy_sturn_with_the_ekf_completes():
    result = _run("sturn_noisy", "kinematic-2ws", ["mpc.actuator_model=lag", "estimator=ekf", "seed=20"])
    # measured: 0.094 m
    assert result.metrics["status"] == "completed" and result.metrics["max_deviation_m"] <= 0.2
