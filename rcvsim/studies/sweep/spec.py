"""Sweep specs: a YAML file naming a base scenario, axes and metrics, expanded to combinations.

    scenario: sturn_noisy              # a registered name or a path (relative to the spec file)
    plant: bicycle                     # optional base plant / controller (or make them axes)
    set: {duration_s: 20}              # optional base `--set` overrides, KEY: VALUE
    axes:                              # spec order is the column and iteration order
      controller: [kinematic-2ws, dynamic-4ws]
      seed: {start: 0, stop: 49, step: 1}            # inclusive stop
      speed_mps: {linspace: [8.0, 16.0, 5]}
      road.friction: {uniform: [0.5, 1.0], n: 4, seed: 1}
    metrics: [max_deviation_m, max_abs_ay_mps2]
    group_by: [controller, speed_mps]  # optional; default every axis but seed
    write_runs: false                  # true: each run's directory (as `run --out` writes it)
                                       # under DIR/runs/NNNNNN/, trace.csv and figures included
    figures:                           # optional; default one line plot per metric
      - {metric: max_deviation_m, x: speed_mps}
      - {metric: max_deviation_m, x: speed_mps, y: road.friction}   # a heat map

An axis is `controller`, `plant`, `seed` or any `--set` key; its values are a list, a range
`{start, stop, step}` (stop included when it lies on the grid), `{linspace: [a, b, n]}`, or a
seeded draw `{uniform: [a, b], n, seed}` / `{integers: [lo, hi], n, seed}` (hi included).
Combinations are the product of the axes, the last axis varying fastest; a combination's
index is its position in that order. Every error is a ScenarioError naming the spec file and
the field.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import itertools
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from mpc.strict_yaml import YamlError, read_yaml_file
from rcvsim.estimation.consistency import ESTIMATION_METRIC_NAMES
from rcvsim.inputs.bounds import AXIS_NUMBER_ABS_MAX, AXIS_VALUES_MAX, INTEGER_SPAN_MAX
from rcvsim.inputs.scenario import ALL_CONTROLLER_NAMES, PLANT_NAMES, load_scenario
from rcvsim.loop.budgets import check_run_budget
from rcvsim.loop.plugin_load import PluginError, is_plugin_spec, load_factory
from rcvsim.util.config import Fields, ScenarioError, UnknownKeyError, check_number
from rcvsim.util.numbers import PATH_CHARS_MAX, cut, shown

_TOP_KEYS = ("scenario", "plant", "controller", "set", "axes", "metrics", "group_by", "figures", "write_runs")
SPECIAL_AXES = ("controller", "plant", "seed")
# Scalar entries of metrics.json that a summary can average (rcvsim.loop.metrics, rcvsim.pipeline.session,
# rcvsim.paths.path_fit); tests check each is in a real run's metrics.json.
METRIC_NAMES = ("max_deviation_m", "rms_deviation_m", "max_deviation_after_capture_m", "max_abs_ay_mps2",
                "max_abs_vy_dot_mps2", "max_abs_lat_jerk_mps3", "max_abs_steer_front_rad",
                "max_abs_steer_rear_rad", "max_vx_mps", "simulated_time_s", "steps", "qp_failures",
                "fallbacks", "realtime_factor", "wall_time_s", "completed", "left_lane", "left_lane_time_s",
                "required_lateral_accel_mps2", "friction_limit_mps2", "beyond_friction_limit")
COMBINATIONS_MAX = 100_000
_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")


@dataclasses.dataclass(frozen=True)
class Combination:
    """One run of a sweep: its settings (axis name -> value, spec order) and how to run it."""

    index: int
    scenario: str                    # as given to load_scenario
    settings: tuple[tuple[str, Any], ...]
    controller: str
    plant: str
    seed: int | None                 # None: the scenario's own
    overrides: tuple[str, ...]       # `--set` texts: the base ones, then the axes'


@dataclasses.dataclass(frozen=True)
class Figure:
    metric: str
    x: str
    y: str | None = None             # a heat map over x and y when given


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A sweep file, validated: a base scenario with its overrides, the axes (name, values)
    whose product is the rows, the metrics and group_by of the summary, its figures, and the
    default controller and plant. combinations() lists the rows in their fixed order; a
    restart checks scenario_text and input_files against the rows already written.
    """

    source: FilePath
    scenario: str                    # as given to load_scenario
    scenario_text: str               # the scenario file's content, part of the fingerprint
    base_overrides: tuple[str, ...]
    axes: tuple[tuple[str, tuple[Any, ...]], ...]
    metrics: tuple[str, ...]
    group_by: tuple[str, ...]
    figures: tuple[Figure, ...]
    controller: str
    plant: str
    write_runs: bool = False
    # Every file a row reads besides the scenario (recorded paths, OpenDRIVE roads, plug-in
    # sources), resolved: a restart checks their content (rcvsim.studies.sweep.run), since a row's result
    # depends on them as much as on the scenario's text.
    input_files: tuple[FilePath, ...] = ()

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.axes)

    def combinations(self) -> list[Combination]:
        out = []
        names = self.axis_names
        for index, values in enumerate(itertools.product(*(v for _, v in self.axes))):
            settings = dict(zip(names, values))
            overrides = self.base_overrides + tuple(override_text(k, v) for k, v in settings.items()
                                                    if k not in SPECIAL_AXES)
            out.append(Combination(index=index, scenario=self.scenario, settings=tuple(settings.items()),
                                   controller=settings.get("controller", self.controller),
                                   plant=settings.get("plant", self.plant), seed=settings.get("seed"),
                                   overrides=overrides))
        return out

    def fingerprint(self) -> str:
        """What decides every row's result: the scenario file, base overrides and the axes.
        Metrics, grouping and figures only shape the report, so they may change on a restart."""
        # The scenario by file name and content: the same spec run from another directory
        # (another relative path to the same file) is the same sweep.
        what = {"scenario": FilePath(self.scenario).name, "scenario_text": self.scenario_text,
                "set": list(self.base_overrides), "controller": self.controller, "plant": self.plant,
                "write_runs": self.write_runs,
                "axes": [[name, list(values)] for name, values in self.axes]}
        return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()


