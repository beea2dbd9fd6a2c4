"""Estimation metrics of a run (metrics.json, `estimator: ekf`): the error of each output state
and the filter's consistency (NEES).

NEES of a step: e' P^-1 e with e = truth - estimate over x, y, psi, vx, vy, r (6 dof). A
consistent filter's NEES is chi-square with 6 dof: its mean is 6, and 95 % of the steps lie in
[chi2(0.025; 6), chi2(0.975; 6)] = [1.24, 14.45]. `nees_mean_band` is the 95 % interval of the
mean of M independent NEES values, chi2(0.025 / 0.975; 6 M) / M, here with M = the run's steps;
successive steps are correlated, so that band is narrower than the mean's true spread and
serves as a strict reference, the fraction of steps in the per-step band as the robust one.
docs/estimation.md applies the band across runs (M = runs), as Bar-Shalom's Monte Carlo test.

NIS of each update kind (GNSS position, heading, velocity, gyro, the four wheels): the innovation
against its predicted covariance, chi-square with the measurement's dof for a consistent filter;
`nis_<kind>_mean` over the run's updates with `nis_<kind>_mean_band` the same interval for its M.
"""

from __future__ import annotations

import math

import numpy as np

from rcvsim.estimation.model import STATE_NAMES

# The dof of one step's NIS of each update kind (rcvsim.loop.estimation's nis_ columns).
NIS_DOF = {"position": 2, "heading": 1, "velocity": 2, "gyro": 1, "wheel": 4}

NEES_DOF = 6
_OUT = STATE_NAMES[:NEES_DOF]
ESTIMATION_METRIC_NAMES = (
    *(f"est_rms_error_{n}" for n in _OUT), *(f"est_max_error_{n}" for n in _OUT),
    "nees_mean", "nees_fraction_in_band", "raw_heading_rms_error_rad", "heading_error_ratio",
    *(f"nis_{kind}_mean" for kind in NIS_DOF),
)


def wrapped_error_rad(error_rad: np.ndarray) -> np.ndarray:
    """An angle difference [rad] in [-pi, pi): a heading error across the +-pi seam is small."""
    return np.remainder(error_rad + math.pi, 2.0 * math.pi) - math.pi


def nees_band(*, dof: int, samples: int, probability: float = 0.95) -> tuple[float, float]:
    """The two-sided interval holding the mean of `samples` chi-square(dof) values with that probability."""
    from scipy.stats import chi2  # scipy only when a run has an estimator

    tail = 0.5 * (1.0 - probability)
    n = dof * samples
    return float(chi2.ppf(tail, n) / samples), float(chi2.ppf(1.0 - tail, n) / samples)


def estimation_metrics(columns: dict[str, np.ndarray], *, ts_s: float) -> dict:
    """columns: the trace's columns by name (truth, est_*, nees, gnss_*)."""
    out: dict = {}
    steps = len(columns["time_s"])
    for name in _OUT:
        error = columns[name] - columns[f"est_{name}"]
        if name == "yaw_rad":
            error = wrapped_error_rad(error)
        out[f"est_rms_error_{name}"] = float(np.sqrt(np.mean(error ** 2))) if steps else math.nan
        out[f"est_max_error_{name}"] = float(np.max(np.abs(error))) if steps else math.nan
    values = columns["nees"]
    values = values[np.isfinite(values)]
    step_low, step_high = nees_band(dof=NEES_DOF, samples=1)
    out["nees_dof"] = NEES_DOF
    out["nees_mean"] = float(np.mean(values)) if len(values) else math.nan
    out["nees_step_band"] = [step_low, step_high]
    out["nees_fraction_in_band"] = (float(np.mean((values >= step_low) & (values <= step_high)))
                                    if len(values) else math.nan)
    out["nees_mean_band"] = list(nees_band(dof=NEES_DOF, samples=len(values))) if len(values) else None
    for kind, dof in NIS_DOF.items():
        column = columns.get(f"nis_{kind}")
        got = column[np.isfinite(column)] if column is not None else np.zeros(0)
        out[f"nis_{kind}_dof"] = dof
        out[f"nis_{kind}_mean"] = float(np.mean(got)) if len(got) else math.nan
        out[f"nis_{kind}_mean_band"] = list(nees_band(dof=dof, samples=len(got))) if len(got) else None
    out["raw_heading_rms_error_rad"] = _raw_heading_rms(columns, ts_s=ts_s)
    raw, est = out["raw_heading_rms_error_rad"], out["est_rms_error_yaw_rad"]
    out["heading_error_ratio"] = raw / est if est > 0 and math.isfinite(raw) else math.nan
    return out


def _raw_heading_rms(columns: dict[str, np.ndarray], *, ts_s: float) -> float:
    """RMS of the GNSS heading's error against the true heading at each fix's sample step."""
    sample_t = columns["gnss_sample_time_s"]
    got = np.isfinite(sample_t) & np.isfinite(columns["gnss_yaw_rad"])
    if not np.any(got):
        return math.nan
    rows = np.rint(sample_t[got] / ts_s).astype(int)
    error = wrapped_error_rad(columns["gnss_yaw_rad"][got] - columns["yaw_rad"][rows])
    return float(np.sqrt(np.mean(error ** 2)))
