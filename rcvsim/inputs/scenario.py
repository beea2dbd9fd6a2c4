"""Scenarios: a validated, frozen description of one test, loaded from YAML.

A scenario names the path (u-turn, segment chain, CSV recording or OpenDRIVE road), the road surface and
width, the speed reference, sensor noise, time limit, the common MPC settings and each
controller's tuning. `load_scenario` accepts a registered name (a file in `scenarios/`) or a
path, applies `--set KEY=VALUE` overrides to the raw YAML, and validates everything; every
error is a ScenarioError whose message names the file and field.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path as FilePath
from typing import Any

from mpc.baselines import BASELINE_NAMES, BaselineConfig
from mpc.controller import (
    DELAY_COMPENSATIONS,
    KINEMATIC_POINTS,
    OSQP_EPS_MAX,
    OSQP_EPS_MIN,
    ConfigError,
    MpcConfig,
    check_rate_table,
)
from mpc.lag_model import ACTUATOR_MODELS
from mpc.reference import DIFFERENCES, REFERENCE_STEPS
from mpc.residual import REFERENCE_RESIDUALS
from mpc.schedule import ScheduleError, schedule_from_mapping
from mpc.side_slip import PREDICTION_SIDE_SLIPS, REFERENCE_SIDE_SLIPS
from mpc.solvers import ALL_SOLVERS
from mpc.strict_yaml import YamlError, load_yaml_text, read_yaml_file
from rcvsim.estimation.config import CHANNEL_KEYS, ChannelSpec, parse_channels, parse_estimator
from rcvsim.inputs.bounds import check_scenario_bounds
from rcvsim.inputs.deadline import DEADLINE_KEYS, DeadlineSpec, parse_deadline
from rcvsim.inputs.names import CONTROLLER_NAMES, PLANT_NAMES
from rcvsim.paths.path_csv import CONDITIONINGS, DEFAULT_REFINEMENT, REFINEMENTS, CsvColumns, CsvPathError
from rcvsim.paths.speed_profile import KINDS as SPEED_PROFILE_KINDS
from rcvsim.paths.speed_profile import SpeedProfileSpec
from rcvsim.road.road import Road
from rcvsim.util.config import Fields, ScenarioError, check_number
from rcvsim.util.locations import ASSETS_DIR, SCENARIO_DIR
from rcvsim.util.numbers import PATH_CHARS_MAX, cut, shown

# Default tunings of the four MPCs, used where a scenario gives none (see the file's notes).
DEFAULT_TUNING_FILE = ASSETS_DIR / "rcv" / "tuning.yaml"
# The controller a scenario without a `controllers:` section runs by default.
DEFAULT_CONTROLLER = "dynamic-2ws"
ALL_CONTROLLER_NAMES = CONTROLLER_NAMES + BASELINE_NAMES
SURFACE_TYPES = ("flat", "inclined_plane", "profile", "opendrive")
SEGMENT_TYPES = ("straight", "arc", "clothoid")

_TOP_KEYS = ("name", "description", "path", "surface", "road", "speed_mps", "seed", "noise",
             "duration_s", "equations", "start", "mpc", "controllers", "baselines", "plant", "notes",
             "speed_profile", "estimator", "controller_deadline")
_SPEED_PROFILE_KEYS = ("kind", "lateral_accel_max_mps2", "accel_max_mps2", "decel_max_mps2", "jerk_max_mps3")
_CSV_KEYS = ("file", "columns", "conditioning", "noise_m", "heading_window", "closed", "refine")
_OPENDRIVE_KEYS = ("file", "road", "lane")
_BASELINE_KEYS = ("lookahead_time_s", "lookahead_min_m", "stanley_gain", "stanley_softening_mps",
                  "speed_gain_1ps", "steer_rate_max_radps")
_MPC_KEYS = ("ts_s", "hp", "hc", "ax_max_mps2", "ax_rate_max_mps3", "steer_max_rad", "solver",
             "osqp_eps", "osqp_polish", "rear_steer_reference", "reference_differences", "reference_step",
             "kinematic_point", "reference_side_slip", "delay_compensation", "actuator_model", "failure_streak_max",
             "command_filter_hz", "stop_hold_speed_mps", "safety_cutoff_m", "steer_rate_by_speed",
             "steer_rate_by_curvature", "steer_offset_time_constant_s", "model", "prediction_substeps",
             "prediction_side_slip", "reference_residual")
_TUNING_KEYS = ("q", "r", "p", "steer_rate_max_radps", "rear_steer_rate_max_radps", "hp", "hc", "ts_s",
                "ax_rate_max_mps3", "kinematic_point", "reference_side_slip", "actuator_model", "rear_steer_reference",
                "rear_counter_phase_fade_mps", "reference_side_slip_fade_mps", "schedule", "steer_rate_by_speed")
# Table 4.1 plus the network-RTK bound on X and Y.
THESIS_NOISE_SIGMA = {"vx_mps": 0.1, "yaw_rad": 0.018, "x_m": 0.015, "y_m": 0.015,
                      "vy_mps": 0.1, "yaw_rate_radps": 0.018}
THESIS_RTK_M = 0.025
# Sensor latency and actuation dead time: a car's are 0.02-0.2 s; a value beyond 1 s is a typo.
DELAY_MAX_S = 1.0
# Each channel's sensor latency unless the scenario states one (NoiseSpec and its parser).
NO_LATENCY_S = 0.0


@dataclasses.dataclass(frozen=True)
class NoiseSpec:
    """Gaussian measurement noise (standard deviations) plus a uniform RTK error on X and Y,
    sensor latency per state channel and actuation dead time (rcvsim.loop.sensors, rcvsim.loop.dead_time).

    `enabled` switches the random errors only; latency and dead time apply whenever nonzero.
    """

    enabled: bool = False
    sigma: Mapping[str, float] = dataclasses.field(default_factory=lambda: dict(THESIS_NOISE_SIGMA))
    rtk_m: float = THESIS_RTK_M
    latency_s: Mapping[str, float] = dataclasses.field(
        default_factory=lambda: dict.fromkeys(THESIS_NOISE_SIGMA, NO_LATENCY_S))
    actuation_delay_s: float = 0.0
    # The car's channels that `estimator: ekf` fuses (rcvsim.estimation.config); unused otherwise.
    channels: ChannelSpec = ChannelSpec()

    def uniform_latency_s(self) -> float | None:
        """The latency if every channel has the same one, else None."""
        values = set(self.latency_s.values())
        return values.pop() if len(values) == 1 else None


@dataclasses.dataclass(frozen=True)
class PathSpec:
    kind: str                        # "uturn", "segments", "csv" or "opendrive"
    spacing_m: float
    start_xy_m: tuple[float, float]
    start_heading_rad: float
    uturn: Mapping[str, float] | None = None
    segments: tuple[Mapping[str, Any], ...] = ()
    csv_file: FilePath | None = None
    csv_columns: CsvColumns = CsvColumns(kind="xy")
    csv_conditioning: str = "spline"
    csv_noise_m: float | str = "auto"   # a number [m] or "auto" (estimated from the recording)
    csv_closed: bool | None = None       # None: detect a closed loop
    # After the spline: "knots" (the default, rcvsim.paths.knot_fit), "none" or "curvature"
    # (rcvsim.paths.curvature_fit).
    csv_refine: str = DEFAULT_REFINEMENT
    heading_window: int = 1
    opendrive_file: FilePath | None = None
    opendrive_roads: tuple[str, ...] = ()   # road ids, driven in this order
    opendrive_lane: int | None = None       # None: the first right-hand driving lane


@dataclasses.dataclass(frozen=True)
class RoadSpec:
    """The scenario's `road:` section; its defaults are rcvsim.road.road.Road's."""

    width_m: float = Road.width_m
    shoulder_m: float = Road.shoulder_m
    friction: float = Road.friction


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One validated scenario (frozen). What a plug-in controller usually reads:

    name, description   the scenario's name and one-line description
    source              the YAML file it came from (a stand-in path for a mapping)
    speed_mps           the top speed [m/s] (the constant reference without a speed profile)
    duration_s          the time limit of a run [s]
    road                RoadSpec: width_m (paved), shoulder_m, friction (μ)
    baselines           BaselineConfig: ts_s (a plug-in's control period), ax_max_mps2 (its ax
                        limit), steer_max_rad, steer_rate_max_radps and the baselines' tuning
    controllers         name -> MpcConfig of each MPC the scenario (or assets/rcv/tuning.yaml) tunes
    noise               NoiseSpec: sensor noise, latency_s and actuation_delay_s the plug-in sees
    estimator           "none" or "ekf" (the measured state is then the EKF's estimate)
    speed_profile       SpeedProfileSpec: kind "constant" or "limit" (the path's speed_at/accel_at
                        already follow it)
    path, surface       the path and surface as specified (the geometry is the `path` argument)
    raw                 the YAML mapping after --set overrides, for anything else
    """

    name: str
    description: str
    source: FilePath
    path: PathSpec
    surface: Mapping[str, Any]
    road: RoadSpec
    speed_mps: float
    seed: int
    noise: NoiseSpec
    duration_s: float
    equations: str
    start_lateral_offset_m: float
    start_heading_offset_rad: float
    default_controller: str
    default_plant: str
    controllers: Mapping[str, MpcConfig]
    baselines: BaselineConfig
    plant_options: Mapping[str, Mapping[str, Any]]
    raw: Mapping[str, Any]
    # The `--set KEY=VALUE` texts applied to the file's data (raw): errors found later (budgets,
    # plant options, the road) are blamed on the override that put the field there.
    overrides: tuple[str, ...] = ()
    speed_profile: SpeedProfileSpec = SpeedProfileSpec()
    # Controllers whose tuning came from DEFAULT_TUNING_FILE, not from the scenario.
    default_tuned: frozenset[str] = frozenset()
    # "none": the controller gets the sensors' measurements (the thesis); "ekf": rcvsim.estimation.
    estimator: str = "none"
    # False: duration_s was not stated; the run's limit then follows from the path's length and
    # speed profile (rcvsim.pipeline.session.default_duration_s), and duration_s is only the budget check's.
    duration_stated: bool = True
    # mpc.model: the identified vehicle model the MPCs predict with (rcvsim.inputs.model_file), or None.
    vehicle_model: Any = None
    # The controller's wall-clock budget and a plug-in's hard limit (rcvsim.inputs.deadline).
    controller_deadline: DeadlineSpec = DeadlineSpec()

    def tuning_source(self, name: str) -> str:
        """'scenario', 'default' (assets/rcv/tuning.yaml) or 'baselines' for pure pursuit/Stanley."""
        if name in BASELINE_NAMES:
            return "baselines"
        return "default" if name in self.default_tuned else "scenario"

    def controller_config(self, name: str) -> MpcConfig | BaselineConfig:
        if name in BASELINE_NAMES:
            return self.baselines
        if name not in CONTROLLER_NAMES:
            raise ScenarioError(f"controller: unknown {name!r}; accepted: {', '.join(ALL_CONTROLLER_NAMES)}")
        return self.controllers[name]

    def blamed(self, message: str) -> str:
        """`message` ('field: problem') prefixed with the `--set` that put the field there, else
        with the scenario file's name: the line a builder of the scenario's world raises."""
        return _blamed(ScenarioError(message), source_name=self.source.name, overrides=self.overrides)


