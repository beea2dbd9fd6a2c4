"""The controller interface and the thesis's LTV MPC path-following controllers."""

from __future__ import annotations

import collections
import dataclasses
import math
import time
from typing import Protocol

import numpy as np

from mpc.compiled import kernel
from mpc.condensed import QP_BYTES_MAX, QpBuilder, condensed_qp_bytes, constraint_matrix
from mpc.delay import CommandHistory, periods_spanned, predict_through_delay, vehicle_state
from mpc.errors import MpcInputError
from mpc.kinematic_lag import KinematicLagStateEstimator, LaggedKinematicBicycle
from mpc.lag_model import ACTUATOR_MODELS, LaggedDynamicBicycle, LagStateEstimator
from mpc.models import SubStepped, make_model
from mpc.params import LagParams, VehicleParams, load_lag_params
from mpc.reference import REFERENCE_STEPS, ReferenceGenerator, ReferencePath
from mpc.residual import REFERENCE_RESIDUALS, across_path_residual, free_response
from mpc.schedule import ScheduleError, WeightSchedule
from mpc.side_slip import PREDICTION_SIDE_SLIPS, REFERENCE_SIDE_SLIPS, with_side_slip
from mpc.solvers import DEFAULT_SOLVER, OsqpSettings, QpSolution, QpStatus, make_backend
from mpc.solvers.solution import all_finite
from mpc.types import Command, VehicleState


@kernel
def _maximum(a, b):
    """np.maximum of two floats: NaN if either is, else b unless a > b (so (-0.0, 0.0) gives 0.0)."""
    if np.isnan(a) or np.isnan(b):
        return np.nan
    return a if a > b else b


@kernel
def _minimum(a, b):
    """np.minimum of two floats: NaN if either is, else b unless a < b."""
    if np.isnan(a) or np.isnan(b):
        return np.nan
    return a if a < b else b


@kernel
def _clipped(u, u_prev, u_max, rate_max_per_step, out):
    for i in range(u.shape[0]):
        lo = _maximum(-u_max[i], u_prev[i] - rate_max_per_step[i])
        hi = _minimum(u_max[i], u_prev[i] + rate_max_per_step[i])
        out[i] = _minimum(_maximum(u[i], lo), hi)


def clip_to_limits(u: np.ndarray, *, u_prev: np.ndarray, u_max: np.ndarray,
                   rate_max_per_step: np.ndarray) -> np.ndarray:
    """Clip u to |u| <= u_max and |u - u_prev| <= rate_max_per_step, elementwise (nu,).

    np.minimum(np.maximum(u, lo), hi) with lo = max(-u_max, u_prev - rate), hi = min(u_max,
    u_prev + rate), to the bit, in one compiled call (mpc.compiled). The one command clipper:
    the MPC, the baselines and the plug-in wrapper (rcvsim.loop.plugins, through which the
    Gymnasium env's actions pass) hold their commands to the limits with it; an infinite rate
    limits the angle alone.
    """
    out = np.empty(len(u))
    _clipped(np.asarray(u, dtype=float), np.asarray(u_prev, dtype=float), np.asarray(u_max, dtype=float),
             np.asarray(rate_max_per_step, dtype=float), out)
    return out


class ConfigError(MpcInputError):
    """A controller configuration value is invalid; the message names the field."""


def check_positive_fields(config, names, *, where: str = "controller") -> None:
    """Raise ConfigError naming the first field of `names` that is not a positive finite number
    (as `<where>.<name>`)."""
    for name in names:
        value = getattr(config, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or value <= 0:
            raise ConfigError(f"{where}.{name}: must be a positive number, got {value!r}")


def check_rate_table(table, *, where: str, column: str) -> None:
    """Raise ConfigError unless table is None or ((x, rate_radps), ...) with x >= 0 increasing and
    rates positive: one line naming `where` and what is allowed."""
    if table is None:
        return
    allowed = f"expected a list of [{column}, rate_radps] pairs, {column} >= 0 increasing, rates > 0"

    def number(v):
        return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)

    try:
        pairs = [tuple(pair) for pair in table]
    except TypeError:
        raise ConfigError(f"{where}: {allowed}, got {table!r}") from None
    if (not pairs or any(len(p) != 2 or not all(number(v) for v in p) for p in pairs)
            or any(p[0] < 0 or p[1] <= 0 for p in pairs)
            or any(b[0] <= a[0] for a, b in zip(pairs, pairs[1:]))):
        raise ConfigError(f"{where}: {allowed}, got {[list(p) for p in pairs]!r}")


def scheduled_rate(table, x: float) -> float:
    """A rate table's rate at x: linear between breakpoints, held beyond the ends."""
    xs, rates = zip(*table)
    return float(np.interp(x, xs, rates))


@dataclasses.dataclass(frozen=True)
class ControllerStep:
    """What a controller returns each control period.

    predicted_states / reference_states: (hp + 1, nz) absolute states in `state_names` order
    (row 0 is the current one); empty for controllers without a prediction.
    """

    command: Command
    solver_status: str
    solve_time_s: float
    step_time_s: float
    fallback: bool = False
    # The controller has given up (see MpcController, "safe stop"): it brakes to a standstill
    # and wants the run ended once the car is at rest; failure_reason says why.
    stopping: bool = False
    failure_reason: str = ""
    qp_iterations: int = 0
    reference_index: int = 0
    state_names: tuple[str, ...] = ()
    predicted_states: np.ndarray = dataclasses.field(default_factory=lambda: np.empty((0, 0)))
    reference_states: np.ndarray = dataclasses.field(default_factory=lambda: np.empty((0, 0)))
    reference_inputs: np.ndarray = dataclasses.field(default_factory=lambda: np.empty((0, 0)))


class Controller(Protocol):
    """What the loop drives: an MPC of this package, a baseline or a plug-in.

    reset() before a run; step(measured, time_s=...) once a control period with the measured
    (or estimated) VehicleState, returning the ControllerStep whose command the plant holds for
    the period.
    """

    name: str

    def reset(self) -> None:
        """Forget everything from a previous run."""

    def step(self, measured: VehicleState, *, time_s: float) -> ControllerStep:
        """Compute the command for the coming control period from the measured state."""


class _Unsolved:
    """A QP backend that solves nothing (MpcController's kernel warm-up step)."""

    solves_least_distance = False

    def solve(self, hessian, gradient, lower, upper) -> QpSolution:
        return QpSolution(x=None, status=QpStatus.NUMERICAL_ERROR, iterations=0, solve_time_s=0.0)