def override_text(key: str, value: Any) -> str:
    """A `--set` text for one value; JSON is YAML, so the scenario reads back the same value."""
    return f"{key}={json.dumps(value)}"


def load_sweep_spec(path: FilePath | str) -> SweepSpec:
    path = FilePath(path)
    where = cut(path.name, limit=PATH_CHARS_MAX)
    try:
        data = read_yaml_file(path, where=cut(str(path), limit=PATH_CHARS_MAX), kind="sweep spec")
    except YamlError as exc:
        raise ScenarioError(str(exc)) from None
    try:
        return _parse(data, path)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def _parse(data: Any, source: FilePath) -> SweepSpec:
    top = Fields(data, "", accepted=_TOP_KEYS)
    scenario_name = top.string("scenario")
    if not scenario_name:
        raise ScenarioError("scenario: must not be empty")
    candidate = source.parent / scenario_name
    a_file = scenario_name.endswith((".yaml", ".yml")) or "/" in scenario_name
    if a_file and not FilePath(scenario_name).is_absolute():
        scenario_name = str(candidate)       # a path is read relative to the spec file
    base = _base_overrides(top)
    scenario = load_scenario(scenario_name, overrides=base)   # a bad base fails here, in one line
    scenario_text = scenario.source.read_text(encoding="utf-8", errors="replace")   # the file it was read from
    axes_raw = top.raw("axes")
    if not isinstance(axes_raw, dict) or not axes_raw:
        raise ScenarioError(f"axes: expected a mapping of axis names to values, got {shown(axes_raw)}")
    axes = tuple((_axis_name(key), _axis_values(key, value)) for key, value in axes_raw.items())
    _check_axis_keys(scenario_name, base=base, axes=axes)
    total = math.prod(len(v) for _, v in axes)
    if total > COMBINATIONS_MAX:
        raise ScenarioError(f"axes: {total} combinations; at most {COMBINATIONS_MAX}")
    names = tuple(name for name, _ in axes)
    for key in ("controller", "plant"):
        if top.has(key) and key in names:
            raise ScenarioError(f"{key}: given both at the top and as an axis; keep one")
    controller = top.string("controller", scenario.default_controller)
    _check_controller(controller, top.at("controller"))
    plant = top.string("plant", scenario.default_plant, choices=PLANT_NAMES)
    _check_base_budget(scenario, controller=controller, plant=plant, axes=axes)
    # The estimation metrics exist in runs with `estimator: ekf` only (empty cells otherwise).
    metrics = _names(top, "metrics", choices=METRIC_NAMES + ESTIMATION_METRIC_NAMES, what="metric")
    group_by = _names(top, "group_by", choices=names, what="axis",
                      default=[n for n in names if n != "seed"], allow_empty=True)
    figures = _figures(top, metrics=metrics, axes=axes)
    input_files = _input_files(scenario_name, base=base, scenario=scenario, controller=controller, axes=axes)
    return SweepSpec(source=source, scenario=scenario_name, scenario_text=scenario_text, base_overrides=base,
                     axes=axes, metrics=metrics, group_by=group_by, figures=figures,
                     controller=controller, plant=plant, write_runs=top.boolean("write_runs", False),
                     input_files=input_files)