def scenario_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def resolve_scenario_file(name_or_path: str) -> FilePath:
    candidate = FilePath(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or "/" in name_or_path:
        shown_name = cut(name_or_path, limit=PATH_CHARS_MAX)
        _check_regular_file(candidate, cannot=f"{shown_name}: cannot read scenario file",
                            missing=f"{shown_name}: scenario file not found",
                            irregular=f"{shown_name}: not a regular file (a scenario is a .yaml file)")
        return candidate
    registered = SCENARIO_DIR / f"{name_or_path}.yaml"
    try:
        known = registered.is_file()
        # Not a name but a file that exists (`prose.txt`, `my_scenario`): read it as the file it
        # is, so what is wrong with it is said, not that no scenario has that name.
        existing = not known and candidate.is_file()
    except (OSError, ValueError):   # a name too long for the file system, a NUL byte: no scenario either
        known = existing = False
    if existing:
        return candidate.resolve()
    if not known:
        raise ScenarioError(f"scenario: unknown {shown(name_or_path)}; accepted: {', '.join(scenario_names())} "
                            "or a path to a .yaml file")
    return registered


def _check_regular_file(path: FilePath, *, cannot: str, missing: str, irregular: str) -> FilePath:
    """path resolved, or a ScenarioError with the message for what is wrong with it."""
    try:
        resolved = path.resolve()
        exists, regular = resolved.exists(), resolved.is_file()
    except RuntimeError:   # pathlib's word for a symbolic link that leads back to itself
        raise ScenarioError(f"{cannot} (a symbolic link that loops back on itself)") from None
    except (OSError, ValueError) as exc:   # a name too long for the file system, a NUL byte
        raise ScenarioError(f"{cannot} ({getattr(exc, 'strerror', None) or exc})") from None
    if not exists:
        raise ScenarioError(missing)
    if not regular:
        raise ScenarioError(irregular)
    return resolved


def parse_override(text: str) -> tuple[list[str], Any]:
    """'a.b=VALUE' -> (['a', 'b'], parsed VALUE) with VALUE read as YAML."""
    if "=" not in text:
        raise ScenarioError(f"--set {cut(text)}: expected KEY=VALUE, e.g. speed_mps=8")
    key, value_text = text.split("=", 1)
    keys = key.strip().split(".")
    if not all(keys):
        raise ScenarioError(f"--set {cut(text)}: empty key")
    try:
        value = load_yaml_text(value_text, where="value") if value_text.strip() else None
    except YamlError as exc:
        if exc.problem.startswith("not valid YAML"):
            # The parser's reason, without "at line 1, column N": the value is one line.
            reason = exc.problem.partition(": ")[2]
            problem = f"is not valid YAML ({reason})" if reason else "is not valid YAML"
        else:
            problem = f"refused: {exc.problem}"
        raise ScenarioError(f"--set {cut(text)}: value {problem}") from None
    return keys, value


def apply_overrides(data: dict, overrides: Sequence[str]) -> dict:
    data = copy.deepcopy(data)
    for text in overrides:
        keys, value = parse_override(text)
        node = data
        for depth, key in enumerate(keys[:-1]):
            child = node.get(key)
            if child is None:
                child = node[key] = {}
            if not isinstance(child, dict):
                raise ScenarioError(f"--set {cut(text)}: {cut('.'.join(keys[:depth + 1]))} is not a mapping")
            node = child
        node[keys[-1]] = value
    return data


def load_scenario(name_or_path: str, *, overrides: Sequence[str] = ()) -> Scenario:
    source = resolve_scenario_file(name_or_path)
    try:
        data = read_yaml_file(source, where=cut(source.name, limit=PATH_CHARS_MAX), kind="scenario file")
    except YamlError as exc:
        hint = "" if source.suffix in (".yaml", ".yml") else "; a scenario file is YAML (see scenarios/sturn.yaml)"
        raise ScenarioError(f"{exc}{hint}") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"{source.name}: expected a mapping at the top level (keys such as name, path, "
                            f"speed_mps; see scenarios/sturn.yaml), got {_yaml_kind(data)}")
    data = apply_overrides(data, overrides)
    try:
        return _parse(data, source, overrides=tuple(overrides))
    except ScenarioError as exc:
        raise type(exc)(_blamed(exc, source_name=source.name, overrides=overrides)) from None


