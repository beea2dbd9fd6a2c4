"""Output-error fit of the MPC's dynamic bicycle (mpc.models.DynamicBicycle) to measured traces.

Lateral fit. The parameters theta = (Cf, Cr, Jz, tau_f, tau_r, d_f, d_r, sigma) (LATERAL_NAMES;
with roll, FIT_NAMES: below): the axles' cornering stiffness [N/rad], the yaw inertia [kg m^2],
per axle a first-order steering lag tau
[s] after a dead time d [s] between the commanded angle and the servo's, and the tyres' lateral
relaxation length sigma [m] (both axles), modelled as mpc.lag_model models it: the
force-producing slip follows the kinematic one with the time constant sigma / |vx|, and the
force comes from its mean over the step (sigma = 0: the plain model's slip). For a
trial theta each trace is simulated from its first measured vy, r with the measured speed vx as
an input, by forward Euler of the dynamic model's vy and r rows (DynamicBicycle.derivatives;
the loop is yaw_roll.simulate's) in
`refine` times the MPC's sub-steps over each sample interval. refine = 1 steps exactly as the
MPC does (tests/test_identify.py checks the two agree to rounding): right for a plant that is
itself that discrete model (the bicycle plant, forward Euler at the control period). A car, or
the MuJoCo car, is continuous: with one Euler step a period (at 10 m/s the lateral mode's time
constant m vx / (Cf + Cr) is 0.06 s, twice the period) the model responds faster than the
continuous one, and the fit makes up for it with lag and inertia that are not there (on the
MuJoCo car with roll stiffened and no relaxation, refine 1 found a steering lag of 0.054 s and
Jz 1053 kg m^2, refine 10 0.035 s and 1126 against the servo's 0.027 and the MJCF's 1181).
Fitted with CONTINUOUS_REFINE, the parameters are the continuous model's.

The steering the model sees over step k is the command delayed by d
(linear interpolation between samples, so the residual is continuous in d) and passed through
the lag; like mpc.lag_model's servo, the step uses the lag's mean over the step,
c x_k + (1 - c) u_k with c = (tau / dt)(1 - exp(-dt / tau)), so tau = 0 is the plain model and
not one step late. Residuals: the simulated vy and r against the measured ones, and when vy is
not measured the model's ay = v̇y + vx r against the measured ay; each channel divided by its
standard deviation over the fitted data. scipy.optimize.least_squares (trust region reflective,
bounds keep every parameter physical) minimises them.

Roll (rcvsim.studies.identify.yaw_roll). When the traces measure the body's roll (its angle,
or its rate as a car's gyro gives it) and it is there (rolls()), the model can be the yaw-roll
one: theta then goes on with (h, f, zeta, G), the roll arm, the roll mode's frequency and
damping ratio and the roll gradient, and the measured roll channel is one more residual
(divided by its spread like the others). The roll angle and ay pin f, zeta and G (the roll
mode driven by the lateral acceleration); h is what the roll does to the slip angles (the
contact patches move at vy + h p), seen in vy and r. Without roll in the traces (the bicycle
plant's roll is 0) or with fit_roll=False the roll parameters are NO_ROLL, held: the planar
model, as the MPC's is.

Mass is not identifiable from lateral data: scaling Cf, Cr, Jz and m by one factor leaves v̇y
and ṙ unchanged. It is therefore held at the model's mass (params.mass_kg, what the MPC divides
by), and Cf, Cr, Jz are the values that go with it.

Rear lag and dead time need rear steering: a fit whose traces never steer the rear
(rms < REAR_EXCITATION_MIN_RAD) holds them equal to the front's.

Uncertainty: the covariance s^2 (J^T J)^-1 of the scaled residuals at the optimum, s^2 = the
residual sum of squares over (samples - parameters). The residuals of a dynamic fit are
correlated in time, so these standard deviations are a lower bound; the held-out error is the
check that matters.

Longitudinal fit (linear least squares): the measured v̇x minus what the model's vx row gives
without resistance (ax_cmd + vy r - (Ff sin df + Fr sin dr) / m) is -(m g fr sign(vx) + 0.5 rho
Cd A vx|vx|) / m; fr and Cd are its two unknowns. It needs the commanded ax (Record.ax_cmd_mps2)
and speeds that vary; without them the resistance is left as the parameter file has it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from scipy.optimize import least_squares

from mpc.compiled import kernel
from mpc.params import VehicleParams
from rcvsim.studies.identify.records import IdentifyInputError, Record
from rcvsim.studies.identify.yaw_roll import ROLL_NAMES, simulate

LATERAL_NAMES = ("cornering_stiffness_front_npr", "cornering_stiffness_rear_npr", "yaw_inertia_kgm2",
                 "steer_lag_front_s", "steer_lag_rear_s", "dead_time_front_s", "dead_time_rear_s",
                 "relaxation_length_m")
# theta: the planar parameters, then the roll's (rcvsim.studies.identify.yaw_roll).
FIT_NAMES = LATERAL_NAMES + ROLL_NAMES
# The roll parameters of a planar model (gradient 0: no roll; frequency and damping then unused).
NO_ROLL = np.array([0.0, 1.0, 0.5, 0.0])
RESISTANCE_NAMES = ("rolling_resistance_coeff", "drag_coefficient")
# Scales so least_squares works on numbers of order one.
_SCALE = np.array([1e4, 1e4, 1e3, 0.01, 0.01, 0.01, 0.01, 0.1, 0.1, 1.0, 0.1, 1e-3])
_LOWER = np.array([1e3, 1e3, 50.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.01, 0.0])
_UPPER = np.array([1e6, 1e6, 2e4, 0.5, 0.5, 0.5, 0.5, 3.0, 3.0, 20.0, 5.0, 0.1])
# The measured roll's rms below which a trace is taken as not rolling (the bicycle plant's is 0):
# roll is then not modelled. 1e-4 rad is ~1 % of the MuJoCo car's roll at 2 m/s^2.
ROLL_EXCITATION_MIN_RAD = 1e-4
ROLL_RATE_EXCITATION_MIN_RADPS = 1e-3
# Roll start values: a roll mode of a passenger car (1-3 Hz, damping 0.2-0.5), the CoG ~0.5 m up.
ROLL_START = np.array([0.4, 2.0, 0.4])
# Below this speed the linear tyre's slip angles blow up (vx in the denominator): such samples
# are simulated (the state passes through them) but not fitted.
FIT_SPEED_MIN_MPS = 3.0
# The resistance fit starts higher: the bicycle plant has no resistance below its 5 m/s switch speed.
RESISTANCE_SPEED_MIN_MPS = 5.5
REAR_EXCITATION_MIN_RAD = 1e-3
# Sub-steps of the fit's simulation per MPC sub-step for continuous data: 10 leaves about a
# tenth of one Euler step's error.
CONTINUOUS_REFINE = 10
# least_squares stops when the relative change of the cost or of theta is below this.
FIT_TOLERANCE = 1e-12


@dataclasses.dataclass(frozen=True)
class LateralFit:
    """values, std: FIT_NAMES -> the estimate and its standard deviation (SI units);
    rms: per channel the rms error of the simulated response on the fitted data
    (vy_mps, yaw_rate_radps, ay_mps2, roll_rad, roll_rate_radps where measured); samples:
    residual samples; rear_tied: True if the rear lag and dead time were held equal to the
    front's; refine: the simulation's sub-steps per MPC sub-step (module docstring); rolls:
    True if the roll was modelled (the yaw-roll model, its parameters fitted), False for the
    planar model (roll parameters NO_ROLL, std 0)."""

    values: dict[str, float]
    std: dict[str, float]
    rms: dict[str, float]
    samples: int
    rear_tied: bool
    iterations: int
    refine: int = 1
    rolls: bool = False


@dataclasses.dataclass(frozen=True)
class ResistanceFit:
    values: dict[str, float]
    std: dict[str, float]
    rms_mps2: float
    samples: int


def _delayed(time_s: np.ndarray, command: np.ndarray, delay_s: float) -> np.ndarray:
    """The command d = delay_s late at each sample (linear interpolation, the first value before it)."""
    if delay_s == 0.0:
        return command
    return np.interp(time_s - delay_s, time_s, command)


def _lag_mean(time_s: np.ndarray, command: np.ndarray, tau_s: float) -> np.ndarray:
    """(n,): the first-order lag's mean over each step [t_k, t_k+1] for the command held over it,
    starting at rest at the first command."""
    if tau_s <= 0.0:
        return command
    dt = np.diff(time_s, append=time_s[-1] + (time_s[-1] - time_s[-2]))
    a = np.exp(-dt / tau_s)
    c = tau_s / dt * (1.0 - a)
    out = np.empty_like(command)
    _lag_loop(command, a, c, out)
    return out


@kernel
def _lag_loop(command, a, c, out):
    x = command[0]
    for k in range(len(command)):
        out[k] = c[k] * x + (1.0 - c[k]) * command[k]
        x = a[k] * x + (1.0 - a[k]) * command[k]


def effective_steering(record: Record, *, lag_s: float, dead_time_s: float, rear: bool) -> np.ndarray:
    """(n,): the angle the model's tyre works with over each step, for one axle."""
    command = record.steer_rear_rad if rear else record.steer_front_rad
    return _lag_mean(record.time_s, _delayed(record.time_s, command, dead_time_s), lag_s)


