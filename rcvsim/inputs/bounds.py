"""The range of every bounded scenario field, with its reason; vehicle limits from params.yaml.

A scenario may not ask the vehicle for more than it has: steering angle and rate within the
servo's (`vehicle:` in assets/rcv/params.yaml), longitudinal acceleration within what the
in-wheel motors and the road's friction give, control periods no shorter than one physics
step. Other ranges (horizons, weights, noise, geometry) are stated here with their reason.
`check_scenario_bounds` enforces the table on a parsed scenario; docs/bounds.md is
`bounds_markdown()` (regenerate it with `python -m rcvsim.inputs.bounds > docs/bounds.md`; a test
keeps the two equal). Errors read, e.g.:

    controllers.dynamic-2ws.steer_rate_max_radps: must be <= 0.8 (vehicle steer_rate_max_radps, params.yaml), got 5
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from typing import Any

from mpc.params import VehicleLimits, load_vehicle_limits
from rcvsim.inputs.deadline import BUDGET_PERIODS_MAX, HARD_LIMIT_MAX_S
from rcvsim.util.config import ScenarioError

DEFAULT_FRICTION = 0.9
MAX_HORIZON = 100
WEIGHT_MIN, WEIGHT_MAX = 1e-6, 1e8
# mpc.prediction_substeps (and `rcvsim identify --refine`, whose fits the MPC predicts in as many):
# at Ts = 0.03 s, 100 are 0.3 ms each, finer than any of the model's time constants (>= ~4 ms).
PREDICTION_SUBSTEPS_MAX = 100
SAME_REASON = "same reason"   # why_min of a range whose two ends have one reason
# The Gymnasium environment's preview (rcvsim.gym): 1000 points make an observation of 2007
# values, and 1 km ahead covers 70 s at 50 kph; beyond either the request is a typo (10**9
# points asked 16 GB, 1e20 m overflowed the path index).
PREVIEW_POINTS_MAX = 1000
PREVIEW_M_MAX = 1000.0
# The reward's terms are about 1 a period (the progress term at most 1): a weight of 1e6 already
# drowns the progress a million times; one of 1e308 made the reward -inf.
REWARD_WEIGHT_MAX = 1e6
# A sweep spec's axes (rcvsim.studies.sweep.spec): more values than AXIS_VALUES_MAX is a typo; a
# generated axis's numbers stay within AXIS_NUMBER_ABS_MAX: no scenario field takes a value beyond
# 1e12 (the bounds table's widest is 1e8), and beyond it the generators overflow (a step of
# 1e-320, a stop of 1e308); an `integers` draw's span is held in memory: 10**6 of them is 8 MB.
AXIS_VALUES_MAX = 10_000
AXIS_NUMBER_ABS_MAX = 1e12
INTEGER_SPAN_MAX = 10**6


@dataclasses.dataclass(frozen=True)
class Bound:
    """minimum <= value <= maximum (minimum < value when min_exclusive), for the fields named
    by `fields` (scenario keys; `<c>` is any controller name, `[i]` any list element)."""

    fields: tuple[str, ...]
    minimum: float
    maximum: float
    why_max: str
    why_min: str = ""
    min_exclusive: bool = False
    integer: bool = False

    def check(self, value: float, where: str) -> None:
        text = f"{value:g}" if not self.integer else str(value)
        if value > self.maximum:
            raise ScenarioError(f"{where}: must be <= {self.maximum:g} ({self.why_max}), got {text}")
        below = value <= self.minimum if self.min_exclusive else value < self.minimum
        if below:
            op = ">" if self.min_exclusive else ">="
            reason = self.why_max if self.why_min == SAME_REASON else self.why_min
            why = f" ({reason})" if reason else ""
            raise ScenarioError(f"{where}: must be {op} {self.minimum:g}{why}, got {text}")


def _ax_limit(limits: VehicleLimits, friction: float) -> tuple[float, str]:
    motors = limits.motor_ax_max_mps2
    grip = friction * limits.gravity_mps2
    if grip < motors:
        return grip, f"road.friction {friction:g} x g = {grip:.2f} m/s^2, less than the motors give"
    return motors, (f"vehicle motors: 4 x {limits.motor_torque_max_nm:g} N m / {limits.wheel_radius_m:g} m / "
                    f"{limits.mass_kg:g} kg = {motors:.2f} m/s^2, params.yaml; also <= road.friction x g")


def scenario_bounds(limits: VehicleLimits, *, friction: float = DEFAULT_FRICTION) -> dict[str, Bound]:
    """The bounds table by key; the ax row depends on the road's friction."""
    ax_max, ax_why = _ax_limit(limits, friction)
    servo = "vehicle steer_rate_max_radps, params.yaml"
    sigma_why = "beyond it the measurement is larger than the signal at the thesis's speeds and turns"
    return {
        "speed_mps": Bound(("speed_mps",), 0.0, 60.0, "216 kph; params.yaml gives no top speed, so a generous "
                           "bound on what a path-following test means", min_exclusive=True),
        "ts_s": Bound(("mpc.ts_s", "controllers.<c>.ts_s"), limits.physics_timestep_s, 1.0,
                      "the prediction models are forward Euler; at 1 s a step spans 14 m at 50 kph",
                      why_min="one MuJoCo physics step, params.yaml mujoco.timestep_s"),
        "hp": Bound(("mpc.hp", "controllers.<c>.hp"), 1, MAX_HORIZON,
                    "QP cost grows ~hp^3: dynamic-4ws median step 6 ms at hp = hc = 50, 89 ms at 100, "
                    "0.5 s at 200", integer=True),
        "hc": Bound(("mpc.hc", "controllers.<c>.hc"), 1, MAX_HORIZON, "and hc <= hp", integer=True),
        "failure_streak_max": Bound(("mpc.failure_streak_max",), 1, MAX_HORIZON,
                                    "and <= hp: the plan covers at most hp steps", integer=True),
        "prediction_substeps": Bound(("mpc.prediction_substeps",), 1, PREDICTION_SUBSTEPS_MAX,
                                     "0.3 ms each at Ts = 0.03 s, finer than the models' fastest time constant; "
                                     "each costs one Jacobian evaluation a stage", integer=True),
        "ax_max_mps2": Bound(("mpc.ax_max_mps2",), 0.0, ax_max, ax_why, min_exclusive=True),
        "ax_rate_max_mps3": Bound(("mpc.ax_rate_max_mps3",), 0.0, 50.0,
                                  "assumption: the in-wheel motors need >= 0.13 s to reach full torque",
                                  min_exclusive=True),
        "steer_max_rad": Bound(("mpc.steer_max_rad",), 0.0, limits.steer_max_rad,
                               "vehicle steer_max_rad, params.yaml", min_exclusive=True),
        "steer_rate_max_radps": Bound(("controllers.<c>.steer_rate_max_radps",
                                       "controllers.<c>.rear_steer_rate_max_radps",
                                       "baselines.steer_rate_max_radps"),
                                      0.0, limits.steer_rate_max_radps, servo, min_exclusive=True),
        # The baselines' own gains (mpc.baselines): a value far beyond these is a typo, and 1e308
        # overflowed mid-run instead of being refused.
        "lookahead_time_s": Bound(("baselines.lookahead_time_s",), 0.0, 10.0,
                                  "pure pursuit previews 0.5-2 s at road speeds; 10 s is 140 m at 50 kph",
                                  min_exclusive=True),
        "lookahead_min_m": Bound(("baselines.lookahead_min_m",), 0.0, 100.0,
                                 "a look-ahead beyond 100 m cuts every corner of a road", min_exclusive=True),
        "baseline_gain": Bound(("baselines.stanley_gain", "baselines.speed_gain_1ps"), 0.0, 100.0,
                               "gains of 0.5-5 are used; at 100 the steering bangs between its limits",
                               min_exclusive=True),
        "stanley_softening_mps": Bound(("baselines.stanley_softening_mps",), 0.0, 20.0,
                                       "0.5-2 m/s is used; beyond 20 m/s it drowns the speed term at road speeds",
                                       min_exclusive=True),
        "weight": Bound(("controllers.<c>.q[i]", "controllers.<c>.r[i]", "controllers.<c>.p[i]"),
                        WEIGHT_MIN, WEIGHT_MAX,
                        "OSQP solves the s-turn at q or r of 1e8 or 1e-6; far beyond, the QP's "
                        "condition number nears double precision and every solve fails",
                        why_min=SAME_REASON),
        # The production toolbox (docs/production_toolbox.md), each off unless set; 1e308 was accepted.
        "stop_hold_speed_mps": Bound(("mpc.stop_hold_speed_mps",), 0.0, 60.0,
                                     "the speed_mps bound: a higher hold speed holds the steering always",
                                     min_exclusive=True),
        "safety_cutoff_m": Bound(("mpc.safety_cutoff_m",), 0.0, 1000.0,
                                 "a car 1 km from its reference is lost; beyond, the cut-off never acts",
                                 min_exclusive=True),
        "steer_offset_time_constant_s": Bound(("mpc.steer_offset_time_constant_s",), 0.0, 3600.0,
                                              "an hour; a longer filter estimates nothing within a run",
                                              min_exclusive=True),
        "sigma_vx_mps": Bound(("noise.sigma.vx_mps", "noise.sigma.vy_mps"), 0.0, 5.0, sigma_why),
        "sigma_yaw_rad": Bound(("noise.sigma.yaw_rad",), 0.0, 0.5, sigma_why),
        "sigma_xy_m": Bound(("noise.sigma.x_m", "noise.sigma.y_m"), 0.0, 10.0,
                            "a GNSS fix without corrections is off by 1-5 m"),
        "sigma_yaw_rate_radps": Bound(("noise.sigma.yaw_rate_radps",), 0.0, 1.0, sigma_why),
        "rtk_m": Bound(("noise.rtk_m",), 0.0, 10.0, "a GNSS fix without corrections is off by 1-5 m"),
        # The estimator's channels (rcvsim.estimation.config).
        "gnss_rate_hz": Bound(("noise.gnss.rate_hz",), 0.1, 100.0, "GNSS receivers deliver 1-100 Hz",
                              why_min="a fix every 10 s; below, the EKF positions by dead reckoning alone"),
        "gnss_latency_s": Bound(("noise.gnss.latency_s",), 0.0, 1.0,
                                "a receiver's fix is 20-200 ms old; beyond 1 s a typo"),
        "gnss_xy_m": Bound(("noise.gnss.position_sigma_m", "noise.gnss.rtk_m"), 0.0, 10.0,
                           "a GNSS fix without corrections is off by 1-5 m"),
        "gnss_heading_rad": Bound(("noise.gnss.heading_sigma_rad",), 0.0, 0.5, sigma_why),
        "gnss_velocity_mps": Bound(("noise.gnss.velocity_sigma_mps", "noise.wheels.speed_sigma_mps"), 0.0, 5.0,
                                   sigma_why),
        "imu_yaw_rate_radps": Bound(("noise.imu.yaw_rate_sigma_radps", "noise.imu.yaw_rate_bias_sigma_radps",
                                     "noise.imu.yaw_rate_bias_walk_radps_per_sqrt_s"),
                                    0.0, 1.0, sigma_why),
        "imu_accel_mps2": Bound(("noise.imu.accel_sigma_mps2", "noise.imu.accel_bias_sigma_mps2",
                                 "noise.imu.accel_bias_walk_mps2_per_sqrt_s"), 0.0, 5.0,
                                sigma_why),
        "width_m": Bound(("road.width_m",), 0.0, 50.0, "twice a six-lane motorway", min_exclusive=True),
        "shoulder_m": Bound(("road.shoulder_m",), 0.0, 20.0, "a run-off area, not a second road"),
        "friction": Bound(("road.friction",), 0.0, 2.0, "racing slicks on a dry track reach ~1.7",
                          min_exclusive=True),
        "start_xy_m": Bound(("path.start.x_m", "path.start.y_m"), -1e6, 1e6,
                            "float32 (MuJoCo rendering, Rerun) resolves 0.06 m there; beyond, positions "
                            "lose precision", why_min=SAME_REASON),
        "start_heading_rad": Bound(("path.start.heading_rad",), -2 * math.pi, 2 * math.pi,
                                   "one turn either way; more is the same heading", why_min=SAME_REASON),
        "heading_offset_rad": Bound(("start.heading_offset_rad",), -3.2, 3.2, "a half turn either way",
                                    why_min=SAME_REASON),
    }