def scenario_from_mapping(data: Mapping[str, Any], *, source_name: str, overrides: Sequence[str] = ()) -> Scenario:
    """A scenario from an in-memory mapping (the YAML file's content). source_name stands in
    for the file name in every error message; a relative path.csv.file is read relative to
    source_name's directory (the current directory for a bare name)."""
    if not isinstance(source_name, str) or not source_name.strip():
        raise ScenarioError(f"source_name: expected a non-empty name for error messages, got {shown(source_name)}")
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{cut(source_name)}: expected a mapping at the top level")
    data = apply_overrides(dict(data), overrides)
    source = FilePath(source_name)
    try:
        return _parse(data, source, overrides=tuple(overrides))
    except ScenarioError as exc:
        raise type(exc)(_blamed(exc, source_name=cut(source_name), overrides=overrides)) from None


def _blamed(exc: ScenarioError, *, source_name: str, overrides: Sequence[str]) -> str:
    """The error prefixed with what it is about: the `--set KEY=VALUE` that put the field there
    (its key the field or within it, the field within its key: `--set speed_mp=8` is the
    override's mistake, not the file's), else the file. The last such override wins, as it
    did when applied."""
    message = str(exc)
    field = message.partition(": ")[0]
    for text in reversed(overrides):
        key = text.partition("=")[0].strip()
        if key and (field == key or field.startswith((f"{key}.", f"{key}[")) or key.startswith(f"{field}.")):
            return f"--set {cut(text)}: {message}"
    return f"{source_name}: {message}"


def _yaml_kind(data: Any) -> str:
    if isinstance(data, str):
        return "text"
    if data is None:
        return "an empty file"
    return {list: "a list"}.get(type(data), f"a {type(data).__name__}")


