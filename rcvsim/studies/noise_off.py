"""Issue 23's noise-off item: max deviation ε with `estimator: ekf` against the run without it,
noise off, over a set of runs (docs/estimation.md, "Noise off"; the command: tools/noise_off_gap.py).

The MuJoCo closed loop is chaotic at the percent level: `sturn` with dynamic-4ws, speed_mps
perturbed by 3e-14 relative, moves ε between 0.053 and 0.066 m. One run against one run says
little, so run k = 1..N drives with speed_mps × (1 + k · 3e-14), with and without the EKF, and
the means (with their spread) are compared. The bicycle plant is not chaotic at this level
(every k gives the same ε).
"""

from __future__ import annotations

import numpy as np

from rcvsim.estimation import model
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


def one_step_pose_errors(*, plant: str, lead_s: float, duration_s: float = 20.0, overrides: tuple[str, ...] = (),
                         scenario: str = "sturn", controller: str = "dynamic-4ws",
                         settle_s: float = 3.0) -> tuple[float, float, float]:
    """The filter's model against the plant over one control period, noise off: from each step's
    true state, propagated with the next step's exact accelerometer and gyro readings (the EKF
    run's trace), the rms error [m, m, rad] of x, y and psi against the next true state, with the
    integrator lead lead_s (model.propagate); the steps after settle_s (the start from rest
    left out)."""
    loaded = load_scenario(scenario, overrides=["estimator=ekf", "noise.enabled=false", f"duration_s={duration_s}",
                                                *overrides])
    result = simulate(scenario=loaded, controller=controller, plant=plant)
    trace = result.trace
    ts_s = float(np.median(np.diff(trace.column("time_s"))))   # the control period
    states = np.column_stack([trace.column(n) for n in model.STATE_NAMES[:6]])
    ax, ay, gyro = (trace.column(n) for n in ("imu_ax_mps2", "imu_ay_mps2", "imu_yaw_rate_radps"))
    errors = []
    for k in range(max(1, int(round(settle_s / ts_s))), len(states)):
        s = np.zeros(model.STATE_SIZE)
        s[:6] = states[k - 1]
        out = model.propagate(s, ax_mps2=float(ax[k]), ay_mps2=float(ay[k]), dt_s=ts_s,
                              gyro_end_radps=float(gyro[k]), lead_s=lead_s)
        errors.append(states[k, :3] - out[:3])
    e = np.array(errors)
    e[:, 2] = np.remainder(e[:, 2] + np.pi, 2.0 * np.pi) - np.pi
    x, y, psi = np.sqrt(np.mean(e * e, axis=0))
    return float(x), float(y), float(psi)