# Bounds that depend on another field; enforced where the scenario is parsed (rcvsim.inputs.scenario).
RELATIVE_BOUNDS = (
    ("mpc.hc, controllers.<c>.hc", "1", "hp", "the control horizon lies within the prediction horizon"),
    ("mpc.failure_streak_max", "1", "hp", "see above"),
    ("start.lateral_offset_m", "-(road.width_m / 2 + road.shoulder_m)",
     "road.width_m / 2 + road.shoulder_m (exclusive)", "the car starts on the road"),
    ("controller_deadline.budget_periods", "> 0", f"{BUDGET_PERIODS_MAX:g}",
     "a budget of more periods is no real-time budget (rcvsim/inputs/deadline.py)"),
    ("controller_deadline.hard_limit_s", "budget_periods x mpc.ts_s", f"{HARD_LIMIT_MAX_S:g}",
     "a step may not take longer than the run gives it; an hour is a typo"),
)


def _raw_has(scenario, *keys: str) -> bool:
    node: Any = scenario.raw
    for key in keys:
        if not isinstance(node, dict) or key not in node:
            return False
        node = node[key]
    return True


def _values(scenario) -> Iterator[tuple[str, str, float]]:
    """(bound key, field as the user wrote it, value) for every bounded value of a scenario."""
    yield "speed_mps", "speed_mps", scenario.speed_mps
    for name, cfg in scenario.controllers.items():
        def where(key: str, name: str = name) -> str:
            return f"controllers.{name}.{key}" if _raw_has(scenario, "controllers", name, key) else f"mpc.{key}"

        for key in ("ts_s", "hp", "hc"):
            yield key, where(key), getattr(cfg, key)
        if cfg.failure_streak_max is not None:
            yield "failure_streak_max", "mpc.failure_streak_max", cfg.failure_streak_max
        yield "prediction_substeps", "mpc.prediction_substeps", cfg.prediction_substeps
        for key in ("ax_max_mps2", "ax_rate_max_mps3", "steer_max_rad"):
            yield key, f"mpc.{key}", getattr(cfg, key)
        yield "steer_rate_max_radps", f"controllers.{name}.steer_rate_max_radps", cfg.steer_rate_max_radps
        if cfg.rear_steer_rate_max_radps is not None:
            yield ("steer_rate_max_radps", f"controllers.{name}.rear_steer_rate_max_radps",
                   cfg.rear_steer_rate_max_radps)
        for label in ("q", "r", "p"):
            for i, weight in enumerate(getattr(cfg, label) or ()):
                yield "weight", f"controllers.{name}.{label}[{i}]", weight
        for key in ("stop_hold_speed_mps", "safety_cutoff_m", "steer_offset_time_constant_s"):
            if getattr(cfg, key) is not None:
                yield key, f"mpc.{key}", getattr(cfg, key)
    yield "steer_rate_max_radps", "baselines.steer_rate_max_radps", scenario.baselines.steer_rate_max_radps
    b = scenario.baselines
    for bound, key in (("lookahead_time_s", "lookahead_time_s"), ("lookahead_min_m", "lookahead_min_m"),
                       ("baseline_gain", "stanley_gain"), ("baseline_gain", "speed_gain_1ps"),
                       ("stanley_softening_mps", "stanley_softening_mps")):
        yield bound, f"baselines.{key}", getattr(b, key)
    sigma = scenario.noise.sigma
    for key, bound in (("vx_mps", "sigma_vx_mps"), ("vy_mps", "sigma_vx_mps"), ("yaw_rad", "sigma_yaw_rad"),
                       ("x_m", "sigma_xy_m"), ("y_m", "sigma_xy_m"), ("yaw_rate_radps", "sigma_yaw_rate_radps")):
        yield bound, f"noise.sigma.{key}", sigma[key]
    yield "rtk_m", "noise.rtk_m", scenario.noise.rtk_m
    channels = scenario.noise.channels
    for bound, key, value in (
            ("gnss_rate_hz", "gnss.rate_hz", channels.gnss.rate_hz),
            ("gnss_latency_s", "gnss.latency_s", channels.gnss.latency_s),
            ("gnss_xy_m", "gnss.position_sigma_m", channels.gnss.position_sigma_m),
            ("gnss_xy_m", "gnss.rtk_m", channels.gnss.rtk_m),
            ("gnss_heading_rad", "gnss.heading_sigma_rad", channels.gnss.heading_sigma_rad),
            ("gnss_velocity_mps", "gnss.velocity_sigma_mps", channels.gnss.velocity_sigma_mps),
            ("gnss_velocity_mps", "wheels.speed_sigma_mps", channels.wheels.speed_sigma_mps),
            ("imu_yaw_rate_radps", "imu.yaw_rate_sigma_radps", channels.imu.yaw_rate_sigma_radps),
            ("imu_yaw_rate_radps", "imu.yaw_rate_bias_sigma_radps", channels.imu.yaw_rate_bias_sigma_radps),
            ("imu_accel_mps2", "imu.accel_sigma_mps2", channels.imu.accel_sigma_mps2),
            ("imu_accel_mps2", "imu.accel_bias_sigma_mps2", channels.imu.accel_bias_sigma_mps2),
            ("imu_yaw_rate_radps", "imu.yaw_rate_bias_walk_radps_per_sqrt_s",
             channels.imu.yaw_rate_bias_walk_radps_per_sqrt_s),
            ("imu_accel_mps2", "imu.accel_bias_walk_mps2_per_sqrt_s", channels.imu.accel_bias_walk_mps2_per_sqrt_s)):
        yield bound, f"noise.{key}", value
    for key in ("width_m", "shoulder_m", "friction"):
        yield key, f"road.{key}", getattr(scenario.road, key)
    yield "start_xy_m", "path.start.x_m", scenario.path.start_xy_m[0]
    yield "start_xy_m", "path.start.y_m", scenario.path.start_xy_m[1]
    yield "start_heading_rad", "path.start.heading_rad", scenario.path.start_heading_rad
    yield "heading_offset_rad", "start.heading_offset_rad", scenario.start_heading_offset_rad