_UNSOLVED = _Unsolved()
_SOLVED = QpStatus.SOLVED.value

KINEMATIC_POINTS = ("cog", "rear_axle")
DELAY_COMPENSATIONS = ("none", "predict")
# A known delay beyond this is no car's (their sensor + actuation delays are 0.02-0.3 s).
COMPENSATED_DELAY_MAX_S = 2.0
# OSQP's tolerance: below 1e-12 it cannot converge in double precision; above 1e-2 the commands
# are off by more than the steering's resolution.
OSQP_EPS_MIN = 1e-12
OSQP_EPS_MAX = 1e-2
# Below this |vx| a stopping controller stops braking (and the runner calls the car at rest).
STOP_SPEED_MPS = 0.1
# MpcConfig's production-toolbox options (docs/production_toolbox.md), None = off.
TOOLBOX_FIELDS = ("command_filter_hz", "stop_hold_speed_mps", "safety_cutoff_m", "steer_offset_time_constant_s")
# Steering-offset estimation (MpcConfig.steer_offset_time_constant_s): only near straight
# driving, where the kinematic relation r = vx tan(delta) / L holds within the RCV's understeer
# (1.13x at 50 kph: 0.13 x 0.02 rad = 2.6 mrad at the most), and above walking speed, where r
# carries a signal above the gyro's noise.
OFFSET_MIN_SPEED_MPS = 3.0
OFFSET_STRAIGHT_RAD = 0.02
OFFSET_MAX_RAD = 0.05
# solver_status of a step on which a stopping controller solved no QP.
STOPPING_STATUS = "stopping"


def _one_of(label: str, value: object, choices: tuple[str, ...]) -> None:
    """ConfigError "<label>: unknown 'x'; accepted: a, b" unless value is one of choices."""
    if value not in choices:
        raise ConfigError(f"{label}: unknown {value!r}; accepted: {', '.join(choices)}")


