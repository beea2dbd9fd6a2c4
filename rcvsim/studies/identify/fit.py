"""Output-error fit of the MPC's dynamic bicycle (mpc.models.DynamicBicycle) to measured traces.

Lateral fit. The parameters theta = (Cf, Cr, Jz, tau_f, tau_r, d_f, d_r, sigma): the axles'
cornering stiffness [N/rad], the yaw inertia [kg m^2], per axle a first-order steering lag tau
[s] after a dead time d [s] between the commanded angle and the servo's, and the tyres' lateral
relaxation length sigma [m] (both axles), modelled as mpc.lag_model models it: the
force-producing slip follows the kinematic one with the time constant sigma / |vx|, and the
force comes from its mean over the step (sigma = 0: the plain model's slip). For a
trial theta each trace is simulated from its first measured vy, r with the measured speed vx as
an input, by forward Euler of the dynamic model's vy and r rows (DynamicBicycle.derivatives) in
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
from mpc.models import MIN_LINEARISATION_SPEED_MPS
from mpc.params import VehicleParams
from rcvsim.studies.identify.records import IdentifyInputError, Record

LATERAL_NAMES = ("cornering_stiffness_front_npr", "cornering_stiffness_rear_npr", "yaw_inertia_kgm2",
                 "steer_lag_front_s", "steer_lag_rear_s", "dead_time_front_s", "dead_time_rear_s",
                 "relaxation_length_m")
RESISTANCE_NAMES = ("rolling_resistance_coeff", "drag_coefficient")
# Scales so least_squares works on numbers of order one.
_SCALE = np.array([1e4, 1e4, 1e3, 0.01, 0.01, 0.01, 0.01, 0.1])
_LOWER = np.array([1e3, 1e3, 50.0, 0.0, 0.0, 0.0, 0.0, 0.0])
_UPPER = np.array([1e6, 1e6, 2e4, 0.5, 0.5, 0.5, 0.5, 3.0])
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
    """values, std: LATERAL_NAMES -> the estimate and its standard deviation (SI units);
    rms: per channel the rms error of the simulated response on the fitted data
    (vy_mps, yaw_rate_radps, ay_mps2); samples: residual samples; rear_tied: True if the rear
    lag and dead time were held equal to the front's; refine: the simulation's sub-steps per
    MPC sub-step (module docstring)."""

    values: dict[str, float]
    std: dict[str, float]
    rms: dict[str, float]
    samples: int
    rear_tied: bool
    iterations: int
    refine: int = 1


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
    refine: Euler sub-steps per MPC sub-step (module docstring).

    The vy and r rows of mpc.dynamic_kernels' derivatives, written out for a scalar loop (the
    kernels take batches): F = -C (atan2(vy +- l r, vx) - delta), v̇y = (Ff cos df + Fr cos dr) / m
    - vx r, ṙ = (lf Ff cos df - lr Fr cos dr) / Jz."""
    df = effective_steering(record, lag_s=lag_front_s, dead_time_s=dead_time_front_s, rear=False)
    dr = effective_steering(record, lag_s=lag_rear_s, dead_time_s=dead_time_rear_s, rear=True)
    vy0 = float(record.vy_mps[0]) if record.vy_mps is not None else 0.0
    n = len(record.time_s)
    vy_out, r_out, ay_out = np.empty(n), np.empty(n), np.empty(n)
    _simulate(record.time_s, record.vx_mps, df, dr, np.cos(df), np.cos(dr), params.mass_kg,
              params.cornering_stiffness_front_npr, params.cornering_stiffness_rear_npr, params.lf_m, params.lr_m,
              params.yaw_inertia_kgm2, vy0, float(record.yaw_rate_radps[0]), float(relaxation_length_m),
              int(refine), vy_out, r_out, ay_out)
    return vy_out, r_out, ay_out