def _check_base_budget(scenario, *, controller: str, plant: str,
                       axes: tuple[tuple[str, tuple[Any, ...]], ...]) -> None:
    """The base scenario fits the run budget (rcvsim.loop.budgets) with each controller and plant
    the sweep runs, unless an axis sets what it depends on (the duration, a control period, a
    plant option): else every row is the same error row (`set: {duration_s: 1e308}`)."""
    names = dict(axes)
    if any(n.startswith(("duration_s", "mpc.", "controllers.", "plant.")) for n in names):
        return
    for name in names.get("controller", (controller,)):
        if is_plugin_spec(name):
            continue    # its control period is known only once it is built
        for plant_name in names.get("plant", (plant,)):
            check_run_budget(scenario=scenario, controller=name, plant=plant_name)


def _check_axis_keys(scenario_name: str, *, base: tuple[str, ...],
                     axes: tuple[tuple[str, tuple[Any, ...]], ...]) -> None:
    """Each `--set` axis names a key the scenario has (one load with the axis's first value): a
    key it lacks fails every row. Any other error may be that value's or its combination's with
    the other axes: that row's own error, recorded in the table (a sweep over a range that leaves
    the field's bounds records those rows as errors, tests/test_sweep.py)."""
    for name, values in axes:
        if name in SPECIAL_AXES:
            continue
        try:
            load_scenario(scenario_name, overrides=base + (override_text(name, values[0]),))
        except UnknownKeyError as exc:
            raise ScenarioError(f"axes.{name}: {exc}") from None
        except ScenarioError:
            pass


def _input_files(scenario_name: str, *, base: tuple[str, ...], scenario, controller: str,
                 axes: tuple[tuple[str, tuple[Any, ...]], ...]) -> tuple[FilePath, ...]:
    """The data files of the base scenario and of every path axis value, and the plug-ins'
    sources, in a stable order without repeats."""
    files = list(_data_files(scenario))
    controllers = [controller]
    for name, values in axes:
        if name == "controller":
            controllers += list(values)
        elif name.startswith("path."):     # an axis may switch the recording or the road file
            for value in values:
                files += _data_files(load_scenario(scenario_name, overrides=base + (override_text(name, value),)))
    files += [f for f in (_plugin_source(c) for c in controllers) if f is not None]
    return tuple(dict.fromkeys(f.resolve() for f in files))


def _data_files(scenario) -> list[FilePath]:
    return [f for f in (scenario.path.csv_file, scenario.path.opendrive_file) if f is not None]


def _plugin_source(controller: str) -> FilePath | None:
    """The source file of a plug-in spec (FILE.py:NAME, or MODULE:NAME's module file); None for
    a built-in controller. _check_controller has imported it already."""
    if not is_plugin_spec(controller):
        return None
    where = controller.rpartition(":")[0]
    if where.endswith(".py") or "/" in where or "\\" in where:
        return FilePath(where)
    found = importlib.util.find_spec(where)
    return FilePath(found.origin) if found is not None and found.origin not in (None, "built-in", "frozen") else None