def simulate_lateral(record: Record, *, params: VehicleParams, lag_front_s: float = 0.0, lag_rear_s: float = 0.0,
                     dead_time_front_s: float = 0.0, dead_time_rear_s: float = 0.0,
                     relaxation_length_m: float = 0.0,
                     refine: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vy, r, ay), each (n,): the dynamic model's lateral response to the record's steering with
    its measured speed, from its first vy (0 if not measured) and r. ay[k] = v̇y + vx r at k.
    refine: Euler sub-steps per MPC sub-step (module docstring). The planar case of
    yaw_roll.simulate (no roll), whose vy and r rows are mpc.dynamic_kernels' derivatives
    written out for a scalar loop: F = -C (atan2(vy +- l r, vx) - delta), v̇y = (Ff cos df + Fr cos dr) / m
    - vx r, ṙ = (lf Ff cos df - lr Fr cos dr) / Jz."""
    theta = [params.cornering_stiffness_front_npr, params.cornering_stiffness_rear_npr, params.yaw_inertia_kgm2,
             lag_front_s, lag_rear_s, dead_time_front_s, dead_time_rear_s, relaxation_length_m]
    out = predicted(record, params=params, theta=theta, refine=refine)
    return out["vy_mps"], out["yaw_rate_radps"], out["ay_mps2"]


def _first(values: np.ndarray | None) -> float:
    return float(values[0]) if values is not None else 0.0


def predicted(record: Record, *, params: VehicleParams, theta: Sequence[float],
              refine: int = 1) -> dict[str, np.ndarray]:
    """The model's vy, r, ay, roll angle and roll rate for a record at theta (FIT_NAMES order;
    LATERAL_NAMES alone: no roll), from the record's first measured values (0 where not measured).
    A record that starts below FIT_SPEED_MIN_MPS (from rest) starts without roll: there the
    contact patches' lateral speed h p over vx ~ 0 would turn a gyro's noise into ±90° slip."""
    theta = np.concatenate([np.asarray(theta, dtype=float), NO_ROLL[len(theta) - len(LATERAL_NAMES):]])
    df = effective_steering(record, lag_s=theta[3], dead_time_s=theta[5], rear=False)
    dr = effective_steering(record, lag_s=theta[4], dead_time_s=theta[6], rear=True)
    n = len(record.time_s)
    out = {name: np.empty(n) for name in ("vy_mps", "yaw_rate_radps", "ay_mps2", "roll_rad", "roll_rate_radps")}
    moving = record.vx_mps[0] >= FIT_SPEED_MIN_MPS
    roll0, rate0 = (_first(record.roll_rad), _first(record.roll_rate_radps)) if moving else (0.0, 0.0)
    simulate(record.time_s, record.vx_mps, df, dr, np.cos(df), np.cos(dr), params.mass_kg, float(theta[0]),
             float(theta[1]), params.lf_m, params.lr_m, float(theta[2]), _first(record.vy_mps),
             float(record.yaw_rate_radps[0]), float(theta[7]), int(refine), float(theta[8]),
             2.0 * math.pi * float(theta[9]), float(theta[10]), float(theta[11]), roll0, rate0,
             out["vy_mps"], out["yaw_rate_radps"], out["ay_mps2"], out["roll_rad"], out["roll_rate_radps"])
    return out


def _with_lateral(params: VehicleParams, theta: np.ndarray) -> VehicleParams:
    return params.replace(cornering_stiffness_front_npr=float(theta[0]), cornering_stiffness_rear_npr=float(theta[1]),
                          yaw_inertia_kgm2=float(theta[2]))


def roll_channel(record: Record) -> str | None:
    """The measured roll channel a roll fit compares: the angle, else the rate (a gyro), else None."""
    if record.roll_rad is not None:
        return "roll_rad"
    return "roll_rate_radps" if record.roll_rate_radps is not None else None


def rolls(records: Sequence[Record]) -> bool:
    """True if some record measures roll that is there (above ROLL_EXCITATION_MIN_RAD, or its rate
    above ROLL_RATE_EXCITATION_MIN_RADPS): only then can the roll parameters be identified."""
    for rec in records:
        name = roll_channel(rec)
        if name is not None:
            limit = ROLL_EXCITATION_MIN_RAD if name == "roll_rad" else ROLL_RATE_EXCITATION_MIN_RADPS
            if float(np.sqrt(np.mean(getattr(rec, name) ** 2))) >= limit:
                return True
    return False


def channels(record: Record, *, roll: bool = False) -> tuple[str, ...]:
    """The measured channels a record's residual compares: vy and r, or r and ay without vy; with
    roll, also the measured roll channel (roll_channel)."""
    if record.vy_mps is not None:
        planar = ("vy_mps", "yaw_rate_radps")
    elif record.ay_mps2 is None:
        raise IdentifyInputError(f"{record.name}: needs lateral acceleration or sideslip (vy) besides the yaw rate")
    else:
        planar = ("yaw_rate_radps", "ay_mps2")
    extra = roll_channel(record) if roll else None
    return planar + ((extra,) if extra is not None else ())


_ALL_CHANNELS = ("vy_mps", "yaw_rate_radps", "ay_mps2", "roll_rad", "roll_rate_radps")


def _fitted_mask(record: Record) -> np.ndarray:
    return record.vx_mps >= FIT_SPEED_MIN_MPS


def _channel_scales(records: Sequence[Record], *, roll: bool) -> dict[str, float]:
    scales = {}
    for name in _ALL_CHANNELS:
        parts = [getattr(rec, name)[_fitted_mask(rec)] for rec in records
                 if name in channels(rec, roll=roll) and getattr(rec, name) is not None]
        if parts:
            spread = float(np.std(np.concatenate(parts)))
            scales[name] = spread if spread > 0.0 else 1.0
    return scales


def _residuals(records: Sequence[Record], *, params: VehicleParams, theta: np.ndarray,
               scales: dict[str, float], refine: int, roll: bool) -> np.ndarray:
    out = []
    for rec in records:
        pred = predicted(rec, params=params, theta=theta, refine=refine)
        mask = _fitted_mask(rec)
        for name in channels(rec, roll=roll):
            out.append((pred[name][mask] - getattr(rec, name)[mask]) / scales[name])
    return np.concatenate(out)


def rms_errors(records: Sequence[Record], *, params: VehicleParams, theta: Sequence[float],
               refine: int = 1) -> dict[str, float]:
    """Per measured channel the rms of model minus measurement over the records' fitted samples
    (a planar theta's roll is 0, so its roll error is the measured roll's rms)."""
    sums: dict[str, list[float]] = {}
    for rec in records:
        pred = predicted(rec, params=params, theta=theta, refine=refine)
        mask = _fitted_mask(rec)
        for name in _ALL_CHANNELS:
            measured = getattr(rec, name)
            if measured is None:
                continue
            err = pred[name][mask] - measured[mask]
            total = sums.setdefault(name, [0.0, 0.0])
            total[0] += float(np.sum(err ** 2))
            total[1] += float(mask.sum())
    return {name: math.sqrt(s / n) for name, (s, n) in sums.items() if n}


def _roll_gradient_start(records: Sequence[Record]) -> float:
    """Least squares of the measured roll angle on ay (the steady-state roll gradient), for the
    fit's start; a passenger car's 0.003 rad per m/s^2 (~1.7 deg/g) without roll angles."""
    pairs = [(rec.roll_rad[_fitted_mask(rec)], rec.ay_mps2[_fitted_mask(rec)]) for rec in records
             if rec.roll_rad is not None and rec.ay_mps2 is not None]
    if not pairs:
        return 3e-3
    roll, ay = (np.concatenate(p) for p in zip(*pairs))
    gradient = float(roll @ ay) / max(float(ay @ ay), 1e-12)
    return float(np.clip(gradient, 1e-5, 0.5 * _UPPER[11]))


def fit_lateral(records: Sequence[Record], *, params: VehicleParams, fit_dead_time: bool = True,
                fit_relaxation: bool = True, held: dict[str, float] | None = None,
                refine: int = 1, fit_roll: bool = True) -> LateralFit:
    """Fit FIT_NAMES to records (see the module docstring); params gives mass, lf, lr and the start.
    held: parameters (FIT_NAMES) held at the given values, not fitted (their std is 0).
    refine: the simulation's sub-steps per MPC sub-step (1: the MPC's discrete model;
    CONTINUOUS_REFINE: a continuous car's). fit_roll: model the roll (yaw_roll) when the records
    measure roll that is there (rolls()); else, or with False, the planar model."""
    held = held or {}
    unknown = sorted(set(held) - set(FIT_NAMES))
    if unknown:
        raise IdentifyInputError(f"identify: held parameters {unknown}: not among {list(FIT_NAMES)}")
    if not records:
        raise IdentifyInputError("identify: no traces to fit")
    fitted = sum(int(_fitted_mask(r).sum()) for r in records)
    if fitted < 50:
        raise IdentifyInputError(f"identify: {fitted} samples at or above {FIT_SPEED_MIN_MPS:g} m/s; a fit needs 50")
    rear_excited = any(float(np.sqrt(np.mean(r.steer_rear_rad ** 2))) >= REAR_EXCITATION_MIN_RAD for r in records)
    roll = fit_roll and rolls(records)
    # Free parameters (indices into theta); the rest are held or tied.
    dead_times = ([5] + ([6] if rear_excited else [])) if fit_dead_time else []
    free = ([0, 1, 2, 3] + ([4] if rear_excited else []) + dead_times + ([7] if fit_relaxation else [])
            + ([8, 9, 10, 11] if roll else []))
    start = np.concatenate([[params.cornering_stiffness_front_npr, params.cornering_stiffness_rear_npr,
                             params.yaw_inertia_kgm2, 0.02, 0.02, 0.0, 0.0, 0.2 if fit_relaxation else 0.0],
                            np.append(ROLL_START, _roll_gradient_start(records)) if roll else NO_ROLL])
    if not fit_dead_time:
        start[5:7] = 0.0
    for name, value in held.items():
        start[FIT_NAMES.index(name)] = value
    free = [i for i in free if FIT_NAMES[i] not in held]
    scales = _channel_scales(records, roll=roll)

    def full(x: np.ndarray) -> np.ndarray:
        theta = start.copy()
        theta[free] = x * _SCALE[free]
        if not rear_excited:
            theta[4], theta[6] = theta[3], theta[5]
        return theta

    def residual(x: np.ndarray) -> np.ndarray:
        return _residuals(records, params=params, theta=full(x), scales=scales, refine=refine, roll=roll)

    x0 = start[free] / _SCALE[free]
    lower, upper = _LOWER[free] / _SCALE[free], _UPPER[free] / _SCALE[free]
    x0 = np.clip(x0, lower, upper)
    result = least_squares(residual, x0, bounds=(lower, upper), method="trf", x_scale="jac",
                           ftol=FIT_TOLERANCE, xtol=FIT_TOLERANCE, gtol=FIT_TOLERANCE, max_nfev=200)
    theta = full(result.x)
    dof = max(len(result.fun) - len(free), 1)
    variance = 2.0 * result.cost / dof
    jac = result.jac
    try:
        cov = np.linalg.inv(jac.T @ jac) * variance
        std_free = np.sqrt(np.clip(np.diag(cov), 0.0, None)) * _SCALE[free]
    except np.linalg.LinAlgError:
        std_free = np.full(len(free), np.inf)
    std = np.zeros(len(FIT_NAMES))
    std[free] = std_free
    if not rear_excited:
        std[4], std[6] = std[3], std[5]
    return LateralFit(values=dict(zip(FIT_NAMES, map(float, theta))), std=dict(zip(FIT_NAMES, map(float, std))),
                      rms=rms_errors(records, params=params, theta=theta, refine=refine), samples=len(result.fun),
                      rear_tied=not rear_excited, iterations=int(result.nfev), refine=refine, rolls=roll)


def fit_resistance(records: Sequence[Record], *, params: VehicleParams, lateral: LateralFit) -> ResistanceFit | None:
    """rolling_resistance_coeff and drag_coefficient from the vx row (module docstring); None
    without commanded ax or with too little speed variation to tell the two apart."""
    usable = [r for r in records if r.ax_cmd_mps2 is not None]
    if not usable:
        return None
    theta = [lateral.values[n] for n in FIT_NAMES]
    fitted_params = _with_lateral(params, np.array(theta))
    m = params.mass_kg
    rows, rhs = [], []
    for rec in usable:
        pred = predicted(rec, params=params, theta=theta, refine=lateral.refine)
        vy = rec.vy_mps if rec.vy_mps is not None else pred["vy_mps"]
        r = rec.yaw_rate_radps
        df = effective_steering(rec, lag_s=theta[3], dead_time_s=theta[5], rear=False)
        dr = effective_steering(rec, lag_s=theta[4], dead_time_s=theta[6], rear=True)
        vx = rec.vx_mps
        force_f = -fitted_params.cornering_stiffness_front_npr * (np.arctan2(vy + params.lf_m * r, vx) - df)
        force_r = -fitted_params.cornering_stiffness_rear_npr * (np.arctan2(vy - params.lr_m * r, vx) - dr)
        known = rec.ax_cmd_mps2 + (-force_f * np.sin(df) - force_r * np.sin(dr)) / m + r * vy
        mask = rec.vx_mps >= RESISTANCE_SPEED_MIN_MPS
        mask[-1] = False    # its forward difference is repeated, not measured
        # v̇x - known = -g fr sign(vx) - (0.5 rho A / m) vx|vx| Cd
        rows.append(np.column_stack([-params.gravity_mps2 * np.sign(vx[mask]),
                                     -0.5 * params.air_density_kgpm3 * params.frontal_area_m2 / m
                                     * vx[mask] * np.abs(vx[mask])]))
        rhs.append(rec.ax_mps2[mask] - known[mask])
    a, b = np.vstack(rows), np.concatenate(rhs)
    if len(b) < 10 or np.ptp(a[:, 1]) < 1e-3 * max(np.max(np.abs(a[:, 1])), 1e-12):
        return None
    coef, *_ = np.linalg.lstsq(a, b, rcond=None)
    residual = b - a @ coef
    variance = float(residual @ residual) / max(len(b) - 2, 1)
    cov = np.linalg.inv(a.T @ a) * variance
    return ResistanceFit(values=dict(zip(RESISTANCE_NAMES, map(float, coef))),
                         std=dict(zip(RESISTANCE_NAMES, map(float, np.sqrt(np.diag(cov))))),
                         rms_mps2=math.sqrt(float(np.mean(residual ** 2))), samples=len(b))