@kernel
def _simulate(t, vx, df, dr, cos_f, cos_r, m, cf, cr, lf, lr, jz, vy, r, sigma, refine, vy_out, r_out, ay_out):
    """The Euler loop of simulate_lateral, compiled (its atan2 and exp are numba's: equal to
    numpy's to the last bit or so, which an identification does not need to the bit). Each
    interval is split into DynamicBicycle.substeps' sub-steps (one from ~5 m/s up), as the MPC's
    model splits its period, so the simulation stays stable through a start from rest; refine
    times as many for continuous data."""
    n = len(t)
    c_sum = cf + cr
    c_yaw = cf * lf * lf + cr * lr * lr
    alpha_f = math.atan2(vy + lf * r, vx[0]) - df[0]
    alpha_r = math.atan2(vy - lr * r, vx[0]) - dr[0]
    for k in range(n):
        vy_out[k] = vy
        r_out[k] = r
        interval = t[k + 1] - t[k] if k < n - 1 else t[k] - t[k - 1]
        speed = max(abs(vx[k]), MIN_LINEARISATION_SPEED_MPS)
        tau = min(m * speed / c_sum, jz * speed / c_yaw)
        substeps = max(math.ceil(interval / tau - 1e-9), 1) * refine
        h = interval / substeps
        for i in range(substeps):
            kin_f = math.atan2(vy + lf * r, vx[k]) - df[k]
            kin_r = math.atan2(vy - lr * r, vx[k]) - dr[k]
            if sigma > 0.0:
                # mpc.lag_model's slip rows: the relaxed slip's mean over the step drives the force.
                x = h * abs(vx[k]) / sigma
                decay = math.exp(-x)
                mean = (1.0 - decay) / x if x > 1e-8 else 1.0 - 0.5 * x
                slip_f = kin_f + mean * (alpha_f - kin_f)
                slip_r = kin_r + mean * (alpha_r - kin_r)
                alpha_f = kin_f + decay * (alpha_f - kin_f)
                alpha_r = kin_r + decay * (alpha_r - kin_r)
            else:
                slip_f, slip_r = kin_f, kin_r
            force_f = -cf * slip_f
            force_r = -cr * slip_r
            vy_dot = (force_f * cos_f[k] + force_r * cos_r[k]) / m - r * vx[k]
            r_dot = (lf * force_f * cos_f[k] - lr * force_r * cos_r[k]) / jz
            if i == 0:
                ay_out[k] = vy_dot + vx[k] * r
            if k < n - 1:
                vy = vy + h * vy_dot
                r = r + h * r_dot


def _with_lateral(params: VehicleParams, theta: np.ndarray) -> VehicleParams:
    return params.replace(cornering_stiffness_front_npr=float(theta[0]), cornering_stiffness_rear_npr=float(theta[1]),
                          yaw_inertia_kgm2=float(theta[2]))


def channels(record: Record) -> tuple[str, ...]:
    """The measured channels a record's residual compares: vy and r, or r and ay without vy."""
    if record.vy_mps is not None:
        return ("vy_mps", "yaw_rate_radps")
    if record.ay_mps2 is None:
        raise IdentifyInputError(f"{record.name}: needs lateral acceleration or sideslip (vy) besides the yaw rate")
    return ("yaw_rate_radps", "ay_mps2")


def predicted(record: Record, *, params: VehicleParams, theta: Sequence[float],
              refine: int = 1) -> dict[str, np.ndarray]:
    """The model's vy, r, ay for a record at theta (LATERAL_NAMES order)."""
    theta = np.asarray(theta, dtype=float)
    vy, r, ay = simulate_lateral(record, params=_with_lateral(params, theta), lag_front_s=theta[3],
                                 lag_rear_s=theta[4], dead_time_front_s=theta[5], dead_time_rear_s=theta[6],
                                 relaxation_length_m=theta[7], refine=refine)
    return {"vy_mps": vy, "yaw_rate_radps": r, "ay_mps2": ay}


def _fitted_mask(record: Record) -> np.ndarray:
    return record.vx_mps >= FIT_SPEED_MIN_MPS


def _channel_scales(records: Sequence[Record]) -> dict[str, float]:
    scales = {}
    for name in ("vy_mps", "yaw_rate_radps", "ay_mps2"):
        parts = [getattr(rec, name)[_fitted_mask(rec)] for rec in records
                 if name in channels(rec) and getattr(rec, name) is not None]
        if parts:
            spread = float(np.std(np.concatenate(parts)))
            scales[name] = spread if spread > 0.0 else 1.0
    return scales


def _residuals(records: Sequence[Record], *, params: VehicleParams, theta: np.ndarray,
               scales: dict[str, float], refine: int) -> np.ndarray:
    out = []
    for rec in records:
        pred = predicted(rec, params=params, theta=theta, refine=refine)
        mask = _fitted_mask(rec)
        for name in channels(rec):
            out.append((pred[name][mask] - getattr(rec, name)[mask]) / scales[name])
    return np.concatenate(out)


