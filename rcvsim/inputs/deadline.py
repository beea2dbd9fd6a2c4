"""The controller's wall-clock deadline (the scenario's `controller_deadline:` section).

Every control period the controller gets a budget of `budget_periods` x ts_s of wall-clock
time, as on a real-time target: a step that takes longer is a deadline miss, counted in
metrics.json (`deadline_misses`, `worst_step_time_s`), never an end of the run by itself. A
plug-in loaded from a spec (`module:Name`, `file.py:Name`) runs in a child process
(rcvsim.loop.plugin_process) with a hard limit: a call (reset or step) that has not returned after
`hard_limit_s` ends the plug-in's driving, the car is braked to a stop and the run ends
`controller_failed` with the reason. The built-in controllers run in-process (their misses are
only counted). `enabled: false` (for debugging: a breakpoint in a plug-in) counts nothing and
runs a plug-in in-process, without a hard limit.
"""

from __future__ import annotations

import dataclasses

from rcvsim.util.config import Fields, ScenarioError

DEADLINE_KEYS = ("enabled", "budget_periods", "hard_limit_s")
# A budget beyond this many periods is no real-time budget; a hard limit beyond an hour a typo.
BUDGET_PERIODS_MAX = 1000.0
HARD_LIMIT_MAX_S = 3600.0


@dataclasses.dataclass(frozen=True)
class DeadlineSpec:
    """enabled: count misses and hold plug-ins to the hard limit; budget_periods: the soft
    budget in control periods (budget_s = budget_periods * ts_s); hard_limit_s: the longest a
    plug-in's reset or step may take before the run gives up on it [s]."""

    enabled: bool = True
    budget_periods: float = 1.0
    hard_limit_s: float = 10.0

    def budget_s(self, ts_s: float) -> float:
        return self.budget_periods * ts_s


def parse_deadline(fields: Fields, *, ts_s: float) -> DeadlineSpec:
    """The validated `controller_deadline:` section (fields: its Fields, {} when absent)."""
    spec = DeadlineSpec(
        enabled=fields.boolean("enabled", DeadlineSpec.enabled),
        budget_periods=fields.number("budget_periods", DeadlineSpec.budget_periods, positive=True,
                                     maximum=BUDGET_PERIODS_MAX),
        hard_limit_s=fields.number("hard_limit_s", DeadlineSpec.hard_limit_s, positive=True,
                                   maximum=HARD_LIMIT_MAX_S))
    if spec.hard_limit_s < spec.budget_s(ts_s):
        raise ScenarioError(f"{fields.at('hard_limit_s')}: must be at least the budget (budget_periods x mpc.ts_s "
                            f"= {spec.budget_s(ts_s):g} s), got {spec.hard_limit_s:g}")
    return spec