def _parse(data: dict, source: FilePath, *, overrides: tuple[str, ...] = ()) -> Scenario:
    """The Scenario of one scenario mapping (after --set), read section by section in the order
    the checks run: the first error a bad file has is the first one reported."""
    top = Fields(data, "", accepted=_TOP_KEYS)
    name = top.string("name", source.stem)
    description = top.string("description", "")
    path = _parse_path(top.section("path", accepted=("spacing_m", "start", "uturn", "segments", "csv", "opendrive")),
                       source)
    surface = _parse_surface(top, path)
    road = _parse_road(top.section("road", accepted=("width_m", "shoulder_m", "friction"), default={}))
    speed = top.number("speed_mps", positive=True)
    seed = top.integer("seed", 0, minimum=0)
    noise = _parse_noise(top.raw("noise", {}))
    duration = top.number("duration_s", 120.0, positive=True)
    equations = top.string("equations", "corrected", choices=("corrected", "printed"))
    # Its keys are checked here; its offsets, which need the road, with the scenario's last fields.
    start = top.section("start", accepted=("lateral_offset_m", "heading_offset_rad"), default={})
    mpc_f = top.section("mpc", accepted=_MPC_KEYS, default={})
    common, vehicle_model = _parse_mpc(mpc_f, noise, source, overrides=overrides)
    controllers, default_tuned, default_controller = _parse_controllers(top.raw("controllers", None), common=common,
                                                                        mpc_f=mpc_f, equations=equations)
    baselines = _parse_baselines(top.section("baselines", accepted=_BASELINE_KEYS, default={}), common=common)
    default_plant, plant_options = _parse_plant(top.section("plant", accepted=("default", *PLANT_NAMES), default={}))
    speed_profile = _parse_speed_profile(top.section("speed_profile", accepted=_SPEED_PROFILE_KEYS, default={}))
    estimator = _parse_estimator(top.raw("estimator", Scenario.estimator), noise)
    scenario = Scenario(
        name=name, description=description, source=source, path=path, surface=dict(surface),
        road=road, speed_mps=speed, seed=seed, noise=noise, duration_s=duration,
        duration_stated=top.has("duration_s"),
        equations=equations,
        start_lateral_offset_m=_start_offset(start, road),
        start_heading_offset_rad=start.number("heading_offset_rad", 0.0),
        default_controller=default_controller, default_plant=default_plant,
        controllers=controllers, baselines=baselines, plant_options=plant_options, raw=data,
        speed_profile=speed_profile, default_tuned=default_tuned,
        estimator=estimator, overrides=overrides, vehicle_model=vehicle_model,
        controller_deadline=parse_deadline(top.section("controller_deadline", accepted=DEADLINE_KEYS, default={}),
                                           ts_s=common["ts_s"]))
    # What the vehicle can do and the other stated ranges (docs/bounds.md).
    check_scenario_bounds(scenario)
    return scenario


def _parse_surface(top: Fields, path: PathSpec) -> Mapping[str, Any]:
    """The `surface:` mapping as given (its type checked; the surface builder reads the rest)."""
    # An OpenDRIVE road brings its own surface (elevation and superelevation); `surface:` overrides it.
    surface = top.raw("surface", {"type": "opendrive" if path.kind == "opendrive" else "flat"})
    if not isinstance(surface, Mapping) or surface.get("type") not in SURFACE_TYPES:
        kind = surface.get("type") if isinstance(surface, Mapping) else surface
        raise ScenarioError(f"surface.type: unknown {shown(kind)}; accepted: {', '.join(SURFACE_TYPES)}")
    if surface.get("type") == "opendrive":
        if path.kind != "opendrive":
            raise ScenarioError("surface.type: opendrive needs path.opendrive (the surface comes from the file)")
        Fields(surface, "surface", accepted=("type",))
    return surface


def _parse_road(road_f: Fields) -> RoadSpec:
    # Every default below is its dataclass's own (RoadSpec.width_m is the field's default), so
    # each is stated once, where the field is.
    return RoadSpec(width_m=road_f.number("width_m", RoadSpec.width_m, positive=True),
                    shoulder_m=road_f.number("shoulder_m", RoadSpec.shoulder_m, minimum=0.0),
                    friction=road_f.number("friction", RoadSpec.friction, positive=True))


def _parse_mpc(mpc_f: Fields, noise: NoiseSpec, source: FilePath, *,
               overrides: tuple[str, ...]) -> tuple[dict[str, Any], Any]:
    """(the `mpc:` settings every MPC shares, as MpcConfig keyword arguments; mpc.model's
    vehicle model or None)."""
    common = _mpc_choices(mpc_f)
    common["compensated_delay_s"] = _compensated_delay_s(common["delay_compensation"], noise,
                                                         where=mpc_f.at("delay_compensation"))
    vehicle_model = _vehicle_model(mpc_f, source, overrides=overrides)
    if vehicle_model is not None and not mpc_f.has("prediction_substeps"):
        # The model is predicted in the sub-steps its fit simulated (model_file's docstring).
        common["prediction_substeps"] = vehicle_model.prediction_substeps
    if vehicle_model is not None and not mpc_f.has("prediction_side_slip"):
        # The kinematic lag model predicts the identified car's steady side slip (model_file's docstring).
        common["prediction_side_slip"] = "steady"
    if vehicle_model is not None and not mpc_f.has("reference_residual"):
        # The QP predicts with the identified model, not as if the reference were its trajectory
        # (model_file's docstring).
        common["reference_residual"] = "across_path"
    if vehicle_model is not None and common["delay_compensation"] != "none":
        # The identified dead time is the car's: the MPC predicts through it too (model_file's docstring).
        common["compensated_delay_s"] += vehicle_model.dead_time_front_s
    # The thesis's Hc is 19 with Hp 24; a shorter Hp alone (e.g. --set mpc.hp=10) takes Hc = Hp.
    common["hc"] = mpc_f.integer("hc", min(MpcConfig.hc, common["hp"]), minimum=1)
    if common["hc"] > common["hp"]:
        raise ScenarioError(f"mpc.hc: must satisfy 1 <= hc <= hp ({common['hp']}), got {common['hc']}")
    # Failed QP steps in a row before the MPC brakes to a stop; default hc (its plan runs out).
    common["failure_streak_max"] = (mpc_f.integer("failure_streak_max", minimum=1)
                                    if mpc_f.has("failure_streak_max") else None)
    common.update(_mpc_toolbox(mpc_f, ts_s=common["ts_s"]))
    if (common["failure_streak_max"] or 0) > common["hp"]:
        raise ScenarioError(f"mpc.failure_streak_max: must satisfy 1 <= failure_streak_max <= hp "
                            f"({common['hp']}), got {common['failure_streak_max']}")
    return common, vehicle_model


