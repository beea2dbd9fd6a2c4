"""The lag-aware dynamic-4ws MPC on the MuJoCo car (slow: four closed-loop runs, ~10 s).

Issue 9's acceptance: on the straight before downhill_uturn's hairpin and on sturn started 5 cm
off the path, the plain dynamic model settles into a steering limit cycle (its prediction
lacks the servo's 0.03 s lag and the tyres' 0.4 m relaxation); predicting both removes it.
"""

from __future__ import annotations

import numpy as np
import pytest

from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import simulate

pytestmark = pytest.mark.slow

# downhill_uturn: the speed has settled on the 200 m downhill straight by t = 12 s and the
# hairpin's first clothoid starts at s = 200 m, reached at t ~ 17.2 s.
STRAIGHT_WINDOW_S = (12.0, 17.0)
# sturn: the first clothoid starts at s = 120 m.
STURN_STRAIGHT_M = 120.0


def _trace(name: str, overrides: list[str]):
    result = simulate(scenario=load_scenario(name, overrides=overrides), controller="dynamic-4ws",
                      plant="mujoco")
    return result.trace


@pytest.mark.parametrize("model", ["lag", "none"])
def test_downhill_straight_is_quiet_only_with_the_lag_model(model):
    trace = _trace("downhill_uturn", [f"mpc.actuator_model={model}"])
    t = trace.column("time_s")
    window = (t >= STRAIGHT_WINDOW_S[0]) & (t <= STRAIGHT_WINDOW_S[1])
    assert trace.column("path_s_m")[window].max() < 200.0          # still on the straight
    steer_mrad = 1e3 * np.max(np.abs(trace.column("cmd_steer_front_rad")[window]))
    ay = np.max(np.abs(trace.column("ay_mps2")[window]))
    if model == "lag":      # measured 0.56 mrad, 0.015 m/s^2
        assert steer_mrad <= 3.0 and ay <= 0.3
    else:                   # measured 26 mrad, 2.6 m/s^2: the ~1 Hz cycle of issue 9
        assert steer_mrad >= 15.0 and ay >= 1.5


@pytest.mark.parametrize("model", ["lag", "none"])
def test_sturn_offset_decays_without_a_cycle_only_with_the_lag_model(model):
    trace = _trace("sturn", ["start.lateral_offset_m=0.05", f"mpc.actuator_model={model}"])
    t, s = trace.column("time_s"), trace.column("path_s_m")
    end = t[np.argmax(s >= STURN_STRAIGHT_M)]
    last = (t >= end - 5.0) & (t < end)
    rms_mrad = 1e3 * np.sqrt(np.mean(trace.column("cmd_steer_front_rad")[last] ** 2))
    deviation = np.max(trace.column("deviation_m")[last])
    if model == "lag":      # measured 0.32 mrad, 0.26 mm
        assert rms_mrad <= 1.0 and deviation <= 0.005
    else:                   # measured 15 mrad rms and 42 mm: a sustained ~3 Hz cycle
        assert rms_mrad >= 8.0 and deviation >= 0.02