@dataclasses.dataclass(frozen=True)
class MpcConfig:
    """Tuning and limits of one MPC. Rates are per second; q, p, r are diagonals.

    p = None uses p = q (the thesis's Q = P). reference_differences: where eq 4.3-4.6 take
    their differences, "horizon" (between the selected points) or "path" (between neighbouring
    path points; keeps a recorded path's averaged headings), see mpc.reference.
    reference_step: "interpolated" (fractional steps of vx Ts along the path from the car's
    projection; no speed makes the reference jump) or "thesis" (every zeta-th point, eq 4.7,
    zeta = ceil(vx Ts / spacing); the thesis's scenarios use it), see mpc.reference.
    kinematic_point: the body point a kinematic model's X, Y describe, see MpcController.
    reference_side_slip: "none" (the thesis's dynamic references: vy = 0, heading along the
    path) or "steady" (the linear bicycle's steady side slip on the reference's curvature: vy =
    vx beta, heading = tangent - beta, mpc.side_slip). A kinematic model with actuator_model
    "lag" takes it too (its point then moves at that slip of its own yaw rate,
    mpc.kinematic_lag); the plain kinematic models, which have no yaw-rate state, ignore it.
    reference_side_slip_fade_mps: (full, none) with reference_side_slip "steady": the side slip
    of each reference row in full up to the row's reference speed |vx| = full, scaled linearly
    to none by |vx| = none and left out beyond; None: in full at every speed. Why:
    mpc.side_slip.
    prediction_side_slip: "none" or "steady": a kinematic model with actuator_model "lag"
    predicts its point moving at the linear bicycle's side slip of its own yaw rate
    (mpc.kinematic_lag.LaggedKinematicBicycle.side_slip: steady, of the rear axle vx delta_r -
    m lf vx^2 r / (Cr L); its yaw rate and lateral speed then step as the linear bicycle,
    mpc.lateral_bicycle), the references left as they are; reference_side_slip "steady"
    implies it.
    Without it a 4WS kinematic model's rear axle moves along the heading, not along its steered
    wheels. The plain kinematic models and the dynamic ones (which have vy) ignore it. Unset
    with mpc.model (rcvsim.inputs.model_file), a scenario's MPCs take "steady".
    reference_residual: "none" (the thesis's error model, which takes the reference for a
    trajectory of the prediction model) or "across_path" (the model's residual on the
    reference rows, but for their speed and their progress along the path, enters the QP's
    error model: the QP then predicts with its model, mpc.residual). Unset with mpc.model, a
    scenario's MPCs take "across_path".
    delay_compensation: "predict" steps the measured state through compensated_delay_s (the
    known sensor latency + actuation dead time) with the prediction model and the commands sent
    in that time before the reference and the QP are built (mpc.delay); "none" ignores delays.
    actuator_model: "none" (the thesis's models: a command acts at once) or "lag" (the
    steering servo's lag and the tyres' relaxation are predicted, see mpc.lag_model,
    mpc.kinematic_lag and MpcController). The two combine: with both, the lag model's servo and
    slip (or yaw-rate) states are predicted through the delay with the physical ones.
    prediction_substeps: the prediction model's steps a period (mpc.models.SubStepped): 1 is
        the thesis's one forward-Euler step (the lag models' lag rows exact over it); n > 1
        predicts with n steps of ts_s / n, the continuous model a fit with `rcvsim identify
        --refine n` describes (an integer >= 1; a scenario's range: rcvsim.inputs.bounds).
    failure_streak_max: failed QP steps in a row after which the controller stops the car
        (1 <= failure_streak_max <= hp); None: hc, when the last good plan runs out.

    The production toolbox (docs/production_toolbox.md), each off by default (None), so the
    thesis's controllers and every recorded number stay as they were:
    command_filter_hz: cut-off of a first-order low-pass on the steering commands [Hz]
        (after the QP, before the limits; the QP's rate limits then act on what is sent).
    stop_hold_speed_mps: below this |vx| the steering is held at its last command (a car at
        rest does not steer: no tyre scrub, no servo work on noise); ax is the QP's.
    safety_cutoff_m: a distance from the reference [m] beyond which the controller gives up:
        the safe stop (below) with the error in failure_reason.
    steer_rate_by_speed / steer_rate_by_curvature: ((speed_mps, rate_radps), ...) /
        ((curvature_1pm, rate_radps), ...), breakpoints in increasing order; the steering rate
        limit of a step is the least of steer_rate_max_radps and the tables, each interpolated
        linearly (held beyond its ends) at the measured |vx| and at the largest |curvature| of
        the horizon's reference. It applies to the rear axle too unless
        rear_steer_rate_max_radps is given.
    steer_offset_time_constant_s: estimate a constant offset of the front steering (a
        misaligned wheel: the car turns as if steered by command + offset) and send the MPC's
        angle less the estimate. While driving near straight (|vx| >= OFFSET_MIN_SPEED_MPS, the
        reference's and the command's steering within OFFSET_STRAIGHT_RAD), the estimate follows
        atan(L r / vx) - command (the steering the measured yaw rate says the wheels have, less
        what was sent) through a first-order filter of this time constant [s]; elsewhere it is
        held. Within +-OFFSET_MAX_RAD.
    schedule: q, p and r by speed (mpc.schedule.WeightSchedule, evaluated at the measured
        |vx| every period); None: q, p, r at every speed.
    rear_counter_phase_fade_mps: (full, none) with rear_steer_reference "counter_phase": the
        counter-phase reference in full up to |vx| = full, blended linearly into the zero-rear
        reference by |vx| = none and zero beyond (the rear axle helps in tight, slow corners and
        only unsettles the car at speed); None: counter-phase at every speed.
    """

    q: tuple[float, ...]
    r: tuple[float, ...]
    p: tuple[float, ...] | None = None
    ts_s: float = 0.03
    hp: int = 24
    hc: int = 19
    ax_max_mps2: float = 2.45
    ax_rate_max_mps3: float = 0.9
    steer_max_rad: float = 0.24
    steer_rate_max_radps: float = 0.8
    rear_steer_rate_max_radps: float | None = None
    rear_steer_reference: str = "zero"
    reference_differences: str = "horizon"
    reference_step: str = "interpolated"
    kinematic_point: str = "cog"
    reference_side_slip: str = "none"
    reference_side_slip_fade_mps: tuple[float, float] | None = None
    prediction_side_slip: str = "none"
    reference_residual: str = "none"
    solver: str = DEFAULT_SOLVER
    # OSQP's eps_abs and eps_rel (its stopping tolerance), and its polishing (a solve of the
    # detected active set's KKT system, which makes a tight-tolerance answer exact); DAQP,
    # exact by construction, ignores both.
    osqp_eps: float = OsqpSettings.eps_abs
    osqp_polish: bool = OsqpSettings.polishing
    delay_compensation: str = "none"
    compensated_delay_s: float = 0.0
    actuator_model: str = "none"
    prediction_substeps: int = 1
    failure_streak_max: int | None = None
    command_filter_hz: float | None = None
    stop_hold_speed_mps: float | None = None
    safety_cutoff_m: float | None = None
    steer_rate_by_speed: tuple[tuple[float, float], ...] | None = None
    steer_rate_by_curvature: tuple[tuple[float, float], ...] | None = None
    steer_offset_time_constant_s: float | None = None
    schedule: WeightSchedule | None = None
    rear_counter_phase_fade_mps: tuple[float, float] | None = None
    # Not a field: what the errors call this configuration, `<where>.<field>: <problem>` (the
    # scenario passes `controllers.kinematic-2ws`, say), so no caller rewrites their text.
    where: dataclasses.InitVar[str] = "controller"

    def __post_init__(self, where: str) -> None:
        check_positive_fields(self, ("ts_s", "ax_max_mps2", "ax_rate_max_mps3", "steer_max_rad",
                                     "steer_rate_max_radps"), where=where)
        if self.rear_steer_rate_max_radps is not None and not self.rear_steer_rate_max_radps > 0:
            raise ConfigError(f"{where}.rear_steer_rate_max_radps: must be a positive number, "
                              f"got {self.rear_steer_rate_max_radps!r}")
        eps = self.osqp_eps
        if isinstance(eps, bool) or not isinstance(eps, (int, float)) or not OSQP_EPS_MIN <= eps <= OSQP_EPS_MAX:
            raise ConfigError(f"{where}.osqp_eps: must be a number in [{OSQP_EPS_MIN:g}, {OSQP_EPS_MAX:g}], "
                              f"got {eps!r}")
        if not isinstance(self.osqp_polish, bool):
            raise ConfigError(f"{where}.osqp_polish: expected true or false, got {self.osqp_polish!r}")
        _one_of(f"{where}.kinematic_point", self.kinematic_point, KINEMATIC_POINTS)
        _one_of(f"{where}.reference_side_slip", self.reference_side_slip, REFERENCE_SIDE_SLIPS)
        _one_of(f"{where}.prediction_side_slip", self.prediction_side_slip, PREDICTION_SIDE_SLIPS)
        _one_of(f"{where}.reference_residual", self.reference_residual, REFERENCE_RESIDUALS)
        _one_of(f"{where}.reference_step", self.reference_step, REFERENCE_STEPS)
        _one_of(f"{where}.delay_compensation", self.delay_compensation, DELAY_COMPENSATIONS)
        delay = self.compensated_delay_s
        if isinstance(delay, bool) or not isinstance(delay, (int, float)) or not math.isfinite(delay) \
                or not 0.0 <= delay <= COMPENSATED_DELAY_MAX_S:
            raise ConfigError(f"{where}.compensated_delay_s: must be a number in [0, "
                              f"{COMPENSATED_DELAY_MAX_S:g}] s, got {delay!r}")
        _one_of(f"{where}.actuator_model", self.actuator_model, ACTUATOR_MODELS)
        n = self.prediction_substeps
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(f"{where}.prediction_substeps: must be an integer >= 1, got {n!r}")
        if not (isinstance(self.hp, int) and self.hp >= 1):
            raise ConfigError(f"{where}.hp: must be an integer >= 1, got {self.hp!r}")
        if not (isinstance(self.hc, int) and 1 <= self.hc <= self.hp):
            raise ConfigError(f"{where}.hc: must be an integer with 1 <= hc <= hp ({self.hp}), got {self.hc!r}")
        streak = self.failure_streak_max
        if streak is not None and (isinstance(streak, bool) or not isinstance(streak, int)
                                   or not 1 <= streak <= self.hp):
            raise ConfigError(f"{where}.failure_streak_max: must be an integer with "
                              f"1 <= failure_streak_max <= hp ({self.hp}), got {streak!r}")
        for name in TOOLBOX_FIELDS:
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                      or not math.isfinite(value) or value <= 0):
                raise ConfigError(f"{where}.{name}: must be a positive number or null (off), got {value!r}")
        if self.command_filter_hz is not None and self.command_filter_hz * self.ts_s > 0.5:
            raise ConfigError(f"{where}.command_filter_hz: must be at most the Nyquist rate 1 / (2 ts_s) = "
                              f"{0.5 / self.ts_s:g} Hz, got {self.command_filter_hz!r}")
        for name, column in (("steer_rate_by_speed", "speed_mps"), ("steer_rate_by_curvature", "curvature_1pm")):
            check_rate_table(getattr(self, name), where=f"{where}.{name}", column=column)
        for name in ("q", "r", "p"):
            values = getattr(self, name)
            if values is None:
                continue
            if not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in values):
                raise ConfigError(f"{where}.{name}: weights must be positive numbers, got {list(values)}")
        if self.rear_counter_phase_fade_mps is not None and self.rear_steer_reference != "counter_phase":
            raise ConfigError(f"{where}.rear_counter_phase_fade_mps: only used with rear_steer_reference "
                              "counter_phase")
        if self.reference_side_slip_fade_mps is not None and self.reference_side_slip != "steady":
            raise ConfigError(f"{where}.reference_side_slip_fade_mps: only used with reference_side_slip steady")
        for name in ("rear_counter_phase_fade_mps", "reference_side_slip_fade_mps"):
            fade = getattr(self, name)
            if fade is not None and (not isinstance(fade, tuple) or len(fade) != 2
                                     or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                and math.isfinite(v) for v in fade) or not 0.0 <= fade[0] < fade[1]):
                raise ConfigError(f"{where}.{name}: expected two speeds [full, none] "
                                  f"with 0 <= full < none, got {fade!r}")
        if self.schedule is not None:
            if not isinstance(self.schedule, WeightSchedule):
                raise ConfigError(f"{where}.schedule: expected a WeightSchedule, got {self.schedule!r}")
            try:
                self.schedule.check_sizes(q=len(self.q), r=len(self.r), where=f"{where}.schedule")
            except ScheduleError as exc:
                raise ConfigError(str(exc)) from None   # the configuration's error, its line as it is