def _mpc_choices(mpc_f: Fields) -> dict[str, Any]:
    """The `mpc:` numbers and choices read as they are, each with MpcConfig's default."""
    return {
        "ts_s": mpc_f.number("ts_s", MpcConfig.ts_s, positive=True),
        "hp": mpc_f.integer("hp", MpcConfig.hp, minimum=1),
        "ax_max_mps2": mpc_f.number("ax_max_mps2", MpcConfig.ax_max_mps2, positive=True),
        "ax_rate_max_mps3": mpc_f.number("ax_rate_max_mps3", MpcConfig.ax_rate_max_mps3, positive=True),
        "steer_max_rad": mpc_f.number("steer_max_rad", MpcConfig.steer_max_rad, positive=True),
        "solver": mpc_f.string("solver", MpcConfig.solver, choices=ALL_SOLVERS),
        "osqp_eps": mpc_f.number("osqp_eps", MpcConfig.osqp_eps, minimum=OSQP_EPS_MIN, maximum=OSQP_EPS_MAX),
        "osqp_polish": mpc_f.boolean("osqp_polish", MpcConfig.osqp_polish),
        "rear_steer_reference": mpc_f.string("rear_steer_reference", MpcConfig.rear_steer_reference,
                                             choices=("zero", "counter_phase")),
        "reference_differences": mpc_f.string("reference_differences", MpcConfig.reference_differences,
                                              choices=DIFFERENCES),
        # The thesis's scenarios (scenarios/*.yaml) say "thesis", so the reproduction keeps eq 4.7.
        "reference_step": mpc_f.string("reference_step", MpcConfig.reference_step, choices=REFERENCE_STEPS),
        "kinematic_point": mpc_f.string("kinematic_point", MpcConfig.kinematic_point, choices=KINEMATIC_POINTS),
        "reference_side_slip": mpc_f.string("reference_side_slip", MpcConfig.reference_side_slip,
                                            choices=REFERENCE_SIDE_SLIPS),
        "prediction_side_slip": mpc_f.string("prediction_side_slip", MpcConfig.prediction_side_slip,
                                             choices=PREDICTION_SIDE_SLIPS),
        "reference_residual": mpc_f.string("reference_residual", MpcConfig.reference_residual,
                                           choices=REFERENCE_RESIDUALS),
        "delay_compensation": mpc_f.string("delay_compensation", MpcConfig.delay_compensation,
                                           choices=DELAY_COMPENSATIONS),
        # "none" everywhere by default: the thesis's scenarios must not move (README).
        "actuator_model": mpc_f.string("actuator_model", MpcConfig.actuator_model, choices=ACTUATOR_MODELS),
        "prediction_substeps": mpc_f.integer("prediction_substeps", MpcConfig.prediction_substeps, minimum=1),
    }


def _mpc_toolbox(mpc_f: Fields, *, ts_s: float) -> dict[str, Any]:
    """The production toolbox (docs/production_toolbox.md) and the steering-rate tables of `mpc:`,
    each None (off) unless given; ts_s [s] the control period the command filter must respect."""
    toolbox: dict[str, Any] = {}
    for key in ("command_filter_hz", "stop_hold_speed_mps", "safety_cutoff_m", "steer_offset_time_constant_s"):
        toolbox[key] = mpc_f.number(key, positive=True) if mpc_f.has(key) else None
    if toolbox["command_filter_hz"] is not None and toolbox["command_filter_hz"] * ts_s > 0.5:
        raise ScenarioError(f"mpc.command_filter_hz: must be at most the Nyquist rate 1 / (2 ts_s) = "
                            f"{0.5 / ts_s:g} Hz, got {toolbox['command_filter_hz']:g}")
    for key, column in (("steer_rate_by_speed", "speed_mps"), ("steer_rate_by_curvature", "curvature_1pm")):
        toolbox[key] = _rate_table(mpc_f, key, column=column)
    return toolbox


def _rate_table(f: Fields, key: str, *, column: str) -> tuple[tuple[float, float], ...] | None:
    """A steering-rate table ([[column, rate_radps], ...]) of section f, checked; None if absent."""
    table = f.raw(key, None)
    if table is None:
        return None
    try:
        check_rate_table(table, where=f.at(key), column=column)
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None
    return tuple((float(x), float(rate)) for x, rate in table)


def _parse_controllers(scenario_tunings: Any, *, common: Mapping[str, Any], mpc_f: Fields,
                       equations: str) -> tuple[dict[str, MpcConfig], frozenset[str], str]:
    """(name -> MpcConfig of every MPC, the scenario's tunings first and DEFAULT_TUNING_FILE's for
    the others; the names tuned by default; the default controller) from `controllers:`."""
    if scenario_tunings is not None and (not isinstance(scenario_tunings, Mapping) or not scenario_tunings):
        raise ScenarioError(f"controllers: expected a mapping from controller names "
                            f"({', '.join(CONTROLLER_NAMES)}) to tunings")
    scenario_tunings = dict(scenario_tunings or {})
    for ctrl_name in scenario_tunings:
        if ctrl_name not in CONTROLLER_NAMES:
            raise ScenarioError(f"controllers.{ctrl_name}: unknown controller; accepted: {', '.join(CONTROLLER_NAMES)}")
    defaults = default_tunings()
    mpc_stated = frozenset(k for k in _MPC_KEYS if mpc_f.has(k))
    controllers = {}
    for ctrl_name in (*scenario_tunings, *(n for n in CONTROLLER_NAMES if n not in scenario_tunings)):
        from_scenario = ctrl_name in scenario_tunings
        tuning = scenario_tunings[ctrl_name] if from_scenario else defaults[ctrl_name]
        where = f"controllers.{ctrl_name}" if from_scenario else f"{DEFAULT_TUNING_FILE.name}: {ctrl_name}"
        controllers[ctrl_name] = _parse_tuning(ctrl_name, tuning, where=where, common=common,
                                               equations=equations, default_tuning=not from_scenario,
                                               mpc_stated=mpc_stated)
    default_tuned = frozenset(n for n in CONTROLLER_NAMES if n not in scenario_tunings)
    return controllers, default_tuned, next(iter(scenario_tunings), DEFAULT_CONTROLLER)


def _parse_baselines(b: Fields, *, common: Mapping[str, Any]) -> BaselineConfig:
    """Pure pursuit's and Stanley's tuning (`baselines:`) with the MPCs' period and limits (common)."""
    baseline_defaults = BaselineConfig()
    try:
        return BaselineConfig(
            ts_s=common["ts_s"], ax_max_mps2=common["ax_max_mps2"],
            ax_rate_max_mps3=common["ax_rate_max_mps3"], steer_max_rad=common["steer_max_rad"],
            **{key: b.number(key, getattr(baseline_defaults, key), positive=True) for key in _BASELINE_KEYS},
            where="baselines")
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None


