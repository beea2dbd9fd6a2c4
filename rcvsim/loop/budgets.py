"""Budgets a run must fit before anything that scales with the input is allocated.

Each check compares an estimate computed from the validated scenario with a stated limit and raises
a one-line ScenarioError that says what to change (docs/opendrive_roads.md, "Input rules and
budgets"). The path's own budget (points, clothoid quadrature) is checked where the path is built
(rcvsim.paths.path), the condensed QP's memory where the controller is built (mpc.condensed).
"""

from __future__ import annotations

from rcvsim.inputs.scenario import Scenario
from rcvsim.plants.options import physics_step_s, plant_kwargs
from rcvsim.util.config import ScenarioError

# A control step keeps a trace row, a prediction and a reference (~5 KB): 2e5 steps is ~1 GB
# and ~1.7 h simulated at the thesis's 30 ms.
CONTROL_STEPS_MAX = 200_000


def check_run_budget(*, scenario: Scenario, controller: str, plant: str, ts_s: float | None = None) -> None:
    """Refuse a run whose control steps exceed CONTROL_STEPS_MAX, or whose physics step is
    longer than its control period, before the world is built. ts_s: the control period when
    the controller is no built-in (a plug-in's; default: the named controller's)."""
    ts_s = scenario.controller_config(controller).ts_s if ts_s is None else ts_s
    where = scenario.source.name
    steps = scenario.duration_s / ts_s   # a float: 1e308 / 0.03 is inf, refused too
    if not steps <= CONTROL_STEPS_MAX:
        raise ScenarioError(f"{where}: duration_s / ts_s = {scenario.duration_s:.4g} s / {ts_s:g} s is "
                            f"{steps:.3g} control steps, over the budget of {CONTROL_STEPS_MAX:.3g}; "
                            f"lower duration_s or raise the controller's ts_s")
    try:
        kwargs = plant_kwargs(plant, scenario.plant_options.get(plant, {}), where=f"plant.{plant}")
    except ScenarioError as exc:
        raise ScenarioError(scenario.blamed(str(exc))) from None
    step = physics_step_s(kwargs)
    if step is not None and step > ts_s:
        key = "step_s" if plant == "bicycle" else "timestep_s"
        raise ScenarioError(scenario.blamed(f"plant.{plant}.{key}: must be <= the control period ts_s = {ts_s:g} s, "
                                            f"got {step:g}"))
