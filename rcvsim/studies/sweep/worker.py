"""One sweep row in a worker process: the same path as `rcvsim run`, returning a plain dict.

The module imports only the standard library at the top: the local pool's fork server imports
what a row runs (ROW_MODULES, by rcvsim.studies.sweep.preload) once the BLAS thread counts are
set (rcvsim.util.workers.WorkerPool), while the sweep's own process still reads the spec, and
every worker is a fork of it that has them (rcvsim.studies.sweep.engines.LocalPool).
"""

from __future__ import annotations

import importlib
import time

# What _simulate imports: about 0.3 s of an interpreter's start, most of a short row's cost on its first.
ROW_MODULES = ("rcvsim.inputs.scenario", "rcvsim.pipeline.run", "rcvsim.pipeline.session", "rcvsim.util.files")
# What warm_up runs: the default controller's first steps on the bicycle plant (its kernels are
# the MPC's, whatever the plant), long enough that every kernel of a step has run.
WARM_UP_SCENARIO, WARM_UP_OVERRIDES = "sturn", ("duration_s=0.2",)
__all__ = ["ROW_MODULES", "WARM_UP_SCENARIO", "import_row_modules", "row_error", "run_row", "warm_up"]


def import_row_modules() -> None:
    """Import ROW_MODULES; one that fails is left to each row to report (its one-line error)."""
    for name in ROW_MODULES:
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001 - a broken install is each row's one-line error, as without this
            break


def warm_up() -> None:
    """Run WARM_UP_SCENARIO's default controller for a few steps, writing nothing, so that the
    compiled kernels it loads from numba's cache (numba's own registries, then each kernel: ~0.2 s,
    a short row's first-row cost) are loaded once in the fork server and every worker forked from
    it has them: the second worker no longer pays them again. A row of another controller still
    loads its own kernels, on top of the shared ones (reference, condensing, QP). A failure is
    left to the rows to report (each its one-line error)."""
    try:
        from rcvsim.inputs.scenario import load_scenario
        from rcvsim.pipeline.session import build_world

        scenario = load_scenario(WARM_UP_SCENARIO, overrides=list(WARM_UP_OVERRIDES))
        build_world(scenario=scenario, controller=scenario.default_controller, plant="bicycle").run(seed=None)
    except Exception:  # noqa: BLE001 - a broken install is each row's one-line error, as without this
        pass


def run_row(combination, run_root: str | None = None) -> dict:
    """Run one combination; never raises an Exception: a rejected input or a failing run is a
    row with status "error" and a one-line message.

    run_root: when given, the run's directory is written as `rcvsim run --out` writes it, to
    run_root/NNNNNN/ (the combination's index), replacing what an interrupted attempt left.
    Returns {"index", "status", "error", "wall_time_s", "metrics"} with metrics as in the run's
    metrics.json (scenario, controller, plant, seed included), {} for an error row.
    """
    start = time.perf_counter()
    try:
        metrics = _simulate(combination, run_root=run_root)
        status, error = metrics["status"], ""
    except Exception as exc:  # noqa: BLE001 - every failure of one row is that row's, not the sweep's
        metrics, status, error = {}, "error", row_error(exc)
    return {"index": combination.index, "status": status, "error": error,
            "wall_time_s": time.perf_counter() - start, "metrics": metrics}


def _simulate(combination, *, run_root: str | None) -> dict:
    from pathlib import Path

    from rcvsim.inputs.scenario import load_scenario
    from rcvsim.pipeline.run import run_and_write
    from rcvsim.pipeline.session import build_world, run_metrics
    from rcvsim.util.files import jsonable

    scenario = load_scenario(combination.scenario, overrides=combination.overrides)
    world = build_world(scenario=scenario, controller=combination.controller, plant=combination.plant)
    run_dir = None
    if run_root is not None:
        run_dir = Path(run_root) / f"{combination.index:06d}"
        if run_dir.is_symlink():   # the sweep owns --out: a link there must not send the run elsewhere
            run_dir.unlink()
    # The spec's controller string names the row (a plug-in spec stays as written), as in the table.
    run = run_and_write(world=world, run_dir=run_dir, overwrite=True, seed=combination.seed,
                        controller=combination.controller)
    return jsonable(run_metrics(run.result, scenario=scenario, controller=combination.controller,
                                plant=combination.plant, seed=combination.seed))


def row_error(exc: BaseException) -> str:
    """The message users see for `rcvsim run`'s bad input (ScenarioError, ParameterError) as it
    is; anything else prefixed with its class; one line, at most MESSAGE_CHARS_MAX characters."""
    from mpc.params import ParameterError
    from rcvsim.util.config import ScenarioError
    from rcvsim.util.numbers import one_line

    text = str(exc) if isinstance(exc, (ScenarioError, ParameterError)) else f"{type(exc).__name__}: {exc}"
    return one_line(text) or one_line(type(exc).__name__)