def _parse_plant(plant_f: Fields) -> tuple[str, dict[str, dict[str, Any]]]:
    """(the default plant; plant name -> its options as given, which the plant checks)."""
    default_plant = plant_f.string("default", "mujoco", choices=PLANT_NAMES)
    plant_options = {}
    for plant_name in PLANT_NAMES:
        options = plant_f.raw(plant_name, {})
        if not isinstance(options, Mapping):
            raise ScenarioError(f"plant.{plant_name}: expected a mapping of plant options")
        plant_options[plant_name] = dict(options)
    return default_plant, plant_options


def _parse_estimator(raw: Any, noise: NoiseSpec) -> str:
    estimator = parse_estimator(raw)
    if estimator != "none" and any(v > 0.0 for v in noise.latency_s.values()):
        raise ScenarioError(f"noise.latency_s: not used with estimator: {estimator} (its GNSS has "
                            f"noise.gnss.latency_s); leave it 0")
    return estimator


def _vehicle_model(mpc_f: Fields, source: FilePath, *, overrides: tuple[str, ...]):
    """mpc.model read (None if absent): a path given by `--set mpc.model=...` is relative to the
    current directory, one in the file relative to the file."""
    if not mpc_f.has("model"):
        return None
    from rcvsim.inputs.model_file import load_vehicle_model

    name = mpc_f.string("model")
    from_override = any(text.partition("=")[0].strip() == "mpc.model" for text in overrides)
    path = FilePath(name) if from_override or FilePath(name).is_absolute() else source.parent / name
    return load_vehicle_model(path, where=mpc_f.at("model"))


def _parse_tuning(name: str, tuning: Any, *, where: str, common: Mapping[str, Any], equations: str,
                  mpc_stated: frozenset[str] = frozenset(), default_tuning: bool = False) -> MpcConfig:
    """One MPC's MpcConfig from its tuning mapping on top of the scenario's `mpc:` settings
    (common). mpc_stated: the `mpc:` keys the scenario (or --set) states; a stated
    mpc.rear_steer_reference wins over a tuning's, a stated mpc.actuator_model over a default
    tuning's (default_tuning: it comes from assets/rcv/tuning.yaml)."""
    t = Fields(tuning, where, accepted=_TUNING_KEYS)
    settings = _tuning_settings(name, t, common=common, mpc_stated=mpc_stated, default_tuning=default_tuning)
    settings.update(_tuning_rear_steer(name, t, reference=settings["rear_steer_reference"], mpc_stated=mpc_stated))
    if t.has("schedule"):
        try:
            settings["schedule"] = schedule_from_mapping(t.raw("schedule"), where=t.at("schedule"))
        except ScheduleError as exc:
            raise ScenarioError(str(exc)) from None
    lag_key = t.at("actuator_model") if t.has("actuator_model") else "mpc.actuator_model"
    if settings["actuator_model"] == "lag":
        if equations == "printed":
            raise ScenarioError(f"{lag_key}: 'lag' needs the corrected equations (equations: corrected)")
    try:
        config = MpcConfig(
            q=t.numbers("q", positive=True), r=t.numbers("r", positive=True),
            p=t.numbers("p", None, positive=True),
            steer_rate_max_radps=t.number("steer_rate_max_radps", positive=True),
            rear_steer_rate_max_radps=t.number("rear_steer_rate_max_radps", None, positive=True)
            if t.has("rear_steer_rate_max_radps") else None,
            **settings, where=where)
    except ConfigError as exc:
        raise ScenarioError(str(exc)) from None
    _check_weight_count(name, config, where=where)
    return config


def _tuning_settings(name: str, t: Fields, *, common: Mapping[str, Any], mpc_stated: frozenset[str],
                     default_tuning: bool) -> dict[str, Any]:
    """The `mpc:` settings (common) with what one tuning `t` states of the horizons, period,
    ax rate, kinematic point and actuator model put in (see _parse_tuning)."""
    settings = dict(common)
    if t.has("hp"):
        settings["hp"] = t.integer("hp", minimum=1)
        settings["hc"] = min(settings["hc"], settings["hp"])
    if t.has("hc"):
        settings["hc"] = t.integer("hc", minimum=1)
    if t.has("ts_s"):
        settings["ts_s"] = t.number("ts_s", positive=True)
    if t.has("ax_rate_max_mps3"):
        settings["ax_rate_max_mps3"] = t.number("ax_rate_max_mps3", positive=True)
    if t.has("kinematic_point"):
        if not name.startswith("kinematic"):
            raise ScenarioError(f"{t.at('kinematic_point')}: only used by the kinematic MPCs")
        settings["kinematic_point"] = t.string("kinematic_point", choices=KINEMATIC_POINTS)
    if t.has("reference_side_slip"):
        # A scenario's (or --set's) mpc.reference_side_slip wins over a tuning's.
        if "reference_side_slip" not in mpc_stated:
            settings["reference_side_slip"] = t.string("reference_side_slip", choices=REFERENCE_SIDE_SLIPS)
    if t.has("reference_side_slip_fade_mps"):
        fade = t.numbers("reference_side_slip_fade_mps")
        if len(fade) != 2 or not 0.0 <= fade[0] < fade[1]:
            raise ScenarioError(f"{t.at('reference_side_slip_fade_mps')}: expected two speeds [full, none] "
                                f"in m/s with 0 <= full < none, got {list(fade)}")
        # Only where the side slip is steady (a stated mpc.reference_side_slip: none wins).
        if settings["reference_side_slip"] == "steady":
            settings["reference_side_slip_fade_mps"] = fade
    # A scenario's (or --set's) mpc.steer_rate_by_speed wins over a tuning's.
    table = _rate_table(t, "steer_rate_by_speed", column="speed_mps")
    if table is not None and "steer_rate_by_speed" not in mpc_stated:
        settings["steer_rate_by_speed"] = table
    if t.has("actuator_model"):
        model = t.string("actuator_model", choices=ACTUATOR_MODELS)
        # A default tuning's lag model yields to a stated mpc.actuator_model (it combines with
        # delay compensation); a scenario's own tuning says what it means.
        if not (default_tuning and "actuator_model" in mpc_stated):
            settings["actuator_model"] = model
    return settings