def check_scenario_bounds(scenario, *, limits: VehicleLimits | None = None) -> None:
    """Raise ScenarioError (one line: field, allowed range, reason) for the first value of a
    parsed scenario outside its bound; limits default to assets/rcv/params.yaml."""
    limits = limits or load_vehicle_limits()
    bounds = scenario_bounds(limits, friction=scenario.road.friction)
    for key, where, value in _values(scenario):
        bounds[key].check(value, where)


def bounds_markdown(limits: VehicleLimits | None = None) -> str:
    """docs/bounds.md: the table of every bounded field (at the default road friction)."""
    limits = limits or load_vehicle_limits()
    lines = [
        "# Bounded scenario fields",
        "",
        "Every scenario value with a range, the range and why (generated from `rcvsim/inputs/bounds.py`",
        "with `python -m rcvsim.inputs.bounds > docs/bounds.md`; `tests/test_bounds.py` keeps them equal).",
        "Vehicle limits come from `assets/rcv/params.yaml`. A value outside its range is refused",
        "with one line naming the field, the range and the reason. The ax maximum is shown at the",
        f"default road friction {DEFAULT_FRICTION:g}; a lower friction lowers it to friction x g.",
        "",
        "| field | min | max | why |",
        "| --- | --- | --- | --- |",
    ]
    for bound in scenario_bounds(limits).values():
        low = f"> {bound.minimum:g}" if bound.min_exclusive else f"{bound.minimum:g}"
        why = bound.why_max if bound.why_min in ("", SAME_REASON) else f"min: {bound.why_min}; max: {bound.why_max}"
        fields = ", ".join(f"`{f}`" for f in bound.fields)
        lines.append(f"| {fields} | {low} | {bound.maximum:g} | {why} |")
    lines += ["", "Ranges that depend on another field:", "", "| field | min | max | why |",
              "| --- | --- | --- | --- |"]
    for fields, low, high, why in RELATIVE_BOUNDS:
        lines.append(f"| `{fields}` | {low} | {high} | {why} |")
    lines += _other_inputs()
    lines += ["", "Sizes (path points, steps, file sizes) are budgeted where they are built; the MuJoCo",
              "road's wheel-surface mesh and prism chain refuse a road beyond their stated budgets",
              "(rcvsim/road/budget.py).", ""]
    return "\n".join(lines)