MODEL_KINDS = ("kinematic", "dynamic")
STEERING_KINDS = ("2ws", "4ws")


class MpcController:
    """LTV MPC of thesis §4.1: linearise along the references, solve the condensed QP.

    The first input of the optimal sequence is applied. If the QP is not solved — a status
    other than solved, a non-finite solution, or a backend that raises — the controller applies
    the shifted remainder of its last good plan (clipped to the limits) and counts the event in
    `fallback_count`; it never returns NaN or an out-of-bound command.

    Safe stop: after config.failure_streak_max failed steps in a row (default hc: the plan has
    run out) it gives up for the rest of the run. It then solves no more QPs and brakes: ax
    goes to -ax_max_mps2 (against the measured vx; 0 once |vx| <= STOP_SPEED_MPS) at no more
    than ax_rate_max_mps3, while the steering follows the last good plan to its end and then
    the reference's steering (the path's curvature at the car, open loop: no feedback, but
    unlike a held angle it follows a clothoid; on the s-turn a stop begun anywhere at 50 kph
    then ends on the road, where a held angle left it). Its steps say `stopping` with a
    failure_reason (streak length, time of the first failure, last solver status) and the
    runner ends the run `controller_failed` at rest.

    config.kinematic_point: the body point a kinematic model's X, Y describe, "cog" (the thesis)
    or "rear_axle" (docs/design.md: of a 2WS car only the rear axle moves along the heading).
    With "rear_axle" the measured CoG state is converted to the rear axle and the reference
    positions are put lr behind the path points along the reference heading, so the CoG is
    still what follows the path; predictions are reported for the CoG. The closest reference
    point is found from the CoG either way.

    config.actuator_model = "lag" makes a kinematic MPC predict with
    mpc.kinematic_lag.LaggedKinematicBicycle (servo lag and a first-order yaw-rate response
    derived from params; its servo and yaw-rate states run on the commands this controller
    issued, KinematicLagStateEstimator) and a dynamic MPC with
    mpc.lag_model.LaggedDynamicBicycle, whose servo and slip states come from lag_params
    (default: assets/rcv/params.yaml, the file the MJCF is made from). Their references are
    their steady states along the reference (servo at the steering reference, slip at the
    kinematic slip of the reference motion). They carry no weight: q, p and r keep their
    meaning (the six physical states and the inputs), so a tuning means the same with either
    model and only the prediction differs. Their current values are estimated, not measured
    (mpc.lag_model.LagStateEstimator): the servo angles exactly, by running the servo lag on the
    commands this controller issued; the slip angles by the model's slip dynamics from the
    previous measured state.

    Lag model with delay compensation: the measurement is compensated_delay_s older than the
    moment the new command starts to act, so the lag states it goes with are the estimate of
    that many periods ago (kept in a history; a fraction of a period is stepped on with the
    command then acting). The augmented state, measured plus those lag states, is predicted
    through the delay with the lag-augmented model and the commands sent in it; the plan starts
    from the predicted augmented state, and the estimator moves on from it.
    """

    def __init__(self, *, model: str, steering: str, params: VehicleParams, config: MpcConfig,
                 path: ReferencePath, speed_mps: float, model_mass_kg: float | None = None,
                 printed_heading: bool = False, lag_params: LagParams | None = None,
                 where: str = "controller") -> None:
        # where: what the errors call the configuration (`<where>.hp: ...`), as in MpcConfig;
        # model and steering are arguments, not configuration fields.
        _one_of("controller model", model, MODEL_KINDS)
        _one_of("controller steering", steering, STEERING_KINDS)
        self.name = f"{model}-{steering}"
        four_ws = steering == "4ws"
        # Body point of the model's X, Y, metres behind the CoG (0 for dynamic models).
        self._point_behind_cog_m = (params.lr_m if model == "kinematic" and config.kinematic_point == "rear_axle"
                                    else 0.0)
        self._model = self._prediction_model(model, four_ws=four_ws, params=params, config=config,
                                             point_behind_cog_m=self._point_behind_cog_m,
                                             model_mass_kg=model_mass_kg, printed_heading=printed_heading,
                                             lag_params=lag_params, where=where)
        self._lag_estimator: LagStateEstimator | None = None
        if config.actuator_model == "lag":
            estimator = KinematicLagStateEstimator if model == "kinematic" else LagStateEstimator
            self._lag_estimator = estimator(self._model, ts_s=config.ts_s)
        self._config = config
        # A kinematic model has no side slip unless its lag model gives it one (mpc.kinematic_lag).
        self._side_slip = config.reference_side_slip == "steady" and (model == "dynamic"
                                                                       or config.actuator_model == "lag")
        self._wheelbase_m = params.wheelbase_m
        nz, nu = len(self._model.state_names), len(self._model.input_names)
        self._nu = nu
        qp_bytes = condensed_qp_bytes(hp=config.hp, hc=config.hc, nz=nz, nu=nu)
        if qp_bytes > QP_BYTES_MAX:   # refuse before anything of that size is allocated
            raise ConfigError(f"{where}.hp: the condensed QP of hp {config.hp}, hc {config.hc} needs "
                              f"~{qp_bytes / 2**20:.4g} MiB, over the budget of {QP_BYTES_MAX / 2**20:.4g} MiB; "
                              f"lower hp or hc")
        n_lag = self._set_weights(config, nz=nz, where=where)
        self._set_limits(config, steer_max_rad=params.steer_max_rad, four_ws=four_ws)
        # Weights by speed: the physical states' rows of each breakpoint, zeros for lag states.
        self._schedule = None
        if config.schedule is not None:
            tables = config.schedule.tables(q=config.q, p=config.p, r=config.r)
            self._schedule = dataclasses.replace(
                tables, q=np.pad(tables.q, ((0, 0), (0, n_lag))), p=np.pad(tables.p, ((0, 0), (0, n_lag))))
        self._qp_builder = QpBuilder(hp=config.hp, hc=config.hc, q_diag=self._q, p_diag=self._p, r_diag=self._r,
                                     u_min=-self._u_max, u_max=self._u_max,
                                     rate_min_per_step=-self._rate_max_step, rate_max_per_step=self._rate_max_step)
        def reference(rear_steer_reference: str) -> ReferenceGenerator:
            return ReferenceGenerator(
                path, wheelbase_m=params.wheelbase_m, ts_s=config.ts_s, horizon=config.hp, speed_mps=speed_mps,
                dynamic=model == "dynamic", four_wheel_steering=four_ws, rear_steer_reference=rear_steer_reference,
                differences=config.reference_differences, step=config.reference_step)

        self._reference = reference(config.rear_steer_reference)
        # The zero-rear reference the counter-phase one fades into with speed (same points: only
        # the steering and the slip states differ, so the blend is linear in the angles).
        self._zero_rear_reference = (reference("zero") if four_ws and config.rear_counter_phase_fade_mps is not None
                                     else None)
        self._vx_column = self._model.state_names.index("vx_mps")
        self._backend_name = config.solver
        self._a_constraints = constraint_matrix(hc=config.hc, nu=nu)
        delay_periods = (periods_spanned(delay_s=config.compensated_delay_s, ts_s=config.ts_s)
                         if config.delay_compensation == "predict" else 0)
        self._sent = CommandHistory(nu=nu, length=delay_periods)
        # The lag estimates of the last delay_periods steps, oldest first (lag model + delay
        # compensation): the measurement is that old.
        self._lag_history: collections.deque[np.ndarray] = collections.deque(maxlen=max(delay_periods, 1))
        self._streak_max = config.hc if config.failure_streak_max is None else config.failure_streak_max
        # The low-pass's share of the previous command per period, exp(-2 pi f Ts); None: off.
        self._filter_keep = (None if config.command_filter_hz is None
                             else math.exp(-2.0 * math.pi * config.command_filter_hz * config.ts_s))
        # Load the compiled kernels a step uses (mpc.compiled) now, not in the first step's
        # timing: one step on the path's first point with a stand-in for the QP solver (the
        # backend loads its own kernels when it is made), then forgotten; reset() makes the
        # real backend.
        self._backend = _UNSOLVED
        self._forget()
        start_xy = path.points_xy[0]
        self.step(VehicleState(x_m=float(start_xy[0]), y_m=float(start_xy[1]), yaw_rad=float(path.heading_rad[0]),
                               vx_mps=float(speed_mps)), time_s=0.0)
        self.reset()

    @staticmethod
    def _prediction_model(model: str, *, four_ws: bool, params: VehicleParams, config: MpcConfig,
                          point_behind_cog_m: float, model_mass_kg: float | None, printed_heading: bool,
                          lag_params: LagParams | None, where: str):
        """The prediction model of the configuration: plain, or with the actuators' lag, at
        point_behind_cog_m; sub-stepped where prediction_substeps > 1."""
        if config.actuator_model != "lag":
            prediction = make_model(model, params=params, four_wheel_steering=four_ws, mass_kg=model_mass_kg,
                                    printed_heading=printed_heading, point_behind_cog_m=point_behind_cog_m)
        elif printed_heading:
            raise ConfigError(f"{where}.actuator_model: 'lag' needs the corrected equations (equations: corrected)")
        elif model == "kinematic":
            prediction = LaggedKinematicBicycle(
                params=params, lag=lag_params or load_lag_params(), four_wheel_steering=four_ws,
                point_behind_cog_m=point_behind_cog_m,
                side_slip="steady" in (config.reference_side_slip, config.prediction_side_slip))
        else:
            prediction = LaggedDynamicBicycle(params=params, lag=lag_params or load_lag_params(),
                                              four_wheel_steering=four_ws, mass_kg=model_mass_kg)
        if config.prediction_substeps > 1:
            prediction = SubStepped(model=prediction, prediction_substeps=config.prediction_substeps)
        return prediction

    def _set_limits(self, config: MpcConfig, *, steer_max_rad: float, four_ws: bool) -> None:
        """The inputs' amplitude limits and rate limits per period (the steering angle held to
        the vehicle's too), and which inputs a scheduled steering rate limit applies to (the
        rear unless it has its own)."""
        steer_max = min(config.steer_max_rad, steer_max_rad)
        rear_rate = config.rear_steer_rate_max_radps or config.steer_rate_max_radps
        u_max = [config.ax_max_mps2, steer_max] + ([steer_max] if four_ws else [])
        rate_max = [config.ax_rate_max_mps3, config.steer_rate_max_radps] + ([rear_rate] if four_ws else [])
        self._u_max = np.asarray(u_max, dtype=float)
        self._rate_max_step = np.asarray(rate_max, dtype=float) * config.ts_s
        self._rate_max_base = self._rate_max_step.copy()
        self._scheduled_inputs = [1] + ([2] if four_ws and config.rear_steer_rate_max_radps is None else [])
        self._scheduled = config.steer_rate_by_speed is not None or config.steer_rate_by_curvature is not None

    def _set_weights(self, config: MpcConfig, *, nz: int, where: str) -> int:
        """q, p and r checked against the model's states and inputs and kept as arrays; the
        weights cover the physical states, lag states (if any) follow with weight 0. Returns
        how many lag states there are."""
        n_weighted = self._model.n_physical if self._lag_estimator else nz
        p = config.q if config.p is None else config.p
        weighted = self._model.state_names[:n_weighted]
        for label, values, names in (("q", config.q, weighted), ("p", p, weighted),
                                     ("r", config.r, self._model.input_names)):
            if len(values) != len(names):
                raise ConfigError(f"{where}.{label}: {self.name} needs {len(names)} weights "
                                  f"({', '.join(names)}), got {len(values)}")
        n_lag = nz - n_weighted
        self._q = np.concatenate([np.asarray(config.q, dtype=float), np.zeros(n_lag)])
        self._p = np.concatenate([np.asarray(p, dtype=float), np.zeros(n_lag)])
        self._r = np.asarray(config.r, dtype=float)
        return n_lag

    @property
    def model(self):
        return self._model

    @property
    def config(self) -> MpcConfig:
        return self._config

    def _make_backend(self):
        eps = float(self._config.osqp_eps)
        return make_backend(self._backend_name, self._a_constraints,
                            osqp_settings=OsqpSettings(eps_abs=eps, eps_rel=eps, polishing=self._config.osqp_polish))

    def reset(self) -> None:
        self._forget()
        self._backend = self._make_backend()

    def _forget(self) -> None:
        """Everything of a previous run but the QP backend: plan, streaks, references, delays."""
        nu = len(self._model.input_names)
        self._u_prev = np.zeros(nu)
        self._plan: np.ndarray | None = None     # (hc, nu) absolute inputs of the last good plan
        self._plan_age = 0
        self.fallback_count = 0
        self._streak = 0
        self._streak_start_s = 0.0
        self._failure_reason = ""          # non-empty once the controller has given up
        self._last_exception = ""
        self._steer_offset_rad = 0.0
        self._last_sent_front_rad = 0.0      # the front steering command last sent
        self._reference.reset()
        if self._zero_rear_reference is not None:
            self._zero_rear_reference.reset()
        self._sent.reset()
        if self._lag_estimator is not None:
            self._lag_estimator.reset()
            self._lag_history.clear()
            self._lag_history.extend([self._lag_estimator.lag_states] * len(self._sent))

    def _estimate_steer_offset(self, measured: VehicleState, ref) -> None:
        """Move the steering-offset estimate on by one period (MpcConfig); measured is the state
        as measured (yaw rate included), ref this step's reference."""
        vx = measured.vx_mps
        sent = self._last_sent_front_rad
        if (vx < OFFSET_MIN_SPEED_MPS or abs(sent + self._steer_offset_rad) > OFFSET_STRAIGHT_RAD
                or float(np.max(np.abs(ref.inputs[:, 1]))) > OFFSET_STRAIGHT_RAD
                or not math.isfinite(measured.yaw_rate_radps)):
            return
        seen = math.atan(self._wheelbase_m * measured.yaw_rate_radps / vx) - sent
        share = self._config.ts_s / (self._config.steer_offset_time_constant_s + self._config.ts_s)
        estimate = self._steer_offset_rad + share * (seen - self._steer_offset_rad)
        self._steer_offset_rad = min(max(estimate, -OFFSET_MAX_RAD), OFFSET_MAX_RAD)

    @property
    def steer_offset_rad(self) -> float:
        """The steering-offset estimate [rad] (0 unless steer_offset_time_constant_s is set)."""
        return self._steer_offset_rad

    def _schedule_rate_limits(self, measured: VehicleState, ref) -> None:
        """This step's steering rate limit from the speed and curvature tables (MpcConfig)."""
        cfg = self._config
        rate = cfg.steer_rate_max_radps
        if cfg.steer_rate_by_speed is not None:
            rate = min(rate, scheduled_rate(cfg.steer_rate_by_speed, abs(measured.vx_mps)))
        if cfg.steer_rate_by_curvature is not None:
            # The reference steering is atan(L kappa) (atan(L kappa / 2) counter-phase): the
            # largest over the horizon, so the limit opens before a curve, not in it.
            steer = float(np.max(np.abs(ref.inputs[:, 1])))
            kappa = math.tan(steer) / self._wheelbase_m * (2.0 if cfg.rear_steer_reference == "counter_phase" else 1.0)
            rate = min(rate, scheduled_rate(cfg.steer_rate_by_curvature, kappa))
        limits = self._rate_max_base.copy()
        limits[self._scheduled_inputs] = rate * cfg.ts_s
        self._rate_max_step = limits
        self._qp_builder.set_rate_limits(rate_min_per_step=-limits, rate_max_per_step=limits)

    def _lag_at_measurement(self, z_measured: np.ndarray) -> np.ndarray:
        """The lag states at the time of the measurement: the estimate of delay_periods steps
        ago, stepped on over the part of its period that had passed by then (a delay that is
        not a whole number of periods) with the command then acting, from the measured state."""
        cfg = self._config
        lag = self._lag_history[0]
        n = len(self._sent)
        elapsed_s = n * cfg.ts_s - cfg.compensated_delay_s
        if elapsed_s > 1e-12:
            z = self._model.step(np.concatenate([z_measured, lag]), self._sent.recent()[0], ts_s=elapsed_s)
            lag = z[self._model.n_physical:]
        return lag

    def _no_reverse_floor(self, measured: VehicleState, *, reference_speed_mps: float) -> float:
        """Lowest ax that keeps vx >= 0 over the coming period while the reference speed is
        positive: a plan linearised far from the car's state (e.g. at rest on a noisy path) must
        not brake it into reverse. It overrides the ax rate limit, which exists for comfort."""
        if reference_speed_mps <= 0.0:
            return -math.inf
        return -max(measured.vx_mps, 0.0) / self._config.ts_s

    def step(self, measured: VehicleState, *, time_s: float) -> ControllerStep:
        start = time.perf_counter()
        raw_measured = measured
        measured, lag_ahead = self._state_after_delay(measured)
        ref, cog_reference_states = self._step_reference(measured)
        if self._scheduled:
            self._schedule_rate_limits(measured, ref)
        z_measured, z_now = self._states_now(measured, lag_ahead)
        u, status, predicted, fallback, iterations, solve_time_s = self._planned_input(measured, ref, z_now,
                                                                                       time_s=time_s)
        u = self._shaped_input(u, measured, ref)
        self._u_prev = u
        self._sent.push(u)
        if self._lag_estimator is not None:
            self._lag_estimator.advance(z_measured, u)
        command = self._command(u, raw_measured, ref)
        if predicted is None:
            predicted = np.empty((0, len(z_now)))
        return ControllerStep(
            command=command, solver_status=status, solve_time_s=solve_time_s,
            step_time_s=time.perf_counter() - start, fallback=fallback,
            stopping=bool(self._failure_reason), failure_reason=self._failure_reason,
            qp_iterations=iterations, reference_index=ref.closest_index,
            state_names=self._model.state_names, predicted_states=predicted,
            reference_states=cog_reference_states, reference_inputs=ref.inputs)

    def _state_after_delay(self, measured: VehicleState):
        """(the state the new command will meet, its lag states or None): the measured one
        stepped through the commands still in flight (mpc.delay), or as measured without a delay."""
        if not len(self._sent):
            return measured, None
        cfg = self._config
        lag_ahead = None
        z_then = self._model.state_vector(measured)
        if self._lag_estimator is not None:
            z_then = np.concatenate([z_then, self._lag_at_measurement(z_then)])
        z_ahead = predict_through_delay(self._model, z_then, inputs=self._sent.recent(),
                                        delay_s=cfg.compensated_delay_s, ts_s=cfg.ts_s)
        if self._lag_estimator is not None:
            n_physical = self._model.n_physical
            z_ahead, lag_ahead = z_ahead[:n_physical], z_ahead[n_physical:]
        return vehicle_state(self._model, z_ahead, like=measured), lag_ahead

    def _step_reference(self, measured: VehicleState):
        """(this step's reference at the model's point, its states at the CoG): the generator's,
        faded to zero rear steering, with the side slip and the lag states where configured."""
        cfg = self._config
        ref = self._reference.generate(measured)
        if self._zero_rear_reference is not None:
            ref = self._faded_rear_reference(ref, measured)
        if self._side_slip:
            slipped = with_side_slip(ref.states, ref.inputs, params=self._model.params,
                                     mass_kg=self._model.model_mass_kg, dynamic=self._model.kind == "dynamic",
                                     fade_mps=cfg.reference_side_slip_fade_mps, speed_column=self._vx_column)
            if slipped is not None:
                ref = dataclasses.replace(ref, states=slipped)
        if self._lag_estimator is not None:
            # Lag references first: they depend on speed and inputs, not on the point, and the
            # step reports the CoG's references.
            ref = dataclasses.replace(ref, states=self._model.reference_states(ref.states, ref.inputs))
        cog_reference_states = ref.states
        if self._point_behind_cog_m:
            ref = dataclasses.replace(ref, states=self._model.moved_along_heading(
                ref.states, distance_m=-self._point_behind_cog_m))
        return ref, cog_reference_states

    def _states_now(self, measured: VehicleState, lag_ahead):
        """(the model's state vector of measured, the QP's initial state: with the lag states
        where the model has them, those through the delay where it was predicted)."""
        z_measured = self._model.state_vector(measured)
        if self._lag_estimator is None:
            return z_measured, z_measured
        if lag_ahead is not None:
            self._lag_estimator.set_lag_states(lag_ahead)
            self._lag_history.append(lag_ahead)
        return z_measured, self._lag_estimator.augmented(z_measured)

    def _planned_input(self, measured: VehicleState, ref, z_now: np.ndarray, *, time_s: float):
        """(u (nu,) before shaping, status, predicted states (hp + 1, nz) or None, fallback,
        QP iterations, solve time [s]): the QP's first input, else the last plan's or the safe
        stop's (the class docstring)."""
        cfg = self._config
        if not self._failure_reason and cfg.safety_cutoff_m is not None and ref.distance_m > cfg.safety_cutoff_m:
            self._failure_reason = (f"{ref.distance_m:.2f} m from the reference at t = {time_s:.2f} s, over "
                                    f"safety_cutoff_m {cfg.safety_cutoff_m:g} m")
        if self._failure_reason:
            self._plan_age += 1
            return self._braking_input(measured, ref), STOPPING_STATUS, None, False, 0, 0.0
        z_error = z_now - ref.states[0]
        solution, status = self._solve(ref, z_error)
        if status != _SOLVED:
            u, fallback = self._after_failed_qp(status, measured, ref, time_s=time_s)
            return u, status, None, fallback, solution.iterations, solution.solve_time_s
        self._plan = solution.x.reshape(cfg.hc, self._nu) + ref.inputs[: cfg.hc]
        self._plan_age = 0
        self._streak = 0
        predicted = np.empty((cfg.hp + 1, len(z_now)))
        predicted[0] = z_now
        self._qp_builder.predict(z0_error=z_error, x=solution.x, reference_states=ref.states, out=predicted)
        if self._point_behind_cog_m:
            predicted = self._model.moved_along_heading(predicted, distance_m=self._point_behind_cog_m)
        return self._plan[0], status, predicted, False, solution.iterations, solution.solve_time_s

    def _after_failed_qp(self, status: str, measured: VehicleState, ref, *, time_s: float):
        """(u, fallback) after a QP that did not solve: the last plan's input for this step, or
        the safe stop once failure_streak_max have failed in a row."""
        self.fallback_count += 1
        self._plan_age += 1
        if self._streak == 0:
            self._streak_start_s = time_s
        self._streak += 1
        if self._streak < self._streak_max:
            u = self._u_prev.copy() if self._plan is None else self._plan[min(self._plan_age, self._config.hc - 1)]
            return u, True
        last_status = f"{status}, {self._last_exception}" if status == QpStatus.BACKEND_ERROR.value else status
        self._failure_reason = (f"{self._streak} failed QP steps in a row from t = {self._streak_start_s:.2f} s "
                                f"(last solver status {last_status})")
        return self._braking_input(measured, ref), False

    def _shaped_input(self, u: np.ndarray, measured: VehicleState, ref) -> np.ndarray:
        """u as sent: finite, low-passed and held where configured, within the angle and rate
        limits, and not braking into reverse while the reference moves."""
        if not all_finite(u):
            u = self._u_prev.copy()
        if self._filter_keep is not None and not self._failure_reason:
            # First-order low-pass on the steering (ax has its own rate limit).
            u = u.copy()
            u[1:] = self._filter_keep * self._u_prev[1:] + (1.0 - self._filter_keep) * u[1:]
        if self._config.stop_hold_speed_mps is not None and abs(measured.vx_mps) < self._config.stop_hold_speed_mps:
            u = u.copy()
            u[1:] = self._u_prev[1:]
        clipped = np.empty(self._nu)     # clip_to_limits, its arrays known to be float (nu,) here
        _clipped(u, self._u_prev, self._u_max, self._rate_max_step, clipped)
        if not self._failure_reason:   # a safe stop brakes within the rate limits and ends at rest
            clipped[0] = max(clipped[0], self._no_reverse_floor(
                measured, reference_speed_mps=float(ref.states[0, self._vx_column])))
        return clipped

    def _command(self, u: np.ndarray, raw_measured: VehicleState, ref) -> Command:
        """The Command of u (nu,); the front servo is sent the planned wheel angle less the
        steering-offset estimate where that is on."""
        sent = u.tolist()    # the command's floats, in one call
        steer_front = sent[1]
        if self._config.steer_offset_time_constant_s is not None:
            self._estimate_steer_offset(raw_measured, ref)
            # The MPC plans the wheels' angle; the servo is sent that less the offset.
            # Held to the angle limit only: the rate limit bound the planned angle above.
            steer_front = float(clip_to_limits(np.array([steer_front - self._steer_offset_rad]), u_prev=np.zeros(1),
                                               u_max=self._u_max[1:2], rate_max_per_step=np.array([math.inf]))[0])
            self._last_sent_front_rad = steer_front
        return Command(ax_mps2=sent[0], steer_front_rad=steer_front, steer_rear_rad=sent[2] if self._nu == 3 else 0.0)

    def _faded_rear_reference(self, ref, measured: VehicleState):
        """The counter-phase reference blended into the zero-rear one at the measured speed
        (config.rear_counter_phase_fade_mps)."""
        full, none = self._config.rear_counter_phase_fade_mps
        share = min(max((none - abs(measured.vx_mps)) / (none - full), 0.0), 1.0)
        zero = self._zero_rear_reference.generate(measured)
        if share == 1.0:
            return ref
        if share == 0.0:
            return zero
        return dataclasses.replace(ref, states=share * ref.states + (1.0 - share) * zero.states,
                                   inputs=share * ref.inputs + (1.0 - share) * zero.inputs)

    def _solve(self, ref, z_error: np.ndarray):
        """(solution, status name) of this step's QP; never raises for what the numbers do.

        A backend exception (OSQP raises on, e.g., a non-convex P from extreme settings) is a
        failed step; the backend is rebuilt so the next step starts clean. A "solved" status
        with a NaN/inf x is reported as non_finite, so it counts as a failure too.
        """
        if self._schedule is not None:
            q, p, r = self._schedule.at(float(z_error[self._vx_column] + ref.states[0, self._vx_column]))
            self._qp_builder.set_weights(q_diag=q, p_diag=p, r_diag=r)
        try:
            solution = self._solution(ref, z_error)
        except Exception as exc:  # noqa: BLE001 - whatever a third-party backend raises is a failed step
            self._backend = self._make_backend()
            self._last_exception = f"{type(exc).__name__}: {exc}"[:100]
            failed = QpSolution(x=None, status=QpStatus.BACKEND_ERROR, iterations=0, solve_time_s=0.0)
            return failed, QpStatus.BACKEND_ERROR.value
        if solution.ok:
            return solution, _SOLVED
        if solution.status is QpStatus.SOLVED:
            return solution, QpStatus.NON_FINITE.value
        return solution, solution.status.value

    # numpy's warnings off: what non-finite numbers do is the step's status (_solve), not a warning.
    # As a decorator, np.errstate makes no object a step (~0.4 us against a `with` block).
    @np.errstate(all="ignore")
    def _solution(self, ref, z_error: np.ndarray) -> QpSolution:
        """The backend's solution of this step's QP (_solve)."""
        a, b = self._model.jacobians(ref.states[:-1], ref.inputs, ts_s=self._config.ts_s)
        drift = None
        if self._config.reference_residual == "across_path":
            drift = free_response(a, across_path_residual(self._model, ref.states, ref.inputs, ts_s=self._config.ts_s))
        solution = None
        # With a drift the QP from H and f: the least-distance form's linear term has none (mpc.residual);
        # so too a backend without solve_least_distance (a wrapped or plug-in one).
        if drift is None and getattr(self._backend, "solves_least_distance", False):
            # G and G' f by stages, no H (mpc.condensed_factor); where that fails or
            # does not solve, the QP from H and f (the backend's own factor and set-up).
            problem = self._qp_builder.least_distance(a=a, b=b, z0_error=z_error, u_ref=ref.inputs,
                                                      u_prev=self._u_prev)
            if problem is not None:
                solution = self._backend.solve_least_distance(
                    inverse_factor=problem.inverse_factor, linear=problem.linear, lower=problem.lower,
                    upper=problem.upper)
        if solution is None or solution.status is not QpStatus.SOLVED:
            qp = self._qp_builder.build(a=a, b=b, z0_error=z_error, u_ref=ref.inputs, u_prev=self._u_prev,
                                        drift=drift)
            solution = self._backend.solve(qp.hessian, qp.gradient, qp.lower, qp.upper)
        return solution

    def _braking_input(self, measured: VehicleState, ref) -> np.ndarray:
        """The safe-stop target (nu,) before the rate limits: full braking against vx and the
        last good plan's steering; after its end the reference's steering (the path's
        curvature ahead of the car, no feedback); see the class docstring."""
        u = self._u_prev.copy()
        vx = measured.vx_mps
        u[0] = -math.copysign(self._config.ax_max_mps2, vx) if abs(vx) > STOP_SPEED_MPS else 0.0
        if self._plan is not None and self._plan_age < self._config.hc:
            u[1:] = self._plan[self._plan_age, 1:]
        else:
            u[1:] = ref.inputs[0, 1:]
        return u


__all__ = ["Controller", "ControllerStep", "MpcConfig", "MpcController", "ConfigError", "QpStatus",
           "STOP_SPEED_MPS", "STOPPING_STATUS"]