def _tuning_rear_steer(name: str, t: Fields, *, reference: str, mpc_stated: frozenset[str]) -> dict[str, Any]:
    """The rear-steer settings one 4WS tuning `t` states and that apply (rear_steer_reference,
    rear_counter_phase_fade_mps); reference: the rear-steer reference before it."""
    rear: dict[str, Any] = {}
    if t.has("rear_steer_reference"):
        if not name.endswith("4ws"):
            raise ScenarioError(f"{t.at('rear_steer_reference')}: only used by the 4WS MPCs")
        choice = t.string("rear_steer_reference", choices=("zero", "counter_phase"))
        # A scenario's (or --set's) mpc.rear_steer_reference wins over a tuning's.
        if "rear_steer_reference" not in mpc_stated:
            rear["rear_steer_reference"] = choice
    if t.has("rear_counter_phase_fade_mps"):
        if not name.endswith("4ws"):
            raise ScenarioError(f"{t.at('rear_counter_phase_fade_mps')}: only used by the 4WS MPCs")
        fade = t.numbers("rear_counter_phase_fade_mps")
        if len(fade) != 2 or not 0.0 <= fade[0] < fade[1]:
            raise ScenarioError(f"{t.at('rear_counter_phase_fade_mps')}: expected two speeds [full, none] "
                                f"in m/s with 0 <= full < none, got {list(fade)}")
        # Only where the reference is counter-phase (a stated mpc.rear_steer_reference: zero wins).
        if rear.get("rear_steer_reference", reference) == "counter_phase":
            rear["rear_counter_phase_fade_mps"] = fade
    return rear


def default_tunings() -> dict[str, Mapping[str, Any]]:
    """The raw default tuning of each MPC from DEFAULT_TUNING_FILE."""
    try:
        data = read_yaml_file(DEFAULT_TUNING_FILE, kind="tuning file")
    except YamlError as exc:
        raise ScenarioError(f"default tunings: {exc}") from None
    section = data.get("controllers") if isinstance(data, Mapping) else None
    if not isinstance(section, Mapping) or set(section) != set(CONTROLLER_NAMES):
        raise ScenarioError(f"{DEFAULT_TUNING_FILE}: controllers: expected a tuning for each of "
                            f"{', '.join(CONTROLLER_NAMES)}")
    return dict(section)


def _parse_speed_profile(f: Fields) -> SpeedProfileSpec:
    kind = f.string("kind", SpeedProfileSpec.kind, choices=SPEED_PROFILE_KINDS)
    limits = {key: f.number(key, positive=True, maximum=50.0) if f.has(key) else None
              for key in _SPEED_PROFILE_KEYS[1:]}
    if kind == "constant" and any(v is not None for v in limits.values()):
        given = next(k for k, v in limits.items() if v is not None)
        raise ScenarioError(f"speed_profile.{given}: only used with kind: limit")
    return SpeedProfileSpec(kind=kind, **limits)


def _check_weight_count(name: str, config: MpcConfig, *, where: str) -> None:
    model, steering = name.split("-")
    nz = 4 if model == "kinematic" else 6
    nu = 2 if steering == "2ws" else 3
    for label, values, size in (("q", config.q, nz), ("p", config.p, nz), ("r", config.r, nu)):
        if values is not None and len(values) != size:
            raise ScenarioError(f"{where}.{label}: expected {size} weights, got {len(values)}")


def _parse_path(f: Fields, source: FilePath) -> PathSpec:
    spacing = f.number("spacing_m", 0.01, positive=True, maximum=10.0)
    start = f.section("start", accepted=("x_m", "y_m", "heading_rad"), default={})
    common = dict(spacing_m=spacing, start_xy_m=(start.number("x_m", 0.0), start.number("y_m", 0.0)),
                  start_heading_rad=start.number("heading_rad", 0.0))
    kinds = [k for k in ("uturn", "segments", "csv", "opendrive") if f.has(k)]
    if len(kinds) != 1:
        raise ScenarioError("path: needs exactly one of uturn, segments, csv, opendrive")
    kind = kinds[0]
    if kind == "opendrive":
        return _parse_opendrive(f, source, common)
    if kind == "uturn":
        return PathSpec(kind=kind, uturn=_parse_uturn(f), **common)
    if kind == "segments":
        return PathSpec(kind=kind, segments=_parse_segments(f.raw("segments")), **common)
    return _parse_csv(f.section("csv", accepted=_CSV_KEYS), source, common)


def _parse_uturn(f: Fields) -> dict[str, Any]:
    """path.uturn's numbers and turn direction (f: the `path:` section)."""
    u = f.section("uturn", accepted=("steer_fraction", "lead_in_m", "lead_out_m", "transition_m", "turn"))
    return {"steer_fraction": u.number("steer_fraction", positive=True, maximum=1.0),
            "lead_in_m": u.number("lead_in_m", positive=True),
            "lead_out_m": u.number("lead_out_m", positive=True),
            "transition_m": u.number("transition_m", 0.0, minimum=0.0),
            "turn": u.string("turn", "left", choices=("left", "right"))}


def _parse_segments(raw: Any) -> tuple[dict[str, Any], ...]:
    """path.segments: each segment's type and its numbers."""
    if not isinstance(raw, list) or not raw:
        raise ScenarioError("path.segments: expected a non-empty list of segments")
    segments = []
    for i, seg in enumerate(raw):
        where = f"path.segments[{i}]"
        if not isinstance(seg, Mapping) or seg.get("type") not in SEGMENT_TYPES:
            kind_value = seg.get("type") if isinstance(seg, Mapping) else seg
            raise ScenarioError(f"{where}.type: unknown {shown(kind_value)}; accepted: {', '.join(SEGMENT_TYPES)}")
        accepted = {"straight": ("type", "length_m"), "arc": ("type", "radius_m", "angle_rad"),
                    "clothoid": ("type", "length_m", "curvature_end_1pm")}[seg["type"]]
        s = Fields(seg, where, accepted=accepted)
        values = {"type": seg["type"]}
        for key in accepted[1:]:
            values[key] = s.number(key, positive=key in ("length_m", "radius_m"))
        segments.append(values)
    return tuple(segments)


