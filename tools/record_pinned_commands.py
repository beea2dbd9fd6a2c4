"""Record the commands of short closed-loop runs, to pin them in tests/test_pinned_commands.py.

The file written (tests/data/pinned_commands.npz) holds, for each case in CASES, the commands
(steps, 3) [ax, steer_front, steer_rear] of the first STEPS control periods on the bicycle
plant with the exact QP solver (DAQP). It was generated from the code before the controller
step was optimised (issue 11), on an Intel Xeon, so the test checks that the optimisations
return the same commands on any machine. Regenerate it only when a change of results is
intended, and say so in the commit message:

    OMP_NUM_THREADS=1 python tools/record_pinned_commands.py
"""

from __future__ import annotations

import argparse
from pathlib import Path as FilePath

import numpy as np

from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import simulate

STEPS = 200
TS_S = 0.03
# The downhill u-turn with a 15 m lead-in: a start from rest (the dynamic model's sub-steps
# below ~5 m/s) into the turn within 200 periods. The s-turn from 1 m beside the path: the
# steering rate limit is active while the car closes the offset.
CASES = {
    "downhill_uturn_dynamic_4ws": ("downhill_uturn", "dynamic-4ws", ["path.uturn.lead_in_m=15"]),
    "sturn_kinematic_2ws": ("sturn", "kinematic-2ws", ["start.lateral_offset_m=1.0"]),
}
# The recorded solver: exact, so a recording made on one CPU holds on another (see the test).
RECORDED_SOLVER = "daqp"
DEFAULT_OUT = FilePath(__file__).resolve().parents[1] / "tests" / "data" / "pinned_commands.npz"


class CommandRecorder:
    """StepObserver that keeps each step's command as [ax, steer_front, steer_rear]."""

    def __init__(self) -> None:
        self.commands: list[tuple[float, float, float]] = []

    def on_step(self, *, index, observation, step, plant) -> None:
        c = step.command
        self.commands.append((c.ax_mps2, c.steer_front_rad, c.steer_rear_rad))


def record(case: str, solver: str, *, steps: int = STEPS, overrides: tuple[str, ...] = ()):
    """(commands (steps, 3), RunResult) of one case with one QP solver on the bicycle plant.

    overrides: more scenario overrides (e.g. OSQP's tolerance), after the case's own.
    """
    scenario_name, controller, case_overrides = CASES[case]
    scenario = load_scenario(
        scenario_name, overrides=[*case_overrides, f"mpc.solver={solver}", *overrides, f"duration_s={steps * TS_S:.6f}"]
    )
    recorder = CommandRecorder()
    result = simulate(scenario=scenario, controller=controller, plant="bicycle", observers=(recorder,))
    return np.asarray(recorder.commands[:steps]), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=FilePath, default=DEFAULT_OUT)
    args = parser.parse_args()
    arrays = {f"{case}__{RECORDED_SOLVER}": record(case, RECORDED_SOLVER)[0] for case in CASES}
    np.savez_compressed(args.out, **arrays)
    for name, commands in arrays.items():
        print(f"{name}: {commands.shape}, max |steer_front| {np.max(np.abs(commands[:, 1])):.4f} rad")


if __name__ == "__main__":
    main()