def _other_inputs() -> list[str]:
    """The rows of the inputs that are not scenario fields: OpenDRIVE files, sweep axes, the env."""
    from rcvsim.opendrive.parse import CURVATURE_ABS_MAX_1PM, NUMBER_ABS_MAX  # noqa: PLC0415 - they import scenario
    from rcvsim.opendrive.value_bounds import PROFILE_BOUNDS  # noqa: PLC0415
    from rcvsim.paths.path_csv import HEADING_ABS_MAX_RAD, TIME_ABS_MAX_S  # noqa: PLC0415

    return ["", "Other inputs:", "", "| input | range | why |", "| --- | --- | --- |",
            f"| an OpenDRIVE file's numbers (positions, lengths, coefficients) | within ±{NUMBER_ABS_MAX:g} | "
            "no road; beyond, they overflowed or allocated without bound |",
            f"| an OpenDRIVE arc's or spiral's curvature | within ±{CURVATURE_ABS_MAX_1PM:g} 1/m | a 0.1 m radius; "
            "the car turns no tighter than 4 m |",
            *(f"| an OpenDRIVE road's {b.what} (the cubic's extremes over each record) | {b.low:g} to {b.high:g} | "
              f"{b.why} |" for b in PROFILE_BOUNDS),
            f"| a recorded path's time column (seconds) | within ±{TIME_ABS_MAX_S:g} s | the epoch seconds of "
            "year 9999 are 2.5e11; beyond is no time |",
            f"| a recorded path's heading column | within ±{HEADING_ABS_MAX_RAD:g} rad | 1600 turns unwrapped; beyond, "
            "its sine and cosine keep no digit of the angle |",
            "| a sweep axis's generated numbers (range, linspace, uniform, integers) | "
            f"within ±{AXIS_NUMBER_ABS_MAX:g} | no scenario field takes more; beyond, the generators overflow |",
            f"| a sweep axis's values | at most {AXIS_VALUES_MAX} | a sweep of more is a typo |",
            f"| a sweep `integers` draw's span | at most {INTEGER_SPAN_MAX} integers | drawn from a list held in "
            "memory |",
            f"| the Gymnasium env's `preview_points` | 1 to {PREVIEW_POINTS_MAX} | an observation of "
            f"{7 + 2 * PREVIEW_POINTS_MAX} values |",
            f"| the Gymnasium env's `preview_m` | > 0 to {PREVIEW_M_MAX:g} m | 70 s ahead at 50 kph |",
            f"| the Gymnasium env's `reward_weights` | each 0 to {REWARD_WEIGHT_MAX:g} | a RewardWeights; the reward's "
            "terms are about 1 a period |"]


if __name__ == "__main__":
    print(bounds_markdown(), end="")