def _parse_csv(c: Fields, source: FilePath, common: Mapping[str, Any]) -> PathSpec:
    """A path from a recording (path.csv); common: the PathSpec fields every kind has."""
    csv_file = _data_file(c, source)
    try:
        columns = (CsvColumns.parse(c.raw("columns"), where=c.at("columns")) if c.has("columns")
                   else PathSpec.csv_columns)
    except CsvPathError as exc:
        raise ScenarioError(str(exc)) from None
    conditioning = c.string("conditioning", PathSpec.csv_conditioning, choices=CONDITIONINGS)
    if conditioning == "spline" and c.has("heading_window"):
        raise ScenarioError("path.csv.heading_window: only used with conditioning: thesis "
                            "(the spline fit takes its smoothing from noise_m)")
    if conditioning == "thesis" and (c.has("noise_m") or c.has("closed") or c.has("refine")):
        given = next(key for key in ("noise_m", "closed", "refine") if c.has(key))
        raise ScenarioError(f"path.csv.{given}: only used with conditioning: spline")
    window = c.integer("heading_window", PathSpec.heading_window, minimum=1)
    if window % 2 == 0:
        raise ScenarioError(f"path.csv.heading_window: must be odd, got {window}")
    closed_text = c.raw("closed", "auto")
    if closed_text not in ("auto", True, False):
        raise ScenarioError(f"path.csv.closed: expected auto, true or false, got {closed_text!r}")
    return PathSpec(kind="csv", csv_file=csv_file, csv_columns=columns, csv_conditioning=conditioning,
                    csv_noise_m=_csv_noise(c),
                    csv_refine=c.string("refine", PathSpec.csv_refine, choices=REFINEMENTS),
                    csv_closed=None if closed_text == "auto" else closed_text,
                    heading_window=window, **common)


def _csv_noise(c: Fields) -> float | str:
    """path.csv.noise_m: auto (the default: estimated from the recording) or a stated noise std
    per coordinate in (0, 5] m."""
    if c.raw("noise_m", PathSpec.csv_noise_m) == "auto":
        return "auto"
    if isinstance(c.raw("noise_m"), str):
        raise ScenarioError(f"{c.at('noise_m')}: expected auto or a number of metres, got {shown(c.raw('noise_m'))}")
    return c.number("noise_m", positive=True, maximum=5.0)


def _data_file(section: Fields, source: FilePath) -> FilePath:
    """The regular file section.file names, relative to the scenario file `source`, resolved."""
    where = section.at("file")
    file_name = section.string("file")
    shown_name = cut(file_name, limit=PATH_CHARS_MAX)
    return _check_regular_file(source.parent / file_name, cannot=f"{where}: {shown_name}: cannot be opened",
                               missing=f"{where}: {shown_name} not found (relative to {source.parent})",
                               irregular=f"{where}: {shown_name} is not a regular file")


def _parse_opendrive(f: Fields, source: FilePath, common: Mapping[str, Any]) -> PathSpec:
    if f.has("start"):
        raise ScenarioError("path.start: not used with path.opendrive (the file places the road)")
    o = f.section("opendrive", accepted=_OPENDRIVE_KEYS)
    odr_file = _data_file(o, source)
    raw_road = o.raw("road")
    roads = raw_road if isinstance(raw_road, list) else [raw_road]
    if not roads or any(isinstance(r, bool) or not isinstance(r, (str, int)) for r in roads):
        raise ScenarioError(f"path.opendrive.road: expected a road id or a list of road ids, got {shown(raw_road)}")
    lane = o.integer("lane") if o.has("lane") else None
    return PathSpec(kind="opendrive", opendrive_file=odr_file, opendrive_roads=tuple(str(r) for r in roads),
                    opendrive_lane=lane, **common)


def _parse_noise(raw: Any) -> NoiseSpec:
    f = Fields(raw, "noise", accepted=("enabled", "sigma", "rtk_m", "latency_s", "actuation_delay_s",
                                       *CHANNEL_KEYS))
    sigma_raw = f.raw("sigma", {})
    s = Fields(sigma_raw, "noise.sigma", accepted=tuple(THESIS_NOISE_SIGMA))
    sigma = {k: s.number(k, v, minimum=0.0) for k, v in THESIS_NOISE_SIGMA.items()}
    latency_raw = f.raw("latency_s", NO_LATENCY_S)
    if isinstance(latency_raw, Mapping):
        lat = Fields(latency_raw, "noise.latency_s", accepted=tuple(THESIS_NOISE_SIGMA))
        latency = {k: lat.number(k, NO_LATENCY_S, minimum=0.0, maximum=DELAY_MAX_S) for k in THESIS_NOISE_SIGMA}
    else:
        figure = check_number(latency_raw, f.at("latency_s"), minimum=0.0, maximum=DELAY_MAX_S)
        latency = dict.fromkeys(THESIS_NOISE_SIGMA, figure)
    enabled = f.boolean("enabled", NoiseSpec.enabled)
    return NoiseSpec(enabled=enabled, sigma=sigma, channels=parse_channels(f, enabled=enabled),
                     # A uniform draw over more than ~1e308 overflows; 1 km is already meaningless.
                     rtk_m=f.number("rtk_m", NoiseSpec.rtk_m, minimum=0.0, maximum=1000.0), latency_s=latency,
                     actuation_delay_s=f.number("actuation_delay_s", NoiseSpec.actuation_delay_s, minimum=0.0,
                                                maximum=DELAY_MAX_S))


def _compensated_delay_s(mode: str, noise: NoiseSpec, *, where: str) -> float:
    """The delay the MPC predicts through: sensor latency + dead time (0 without compensation)."""
    if mode == "none":
        return 0.0
    latency = noise.uniform_latency_s()
    if latency is None:
        raise ScenarioError(f"{where}: {mode} needs one noise.latency_s for every channel, "
                            f"got {', '.join(f'{k} {v:g}' for k, v in noise.latency_s.items())}")
    return latency + noise.actuation_delay_s


def _start_offset(start: Fields, road: RoadSpec) -> float:
    """start.lateral_offset_m, which must leave the CoG on the road (paved width + shoulders)."""
    offset = start.number("lateral_offset_m", 0.0)
    limit = 0.5 * road.width_m + road.shoulder_m
    if abs(offset) >= limit:
        raise ScenarioError(f"{start.at('lateral_offset_m')}: must put the car on the road, "
                            f"|offset| < {limit:g} m (road.width_m / 2 + road.shoulder_m), got {offset:g}")
    return offset


__all__ = ["Scenario", "ScenarioError", "load_scenario", "scenario_names", "check_number"]