def rms_errors(records: Sequence[Record], *, params: VehicleParams, theta: Sequence[float],
               refine: int = 1) -> dict[str, float]:
    """Per measured channel the rms of model minus measurement over the records' fitted samples."""
    sums: dict[str, list[float]] = {}
    for rec in records:
        pred = predicted(rec, params=params, theta=theta, refine=refine)
        mask = _fitted_mask(rec)
        for name in ("vy_mps", "yaw_rate_radps", "ay_mps2"):
            measured = getattr(rec, name)
            if measured is None:
                continue
            err = pred[name][mask] - measured[mask]
            total = sums.setdefault(name, [0.0, 0.0])
            total[0] += float(np.sum(err ** 2))
            total[1] += float(mask.sum())
    return {name: math.sqrt(s / n) for name, (s, n) in sums.items() if n}


def fit_lateral(records: Sequence[Record], *, params: VehicleParams, fit_dead_time: bool = True,
                fit_relaxation: bool = True, held: dict[str, float] | None = None,
                refine: int = 1) -> LateralFit:
    """Fit LATERAL_NAMES to records (see the module docstring); params gives mass, lf, lr and the start.
    held: parameters (LATERAL_NAMES) held at the given values, not fitted (their std is 0).
    refine: the simulation's sub-steps per MPC sub-step (1: the MPC's discrete model;
    CONTINUOUS_REFINE: a continuous car's)."""
    held = held or {}
    unknown = sorted(set(held) - set(LATERAL_NAMES))
    if unknown:
        raise IdentifyInputError(f"identify: held parameters {unknown}: not among {list(LATERAL_NAMES)}")
    if not records:
        raise IdentifyInputError("identify: no traces to fit")
    fitted = sum(int(_fitted_mask(r).sum()) for r in records)
    if fitted < 50:
        raise IdentifyInputError(f"identify: {fitted} samples at or above {FIT_SPEED_MIN_MPS:g} m/s; a fit needs 50")
    rear_excited = any(float(np.sqrt(np.mean(r.steer_rear_rad ** 2))) >= REAR_EXCITATION_MIN_RAD for r in records)
    # Free parameters (indices into theta); the rest are held or tied.
    dead_times = ([5] + ([6] if rear_excited else [])) if fit_dead_time else []
    free = [0, 1, 2, 3] + ([4] if rear_excited else []) + dead_times + ([7] if fit_relaxation else [])
    start = np.array([params.cornering_stiffness_front_npr, params.cornering_stiffness_rear_npr,
                      params.yaw_inertia_kgm2, 0.02, 0.02, 0.0, 0.0, 0.2 if fit_relaxation else 0.0])
    if not fit_dead_time:
        start[5:7] = 0.0
    for name, value in held.items():
        start[LATERAL_NAMES.index(name)] = value
    free = [i for i in free if LATERAL_NAMES[i] not in held]
    scales = _channel_scales(records)

    def full(x: np.ndarray) -> np.ndarray:
        theta = start.copy()
        theta[free] = x * _SCALE[free]
        if not rear_excited:
            theta[4], theta[6] = theta[3], theta[5]
        return theta

    def residual(x: np.ndarray) -> np.ndarray:
        return _residuals(records, params=params, theta=full(x), scales=scales, refine=refine)

    x0 = start[free] / _SCALE[free]
    lower, upper = _LOWER[free] / _SCALE[free], _UPPER[free] / _SCALE[free]
    x0 = np.clip(x0, lower, upper)
    # A dead time starts inside its bounds' interior so the trust region can move it either way.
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
    std = np.zeros(len(LATERAL_NAMES))
    std[free] = std_free
    if not rear_excited:
        std[4], std[6] = std[3], std[5]
    return LateralFit(values=dict(zip(LATERAL_NAMES, map(float, theta))), std=dict(zip(LATERAL_NAMES, map(float, std))),
                      rms=rms_errors(records, params=params, theta=theta, refine=refine), samples=len(result.fun),
                      rear_tied=not rear_excited, iterations=int(result.nfev), refine=refine)


def fit_resistance(records: Sequence[Record], *, params: VehicleParams, lateral: LateralFit) -> ResistanceFit | None:
    """rolling_resistance_coeff and drag_coefficient from the vx row (module docstring); None
    without commanded ax or with too little speed variation to tell the two apart."""
    usable = [r for r in records if r.ax_cmd_mps2 is not None]
    if not usable:
        return None
    theta = [lateral.values[n] for n in LATERAL_NAMES]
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
