"""Issue 23's noise-off item: max deviation ε with `estimator: ekf` against the run without it,
noise off, over a set of runs (docs/estimation.md, "Noise off"; the command: tools/noise_off_gap.py).

The MuJoCo closed loop is chaotic at the percent level: `sturn` with dynamic-4ws, speed_mps
perturbed by 3e-14 relative, moves ε between 0.053 and 0.066 m. One run against one run says
little, so run k = 1..N drives with speed_mps × (1 + k · 3e-14), with and without the EKF, and
the means (with their spread) are compared. The bicycle plant is not chaotic at this level
(every k gives the same ε).
"""

from __future__ import annotations

from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import simulate

# The relative speed perturbation of run k: a few ulps of 13.89 m/s, far below anything physical.
PERTURBATION = 3e-14


def max_deviations(*, plant: str, estimator: str, runs: int, duration_s: float = 20.0,
                   overrides: tuple[str, ...] = (), scenario: str = "sturn",
                   controller: str = "dynamic-4ws") -> list[float]:
    """ε [m] of runs k = 1..runs, noise off, speed_mps × (1 + k · PERTURBATION)."""
    base = load_scenario(scenario).speed_mps
    out = []
    for k in range(1, runs + 1):
        speed = base * (1.0 + k * PERTURBATION)
        loaded = load_scenario(scenario, overrides=[f"estimator={estimator}", "noise.enabled=false",
                                                    f"duration_s={duration_s}", f"speed_mps={speed!r}", *overrides])
        out.append(float(simulate(scenario=loaded, controller=controller, plant=plant).metrics["max_deviation_m"]))
    return out