def file_digest(path: FilePath) -> str:
    """sha256 of a file's content, read in blocks (a recording may be large)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _base_overrides(top: Fields) -> tuple[str, ...]:
    raw = top.raw("set", {})
    if not isinstance(raw, dict):
        raise ScenarioError(f"set: expected a mapping of --set keys to values, got {shown(raw)}")
    for key in raw:
        _check_key(key, top.at("set"))
    return tuple(override_text(k, _json_value(v, top.at(f"set.{k}"))) for k, v in raw.items())


def _check_key(key: Any, where: str) -> str:
    if not isinstance(key, str) or not _KEY.match(key):
        raise ScenarioError(f"{where}: {shown(key)} is not a --set key (dot-separated names, e.g. mpc.hp)")
    return key


def _axis_name(key: Any) -> str:
    name = _check_key(key, "axes")
    if name in ("name", "description", "notes"):
        raise ScenarioError(f"axes.{name}: not a setting of a run")
    return name


def _json_value(value: Any, where: str) -> Any:
    """A value a --set override can carry: numbers (finite), strings, booleans, null, lists and
    mappings of those."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ScenarioError(f"{where}: must be finite, got {value!r}")
    if isinstance(value, (list, tuple)):
        return [_json_value(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, dict):
        return {str(k): _json_value(v, f"{where}.{k}") for k, v in value.items()}
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise ScenarioError(f"{where}: expected a number, string, boolean or list, got {shown(value)}")


def _axis_values(name: str, raw: Any) -> tuple[Any, ...]:
    where = f"axes.{name}"
    if isinstance(raw, list):
        if not raw:
            raise ScenarioError(f"{where}: the list is empty")
        values = [_json_value(v, f"{where}[{i}]") for i, v in enumerate(raw)]
    elif isinstance(raw, dict):
        values = _generated(raw, where)
    else:
        raise ScenarioError(f"{where}: expected a list, {{start, stop, step}}, {{linspace: [a, b, n]}}, "
                            f"{{uniform: [a, b], n, seed}} or {{integers: [lo, hi], n, seed}}, got {shown(raw)}")
    if len(values) > AXIS_VALUES_MAX:
        raise ScenarioError(f"{where}: {len(values)} values; at most {AXIS_VALUES_MAX}")
    keys = [json.dumps(v, sort_keys=True) for v in values]
    if len(set(keys)) != len(keys):
        duplicate = next(k for k in keys if keys.count(k) > 1)
        raise ScenarioError(f"{where}: {duplicate} is listed twice")
    for i, value in enumerate(values):
        _check_special(name, value, f"{where}[{i}]")
    return tuple(values)


def _check_controller(value: Any, where: str) -> None:
    """A built-in name or a plug-in spec (MODULE:NAME / FILE.py:NAME), found before any row runs."""
    if isinstance(value, str) and is_plugin_spec(value):
        try:
            load_factory(value)
        except PluginError as exc:
            raise ScenarioError(f"{where}: {exc}") from None
        return
    if value not in ALL_CONTROLLER_NAMES:
        raise ScenarioError(f"{where}: unknown {shown(value)}; accepted: {', '.join(ALL_CONTROLLER_NAMES)} "
                            f"or MODULE:NAME / FILE.py:NAME for a plug-in")


def _check_special(name: str, value: Any, where: str) -> None:
    if name == "controller":
        _check_controller(value, where)
    if name == "plant" and value not in PLANT_NAMES:
        raise ScenarioError(f"{where}: unknown {shown(value)}; accepted: {', '.join(PLANT_NAMES)}")
    if name == "seed" and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
        raise ScenarioError(f"{where}: a seed must be a non-negative integer, got {shown(value)}")


def _tidy(value: float) -> float:
    """12 significant digits: 0.1 * 3 is listed as 0.3, not 0.30000000000000004."""
    return float(f"{value:.12g}")


def _generated(raw: dict, where: str) -> list:
    kinds = [k for k in ("start", "linspace", "uniform", "integers") if k in raw]
    if len(kinds) != 1:
        raise ScenarioError(f"{where}: expected exactly one of start (with stop, step), linspace, uniform, integers")
    kind = kinds[0]
    if kind == "start":
        f = Fields(raw, where, accepted=("start", "stop", "step"))
        start, stop, step = (_axis_number(f.raw(k), f.at(k)) for k in ("start", "stop", "step"))
        if step == 0 or (stop - start) / step < 0:
            raise ScenarioError(f"{f.at('step')}: must step from start towards stop, got {step:g}")
        span = (stop - start) / step
        if not span < AXIS_VALUES_MAX:   # also inf, for a step near the smallest float
            raise ScenarioError(f"{where}: more than {AXIS_VALUES_MAX} values ({span:.3g} steps)")
        count = math.floor(span * (1 + 1e-12) + 1e-9) + 1
        if count > AXIS_VALUES_MAX:
            raise ScenarioError(f"{where}: {count} values; at most {AXIS_VALUES_MAX}")
        if all(isinstance(raw[k], int) and not isinstance(raw[k], bool) for k in ("start", "stop", "step")):
            return [raw["start"] + i * raw["step"] for i in range(count)]
        return [_tidy(start + i * step) for i in range(count)]
    if kind == "linspace":
        f = Fields(raw, where, accepted=("linspace",))
        bounds = raw["linspace"]
        if not isinstance(bounds, list) or len(bounds) != 3:
            raise ScenarioError(f"{f.at('linspace')}: expected [first, last, count], got {shown(bounds)}")
        first = _axis_number(bounds[0], f"{f.at('linspace')}[0]")
        last = _axis_number(bounds[1], f"{f.at('linspace')}[1]")
        count = _count(bounds[2], f"{f.at('linspace')}[2]")
        return [_tidy(v) for v in np.linspace(first, last, count)]
    f = Fields(raw, where, accepted=(kind, "n", "seed"))
    bounds = raw[kind]
    if not isinstance(bounds, list) or len(bounds) != 2:
        raise ScenarioError(f"{f.at(kind)}: expected [low, high], got {shown(bounds)}")
    count = _count(f.raw("n"), f.at("n"))
    rng = np.random.default_rng(f.integer("seed", minimum=0))
    if kind == "uniform":
        low, high = (_axis_number(b, f"{f.at(kind)}[{i}]") for i, b in enumerate(bounds))
        if not low < high:
            raise ScenarioError(f"{f.at(kind)}: low must be below high, got {shown(bounds)}")
        return [float(v) for v in rng.uniform(low, high, count)]
    for i, bound in enumerate(bounds):
        if isinstance(bound, bool) or not isinstance(bound, int):
            raise ScenarioError(f"{f.at(kind)}[{i}]: expected an integer, got {shown(bound)}")
        _axis_number(bound, f"{f.at(kind)}[{i}]")
    low, high = bounds
    if high - low + 1 > INTEGER_SPAN_MAX:
        raise ScenarioError(f"{f.at(kind)}: spans {high - low + 1} integers; at most {INTEGER_SPAN_MAX} "
                            f"(they are drawn from a list held in memory)")
    if high - low + 1 < count:
        raise ScenarioError(f"{f.at(kind)}: {count} distinct integers do not fit in [{low}, {high}]")
    # Distinct draws: an axis lists each value once.
    return [int(v) for v in rng.choice(np.arange(low, high + 1), size=count, replace=False)]


def _axis_number(value: Any, where: str) -> float:
    return check_number(value, where, minimum=-AXIS_NUMBER_ABS_MAX, maximum=AXIS_NUMBER_ABS_MAX)


def _count(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= AXIS_VALUES_MAX:
        raise ScenarioError(f"{where}: expected an integer in 1..{AXIS_VALUES_MAX}, got {shown(value)}")
    return value


def _names(top: Fields, key: str, *, choices: Sequence[str], what: str, default: Any = ...,
           allow_empty: bool = False) -> tuple[str, ...]:
    raw = top.raw(key, default)
    if not isinstance(raw, list) or (not raw and not allow_empty):
        raise ScenarioError(f"{key}: expected a list of {what} names, got {shown(raw)}")
    for i, name in enumerate(raw):
        if name not in choices:
            raise ScenarioError(f"{key}[{i}]: unknown {what} {shown(name)}; accepted: {', '.join(choices)}")
    if len(set(raw)) != len(raw):
        raise ScenarioError(f"{key}: a {what} is listed twice")
    return tuple(raw)


def _figures(top: Fields, *, metrics: Sequence[str], axes) -> tuple[Figure, ...]:
    varying = [name for name, values in axes if len(values) > 1 and name not in ("controller", "seed")]
    if not top.has("figures"):
        if not varying:
            return ()
        default = [Figure(metric=m, x=varying[0]) for m in metrics]
        if len(varying) > 1:
            default.append(Figure(metric=metrics[0], x=varying[0], y=varying[1]))
        return tuple(default)
    raw = top.raw("figures")
    if not isinstance(raw, list):
        raise ScenarioError(f"figures: expected a list of {{metric, x[, y]}}, got {shown(raw)}")
    names = [name for name, _ in axes]
    out = []
    for i, item in enumerate(raw):
        f = Fields(item, f"figures[{i}]", accepted=("metric", "x", "y"))
        y = f.string("y", None, choices=names) if f.has("y") else None
        out.append(Figure(metric=f.string("metric", choices=metrics), x=f.string("x", choices=names), y=y))
        if y == out[-1].x:
            raise ScenarioError(f"{f.at('y')}: must differ from x")
    return tuple(out)
